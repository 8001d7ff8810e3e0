"""The identification experiment at one operating point, designed on the plant as it answers.

Co-simulation FMUs from other tools rarely let their state be saved and restored, so nothing here
needs it: one continuous experiment per operating point nu0, in five phases.

1. **Probe** (at rest): a short force doublet per DOF (+a for 0.05 s, -a for 0.05 s) whose
   amplitude starts at 1 N (1 N m) and grows 100-fold until the DOF's velocity moves clearly
   above the plant's numerical floor. The responses give a rough input matrix, hence a rough
   mass matrix M_r = T B_r^-1, and say whether every DOF responds at all: a DOF that does not
   move even at the largest amplitude the thrusters allow is an :class:`IdentificationError`
   naming the DOF, the amplitude and the time.
2. **Approach**: a hold loop (proportional-integral on nu with the rough mass matrix, time
   constant ``hold_time_constant``) follows a ramp from rest to nu0 and settles there. The hold
   loop stays on for the rest of the experiment, so a vessel that is directionally unstable at
   speed (our F2 above about 1 m/s) is held at its operating point too; its integrator finds the
   force that holds nu0.
3. **Scaling**: one period of the multisine (:mod:`~cosim.vessel.identification.excitation`)
   added to the hold loop's force, then each DOF's force amplitude is rescaled so that its
   velocity excursion has the RMS ``target`` (small: the linear range).
4. **Records**: an estimation period and a held-out validation period with other phases; a
   thruster at its limit during a record halves the amplitudes and repeats it.
5. **Linear range**: a second estimation period at twice the amplitudes. When the two fits
   disagree by more than ``linearity_tol`` (entry-wise, relative to the largest entry of M_hat
   and of D_hat), the plant is not linear over that range: the amplitudes are halved and the
   records repeated (at most ``max_halvings`` times); the report states the disagreement that
   remained.

At every sample the experiment checks that the velocities stay finite and within bounds around
their reference; leaving them is an :class:`IdentificationError` naming the DOF, its value, the
time and the excitation amplitudes.

**Short or long.** This is the *short* experiment, designed on the paper's 125 kg hull in calm
water. A vessel it does not suit gets the *long* one (:mod:`~cosim.vessel.identification.long`:
minutes of excitation below the wave band, open loop, a probe a wave cannot fool, a fit that
separates the environment's forces): with ``experiment = "auto"`` (the default) when the plant
moves on its own in the first second without excitation (a sea, a current, noisy sensors), when
the short excitation would need more than the thrusters' capacity to reach its velocity targets
(or saturates them in every record), or when its actuators lag so much that the short band would
have to be excited below its lowest line. ``"short"`` and ``"long"`` choose one.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from cosim.core.values import step_count
from cosim.vessel.identification.errors import IdentificationError
from cosim.vessel.identification.excitation import MultisineDesign, multisine
from cosim.vessel.identification.fit import (
    DiscreteFit,
    continuous_pair,
    entrywise_error,
    fit_pose,
    fit_velocity,
    prediction_errors,
    velocities_from_pose,
)
from cosim.vessel.identification.long import LongResult, LongSettings, run_long
from cosim.vessel.identification.rig import PlantRig

__all__ = ["IdentificationError", "IdentificationSettings", "Record", "PointExperiment", "run_point", "EXPERIMENTS"]

#: the experiments (module doc): ``auto`` chooses
EXPERIMENTS = ("auto", "short", "long")
#: the short experiment's quiet start, s: long enough to see a plant move on its own
QUIET_START = 1.0

DOF_NAMES = ("surge", "sway", "yaw")
_NU_UNITS = ("m/s", "m/s", "rad/s")
_TAU_UNITS = ("N", "N", "N m")
_NU_SYMBOLS = ("u", "v", "r")


@dataclass(frozen=True)
class IdentificationSettings:
    """How :func:`run_point` experiments (docs/design_models.md, "identify").

    Attributes
    ----------
    T : float
        Sampling time, s.
    target : 3 floats
        RMS velocity excursion per DOF the excitation aims at (m/s, m/s, rad/s): small enough for
        the linear range, large against numerical noise. Halved by the linear-range check.
    design : MultisineDesign
        Frequency grid of the excitation (period, band).
    hold_time_constant : float
        Time constant of the hold loop, s (its gains: M_r / hold_time_constant); divided by 3 and
        the point tried again when the plant leaves its bounds (an unstable plant at speed).
    settle : float
        Time the hold loop settles at nu0 before the records, s.
    linearity_tol : float
        Largest accepted change of (M_hat, D_hat) when the amplitudes double (entry-wise relative).
    max_halvings : int
        How often the linear-range check may halve the amplitudes.
    max_actuator_tc : float
        Largest actuator time constant a velocity fit may assume, s (0: none); the one with the
        smallest held-out one-step error is taken, and 0 when that is as good.
    seed : int
        Phases of the multisines.
    experiment : str
        ``auto``, ``short`` or ``long`` (module doc).
    long : LongSettings
        The long experiment's design.
    """

    T: float = 0.01
    target: tuple[float, float, float] = (0.01, 0.01, 0.01)
    design: MultisineDesign = field(default_factory=MultisineDesign)
    hold_time_constant: float = 0.5
    settle: float = 2.0
    linearity_tol: float = 0.005
    max_halvings: int = 3
    max_actuator_tc: float = 1.0
    seed: int = 0
    experiment: str = "auto"
    long: LongSettings = field(default_factory=LongSettings)


@dataclass
class Record:
    """One record: nu (n + 1, 3), tau (n, 3) and pose (n + 1, 3) or None, from time t0."""

    t0: float
    nu: np.ndarray
    tau: np.ndarray
    eta: np.ndarray | None
    saturated: bool

    def pose(self) -> np.ndarray:
        """The pose record (n + 1, 3); a record of velocities only has none (ValueError)."""
        if self.eta is None:
            raise ValueError("this record has no pose: the plant's velocities were recorded, not its pose")
        return self.eta


@dataclass
class PointExperiment:
    """What :func:`run_point` measured and fitted at one operating point."""

    nu0: np.ndarray
    estimation: Record
    validation: Record
    fit: DiscreteFit
    M: np.ndarray
    D: np.ndarray
    f0: np.ndarray
    logm_imag: float
    force_rms: np.ndarray            #: excitation force RMS per DOF, N, N, N m
    velocity_rms: np.ndarray         #: response RMS per DOF in the estimation record
    linearity: float                 #: change of (M, D) at twice the amplitude (relative)
    halvings: int
    probe: dict
    hold_force: np.ndarray           #: mean force over the estimation record, N, N, N m
    quality: dict                    #: :func:`~cosim.vessel.identification.fit.prediction_errors` on validation
    lag_errors: dict[str, float]     #: held-out one-step error (mean relative) without and with the actuator lag
    notes: list[str] = field(default_factory=list)
    design: str = "short"            #: the experiment that ran: ``short`` or ``long``
    long: LongResult | None = None   #: the long experiment's records and figures


class _Hold:
    """PI hold loop tau = tau_i + K_p (nu_ref - nu), tau_i += (T / T_i) K_p (nu_ref - nu)."""

    def __init__(self, M_r: np.ndarray, tc: float, T: float):
        Kp = M_r / tc
        self.K = tuple(tuple(float(x) for x in row) for row in Kp)
        self.ki = T / (4.0 * tc)          # integral time 4 tc: well damped
        self.i = [0.0, 0.0, 0.0]

    def force(self, ref, nu) -> tuple[float, float, float]:
        e0, e1, e2 = ref[0] - nu[0], ref[1] - nu[1], ref[2] - nu[2]
        (a, b, c), (d, e, f), (g, h, k) = self.K
        p0, p1, p2 = a * e0 + b * e1 + c * e2, d * e0 + e * e1 + f * e2, g * e0 + h * e1 + k * e2
        i = self.i
        ki = self.ki
        i[0] += ki * p0
        i[1] += ki * p1
        i[2] += ki * p2
        return (i[0] + p0, i[1] + p1, i[2] + p2)


def _fmt3(x, units) -> str:
    return ", ".join(f"{n} {v:.3g} {u}" for n, v, u in zip(("X", "Y", "N"), x, units))


class _Runner:
    """Steps the rig, records, and guards every sample (see the module doc)."""

    def __init__(self, rig: PlantRig, settings: IdentificationSettings, where: str):
        self.rig, self.s, self.where = rig, settings, where
        self.amplitude = np.zeros(3)
        self.capacity = rig.capacity()

    def run(self, n: int, ref: np.ndarray | None, hold: _Hold | None, excitation: np.ndarray | None,
            bound: np.ndarray, what: str) -> Record:
        rig = self.rig
        nu = np.empty((n + 1, 3))
        tau = np.empty((n, 3))
        eta = np.empty((n + 1, 3)) if rig.has_pose else None
        t0 = rig.time
        x = rig.nu()
        nu[0] = x
        if eta is not None:
            eta[0] = rig.eta()
        sat = False
        zero = (0.0, 0.0, 0.0)
        for k in range(n):
            r = ref[k] if ref is not None else zero
            X, Y, N = hold.force(r, x) if hold is not None else zero
            if excitation is not None:
                e = excitation[k]
                X, Y, N = X + e[0], Y + e[1], N + e[2]
            rig.step(X, Y, N)
            tau[k] = (X, Y, N)
            x = rig.nu()
            nu[k + 1] = x
            if eta is not None:
                eta[k + 1] = rig.eta()
            sat = sat or rig.saturated()
            self._guard(x, r, bound, what)
        return Record(t0, nu, tau, eta, sat)

    def _guard(self, x, ref, bound, what: str) -> None:
        for j in range(3):
            v = x[j]
            if not (math.isfinite(v) and abs(v - ref[j]) <= bound[j]):
                a = ("no excitation" if not np.any(self.amplitude)
                     else "excitation RMS " + _fmt3(self.amplitude, _TAU_UNITS))
                raise _Diverged(
                    f"{self.where}: the experiment diverged during {what}: {DOF_NAMES[j]} {_NU_SYMBOLS[j]} = "
                    f"{v:.4g} {_NU_UNITS[j]} (reference {ref[j]:.4g}) at t = {self.rig.time:.2f} s with {a}; "
                    "the plant is unstable here beyond what the hold loop holds, or not a vessel at this point")


def _probe(runner: _Runner, settings: IdentificationSettings) -> tuple[np.ndarray, dict]:
    """Phase 1: doublets per DOF at rest -> rough B (3 x 3) and the probe's amplitudes."""
    rig, T = runner.rig, settings.T
    m = max(2, int(round(0.05 / T)))
    quiet = runner.run(max(m, int(round(QUIET_START / T))), None, None, None, np.full(3, np.inf), "the quiet start")
    noise = np.max(np.abs(quiet.nu - quiet.nu[0]), axis=0)
    numerical = 1e-9 * (1.0 + np.abs(quiet.nu[-1]))
    if settings.experiment == "auto":
        erratic = _erratic(quiet.nu)
        if erratic is not None:
            j, res = erratic
            raise _Unsuited(f"the plant moves on its own (waves, gusts, noisy sensors): {_NU_SYMBOLS[j]}"
                            + (" (from the pose)" if rig.pose_only else "")
                            + f" changed by {noise[j]:.3g} {_NU_UNITS[j]} in the first {QUIET_START:g} s without "
                            f"excitation, {res:.2g} of it as no constant force would move it")
    floor = np.maximum(numerical, 100.0 * noise)
    B = np.zeros((3, 3))
    amplitudes = np.zeros(3)
    probe_start = rig.time
    for j in range(3):
        a = 1.0
        while True:
            doublet = np.zeros((3 * m, 3))
            doublet[:m, j] = a
            doublet[m:2 * m, j] = -a
            t_on = rig.time
            runner.amplitude = np.eye(3)[j] * a
            rec = runner.run(3 * m, None, None, doublet, np.full(3, np.inf), f"the {DOF_NAMES[j]} probe")
            runner.amplitude = np.zeros(3)
            moved = float(np.max(np.abs(rec.nu[:, j] - rec.nu[0, j])))
            if rec.saturated and moved < floor[j]:
                raise IdentificationError(
                    f"{runner.where}: {DOF_NAMES[j]} does not respond: a doublet of {a:.3g} {_TAU_UNITS[j]} from "
                    f"t = {t_on:.2f} s to {t_on + 2 * m * T:.2f} s saturates the thrusters and moves "
                    f"{_NU_SYMBOLS[j]} by {moved:.3g} {_NU_UNITS[j]}; check the mapping of the thrusters")
            if moved >= floor[j] and not rec.saturated:
                break
            if rec.saturated:
                a /= 4.0
                continue
            if a >= 1e9:
                raise IdentificationError(
                    f"{runner.where}: {DOF_NAMES[j]} does not respond: a doublet of {a:.3g} {_TAU_UNITS[j]} "
                    f"from t = {t_on:.2f} s to {t_on + 2 * m * T:.2f} s moved {_NU_SYMBOLS[j]} by {moved:.3g} "
                    f"{_NU_UNITS[j]} (below {floor[j]:.2g}); check that the mapping connects tau_{'XYN'[j]} "
                    "(or the thrusters) to the FMU")
            a *= 100.0
        # the first half of the doublet: the velocity change over m samples of force a
        B[:, j] = (rec.nu[m] - rec.nu[0]) / (m * a)
        amplitudes[j] = a
        # let it coast back a little (the doublet leaves it near where it started)
        runner.run(m, None, None, None, np.full(3, np.inf), "the probe's pause")
    # what the doublets found must be a vessel: T B^-1 is then a mass matrix, whose symmetric part is
    # positive definite. A DOF that the actuators cannot produce (a sway command that only turns the
    # vessel, as with a bow thruster that delivers nothing) breaks that; it is the DOF with the
    # largest share in the offending direction (scaled by the diagonal, so kg and kg m^2 compare).
    S = 0.5 * (np.linalg.pinv(B) + np.linalg.pinv(B).T)
    d = np.sqrt(np.maximum(np.abs(np.diag(S)), 1e-300))
    w, V = np.linalg.eigh(S / np.outer(d, d))
    if w[0] <= 0.0:
        j = int(np.argmax(np.abs(V[:, 0])))
        raise IdentificationError(
            f"{runner.where}: {DOF_NAMES[j]} does not respond on its own: doublets of "
            f"{_fmt3(amplitudes, _TAU_UNITS)} (from t = {probe_start:.2f} s) move the vessel as no mass matrix "
            f"would; the thrusters (or the mapping of tau_{'XYN'[j]}) cannot produce {DOF_NAMES[j]}")
    return B, {"amplitudes": amplitudes.tolist(), "floor": floor.tolist(), "B_rough": B.tolist()}


def _erratic(nu: np.ndarray) -> tuple[int, float] | None:
    """Whether a record without excitation shows motion the short experiment cannot work against.

    A constant force (the matrix plant's f0, a current at a steady heading) moves a linear vessel
    as nu(k+1) = Phi nu(k) + gamma exactly, so such a record is fitted by that regression to the
    round-off; waves, gusts and a noisy pose leave a residual (at sea, over one second: 1e-5 of the
    motion with the velocities measured, the size of the motion from a noisy pose). Returns (DOF,
    share of its range not fitted) where the residual exceeds 1e-7 of the motion's range (and the
    round-off), None otherwise.
    """
    X = np.hstack([nu[:-1], np.ones((nu.shape[0] - 1, 1))])
    theta = np.linalg.lstsq(X, nu[1:], rcond=None)[0]
    res = np.max(np.abs(nu[1:] - X @ theta), axis=0)
    span = np.ptp(nu, axis=0)
    bad = res > 1e-7 * span + 1e-12 * (1.0 + np.max(np.abs(nu), axis=0))
    if not np.any(bad):
        return None
    j = int(np.argmax(np.where(bad, res / np.where(span > 0, span, 1.0), -1.0)))
    return j, float(res[j] / span[j]) if span[j] > 0 else 1.0


def _ramp(x0: np.ndarray, x1: np.ndarray, n: int) -> np.ndarray:
    s = np.minimum(1.0, np.arange(1, n + 1) / max(1, n))
    return x0[None, :] + s[:, None] * (x1 - x0)[None, :]


def _records(runner: _Runner, hold: _Hold, nu0: np.ndarray, base: dict[str, np.ndarray], a: np.ndarray,
             bound: np.ndarray, kinds: tuple[str, ...]) -> dict[str, Record]:
    ref = np.tile(nu0, (base["est"].shape[0], 1))
    out = {}
    runner.amplitude = a
    for kind in kinds:
        scale = 2.0 if kind == "est2" else 1.0
        src = base["val"] if kind == "val" else base["est"]
        out[kind] = runner.run(src.shape[0], ref, hold, src * (scale * a), scale * bound,
                               {"est": "the estimation record", "val": "the validation record",
                                "est2": "the linear-range record"}[kind])
    runner.amplitude = np.zeros(3)
    return out


def _fit(rec: Record, T: float, pose: bool, actuator_tc: float) -> DiscreteFit:
    return fit_pose(rec.pose(), rec.tau, T) if pose else fit_velocity(rec.nu, rec.tau, actuator_tc, T)


def _quality(fit: DiscreteFit, rec: Record, T: float, pose: bool) -> dict:
    """Held-out fit quality; for a pose fit on the velocities the pose and the model imply."""
    if pose:
        nu = velocities_from_pose(fit, rec.pose(), rec.tau, T)
        return prediction_errors(fit, nu, rec.tau[:-1], T)
    return prediction_errors(fit, rec.nu, rec.tau, T)


def _choose_actuator(est: Record, val: Record, settings: IdentificationSettings) -> tuple[float, dict[str, float]]:
    """The actuator time constant (s) with the smallest held-out one-step error; 0 unless it helps by 10 %."""
    from scipy.optimize import minimize_scalar
    T = settings.T

    def err(tc: float) -> float:
        q = prediction_errors(fit_velocity(est.nu, est.tau, tc, T), val.nu, val.tau, T, free_run=False)
        return float(np.mean(q["one_step_rel"]))

    e0 = err(0.0)
    if e0 < 1e-6 or settings.max_actuator_tc <= 0:     # a plant without actuator dynamics
        return 0.0, {"none": e0}
    grid = np.geomspace(T / 4, settings.max_actuator_tc, 12)
    errors = [err(tc) for tc in grid]
    i = int(np.argmin(errors))
    lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
    best = minimize_scalar(err, bounds=(lo, hi), method="bounded", options={"xatol": 1e-4})
    tc, e = (float(best.x), float(best.fun)) if best.fun < errors[i] else (float(grid[i]), errors[i])
    if e > 0.9 * e0:
        return 0.0, {"none": e0, "best_lag": e, "best_lag_tc": tc}
    return tc, {"none": e0, "lag": e}


def _change(M1, D1, M2, D2) -> float:
    return max(entrywise_error(M1, M2), entrywise_error(D1, D2))


class _Diverged(IdentificationError):
    """The guard's error: the experiment left its bounds (the hold loop may be too slow)."""


class _Unsuited(IdentificationError):
    """The short experiment does not suit the plant (module doc): ``auto`` runs the long one."""


@dataclass
class _Excited:
    records: dict[str, Record]
    fit: DiscreteFit
    pair: tuple[np.ndarray, np.ndarray, np.ndarray, float]
    amplitude: np.ndarray
    change: float
    halvings: int
    actuator_tc: float
    lag_errors: dict[str, float]


def _excite(runner: _Runner, hold: _Hold, nu0: np.ndarray, design: MultisineDesign, M_r: np.ndarray,
            settings: IdentificationSettings) -> _Excited:
    """Phases 3-5 with the multisines of ``design``."""
    T, rig, where = settings.T, runner.rig, runner.where
    target = np.asarray(settings.target, float)
    n = int(round(design.period / T))
    base = {"est": multisine(design, T, n, settings.seed), "val": multisine(design, T, n, settings.seed + 1)}
    # 3. scaling: one period at a first guess (inertia-dominated response), then to the target RMS
    omega = np.concatenate(design.lines(T))
    a = target * np.abs(np.diag(M_r)) * math.sqrt(float(np.mean(omega ** 2)))
    # a first guess far beyond the thrusters (a heavy vessel, or actuators so slow that the probe
    # saw a fraction of its force): no scaling run at that amplitude
    _check_capacity(runner, base["est"] * a, a, settings, 100.0)
    bound = np.maximum(40.0 * target, 0.05 * np.abs(nu0))
    for _ in range(2):
        runner.amplitude = a
        rec = runner.run(n, np.tile(nu0, (n, 1)), hold, base["est"] * a, 10 * bound, "the amplitude scaling")
        rms = np.sqrt(np.mean((rec.nu - rec.nu.mean(axis=0)) ** 2, axis=0))
        a = a * np.clip(target / np.where(rms > 0, rms, target), 0.01, 100.0)
    _check_capacity(runner, base["est"] * a, a, settings, 1.0)
    # 4.-5. records and the linear range
    halvings = 0
    pose = rig.pose_only
    while True:
        recs = _records(runner, hold, nu0, base, a, bound, ("est", "val", "est2"))
        if recs["est2"].saturated or recs["est"].saturated or recs["val"].saturated:
            if halvings >= settings.max_halvings + 3:
                cls = _Unsuited if settings.experiment == "auto" else IdentificationError
                raise cls(f"{where}: the thrusters saturate even at excitation RMS "
                          f"{_fmt3(a, _TAU_UNITS)} (t = {rig.time:.2f} s)")
            a, bound, halvings = a / 2, bound / 2, halvings + 1
            continue
        tc, lag_errors = (0.0, {}) if pose else _choose_actuator(recs["est"], recs["val"], settings)
        fit = _fit(recs["est"], T, pose, tc)
        pair = continuous_pair(fit, T)
        M2, D2, _f2, _i2 = continuous_pair(_fit(recs["est2"], T, pose, tc), T)
        change = _change(pair[0], pair[1], M2, D2)
        if change <= settings.linearity_tol or halvings >= settings.max_halvings:
            return _Excited(recs, fit, pair, a, change, halvings, tc, lag_errors)
        a, bound, halvings = a / 2, bound / 2, halvings + 1


def _check_capacity(runner: _Runner, excitation: np.ndarray, a: np.ndarray, settings: IdentificationSettings,
                    limit: float) -> None:
    """``auto``: the short excitation must stay within ``limit`` times the thrusters' capacity."""
    cap = runner.capacity
    if settings.experiment != "auto" or cap is None or not cap.limited:
        return
    peak = float(np.max(cap.reach(excitation)))
    if peak > limit:
        raise _Unsuited(f"the short excitation would need {peak:.3g} times the thrusters' capacity (excitation RMS "
                        f"{_fmt3(a, _TAU_UNITS)}) to reach its velocity targets")


def _attempt(rig: PlantRig, nu0: np.ndarray, settings: IdentificationSettings, where: str,
             hold_tc: float) -> PointExperiment:
    T = settings.T
    runner = _Runner(rig, settings, where)
    if settings.experiment == "auto" and not all(runner.capacity.producible):
        lacking = ", ".join(n for n, ok in zip(DOF_NAMES, runner.capacity.producible) if not ok)
        raise _Unsuited(f"the thrusters cannot push {lacking}, which the short experiment excites")
    B_r, probe = _probe(runner, settings)
    M_r = T * np.linalg.inv(B_r)
    hold = _Hold(M_r, hold_tc, T)

    # 2. approach and settle
    x = np.asarray(rig.nu())
    far = np.abs(nu0 - x)
    # 1 m/s, 0.5 m/s and 0.2 rad/s per second at most
    n_ramp = step_count(max(1.0, float(np.max(far / np.array([1.0, 0.5, 0.2])))), T,
                        f"{where}: the approach to the operating point")
    n_settle = int(round(settings.settle / T))
    bound_drive = 0.5 * np.abs(nu0) + np.array([0.5, 0.5, 0.2])
    runner.run(n_ramp, _ramp(x, nu0, n_ramp), hold, None, bound_drive, "the approach to the operating point")
    runner.run(n_settle, np.tile(nu0, (n_settle, 1)), hold, None, bound_drive, "the settling at the operating point")

    ex = _excite(runner, hold, nu0, settings.design, M_r, settings)
    notes: list[str] = []
    if ex.actuator_tc:
        # an actuator lag distorts the high lines most (and a thruster's k n|n| is far from linear
        # when its rpm crosses zero): excite again below the actuator's bandwidth
        band = 0.25 / ex.actuator_tc
        if settings.experiment == "auto" and band < 2.0 * settings.design.f_min:
            raise _Unsuited(f"the plant's actuators lag (time constant {ex.actuator_tc:.3g} s): below their "
                            f"bandwidth ({band:.3g} rad/s) the short band has no line")
        if band < settings.design.f_max:
            design = dataclasses.replace(settings.design, f_max=band, period=max(settings.design.period, 20.48))
            first = ex
            ex = _excite(runner, hold, nu0, design, M_r, settings)
            notes.append(f"the plant's actuators lag (time constant {first.actuator_tc:.3g} s): excited again "
                         f"below {band:.3g} rad/s")
    M, D, f0, imag = ex.pair
    if ex.change > settings.linearity_tol:
        notes.append(f"the plant is not linear over the smallest amplitudes tried: (M_hat, D_hat) change by "
                     f"{ex.change:.2%} when the excitation doubles")
    if imag > 1e-6:
        notes.append(f"the discrete fit is not a zero-order-hold discretisation of a first-order model "
                     f"(matrix logarithm imaginary part {imag:.2g}); the derived M_hat, D_hat are approximate")
    if ex.actuator_tc:
        le = ex.lag_errors
        notes.append(f"fitted with a first-order actuator of time constant {ex.actuator_tc:.3g} s (held-out "
                     f"one-step error {le['lag']:.2%}; without it {le['none']:.2%}); the design model is the "
                     "vessel without its actuator")
    if hold_tc != settings.hold_time_constant:
        notes.append(f"the hold loop needed a time constant of {hold_tc:.3g} s to keep the plant at its "
                     "operating point (it is unstable there)")
    est = ex.records["est"]
    rms = np.sqrt(np.mean((est.nu - est.nu.mean(axis=0)) ** 2, axis=0))
    quality = _quality(ex.fit, ex.records["val"], T, rig.pose_only)
    return PointExperiment(nu0, est, ex.records["val"], ex.fit, M, D, f0, imag, ex.amplitude.copy(), rms,
                           ex.change, ex.halvings, probe, est.tau.mean(axis=0), quality, ex.lag_errors, notes)


def run_point(rig: PlantRig, nu0, settings: IdentificationSettings, where: str) -> PointExperiment:
    """The experiment of the module doc at ``nu0`` (m/s, m/s, rad/s), on a started rig at rest.

    A plant that leaves its bounds under the hold loop is tried again from rest with a hold loop
    three times faster (an unstable vessel at speed needs it), up to three times. With
    ``experiment = "auto"`` a plant the short experiment does not suit gets the long one, from
    rest again (module doc).
    """
    nu0 = np.asarray(nu0, float)
    if settings.experiment == "long":
        return _long(rig, nu0, settings, where, None)
    tc = settings.hold_time_constant
    for attempt in range(4):
        try:
            return _attempt(rig, nu0, settings, where, tc)
        except _Unsuited as why:
            rig.start()
            return _long(rig, nu0, settings, where, str(why))
        except _Diverged:
            if attempt == 3:
                raise
            tc /= 3.0
            rig.start()
    raise AssertionError("unreachable")


def _long(rig: PlantRig, nu0: np.ndarray, settings: IdentificationSettings, where: str,
          why: str | None) -> PointExperiment:
    """The long experiment as a :class:`PointExperiment` (``why``: what made ``auto`` choose it)."""
    res = run_long(rig, nu0, settings.long, where, rig.capacity())
    lay = res.records
    sig = res.signals
    est, val = res.est, res.val
    q = dict(res.quality)
    notes = ([f"the long experiment (for large, slow vessels and seas): {why}"] if why else
             ["the long experiment (asked for)"]) + list(res.notes)
    A, B = res.fit.A, res.fit.B
    fit = DiscreteFit(A, B, np.zeros(3), res.fit.cond, res.fit.actuator_tc)

    def record(key: str, s_: slice) -> Record:
        a, _b = lay[key]
        return Record(a * settings.T, sig.w[s_], sig.force(res.fit.actuator_tc)[s_], None, False)
    return PointExperiment(nu0, record("estimation", est), record("validation", val), fit, res.M, res.D, res.f0, 0.0,
                           res.force_rms, res.velocity_rms, res.consistency, 0, res.probe,
                           sig.force(res.fit.actuator_tc)[est].mean(axis=0), q, res.lag_errors, notes, "long", res)
