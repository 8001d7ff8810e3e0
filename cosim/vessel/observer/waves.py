"""The wave-frequency motion model of a DP observer: one second-order linear system per DOF.

A vessel in waves moves at the wave frequency (first-order, oscillatory motion) on top of its
low-frequency motion (what the thrusters can and should control). DP observers model the
wave-frequency part of the measured pose eta_w as white noise through a lightly damped
second-order filter per DOF (Fossen 2021, §10.2.4, the linear approximation of a wave spectrum;
Balchen, Jenssen & Saelid 1976; Saelid, Jenssen & Balchen 1983):

    xi_dot = A_w xi + E_w w,   eta_w = C_w xi,   xi = [xi_1, xi_2] = [integral of eta_w, eta_w]

    A_w = [[0, 1], [-omega_0^2, -2 lambda omega_0]],   E_w = [0, K_w]^T,   C_w = [0, 1]

that is eta_w(s) = K_w s / (s^2 + 2 lambda omega_0 s + omega_0^2) w(s), with omega_0 the peak
(modal) frequency of the sea, omega_0 = 2 pi / Tp, and lambda the relative damping ratio of the
spectrum's approximation: lambda ~ 0.1 fits the JONSWAP spectrum's peak (Fossen 2021, §10.2.4,
who recommends about 0.1 for DP wave filters).

``motion`` (the standard deviation of eta_w per DOF: m, m, rad) sets the white noise's gain: for
unit-intensity white noise the output variance of K s / (s^2 + 2 lambda omega_0 s + omega_0^2) is
K^2 / (4 lambda omega_0) (the integral of |h(j omega)|^2 / (2 pi)), so K_w = sigma sqrt(4 lambda
omega_0). The vessel is assumed to hold station or move slowly (DP): at a forward speed U the
vessel meets the waves at the encounter frequency omega_0 - omega_0^2 U cos(beta) / g, which is
not modelled (3 % off at U = 0.5 m/s, Tp = 8 s in head seas).

The model is sampled exactly at the observer's step (:meth:`WaveModel.discrete`: Van Loan's
method for the process noise covariance).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

__all__ = ["DEFAULT_DAMPING", "WaveModel", "default_motion"]

#: lambda, the relative damping of the wave model: Fossen (2021, §10.2.4) recommends ~0.1
DEFAULT_DAMPING = 0.1


def default_motion(Hs: float | None, M=None) -> tuple[float, float, float]:
    """The wave-frequency pose's standard deviation (m, m, rad) assumed when none is given.

    A vessel short against the waves follows the surface: its surge and sway move as much as the
    elevation, whose standard deviation is Hs / 4 (Hs = 4 sqrt(m0)); without Hs, that of a 1 m sea.
    The heading moves as much at the yaw radius of gyration r_g = sqrt(m_33 / m_22) of the design
    model ``M`` (added inertia included): sigma_psi = sigma_y / r_g (without ``M``, r_g = 1 m). The
    yaw and sway channels of the observer are coupled through M and D, so their wave motions must be
    assumed in proportion: with the heading's assumed 30 times smaller than that (0.5 deg against
    0.25 m on the paper's vessel) the yaw notch fills up (the yaw rate of a wave at omega_0 passes at
    0.59 instead of 0.02) and a yaw wave leaks into the sway estimate (docs/observer.md). Only the
    ratio of these to the position noise and to the low-frequency model's noise shapes the filter
    (see :class:`cosim.vessel.observer.ObserverTuning`), and those defaults scale with them, so the
    level matters only against a real pose noise.
    """
    h = 1.0 if Hs is None or not Hs > 0.0 else float(Hs)
    r_g = 1.0 if M is None else math.sqrt(float(M[2][2]) / float(M[1][1]))
    return (h / 4.0, h / 4.0, h / 4.0 / r_g)


@dataclass(frozen=True)
class WaveModel:
    """The wave-frequency motion model of the module doc.

    Attributes
    ----------
    peak_period : float
        Tp, s: the sea's peak period; omega_0 = 2 pi / Tp.
    damping : float
        lambda (-), the model's relative damping ratio (default 0.1).
    motion : tuple of 3 floats or None
        Standard deviation of the wave-frequency pose in surge, sway and yaw (m, m, rad; BODY axes);
        None: :func:`default_motion` for ``Hs`` and the observer's design model (:meth:`for_model`).
    Hs : float or None
        The sea's significant wave height, m (for the default motion).
    """

    peak_period: float
    damping: float = DEFAULT_DAMPING
    motion: tuple[float, float, float] | None = None
    Hs: float | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.peak_period) and self.peak_period > 0.0):
            raise ValueError(f"wave model: peak period must be > 0 s, got {self.peak_period!r}")
        if not (0.0 < self.damping < 1.0):
            raise ValueError(f"wave model: damping must be in (0, 1), got {self.damping!r}")
        if self.motion is not None and (len(self.motion) != 3
                                        or not all(math.isfinite(s) and s > 0.0 for s in self.motion)):
            raise ValueError(f"wave model: motion must be three numbers > 0, got {self.motion!r}")

    def for_model(self, M) -> WaveModel:
        """This model with its motion given (the default for the design model's inertia ``M``)."""
        if self.motion is not None:
            return self
        return dataclasses.replace(self, motion=default_motion(self.Hs, M))

    @property
    def sigma(self) -> tuple[float, float, float]:
        """The motion's standard deviations (the default for a 1 m sea and r_g = 1 m if not given)."""
        return self.motion if self.motion is not None else default_motion(self.Hs)

    @property
    def omega0(self) -> float:
        """The peak frequency 2 pi / Tp, rad/s."""
        return 2.0 * math.pi / self.peak_period

    def continuous(self, dof: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(A_w, E_w, C_w) of DOF ``dof`` (0 surge, 1 sway, 2 yaw)."""
        w0, lam = self.omega0, self.damping
        A = np.array([[0.0, 1.0], [-w0 * w0, -2.0 * lam * w0]])
        E = np.array([[0.0], [self.sigma[dof] * math.sqrt(4.0 * lam * w0)]])
        C = np.array([[0.0, 1.0]])
        return A, E, C

    def discrete(self, dof: int, T: float) -> tuple[np.ndarray, np.ndarray]:
        """(Phi_w, Q_w): xi(k+1) = Phi_w xi(k) + w_k, cov(w_k) = Q_w = int_0^T e^(A s) E E^T e^(A^T s) ds.

        Van Loan (1978): expm([[-A, E E^T], [0, A^T]] T) = [[., G], [0, Phi^T]], Q = Phi G.
        """
        import scipy.linalg  # where it is used (see kalman._blocks)
        A, E, _ = self.continuous(dof)
        Z = np.zeros((4, 4))
        Z[:2, :2] = -A
        Z[:2, 2:] = E @ E.T
        Z[2:, 2:] = A.T
        X = scipy.linalg.expm(Z * T)
        Phi = X[2:, 2:].T
        Q = Phi @ X[:2, 2:]
        return Phi, 0.5 * (Q + Q.T)

    def spectrum(self, dof: int, omega: np.ndarray) -> np.ndarray:
        """The model's (one-sided in omega > 0, two-sided convention) power spectral density of
        eta_w, |h(j omega)|^2 (m^2 s/rad or rad^2 s/rad), for checks against a realisation."""
        w0, lam = self.omega0, self.damping
        K2 = self.sigma[dof] ** 2 * 4.0 * lam * w0
        w = np.asarray(omega, float)
        return K2 * w * w / ((w0 * w0 - w * w) ** 2 + (2.0 * lam * w0 * w) ** 2)
