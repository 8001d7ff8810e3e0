"""Performance metrics of a closed-loop run (docs/closed_loop.md, paper eqs. 42, 46, 47).

All metrics are sums or norms over the N recorded samples k = 0..N-1 (the paper's 4000 samples
of 0 <= t < 40 s); pass the record's rows 0..N-1, not the final row N that only holds the
end state. Everything is vectorised over samples.

How the sums are made: every metric comes from per-DOF running sums over k, each added in the
order of the samples (:class:`MetricSums`: sum e_i^2, sum tau_i^2, sum |tau_i(k) - tau_i(k-1)|, the
peaks), and then combined by :func:`metrics_from_sums`. numpy's whole-array sums add pairwise, in
an order a run that adds one sample at a time cannot follow; with running sums a lockstep batch
(:mod:`cosim.loop.lockstep`), which keeps the sums and not the series, gives every member's
metrics to the bit. (For diagonal weights Q and R, eq. 42 is sum_i Q_ii sum_k e_i(k)^2 + sum_i R_ii
sum_k tau_i(k)^2; full matrices take the general quadratic form.)
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["Metrics", "MetricSums", "compute_metrics", "metric_sums", "metrics_from_sums", "METRIC_COLUMNS",
           "DEFAULT_Q", "DEFAULT_R"]

DEFAULT_Q = (1.5, 1.5, 1.5)
"""Diagonal of the error weight Q of eq. (42) (docs/closed_loop.md: Q = 1.5 I)."""

DEFAULT_R = (0.01, 0.01, 0.01)
"""Diagonal of the control weight R of eq. (42) (docs/closed_loop.md: R = 0.01 I)."""

METRIC_COLUMNS = ("u_rmse", "v_rmse", "r_rmse", "energy_fro", "cost_J", "chattering", "peak_tau")
"""The metrics written as CSV columns, in column order."""


@dataclass(frozen=True)
class Metrics:
    """Metrics of one run.

    Attributes
    ----------
    u_rmse, v_rmse, r_rmse : float
        RMSE of the tracking error per DOF, eq. (46): m/s, m/s, rad/s.
    energy_fro : float
        Control energy ||U||_F, Frobenius norm of the 3 x N matrix of tau, eq. (47), in the
        units of tau (N-ish: the DOFs are mixed as the paper does).
    cost_J : float
        J = sum_k e_k^T Q e_k + tau_k^T R tau_k, eq. (42).
    chattering : float
        Total variation of tau, sum_k sum_i |tau_i(k+1) - tau_i(k)| (beyond the paper).
    peak_tau : float
        max over k and i of |tau_i(k)|.
    peak_tau_X, peak_tau_Y, peak_tau_N : float
        max_k |tau_i(k)| per DOF: N, N, N m.
    saturation_time : float
        Time with at least one actuator saturated, s (step x saturated samples); nan when
        saturation does not apply (plants without actuator limits).
    peak_thrust_demand : float
        max over k and thrusters of the commanded (unlimited) thrust over the thrust limit,
        |f_i(k)| / T_max_i (-): 1 is at the limit, 1e4 asks ten thousand times what the thruster
        gives; nan without thrusters.
    """

    u_rmse: float
    v_rmse: float
    r_rmse: float
    energy_fro: float
    cost_J: float
    chattering: float
    peak_tau: float
    peak_tau_X: float
    peak_tau_Y: float
    peak_tau_N: float
    saturation_time: float = math.nan
    peak_thrust_demand: float = math.nan

    @property
    def saturated(self) -> bool:
        """True when an actuator was at its limit in at least one sample."""
        return self.saturation_time > 0

    def as_dict(self) -> dict[str, float]:
        """All metrics by field name (the first seven are :data:`METRIC_COLUMNS`)."""
        return dataclasses.asdict(self)


def _weight(w: Sequence[float] | np.ndarray, name: str) -> np.ndarray:
    """A weight as a 3x3 matrix: a length-3 diagonal or a full 3x3 matrix."""
    a = np.asarray(w, dtype=float)
    if a.shape == (3,):
        return np.diag(a)
    if a.shape == (3, 3):
        return a
    raise ValueError(f"{name} must be a length-3 diagonal or a 3x3 matrix, got shape {a.shape}")


def _samples(a: np.ndarray, name: str) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    if a.ndim != 2 or a.shape[1] != 3 or a.shape[0] == 0:
        raise ValueError(f"{name} must have shape (N, 3) with N >= 1, got {a.shape}")
    return a


@dataclass(frozen=True)
class MetricSums:
    """The running sums a run's metrics are made of, over its samples k = 0..N-1.

    Each per-DOF entry is a sum over k added in sample order (as a run that adds one sample at a
    time adds it): :func:`metric_sums` makes them from a run's series, a lockstep batch as it
    steps (:mod:`cosim.loop.lockstep`).

    Attributes
    ----------
    n : int
        Samples N.
    e2, tau2 : ndarray (3,)
        sum_k e_i(k)^2 ((m/s)^2, (m/s)^2, (rad/s)^2) and sum_k tau_i(k)^2 (N^2, N^2, (N m)^2).
    variation : ndarray (3,)
        sum_{k >= 1} |tau_i(k) - tau_i(k-1)| (N, N, N m).
    peak : ndarray (3,)
        max_k |tau_i(k)|.
    saturated : int or None
        Samples with an actuator at its limit; None where saturation does not apply.
    demand : float
        max_k of the thrust demand (-); nan without thrusters.
    """

    n: int
    e2: np.ndarray
    tau2: np.ndarray
    variation: np.ndarray
    peak: np.ndarray
    saturated: int | None = None
    demand: float = math.nan


def metric_sums(e: np.ndarray, tau: np.ndarray, saturated: np.ndarray | None = None,
                thrust_demand: np.ndarray | None = None) -> MetricSums:
    """The :class:`MetricSums` of a run's series (see :func:`compute_metrics` for the arguments)."""
    e = _samples(e, "e")
    tau = _samples(tau, "tau")
    if e.shape != tau.shape:
        raise ValueError(f"e and tau must have the same shape, got {e.shape} and {tau.shape}")
    n = e.shape[0]
    # cumsum adds in sample order by definition (a whole-array sum would add pairwise)
    variation = np.cumsum(np.abs(np.diff(tau, axis=0)), axis=0)[-1] if n > 1 else np.zeros(3)
    count = None
    if saturated is not None:
        s = np.asarray(saturated, dtype=bool)
        if s.shape[0] != n or s.ndim not in (1, 2):
            raise ValueError(f"saturated must have shape (N,) or (N, n) with N = {n}, got {s.shape}")
        count = int(np.count_nonzero(s if s.ndim == 1 else np.any(s, axis=1)))
    demand = math.nan if thrust_demand is None or not len(thrust_demand) else float(np.max(thrust_demand))
    return MetricSums(n, np.cumsum(e * e, axis=0)[-1], np.cumsum(tau * tau, axis=0)[-1], variation,
                      np.max(np.abs(tau), axis=0), count, demand)


def metrics_from_sums(sums: MetricSums, step: float, Q: Sequence[float] | np.ndarray = DEFAULT_Q,
                      R: Sequence[float] | np.ndarray = DEFAULT_R) -> Metrics:
    """The metrics of docs/closed_loop.md from their sums; ``Q``, ``R`` the diagonals of eq. 42's weights."""
    e2, t2, var, peak = sums.e2, sums.tau2, sums.variation, sums.peak
    q0, q1, q2 = (float(x) for x in Q)
    r0, r1, r2 = (float(x) for x in R)
    n = sums.n
    return Metrics(u_rmse=float(np.sqrt(e2[0] / n)), v_rmse=float(np.sqrt(e2[1] / n)),
                   r_rmse=float(np.sqrt(e2[2] / n)),
                   energy_fro=float(np.sqrt(t2[0] + t2[1] + t2[2])),
                   cost_J=float((q0 * e2[0] + q1 * e2[1] + q2 * e2[2]) + (r0 * t2[0] + r1 * t2[1] + r2 * t2[2])),
                   chattering=float(var[0] + var[1] + var[2]),
                   peak_tau=float(np.max(peak)),
                   peak_tau_X=float(peak[0]), peak_tau_Y=float(peak[1]), peak_tau_N=float(peak[2]),
                   saturation_time=math.nan if sums.saturated is None else float(step * sums.saturated),
                   peak_thrust_demand=float(sums.demand))


def compute_metrics(e: np.ndarray, tau: np.ndarray, step: float,
                    Q: Sequence[float] | np.ndarray = DEFAULT_Q,
                    R: Sequence[float] | np.ndarray = DEFAULT_R,
                    saturated: np.ndarray | None = None, thrust_demand: np.ndarray | None = None) -> Metrics:
    """Compute the run metrics of docs/closed_loop.md.

    Parameters
    ----------
    e : ndarray, shape (N, 3)
        Tracking error e(k) = v_d(k) - v(k) for k = 0..N-1: m/s, m/s, rad/s.
    tau : ndarray, shape (N, 3)
        Control tau(k) (N, N, N m; or rpm for thruster commands, as the paper's tables).
    step : float
        Sample time T, s (only used for ``saturation_time``).
    Q, R : length-3 diagonal or 3x3 matrix
        Weights of eq. (42); default 1.5 I and 0.01 I.
    saturated : ndarray, shape (N,) or (N, n_actuators), bool, optional
        Which samples have an actuator at its limit; a sample counts once if any actuator is
        saturated. ``None`` gives ``saturation_time = nan``.
    thrust_demand : ndarray, shape (N,), optional
        Per sample, max_i |f_i| / T_max_i of the commanded thrusts (``peak_thrust_demand``).

    Returns
    -------
    Metrics

    Notes
    -----
    RMSE, eq. (46): sqrt(1/N sum_k e_i(k)^2). ||U||_F, eq. (47): sqrt(sum_i sum_k tau_i(k)^2).
    J, eq. (42): sum_k (e_k^T Q e_k + tau_k^T R tau_k), summed over the same N samples. The sums
    are running sums in sample order (:class:`MetricSums`, the module doc).
    """
    Qm, Rm = _weight(Q, "Q"), _weight(R, "R")
    sums = metric_sums(e, tau, saturated, thrust_demand)
    diagonal = not (np.any(Qm - np.diag(np.diag(Qm))) or np.any(Rm - np.diag(np.diag(Rm))))
    m = metrics_from_sums(sums, step, np.diag(Qm), np.diag(Rm)) if diagonal else metrics_from_sums(sums, step)
    if diagonal:
        return m
    e, tau = _samples(e, "e"), _samples(tau, "tau")
    # a coupled weight: the general quadratic forms sum_k e_k^T Q e_k + tau_k^T R tau_k
    cost = float(np.einsum("ki,ij,kj->", e, Qm, e) + np.einsum("ki,ij,kj->", tau, Rm, tau))
    return dataclasses.replace(m, cost_J=cost)
