"""Excitation signals for identification: zippered multisines, one frequency set per DOF.

Each DOF (surge force X, sway force Y, yaw moment N) gets a periodic multisine whose lines are
disjoint from the other two DOFs' lines (a "zippered" grid: line k of the common grid goes to DOF
k mod 3), so the three inputs are orthogonal over a period and all three DOFs can be excited at
once with a regression that stays well conditioned. Line amplitudes grow with frequency
(|X(omega)| ~ omega), so that an inertia-dominated vessel answers with about the same velocity
at every line: the damping (low frequencies) and the inertia (high frequencies) are both seen.
Phases are random (seeded: the experiment is reproducible), which keeps the crest factor near
that of a Gaussian signal without a dedicated phase optimisation.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["MultisineDesign", "multisine"]


@dataclass(frozen=True)
class MultisineDesign:
    """The frequency grid of the excitation.

    Attributes
    ----------
    period : float
        Period of the multisine, s (the frequency resolution is 2 pi / period).
    f_min, f_max : float
        Band of the lines, rad/s; the lowest line is at least one grid step.
    """

    period: float = 10.24
    f_min: float = 0.3
    f_max: float = 40.0

    def lines(self, T: float) -> list[np.ndarray]:
        """Per DOF the line frequencies (rad/s), zippered on the grid k 2 pi / period."""
        d = 2.0 * math.pi / self.period
        top = min(self.f_max, 0.4 * math.pi / T)     # well below Nyquist (pi / T)
        ks = [k for k in range(1, int(top / d) + 1) if k * d >= self.f_min]
        return [np.array([k * d for k in ks if k % 3 == j]) for j in range(3)]


def multisine(design: MultisineDesign, T: float, n: int, seed: int) -> np.ndarray:
    """(n, 3) excitation samples at t_k = k T, each column of unit RMS over a period.

    Column j is sum_l omega_l sin(omega_l t + phi_l) over DOF j's lines, normalised to RMS 1
    (the caller scales it to a force); phases phi_l are uniform from ``seed``.
    """
    rng = np.random.default_rng(seed)
    t = np.arange(n) * T
    out = np.zeros((n, 3))
    for j, w in enumerate(design.lines(T)):
        phi = rng.uniform(0.0, 2.0 * math.pi, w.size)
        col = (w[None, :] * np.sin(np.outer(t, w) + phi[None, :])).sum(axis=1)
        rms = math.sqrt(0.5 * float(np.sum(w * w)))          # RMS of the sum over a full period
        out[:, j] = col / rms
    return out


# -- the long experiment's design: lines log-spaced per DOF, amplitudes per line -----------------------
def log_lines(period: float, bands: list[tuple[float, float] | None], count: int) -> list[np.ndarray]:
    """Per DOF ``count`` lines (rad/s) log-spaced over its band (lo, hi), on the grid k 2 pi / period
    and disjoint between the DOFs (zippered: a line another DOF took moves to the nearest free
    grid line); a DOF whose band is None gets none. The slowest band is placed first, so that it
    keeps the lowest lines.

    Log spacing puts as many lines in each octave, where the damping (below a DOF's corner
    frequency D/M) and the inertia (above it) are both seen with a handful of lines; a uniform grid
    would spend most of the power on lines far above the corner.
    """
    d = 2.0 * math.pi / period
    taken: set[int] = set()
    out: list[np.ndarray] = [np.zeros(0) for _ in bands]
    order = sorted((j for j, b in enumerate(bands) if b is not None), key=lambda j: bands[j][0])  # type: ignore[index]
    for j in order:
        lo, hi = bands[j]  # type: ignore[misc]
        k_lo, k_hi = max(1, int(round(lo / d))), max(1, int(round(hi / d)))
        k_hi = max(k_hi, k_lo)
        # log-spaced grid lines, as many as asked where the grid has them (at its coarse low end
        # log spacing gives the same line twice: more points are drawn until it gives enough)
        want = np.unique(np.round(np.geomspace(k_lo, k_hi, count)).astype(int))
        for n_pts in range(count + 1, 8 * count):
            if want.size >= min(count, k_hi - k_lo + 1):
                break
            want = np.unique(np.round(np.geomspace(k_lo, k_hi, n_pts)).astype(int))
        while want.size > count:                      # the pair closest in log drops its upper line
            i = int(np.argmin(np.diff(np.log(want))))
            want = np.delete(want, i + 1 if i + 1 < want.size - 1 else i)
        ks = []
        for k in want:
            for step in range(0, 4 * count + 8):
                for c in ((k + step, k - step) if step else (k,)):
                    if c >= 1 and c not in taken and c not in ks:
                        ks.append(c)
                        break
                else:
                    continue
                break
        taken.update(ks)
        out[j] = np.array(sorted(ks), float) * d
    return out


def multisine_lines(lines: list[np.ndarray], amplitudes: list[np.ndarray], T: float, n: int, seed: int,
                    tries: int = 8, crest=None) -> np.ndarray:
    """(n, 3) samples at t_k = k T of sum_l a_l sin(omega_l t + phi_l) per DOF (amplitudes in N, N,
    N m). Phases are drawn ``tries`` times from ``seed`` and the draw with the smallest ``crest(x)``
    (default: the largest |x_j| / RMS_j over the DOFs) is kept: random phases give a crest factor
    near a Gaussian signal's, the best of a few draws a little less, with no optimisation to run.
    The draws are compared on every ``stride``-th sample, a tenth of the fastest line's period
    (the peak moves by less than 5 % of it), and the chosen one is computed at every sample."""
    rng = np.random.default_rng(seed)
    top = max((float(w.max()) for w in lines if w.size), default=1.0)
    stride = max(1, int(0.1 * 2.0 * math.pi / (top * T)))

    def signal(t: np.ndarray, phases: list[np.ndarray]) -> np.ndarray:
        x = np.zeros((t.size, 3))
        for j, (w, a, phi) in enumerate(zip(lines, amplitudes, phases)):
            if w.size:
                x[:, j] = (a[None, :] * np.sin(np.outer(t, w) + phi[None, :])).sum(axis=1)
        return x
    coarse = np.arange(0, n, stride) * T
    best, best_c = None, math.inf
    for _ in range(max(1, tries)):
        phases = [rng.uniform(0.0, 2.0 * math.pi, w.size) for w in lines]
        x = signal(coarse, phases)
        if crest is not None:
            c = float(crest(x))
        else:
            rms = np.sqrt(np.mean(x * x, axis=0))
            c = float(np.max(np.max(np.abs(x), axis=0) / np.where(rms > 0, rms, math.inf)))
        if c < best_c:
            best, best_c = phases, c
    assert best is not None
    return signal(np.arange(n) * T, best)
