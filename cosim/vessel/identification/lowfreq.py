"""The long experiment's fit: a low-frequency linear model of a vessel that waves and noise move.

**Signals**, per sample k of T (held over [t_k, t_k+1) or averaged over it, so that all three
describe the same interval):

* w(k), the mean body velocity over the sample: from the pose, w = J(psi_k+1/2)^T (eta(k+1) -
  eta(k)) / T (:func:`~cosim.vessel.identification.fit.mean_velocity`, the heading unwrapped), or
  from measured velocities, (nu(k) + nu(k+1)) / 2;
* f(k), the force on the hull: the force the thrusters report delivering (the mean of its values
  at t_k and t_k+1), else the applied force (the allocation's, after its limits) through a
  first-order actuator lag of time constant ``tc`` (:func:`~cosim.vessel.identification.fit.actuator_force`);
* z(k), the **environment regressors** 1, cos psi, sin psi: the current acts through the damping,
  D (nu - nu_c) with nu_c = R(psi)^T v_c (docs/sea.md), so D nu_c is exactly a combination of cos
  psi and sin psi for a current constant in NED; the mean wind and wave-drift forces, which vary
  with the heading, are taken to first order by the same terms; a position reference whose bias
  drifts at a constant rate adds a constant to w, hence A times it to the equation, a constant.

**Below the wave band.** One zero-phase low-pass L (a Butterworth filter of order 8 run forward
and backward, ``scipy.signal.sosfiltfilt``; cutoff omega_c below the wave band) is applied to w, f
and z alike. L is linear and time-invariant, so the filtered signals obey the model they come from,

    d/dt Lw = A_c Lw + B_c Lf + E Lz,          M_hat = B_c^-1,  D_hat = -M_hat A_c,

while the wave-frequency motion, the sensors' white noise (which differencing the pose turns into
a velocity noise growing with frequency) and the first-order wave loads are above omega_c and
gone. This is the continuous-time equation-error fit of the state-variable-filter method (Young,
*Automatica* 17(1), 1981; Garnier & Wang, *Identification of Continuous-time Models from Sampled
Data*, Springer 2008); the derivative is the central difference at T of the filtered signal
(error (omega T)^2 / 6, 1e-6 at 0.2 rad/s), and the filtered signals are kept every ``decimate``
samples, which loses nothing below omega_c.

**Instrumental variables.** What the filter keeps of the environment (the slowly varying wave
drift and the wind's gusts, below omega_c like the excitation) is a coloured equation error that
also moves the vessel, so least squares is biased (on the supply vessel in the full sea, 33 % in
the yaw inertia). The instruments are the response of the current estimate to Lf alone,
simulated (a first-order-hold discretisation, exact for a piecewise-linear input), with Lf itself:
correlated with the regressors, not with the environment's forces when the experiment runs open
loop, which the long experiment does. Iterated from the least-squares estimate (the refined
instrumental variable idea of Young, without its prefilter update; Soderstrom & Stoica, *System
Identification*, 1989, ch. 8). The environment regressors are projected out of every signal first
(Frisch-Waugh-Lovell: the estimate of A_c, B_c is the one with them in the regression), their
coefficients E recovered afterwards.

**What it explains** (:func:`explained`): the model run free on a record it was not fitted to,
from the record's first low-frequency velocity, driven by that record's Lf and Lz only; the
share of the low-frequency velocity's variance it reproduces, 1 - var(Lw - w_sim) / var(Lw), per
DOF, and the wave-frequency motion (between omega_c and the top of the wave band) that no
low-frequency model explains, as its share of the motion.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from cosim.vessel.identification.fit import actuator_force, mean_velocity

# scipy.linalg is imported where it is used, as in cosim.vessel.identification.fit

__all__ = ["LowFrequencySignals", "LowFrequencyFit", "fit_low_frequency", "simulate", "explained",
           "lowpass", "band_rms"]

#: order of the Butterworth low-pass (run twice: a zero-phase filter of order 16)
ORDER = 8


def lowpass(x: np.ndarray, cutoff: float, T: float) -> np.ndarray:
    """The zero-phase low-pass L of the module doc along axis 0 (cutoff rad/s, sample time s).

    The record is extended at each end by its mirror image over 6 / omega_c (even padding):
    scipy's default odd extension is anchored at the end sample, which for a velocity differenced
    from a noisy pose is one noisy value (28 m/s of noise at 0.01 s for a 0.2 m position
    reference) that would leak into the first and last minutes.
    """
    # imported here: scipy.signal costs a second to import, and a short experiment never filters
    import scipy.signal
    x = np.asarray(x, float)
    pad = min(x.shape[0] - 1, max(1, int(6.0 / (cutoff * T))))
    return scipy.signal.sosfiltfilt(_butter(ORDER, cutoff, T).copy(), x, axis=0, padtype="even", padlen=pad)


@functools.lru_cache(maxsize=32)
def _butter(order: int, cutoff: float, T: float) -> np.ndarray:
    """The Butterworth low-pass's sections, designed once per cutoff rather than per call (an
    experiment filters with one cutoff some 180 times; a design costs 2.5 ms). Read-only: callers
    pass a copy on (scipy's filter takes a writable buffer)."""
    import scipy.signal
    sos = scipy.signal.butter(order, cutoff, fs=2.0 * math.pi / T, output="sos")
    sos.flags.writeable = False
    return sos


def band_rms(x: np.ndarray, lo: float, hi: float, T: float) -> np.ndarray:
    """RMS per column of the part of ``x`` between ``lo`` and ``hi`` rad/s (zero-phase band-pass)."""
    import scipy.signal
    nyq = math.pi / T
    hi = min(hi, 0.9 * nyq)
    if not lo < hi:
        return np.zeros(np.asarray(x).shape[1])
    sos = scipy.signal.butter(4, (lo, hi), btype="bandpass", fs=2.0 * math.pi / T, output="sos")
    x = np.asarray(x, float)
    y = scipy.signal.sosfiltfilt(sos, x, axis=0, padtype="even", padlen=min(x.shape[0] - 1, max(1, int(6.0 / (lo * T)))))
    return np.sqrt(np.mean(y * y, axis=0))


class LowFrequencySignals:
    """The filtered signals of one continuous experiment (module doc), from which records are sliced.

    Parameters
    ----------
    T : float
        Sample time, s.
    cutoff : float
        omega_c, rad/s.
    nu, eta : (n + 1, 3) arrays
        Velocities and pose at t_0 .. t_n (``eta`` None without a pose); ``pose`` says which one
        w comes from.
    applied : (n, 3) array
        The force applied over each sample (the allocation's after its limits), N, N, N m.
    delivered : (n + 1, 3) array or None
        The force the thrusters report delivering at t_0 .. t_n.
    producible : 3 bools
        The DOFs the actuators can push (the others' forces are left out of the regression).
    """

    def __init__(self, T: float, cutoff: float, nu: np.ndarray, eta: np.ndarray | None, applied: np.ndarray,
                 delivered: np.ndarray | None, pose: bool, producible=(True, True, True)):
        self.T, self.cutoff = float(T), float(cutoff)
        self.pose = bool(pose)
        n = applied.shape[0]
        if pose:
            e = np.array(eta, float)
            e[:, 2] = np.unwrap(e[:, 2])
            w = mean_velocity(e, T)
            psi = 0.5 * (e[1:, 2] + e[:-1, 2])
        else:
            nu = np.asarray(nu, float)
            w = 0.5 * (nu[1:] + nu[:-1])
            if eta is not None:
                p = np.unwrap(np.asarray(eta, float)[:, 2])
                psi = 0.5 * (p[1:] + p[:-1])
            else:
                psi = np.zeros(n)
        self.w_raw = w
        self.psi = psi
        self.producible = tuple(bool(x) for x in producible)
        self.columns = [j for j in range(3) if self.producible[j]]
        self.delivered = delivered is not None
        force = 0.5 * (delivered[1:] + delivered[:-1]) if delivered is not None else np.asarray(applied, float)
        z = np.column_stack([np.ones(n), np.cos(psi), np.sin(psi)])
        #: decimation: about 0.3 / omega_c per kept sample (10 samples per period of the cutoff)
        self.decimate = max(1, int(0.3 / (cutoff * T)))
        self.T_d = self.decimate * T
        lw = lowpass(w, cutoff, T)
        self.w = lw[::self.decimate]
        self.wdot = np.gradient(lw, T, axis=0)[::self.decimate]
        self._force_lp = lowpass(force, cutoff, T)          # full rate: an actuator lag filters it
        self.f = self._force_lp[::self.decimate]
        self.z = lowpass(z, cutoff, T)[::self.decimate]
        self.n = self.w.shape[0]

    def force(self, tc: float) -> np.ndarray:
        """Lf through a first-order lag of ``tc`` s (0: Lf), decimated: what acts on the hull."""
        if tc <= 0.0:
            return self.f
        return actuator_force(self._force_lp, tc, self.T)[::self.decimate]

    def window(self, start: int, stop: int, trim: float = 0.0) -> slice:
        """The decimated samples of the raw samples [start, stop), less ``trim`` s at each end."""
        k = int(math.ceil(trim / self.T_d))
        a = int(math.ceil(start / self.decimate)) + k
        b = int(math.ceil(stop / self.decimate)) - k
        return slice(a, max(a, b))


@dataclass(frozen=True)
class LowFrequencyFit:
    """d/dt w = A w + B f + E z (module doc): A 3x3 (1/s), B 3 x 3 (a column of zeros for a DOF the
    actuators cannot push), E 3 x 3 (the environment's regressors 1, cos psi, sin psi)."""

    A: np.ndarray
    B: np.ndarray
    E: np.ndarray
    cond: float
    actuator_tc: float
    iterations: int
    change: float            #: relative change of (A, B) in the last instrumental-variable iteration
    ls_A: np.ndarray         #: the least-squares estimate the iterations started from
    ls_B: np.ndarray


def _orth(Z: np.ndarray) -> np.ndarray:
    U, s, _ = np.linalg.svd(Z, full_matrices=False)
    return U[:, s > 1e-9 * s[0]] if s.size and s[0] > 0 else U[:, :0]


def _project(Q: np.ndarray, X: np.ndarray) -> np.ndarray:
    return X - Q @ (Q.T @ X)


def _foh(A: np.ndarray, B: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """x(k+1) = Phi x(k) + G0 u(k) + G1 u(k+1) for an input linear between the samples (exact)."""
    import scipy.linalg
    n, m = A.shape[0], B.shape[1]
    Z = np.zeros((n + 2 * m, n + 2 * m))
    Z[:n, :n] = A * T
    Z[:n, n:n + m] = B * T
    Z[n:n + m, n + m:] = np.eye(m)
    E = scipy.linalg.expm(Z)
    Phi, Gam, Lam = E[:n, :n], E[:n, n:n + m], E[:n, n + m:]
    return Phi, Gam - Lam, Lam


def _recursion(Phi: np.ndarray, v: np.ndarray, x0: np.ndarray) -> np.ndarray:
    """x(0) = x0, x(k+1) = Phi x(k) + v(k): (len(v) + 1, 3), by modes where Phi is diagonalisable."""
    lam, V = np.linalg.eig(Phi)
    n = v.shape[0]
    if np.linalg.cond(V) < 1e6:
        from scipy.signal import lfilter
        Vi = np.linalg.inv(V)
        g = v @ Vi.T
        q0 = Vi @ x0
        out = np.empty((n + 1, Phi.shape[0]), complex)
        out[0] = q0
        for i, li in enumerate(lam):
            out[1:, i] = lfilter([1.0], [1.0, -li], g[:, i], zi=[li * q0[i]])[0]
        return np.real(out @ V.T)
    x = np.asarray(x0, float).copy()
    out = np.empty((n + 1, Phi.shape[0]))
    out[0] = x
    for k in range(n):
        x = Phi @ x + v[k]
        out[k + 1] = x
    return out


def simulate(A: np.ndarray, B: np.ndarray, u: np.ndarray, T: float, x0: np.ndarray) -> np.ndarray:
    """x_dot = A x + B u with u (n, m) sampled every T and linear between samples, from x0: (n, 3) at the samples."""
    Phi, G0, G1 = _foh(A, B, T)
    if not (np.all(np.isfinite(Phi)) and np.all(np.isfinite(G0)) and np.all(np.isfinite(G1))):
        # a model so unstable (or so ill-fitted) that exp(A T) leaves the float range: its run does
        # at once, which is what the caller's error measures say (inf), not a LinAlgError from eig
        out = np.full((u.shape[0], A.shape[0]), np.inf)
        out[0] = x0
        return out
    v = u[:-1] @ G0.T + u[1:] @ G1.T
    return _recursion(Phi, v, x0)


def _stable(A: np.ndarray) -> np.ndarray:
    """A, or A shifted to be stable (for the instruments only: they need not be exact)."""
    top = float(np.max(np.real(np.linalg.eigvals(A))))
    return A if top < 0.0 else A - (top + 1e-3 * max(1e-6, float(np.max(np.abs(A))))) * np.eye(3)


def fit_low_frequency(sig: LowFrequencySignals, rec: slice, tc: float = 0.0, iterations: int = 6) -> LowFrequencyFit:
    """Fit A, B, E on the samples ``rec`` of ``sig`` (module doc), the force through the lag ``tc``."""
    cols = sig.columns
    f = sig.force(tc)[rec][:, cols]
    w, wd, z = sig.w[rec], sig.wdot[rec], sig.z[rec]
    Q = _orth(z)
    X = np.hstack([w, f])
    Xp, Yp = _project(Q, X), _project(Q, wd)
    s = np.sqrt(np.mean(Xp * Xp, axis=0))
    s[s == 0.0] = 1.0
    Xs = Xp / s
    cond = float(np.linalg.cond(Xs))
    theta = np.linalg.lstsq(Xs, Yp, rcond=None)[0] / s[:, None]
    ls = theta.copy()
    change, done = math.inf, 0
    for it in range(1, iterations + 1):
        done = it
        A, B = theta[:3].T, theta[3:].T
        xs = simulate(_stable(A), B, f, sig.T_d, np.zeros(3))
        Psi = _project(Q, np.hstack([xs, f])) / s
        new = np.linalg.lstsq(Psi.T @ Xs, Psi.T @ Yp, rcond=None)[0] / s[:, None]
        change = float(np.max(np.abs((new - theta) * s[:, None]))) / max(float(np.max(np.abs(new * s[:, None]))), 1e-300)
        theta = new
        if change < 1e-6:
            break
    A = theta[:3].T
    Bp = theta[3:].T
    B = np.zeros((3, 3))
    B[:, cols] = Bp
    Bls = np.zeros((3, 3))
    Bls[:, cols] = ls[3:].T
    E = np.linalg.lstsq(z, wd - w @ A.T - f @ Bp.T, rcond=None)[0].T
    return LowFrequencyFit(A, B, E, cond, float(tc), done, change, ls[:3].T, Bls)


def free_run(fit: LowFrequencyFit, sig: LowFrequencySignals, rec: slice) -> np.ndarray:
    """The model run free over ``rec`` from its first low-frequency velocity, driven by Lf and Lz."""
    u = np.hstack([sig.force(fit.actuator_tc)[rec], sig.z[rec]])
    return simulate(fit.A, np.hstack([fit.B, fit.E]), u, sig.T_d, sig.w[rec][0])


def refit_environment(fit: LowFrequencyFit, sig: LowFrequencySignals, rec: slice) -> LowFrequencyFit:
    """``fit`` with its environment coefficients E fitted again on ``rec`` (A, B and the lag kept)."""
    import dataclasses
    w, wd, z = sig.w[rec], sig.wdot[rec], sig.z[rec]
    f = sig.force(fit.actuator_tc)[rec]
    E = np.linalg.lstsq(z, wd - w @ fit.A.T - f @ fit.B.T, rcond=None)[0].T
    return dataclasses.replace(fit, E=E)


def explained(fit: LowFrequencyFit, sig: LowFrequencySignals, rec: slice, refit_environment: bool = False) -> dict:
    """How much of the low-frequency motion of ``rec`` the model explains (module doc).

    Returns per DOF (arrays of 3): ``explained`` 1 - mean((Lw - w_sim)^2) / var(Lw); ``free_run``,
    ``one_step`` (over one decimated sample T_d), ``signal`` (RMS of Lw about its mean) and their
    ratios ``free_run_rel``, ``one_step_rel``; ``simulated``, ``measured`` (for the figure).

    ``refit_environment``: the environment's coefficients E are fitted again on ``rec`` (the
    vessel's A, B, lag are not): the environment is no part of the vessel's model, its slowly
    varying forces differ from one record to the next, and with a heading that changes little its
    three regressors are nearly collinear, so that the estimation record's E extrapolates poorly to
    another record's headings.
    """
    if refit_environment:
        fit = globals()["refit_environment"](fit, sig, rec)
    w = sig.w[rec]
    # an unstable fitted model's free run overflows: its error is then inf, its share explained -inf,
    # which the report and identify's refusal state (no numpy warning for the user to decode)
    with np.errstate(over="ignore", invalid="ignore"):
        sim = free_run(fit, sig, rec)
        err = w - sim
        e2 = np.mean(err * err, axis=0)
    sig_rms = np.sqrt(np.mean((w - w.mean(axis=0)) ** 2, axis=0))
    safe = np.where(sig_rms > 0, sig_rms, math.inf)
    free = np.sqrt(e2)
    u = np.hstack([sig.force(fit.actuator_tc)[rec], sig.z[rec]])
    with np.errstate(over="ignore", invalid="ignore"):
        Phi, G0, G1 = _foh(fit.A, np.hstack([fit.B, fit.E]), sig.T_d)
        pred = w[:-1] @ Phi.T + u[:-1] @ G0.T + u[1:] @ G1.T
        one = np.sqrt(np.mean((w[1:] - pred) ** 2, axis=0))
    one = np.where(np.isnan(one), math.inf, one)      # inf * 0 in an overflowed Phi: no prediction at all
    finite = bool(np.all(np.isfinite(fit.A)))
    var = np.where(sig_rms > 0, sig_rms ** 2, math.inf)
    ve = 1.0 - e2 / var
    return {"explained": ve, "free_run": free, "one_step": one, "signal": sig_rms, "free_run_rel": free / safe,
            "one_step_rel": one / safe, "simulated": sim, "measured": w,
            "one_step_pred": np.vstack([w[:1], pred]), "stable": finite and bool(np.max(np.real(np.linalg.eigvals(fit.A))) < 0),
            "window": w.shape[0] * sig.T_d}


def continuous_model(fit: LowFrequencyFit) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(M_hat, D_hat, E_force): M = B^-1, D = -M A and the environment's force coefficients M E
    (N per regressor); raises LinAlgError for a B that is singular (a DOF never pushed)."""
    M = np.linalg.inv(fit.B)
    return M, -M @ fit.A, M @ fit.E
