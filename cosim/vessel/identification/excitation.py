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
