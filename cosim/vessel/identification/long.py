"""The long experiment: identification of a vessel that is large, slow and never at rest.

The short experiment (:mod:`~cosim.vessel.identification.experiment`) was designed on the paper's
125 kg hull in calm water: 0.05 s doublets from 1 N, multisines over 0.3-40 rad/s, a velocity RMS
of 0.01. A 6000 t vessel answers over minutes, its thrusters give a few hundred kilonewtons, and a
sea moves it at wave frequency by more than a short doublet ever would. This experiment is
designed from the vessel's own scale, in five phases, open loop (no hold loop: a feedback would
make the force depend on the environment's and bias the fit):

1. **Quiet**: ``quiet`` seconds without excitation. What the plant does on its own: the
   low-frequency drift (current, wind), and, from the spectrum of its velocity (Welch), the
   **wave band**: its peak omega_p between 0.25 and 4.2 rad/s (periods of 1.5-25 s) and its lower
   edge (where the spectrum falls below 1 % of the peak). The cutoff omega_c of the fit's low-pass
   is 0.75 of that edge (at most omega_p / 2), the excitation's lines stay below 0.6 omega_c;
   without waves omega_c is 1 rad/s.
2. **Probe**, per DOF the thrusters can push: a pair of mirrored doublets, (+a for d, -a for d,
   coast 2 d) and then (-a, +a, coast), and a tail of 3 / omega_c. The velocity below omega_c
   over the pair is fitted as b (K_tc * f) plus a quadratic drift, K_tc the first-order kernel
   exp(-t / tc) of the time constant that fits best (from d / 4 to 1000 d, or none: an inertia)
   and f the force the thrusters report delivering (else the applied one), through the same
   filter over the same record: b is the response (m/s per N s; 1 / M_jj for an inertia), tc the
   DOF's time constant. It is accepted when b exceeds ``margin`` times the largest value the same
   statistic takes on windows of the quiet record (the plant's own motion, measured first; its
   first quarter, where the vessel starts to drift and the sea's motion builds up, left out), is
   positive (the force's sign), and the two doublets fitted apart agree (within half the larger,
   plus what the quiet motion makes of each: a linear vessel answers -a as it answers +a). A wave
   is above the filter, a drift is taken out, and what the sea does in the band does not repeat
   mirrored in both doublets. The amplitude starts at 1/64 of the DOF's capacity and grows 8-fold
   up to ``probe_share`` of it, then the duration doubles (from 2 / omega_c in a sea, 0.2 s in
   calm water) up to an eighth of the quiet record used; a DOF still below does not respond (one
   line: DOF, amplitude, duration, time, its response against the quiet record's). In calm water
   a DOF that moves more than twice the experiment's velocity target without such a response is
   not the linear vessel the probe assumes (one line).
3. **Scale**: one period (``scale_period``, at least 40 times the longest probe) of log-spaced
   multisine lines per DOF (:func:`~cosim.vessel.identification.excitation.log_lines`) from the
   period's first line to 0.6 omega_c, amplitudes for a velocity RMS of ``velocity`` per DOF on
   the rough inertia (a heading RMS of at most ``heading`` deg), within ``reach`` of the
   thrusters' capacity (:mod:`~cosim.vessel.identification.capacity`). Its fit gives each DOF's
   time constant tau_j = M_jj / D_jj.
4. **Records**: the period P long enough for the slowest DOF (2 pi ``coverage`` tau_max, a power
   of two, at most ``max_period``); per DOF lines from 1 / (``coverage`` tau_j) to 0.6 omega_c,
   amplitudes for the same velocity targets on the scale fit's model |j omega M_jj + D_jj|. One
   period to fit, one with other phases held out.
5. **Fit** (:mod:`~cosim.vessel.identification.lowfreq`): the continuous model below omega_c with
   the environment's regressors, by instrumental variables; the held-out record says how much of
   the low-frequency motion it explains, and how much of the motion is at wave frequency, which
   no such model explains.

A plant whose thrusters lag and that does not report the force they deliver is fitted with a
first-order lag on the applied force, its time constant chosen by held-out error.
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np

from cosim.vessel.identification.capacity import Capacity
from cosim.vessel.identification.excitation import log_lines, multisine_lines
from cosim.vessel.identification.lowfreq import (
    LowFrequencyFit,
    LowFrequencySignals,
    band_rms,
    explained,
    fit_low_frequency,
    lowpass,
)
from cosim.vessel.identification.rig import PlantRig

__all__ = ["LongSettings", "LongResult", "run_long", "wave_band", "complete_inverse_mass"]

_log = logging.getLogger("cosim.identify")

DOF_NAMES = ("surge", "sway", "yaw")
_NU_UNITS = ("m/s", "m/s", "rad/s")
_TAU_UNITS = ("N", "N", "N m")
_NU_SYMBOLS = ("u", "v", "r")
#: the search range of the wave peak, rad/s (periods of 25 s to 1.5 s)
WAVE_RANGE = (0.25, 4.2)
#: omega_c without waves, rad/s
CALM_CUTOFF = 1.0
#: how far (in 1 / omega_c) the zero-phase low-pass's ends are affected by the record's ends
EDGE = 3.0


@dataclass(frozen=True)
class LongSettings:
    """How the long experiment experiments (module doc; docs/design_models.md).

    Attributes
    ----------
    quiet : float
        Length of the record without excitation, s.
    margin : float
        How many times the plant's own motion a probe's response must exceed.
    probe_share : float
        The probe's largest amplitude, as a share of the DOF's capacity.
    velocity : 3 floats
        RMS of the excited low-frequency velocity per DOF, m/s, m/s, rad/s.
    heading : float
        Largest RMS of the excited heading, deg.
    reach : float
        Share of the thrusters' capacity the excitation may use at its peak (sum over DOFs).
    lines : int
        Lines per DOF.
    scale_period : float
        Shortest period of the scale phase, s.
    max_period : float
        Longest period of the records, s.
    coverage : float
        The lowest line of a DOF at 1 / (coverage tau_j): its damping is seen.
    max_actuator_tc : float
        Largest actuator lag fitted when the delivered force is not reported, s.
    """

    quiet: float = 300.0
    margin: float = 3.0
    probe_share: float = 0.8
    velocity: tuple[float, float, float] = (0.5, 0.3, 0.005)
    heading: float = 5.0
    reach: float = 0.8
    lines: int = 10
    scale_period: float = 256.0
    max_period: float = 2048.0
    coverage: float = 4.0
    max_actuator_tc: float = 4.0


@dataclass
class LongResult:
    """What :func:`run_long` measured and fitted (the long experiment's part of a PointExperiment)."""

    fit: LowFrequencyFit
    M: np.ndarray
    D: np.ndarray
    f0: np.ndarray                   #: the environment's mean force at the mean heading, N, N, N m
    signals: LowFrequencySignals
    est: slice                       #: decimated samples of the estimation record
    val: slice                       #: ... of the held-out record
    quality: dict                    #: :func:`~cosim.vessel.identification.lowfreq.explained` on the held-out record, and more
    quiet: dict                      #: the plant's own motion
    probe: dict
    design: dict                     #: periods, lines, amplitudes, cutoff
    force_rms: np.ndarray
    velocity_rms: np.ndarray
    consistency: float               #: (M, D) fitted on the held-out record against the estimation's (relative)
    scale: tuple[np.ndarray, np.ndarray]   #: the scale phase's (M, D)
    records: dict                    #: raw sample ranges of the phases
    lag_errors: dict[str, float]
    notes: list[str] = field(default_factory=list)


class _Recorder:
    """Steps the rig open loop and keeps every sample of the whole experiment (module doc)."""

    def __init__(self, rig: PlantRig, where: str, bound: np.ndarray):
        self.rig, self.where = rig, where
        self.layout = rig.record_layout()
        self.sample = rig.sampler()
        self._blocks: list[np.ndarray] = [np.asarray([self.sample()], float)]
        self._applied: list[np.ndarray] = []
        self._cache: dict[str, np.ndarray | None] | None = None
        self.k = 0
        self.saturated = 0
        self.bound = bound

    def run(self, forces: np.ndarray, what: str) -> tuple[int, int]:
        """Apply ``forces`` (n, 3) sample by sample; returns the range of samples [start, stop)."""
        block, n_sat = self.rig.run_open_loop(forces)
        start = self.k
        self._blocks.append(block)
        self._applied.append(np.asarray(forces, float).reshape(-1, 3))
        self._cache = None
        self.k += block.shape[0]
        self.saturated += n_sat
        self._guard(block, start, what)
        return start, self.k

    def _guard(self, block: np.ndarray, start: int, what: str) -> None:
        if not block.size:
            return
        bad = ~np.isfinite(block).all(axis=1)
        # the velocities' bounds where they are read (a pose-only fit never reads them)
        nu = block[:, self.layout["nu"]] if "nu" in self.layout else None
        if nu is not None:
            bad |= (np.abs(nu) > self.bound).any(axis=1)
        if bad.any():
            i = int(np.argmax(bad))
            t = (start + i + 1) * self.rig.T
            if nu is None or np.isfinite(nu[i]).all() and not (np.abs(nu[i]) > self.bound).any():
                raise _Diverged(f"{self.where}: the experiment diverged during {what}: a plant output is not finite "
                                f"at t = {t:.2f} s")
            j = int(np.argmax(~np.isfinite(nu[i]) | (np.abs(nu[i]) > self.bound)))
            raise _Diverged(
                f"{self.where}: the experiment diverged during {what}: {DOF_NAMES[j]} {_NU_SYMBOLS[j]} = "
                f"{nu[i, j]:.4g} {_NU_UNITS[j]} at t = {t:.2f} s; the plant is not a vessel at rest here, or its "
                "thrusters push far more than their capacity says")

    def arrays(self) -> dict[str, np.ndarray | None]:
        """The record so far: each signal of the rig's layout at t_0 .. t_k, ``applied`` over each sample."""
        if self._cache is None:
            rows = np.concatenate(self._blocks)
            self._blocks = [rows]
            applied = np.concatenate(self._applied) if self._applied else np.zeros((0, 3))
            self._applied = [applied]
            out: dict[str, np.ndarray | None] = {k: rows[:, s] for k, s in self.layout.items()}
            out["applied"] = applied
            self._cache = out
        return self._cache

    def signals(self, cutoff: float, producible, pose: bool) -> LowFrequencySignals:
        a = self.arrays()
        applied = a["allocated"][1:] if a.get("allocated") is not None else a["applied"]  # type: ignore[index]
        return LowFrequencySignals(self.rig.T, cutoff, a.get("nu"), a.get("eta"), applied, a.get("delivered"),  # type: ignore[arg-type]
                                   pose, producible)


def _error(msg: str):
    from cosim.vessel.identification.errors import IdentificationError
    return IdentificationError(msg)


class _Diverged(Exception):
    """The long experiment left its bounds (raised as an IdentificationError by the caller)."""


# -- 1. quiet ------------------------------------------------------------------------------------------
def _motion(rec: _Recorder, pose: bool) -> np.ndarray:
    """The mean velocity per sample over the record so far (from the pose, or the velocities)."""
    from cosim.vessel.identification.fit import mean_velocity
    a = rec.arrays()
    if pose:
        e = np.array(a["eta"], float)
        e[:, 2] = np.unwrap(e[:, 2])
        return mean_velocity(e, rec.rig.T)
    nu = a["nu"]
    return 0.5 * (nu[1:] + nu[:-1])  # type: ignore[index]



def wave_band(w: np.ndarray, T: float) -> dict:
    """The wave band of a record's velocities ``w`` (n, 3) sampled every T (module doc, phase 1):
    ``peak`` and ``edge`` (rad/s, None without waves) and ``cutoff``, omega_c (rad/s)."""
    from scipy.signal import welch
    n = w.shape[0]
    seg = min(n, int(round(64.0 / T)))
    f, S = welch(w, fs=1.0 / T, nperseg=seg, detrend="linear", axis=0)
    om = 2.0 * math.pi * f
    band = (om >= WAVE_RANGE[0]) & (om <= WAVE_RANGE[1])
    out: dict = {"peak": None, "edge": None, "cutoff": CALM_CUTOFF}
    if not band.any():
        return out
    Sb = S[band]
    var = Sb.sum(axis=0)
    scale = np.where(var > 0, var, math.inf)
    total = (Sb / scale).sum(axis=1)
    moving = var > 1e-18
    if not moving.any():
        return out
    k = int(np.argmax(total))
    if k == total.size - 1 or total[k] <= 0:
        return out                  # rising to the top of the range: noise, not a wave peak
    ob = om[band]
    edge = k
    while edge > 0 and total[edge - 1] >= 0.01 * total[k]:
        edge -= 1
    w_pk, w_edge = float(ob[k]), float(ob[edge])
    out.update(peak=w_pk, edge=w_edge, cutoff=min(0.75 * w_edge, 0.5 * w_pk))
    return out


def _regression(G: np.ndarray) -> np.ndarray:
    """Rows H with H x the least-squares coefficients of the columns of G in x ~ G b + c0 + c1 t + c2 t^2:
    the probe's response, with a drift, a changing drift and its change taken out."""
    n = G.shape[0]
    t = np.linspace(-1.0, 1.0, n)
    X = np.column_stack([G, np.ones(n), t, t * t])
    return np.linalg.pinv(X)[:G.shape[1]]


def _quiet_spread(h: np.ndarray, quiet: np.ndarray) -> np.ndarray:
    """max over windows of the quiet record of |h . x| per DOF: what the probe's statistic is
    without excitation (windows every 1/16 of their length)."""
    n = h.size
    if quiet.shape[0] < n:
        return np.full(quiet.shape[1], math.inf)
    stride = max(1, n // 16)
    best = np.zeros(quiet.shape[1])
    for t0 in range(0, quiet.shape[0] - n + 1, stride):
        best = np.maximum(best, np.abs(h @ quiet[t0:t0 + n]))
    return best


def _kernel(force: np.ndarray, tc: float, T: float) -> np.ndarray:
    """int_0^t exp(-(t - s) / tc) f(s) ds sampled (tc = inf: the impulse int f): a first-order DOF's
    velocity times its mass M_jj, for a time constant tc = M_jj / D_jj."""
    if not math.isfinite(tc):
        return np.cumsum(force) * T
    from scipy.signal import lfilter
    return lfilter([T], [1.0, -math.exp(-T / tc)], force)


def _response(lf: np.ndarray, force: np.ndarray, window: slice, m: int, cutoff: float, T: float, d: float):
    """The probe's statistic (module doc, phase 2) of one pair of mirrored doublets.

    The velocity below omega_c over the window is fitted as b (K_tc * f), K_tc the first-order
    kernel of the time constant tc that fits best (searched from d / 4 to 1000 d, and infinity: an
    inertia), plus a quadratic drift; K_tc * f goes through the same filter over the same record
    as the velocity. Returns (b per DOF (m/s per N s ...), tc, the matched row of the DOF's
    coefficient, the coefficients of the two doublets fitted apart (linearity: equal for a linear
    vessel)."""
    n = window.stop - window.start
    t = np.linspace(-1.0, 1.0, n)
    best: tuple[float, float, np.ndarray] | None = None
    for tc in list(np.geomspace(d / 4.0, 1000.0 * d, 13)) + [math.inf]:
        g = lowpass(_kernel(force, tc, T)[:, None], cutoff, T)[window, 0]
        X = np.column_stack([g, np.ones(n), t, t * t])
        coef = np.linalg.lstsq(X, lf, rcond=None)[0]
        resid = float(np.sum((lf - X @ coef) ** 2))
        if best is None or resid < best[0]:
            best = (resid, tc, g)
    assert best is not None                 # the loop ran: 14 time constants
    _, tc, g = best
    H = _regression(g[:, None])
    h, b = H[0], (H @ lf)[0]
    # the two doublets apart: the force of each alone through the same kernel and filter
    f1, f2 = force.copy(), force.copy()
    half = window.start + 4 * m
    f1[half:] = 0.0
    f2[:half] = 0.0
    f2[:window.start] = force[:window.start]        # what came before belongs to neither: left with the second
    G = np.column_stack([lowpass(_kernel(x, tc, T)[:, None], cutoff, T)[window, 0] for x in (f1, f2)])
    H2 = _regression(G)
    return b, tc, h, H2 @ lf, H2


# -- 2. probe -------------------------------------------------------------------------------------------
def _probe(rec: _Recorder, s: LongSettings, cap: Capacity, cutoff: float, quiet: np.ndarray,
           pose: bool, producible, waves: bool) -> tuple[np.ndarray, dict]:
    """Phase 2 (module doc): per DOF a rough column of M^-1 (m/s per N s) and a time constant from
    the matched statistic of mirrored doublets, against the same statistic on the quiet record."""
    T = rec.rig.T
    c = cap.symmetric()
    # in a sea the doublets start as long as the filter's time scale (shorter ones it smooths
    # below the sea's own motion); in calm water short, so that a small, fast vessel's response is
    # that of its inertia
    d0 = max(2.0 / cutoff if waves else 0.2, 20 * T)
    d_max = max(d0, quiet.shape[0] * T / 8.0)
    tail = int(round(EDGE / (cutoff * T)))
    B = np.zeros((3, 3))
    info: dict = {"amplitudes": [0.0] * 3, "durations": [0.0] * 3, "response": [0.0] * 3, "quiet": [0.0] * 3,
                  "tries": [0] * 3, "time_constants": [math.inf] * 3}
    last = None
    for j in range(3):
        if not producible[j]:
            continue
        # without a capacity (a generalised-force plant) from 1 N (N m), or where the last DOF
        # answered, up to 8^6 times that
        a = c[j] / 64.0 if math.isfinite(c[j]) else (last if last is not None else 1.0)
        top = s.probe_share * c[j] if math.isfinite(c[j]) else a * 8.0 ** 6
        a = min(a, top)
        d = d0
        while True:
            m = max(1, int(round(d / T)))
            one = np.zeros((4 * m, 3))
            one[:m, j], one[m:2 * m, j] = a, -a
            t_on = rec.k * T
            # a tail without force after the pair, so that its end is not the zero-phase filter's edge
            p0, _ = rec.run(np.vstack([one, -one, np.zeros((tail, 3))]), f"the {DOF_NAMES[j]} probe")
            info["tries"][j] += 1
            w = _motion(rec, pose)
            window = slice(p0, p0 + 8 * m)
            lf = lowpass(w, cutoff, T)[window]
            arr = rec.arrays()
            force = arr["applied"][:, j]    # type: ignore[index]
            if arr.get("delivered") is not None:
                dl = arr["delivered"][:, j]    # type: ignore[index]
                force = 0.5 * (dl[1:] + dl[:-1])
            b, tc, h, halves, H2 = _response(lf, force, window, m, cutoff, T, d)
            noise = _quiet_spread(h, quiet)
            bj, nj = float(b[j]), float(noise[j])
            h0, h1 = float(halves[0, j]), float(halves[1, j])
            # the two doublets apart agree as a linear vessel's would: within half of the larger,
            # plus what the quiet record's motion makes of each
            n_half = sum(float(_quiet_spread(row, quiet[:, j:j + 1])[0]) for row in H2)
            consistent = (bj > 0.0 and h0 > 0.0 and h1 > 0.0
                          and abs(h0 - h1) <= 0.5 * max(h0, h1) + 2.0 * n_half)
            _log.debug("%s probe %s: %.4g %s for %.4g s: response %.4g (halves %.4g, %.4g; time constant %.3g s), "
                       "quiet %.4g", rec.where, DOF_NAMES[j], a, _TAU_UNITS[j], d, bj, h0, h1, tc, nj)
            if bj >= s.margin * nj and consistent:
                B[:, j] = b
                info["amplitudes"][j], info["durations"][j] = a, m * T
                info["response"][j], info["quiet"][j] = bj, nj
                info["time_constants"][j] = tc
                last = a
                break
            moved = float(np.max(np.abs(lf[:, j] - lf[0, j])))
            # in calm water (no motion of its own to blame) a vessel that moves further than the
            # experiment would, but not as a mass, is not the linear vessel the probe assumes
            if moved > 2.0 * s.velocity[j] and nj <= 1e-3 * abs(bj):
                raise _error(
                    f"{rec.where}: {DOF_NAMES[j]} responds, but not as a linear vessel: mirrored doublets of {a:.3g} "
                    f"{_TAU_UNITS[j]} for {d:.3g} s (from t = {t_on:.1f} s) move {_NU_SYMBOLS[j]} by {moved:.3g} "
                    f"{_NU_UNITS[j]} (more than the experiment would), and their two halves give {h0:.3g} and "
                    f"{h1:.3g} {_NU_UNITS[j]} per {_TAU_UNITS[j]} s (the whole {bj:.3g}, the quiet record {nj:.3g})")
            if a < top:
                a = min(8.0 * a, top)
            elif 2.0 * d <= d_max + 1e-9:
                d *= 2.0
            else:
                why = (f"the quiet record's {nj:.3g}" if bj < s.margin * nj else
                       f"its two mirrored halves disagree ({h0:.3g} and {h1:.3g})")
                raise _error(
                    f"{rec.where}: {DOF_NAMES[j]} does not respond beyond the plant's own motion: mirrored doublets "
                    f"of {a:.3g} {_TAU_UNITS[j]} for {d:.3g} s (from t = {t_on:.1f} s) give {_NU_SYMBOLS[j]} a "
                    f"response of {bj:.3g} {_NU_UNITS[j]} per {_TAU_UNITS[j]} s below {cutoff:.3g} rad/s against "
                    f"{why} (it must exceed the quiet record's {s.margin:g} times, with the force's sign); check "
                    "the mapping of the thrusters")
    return B, info


# -- 3.-4. designed multisines -------------------------------------------------------------------------
def _amplitudes(lines: list[np.ndarray], M: np.ndarray, D: np.ndarray | None, s: LongSettings) -> list[np.ndarray]:
    """Force per line (N, N, N m) for the velocity targets (module doc) on the diagonal model."""
    out = []
    for j, w in enumerate(lines):
        if not w.size:
            out.append(np.zeros(0))
            continue
        Z = np.abs(1j * w * M[j, j] + (D[j, j] if D is not None else 0.0))
        v = s.velocity[j] * math.sqrt(2.0 / w.size) * np.ones(w.size)
        if j == 2:
            v = np.minimum(v, math.radians(s.heading) * math.sqrt(2.0 / w.size) * w)
        out.append(v * Z)
    return out


def _excitation(lines, amps, T: float, n: int, seed: int, cap: Capacity, s: LongSettings) -> np.ndarray:
    crest = (lambda x: float(np.max(cap.reach(x)))) if cap.limited else None
    x = multisine_lines(lines, amps, T, n, seed, crest=crest)
    if cap.limited:
        peak = float(np.max(cap.reach(x)))
        if peak > s.reach:
            x *= s.reach / peak
    return x


def _fit(sig: LowFrequencySignals, est: slice, val: slice, s: LongSettings, grid_size: int = 10
         ) -> tuple[LowFrequencyFit, dict]:
    """The fit with the delivered force, or with the actuator lag of the smallest held-out error
    (one-step, over a decimated sample: the lag shows in the phase, which the free run's error,
    dominated by the environment's slow forces, hardly sees)."""
    if sig.delivered or s.max_actuator_tc <= 0:
        return fit_low_frequency(sig, est), {}

    def err(tc: float) -> float:
        q = explained(fit_low_frequency(sig, est, tc), sig, val)
        return float(np.mean(q["one_step_rel"]))
    grid = [0.0] + list(np.geomspace(0.05, s.max_actuator_tc, grid_size))
    errors = [err(tc) for tc in grid]
    i = int(np.argmin(errors))
    tc = grid[i]
    if 0 < i < len(grid) - 1:
        from scipy.optimize import minimize_scalar
        r = minimize_scalar(err, bounds=(grid[i - 1], grid[i + 1]), method="bounded", options={"xatol": 1e-3})
        if r.fun < errors[i]:
            tc = float(r.x)
    e = err(tc)
    if tc > 0 and e > 0.9 * errors[0]:
        return fit_low_frequency(sig, est), {"none": errors[0], "best_lag": e, "best_lag_tc": tc}
    return fit_low_frequency(sig, est, tc), ({"none": errors[0], "lag": e} if tc > 0 else {"none": errors[0]})


def run_long(rig: PlantRig, nu0: np.ndarray, s: LongSettings, where: str, cap: Capacity) -> LongResult:
    """The long experiment of the module doc on a started rig at rest."""
    from cosim.vessel.identification.fit import entrywise_error
    if np.any(np.asarray(nu0) != 0.0):
        raise _error(f"{where}: the long experiment identifies a vessel at rest only (it runs open loop, "
                     "without a hold loop that a sea would bias); give --at 0,0,0")
    T = rig.T
    pose = rig.pose_only
    producible = cap.producible
    if not any(producible):
        raise _error(f"{where}: surge does not respond: the thrusters give no force in any DOF (their capacity: "
                     f"X {cap.upper[0]:.3g} N, Y {cap.upper[1]:.3g} N, N {cap.upper[2]:.3g} N m); check the mapping "
                     "of the thrusters")
    bound = np.array([10.0, 10.0, 1.0]) * np.maximum(np.asarray(s.velocity) / np.array([0.2, 0.2, 0.005]), 1.0)
    rec = _Recorder(rig, where, bound)
    notes: list[str] = []
    rig.differencing = False          # its velocities are not read here
    try:
        return _run(rec, s, cap, producible, pose, T, notes, entrywise_error)
    except _Diverged as e:
        raise _error(str(e)) from None
    finally:
        rig.differencing = True


def _run(rec: _Recorder, s: LongSettings, cap: Capacity, producible, pose: bool, T: float, notes: list[str],
         entrywise_error) -> LongResult:
    # 1. quiet
    n_quiet = max(1, int(round(s.quiet / T)))
    rec.run(np.zeros((n_quiet, 3)), "the quiet record")
    w = _motion(rec, pose)
    sea = wave_band(w, T)
    cutoff = float(sea["cutoff"])
    # filtered on its own: the zero-phase filter of the whole record would spread the probes'
    # response back into the quiet record's end; its own ends are left out of the probe's statistic
    lf_q = lowpass(w, cutoff, T)
    # the first quarter, where the vessel starts to drift and the sea's motion builds up, is no
    # sample of the motion the probes will meet
    edge = max(int(round(EDGE / (cutoff * T))), lf_q.shape[0] // 4)
    lf_quiet = lf_q[edge:max(edge + 1, lf_q.shape[0] - int(round(EDGE / (cutoff * T))))]
    quiet_info = {"seconds": rec.k * T, "wave_peak": sea["peak"], "wave_edge": sea["edge"], "cutoff": cutoff,
                  "lf_rms": np.std(lf_q, axis=0).tolist(),
                  "wave_rms": band_rms(w, cutoff, 3.0 * (sea["peak"] or cutoff), T).tolist() if sea["peak"] else [0.0] * 3,
                  "drift": (lf_q[-1] - lf_q[0]).tolist(),
                  "moves": bool(np.any(np.abs(w - w[0]) > 1e-9 * (1.0 + np.abs(w[0]))))}
    top = 0.6 * cutoff
    # 2. probe
    B_r, probe = _probe(rec, s, cap, cutoff, lf_quiet, pose, producible, sea["peak"] is not None)
    cols = [j for j in range(3) if producible[j]]
    # the rough inertia per DOF (the sign and the mirrored halves were checked per DOF; couplings
    # and a mass matrix come from the fit): what the scale record's amplitudes are designed on
    M_r = np.diag([1.0 / B_r[j, j] if producible[j] else 0.0 for j in range(3)])
    probe["M_rough_diag"] = np.diag(M_r).tolist()
    # 3. scale
    d_max = max(probe["durations"])
    P1 = _pow2(max(s.scale_period, 40.0 * d_max), s.max_period)
    bands = [(2 * math.pi / P1, top) if producible[j] else None for j in range(3)]
    lines1 = log_lines(P1, bands, s.lines)
    amps1 = _amplitudes(lines1, M_r, None, s)
    n1 = int(round(P1 / T))
    a1, b1 = rec.run(_excitation(lines1, amps1, T, n1, 11, cap, s), "the scale record")
    sig = rec.signals(cutoff, producible, pose)
    trim = 3.0 / cutoff
    fit1, _ = _fit(sig, sig.window(a1, b1, trim), sig.window(a1, b1, trim), s, 4)
    M1, D1, _E1 = _pair(fit1, rec.where, producible)
    tau = np.array([M1[j, j] / D1[j, j] if D1[j, j] > 0 else math.inf for j in range(3)])
    finite = [tau[j] for j in cols if math.isfinite(tau[j])]
    tmax = max(finite) if finite else s.max_period / (2 * math.pi * s.coverage)
    P = _pow2(max(P1, 2 * math.pi * s.coverage * tmax), s.max_period)
    if 2 * math.pi * s.coverage * tmax > s.max_period:
        notes.append(f"the slowest DOF's time constant ({tmax:.3g} s) asks for a period of "
                     f"{2 * math.pi * s.coverage * tmax:.0f} s; the records are {P:.0f} s (max_period)")
    bands = []
    for j in range(3):
        if not producible[j]:
            bands.append(None)
            continue
        lo = 1.0 / (s.coverage * tau[j]) if math.isfinite(tau[j]) else 2 * math.pi / P
        lo = min(max(lo, 2 * math.pi / P), 0.5 * top)
        bands.append((lo, top))
    lines = log_lines(P, bands, s.lines)
    amps = _amplitudes(lines, M1, D1, s)
    n = int(round(P / T))
    # 4. records: estimation, then held out (other phases)
    ea, eb = rec.run(_excitation(lines, amps, T, n, 21, cap, s), "the estimation record")
    va, vb = rec.run(_excitation(lines, amps, T, n, 22, cap, s), "the held-out record")
    # a little more after the held-out record, so that its end is not the filter's
    rec.run(np.zeros((int(round(trim / T)), 3)), "the end of the experiment")
    sig = rec.signals(cutoff, producible, pose)
    est, val = sig.window(ea, eb, trim), sig.window(va, vb, 0.0)
    fit, lag_errors = _fit(sig, est, val, s)
    M, D, E = _pair(fit, rec.where, producible)
    refit = fit_low_frequency(sig, val, fit.actuator_tc)
    try:
        Mv, Dv, _ = _pair(refit, rec.where, producible)
        consistency = max(entrywise_error(Mv, M), entrywise_error(Dv, D))
    except Exception:
        consistency = math.inf
    if not all(producible):
        free = [DOF_NAMES[j] for j in range(3) if not producible[j]]
        notes.append(f"{', '.join(free)}: the thrusters cannot push it, so its response to its own force is not "
                     "identified: the design model reproduces what was identified (the response of every DOF to "
                     "the forces the thrusters make, and the damping and coupling of all three), and its "
                     f"{'/'.join(free)} mass is set to the surge mass (a lower bound: a hull's sway added mass exceeds "
                     "its surge added mass), which changes nothing the controllers use when that DOF is left free")
    strict = explained(fit, sig, val)
    q = explained(fit, sig, val, refit_environment=True)
    q["explained_strict"] = strict["explained"]
    q["producible"] = list(producible)
    # the motion the model does not explain: between omega_c and the top of the wave band
    raw = sig.w_raw[va:vb]
    wave_top = 3.0 * sea["peak"] if sea["peak"] else 0.0
    wave = band_rms(raw, cutoff, wave_top, T) if wave_top else np.zeros(3)
    lf_var = q["signal"] ** 2
    total = lf_var + wave ** 2
    q["wave_rms"] = wave
    q["lf_share"] = np.where(total > 0, lf_var / np.where(total > 0, total, 1.0), 1.0)
    q["explained_total"] = q["explained"] * q["lf_share"]
    a_all = rec.arrays()
    if a_all.get("eta") is not None:
        eta = np.array(a_all["eta"], float)[va:vb + 1]
        eta[:, 2] = np.unwrap(eta[:, 2])
        q["pose_wave_rms"] = np.sqrt(np.mean((eta - lowpass(eta, cutoff, T)) ** 2, axis=0))
    f0 = E @ sig.z[est].mean(axis=0)          # E is M E_c here: N per regressor
    ex = np.asarray(a_all["applied"])[ea:eb]
    if rec.saturated:
        notes.append(f"a thruster was at its limit in {rec.saturated} samples ({rec.saturated * T:.1f} s) of the "
                     "experiment (the allocation then gave its share to the others, or less force: the fit uses "
                     + ("the force delivered)" if rec.layout.get("delivered") is not None else "the force allocated)"))
    if consistency > 0.1:
        why = ("the environment's forces below the cutoff are not small against the excitation, or the plant is "
               "not linear over it" if quiet_info["moves"] else "the plant is not linear over this excitation")
        notes.append(f"(M_hat, D_hat) fitted on the held-out record differ from the estimation's by {consistency:.1%} "
                     f"(entry-wise): {why}")
    design = {"cutoff": cutoff, "top": top, "scale_period": P1, "period": P, "time_constants": tau.tolist(),
              "lines": [x.tolist() for x in lines], "line_forces": [x.tolist() for x in amps],
              "sample_time": sig.T_d, "delivered": sig.delivered, "pose": pose,
              "excitation_peak_reach": float(np.max(cap.reach(ex))) if cap.limited else None}
    records = {"quiet": (0, n_quiet), "scale": (a1, b1), "estimation": (ea, eb), "validation": (va, vb)}
    return LongResult(fit, M, D, f0, sig, est, val, q, quiet_info, probe, design,
                      np.sqrt(np.mean((ex - ex.mean(axis=0)) ** 2, axis=0)),
                      np.sqrt(np.mean((sig.w[est] - sig.w[est].mean(axis=0)) ** 2, axis=0)),
                      consistency, (M1, D1), records, lag_errors, notes)


def _pow2(x: float, top: float) -> float:
    return float(min(2.0 ** math.ceil(math.log2(max(x, 1.0))), max(top, 1.0)))


def complete_inverse_mass(B: np.ndarray, producible) -> np.ndarray:
    """M^-1 from its identified columns (the DOFs the thrusters push) for an underactuated vessel.

    With M symmetric, the rows of the free DOF F in the identified columns S give its column off
    the diagonal; the one number left, (M^-1)_FF = theta, is never excited. Any theta above
    theta_min = (M^-1)_FS ((M^-1)_SS)^-1 (M^-1)_SF gives a positive definite M with M_FF =
    1 / (theta - theta_min) (the Schur complement), and the same A_c = -M^-1 D and (M^-1)_S, which
    is all a controller that leaves F free uses. theta is chosen for M_FF = M_00 (the surge mass,
    1 / (M^-1)_00 when surge is decoupled): a lower bound of a hull's sway mass.
    """
    cols = [j for j in range(3) if producible[j]]
    free = [j for j in range(3) if not producible[j]]
    Bi = np.array(B, float)
    if not free:
        return Bi
    if len(free) > 1:
        raise np.linalg.LinAlgError("more than one DOF without force")
    f = free[0]
    Bi[cols, f] = Bi[f, cols]
    S = Bi[np.ix_(cols, cols)]
    theta_min = float(Bi[f, cols] @ np.linalg.solve(S, Bi[cols, f]))
    ref = [j for j in cols if j != 2] or cols
    target = 1.0 / max(abs(float(Bi[ref[0], ref[0]])), 1e-300)
    Bi[f, f] = theta_min + 1.0 / target
    return Bi


def _pair(fit: LowFrequencyFit, where: str, producible=(True, True, True)) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    try:
        Bi = complete_inverse_mass(fit.B, producible)
        M = np.linalg.inv(Bi)
        return M, -M @ fit.A, M @ fit.E
    except np.linalg.LinAlgError:
        raise _error(f"{where}: the fit has no inverse input matrix (a DOF whose force moved nothing)") from None
