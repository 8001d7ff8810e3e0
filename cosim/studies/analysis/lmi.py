r"""Theorem 1 of the paper (§3.2) restated as an LMI and solved with cvxpy.

The closed loop in sliding coordinates (paper eqs. 18-22)
---------------------------------------------------------
On the design model with the preview reference, the DSTA law (eq. 17) gives per DOF i
(see :mod:`controllers.base`)

    s(k+1)   = K_1 s(k) - T Omega_1 |s|^(1/2) sgn s + T zeta(k) + K_p Delta_Gamma(k)
    zeta(k+1) = K_2 zeta(k) - T Omega_2 sgn s,     Delta_Gamma = Gamma_hat - Gamma (TDE error).

With rho = T zeta + K_p Delta_Gamma (eq. 19; the paper omits K_p, which scales the estimation
error into s-units by eq. 10) and chi = [s, rho]^T:

    chi(k+1) = Psi chi(k) + phi(k) sgn s(k) + zeta_v(k),                                  (21)
    Psi = [[K_1, 1], [0, K_2]],   phi = [-T Omega_1 |s|^(1/2), -T^2 Omega_2]^T,   zeta_v = [0, eps]^T,
    eps(k) = K_p (Delta_Gamma(k+1) - K_2 Delta_Gamma(k)).

The Lyapunov difference and the LMI (eqs. 23-31, restated)
-----------------------------------------------------------
With V = chi^T L chi, L = L^T > 0, expanding V(k+1) - V(k) (eq. 27) and bounding the three cross
terms by 2 a^T b <= a^T Lambda a + b^T Lambda^-1 b (Lambda_1, Lambda_2, Lambda_3 > 0; sgn^2 <= 1):

    Delta V <= chi^T [Psi^T (L + L Lambda_1 L + L Lambda_2 L) Psi - L] chi + phi^T F phi + zeta_v^T H zeta_v,
    F = L + Lambda_1^-1 + L Lambda_3 L,   H = L + Lambda_2^-1 + Lambda_3^-1.                 (28), (31)

Adding r V (0 < r < 1), the theorem's condition (the paper's print is garbled) is

    Psi^T (L + L Lambda_1 L + L Lambda_2 L) Psi - (1 - r) L  <=  -Phi,   Phi = Phi^T > 0,      (*)

which makes Delta V <= -chi^T Phi chi + phi^T F phi + zeta_v^T H zeta_v - r V.

(*) is not linear in L (L Lambda L). Put Lambda = Lambda_1 + Lambda_2 and split it as Lambda_1 =
alpha Lambda, Lambda_2 = (1 - alpha) Lambda (alpha in (0, 1) fixed, default 1/2), and take the new
variable Y = Lambda^-1 > 0. Then Psi^T L Lambda L Psi = (L Psi)^T Y^-1 (L Psi), and by the Schur
complement (*) is equivalent (for Y > 0) to the LMI in (L, Y, Phi)

    [[ Psi^T L Psi - (1 - r) L + Phi,   Psi^T L ],
     [ L Psi,                           -Y      ]]  <=  0.                                     (LMI)

Properties: (LMI) is homogeneous of degree one in (L, Y, Phi), so a normalisation is needed; we
use L >= I (which also makes ||s||^2 <= ||chi||^2 <= V). It is strictly feasible iff
Psi^T L Psi < (1 - r) L has a solution, i.e. iff the spectral radius of Psi (= max(|K_1|, |K_2|),
Psi is triangular) is below sqrt(1 - r): take Y large. So the theorem's LMI certifies exactly the
Schur stability of Psi with decay rate r; ``r_max = 1 - max(K_1, K_2)^2`` is the largest decay rate.
Omega_1, Omega_2 > 0 (Appendix A; the theorem's "Omega_1 < 0" is a misprint) only enter sigma.

The ball (eqs. 32-41, restated)
-------------------------------
Appendix A: phi^T F phi = q_1 |s| + q_2 |s|^(1/2) + q_3 with q_1 = T^2 Omega_1^2 f_11,
q_2 = 2 T^3 f_12 Omega_1 Omega_2, q_3 = T^4 Omega_2^2 f_22. With |s|^(1/2) <= |s| + 1 (the paper's
step; we use q_2+ = max(q_2, 0) so that it stays valid when f_12 < 0):
phi^T F phi <= q1bar |s| + q2bar, q1bar = q_1 + q_2+, q2bar = q_2+ + q_3. Then with
zeta_1 = lambda_min(Phi) -- the paper writes lambda_min(Psi), but Psi is the (non-symmetric)
system matrix; the bound -chi^T Phi chi <= -lambda_min(Phi) ||chi||^2 needs Phi -- and
zeta_2 = lambda_max(H), |s| <= ||chi||, |eps| <= eps_bar, completing the square (eq. 36):

    Delta V <= sigma - r V,   sigma = q1bar^2 / (4 zeta_1) + zeta_2 eps_bar^2 + q2bar.        (37)

So V(k+1) <= (1 - r) V(k) + sigma and, by induction (eq. 40), limsup V <= sigma / r: the sum of
(1 - r)^j is 1 / r. The paper's eq. 41 prints sigma / (1 - r), which does not follow; both are
reported (``r_b`` = sigma / r, ``r_b_as_printed`` = sigma / (1 - r)). With L >= I the set
{V <= r_b} lies inside the paper's ball B_r = {s : s^2 < r_b}.

eps_bar from Assumption 3 (||Gamma(k) - Gamma(k-1)|| <= T L_gamma): order 1 TDE,
Delta_Gamma(k) = Gamma(k-1) - Gamma(k), |Delta_Gamma| <= T L_gamma; order 2,
Delta_Gamma(k) = -(Gamma(k) - Gamma(k-1)) + (Gamma(k-1) - Gamma(k-2)), |Delta_Gamma| <= 2 T L_gamma.
Hence eps_bar = K_p (1 + K_2) c T L_gamma with c = 1 or 2. L_gamma (m/s^2 per DOF) is an input;
:func:`lipschitz_from_series` estimates it from a closed-loop run (max |Gamma(k) - Gamma(k-1)| / T
along the run), which is what ``vessel-cosim analyze`` does on the paper's Scenario 1.

Choices (all explicit parameters): alpha = 1/2; Lambda_3 = lambda_3 I with lambda_3 chosen by a
1-D search minimising sigma; for each r of a grid in (0, r_max) the SDP

    minimise t   s.t.  (LMI),  L >= I,  Y >= 1e-9 I,  Phi >= phi_min I,  L + Y / (1 - alpha) <= t I

(t bounds lambda_max(H) up to the Lambda_3 term, the dominant part of sigma) is solved with
CLARABEL (SCS as fallback), Phi is then replaced by the largest admissible
(1 - r) L - Psi^T (L + L Y^-1 L) Psi, and the r giving the smallest r_b is reported.
"""
from __future__ import annotations

import functools
import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cosim.core.extras import require

__all__ = ["LMIResult", "GainSetLMI", "psi_matrix", "solve_lmi", "theorem1", "theorem1_gains",
           "lipschitz_from_series"]

PHI_MIN = 1e-3
"""Lower bound on Phi (relative to the normalisation L >= I)."""
ALPHA = 0.5
"""Split Lambda_1 = alpha Lambda, Lambda_2 = (1 - alpha) Lambda."""
DOF = ("u", "v", "r")


def psi_matrix(K1: float, K2: float) -> np.ndarray:
    """Psi of eq. 22a, [[K_1, 1], [0, K_2]]."""
    return np.array([[float(K1), 1.0], [0.0, float(K2)]])


@dataclass
class LMIResult:
    """Theorem 1 for one DOF.

    Attributes
    ----------
    dof : str
    feasible : bool
        Whether (LMI) has a solution for some r in (0, 1) (certified by the solver at the reported
        or the smallest tried r).
    status : str
        Solver status at that r.
    r : float or None
        Decay rate of the reported solution.
    r_max : float
        Supremum of feasible decay rates, 1 - max(|K_1|, |K_2|)^2 (<= 0 when Psi is not Schur).
    L, Y, Phi : ndarray (2, 2) or None
        Lyapunov matrix, Lambda^-1, and the admissible Phi.
    lambda3 : float or None
    q : dict
        q_1, q_2, q_3, q1bar, q2bar.
    zeta1, zeta2, eps_bar, sigma : float or None
    r_b : float or None
        sigma / r, the bound on limsup V (and on s^2, L >= I).
    r_b_as_printed : float or None
        sigma / (1 - r), the paper's eq. 41 as printed.
    s_bound : float or None
        sqrt(r_b (L^-1)_11): the largest |s| on {V <= r_b}.
    """

    dof: str
    feasible: bool
    status: str
    r: float | None
    r_max: float
    L: np.ndarray | None = None
    Y: np.ndarray | None = None
    Phi: np.ndarray | None = None
    lambda3: float | None = None
    q: dict[str, float] = field(default_factory=dict)
    zeta1: float | None = None
    zeta2: float | None = None
    eps_bar: float | None = None
    sigma: float | None = None
    r_b: float | None = None
    r_b_as_printed: float | None = None
    s_bound: float | None = None

    def as_dict(self) -> dict[str, Any]:
        def m(a):
            return None if a is None else np.asarray(a).tolist()

        def f(x):
            return None if x is None or not math.isfinite(x) else float(x)
        return {"dof": self.dof, "feasible": self.feasible, "status": self.status, "r": self.r,
                "r_max": self.r_max, "L": m(self.L), "Y": m(self.Y), "Phi": m(self.Phi),
                "lambda3": self.lambda3, "q": self.q, "zeta1": self.zeta1, "zeta2": self.zeta2,
                "eps_bar": f(self.eps_bar), "sigma": f(self.sigma), "r_b": f(self.r_b),
                "r_b_as_printed": f(self.r_b_as_printed), "s_bound": f(self.s_bound)}


def solve_lmi(K1: float, K2: float, r: float, *, alpha: float = ALPHA, phi_min: float = PHI_MIN,
              solver: str | None = None) -> tuple[str, np.ndarray | None, np.ndarray | None]:
    """Solve the SDP of the module doc at decay rate r -> (status, L, Y).

    ``status`` is cvxpy's (``optimal``, ``infeasible``, ...); L and Y are None unless the solver
    found a solution and the LMI, re-evaluated with numpy, holds (largest eigenvalue of its
    left-hand side <= 1e-7 relative to ||L||). Results are cached: the SDP depends on
    (K1, K2, r, alpha, phi_min) only, not on the plant.
    """
    status, L, Y = _solve_lmi_cached(float(K1), float(K2), float(r), float(alpha), float(phi_min), solver)
    return status, (None if L is None else np.array(L)), (None if Y is None else np.array(Y))


def require_cvxpy():
    """cvxpy, or a one-line error naming the ``lmi`` extra."""
    return require("cvxpy", "Theorem 1's LMI (vessel-cosim analyze)")


@functools.lru_cache(maxsize=1024)
def _solve_lmi_cached(K1, K2, r, alpha, phi_min, solver):
    cp = require_cvxpy()

    Psi = psi_matrix(K1, K2)
    L = cp.Variable((2, 2), symmetric=True)
    Y = cp.Variable((2, 2), symmetric=True)
    Phi = cp.Variable((2, 2), symmetric=True)
    t = cp.Variable()
    I2 = np.eye(2)
    top = Psi.T @ L @ Psi - (1.0 - r) * L + Phi
    M = cp.bmat([[top, Psi.T @ L], [L @ Psi, -Y]])
    # M is symmetric by construction; cvxpy needs to be told through (M + M^T)/2
    cons = [(M + M.T) / 2 << 0, L >> I2, Y >> 1e-9 * I2, Phi >> phi_min * I2,
            L + Y / (1.0 - alpha) << t * I2]
    prob = cp.Problem(cp.Minimize(t), cons)
    status = "solver_error"
    for name in ([solver] if solver else ["CLARABEL", "SCS"]):
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")     # "solution may be inaccurate": checked below
                prob.solve(solver=name)
            status = prob.status
            break
        except (cp.error.SolverError, ValueError):
            continue
    if status not in ("optimal", "optimal_inaccurate") or L.value is None:
        return status, None, None
    Lv, Yv, Pv = (np.asarray(x.value) for x in (L, Y, Phi))
    Mv = np.block([[Psi.T @ Lv @ Psi - (1.0 - r) * Lv + Pv, Psi.T @ Lv], [Lv @ Psi, -Yv]])
    if np.linalg.eigvalsh((Mv + Mv.T) / 2)[-1] > 1e-7 * np.linalg.norm(Lv, 2):
        return "not_certified", None, None
    return status, Lv, Yv


def _sigma(L: np.ndarray, Y: np.ndarray, Phi: np.ndarray, lam3: float, *, T: float, Omega1: float,
           Omega2: float, eps_bar: float, alpha: float) -> tuple[float, dict[str, float], float, float]:
    """sigma of eq. 37 for given matrices and Lambda_3 = lam3 I -> (sigma, q, zeta1, zeta2)."""
    F = L + Y / alpha + lam3 * (L @ L)
    H = L + Y / (1.0 - alpha) + np.eye(2) / lam3
    q1 = T ** 2 * Omega1 ** 2 * F[0, 0]
    q2 = 2 * T ** 3 * F[0, 1] * Omega1 * Omega2
    q3 = T ** 4 * Omega2 ** 2 * F[1, 1]
    q2p = max(q2, 0.0)
    q1b, q2b = q1 + q2p, q2p + q3
    zeta1 = float(np.linalg.eigvalsh(Phi)[0])
    zeta2 = float(np.linalg.eigvalsh(H)[-1])
    sigma = q1b ** 2 / (4 * zeta1) + zeta2 * eps_bar ** 2 + q2b
    return sigma, {"q1": q1, "q2": q2, "q3": q3, "q1bar": q1b, "q2bar": q2b}, zeta1, zeta2


def _best_lambda3(fun) -> float:
    """Minimise fun(lambda3) over lambda3 > 0 (golden section in log10 on [-8, 8])."""
    a, b = -8.0, 8.0
    g = (math.sqrt(5) - 1) / 2
    c, d = b - g * (b - a), a + g * (b - a)
    fc, fd = fun(10 ** c), fun(10 ** d)
    for _ in range(80):
        if fc < fd:
            b, d, fd = d, c, fc
            c = b - g * (b - a)
            fc = fun(10 ** c)
        else:
            a, c, fc = c, d, fd
            d = a + g * (b - a)
            fd = fun(10 ** d)
    return 10 ** ((a + b) / 2)


def theorem1(K1: float, K2: float, Omega1: float, Omega2: float, *, T: float = 0.01, K_p: float = 1.0,
             L_gamma: float = 1.0, tde_order: int = 2, r_grid: Sequence[float] | None = None,
             alpha: float = ALPHA, dof: str = "", solver: str | None = None) -> LMIResult:
    """Theorem 1 for one DOF: feasibility of (LMI) and the ball radius (module doc).

    Parameters
    ----------
    K1, K2 : float
        Diagonal entries of K_1, K_2 (dimensionless).
    Omega1, Omega2 : float
        Diagonal entries of Omega_1, Omega_2 (1/s).
    T : float
        Sampling time, s.
    K_p : float
        Sliding-surface gain of this DOF (scales the TDE error into s, eq. 10).
    L_gamma : float
        Lipschitz constant of Assumption 3 for this DOF (m/s^2); ``inf`` gives r_b = inf.
    tde_order : 1 or 2
        Sets the factor c in eps_bar = K_p (1 + K_2) c T L_gamma.
    r_grid : floats in (0, 1), optional
        Decay rates tried; default 12 points spread over (0, r_max).
    """
    r_max = 1.0 - max(abs(K1), abs(K2)) ** 2
    c = 2.0 if int(tde_order) == 2 else 1.0
    eps_bar = abs(K_p) * (1.0 + abs(K2)) * c * T * L_gamma
    if r_grid is None:
        r_grid = [r_max * f for f in np.linspace(0.05, 0.95, 12)] if r_max > 0 else [1e-3]
    best: LMIResult | None = None
    best_rb, best_r = math.inf, -math.inf          # best's r_b and r
    last_status = "not_run"
    for r in r_grid:
        status, L, Y = solve_lmi(K1, K2, float(r), alpha=alpha, solver=solver)
        last_status = status
        if L is None or Y is None:
            continue
        Psi = psi_matrix(K1, K2)
        Phi = (1.0 - r) * L - Psi.T @ (L + L @ np.linalg.solve(Y, L)) @ Psi
        Phi = (Phi + Phi.T) / 2
        if np.linalg.eigvalsh(Phi)[0] <= 0:   # solver tolerance: fall back to no certificate at this r
            continue
        kw = dict(T=T, Omega1=Omega1, Omega2=Omega2, eps_bar=eps_bar, alpha=alpha)
        if math.isfinite(eps_bar):
            lam3 = _best_lambda3(lambda x: _sigma(L, Y, Phi, x, **kw)[0])
        else:
            lam3 = 1.0
        sigma, q, z1, z2 = _sigma(L, Y, Phi, lam3, **kw)
        r_b = sigma / r
        s_bound = math.sqrt(r_b * np.linalg.inv(L)[0, 0]) if math.isfinite(r_b) else math.inf
        res = LMIResult(dof, True, status, float(r), r_max, L, Y, Phi, lam3, q, z1, z2, eps_bar, sigma,
                        r_b, sigma / (1.0 - r), s_bound)
        if best is None or r_b < best_rb or (not math.isfinite(best_rb) and float(r) > best_r):
            best, best_rb, best_r = res, r_b, float(r)
    if best is None:
        return LMIResult(dof, False, last_status, None, r_max, eps_bar=eps_bar)
    return best


@dataclass
class GainSetLMI:
    """Theorem 1 for a DSTA gain set: one :class:`LMIResult` per DOF."""

    per_dof: list[LMIResult]
    L_gamma: list[float]
    tde_order: int

    @property
    def feasible(self) -> bool:
        return all(r.feasible for r in self.per_dof)

    def as_dict(self) -> dict[str, Any]:
        return {"feasible": self.feasible, "tde_order": self.tde_order,
                "L_gamma": [None if not math.isfinite(x) else x for x in self.L_gamma],
                "per_dof": [r.as_dict() for r in self.per_dof]}


def theorem1_gains(gains, *, T: float = 0.01, L_gamma: Sequence[float] | float = 1.0, tde_order: int = 2,
                   **kw) -> GainSetLMI:
    """Theorem 1 per DOF for :class:`~controllers.DSTAGains` (see :func:`theorem1`)."""
    if getattr(gains, "law", None) != "dsta":
        raise ValueError("Theorem 1 is stated for the DSTA; got law " + repr(getattr(gains, "law", None)))
    from cosim.studies.analysis.overflow import GainsTooLarge, largest_gain
    Lg = np.broadcast_to(np.asarray(L_gamma, float), (3,))
    out = []
    for i in range(3):
        try:
            with np.errstate(over="raise", invalid="raise"):
                out.append(theorem1(gains.K_1[i], gains.K_2[i], gains.Omega_1[i], gains.Omega_2[i], T=T,
                                    K_p=gains.K_p[i], L_gamma=float(Lg[i]), tde_order=tde_order, dof=DOF[i], **kw))
        except (OverflowError, FloatingPointError):
            raise GainsTooLarge(f"DSTA gains too large: with {largest_gain(gains, dof=i)} Theorem 1's bounds for "
                                f"{DOF[i]} overflow the float range (entries beyond 1.8e308)") from None
    return GainSetLMI(out, [float(x) for x in Lg], int(tde_order))


def lipschitz_from_series(v: np.ndarray, tau: np.ndarray, model) -> np.ndarray:
    """Estimate L_gamma per DOF (m/s^2) from a run: max_k |Gamma(k) - Gamma(k-1)| / T.

    Parameters
    ----------
    v : (N, 3) array
        Measured u, v, r at t_k.
    tau : (N, 3) array
        Applied tau(k).
    model : controllers.DesignModel
        The design model the controller used (A, B, T).

    Gamma(k) = v(k+1) - A v(k) - B tau(k) (eq. 7), k = 0..N-2.
    """
    v = np.asarray(v, float)
    tau = np.asarray(tau, float)
    G = v[1:] - v[:-1] @ np.asarray(model.A).T - tau[:-1] @ np.asarray(model.B).T
    return np.max(np.abs(np.diff(G, axis=0)), axis=0) / model.T
