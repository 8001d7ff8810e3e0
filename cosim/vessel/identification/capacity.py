"""What the thrusters can push: the largest force per DOF alone, from the plant's own allocation.

An experiment on a vessel driven through thrusters must stay within what they deliver (a
saturated thruster makes the applied force no longer the commanded one, and the record useless
for a linear fit), and on a large vessel the useful amplitude is a fair share of it. The limits
are the allocation's (:class:`cosim.vessel.allocation.ConstrainedAllocation`: a library vessel's,
our F3's, or the ``[[thrusters]]`` of a mapping), so the capacity is asked of the allocation
itself: the direction-preserving allocation of a force far beyond reach along +-e_j gives the
largest fraction lambda of it the thrusters make (docs/allocation.md), hence the capacity
lambda |tau| in that direction. Azimuths are taken free to point anywhere (their rate limits say
how fast they get there, not what they give), so a fresh allocation without rate limits is asked.

The thrust set F of the allocation is convex, so every tau with sum_j |tau_j| / c_j(sign tau_j) <= 1
is within reach (a convex combination of the +-c_j e_j, each within reach). That bound treats the
DOFs as sharing every thruster; where the allocation can say more, :meth:`Capacity.reach` asks it
instead: a :class:`~cosim.vessel.allocation.ThrustAllocation` (a library vessel's, our F3's) gives
the largest thrust over its limit that its pseudo-inverse asks for each sample (``demand``), at
most 1 where the allocation is exact without redistributing (docs/allocation.md).
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

__all__ = ["Capacity", "thrust_capacity"]


@dataclasses.dataclass(frozen=True)
class Capacity:
    """Per DOF (X, Y, N) the largest force the thrusters make alone: ``upper`` forward (N, N,
    N m, >= 0) and ``lower`` in reverse (<= 0); inf where nothing limits it, 0 for a DOF they
    cannot produce (the Otter's sway)."""

    upper: tuple[float, float, float]
    lower: tuple[float, float, float]
    #: the allocation's own demand of a force sequence (n, 3) -> (n,), where it has one
    demand: object = dataclasses.field(default=None, compare=False, repr=False)

    @classmethod
    def unlimited(cls) -> Capacity:
        inf = math.inf
        return cls((inf, inf, inf), (-inf, -inf, -inf))

    @property
    def producible(self) -> tuple[bool, bool, bool]:
        """Whether each DOF can be pushed at all (in both directions)."""
        return tuple(u > 0.0 and lo < 0.0 for u, lo in zip(self.upper, self.lower))  # type: ignore[return-value]

    @property
    def limited(self) -> bool:
        return any(math.isfinite(x) for x in self.upper + self.lower)

    def symmetric(self) -> np.ndarray:
        """min(upper, -lower) per DOF: what an excitation symmetric about zero may use."""
        return np.minimum(np.asarray(self.upper, float), -np.asarray(self.lower, float))

    def reach(self, tau: np.ndarray) -> np.ndarray:
        """Per row of ``tau`` (n, 3) how far it is towards the limits, at most 1 within reach: the
        allocation's demand where it has one, else sum_j |tau_j| / c_j(sign tau_j) (module doc;
        a DOF without limit counts 0, one that cannot be produced inf)."""
        tau = np.atleast_2d(np.asarray(tau, float))
        if self.demand is not None:
            return np.asarray(self.demand(tau), float)  # type: ignore[operator]
        up, lo = np.asarray(self.upper, float), -np.asarray(self.lower, float)
        with np.errstate(divide="ignore", invalid="ignore"):
            r = np.where(tau >= 0.0, tau / up, -tau / lo)
        r = np.where(tau == 0.0, 0.0, r)
        return np.sum(r, axis=1)


def thrust_capacity(core, demand=None) -> Capacity:
    """The :class:`Capacity` of an allocation ``core`` (a ConstrainedAllocation; module doc), with
    the allocation's ``demand`` when it has one."""
    from cosim.vessel.allocation.constrained import ConstrainedAllocation
    azimuths = tuple(dataclasses.replace(a, max_rate=math.inf) for a in core.azimuths)
    finite = [abs(x) for x in np.concatenate([core.lower, core.upper]) if math.isfinite(x)]
    finite += [a.max_force for a in azimuths if math.isfinite(a.max_force)]
    if not finite:
        return Capacity.unlimited()
    arms = [1.0] + [abs(float(x)) for x in np.asarray(core.B)[2]]
    big = 1e3 * sum(finite) * max(arms) + 1.0
    fresh = ConstrainedAllocation(core.B, core.lower, core.upper, core.W, azimuths, core.T, core.Q, "direction")
    f = [0.0] * fresh.n
    up: list[float] = []
    lo: list[float] = []
    for j in range(3):
        for sign, out in ((1.0, up), (-1.0, lo)):
            tau = [0.0, 0.0, 0.0]
            tau[j] = sign * big
            fresh.reset()
            fresh.solve(tau[0], tau[1], tau[2], f)
            got = fresh.tau(f)
            # the direction-preserving answer is along e_j; what is off it is round-off or a DOF
            # that cannot be produced (least squares then)
            along = sign * got[j]
            off = max(abs(got[i]) for i in range(3) if i != j)
            if along <= 1e-12 * big or off > 1e-6 * max(along, 1e-300) * max(arms):
                along = 0.0
            out.append(math.inf if along >= 0.999 * big else along)
    return Capacity((up[0], up[1], up[2]), (-lo[0], -lo[1], -lo[2]), demand)
