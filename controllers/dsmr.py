"""Discrete sliding-mode control with Gao's reaching law (DSMR, the paper's ref. [45]) and TDE.

Target closed loop, componentwise with diagonal gains:

    s(k+1) = (I - q T) s(k) - epsilon T sgn s(k),        sgn 0 = 0.

Sign of the reaching term: the shared solve of :mod:`controllers.base` yields, on the design
model with exact Gamma_hat and the preview reference, s(k+1) = -w(k). Hence

    w(k) = -(I - q T) s(k) + epsilon T sgn s(k)
    =>  s(k+1) = -w(k) = (I - q T) s(k) - epsilon T sgn s(k).

i.e. K_p B tau = K_p v_d+ - K_p A v - K_p Gamma_hat - (I - qT) s + eps T sgn s, the DSMR law
"solved for tau the same way" as eq. 13 (docs/controllers.md). The TDE is the shared one (order 0 = off).
"""
from __future__ import annotations

from typing import ClassVar

from controllers.base import SlidingModeController
from controllers.gains import DSMRGains

__all__ = ["DSMR"]


class DSMR(SlidingModeController):
    """DSMR slave (see :class:`~controllers.base.SlidingModeController` for ports and options).

    Stateless apart from the shared TDE.
    """

    law: ClassVar[str] = "dsmr"
    gains_type: ClassVar[type] = DSMRGains
    gains: DSMRGains           # the constructor checks it is a gains_type

    def _init_law(self) -> None:
        g, T = self.gains, self.T
        # (1 - q T, epsilon T) per DOF
        self._lc = tuple(1.0 - q * T for q in g.q) + tuple(e * T for e in g.epsilon)

    def _reaching(self, s1: float, s2: float, s3: float) -> tuple[float, float, float]:
        c1, c2, c3, e1, e2, e3 = self._lc
        # sgn by branches (cheaper than arithmetic on bools); s = 0 or NaN -> sgn s = 0
        w1 = -c1 * s1
        if s1 > 0.0:
            w1 += e1
        elif s1 < 0.0:
            w1 -= e1
        w2 = -c2 * s2
        if s2 > 0.0:
            w2 += e2
        elif s2 < 0.0:
            w2 -= e2
        w3 = -c3 * s3
        if s3 > 0.0:
            w3 += e3
        elif s3 < 0.0:
            w3 -= e3
        return (w1, w2, w3)
