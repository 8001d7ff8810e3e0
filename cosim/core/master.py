"""The fixed-step co-simulation master algorithm.

The master connects slaves (FMUs and Python components, all behind :class:`cosim.core.slave.Slave`)
by named signals ``"slave.port"``, orders them from their declared port-level feedthrough
(:mod:`cosim.core.schedule`), steps them at T (or integer multiples of T) and records every
output into a record that grows in chunks (:mod:`cosim.core.record`) and becomes a pandas
DataFrame at the end. See ``docs/architecture.md`` for the exact semantics of a step.

Why it is fast: all slave inputs and outputs whose values a double holds live in one ctypes
``double`` bus; connections are compiled into tuples of bus indices copied element by element (a
foreign call such as ``ctypes.memmove`` costs more than a dozen element copies on the machines we
measured); recording a step is one copy of the output region into a prepared row view of the
current chunk; the per-step loop touches only pre-bound locals. No array grows and no name is
looked up per step. Ports of the object types (Int64, UInt64, String, Binary) live in a second,
object bus that exists only when some slave has such ports; only then does the loop copy and
record it (a second loop, so that the all-real case pays nothing for it).

Why one module of about 600 lines: the connection graph, its compilation into bus indices and
the per-step loop are one algorithm whose invariants (bus layout, copy order, recording
convention) each part relies on; the parts that stand alone are already their own modules
(ordering: :mod:`cosim.core.schedule`, records: :mod:`cosim.core.record`, the compiled loop:
:mod:`cosim.core.steploop`).
"""
from __future__ import annotations

import ctypes
import math
import re
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import TypeVar

import numpy as np

from cosim.core.errors import (
    ConnectionError_,
    CosimError,
    DivergenceError,
    RunError,
    SimulationTerminated,
)
from cosim.core.record import Layout, Record, SimulationResult, chunk_rows
from cosim.core.schedule import Conn, Group, effective_feedthrough, is_ft_output, stepping_order
from cosim.core.slave import Slave
from cosim.core.steploop import CompiledLoop, Failed
from cosim.core.steploop import enabled as compiled_loop_enabled
from cosim.core.steploop import load as load_compiled_loop
from cosim.core.values import MAX_STEP_COUNT, step_count

__all__ = ["Master", "SimulationResult", "METHODS", "Stepper", "CHECK_EVERY", "check_block_end"]

METHODS = ("gauss-seidel", "jacobi")

#: steps between two checks of the record for non-finite values and bounds (Master.run's default)
CHECK_EVERY = 50


def check_block_end(row: int, n: int, width: int, check_every: int = CHECK_EVERY) -> int:
    """The row after the block of raw rows that :meth:`Master.run` checks together with ``row``.

    A run of ``n`` steps whose bus has ``width`` outputs checks its record in blocks of
    ``check_every`` rows that restart at every chunk of the record; the last row ``n`` is checked
    alone. A lockstep batch (:mod:`cosim.loop.lockstep`) uses it to end a diverging member where
    the run alone would have noticed."""
    if row >= n:
        return n + 1
    size = chunk_rows(n + 1, width)
    base = (row // size) * size
    return min(base + ((row - base) // check_every + 1) * check_every, base + size, n)

_DOUBLE = ctypes.sizeof(ctypes.c_double)
_ELEMENT = re.compile(r"^(.*)\[[0-9, ]+\]$")

Pairs = tuple[tuple[int, int], ...]

#: a slave as added: add and replace return the slave they were given, of its own type
S = TypeVar("S", bound=Slave)


@dataclass(frozen=True)
class _Conn:
    src: str
    dst: str


class Master:
    """Fixed-step master for slaves connected by named signals.

    Parameters
    ----------
    step_size : float
        Master (communication) step T, s.
    method : {"gauss-seidel", "jacobi"}
        Gauss-Seidel (default) passes feedthrough outputs on within the same macro step, in the
        order the port-level feedthrough dictates; Jacobi exchanges every signal at the start of
        the macro step, which delays feedthrough signals by one step.
    compiled_loop : bool
        Let a run whose slaves are all in-process co-simulation FMUs with Float64 ports step in
        C (:mod:`cosim.core.steploop`; the same record to the bit). False, or the environment
        variable ``VESSEL_COSIM_STEPLOOP=0``, keeps every run on the Python loop.
        :attr:`last_loop` says which loop the last run used (``"compiled"`` or ``"python"``).

    Attributes
    ----------
    feedthrough : dict
        After compilation (the first :meth:`run` or :meth:`order`): every slave's feedthrough as
        the master steps it, ``{slave: {output: (inputs)}}``.
    decoupled : dict
        ``{slave: (outputs)}``: outputs whose dependencies the slave does not declare and that
        lie on a cycle of connections, taken as not depending on its inputs within a step (read
        after its step, as libcosim reads every output; :mod:`cosim.core.schedule`).

    Examples
    --------
    >>> m = Master(0.01)
    >>> m.add(plant); m.add(ctrl)
    >>> m.connect("plant.u", "ctrl.u"); m.connect("ctrl.tau_X", "plant.tau_X")
    >>> result = m.run(40.0)
    """

    def __init__(self, step_size: float, method: str = "gauss-seidel", compiled_loop: bool = True):
        if not (step_size > 0 and np.isfinite(step_size)):
            raise CosimError(f"master step size must be a positive number of seconds, got {step_size!r}")
        if method not in METHODS:
            raise CosimError(f"unknown master method {method!r}; choose one of {', '.join(METHODS)}")
        self.step_size = float(step_size)
        self.method = method
        self.slaves: dict[str, Slave] = {}
        self.multiples: dict[str, int] = {}
        self.connections: list[_Conn] = []
        self._plan: _Plan | None = None
        self._runs = 0
        self.compiled_loop = compiled_loop
        self.last_loop = ""
        self.feedthrough: dict[str, dict[str, tuple[str, ...]]] = {}
        self.decoupled: dict[str, tuple[str, ...]] = {}

    # -- building ------------------------------------------------------------------------------
    def add(self, slave: S, multiple: int = 1) -> S:
        """Add a slave that steps every ``multiple`` master steps (with dt = multiple T)."""
        if slave.name in self.slaves:
            raise ConnectionError_(f"a slave named {slave.name!r} is already in the master")
        if int(multiple) != multiple or multiple < 1:
            raise CosimError(f"slave {slave.name!r}: step multiple must be a positive integer, got {multiple!r}")
        self.slaves[slave.name] = slave
        self.multiples[slave.name] = int(multiple)
        self._plan = None
        return slave

    def replace(self, slave: S) -> S:
        """Swap in a slave with the same name and ports (e.g. a controller with other gains)."""
        old = self.slave(slave.name)
        if ([(p.name, p.type) for p in old.inputs], [(p.name, p.type) for p in old.outputs]) != \
                ([(p.name, p.type) for p in slave.inputs], [(p.name, p.type) for p in slave.outputs]):
            raise ConnectionError_(f"slave {slave.name!r}: the replacement has other ports")
        self.slaves[slave.name] = slave
        plan = self._plan
        if plan is not None and dict(old.feedthrough) == dict(slave.feedthrough) and old in plan.order \
                and old.assumed_feedthrough == slave.assumed_feedthrough \
                and not old.has_object_ports:
            # same ports and feedthrough: keep the plan, bind the newcomer to the old buffers
            slave.bind(old.u, old.y)
            plan.order[:] = [slave if s is old else s for s in plan.order]
            plan.steps[:] = [(slave if s is old else s, m, c, oc) for s, m, c, oc in plan.steps]
        else:
            self._plan = None
        return slave

    def connect(self, src: str, dst: str) -> None:
        """Connect output ``"slave.port"`` to input ``"slave.port"``.

        An FMI 3.0 array variable may be named whole (``"a.x"`` for ``a.x[1]``, ``a.x[2]``, ...):
        its elements are connected one to one. Types must be equal (checked when the run is
        compiled).
        """
        self.connections.append(_Conn(src, dst))
        self._plan = None

    def connect_all(self, src_slave: str, dst_slave: str, names: Iterable[str] | Mapping[str, str]) -> None:
        """Connect several ports: a list of shared names or a mapping src port -> dst port."""
        pairs = names.items() if isinstance(names, Mapping) else ((n, n) for n in names)
        for s, d in pairs:
            self.connect(f"{src_slave}.{s}", f"{dst_slave}.{d}")

    def slave(self, name: str) -> Slave:
        try:
            return self.slaves[name]
        except KeyError:
            raise ConnectionError_(f"no slave named {name!r}; slaves: {', '.join(self.slaves)}") from None

    def _split(self, signal: str) -> tuple[Slave, str]:
        name, dot, port = signal.partition(".")
        if not dot or not port:
            raise ConnectionError_(f"signal {signal!r} must be written 'slave.port'")
        return self.slave(name), port

    @staticmethod
    def _elements(ports, name: str) -> list[int]:
        """Indices of the port ``name`` or, for an array variable, of its elements."""
        for i, p in enumerate(ports):
            if p.name == name:
                return [i]
        return [i for i, p in enumerate(ports) if (m := _ELEMENT.match(p.name)) and m.group(1) == name]

    def _resolve(self, signal: str, side: str) -> tuple[Slave, list[int]]:
        s, port = self._split(signal)
        found = self._elements(s.outputs if side == "output" else s.inputs, port)
        if not found:
            s.output_index(port) if side == "output" else s.input_index(port)   # raises, listing ports
        return s, found

    # -- ordering --------------------------------------------------------------------------------
    def order(self) -> list[str]:
        """Slave names in stepping order (a feedthrough group's members in their order)."""
        out: list[str] = []
        for s in self._compile().order:
            out.extend(m.name for m in s.members) if isinstance(s, Group) else out.append(s.name)
        return out

    def _connections(self) -> list[Conn]:
        conns: list[Conn] = []
        seen_dst: dict[tuple[str, int], str] = {}
        for c in self.connections:
            s, outs = self._resolve(c.src, "output")
            d, ins = self._resolve(c.dst, "input")
            if len(outs) != len(ins):
                raise ConnectionError_(f"cannot connect {c.src} ({len(outs)} elements) to {c.dst} "
                                       f"({len(ins)} elements): sizes differ")
            for oi, ii in zip(outs, ins):
                po, pi = s.outputs[oi], d.inputs[ii]
                if po.type != pi.type:
                    raise ConnectionError_(f"cannot connect {s.name}.{po.name} ({po.type}) to "
                                           f"{d.name}.{pi.name} ({pi.type}): the types differ")
                key = (d.name, ii)
                if key in seen_dst:
                    raise ConnectionError_(f"input {d.name}.{pi.name} is connected twice "
                                           f"(from {seen_dst[key]} and {s.name}.{po.name})")
                seen_dst[key] = f"{s.name}.{po.name}"
                conns.append((s, oi, d, ii))
        return conns

    # -- compilation -------------------------------------------------------------------------------
    def _compile(self) -> _Plan:
        if self._plan is not None:
            return self._plan
        if not self.slaves:
            raise CosimError("the master has no slaves")
        conns = self._connections()
        jacobi = self.method == "jacobi"
        ft, self.decoupled = effective_feedthrough(self.slaves, conns)
        self.feedthrough = ft
        order = stepping_order(self.slaves, conns, not jacobi, self.multiples, ft)

        # Bus layout: every output block, then every input block (contiguous per slave so that an
        # FMU reads/writes all its ports in one call). The object bus, when there is one, has the
        # same layout (a slot per port; the real bus keeps a placeholder for object ports).
        n_out = sum(len(s.outputs) for s in self.slaves.values())
        n_in = sum(len(s.inputs) for s in self.slaves.values())
        bus = (ctypes.c_double * max(n_out + n_in, 1))()
        objects = any(s.has_object_ports for s in self.slaves.values())
        obj_bus = np.full(max(n_out + n_in, 1), None, dtype=object) if objects else None
        out_off: dict[str, int] = {}
        in_off: dict[str, int] = {}
        o = 0
        for s in self.slaves.values():
            out_off[s.name] = o
            o += len(s.outputs)
        for s in self.slaves.values():
            in_off[s.name] = o
            o += len(s.inputs)
        for s in self.slaves.values():
            u = (ctypes.c_double * len(s.inputs)).from_buffer(bus, in_off[s.name] * _DOUBLE)
            y = (ctypes.c_double * len(s.outputs)).from_buffer(bus, out_off[s.name] * _DOUBLE)
            if obj_bus is not None and s.has_object_ports:
                s.bind_objects(obj_bus[in_off[s.name]:in_off[s.name] + len(s.inputs)],
                               obj_bus[out_off[s.name]:out_off[s.name] + len(s.outputs)])
            s.bind(u, y)

        pre: list[tuple[int, int]] = []            # (dst, src) bus indices copied at step start
        opre: list[tuple[int, int]] = []
        per_slave: dict[str, list[tuple[int, int]]] = {n: [] for n in self.slaves}
        oper_slave: dict[str, list[tuple[int, int]]] = {n: [] for n in self.slaves}
        for s, oi, d, ii in conns:
            pair = (in_off[d.name] + ii, out_off[s.name] + oi)
            obj = s.outputs[oi].on_object_bus
            if jacobi or not is_ft_output(ft, s, s.outputs[oi].name):
                (opre if obj else pre).append(pair)
            else:
                (oper_slave if obj else per_slave)[d.name].append(pair)

        columns: list[str] = []
        dtypes: list[np.dtype] = []
        units: dict[str, str] = {}
        ft_cols: list[int] = []
        obj_cols: list[int] = []
        for s in self.slaves.values():
            for p in s.outputs:
                col = f"{s.name}.{p.name}"
                if is_ft_output(ft, s, p.name):
                    ft_cols.append(len(columns))
                if p.on_object_bus:
                    obj_cols.append(len(columns))
                columns.append(col)
                dtypes.append(p.dtype)
                units[col] = p.unit
        steps: list[tuple[Slave | Group, int, Pairs, Pairs]] = []
        for st in order:
            if isinstance(st, Group):
                name = st.members[0].name
                steps.append((st, self.multiples[name],
                              tuple(sorted(p for m in st.members for p in per_slave[m.name])),
                              tuple(sorted(p for m in st.members for p in oper_slave[m.name]))))
            else:
                steps.append((st, self.multiples[st.name], tuple(sorted(per_slave[st.name])),
                              tuple(sorted(oper_slave[st.name]))))
        self._plan = _Plan(
            bus=bus, obj_bus=obj_bus, n_out=n_out, order=order, pre=tuple(sorted(pre)),
            opre=tuple(sorted(opre)), steps=steps,
            layout=Layout(columns, dtypes, units, np.array(ft_cols, dtype=int), np.array(obj_cols, dtype=int)),
            in_off=in_off, out_off=out_off)
        self._runs = 0
        return self._plan

    def _group_step(self, plan: _Plan, g: Group) -> Callable[[float, float], None]:
        """One callable for a feedthrough group (see cosim.core.schedule): evaluate, then step."""
        bus, obus = plan.bus, plan.obj_bus
        # (dst, src, on the object bus, evaluate) per entry: a copy when evaluate is None
        seq: list[tuple[int, int, bool, Callable[[float], None] | None]] = []
        for _kind, what in g.sequence:
            if isinstance(what, tuple):
                s, oi, d, ii = what
                seq.append((plan.in_off[d.name] + ii, plan.out_off[s.name] + oi, s.outputs[oi].on_object_bus, None))
            elif isinstance(what, Slave):
                seq.append((0, 0, False, what.evaluate))
        steps = tuple(m.step for m in g.members)

        def step(t: float, dt: float) -> None:
            for dst, src, obj, evaluate in seq:
                if evaluate is not None:
                    evaluate(t)
                elif obj and obus is not None:
                    obus[dst] = obus[src]
                else:
                    bus[dst] = bus[src]
            for member_step in steps:
                member_step(t, dt)
        return step

    # -- running ---------------------------------------------------------------------------------
    def run(self, stop_time: float, start_time: float = 0.0, record: Sequence[str] | None = None,
            limits: Mapping[str, float] | None = None, check_every: int = CHECK_EVERY,
            progress: Callable[[float], None] | None = None) -> SimulationResult:
        """Run from ``start_time`` to ``stop_time`` (s) and return the recorded signals.

        Parameters
        ----------
        record : sequence of "slave.port", optional
            Signals to put in the result (default: every output); an array variable stands for
            its elements.
        limits : mapping "slave.port" -> float, optional
            A run whose |signal| exceeds its bound stops with :class:`DivergenceError`
            (used to cut short diverging candidates when tuning).
        check_every : int
            Non-finite values and limits are checked on the record every this many steps; the
            reported time is still that of the first offending sample.
        progress : callable, optional
            ``progress(t)`` with the simulated time reached (s), called as often as the checks
            (e.g. to move a progress bar; unlike a slave, it keeps the compiled loop).

        Returns
        -------
        SimulationResult
            Every sample t_0 .. t_N; when an FMU ended the run early, the samples up to the time
            it did, with ``result.terminated`` saying so.

        Raises
        ------
        DivergenceError
            A recorded output became NaN/Inf or left its bound; ``err.partial`` holds the
            :class:`SimulationResult` up to and including the offending sample.
        RunError (FMUError, ...)
            A slave refused a step; ``err.step_index`` is the master step and ``err.partial``
            the record up to t_k.
        RecordTooLarge
            The record does not fit in memory.
        """
        plan = self._compile()
        h = self.step_size
        count = (stop_time - start_time) / h
        if not (math.isfinite(count) and abs(count) <= MAX_STEP_COUNT):     # refused, naming the span
            step_count(stop_time - start_time, h, f"run from {start_time:g} s to {stop_time:g} s")
        n = int(round(count))
        if n < 1 or abs(start_time + n * h - stop_time) > 1e-9 * max(1.0, abs(stop_time)):
            raise CosimError(f"stop time {stop_time} s is not a positive whole number of master steps "
                             f"({h} s) after the start time {start_time} s")
        cols = self._columns(plan, record) if record else list(range(len(plan.layout.columns)))
        lim = self._columns(plan, list(limits or {}))
        lim_cols = np.array(lim, dtype=int)
        lim_vals = np.repeat(np.array(list((limits or {}).values()), dtype=float),
                             [len(self._columns(plan, [c])) for c in (limits or {})])
        rec = Record(plan.layout, cols, n + 1, plan.n_out, plan.obj_bus is not None)
        self._start(plan, start_time)
        run = _Run(self, plan, rec, n, start_time, h, max(1, int(check_every)), lim_cols, lim_vals, progress)
        return run.go()

    def _columns(self, plan: _Plan, names: Sequence[str]) -> list[int]:
        index = {c: i for i, c in enumerate(plan.layout.columns)}
        out: list[int] = []
        for c in names:
            if c in index:
                out.append(index[c])
                continue
            s, elems = self._resolve(c, "output")
            out.extend(index[f"{s.name}.{s.outputs[i].name}"] for i in elems)
        return out

    def stepper(self, start_time: float = 0.0, before_start: Callable[[], None] | None = None) -> Stepper:
        """Start every slave and return a :class:`Stepper` that advances the master a few steps at
        a time, without a record (a system stepped as one slave of another master).

        ``before_start()`` is called once the slaves' start values are in the bus and before the
        first slave starts: the place to write inputs that come from outside (:attr:`Stepper.bus`).
        """
        plan = self._compile()
        self._start(plan, start_time, before_start)
        return Stepper(self, plan, start_time)

    def _start(self, plan: _Plan, start_time: float, before_start: Callable[[], None] | None = None) -> None:
        """Start every slave in order, each with the connected values its inputs have at t_0."""
        bus, obus = plan.bus, plan.obj_bus
        for s in self.slaves.values():
            s.write_starts()
        if before_start is not None:
            before_start()
        for st, _m, copies, ocopies in plan.steps:
            members = st.members if isinstance(st, Group) else (st,)
            for d, src in plan.pre + copies:
                bus[d] = bus[src]
            if obus is not None:
                for d, src in plan.opre + ocopies:
                    obus[d] = obus[src]
            for s in members:
                if self._runs:
                    s.reset()
                # Jacobi passes every output on at the next step: an FMU's feedthrough outputs
                # are then read after its step (y(t_k+1) with u(t_k), as libcosim passes them)
                s.read_outputs_late(self.method == "jacobi")
                s.start(start_time)
        self._runs += 1

    def terminate(self) -> None:
        """Terminate every slave (free FMU instances, stop worker processes)."""
        for s in self.slaves.values():
            s.terminate()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.terminate()


def _compiled_loop(master: Master, plan: _Plan, h: float) -> CompiledLoop | None:
    """The compiled loop for a run of ``plan``, when every slave can be stepped by it (else None)."""
    if not (master.compiled_loop and compiled_loop_enabled()) or plan.obj_bus is not None:
        return None
    natives = []
    for s, _m, _c, _oc in plan.steps:
        native = s.native_step() if isinstance(s, Slave) else None
        if native is None:
            return None
        natives.append(native)
    loaded = load_compiled_loop()
    if loaded is None:
        return None
    return CompiledLoop(*loaded, plan.bus, max(plan.n_out, 1), plan.pre,
                        [(nat, m, c, m * h) for nat, (_s, m, c, _oc) in zip(natives, plan.steps)])


class Stepper:
    """A started master advanced step by step, with no record (:meth:`Master.stepper`).

    :meth:`advance` makes steps k0 .. k1-1 exactly as :meth:`Master.run` makes them (the same
    copies, calls and order; in C through :mod:`cosim.core.steploop` when every slave can be
    stepped there, else in Python). :attr:`bus` is the master's signal bus (ctypes doubles;
    :attr:`in_off`, :attr:`out_off` give each slave's first input and output slot), read and
    written by the caller between calls. A slave that refuses a step raises its own error.
    """

    def __init__(self, master: Master, plan: _Plan, start_time: float) -> None:
        self.master, self.plan = master, plan
        self.t0, self.h = float(start_time), master.step_size
        self.bus, self.in_off, self.out_off, self.n_out = plan.bus, plan.in_off, plan.out_off, plan.n_out
        self._steps = [(s.step if isinstance(s, Slave) else master._group_step(plan, s), m, c, oc, m * self.h)
                       for s, m, c, oc in plan.steps]
        self._fast = _compiled_loop(master, plan, self.h)
        master.last_loop = "compiled" if self._fast is not None else "python"
        self._rows = np.zeros((1, max(plan.n_out, 1)))        # the compiled loop writes its rows here
        self._rows_c = self._fast.rows(self._rows.ctypes.data) if self._fast is not None else None

    def advance(self, k0: int, k1: int) -> None:
        """Make steps k0 .. k1-1 (t_k = t_0 + k h)."""
        fast = self._fast
        if fast is not None:
            if self._rows.shape[0] < k1 - k0:
                self._rows = np.zeros((k1 - k0, self._rows.shape[1]))
                self._rows_c = fast.rows(self._rows.ctypes.data)
            try:
                fast.run(self._rows_c, k0, k0, k1, self.t0, self.h)
            except Failed as stop:
                raise stop.err from None
            return
        bus, obus, pre, opre = self.bus, self.plan.obj_bus, self.plan.pre, self.plan.opre
        t0, h = self.t0, self.h
        for k in range(k0, k1):
            t = t0 + k * h
            for d, s in pre:
                bus[d] = bus[s]
            if obus is not None:
                for d, s in opre:
                    obus[d] = obus[s]
            for step, m, copies, ocopies, dt in self._steps:
                if m == 1 or k % m == 0:
                    for d, s in copies:
                        bus[d] = bus[s]
                    if obus is not None:
                        for d, s in ocopies:
                            obus[d] = obus[s]
                    step(t, dt)


@dataclass
class _Plan:
    bus: ctypes.Array
    obj_bus: np.ndarray | None
    n_out: int
    order: list[Slave | Group]
    pre: Pairs
    opre: Pairs
    steps: list[tuple[Slave | Group, int, Pairs, Pairs]]
    layout: Layout
    in_off: dict[str, int]
    out_off: dict[str, int]


class _Run:
    """One run of a compiled plan: the per-step loop over the chunks of the record."""

    def __init__(self, master: Master, plan: _Plan, rec: Record, n: int, t0: float, h: float,
                 check_every: int, lim_cols: np.ndarray, lim_vals: np.ndarray,
                 progress: Callable[[float], None] | None = None):
        self.master, self.plan, self.rec = master, plan, rec
        self.progress = progress
        self.n, self.t0, self.h = n, t0, h
        self.check_every, self.lim_cols, self.lim_vals = check_every, lim_cols, lim_vals
        self.ft = set(plan.layout.ft_cols.tolist())
        lay = plan.layout
        # only floating columns can be non-finite (integer columns hold integral doubles, and an
        # object port's real slot is a placeholder)
        self.float_cols = np.array([j for j, d in enumerate(lay.dtypes) if d.kind == "f"], dtype=int)

    def go(self) -> SimulationResult:
        plan, rec, n, h = self.plan, self.rec, self.n, self.h
        bus = plan.bus
        outputs = np.ctypeslib.as_array(bus)[: max(plan.n_out, 1)]
        obus = plan.obj_bus
        oout = obus[: max(plan.n_out, 1)] if obus is not None else None
        steps = [(s.step if isinstance(s, Slave) else self.master._group_step(plan, s), m, c, oc, m * h)
                 for s, m, c, oc in plan.steps]
        fast = self._compiled()
        self.master.last_loop = "compiled" if fast is not None else "python"
        k = 0                                   # the next row to write
        while k <= n:
            buf, obuf = rec.new_chunk()
            # one view per row, made before the loop, for the Python loop only (the compiled
            # loop writes the chunk through its address)
            rows = list(buf) if fast is None else []
            orows = list(obuf) if obuf is not None else None
            base = k
            end = base + len(buf)               # rows base .. end-1 go in this chunk
            while k < min(end, n):
                b = min(k + self.check_every, end, n)
                try:
                    if fast is not None:
                        self._fast_steps(fast, buf, base, k, b)
                    elif oout is None:
                        self._steps(rows, outputs, bus, steps, base, k, b)
                    else:
                        self._steps_objects(rows, orows, outputs, oout, bus, obus, steps, base, k, b)
                except _Stopped as stop:
                    return self._stopped(stop, buf, obuf, base)
                self._check(buf, base, k, b)
                k = b
                if self.progress is not None:
                    self.progress(self.t0 + k * h)
            if k == n and end > n:              # the last row: states at t_N, feedthrough as finish leaves it
                buf[n - base] = outputs
                if orows is not None:
                    orows[n - base][...] = oout
                self._check(buf, base, n, n + 1)
                self._final_row(self.t0 + n * h)
                k = n + 1
            rec.commit(buf, obuf, k - base)
        return rec.result(self.t0, h)

    def _final_row(self, t: float, skip: str | None = None) -> None:
        """The feedthrough values of the last row: each slave's :meth:`Slave.finish` at ``t``
        (after the raw row is written: its feedthrough columns belong to the row before)."""
        plan = self.plan
        for s in self.master.slaves.values():
            if s.name != skip:
                s.finish(t)
        outputs = np.ctypeslib.as_array(plan.bus)[: max(plan.n_out, 1)]
        oout = plan.obj_bus[: max(plan.n_out, 1)] if plan.obj_bus is not None else None
        self.rec.final_feedthrough(outputs, oout)

    def _compiled(self) -> CompiledLoop | None:
        """The compiled loop for this run, when every slave can be stepped by it (else None)."""
        return _compiled_loop(self.master, self.plan, self.h)

    def _fast_steps(self, fast: CompiledLoop, buf: np.ndarray, base: int, k0: int, k1: int) -> None:
        """:meth:`_steps` in C (:mod:`cosim.core.steploop`), raising what the Python loop raises."""
        assert buf.dtype == np.float64 and buf.flags.c_contiguous
        try:
            fast.run(buf.ctypes.data, base, k0, k1, self.t0, self.h)
        except Failed as stop:
            if isinstance(stop.err, (RunError, CosimError)):
                raise _Stopped(stop.err, stop.k) from stop.err
            raise stop.err from None

    def _steps(self, rows, outputs, bus, steps, base, k0, k1) -> None:
        """The per-step loop for rows k0 .. k1-1 of the chunk starting at row ``base``."""
        pre = self.plan.pre
        t0, h = self.t0, self.h
        k = k0
        try:
            for k, row in zip(range(k0, k1), rows[k0 - base:k1 - base]):
                t = t0 + k * h          # from the step counter, never accumulated
                row[...] = outputs
                for d, s in pre:
                    bus[d] = bus[s]
                for step, m, copies, _oc, dt in steps:
                    if m == 1 or k % m == 0:
                        for d, s in copies:
                            bus[d] = bus[s]
                        step(t, dt)
        except (RunError, CosimError) as err:
            raise _Stopped(err, k) from err

    def _steps_objects(self, rows, orows, outputs, oout, bus, obus, steps, base, k0, k1) -> None:
        """:meth:`_steps` with the object bus copied and recorded too."""
        pre, opre = self.plan.pre, self.plan.opre
        t0, h = self.t0, self.h
        k = k0
        try:
            for k in range(k0, k1):
                t = t0 + k * h
                rows[k - base][...] = outputs
                orows[k - base][...] = oout
                for d, s in pre:
                    bus[d] = bus[s]
                for d, s in opre:
                    obus[d] = obus[s]
                for step, m, copies, ocopies, dt in steps:
                    if m == 1 or k % m == 0:
                        for d, s in copies:
                            bus[d] = bus[s]
                        for d, s in ocopies:
                            obus[d] = obus[s]
                        step(t, dt)
        except (RunError, CosimError) as err:
            raise _Stopped(err, k) from err

    # -- checks and early ends ------------------------------------------------------------------
    def _check(self, buf: np.ndarray, base: int, a: int, b: int) -> None:
        """DivergenceError (with the partial record) for the first bad sample in rows a..b-1."""
        k, j, value = self._first_bad(buf, base, a, b)
        if k < 0:
            return
        raise self._divergence(buf, None, base, k, j, value, b)

    def _first_bad(self, buf: np.ndarray, base: int, a: int, b: int) -> tuple[int, int, float]:
        # Raw rows: row k has states at t_k and feedthrough outputs at t_(k-1).
        blk = buf[a - base:b - base]
        fc = self.float_cols
        # The usual case first, without the bookkeeping below: every float column finite (no
        # fancy indexing when all columns are float) and every bounded signal within its bound
        finite = bool(np.isfinite(blk if fc.size == blk.shape[1] else blk[:, fc]).all()) if fc.size else True
        if finite and not (self.lim_cols.size and (np.abs(blk[:, self.lim_cols]) > self.lim_vals).any()):
            return -1, -1, math.nan
        bad = np.zeros(blk.shape, dtype=bool)
        if fc.size:
            bad[:, fc] = ~np.isfinite(blk[:, fc])
        if self.lim_cols.size:
            bad[:, self.lim_cols] |= np.abs(blk[:, self.lim_cols]) > self.lim_vals
        if not bad.any():
            return -1, -1, math.nan
        hits = np.argwhere(bad)
        ks = [max(0, a + int(r) - (1 if int(c) in self.ft else 0)) for r, c in hits]
        i = int(np.argmin(ks))
        j = int(hits[i][1])
        return ks[i], j, float(blk[int(hits[i][0]), j])

    def _divergence(self, buf, obuf, base: int, k: int, j: int, value: float, written: int) -> DivergenceError:
        slave, _, signal = self.plan.layout.columns[j].partition(".")
        reason = "non-finite"
        if np.isfinite(value):
            reason = f"|{signal}| > {self.lim_vals[list(self.lim_cols).index(j)]:g}"
        # keep the raw rows through k + 1 (the feedthrough values of sample k are in row k + 1)
        self.rec.commit(buf, obuf, min(written, k + 2) - base)
        partial = self.rec.result(self.t0, self.h, rows=k + 1)
        return DivergenceError(slave, signal, self.t0 + k * self.h, value, reason, step_index=k,
                               partial=partial)

    def _stopped(self, stop: _Stopped, buf, obuf, base: int) -> SimulationResult:
        err, k = stop.err, stop.k
        if isinstance(err, SimulationTerminated):
            return self._terminated(err, k, buf, obuf, base)
        if isinstance(err, DivergenceError):
            raise err
        # A slave refused a step (e.g. an FMU whose state overflowed): if the record already
        # shows the run leaving its bounds, report that divergence, which says more.
        kd, j, value = self._first_bad(buf, base, max(base, 0), k + 1)
        if kd >= 0:
            raise self._divergence(buf, obuf, base, kd, j, value, k + 1) from err
        self.rec.commit(buf, obuf, k + 1 - base)
        partial = self.rec.result(self.t0, self.h)
        if isinstance(err, RunError):
            raise err.in_run(step_index=k, partial=partial)
        raise err

    def _terminated(self, term: SimulationTerminated, k: int, buf, obuf, base: int) -> SimulationResult:
        """The record up to the time the FMU ended the run (see Master.run)."""
        plan = self.plan
        t_next = self.t0 + (k + 1) * self.h
        self.rec.commit(buf, obuf, k + 1 - base)
        if term.time is not None and term.time >= t_next - 1e-9 * max(1.0, abs(t_next)):
            # the FMU completed its step: finish the macro step for the others, keep row k + 1
            self._finish_step(term, k)
            buf, obuf = self.rec.new_chunk()
            buf[0][...] = np.ctypeslib.as_array(plan.bus)[: max(plan.n_out, 1)]
            if obuf is not None and plan.obj_bus is not None:
                obuf[0][...] = plan.obj_bus[: max(plan.n_out, 1)]
            self.rec.commit(buf, obuf, 1)
            try:
                self._final_row(t_next, skip=term.slave)
            except CosimError:
                pass        # the run ends here anyway; the termination is what is reported
        res = self.rec.result(self.t0, self.h)
        term.in_run(step_index=k)
        res.terminated = term
        return res

    def _finish_step(self, term: SimulationTerminated, k: int) -> None:
        plan, h = self.plan, self.h
        bus = plan.bus
        t = self.t0 + k * h
        after = False
        for st, m, copies, _oc in plan.steps:
            members = st.members if isinstance(st, Group) else (st,)
            if any(s.name == term.slave for s in members):
                after = True
                continue
            if not after or not (m == 1 or k % m == 0):
                continue
            for d, src in copies:
                bus[d] = bus[src]
            for member in members:
                try:
                    member.step(t, m * h)
                except CosimError:
                    pass        # the run ends here anyway; the termination is what is reported


class _Stopped(Exception):
    """Internal: a slave raised during step k."""

    def __init__(self, err: CosimError, k: int):
        super().__init__(str(err))
        self.err, self.k = err, k
