"""Gains too large for float arithmetic: the check the linear analyses and the hint share.

Kept apart from :mod:`cosim.studies.analysis.closed_loop` (which needs python-control) so that a
command can catch :class:`GainsTooLarge` around a stability hint without importing python-control
when the hint has nothing to analyse (an external FMU not identified yet).
"""
from __future__ import annotations

from contextlib import contextmanager

import numpy as np

from cosim.core.errors import ConfigError

__all__ = ["GainsTooLarge", "check_finite", "gains_of", "largest_gain"]


class GainsTooLarge(ConfigError):
    """Gains whose products overflow the float range in the controller's linear form (the loop
    matrices, Theorem 1's bounds): no analysis means anything there, and the control law's own
    arithmetic overflows as well."""


#: a gain entry beyond this is named as a cause of an overflow (two of them multiplied overflow)
_HUGE = 1e150


def largest_gain(gains, fields: tuple[str, ...] | None = None, dof: int | None = None) -> str:
    """``"q = (1e+300, 1, 1)"``: the gains with an entry beyond 1e150 (all of ``fields``, or one
    DOF's), else the one with the largest entry."""
    names = fields or tuple(gains.FIELDS)

    def size(f: str) -> float:
        vals = getattr(gains, f)
        return abs(vals[dof]) if dof is not None else max(abs(x) for x in vals)

    def shown(f: str) -> str:
        vals = getattr(gains, f)
        if dof is not None:
            return f"{f}[{'uvr'[dof]}] = {vals[dof]:g}"
        return f"{f} = ({', '.join(f'{x:g}' for x in vals)})"
    huge = [f for f in names if size(f) > _HUGE] or [max(names, key=size)]
    return " and ".join(shown(f) for f in huge)


def check_finite(gains, what: str, *arrays: np.ndarray) -> None:
    """GainsTooLarge naming the largest gain unless every entry of ``arrays`` is finite."""
    if all(np.all(np.isfinite(a)) for a in arrays):
        return
    raise GainsTooLarge(f"{gains.law.upper()} gains too large: with {largest_gain(gains)} {what} overflows the "
                        "float range (entries beyond 1.8e308); no analysis or run means anything there")


@contextmanager
def gains_of(label: str):
    """Prefix a :class:`GainsTooLarge` raised in the block with the controller it is about."""
    try:
        yield
    except GainsTooLarge as e:
        raise GainsTooLarge(f"controller {label}: {e}") from None
