"""The fixed-step co-simulation master algorithm.

The master connects slaves (FMUs and Python components, all behind :class:`cosim.core.slave.Slave`)
by named signals ``"slave.port"``, orders them from their declared feedthrough, steps them at
T (or integer multiples of T) and records every output into a preallocated array that becomes a
pandas DataFrame at the end. See ``docs/architecture.md`` for the exact semantics of a step.

Why it is fast: all slave inputs and outputs live in one ctypes ``double`` bus; connections are
compiled into tuples of bus indices copied element by element (a foreign call such as
``ctypes.memmove`` costs more than a dozen element copies on the machines we measured);
recording a step is one copy of the output region into a prepared row view of a preallocated
record; the per-step loop touches only pre-bound locals. No array grows and no name is looked
up per step.
"""
from __future__ import annotations

import ctypes
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from cosim.core.errors import AlgebraicLoopError, ConnectionError_, CosimError, DivergenceError
from cosim.core.slave import Slave

METHODS = ("gauss-seidel", "jacobi")

_DOUBLE = ctypes.sizeof(ctypes.c_double)


@dataclass
class SimulationResult:
    """A recorded run: one row per sample t_k = t_0 + k T, k = 0..N.

    ``data`` has a ``time`` index (s) and one column per recorded signal, named
    ``"slave.port"``. Row k holds the values valid at t_k: states at t_k and feedthrough outputs
    (e.g. the control) computed at t_k; in the last row feedthrough outputs are held.
    """

    data: pd.DataFrame
    step_size: float
    units: dict[str, str] = field(default_factory=dict)

    @property
    def time(self) -> np.ndarray:
        return self.data.index.to_numpy()

    def __getitem__(self, signal: str) -> np.ndarray:
        return self.data[signal].to_numpy()

    def to_csv(self, path) -> None:
        """Write the time series as CSV (atomically: a partial file never remains)."""
        from cosim.core.io import atomic_write_csv
        atomic_write_csv(self.data, path)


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
        order the feedthrough dictates; Jacobi exchanges every signal at the start of the macro
        step, which delays feedthrough signals by one step.

    Examples
    --------
    >>> m = Master(0.01)
    >>> m.add(plant); m.add(ctrl)
    >>> m.connect("plant.u", "ctrl.u"); m.connect("ctrl.tau_X", "plant.tau_X")
    >>> result = m.run(40.0)
    """

    def __init__(self, step_size: float, method: str = "gauss-seidel"):
        if not (step_size > 0 and np.isfinite(step_size)):
            raise CosimError(f"master step size must be a positive number of seconds, got {step_size!r}")
        if method not in METHODS:
            raise CosimError(f"unknown master method {method!r}; choose one of {', '.join(METHODS)}")
        self.step_size = float(step_size)
        self.method = method
        self.slaves: dict[str, Slave] = {}
        self.multiples: dict[str, int] = {}
        self.connections: list[_Conn] = []
        self._plan = None
        self._runs = 0

    # -- building ------------------------------------------------------------------------------
    def add(self, slave: Slave, multiple: int = 1) -> Slave:
        """Add a slave that steps every ``multiple`` master steps (with dt = multiple T)."""
        if slave.name in self.slaves:
            raise ConnectionError_(f"a slave named {slave.name!r} is already in the master")
        if int(multiple) != multiple or multiple < 1:
            raise CosimError(f"slave {slave.name!r}: step multiple must be a positive integer, got {multiple!r}")
        self.slaves[slave.name] = slave
        self.multiples[slave.name] = int(multiple)
        self._plan = None
        return slave

    def replace(self, slave: Slave) -> Slave:
        """Swap in a slave with the same name and ports (e.g. a controller with other gains)."""
        old = self.slave(slave.name)
        if ([p.name for p in old.inputs], [p.name for p in old.outputs]) != \
                ([p.name for p in slave.inputs], [p.name for p in slave.outputs]):
            raise ConnectionError_(f"slave {slave.name!r}: the replacement has other ports")
        self.slaves[slave.name] = slave
        if self._plan is not None and dict(old.feedthrough) == dict(slave.feedthrough):
            # same ports and feedthrough: keep the plan, bind the newcomer to the old buffers
            slave.bind(old.u, old.y)
            self._plan.order[:] = [slave if s is old else s for s in self._plan.order]
            self._plan.steps[:] = [(slave if s is old else s, m, c) for s, m, c in self._plan.steps]
        else:
            self._plan = None
        return slave

    def connect(self, src: str, dst: str) -> None:
        """Connect output ``"slave.port"`` to input ``"slave.port"``."""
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

    # -- ordering --------------------------------------------------------------------------------
    def order(self) -> list[str]:
        """Slave names in stepping order (topological order of feedthrough edges)."""
        return [s.name for s in self._compile().order]

    def _is_ft_output(self, slave: Slave, port: str) -> bool:
        return bool(slave.feedthrough.get(port))

    def _check_algebraic_loops(self, conns: list[tuple[Slave, int, Slave, int]]) -> None:
        # Port graph: output -> input (connection), input -> output (feedthrough). A cycle is an
        # algebraic loop, whatever the stepping method: report its members in order.
        succ: dict[tuple[str, str, str], list[tuple[str, str, str]]] = {}
        for s, oi, d, ii in conns:
            succ.setdefault(("o", s.name, s.outputs[oi].name), []).append(("i", d.name, d.inputs[ii].name))
        for sl in self.slaves.values():
            for out, ins in sl.feedthrough.items():
                for i in ins:
                    succ.setdefault(("i", sl.name, i), []).append(("o", sl.name, out))
        colour: dict = {}
        stack: list = []

        def visit(node):
            colour[node] = 1
            stack.append(node)
            for nxt in succ.get(node, ()):
                c = colour.get(nxt, 0)
                if c == 1:
                    cyc = stack[stack.index(nxt):] + [nxt]
                    raise AlgebraicLoopError("algebraic loop: " + " -> ".join(f"{n[1]}.{n[2]}" for n in cyc))
                if c == 0:
                    visit(nxt)
            stack.pop()
            colour[node] = 2

        for node in list(succ):
            if colour.get(node, 0) == 0:
                visit(node)

    def _topological(self, edges: set[tuple[str, str]]) -> list[Slave]:
        names = list(self.slaves)
        indeg = {n: 0 for n in names}
        for _a, b in edges:
            indeg[b] += 1
        order: list[str] = []
        ready = [n for n in names if indeg[n] == 0]
        while ready:
            n = ready.pop(0)
            order.append(n)
            for a, b in sorted(edges, key=lambda e: names.index(e[1])):
                if a == n:
                    indeg[b] -= 1
                    if indeg[b] == 0:
                        ready.append(b)
        if len(order) < len(names):
            rest = [n for n in names if n not in order]
            raise AlgebraicLoopError(
                "feedthrough between co-simulation slaves forms a cycle that a fixed-step master "
                f"cannot order: {', '.join(rest)} (split a slave or use method='jacobi')")
        return [self.slaves[n] for n in order]

    # -- compilation -------------------------------------------------------------------------------
    def _compile(self):
        if self._plan is not None:
            return self._plan
        if not self.slaves:
            raise CosimError("the master has no slaves")
        conns: list[tuple[Slave, int, Slave, int]] = []
        seen_dst: dict[tuple[str, int], str] = {}
        for c in self.connections:
            s, sp = self._split(c.src)
            d, dp = self._split(c.dst)
            oi = s.output_index(sp)
            ii = d.input_index(dp)
            key = (d.name, ii)
            if key in seen_dst:
                raise ConnectionError_(f"input {c.dst} is connected twice (from {seen_dst[key]} and {c.src})")
            seen_dst[key] = c.src
            conns.append((s, oi, d, ii))
        self._check_algebraic_loops(conns)

        ft_edges = {(s.name, d.name) for s, oi, d, ii in conns
                    if self._is_ft_output(s, s.outputs[oi].name) and s is not d}
        jacobi = self.method == "jacobi"
        order = self._topological(set() if jacobi else ft_edges)

        # Bus layout: every output block, then every input block (contiguous per slave so that an
        # FMU reads/writes all its ports in one call).
        n_out = sum(len(s.outputs) for s in self.slaves.values())
        n_in = sum(len(s.inputs) for s in self.slaves.values())
        bus = (ctypes.c_double * max(n_out + n_in, 1))()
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
            s.bind(u, y)

        pre: list[tuple[int, int]] = []            # (dst, src) bus indices copied at step start
        per_slave: dict[str, list[tuple[int, int]]] = {n: [] for n in self.slaves}
        for s, oi, d, ii in conns:
            pair = (in_off[d.name] + ii, out_off[s.name] + oi)
            if jacobi or not self._is_ft_output(s, s.outputs[oi].name):
                pre.append(pair)
            else:
                per_slave[d.name].append(pair)

        columns: list[str] = []
        units: dict[str, str] = {}
        ft_cols: list[int] = []
        for s in self.slaves.values():
            for p in s.outputs:
                col = f"{s.name}.{p.name}"
                if self._is_ft_output(s, p.name):
                    ft_cols.append(len(columns))
                columns.append(col)
                units[col] = p.unit
        self._plan = _Plan(
            bus=bus, n_out=n_out, order=order,
            pre=tuple(sorted(pre)),
            steps=[(s, self.multiples[s.name], tuple(sorted(per_slave[s.name]))) for s in order],
            ft_cols=np.array(ft_cols, dtype=int),
            columns=columns, units=units)
        self._runs = 0
        return self._plan

    # -- running ---------------------------------------------------------------------------------
    def run(self, stop_time: float, start_time: float = 0.0, record: Sequence[str] | None = None,
            limits: Mapping[str, float] | None = None, check_every: int = 50) -> SimulationResult:
        """Run from ``start_time`` to ``stop_time`` (s) and return the recorded signals.

        Parameters
        ----------
        record : sequence of "slave.port", optional
            Signals to put in the result (default: every output).
        limits : mapping "slave.port" -> float, optional
            A run whose |signal| exceeds its bound stops with :class:`DivergenceError`
            (used to cut short diverging candidates when tuning).
        check_every : int
            Non-finite values and limits are checked on the record every this many steps; the
            reported time is still that of the first offending sample.

        Raises
        ------
        DivergenceError
            A recorded output became NaN/Inf or left its bound; ``err.partial`` holds the
            :class:`SimulationResult` up to and including the offending sample.
        """
        plan = self._compile()
        h = self.step_size
        n = int(round((stop_time - start_time) / h))
        if n < 1 or abs(start_time + n * h - stop_time) > 1e-9 * max(1.0, abs(stop_time)):
            raise CosimError(f"stop time {stop_time} s is not a positive whole number of master steps "
                             f"({h} s) after the start time {start_time} s")
        cols = [plan.columns.index(c) if c in plan.columns else self._unknown_signal(c)
                for c in (record or ())] if record else list(range(len(plan.columns)))
        lim_cols = np.array([plan.columns.index(c) if c in plan.columns else self._unknown_signal(c)
                             for c in (limits or {})], dtype=int)
        lim_vals = np.array(list((limits or {}).values()), dtype=float)

        for s in plan.order:
            if self._runs:
                s.reset()
            s.start(start_time)
        self._runs += 1

        rec = np.empty((n + 1, max(plan.n_out, 1)))
        try:
            self._loop(plan, rec, n, start_time, h, check_every, lim_cols, lim_vals)
        except DivergenceError as err:
            k = int(round((err.time - start_time) / h))
            err.partial = self._result(rec[: k + 1], start_time, h, cols, plan)
            raise
        return self._result(rec, start_time, h, cols, plan)

    def _unknown_signal(self, col: str):
        s, p = self._split(col)
        s.output_index(p)           # raises with the list of outputs
        raise ConnectionError_(f"unknown signal {col!r}")

    def _loop(self, plan, rec, n, t0, h, check_every, lim_cols, lim_vals):
        # The record is written once per step, at its start: row k then holds the states at t_k
        # and the feedthrough outputs of t_(k-1); _shift() moves the latter up one row after the
        # run (so row k holds everything valid at t_k) instead of a second copy per step.
        bus = plan.bus
        outputs = np.frombuffer(bus, dtype=np.float64, count=max(plan.n_out, 1))
        rows = list(rec)            # one view per row, made before the loop
        pre = plan.pre
        steps = [(s.step, m, copies, m * h) for s, m, copies in plan.steps]
        try:
            k = self._steps(rows, outputs, bus, pre, steps, t0, h, n, check_every, rec, plan, lim_cols, lim_vals)
        except CosimError as err:
            if isinstance(err, DivergenceError):
                raise
            # A slave refused a step (e.g. an FMU whose state overflowed): if the record already
            # shows the run leaving its bounds, report that divergence, which says more.
            k_fail = getattr(err, "step_index", None)
            if k_fail is None:
                raise
            try:
                self._check(rec, 0, k_fail + 1, t0, h, plan, lim_cols, lim_vals, shift=False)
            except DivergenceError as div:
                self._shift(rec[: int(round((div.time - t0) / h)) + 2], plan)
                raise div from err
            raise
        rows[n][...] = outputs
        self._check(rec, k, n + 1, t0, h, plan, lim_cols, lim_vals)
        self._shift(rec, plan)

    def _steps(self, rows, outputs, bus, pre, steps, t0, h, n, check_every, rec, plan, lim_cols, lim_vals) -> int:
        """The per-step loop; returns the first record row not yet checked."""
        next_check = check_every
        k0 = 0
        k = 0
        try:
            for k in range(n):
                t = t0 + k * h          # from the step counter, never accumulated
                rows[k][...] = outputs
                for d, s in pre:
                    bus[d] = bus[s]
                for step, m, copies, dt in steps:
                    if m == 1 or k % m == 0:
                        for d, s in copies:
                            bus[d] = bus[s]
                        step(t, dt)
                if k == next_check:
                    self._check(rec, k0, k + 1, t0, h, plan, lim_cols, lim_vals)
                    k0 = k + 1
                    next_check += check_every
        except CosimError as err:
            if not isinstance(err, DivergenceError):
                err.step_index = k
            raise
        return k0

    @staticmethod
    def _shift(rec, plan) -> None:
        if plan.ft_cols.size and rec.shape[0] > 1:
            ft = plan.ft_cols
            rec[:-1, ft] = rec[1:, ft]        # the last row keeps the held value

    def _check(self, rec, a, b, t0, h, plan, lim_cols, lim_vals, shift=True):
        # Raw rows: row k has states at t_k and feedthrough outputs at t_(k-1).
        blk = rec[a:b]
        bad = ~np.isfinite(blk)
        if lim_cols.size:
            bad[:, lim_cols] |= np.abs(blk[:, lim_cols]) > lim_vals
        if not bad.any():
            return
        hits = np.argwhere(bad)
        ft = set(plan.ft_cols.tolist())
        # sample index of each hit: feedthrough columns lag one row
        ks = [a + int(k) - (1 if int(j) in ft else 0) for k, j in hits]
        i = int(np.argmin(ks))
        k, j = ks[i], int(hits[i][1])
        value = float(blk[int(hits[i][0]), j])
        slave, _, signal = plan.columns[j].partition(".")
        reason = "non-finite"
        if np.isfinite(value):
            reason = f"|{signal}| > {lim_vals[list(lim_cols).index(j)]:g}"
        err = DivergenceError(slave, signal, t0 + k * h, value, reason)
        if shift:
            self._shift(rec[: a + int(hits[i][0]) + 1], plan)
        raise err

    def _result(self, rec, t0, h, cols, plan) -> SimulationResult:
        names = [plan.columns[c] for c in cols]
        t = t0 + np.arange(rec.shape[0]) * h
        df = pd.DataFrame(rec[:, cols], index=pd.Index(t, name="time"), columns=names)
        return SimulationResult(df, h, {c: plan.units[c] for c in names})

    def terminate(self) -> None:
        """Terminate every slave (free FMU instances, stop worker processes)."""
        for s in self.slaves.values():
            s.terminate()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.terminate()


@dataclass
class _Plan:
    bus: ctypes.Array
    n_out: int
    order: list[Slave]
    pre: tuple[tuple[int, int], ...]
    steps: list[tuple[Slave, int, tuple[tuple[int, int], ...]]]
    ft_cols: np.ndarray
    columns: list[str]
    units: dict[str, str]
