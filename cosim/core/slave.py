"""The slave protocol: what the master needs from every component, FMU or Python.

A slave declares its ports and its direct feedthrough, and exchanges values through two
ctypes ``double`` arrays that the master *binds* into its signal bus before the run: ``self.u``
(inputs, read in :meth:`Slave.step`) and ``self.y`` (outputs, written by :meth:`Slave.start`
and :meth:`Slave.step`). Because they are views into one preallocated bus, the master moves
values with ``memmove`` and records a step with one copy: nothing is allocated per step.

Timing contract of ``step(t, dt)`` (fixed-step, sample-and-hold):

* inputs in ``u`` are the values valid at ``t``;
* an output listed in :attr:`Slave.feedthrough` (it depends directly on inputs, e.g. a discrete
  control law) is the value at ``t``, held over ``[t, t + dt)``;
* any other output (a state, e.g. the plant's velocity, or a source's sample) is advanced to
  ``t + dt``; :meth:`start` writes its value at the start time.
"""
from __future__ import annotations

import ctypes
from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

DoubleArray = ctypes.Array  # a ctypes (c_double * n) array


@dataclass(frozen=True)
class Port:
    """One real-valued input or output of a slave.

    Attributes
    ----------
    name : str
        Variable name, unique among the slave's inputs or among its outputs.
    unit : str
        Unit string as in an FMI modelDescription (``"m/s"``, ``"rad"``, ``"N.m"``, ...).
    start : float
        Value before the first step (inputs) or a default (outputs).
    description : str
        Free text.
    """

    name: str
    unit: str = ""
    start: float = 0.0
    description: str = ""


class Slave(ABC):
    """Base of every component the master drives.

    Subclasses set :attr:`name`, :attr:`inputs`, :attr:`outputs` and :attr:`feedthrough` in their
    constructor and implement :meth:`start` and :meth:`step`. The master calls
    :meth:`bind` once, then per run :meth:`reset` (from the second run on), :meth:`start`, and
    :meth:`step` once per (multiple of the) master step.
    """

    name: str
    inputs: tuple[Port, ...] = ()
    outputs: tuple[Port, ...] = ()
    #: ``{output name: (input names it depends on directly)}``; outputs not listed depend on
    #: no input (no direct feedthrough).
    feedthrough: Mapping[str, Sequence[str]] = {}

    u: DoubleArray
    y: DoubleArray

    # -- bus binding ---------------------------------------------------------------------
    def bind(self, u: DoubleArray, y: DoubleArray) -> None:
        """Receive the input and output buffers (views into the master's bus).

        Subclasses that resolve anything against the buffers (e.g. ctypes pointers for an FMU)
        extend this and must call ``super().bind(u, y)``.
        """
        self.u = u
        self.y = y
        for i, p in enumerate(self.inputs):
            u[i] = p.start
        for i, p in enumerate(self.outputs):
            y[i] = p.start

    # -- life cycle --------------------------------------------------------------------------
    @abstractmethod
    def start(self, start_time: float) -> None:
        """Initialise at ``start_time`` and write the outputs valid there into ``self.y``."""

    @abstractmethod
    def step(self, t: float, dt: float) -> None:
        """Advance from ``t`` to ``t + dt`` (s) with the inputs in ``self.u`` (see module doc)."""

    def reset(self) -> None:
        """Return to the state after construction so that :meth:`start` can run again."""

    def terminate(self) -> None:
        """Release resources (FMU instances, worker processes). Idempotent."""

    # -- state (for linearisation, rollbacks, checkpoints) -------------------------------
    def get_state(self) -> Any:
        """A snapshot of the internal state (opaque); outputs are included."""
        raise NotImplementedError(f"slave {self.name!r} cannot save its state")

    def set_state(self, state: Any) -> None:
        """Restore a snapshot taken with :meth:`get_state`."""
        raise NotImplementedError(f"slave {self.name!r} cannot restore its state")

    # -- helpers -----------------------------------------------------------------------------
    def input_index(self, name: str) -> int:
        for i, p in enumerate(self.inputs):
            if p.name == name:
                return i
        from cosim.core.errors import ConnectionError_
        raise ConnectionError_(f"slave {self.name!r} has no input {name!r}; inputs: "
                               f"{', '.join(p.name for p in self.inputs) or '(none)'}")

    def output_index(self, name: str) -> int:
        for i, p in enumerate(self.outputs):
            if p.name == name:
                return i
        from cosim.core.errors import ConnectionError_
        raise ConnectionError_(f"slave {self.name!r} has no output {name!r}; outputs: "
                               f"{', '.join(p.name for p in self.outputs) or '(none)'}")

    @property
    def has_feedthrough(self) -> bool:
        return any(self.feedthrough.get(p.name) for p in self.outputs)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.terminate()


def ports(spec: str | Sequence[str], unit: str = "") -> tuple[Port, ...]:
    """Shorthand: ``ports("u v r", "m/s")`` -> three Ports with that unit."""
    names = spec.split() if isinstance(spec, str) else list(spec)
    return tuple(Port(n, unit) for n in names)
