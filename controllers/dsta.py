"""Discrete super-twisting algorithm (DSTA) with TDE (paper eqs. 11-13, 17; GA-DSTA = DSTA with
the GA's gains).

Target closed loop, componentwise with diagonal gains (eq. 11):

    s(k+1) = K_1 s(k) - T Omega_1 |s(k)|^(1/2) sgn s(k) + T zeta(k)
    zeta(k+1) = K_2 zeta(k) - T Omega_2 sgn s(k),        zeta(0) = 0,   sgn 0 = 0.

Sign of the reaching term: the shared solve of :mod:`controllers.base` yields, on the design
model with exact Gamma_hat and the preview reference, s(k+1) = -w(k). Hence

    w(k) = -K_1 s(k) + T Omega_1 |s(k)|^(1/2) sgn s(k) - T zeta(k)
    =>  s(k+1) = -w(k) = +K_1 s(k) - T Omega_1 |s|^(1/2) sgn s + T zeta(k)      (eq. 11)

and substituting w into the shared solve reproduces eq. 13 term by term
(K_p B tau = K_p v_d(k+1) - K_p A v - K_p Gamma_hat - K_1 s + T Omega_1 |s|^(1/2) sgn s - T zeta).
"""
from __future__ import annotations

from math import sqrt
from typing import ClassVar

from controllers.base import SlidingModeController
from controllers.gains import DSTAGains

__all__ = ["DSTA"]

_ZERO3 = (0.0, 0.0, 0.0)


class DSTA(SlidingModeController):
    """DSTA slave (see :class:`~controllers.base.SlidingModeController` for ports and options).

    Own state: zeta (3 floats, units of s per second), zero at start.
    """

    law: ClassVar[str] = "dsta"
    gains_type: ClassVar[type] = DSTAGains
    gains: DSTAGains           # the constructor checks it is a gains_type

    def _init_law(self) -> None:
        g, T = self.gains, self.T
        # (K_1, T Omega_1, T, K_2, T Omega_2), each per DOF where diagonal
        self._lc = (g.K_1 + tuple(T * x for x in g.Omega_1) + (T,) + g.K_2
                    + tuple(T * x for x in g.Omega_2))
        self._zeta = _ZERO3

    @property
    def zeta(self) -> tuple[float, float, float]:
        """zeta(k) of eq. 11 for the next sample (after a step: zeta(k+1))."""
        return self._zeta

    def _reaching(self, s1: float, s2: float, s3: float) -> tuple[float, float, float]:
        k11, k12, k13, a1, a2, a3, T, k21, k22, k23, b1, b2, b3 = self._lc
        z1, z2, z3 = self._zeta
        # Branches on the sign instead of sgn arithmetic: half the cost per DOF. s = 0 (and
        # NaN, which then propagates through -K_1 s) takes sgn s = 0 (paper, after eq. 11).
        w1 = -k11 * s1 - T * z1
        if s1 > 0.0:
            w1 += a1 * sqrt(s1)
            z1 = k21 * z1 - b1
        elif s1 < 0.0:
            w1 -= a1 * sqrt(-s1)
            z1 = k21 * z1 + b1
        else:
            z1 = k21 * z1
        w2 = -k12 * s2 - T * z2
        if s2 > 0.0:
            w2 += a2 * sqrt(s2)
            z2 = k22 * z2 - b2
        elif s2 < 0.0:
            w2 -= a2 * sqrt(-s2)
            z2 = k22 * z2 + b2
        else:
            z2 = k22 * z2
        w3 = -k13 * s3 - T * z3
        if s3 > 0.0:
            w3 += a3 * sqrt(s3)
            z3 = k23 * z3 - b3
        elif s3 < 0.0:
            w3 -= a3 * sqrt(-s3)
            z3 = k23 * z3 + b3
        else:
            z3 = k23 * z3
        self._zeta = (z1, z2, z3)
        return (w1, w2, w3)

    def _reaching_conditioned(self, s1: float, s2: float, s3: float,
                              h1: float, h2: float, h3: float) -> tuple[float, float, float]:
        """:meth:`_reaching` with conditional integration of zeta (anti-windup, base module doc).

        The sgn-term of zeta's update raises K_p B tau in DOF i by T^2 Omega_2 sgn s_i; where the
        allocation already fell short in that direction (h_i sgn s_i > 0) only the decay K_2 acts.
        """
        k11, k12, k13, a1, a2, a3, T, k21, k22, k23, b1, b2, b3 = self._lc
        z1, z2, z3 = self._zeta
        w1 = -k11 * s1 - T * z1
        if s1 > 0.0:
            w1 += a1 * sqrt(s1)
            z1 = k21 * z1 if h1 > 0.0 else k21 * z1 - b1
        elif s1 < 0.0:
            w1 -= a1 * sqrt(-s1)
            z1 = k21 * z1 if h1 < 0.0 else k21 * z1 + b1
        else:
            z1 = k21 * z1
        w2 = -k12 * s2 - T * z2
        if s2 > 0.0:
            w2 += a2 * sqrt(s2)
            z2 = k22 * z2 if h2 > 0.0 else k22 * z2 - b2
        elif s2 < 0.0:
            w2 -= a2 * sqrt(-s2)
            z2 = k22 * z2 if h2 < 0.0 else k22 * z2 + b2
        else:
            z2 = k22 * z2
        w3 = -k13 * s3 - T * z3
        if s3 > 0.0:
            w3 += a3 * sqrt(s3)
            z3 = k23 * z3 if h3 > 0.0 else k23 * z3 - b3
        elif s3 < 0.0:
            w3 -= a3 * sqrt(-s3)
            z3 = k23 * z3 if h3 < 0.0 else k23 * z3 + b3
        else:
            z3 = k23 * z3
        self._zeta = (z1, z2, z3)
        return (w1, w2, w3)

    def _reset_law(self) -> None:
        self._zeta = _ZERO3

    def _get_law_state(self) -> tuple:
        return self._zeta

    def _set_law_state(self, state: tuple) -> None:
        z = tuple(float(x) for x in state)
        if len(z) != 3:
            raise ValueError("DSTA state must be zeta (3 floats)")
        self._zeta = z
