"""A model-based velocity observer for vessels that publish only their pose (what DP systems use).

Differencing the pose gives the controllers velocities with a lag and noise that the nearly
deadbeat TDE loop does not tolerate. This observer runs the design model (M_hat, D_hat) with the
force actually applied and corrects it with the measured pose, as a DP system's observer does
(Fossen 2021, ch. 13: a Kalman filter with a bias state, the heading measured):

    nu(k+1)  = A_d nu(k) + B_d (tau(k) + b(k))            (ZOH of M_hat nu_dot + D_hat nu = tau + b)
    p(k+1)   = p(k) + E nu(k) + F (tau(k) + b(k))         (the body-frame displacement over the sample)
    b(k+1)   = b(k)                                        (a slowly varying force the model lacks)
    y(k)     = p(k)                                        (the pose, rotated into BODY)

with E = int_0^T e^(A_c s) ds and F = int_0^T int_0^t e^(A_c s) ds dt B_c (exact for the held
force). Rotating by the measured heading makes this model the same at every heading, so one
steady-state Kalman gain L (9 x 3, ``scipy.linalg.solve_discrete_are``) serves every sample
(the passive-observer idea of Fossen and Strand): the pose innovation is rotated into BODY with
the measured heading, and the corrections are rotated back.

Noise assumptions (the tuning, ``[velocity]`` in a plant mapping): ``position_noise`` (m, m, rad,
the pose's standard deviation), ``acceleration_noise`` (m/s2, m/s2, rad/s2 per sample: how far the
model's acceleration may be off), ``bias_noise`` (m/s2, m/s2, rad/s2 per sample: how fast the bias
wanders). The bias is a force, scaled by M_hat, so the defaults fit a vessel of any size.

:meth:`PoseObserver.lti` is the observer as a linear system (inputs pose and tau, output nu_hat)
for the closed-loop analysis, which thus covers the estimator too.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.linalg

__all__ = ["ObserverTuning", "PoseObserver", "backward_difference_lti", "filtered_difference_lti"]


@dataclass(frozen=True)
class ObserverTuning:
    """Noise assumptions of :class:`PoseObserver` (see the module doc); SI per DOF."""

    # Defaults for a simulated vessel whose pose is exact to far below a millimetre: measured on
    # our F2 FMU mapped positions-only on the gentle reference (scenarios/gentle.toml), they keep
    # the velocity estimate within 3e-7 m/s (rad/s) RMS of the FMU's own velocities; a 100x looser
    # pose noise lets the estimate lag (4e-5 m/s: a hundred times worse), a 100x tighter one
    # starts to amplify the loop's own jitter (DSMR's yaw estimate error grows 20-fold).
    position_noise: tuple[float, float, float] = (1e-5, 1e-5, 3e-7)
    acceleration_noise: tuple[float, float, float] = (0.5, 0.5, 1.0)
    bias_noise: tuple[float, float, float] = (0.5, 0.5, 1.0)


def _blocks(Ac: np.ndarray, Bc: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(A_d, B_d, E, F) of the module doc from one matrix exponential."""
    Z = np.zeros((9, 9))
    Z[:3, :3] = Ac
    Z[:3, 3:6] = np.eye(3)
    Z[3:6, 6:9] = np.eye(3)
    X = scipy.linalg.expm(Z * T)
    G1, G2 = X[:3, 3:6], X[:3, 6:9]
    return X[:3, :3], G1 @ Bc, G1, G2 @ Bc


class PoseObserver:
    """The observer of the module doc, for the design pair (M_hat, D_hat), at sampling time T (s).

    Per sample call :meth:`update` with the pose measured at t_k+1 and the force applied over
    [t_k, t_k+1); it returns nu_hat(t_k+1) (m/s, m/s, rad/s). Float arithmetic only (the mapped
    plant calls it every step).
    """

    def __init__(self, M: np.ndarray, D: np.ndarray, T: float, tuning: ObserverTuning | None = None):
        self.tuning = tuning = tuning or ObserverTuning()
        M = np.asarray(M, float)
        D = np.asarray(D, float)
        Minv = np.linalg.inv(M)
        Ac, Bc = -Minv @ D, Minv
        Ad, Bd, E, F = _blocks(Ac, Bc, T)
        self.T = float(T)
        # x = [p, nu, b]; process noise: acceleration on nu (through B_d M) and a random walk of b
        Phi = np.block([[np.eye(3), E, F], [np.zeros((3, 3)), Ad, Bd], [np.zeros((3, 6)), np.eye(3)]])
        Gam = np.vstack([F, Bd, np.zeros((3, 3))])
        H = np.hstack([np.eye(3), np.zeros((3, 6))])
        qa = np.diag(np.asarray(tuning.acceleration_noise, float) ** 2)
        qb = M @ np.diag(np.asarray(tuning.bias_noise, float) ** 2) @ M.T
        Gw = np.vstack([F @ M, Bd @ M, np.zeros((3, 3))])
        Q = Gw @ qa @ Gw.T
        Q[6:, 6:] += qb
        R = np.diag(np.asarray(tuning.position_noise, float) ** 2)
        P = scipy.linalg.solve_discrete_are(Phi.T, H.T, Q, R)
        S = H @ P @ H.T + R
        #: the filter gain: x+ = x- + L (y - H x-), 9 x 3
        self.L = P @ H.T @ np.linalg.inv(S)
        self.Phi, self.Gam, self.H = Phi, Gam, H
        f = lambda X: tuple(float(x) for x in np.asarray(X).ravel())  # noqa: E731
        # float tuples for the per-sample path (row-major)
        self._c = (f(Ad), f(Bd), f(E), f(F), f(self.L))
        self.reset()

    def reset(self, nu0: Sequence[float] = (0.0, 0.0, 0.0), eta0: Sequence[float] | None = None) -> None:
        """Start from nu0 and the pose eta0 (taken from the first measurement when None)."""
        self._nu = [float(x) for x in nu0]
        self._b = [0.0, 0.0, 0.0]
        self._eta = None if eta0 is None else [float(x) for x in eta0]

    def update(self, x: float, y: float, psi: float, X: float, Y: float, N: float) -> tuple[float, float, float]:
        """nu_hat(k+1) from the pose (x, y, psi) at t_k+1 (m, m, rad; NED) and tau(k) (N, N, N m)."""
        if self._eta is None:
            self._eta = [x, y, psi]
            return (self._nu[0], self._nu[1], self._nu[2])
        Ad, Bd, E, F, L = self._c
        n0, n1, n2 = self._nu
        b0, b1, b2 = self._b
        f0, f1, f2 = X + b0, Y + b1, N + b2
        # predict: body displacement over the sample, rotated with the mid-sample heading
        d0 = E[0] * n0 + E[1] * n1 + E[2] * n2 + F[0] * f0 + F[1] * f1 + F[2] * f2
        d1 = E[3] * n0 + E[4] * n1 + E[5] * n2 + F[3] * f0 + F[4] * f1 + F[5] * f2
        d2 = E[6] * n0 + E[7] * n1 + E[8] * n2 + F[6] * f0 + F[7] * f1 + F[8] * f2
        ex, ey, ep = self._eta
        pm = ep + 0.5 * d2
        c, s = math.cos(pm), math.sin(pm)
        px, py, pp = ex + c * d0 - s * d1, ey + s * d0 + c * d1, ep + d2
        m0 = Ad[0] * n0 + Ad[1] * n1 + Ad[2] * n2 + Bd[0] * f0 + Bd[1] * f1 + Bd[2] * f2
        m1 = Ad[3] * n0 + Ad[4] * n1 + Ad[5] * n2 + Bd[3] * f0 + Bd[4] * f1 + Bd[5] * f2
        m2 = Ad[6] * n0 + Ad[7] * n1 + Ad[8] * n2 + Bd[6] * f0 + Bd[7] * f1 + Bd[8] * f2
        # innovation in BODY with the measured heading
        c, s = math.cos(psi), math.sin(psi)
        wx, wy = x - px, y - py
        i0, i1, i2 = c * wx + s * wy, -s * wx + c * wy, psi - pp
        g = [L[3 * k] * i0 + L[3 * k + 1] * i1 + L[3 * k + 2] * i2 for k in range(9)]
        self._eta = [px + c * g[0] - s * g[1], py + s * g[0] + c * g[1], pp + g[2]]
        self._nu = [m0 + g[3], m1 + g[4], m2 + g[5]]
        self._b = [b0 + g[6], b1 + g[7], b2 + g[8]]
        return (self._nu[0], self._nu[1], self._nu[2])

    def get_state(self) -> tuple:
        return (tuple(self._nu), tuple(self._b), None if self._eta is None else tuple(self._eta))

    def set_state(self, state: tuple) -> None:
        nu, b, eta = state
        self._nu, self._b, self._eta = list(nu), list(b), None if eta is None else list(eta)

    @property
    def bias(self) -> tuple[float, float, float]:
        """The estimated force the model lacks, N, N, N m (BODY)."""
        return (self._b[0], self._b[1], self._b[2])

    def lti(self):
        """The observer linearised at heading 0 as a ``control.StateSpace`` (dt = T).

        Inputs ``eta[i]`` (the pose measured at t_k) and ``tau[i]`` (the force applied from t_k),
        output ``v[i]`` = nu_hat(t_k). The filter x(k) = K Phi x(k-1) + K Gam tau(k-1) + L y(k),
        K = I - L H, has a direct feedthrough of y(k); with the state xi(k) = x(k) - L y(k):

            xi(k+1) = K Phi xi(k) + K Phi L y(k) + K Gam tau(k),   nu_hat(k) = C xi(k) + C L y(k),

        C = [0 I 0] picking nu out of x = [p, nu, b].
        """
        import control as ct
        K = np.eye(9) - self.L @ self.H
        A = K @ self.Phi
        C = np.hstack([np.zeros((3, 3)), np.eye(3), np.zeros((3, 3))])
        return ct.ss(A, np.hstack([A @ self.L, K @ self.Gam]), C, np.hstack([C @ self.L, np.zeros((3, 3))]),
                     dt=self.T, inputs=[f"eta[{i}]" for i in range(3)] + [f"tau[{i}]" for i in range(3)],
                     outputs=[f"v[{i}]" for i in range(3)], name="observer")


def backward_difference_lti(T: float):
    """The mapping's ``backward`` velocity estimate (3 eta_k - 4 eta_k-1 + eta_k-2) / (2 T), linearised
    at heading 0, as a ``control.StateSpace``: inputs ``eta[i]``, outputs ``v[i]``."""
    import control as ct
    I3, Z3 = np.eye(3), np.zeros((3, 3))
    # state [eta(k-1), eta(k-2)]
    A = np.block([[Z3, Z3], [I3, Z3]])
    B = np.vstack([I3, Z3])
    C = np.hstack([-4.0 * I3, I3]) / (2.0 * T)
    D = 3.0 * I3 / (2.0 * T)
    return ct.ss(A, B, C, D, dt=T, inputs=[f"eta[{i}]" for i in range(3)], outputs=[f"v[{i}]" for i in range(3)],
                 name="estimator")


def filtered_difference_lti(T: float, time_constant: float):
    """The ``filtered`` estimate: :func:`backward_difference_lti` through the first-order low-pass
    nu_f(k) = nu_f(k-1) + a (nu(k) - nu_f(k-1)), a = T / (time_constant + T)."""
    import control as ct
    a = T / (time_constant + T)
    lp = ct.ss((1.0 - a) * np.eye(3), a * np.eye(3), (1.0 - a) * np.eye(3), a * np.eye(3), dt=T,
               inputs=[f"w[{i}]" for i in range(3)], outputs=[f"v[{i}]" for i in range(3)])
    bd = backward_difference_lti(T)
    return ct.ss(ct.series(bd, lp), inputs=bd.input_labels, outputs=lp.output_labels, name="estimator")
