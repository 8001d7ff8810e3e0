"""When a step reads an FMU's outputs: before it (feedthrough outputs, valid at t_k) or after it.

The slave contract (:mod:`cosim.core.slave`) says what ``y`` holds after ``step(t, h)``: an
output with direct feedthrough is its value at ``t`` (from the inputs at ``t``), every other
output its value at ``t + h``. The master passes the former on within the macro step
(Gauss-Seidel) and records it in row k, the latter in row k + 1.

An FMU computes a feedthrough output y = g(x, u) in one of two ways, and the importer cannot
tell which from the modelDescription:

* **on get** (the FMI definition; the standard's Reference FMUs, Modelica tools): after the
  inputs u(t_k) are set, a get returns g(x(t_k), u(t_k)); after ``doStep`` it returns
  g(x(t_k + h), u(t_k)), the state advanced with the old input. Such an output must be read
  after the inputs are set and before ``doStep`` (an FMU with a state and a feedthrough, e.g.
  y = C x + D u, would otherwise be recorded and passed on one step early);
* **in doStep** (PythonFMU, hand-written and cppfmu-style FMUs, among them the controllers
  ``vessel-cosim export-controller`` writes): the value changes only inside ``doStep``, which
  computes it from the inputs at t_k and holds it. Read before ``doStep`` it is the previous
  step's value; it must be read after.

So the importer asks the FMU, once per start (:func:`outputs_read_before`): with every
continuous real input moved by 0.1 % (at least 1e-3, inward of a declared min/max), does the
output change before any step? The outputs that do are computed on get and are read before
each step; all others after it, as before. The inputs are put back and the outputs read again,
so the FMU is where it was (setting inputs and reading outputs at one communication point is
what an iterating master does; FMI allows it in every version and interface). An output the
probe misses (an input that has no effect at the start, a saturated law) is read after the
step. After the last step of a run, :meth:`finish` methods read the early outputs once more:
row N then holds g(x(t_N), u(t_(N-1))), what fmpy and libcosim record there.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from cosim.core.errors import CosimError
from cosim.fmi.variables import PortTable

__all__ = ["OutputTiming", "outputs_read_before", "split_group", "PROBE_STEP"]

#: the relative move of each probed input (an absolute move of at least this much)
PROBE_STEP = 1e-3


def _bound(text: Any) -> float | None:
    try:
        v = float(text)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def _moves(u: Any, table: PortTable) -> list[tuple[int, float]]:
    """(input index, probe value) for every continuous real input that can be moved."""
    out = []
    for i, (p, pv) in enumerate(zip(table.ports, table.vars)):
        if p.type not in ("Float64", "Float32") or pv.discrete:
            continue
        x = float(u[i])
        if not math.isfinite(x):
            continue
        d = PROBE_STEP * max(1.0, abs(x))
        hi, lo = _bound(getattr(pv.var, "max", None)), _bound(getattr(pv.var, "min", None))
        if hi is not None and x + d > hi:
            d = -d
        if lo is not None and x + d < lo:
            continue
        out.append((i, x + d))
    return out


def outputs_read_before(u: Any, y: Any, ins: PortTable, outs: PortTable,
                        feedthrough: Mapping[str, Sequence[str]],
                        write: Callable[[], None], read: Callable[[], None]) -> frozenset[str]:
    """The output variables an FMU computes on get from the inputs just set (see module doc).

    ``u``, ``y`` are the slave's bound buffers holding the current inputs and the outputs read
    with them; ``write()`` sets every probed input in the FMU from ``u``, ``read()`` reads every
    output into ``y``. Candidates are the outputs with declared feedthrough that travel in ``y``.
    """
    cand = [j for j, p in enumerate(outs.ports) if feedthrough.get(p.name) and not p.on_object_bus]
    if not cand:
        return frozenset()
    moves = _moves(u, ins)
    if not moves:
        return frozenset()
    saved = [u[i] for i, _ in moves]
    before = [y[j] for j in cand]
    after = before
    try:
        for i, v in moves:
            u[i] = v
        write()
        read()
        after = [y[j] for j in cand]
    except CosimError:
        after = before          # an FMU that refuses the moved input: keep reading after the step
    finally:
        for (i, _), v in zip(moves, saved):
            u[i] = v
        write()
        read()
    return frozenset(outs.vars[j].var.name for j, a, b in zip(cand, before, after)
                     if not (a == b or (a != a and b != b)))


def split_group(table: PortTable, first: int, n: int, variables: Sequence[Any],
                early: frozenset[str]) -> list[tuple[int, int, list[Any], bool]]:
    """A type group of output ports as runs of consecutive variables read at the same time:
    ``(first port, number of ports, variables, read before the step)`` in port order."""
    runs: list[tuple[int, int, list[Any], bool]] = []
    port = first
    for v in variables:
        count = table.vars[port].count
        before = v.name in early
        if runs and runs[-1][3] == before:
            f0, n0, vs, b = runs[-1]
            runs[-1] = (f0, n0 + count, vs + [v], b)
        else:
            runs.append((port, count, [v], before))
        port += count
    assert port == first + n, (port, first, n)
    return runs


class OutputTiming:
    """What the co-simulation and model-exchange slaves share about when their outputs are read:
    the probe at start, Jacobi's request to read every output late, and the answer
    (``outputs_before_step``). A slave supplies ``_probe_write(t)`` (its inputs into the FMU),
    ``_probe_read(t)`` (its outputs onto the bus) and ``_rebuild_readers()`` (its step's readers
    split anew by ``_early``)."""

    _early: frozenset[str] = frozenset()    # output variables read before the step
    _late = False                           # Jacobi: every output after the step

    def _probe_write(self, t: float) -> None:
        raise NotImplementedError

    def _probe_read(self, t: float) -> None:
        raise NotImplementedError

    def _rebuild_readers(self) -> None:
        raise NotImplementedError

    def _time_outputs(self, t: float) -> None:
        """Ask the FMU which feedthrough outputs it computes on get (:func:`outputs_read_before`)
        and rebuild the step's readers when the answer changed."""
        s: Any = self                       # the slave's ports and port tables
        if not any(s.feedthrough.values()) or self._late:
            if self._early:                 # read late now: every output after the step
                self._early = frozenset()
                self._rebuild_readers()
            return
        early = outputs_read_before(s.u, s.y, s._in, s._out, s.feedthrough,
                                    lambda: self._probe_write(t), lambda: self._probe_read(t))
        if early != self._early:
            self._early = early
            self._rebuild_readers()

    def read_outputs_late(self, late: bool) -> None:
        """Jacobi: read every output after the step (see :meth:`cosim.core.slave.Slave.read_outputs_late`)."""
        self._late = bool(late)

    @property
    def outputs_before_step(self) -> frozenset[str]:
        """The output variables each step reads before advancing."""
        return self._early
