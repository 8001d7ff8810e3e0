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
steady-state Kalman gain L (``scipy.linalg.solve_discrete_are``) serves every sample (the
passive-observer idea of Fossen and Strand 1999): the pose innovation is rotated into BODY with
the measured heading, and the corrections are rotated back.

**Wave filtering** (``waves``, a :class:`~cosim.vessel.observer.waves.WaveModel`): the measured
pose is then the low-frequency pose plus the wave-frequency motion, y(k) = p(k) + eta_w(k), and the
state grows by the wave model's xi = [xi_1, xi_2] per DOF (Fossen 2021, §13.3: the Kalman filter
with wave-frequency states; Saelid, Jenssen & Balchen 1983). The filter separates the two by their
models: nu_hat and the pose p_hat are the **low-frequency** estimates the controllers should act
on, and the transfer from the measured pose to them has transmission zeros at the wave model's
poles (a notch at omega_0, of a depth set by the noise assumptions). The wave states are kept in
NED (the sea does not turn with the vessel) and corrected through the same rotation.

Noise assumptions (the tuning, ``[velocity]`` in a plant mapping, :class:`ObserverTuning`):
``position_noise`` (m, m, rad, the pose's standard deviation), ``acceleration_noise`` (m/s2, m/s2,
rad/s2 per sample: how far the model's acceleration may be off), ``bias_noise`` (m/s2, m/s2, rad/s2
per sample: how fast the bias wanders). The bias and the acceleration noise are forces, scaled by
M_hat, so the defaults fit a vessel of any size. With waves the defaults of the last two scale with
the sea instead (:meth:`ObserverTuning.resolve`), so that the filter's shape relative to omega_0 is
the same for every peak period.

:meth:`PoseObserver.lti` is the observer as a linear system (inputs pose and tau, output nu_hat,
optionally the low-frequency pose) for the closed-loop analysis, which thus covers the estimator too.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from cosim.vessel.observer.waves import WaveModel

__all__ = ["ObserverTuning", "PoseObserver", "WAVE_ACCELERATION_INTENSITY", "WAVE_BIAS_INTENSITY"]

Triple = tuple[float, float, float]

#: kappa_a, kappa_b of :meth:`ObserverTuning.resolve`: the low-frequency model's noise intensities
#: with waves, relative to the wave model's (q_a = kappa_a omega_0^3 sigma^2, q_b = kappa_b omega_0^5
#: sigma^2, per DOF). Chosen on the paper's vessel (docs/observer.md, "Tuning"): the velocity
#: estimate's gain from the measured pose at omega_0 is 0.11 (-19 dB) for every Tp.
WAVE_ACCELERATION_INTENSITY = 1e-3
WAVE_BIAS_INTENSITY = 1e-6


@dataclass(frozen=True)
class ObserverTuning:
    """Noise assumptions of :class:`PoseObserver` (see the module doc); SI per DOF.

    A field left at None takes its default for the observer's mode (:meth:`resolve`).
    """

    # Defaults for a simulated vessel whose pose is exact to far below a millimetre: measured on
    # our F2 FMU mapped positions-only on the gentle reference (scenarios/gentle.toml), they keep
    # the velocity estimate within 3e-7 m/s (rad/s) RMS of the FMU's own velocities; a 100x looser
    # pose noise lets the estimate lag (4e-5 m/s: a hundred times worse), a 100x tighter one
    # starts to amplify the loop's own jitter (DSMR's yaw estimate error grows 20-fold).
    position_noise: Triple | None = None
    acceleration_noise: Triple | None = None
    bias_noise: Triple | None = None

    #: the defaults without waves
    POSITION_NOISE = (1e-5, 1e-5, 3e-7)
    ACCELERATION_NOISE = (0.5, 0.5, 1.0)
    BIAS_NOISE = (0.5, 0.5, 1.0)

    def resolve(self, waves: WaveModel | None = None, T: float = 0.01) -> tuple[Triple, Triple, Triple]:
        """(position_noise, acceleration_noise, bias_noise), defaults filled in.

        Without waves the constants above. With waves the low-frequency model must leave the
        wave band to the wave states, so its noise scales with the wave model's: a continuous
        acceleration intensity q_a = kappa_a omega_0^3 sigma_i^2 and a bias intensity
        q_b = kappa_b omega_0^5 sigma_i^2 per DOF (sigma_i the wave motion's standard deviation),
        given per sample as sqrt(q / T). With a pose noise well below sigma the filter's
        frequency response is then a function of omega / omega_0 alone (the ratio of the
        low-frequency spectrum q_a / omega^4 to the wave spectrum at its peak, sigma^2 / (lambda
        omega_0), does not depend on omega_0), so the notch keeps its depth for every peak period.
        """
        pos = self.position_noise or self.POSITION_NOISE
        if waves is None:
            return pos, self.acceleration_noise or self.ACCELERATION_NOISE, self.bias_noise or self.BIAS_NOISE
        w0 = waves.omega0

        def scaled(kappa: float, power: int) -> Triple:
            s = [math.sqrt(kappa * w0 ** power * sig * sig / T) for sig in waves.sigma]
            return (s[0], s[1], s[2])
        return (pos, self.acceleration_noise or scaled(WAVE_ACCELERATION_INTENSITY, 3),
                self.bias_noise or scaled(WAVE_BIAS_INTENSITY, 5))


def _blocks(Ac: np.ndarray, Bc: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(A_d, B_d, E, F) of the module doc from one matrix exponential."""
    # scipy.linalg where it is used: a worker that never builds an observer skips its import (~0.5 s)
    import scipy.linalg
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
    plant calls it every step). With ``waves`` the estimates are the low-frequency ones and
    :attr:`pose` holds the low-frequency pose eta_hat_LF.

    State x = [p, nu, b] (9), with waves [p, nu, b, xi_1, xi_2] (15; xi_j one per DOF).
    """

    def __init__(self, M: np.ndarray, D: np.ndarray, T: float, tuning: ObserverTuning | None = None,
                 waves: WaveModel | None = None):
        import scipy.linalg
        self.tuning = tuning = tuning or ObserverTuning()
        M = np.asarray(M, float)
        self.waves = waves = None if waves is None else waves.for_model(M)
        pos, acc, bias = tuning.resolve(waves, T)
        D = np.asarray(D, float)
        Minv = np.linalg.inv(M)
        Ac, Bc = -Minv @ D, Minv
        Ad, Bd, E, F = _blocks(Ac, Bc, T)
        self.T = float(T)
        # x = [p, nu, b]; process noise: acceleration on nu (through B_d M) and a random walk of b
        Phi = np.block([[np.eye(3), E, F], [np.zeros((3, 3)), Ad, Bd], [np.zeros((3, 6)), np.eye(3)]])
        Gam = np.vstack([F, Bd, np.zeros((3, 3))])
        H = np.hstack([np.eye(3), np.zeros((3, 6))])
        qa = np.diag(np.asarray(acc, float) ** 2)
        qb = M @ np.diag(np.asarray(bias, float) ** 2) @ M.T
        Gw = np.vstack([F @ M, Bd @ M, np.zeros((3, 3))])
        Q = Gw @ qa @ Gw.T
        Q[6:, 6:] += qb
        if waves is not None:
            # + [xi_1 (3), xi_2 (3)]: one sampled wave model per DOF; y = p + xi_2
            Phi_w, Q_w = np.zeros((6, 6)), np.zeros((6, 6))
            for i in range(3):
                P2, Q2 = waves.discrete(i, T)
                Phi_w[np.ix_((i, 3 + i), (i, 3 + i))] = P2
                Q_w[np.ix_((i, 3 + i), (i, 3 + i))] = Q2
            Phi = scipy.linalg.block_diag(Phi, Phi_w)
            Q = scipy.linalg.block_diag(Q, Q_w)
            Gam = np.vstack([Gam, np.zeros((6, 3))])
            H = np.hstack([H, np.zeros((3, 3)), np.eye(3)])
            self._w = tuple(float(x) for x in Phi_w[np.ix_((0, 3), (0, 3))].ravel())
        R = np.diag(np.asarray(pos, float) ** 2)
        P = scipy.linalg.solve_discrete_are(Phi.T, H.T, Q, R)
        S = H @ P @ H.T + R
        #: the filter gain: x+ = x- + L (y - H x-), 9 x 3 (15 x 3 with waves)
        self.L = P @ H.T @ np.linalg.inv(S)
        #: the steady-state covariance of the prediction error x - x- (:meth:`error_covariance`)
        self.P = P
        self.Phi, self.Gam, self.H, self.Q, self.R = Phi, Gam, H, Q, R
        f = lambda X: tuple(float(x) for x in np.asarray(X).ravel())  # noqa: E731
        # float tuples for the per-sample path (row-major)
        self._c = (f(Ad), f(Bd), f(E), f(F), f(self.L))
        if waves is not None:
            self.update = self._update_waves          # type: ignore[method-assign]
        self.reset()

    @property
    def n_states(self) -> int:
        return self.Phi.shape[0]

    def error_covariance(self) -> np.ndarray:
        """The steady-state covariance of the filtered error x - x_hat, (I - L H) P (state order
        of the class doc): what the estimate's error is when the truth follows the model with the
        assumed noise."""
        K = np.eye(self.n_states) - self.L @ self.H
        return K @ self.P @ K.T + self.L @ self.R @ self.L.T

    def reset(self, nu0: Sequence[float] = (0.0, 0.0, 0.0), eta0: Sequence[float] | None = None) -> None:
        """Start from nu0 and the pose eta0 (taken from the first measurement when None); no bias,
        no wave motion."""
        self._nu = [float(x) for x in nu0]
        self._b = [0.0, 0.0, 0.0]
        self._eta = None if eta0 is None else [float(x) for x in eta0]
        self._xi = [0.0] * 6
        self._psi_meas = 0.0 if eta0 is None else float(eta0[2])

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
        g0 = L[0] * i0 + L[1] * i1 + L[2] * i2
        g1 = L[3] * i0 + L[4] * i1 + L[5] * i2
        g2 = L[6] * i0 + L[7] * i1 + L[8] * i2
        g3 = L[9] * i0 + L[10] * i1 + L[11] * i2
        g4 = L[12] * i0 + L[13] * i1 + L[14] * i2
        g5 = L[15] * i0 + L[16] * i1 + L[17] * i2
        g6 = L[18] * i0 + L[19] * i1 + L[20] * i2
        g7 = L[21] * i0 + L[22] * i1 + L[23] * i2
        g8 = L[24] * i0 + L[25] * i1 + L[26] * i2
        self._eta = [px + c * g0 - s * g1, py + s * g0 + c * g1, pp + g2]
        nu = (m0 + g3, m1 + g4, m2 + g5)
        self._nu = list(nu)
        self._b = [b0 + g6, b1 + g7, b2 + g8]
        return nu

    def _update_waves(self, x: float, y: float, psi: float, X: float, Y: float,
                      N: float) -> tuple[float, float, float]:
        """:meth:`update` with the wave states (the same prediction of p, nu, b; see the class doc)."""
        if self._eta is None:
            self._eta = [x, y, psi]
            self._psi_meas = psi
            return (self._nu[0], self._nu[1], self._nu[2])
        Ad, Bd, E, F, L = self._c
        w11, w12, w21, w22 = self._w
        n0, n1, n2 = self._nu
        b0, b1, b2 = self._b
        f0, f1, f2 = X + b0, Y + b1, N + b2
        d0 = E[0] * n0 + E[1] * n1 + E[2] * n2 + F[0] * f0 + F[1] * f1 + F[2] * f2
        d1 = E[3] * n0 + E[4] * n1 + E[5] * n2 + F[3] * f0 + F[4] * f1 + F[5] * f2
        d2 = E[6] * n0 + E[7] * n1 + E[8] * n2 + F[6] * f0 + F[7] * f1 + F[8] * f2
        ex, ey, ep = self._eta
        # the displacement turned with the measured heading (mid-sample), not the estimated one: the
        # estimate's error would otherwise enter the predicted position as (speed x heading error),
        # which the slow wave filter does not correct in time (above ~0.7 m/s it grows without
        # bound); with the measured heading the kinematics are known, as in Fossen and Strand's
        # passive observer
        pm = 0.5 * (self._psi_meas + psi)
        self._psi_meas = psi
        c, s = math.cos(pm), math.sin(pm)
        px, py, pp = ex + c * d0 - s * d1, ey + s * d0 + c * d1, ep + d2
        m0 = Ad[0] * n0 + Ad[1] * n1 + Ad[2] * n2 + Bd[0] * f0 + Bd[1] * f1 + Bd[2] * f2
        m1 = Ad[3] * n0 + Ad[4] * n1 + Ad[5] * n2 + Bd[3] * f0 + Bd[4] * f1 + Bd[5] * f2
        m2 = Ad[6] * n0 + Ad[7] * n1 + Ad[8] * n2 + Bd[6] * f0 + Bd[7] * f1 + Bd[8] * f2
        # the wave states (NED), each DOF's [xi_1, xi_2] through the same Phi_w
        a0, a1, a2, e0, e1, e2 = self._xi
        q0, q1, q2 = w11 * a0 + w12 * e0, w11 * a1 + w12 * e1, w11 * a2 + w12 * e2
        h0, h1, h2 = w21 * a0 + w22 * e0, w21 * a1 + w22 * e1, w21 * a2 + w22 * e2
        # innovation y - (p + eta_w), in BODY with the measured heading
        c, s = math.cos(psi), math.sin(psi)
        wx, wy = x - px - h0, y - py - h1
        i0, i1, i2 = c * wx + s * wy, -s * wx + c * wy, psi - pp - h2
        g0 = L[0] * i0 + L[1] * i1 + L[2] * i2
        g1 = L[3] * i0 + L[4] * i1 + L[5] * i2
        g2 = L[6] * i0 + L[7] * i1 + L[8] * i2
        g3 = L[9] * i0 + L[10] * i1 + L[11] * i2
        g4 = L[12] * i0 + L[13] * i1 + L[14] * i2
        g5 = L[15] * i0 + L[16] * i1 + L[17] * i2
        g6 = L[18] * i0 + L[19] * i1 + L[20] * i2
        g7 = L[21] * i0 + L[22] * i1 + L[23] * i2
        g8 = L[24] * i0 + L[25] * i1 + L[26] * i2
        g9 = L[27] * i0 + L[28] * i1 + L[29] * i2
        g10 = L[30] * i0 + L[31] * i1 + L[32] * i2
        g11 = L[33] * i0 + L[34] * i1 + L[35] * i2
        g12 = L[36] * i0 + L[37] * i1 + L[38] * i2
        g13 = L[39] * i0 + L[40] * i1 + L[41] * i2
        g14 = L[42] * i0 + L[43] * i1 + L[44] * i2
        # corrections: BODY -> NED for the horizontal pose and wave states (tuples: no copies)
        self._eta = (px + c * g0 - s * g1, py + s * g0 + c * g1, pp + g2)           # type: ignore[assignment]
        self._xi = (q0 + c * g9 - s * g10, q1 + s * g9 + c * g10, q2 + g11,       # type: ignore[assignment]
                    h0 + c * g12 - s * g13, h1 + s * g12 + c * g13, h2 + g14)
        self._nu = nu = (m0 + g3, m1 + g4, m2 + g5)                                 # type: ignore[assignment]
        self._b = (b0 + g6, b1 + g7, b2 + g8)                                       # type: ignore[assignment]
        return nu

    def get_state(self) -> tuple:
        return (tuple(self._nu), tuple(self._b), None if self._eta is None else tuple(self._eta), tuple(self._xi),
                self._psi_meas)

    def set_state(self, state: tuple) -> None:
        nu, b, eta, xi, self._psi_meas = state
        self._nu, self._b, self._eta, self._xi = list(nu), list(b), None if eta is None else list(eta), list(xi)

    @property
    def bias(self) -> tuple[float, float, float]:
        """The estimated force the model lacks, N, N, N m (BODY)."""
        return (self._b[0], self._b[1], self._b[2])

    @property
    def pose(self) -> tuple[float, float, float]:
        """The (low-frequency, with waves) pose estimate eta_hat, m, m, rad (NED); the last
        measurement before the first update."""
        e = self._eta if self._eta is not None else (0.0, 0.0, 0.0)
        return (e[0], e[1], e[2])

    @property
    def wave_pose(self) -> tuple[float, float, float]:
        """The wave-frequency pose estimate eta_w_hat, m, m, rad (NED; zero without waves)."""
        return (self._xi[3], self._xi[4], self._xi[5])

    def lti(self, pose: bool = False):
        """The observer linearised at heading 0 as a ``control.StateSpace`` (dt = T).

        Inputs ``eta[i]`` (the pose measured at t_k) and ``tau[i]`` (the force applied from t_k),
        output ``v[i]`` = nu_hat(t_k) (and with ``pose`` also ``eta_lf[i]`` = p_hat(t_k)). The
        filter x(k) = K Phi x(k-1) + K Gam tau(k-1) + L y(k), K = I - L H, has a direct
        feedthrough of y(k); with the state xi(k) = x(k) - L y(k):

            xi(k+1) = K Phi xi(k) + K Phi L y(k) + K Gam tau(k),   nu_hat(k) = C xi(k) + C L y(k),

        C = [0 I 0 ...] picking nu out of x = [p, nu, b, ...].
        """
        import control as ct
        n = self.n_states
        K = np.eye(n) - self.L @ self.H
        A = K @ self.Phi
        C = np.zeros((3, n))
        C[:, 3:6] = np.eye(3)
        outputs = [f"v[{i}]" for i in range(3)]
        if pose:
            Cp = np.zeros((3, n))
            Cp[:, 0:3] = np.eye(3)
            C = np.vstack([C, Cp])
            outputs += [f"eta_lf[{i}]" for i in range(3)]
        return ct.ss(A, np.hstack([A @ self.L, K @ self.Gam]), C, np.hstack([C @ self.L, np.zeros((len(C), 3))]),
                     dt=self.T, inputs=[f"eta[{i}]" for i in range(3)] + [f"tau[{i}]" for i in range(3)],
                     outputs=outputs, name="observer")
