"""The slave protocol: what the master needs from every component, FMU or Python.

A slave declares its ports and its direct feedthrough, and exchanges values through two
ctypes ``double`` arrays that the master *binds* into its signal bus before the run: ``self.u``
(inputs, read in :meth:`Slave.step`) and ``self.y`` (outputs, written by :meth:`Slave.start`
and :meth:`Slave.step`). Because they are views into one preallocated bus, the master moves
values with ``memmove`` and records a step with one copy: nothing is allocated per step.

Ports have a type (:data:`PORT_TYPES`, the FMI 3.0 type names). Every type whose values a C
``double`` holds exactly (Float64, Float32, the 8- to 32-bit integers, Boolean, Enumeration)
travels in ``u``/``y`` like a real: a Python slave reads ``u[i]`` for an Int32 port as a float with
an integral value. Int64, UInt64, String and Binary do not fit a double: they travel as Python
objects (``int``, ``str``, ``bytes``) in two more arrays, ``self.su``/``self.sy``, that the master
binds with :meth:`Slave.bind_objects` only for slaves that have such ports. Port ``i`` is slot
``i`` in both pairs of arrays; the slot it does not use holds a placeholder.

Timing contract of ``step(t, dt)`` (fixed-step, sample-and-hold):

* inputs in ``u`` are the values valid at ``t``;
* an output listed in :attr:`Slave.feedthrough` (it depends directly on inputs, e.g. a discrete
  control law) is the value at ``t``, held over ``[t, t + dt)``;
* any other output (a state, e.g. the plant's velocity, or a source's sample) is advanced to
  ``t + dt``; :meth:`start` writes its value at the start time.

After the last step of a run the master calls :meth:`Slave.finish`: a slave whose feedthrough
outputs follow its state (an FMU's y = C x + D u) writes their values at the stop time there,
with its inputs held; the default keeps them (a discrete law's held output).
"""
from __future__ import annotations

import ctypes
from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from cosim.core.steploop import NativeStep

DoubleArray = ctypes.Array  # a ctypes (c_double * n) array

#: port type -> numpy dtype of its recorded column. The names are FMI 3.0's; FMI 1.0/2.0 Real is
#: Float64, Integer is Int32, and an enumeration is Enumeration (its integer value).
PORT_TYPES: dict[str, np.dtype] = {
    "Float64": np.dtype(np.float64), "Float32": np.dtype(np.float32),
    "Int8": np.dtype(np.int8), "Int16": np.dtype(np.int16), "Int32": np.dtype(np.int32),
    "Int64": np.dtype(np.int64),
    "UInt8": np.dtype(np.uint8), "UInt16": np.dtype(np.uint16), "UInt32": np.dtype(np.uint32),
    "UInt64": np.dtype(np.uint64),
    "Boolean": np.dtype(np.bool_), "Enumeration": np.dtype(np.int64),
    "String": np.dtype(object), "Binary": np.dtype(object),
}

#: the types that do not travel in a double (see the module doc)
OBJECT_TYPES = frozenset({"Int64", "UInt64", "String", "Binary"})

_DEFAULT_START = {"String": "", "Binary": b"", "Int64": 0, "UInt64": 0}


@dataclass(frozen=True)
class Port:
    """One input or output of a slave.

    Attributes
    ----------
    name : str
        Variable name, unique among the slave's inputs or among its outputs. An element of an
        FMI 3.0 array is a port of its own, named ``x[1]``, ``A[2,1]`` (1-based, row-major).
    unit : str
        Unit string as in an FMI modelDescription (``"m/s"``, ``"rad"``, ``"N.m"``, ...).
    start : float, int, str or bytes
        Value before the first step (inputs) or a default (outputs); a user's start value for an
        FMU input replaces the modelDescription's here.
    description : str
        Free text.
    type : str
        One of :data:`PORT_TYPES` (default ``"Float64"``); connections join equal types only.
    """

    name: str
    unit: str = ""
    start: Any = 0.0
    description: str = ""
    type: str = "Float64"

    def __post_init__(self) -> None:
        if self.type not in PORT_TYPES:
            raise ValueError(f"port {self.name!r}: unknown type {self.type!r}; types: {', '.join(PORT_TYPES)}")
        if self.type in _DEFAULT_START and isinstance(self.start, float) and self.start == 0.0:
            object.__setattr__(self, "start", _DEFAULT_START[self.type])

    @property
    def on_object_bus(self) -> bool:
        """Whether the value travels as a Python object (``su``/``sy``) rather than a double."""
        return self.type in OBJECT_TYPES

    @property
    def dtype(self) -> np.dtype:
        """numpy dtype of the port's recorded column."""
        return PORT_TYPES[self.type]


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
    #: outputs whose ``feedthrough`` entry is an assumption, not a declaration: an FMU that
    #: declares no dependencies (FMI 1.0 without DirectDependency, FMI 2.0/3.0 without
    #: ModelStructure outputs or their ``dependencies``) is taken to depend on all its inputs. In a
    #: cycle of connections the master takes such outputs as not depending on the inputs within
    #: a step, as libcosim takes every output (:func:`cosim.core.schedule.effective_feedthrough`).
    assumed_feedthrough: frozenset[str] = frozenset()

    u: DoubleArray
    y: DoubleArray
    #: object-typed ports (Int64, UInt64, String, Binary): numpy object arrays, or None
    su: np.ndarray | None = None
    sy: np.ndarray | None = None

    # -- bus binding ---------------------------------------------------------------------
    def bind(self, u: DoubleArray, y: DoubleArray) -> None:
        """Receive the input and output buffers (views into the master's bus).

        Subclasses that resolve anything against the buffers (e.g. ctypes pointers for an FMU)
        extend this and must call ``super().bind(u, y)``. A slave with object-typed ports gets
        :meth:`bind_objects` first.
        """
        self.u = u
        self.y = y
        self.write_starts()

    def bind_objects(self, su: np.ndarray, sy: np.ndarray) -> None:
        """Receive the object buffers (numpy object arrays of len(inputs), len(outputs)).

        Called by the master before :meth:`bind`, only when :attr:`has_object_ports`.
        """
        self.su = su
        self.sy = sy

    def write_starts(self) -> None:
        """Write every port's start value into the bound buffers (the master does at each run)."""
        u, y, su, sy = self.u, self.y, self.su, self.sy
        for buf, obj, ports_ in ((u, su, self.inputs), (y, sy, self.outputs)):
            for i, p in enumerate(ports_):
                if p.type in OBJECT_TYPES:
                    if obj is not None:
                        obj[i] = p.start
                else:
                    buf[i] = p.start

    @property
    def has_object_ports(self) -> bool:
        return any(p.type in OBJECT_TYPES for p in self.inputs + self.outputs)

    # -- life cycle --------------------------------------------------------------------------
    @abstractmethod
    def start(self, start_time: float) -> None:
        """Initialise at ``start_time`` and write the outputs valid there into ``self.y``."""

    @abstractmethod
    def step(self, t: float, dt: float) -> None:
        """Advance from ``t`` to ``t + dt`` (s) with the inputs in ``self.u`` (see module doc)."""

    #: whether :meth:`evaluate` is implemented (lets the master order a feedthrough cycle that
    #: is not an algebraic loop: ``cosim.core.schedule``)
    can_evaluate: bool = False

    def evaluate(self, t: float) -> None:
        """Compute the outputs valid at ``t`` from the inputs now in ``u``, without advancing.

        Optional (see :attr:`can_evaluate`); may be called several times before ``step(t, dt)``.
        """
        raise NotImplementedError(f"slave {self.name!r} cannot evaluate its outputs without a step")

    def native_step(self) -> NativeStep | None:
        """What the compiled stepping loop needs to make this slave's current step itself
        (:mod:`cosim.core.steploop`), or None (the default): the master then steps in Python.

        Asked after :meth:`start`; an answer describes exactly what :meth:`step` does now."""
        return None

    def read_outputs_late(self, late: bool) -> None:
        """Told by the master before :meth:`start`: ``late`` (the Jacobi algorithm) asks a slave
        that would read some feedthrough outputs before its step (an FMU, cosim.fmi.output_timing)
        to read them after it, the value a Jacobi master passes on. Optional: the default does
        nothing."""

    def finish(self, t: float) -> None:
        """After the last step, to ``t`` (s): write the feedthrough outputs valid at ``t`` with
        the inputs held, when they follow the state. Optional: the default holds them."""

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


class VariableSlave(Slave):
    """A slave with named variables beyond its ports: an FMU (in this process or a worker), a
    system of FMUs, a plant around one. Start values and parameters are set, and any variable
    read back, by name (FMU units), between runs or after one."""

    @abstractmethod
    def variable_names(self) -> list[str]:
        """Every variable a name may address (ports and parameters alike)."""

    @abstractmethod
    def set_parameters(self, values: Mapping[str, Any]) -> None:
        """Set start values / parameters by name for the next run (before its start)."""

    @abstractmethod
    def get_value(self, name: str) -> Any:
        """The current value of a variable by name."""


def ports(spec: str | Sequence[str], unit: str = "", type: str = "Float64") -> tuple[Port, ...]:
    """Shorthand: ``ports("u v r", "m/s")`` -> three Ports with that unit (and type)."""
    names = spec.split() if isinstance(spec, str) else list(spec)
    return tuple(Port(n, unit, type=type) for n in names)
