"""Gains carried to another time scale: the paper's Table 3 laws slowed to a vessel's bandwidth.

The laws are written through the design model (B = T M_hat^-1), so their gains are per unit of
velocity, not of force: on a 6000 t vessel Table 3 asks for the same accelerations as on the
paper's 125 kg hull, and what no longer fits is their **time scale**. Table 3's DSTA contracts s
by K_1 = 0.5 per 0.01 s sample, a rate of -ln(0.5) / T = 69 1/s; a DP vessel behind a wave
filter needs a velocity loop near 0.05-0.1 rad/s, well below the wave band (omega_0 = 0.70 rad/s
at Tp = 9 s), or it fights the waves and the pose noise the filter leaves (docs/controllers.md,
"Gains for other vessels").

**Time scaling.** Each DOF's law is a scalar system in s (diagonal gains). Its continuous-time
form (T -> 0 with the per-sample terms as rates),

    DSTA:  s_dot = -lambda s - Omega_1 |s|^(1/2) sgn s + zeta,   zeta_dot = -mu zeta - Omega_2 sgn s,
           lambda = -ln(K_1) / T,  mu = -ln(K_2) / T
    DSMR:  s_dot = -lambda s - epsilon sgn s,                      lambda = -ln(1 - q T) / T

run slower by a factor kappa (t' = kappa t, s kept) is the same law with lambda / kappa,
mu / kappa, Omega_1 / kappa, epsilon / kappa and Omega_2 / kappa^2 (zeta has the units of
s_dot). The discrete gains follow exactly for the linear parts (K_1' = K_1^(1/kappa), K_2' =
K_2^(1/kappa), 1 - q' T = (1 - q T)^(1/kappa)) and to first order in T for the others; K_p is
kept. :func:`time_scaled` chooses kappa per DOF so that the linear rate becomes a given
bandwidth omega_c (1/s, rad/s).

**The TDE's filter** (``tde_filter``, :mod:`controllers.tde`) is matched to the same bandwidth,
T_f = 1 / omega_c (:func:`matched_filter`): with the force the law asks for a wave residual
v_w of the velocity estimate about M_hat v_w (omega_c + 1 / T_f), and the error it leaves from a
slowly varying force F at frequency omega about F omega T_f / (M_hat omega_c), the error is
smallest for a given command budget when omega_c = 1 / T_f (the product omega_c / T_f is largest
at a fixed sum). Without the filter the TDE passes the estimate's noise with the gain M_hat / T
whatever the reaching law (docs/controllers.md).
"""
from __future__ import annotations

import math
from collections.abc import Sequence

from controllers.gains import DSMRGains, DSTAGains, Gains
from cosim.core.errors import ConfigError

__all__ = ["reaching_rate", "time_scaled", "matched_filter"]


def _three(values) -> tuple[float, float, float]:
    """Three per-DOF floats (u, v, r) as the gain dataclasses take them."""
    a, b, c = (float(x) for x in values)
    return (a, b, c)


def _per_dof(value: float | Sequence[float], where: str) -> tuple[float, float, float]:
    items = list(value) if isinstance(value, Sequence) else [value] * 3
    if len(items) != 3:
        raise ConfigError(f"{where}: one number or three (u, v, r), got {len(items)}")
    out = tuple(float(x) for x in items)
    if not all(math.isfinite(x) and x > 0.0 for x in out):
        raise ConfigError(f"{where}: must be finite and > 0, got {out}")
    return out  # type: ignore[return-value]


def reaching_rate(gains: Gains, T: float) -> tuple[float, float, float]:
    """The linear reaching rate lambda of each DOF's law, 1/s: -ln(K_1) / T (DSTA), -ln(1 - q T) / T (DSMR).

    ConfigError when the linear part does not contract (K_1 or 1 - q T outside (0, 1))."""
    factors = gains.K_1 if isinstance(gains, DSTAGains) else tuple(1.0 - q * T for q in gains.q)
    if not all(0.0 < f < 1.0 for f in factors):
        raise ConfigError(f"{gains.law.upper()}: the linear reaching factor per sample must lie in (0, 1) for a "
                          f"rate, got {tuple(factors)}")
    return tuple(-math.log(f) / T for f in factors)  # type: ignore[return-value]


def time_scaled(gains: Gains, bandwidth: float | Sequence[float], T: float) -> Gains:
    """``gains`` run slower so that each DOF's linear rate is ``bandwidth`` (1/s; one or per DOF).

    The factor kappa_i = lambda_i / bandwidth_i of each DOF applies to every gain of that DOF as the
    module doc says; K_p is kept."""
    wc = _per_dof(bandwidth, "bandwidth")
    kappa = [lam / w for lam, w in zip(reaching_rate(gains, T), wc)]
    if isinstance(gains, DSTAGains):
        return DSTAGains(K_p=gains.K_p,
                         K_1=_three(math.exp(-w * T) for w in wc),
                         K_2=_three(k2 ** (1.0 / k) for k2, k in zip(gains.K_2, kappa)),
                         Omega_1=_three(o / k for o, k in zip(gains.Omega_1, kappa)),
                         Omega_2=_three(o / k ** 2 for o, k in zip(gains.Omega_2, kappa)))
    if isinstance(gains, DSMRGains):
        return DSMRGains(K_p=gains.K_p,
                         q=_three((1.0 - math.exp(-w * T)) / T for w in wc),
                         epsilon=_three(e / k for e, k in zip(gains.epsilon, kappa)))
    raise ConfigError(f"no time scaling for {type(gains).__name__}")


def matched_filter(gains: Gains, T: float) -> tuple[float, float, float]:
    """T_f = 1 / lambda per DOF, s: the TDE's filter as fast as the law's linear reaching (module doc)."""
    return tuple(1.0 / lam for lam in reaching_rate(gains, T))  # type: ignore[return-value]
