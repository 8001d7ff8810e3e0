"""Least-squares fits of the discrete model v(k+1) = A v(k) + B tau(k) + c, and the pair it implies.

**Velocities measured.** From a record of nu(k) (m/s, m/s, rad/s) and the applied tau(k) (N, N,
N m, held over one sample T), the parameters are fitted by linear least squares
(``numpy.linalg.lstsq``), one output DOF per column. A plant whose actuators lag (our F3: rpm
thrusters with a motor time constant) is fitted with the force that a first-order actuator of
time constant ``actuator_tc`` would deliver, f(k+1) = a f(k) + (1 - a) tau(k), a = exp(-T / tc),
in place of tau: v(k+1) = A v(k) + B f(k) + c. The design pair is then (A, B): the vessel without
its actuator, which the TDE treats as a perturbation (the choice of ``actuator_tc`` is the
experiment's, by held-out error).

**Pose only.** Differencing a pose sampled from a plant driven by a held force is only
second-order accurate (the acceleration jumps at every sample), which would bias the fit by
about (omega T)^2. Instead the mean body velocity over each sample,
w(k) = J(psi_k+1/2)^T (eta(k+1) - eta(k)) / T, is used, which for the ZOH model is exactly
w(k) = G nu(k) + H tau(k), G = Gamma_1 / T, H = Gamma_2 B_c / T, with
Gamma_1 = int_0^T e^(A_c s) ds and Gamma_2 = int_0^T int_0^t e^(A_c s) ds dt. Since G commutes with
A = e^(A_c T), w obeys w(k+1) = A w(k) + H tau(k+1) + (G B - A H) tau(k) + const: a linear
regression whose A is the plant's, from which B_c follows (:func:`fit_pose`).

**The pair.** The continuous model that the one-step map is the zero-order-hold discretisation of,

    nu_dot = A_c nu + B_c tau + c_c,     [[A_c, B_c, c_c], 0] = logm([[A, B, c], [0, I, 0], [0, 0, 1]]) / T,

gives M_hat = B_c^-1, D_hat = -M_hat A_c and a constant force f0 = M_hat c_c that holds the
operating point (M_hat nu_dot + D_hat nu = tau + f0). This is exact for a linear plant stepped with
a held input, which is why the identified pair is the physical one and not its Euler
approximation (off by about T |lambda| / 2, 0.7 % for the paper's vessel).

Fit quality, on data the fit has not seen: the one-step and the free-run prediction error per
DOF (:func:`prediction_errors`), and the regression's condition number.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# scipy.linalg (0.2 s to import) is imported by the functions that fit: a run of an external FMU
# loads this package to look for a cached identification and need not pay for it

__all__ = ["DiscreteFit", "entrywise_error", "actuator_force", "fit_velocity", "fit_pose", "continuous_pair", "prediction_errors",
           "mean_velocity", "velocities_from_pose"]


@dataclass(frozen=True)
class DiscreteFit:
    """v(k+1) = A v(k) + B f(k) + c, f = tau through the actuator lag ``actuator_tc`` (s; 0: f = tau).

    ``cond`` is that of the scaled regression. For a pose fit ``G``, ``H``, ``h`` map (nu(k),
    tau(k)) to the mean velocity w(k) = G nu + H tau + h over the sample (module doc).
    """

    A: np.ndarray
    B: np.ndarray
    c: np.ndarray
    cond: float
    actuator_tc: float = 0.0
    G: np.ndarray | None = None
    H: np.ndarray | None = None
    h: np.ndarray | None = None


def entrywise_error(X: np.ndarray, ref: np.ndarray) -> float:
    """max |X - ref| relative to the largest entry of ``ref``: how far an identified matrix is
    from another, entry by entry, on the scale of the matrix (dimensionless)."""
    ref = np.asarray(ref, float)
    return float(np.max(np.abs(np.asarray(X, float) - ref))) / max(float(np.max(np.abs(ref))), 1e-300)


def actuator_force(tau: np.ndarray, tc: float, T: float) -> np.ndarray:
    """tau (n, 3) through a first-order lag of time constant ``tc`` (s), starting at tau[0]."""
    tau = np.asarray(tau, float)
    if tc <= 0.0:
        return tau
    from scipy.signal import lfilter
    a = math.exp(-T / tc)
    # f(k) = a f(k-1) + (1 - a) tau(k-1), f(0) = tau(0): scipy's lfilter runs the recursion in C
    f = np.empty_like(tau)
    f[0] = tau[0]
    f[1:] = lfilter([1.0 - a], [1.0, -a], tau[:-1], axis=0, zi=(a * tau[0])[None, :])[0]
    return f


def _lstsq(X: np.ndarray, Y: np.ndarray, n_scaled: int) -> tuple[np.ndarray, float]:
    """Least squares with columns scaled to unit RMS; cond of the centred, scaled regressors."""
    Z = X[:, :n_scaled] - X[:, :n_scaled].mean(axis=0)
    s = np.sqrt(np.mean(Z * Z, axis=0))
    s[s == 0.0] = 1.0
    cond = float(np.linalg.cond(Z / s))
    scale = np.concatenate([s, np.ones(X.shape[1] - n_scaled)])
    theta, *_ = np.linalg.lstsq(X / scale, Y, rcond=None)
    return theta / scale[:, None], cond


def fit_velocity(nu: np.ndarray, tau: np.ndarray, actuator_tc: float = 0.0, T: float = 0.01) -> DiscreteFit:
    """Fit (A, B, c) to ``nu`` (n + 1, 3) and ``tau`` (n, 3); tau[k] acts between nu[k] and nu[k+1]
    (through the actuator lag ``actuator_tc``, s, when it is > 0).

    The condition number is that of the regressors centred and scaled to unit RMS per column: it
    says how well the record separates the effects (1: orthogonal; large: some combination of
    velocities and forces was barely excited).
    """
    nu = np.asarray(nu, float)
    f = actuator_force(tau, actuator_tc, T)
    n = f.shape[0]
    X = np.hstack([nu[:n], f, np.ones((n, 1))])
    theta, cond = _lstsq(X, nu[1:n + 1], 6)
    return DiscreteFit(theta[:3].T, theta[3:6].T, theta[6], cond, float(actuator_tc))


def mean_velocity(eta: np.ndarray, T: float) -> np.ndarray:
    """w(k) = J(psi_k+1/2)^T (eta(k+1) - eta(k)) / T for a pose record (n + 1, 3) -> (n, 3).

    The mid-sample heading makes the rotation error second order in r T (the body velocity over
    a sample whose heading turns by r T).
    """
    eta = np.asarray(eta, float)
    d = np.diff(eta, axis=0) / T
    psi = 0.5 * (eta[1:, 2] + eta[:-1, 2])
    c, s = np.cos(psi), np.sin(psi)
    return np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], d[:, 2]])


def _gammas(Ac: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray]:
    """(Gamma_1, Gamma_2) of the module doc, from one matrix exponential."""
    import scipy.linalg
    Z = np.zeros((9, 9))
    Z[:3, :3] = Ac
    Z[:3, 3:6] = np.eye(3)
    Z[3:6, 6:9] = np.eye(3)
    E = scipy.linalg.expm(Z * T)
    return E[:3, 3:6], E[:3, 6:9]


def fit_pose(eta: np.ndarray, tau: np.ndarray, T: float) -> DiscreteFit:
    """Fit from a pose record ``eta`` (n + 1, 3) and ``tau`` (n, 3) (see the module doc).

    Returns the fit in velocity terms (A, B, c) with ``G``, ``H``, ``h`` that give the mean
    velocity w = G nu + H tau + h.
    """
    import scipy.linalg
    w = mean_velocity(eta, T)
    tau = np.asarray(tau, float)
    n = tau.shape[0]
    X = np.hstack([w[:n - 1], tau[1:n], tau[:n - 1], np.ones((n - 1, 1))])
    theta, cond = _lstsq(X, w[1:n], 9)
    A = theta[:3].T
    H1, K, k0 = theta[3:6].T, theta[6:9].T, theta[9]
    Ac = np.real(scipy.linalg.logm(A)) / T
    G1, G2 = _gammas(Ac, T)
    # H = Gamma_2 B_c / T and G B - A H = (Gamma_1^2 - A Gamma_2) B_c / T: both give B_c
    P, Q = G2 / T, (G1 @ G1 - A @ G2) / T
    Bc, *_ = np.linalg.lstsq(np.vstack([P, Q]), np.vstack([H1, K]), rcond=None)
    cc = np.linalg.solve(P + Q, k0)
    return DiscreteFit(A, G1 @ Bc, G1 @ cc, cond, 0.0, G1 / T, P @ Bc, P @ cc)


def velocities_from_pose(fit: DiscreteFit, eta: np.ndarray, tau: np.ndarray, T: float) -> np.ndarray:
    """nu(k) = G^-1 (w(k) - H tau(k) - h) for a pose record, with a pose fit's G, H, h: (n, 3)."""
    if fit.G is None or fit.H is None or fit.h is None:
        raise ValueError("velocities_from_pose needs a pose fit (fit_pose), which has G, H, h")
    w = mean_velocity(eta, T)
    return np.linalg.solve(fit.G, (w - np.asarray(tau, float) @ fit.H.T - fit.h).T).T


def continuous_pair(fit: DiscreteFit, T: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """(M_hat, D_hat, f0, imag) from a discrete fit: the ZOH inverse of the module doc.

    ``imag`` is the largest imaginary part the matrix logarithm produced (relative to the
    largest real entry): near 0 for a map that really is a ZOH discretisation; a large value
    means a mode with a negative real eigenvalue (a sampled oscillation faster than Nyquist),
    which no continuous first-order model explains.
    """
    import scipy.linalg
    Md = np.eye(7)
    Md[:3, :3] = fit.A
    Md[:3, 3:6] = fit.B
    Md[:3, 6] = fit.c
    L = scipy.linalg.logm(Md) / T
    imag = float(np.max(np.abs(np.imag(L[:3])))) / max(float(np.max(np.abs(np.real(L[:3])))), 1e-300)
    L = np.real(L)
    Ac, Bc, cc = L[:3, :3], L[:3, 3:6], L[:3, 6]
    M = np.linalg.inv(Bc)
    return M, -M @ Ac, M @ cc, imag


def prediction_errors(fit: DiscreteFit, nu: np.ndarray, tau: np.ndarray, T: float,
                      window: float = 1.0, free_run: bool = True) -> dict:
    """Fit quality of ``fit`` on a record it was not fitted to (held-out data).

    Returns per DOF (arrays of 3):

    * ``one_step``: RMS of nu(k+1) - (A nu(k) + B f(k) + c), the error over one sample;
    * ``free_run``: RMS of nu(k) - nu_sim(k), nu_sim simulated from the measured tau alone. For
      a stable model (spectral radius of A < 1) over the whole record from its first sample;
      for an unstable one (a directionally unstable vessel at speed) the simulation restarts
      from the measurement every ``window`` seconds, since an unstable model's free run
      leaves any plant;
    * ``signal``: RMS of nu about its mean (what the errors are relative to), and the ratios
      ``one_step_rel``, ``free_run_rel``;

    and ``stable`` (bool), ``window`` (s: the record's length when stable), and the predicted
    series ``one_step_pred``, ``simulated`` (for the figure). ``free_run=False`` computes the
    one-step errors only.
    """
    nu = np.asarray(nu, float)
    n = np.asarray(tau).shape[0]
    A = fit.A
    forced = actuator_force(tau, fit.actuator_tc, T) @ fit.B.T + fit.c
    pred = nu[:n] @ A.T + forced
    one = np.sqrt(np.mean((nu[1:n + 1] - pred) ** 2, axis=0))
    if not free_run:
        sig = np.sqrt(np.mean((nu - nu.mean(axis=0)) ** 2, axis=0))
        return {"one_step": one, "one_step_rel": one / np.where(sig > 0, sig, math.inf)}
    stable = bool(np.max(np.abs(np.linalg.eigvals(A))) < 1.0)
    w = n + 1 if stable else max(1, int(round(window / T)))
    sim = np.empty_like(nu[:n + 1])
    x = nu[0].copy()
    for k in range(n + 1):
        if k % w == 0:
            x = nu[k].copy()
        sim[k] = x
        if k < n:
            x = A @ x + forced[k]
    free = np.sqrt(np.mean((nu[:n + 1] - sim) ** 2, axis=0))
    sig = np.sqrt(np.mean((nu - nu.mean(axis=0)) ** 2, axis=0))
    safe = np.where(sig > 0, sig, math.inf)
    return {"one_step": one, "free_run": free, "signal": sig, "one_step_rel": one / safe,
            "free_run_rel": free / safe, "stable": stable, "window": min(w, n) * T, "simulated": sim,
            "one_step_pred": np.vstack([nu[:1], pred])}
