"""Search spaces of the gain tuning: gene names and bounds (docs/tuning.md).

The optimisers work in the unit cube [0, 1]^n; a :class:`GeneSpace` maps a unit vector to the
physical gains linearly, gene by gene, ``x = low + u (high - low)``. Linear, because MATLAB's
uniform mutation draws uniformly between the bounds (Table 1), and the unit cube gives every gene
the same weight in the GA's "mean distance between individuals" (Fig. 5).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cosim.core.errors import ConfigError

__all__ = ["GeneSpace", "DSTA_SPACE", "DSMR_SPACE", "SPACES", "space_for"]


@dataclass(frozen=True)
class GeneSpace:
    """Gene names with closed bounds [low, high].

    Attributes
    ----------
    law : str
        Control law whose gains the genes are (``"dsta"``, ``"dsmr"``).
    names : tuple of str
        Gene names in the order of ``GAINS.to_vector()`` (e.g. ``K_p_u ... Omega_2_r``).
    low, high : tuple of float
        Bounds per gene, in the gains' units.
    """

    law: str
    names: tuple[str, ...]
    low: tuple[float, ...]
    high: tuple[float, ...]

    def __post_init__(self) -> None:
        if not (len(self.names) == len(self.low) == len(self.high)):
            raise ConfigError("GeneSpace: names, low and high must have the same length")
        for n, lo, hi in zip(self.names, self.low, self.high):
            if not (np.isfinite(lo) and np.isfinite(hi) and hi > lo):
                raise ConfigError(f"GeneSpace: gene {n}: bounds [{lo}, {hi}] are not an interval")

    @property
    def size(self) -> int:
        return len(self.names)

    def to_physical(self, unit: np.ndarray) -> np.ndarray:
        """Unit-cube vectors (..., n) -> gains (..., n): ``low + u (high - low)``."""
        lo, hi = np.asarray(self.low), np.asarray(self.high)
        return lo + np.clip(np.asarray(unit, dtype=float), 0.0, 1.0) * (hi - lo)

    def to_unit(self, genes: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`to_physical` (not clipped: a gain outside the bounds shows as <0 or >1)."""
        lo, hi = np.asarray(self.low), np.asarray(self.high)
        return (np.asarray(genes, dtype=float) - lo) / (hi - lo)

    def gains(self, unit: np.ndarray):
        """The gains dataclass (DSTAGains / DSMRGains) of one unit vector."""
        from controllers.gains import GAINS_TYPES
        return GAINS_TYPES[self.law].from_vector(self.to_physical(unit))

    def as_dict(self) -> dict:
        return {"law": self.law, "names": list(self.names), "low": list(self.low), "high": list(self.high)}


def _space(law: str, bounds: dict[str, tuple[float, float]]) -> GeneSpace:
    from controllers.gains import GAINS_TYPES
    cls = GAINS_TYPES[law]
    low, high = [], []
    for f in cls.FIELDS:
        lo, hi = bounds[f]
        low += [lo] * 3
        high += [hi] * 3
    return GeneSpace(law, tuple(cls.GENE_NAMES), tuple(low), tuple(high))


DSTA_BOUNDS: dict[str, tuple[float, float]] = {
    # K_p > 0 so that (K_p B)^-1 exists (eq. 12); Table 3's GA-DSTA K_p spans 0.002..0.35.
    "K_p": (1e-3, 1.0),
    # 0 < K_1, K_2 < 1 (docs/tuning.md): per-sample contraction of s and decay of zeta (eq. 11).
    "K_1": (1e-4, 0.9999),
    "K_2": (1e-4, 0.9999),
    # Omega_1, Omega_2 (1/s) enter eq. 11 as T Omega; 1/s allows up to 0.01 per sample of the
    # |s|^(1/2) and sgn terms, 50x the heuristic DSTA's 0.02 and 1000x Table 3's GA values.
    "Omega_1": (1e-5, 1.0),
    "Omega_2": (1e-5, 1.0),
}
"""DSTA bounds per gain (each applies to its u, v, r diagonal entries)."""

DSMR_BOUNDS: dict[str, tuple[float, float]] = {
    "K_p": (1e-3, 1.0),
    # s(k+1) = (1 - qT) s(k) - eps T sgn s: 0 < q <= 1/T = 100 1/s keeps 0 <= 1 - qT < 1 (no
    # sign-alternating s); Table 3's DSMR has q = 20.
    "q": (0.01, 100.0),
    # eps (1/s in units of s): Table 3's 0.02 sits inside; 1 gives a 0.01-per-sample switching term.
    "epsilon": (1e-4, 1.0),
}
"""DSMR bounds per gain."""

DSTA_SPACE = _space("dsta", DSTA_BOUNDS)
DSMR_SPACE = _space("dsmr", DSMR_BOUNDS)
SPACES = {"dsta": DSTA_SPACE, "dsmr": DSMR_SPACE}


def space_for(law: str) -> GeneSpace:
    """The documented search space of a control law."""
    try:
        return SPACES[law]
    except KeyError:
        raise ConfigError(f"no tuning space for controller {law!r}; choose one of {', '.join(SPACES)}") from None
