"""Lockstep batches: N closed loops of one structure stepped together in one process (docs/lockstep.md).

Tuning, ``compare --samples`` and Monte Carlo runs are batches of closed loops that differ only in
their gains and plant parameters. One at a time, each run pays its own per-step Python (the
controller's float kernel, the master's copies and checks) on top of the FMU's step. A
:class:`LockstepLoop` steps N of them together:

* the plant is N instances of the same FMU, stepped by one call per master step into the compiled
  loop (``cosim_lockstep`` in ``cosim/core/_steploop.c``, :class:`cosim.core.steploop.Lockstep`),
  each reading and writing its own row of the batch's arrays;
* the controllers are the members' own controller objects, stepped as arrays
  (:mod:`controllers.lockstep`: one numpy expression per term of the law, no Python loop over
  members), and so is the thrust allocation of a thruster-driven plant
  (:meth:`cosim.vessel.allocation.ThrustAllocation.step_arrays`);
* the reference is one table for the batch; the disturbance is the scenario's or one table per
  member (a Monte Carlo realisation); the plant parameters are per member;
* what is kept is what the one-at-a-time path reports: the running sums of the metrics per
  member (:class:`cosim.vessel.metrics.MetricSums`) and the series of the members asked for, so
  memory does not grow with the run.

Every member's result equals what :meth:`ClosedLoop.run <cosim.loop.closed_loop.ClosedLoop.run>`
gives for it, to the bit: the same floating-point operations in the same order (the compiled loop
makes the same FMU calls at the same times; the arrays compute the scalar kernels' expressions;
the metrics are running sums in sample order on both paths). Divergence is found as the master
finds it: the non-finite and bound checks of the record, the first offending sample with its
column, reported after the block of 50 rows the master checks at once (a member is stepped up to
that block's end, as alone). A member whose FMU refuses a step or ends the simulation is run again
alone (``fallback``), so that its result is the one-at-a-time path's by construction; so is a
diverging member whose series is kept (its series ends at the divergence).

What runs in lockstep (:func:`lockstep_reason` says why not, and the caller then runs the tasks
one at a time, saying so in the debug log): a plant that is an in-process co-simulation FMU with
Float64 ports which may be instantiated several times per process and is not written in Python
(PythonFMU), on the Gauss-Seidel master, with the compiled loop available; the loop's standard
slaves (reference, the project's pseudo-inverse allocation, a disturbance table); controllers with
a vectorised law (:func:`controllers.lockstep.vector_reason`).
"""
from __future__ import annotations

import logging
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from cosim.core import steploop
from cosim.core.errors import DivergenceError, FMUError, SimulationTerminated
from cosim.core.master import CHECK_EVERY, check_block_end
from cosim.core.schedule import declared_feedthrough, is_ft_output
from cosim.core.sources import TableSource
from cosim.loop.closed_loop import ClosedLoop, RunResult, loop_series
from cosim.vessel.allocation import ThrustAllocation
from cosim.vessel.metrics import MetricSums, metrics_from_sums
from cosim.vessel.names import NU, TAU, TAU_ALLOCATED, TAU_DELIVERED

__all__ = ["LockstepLoop", "Member", "NotLockstep", "lockstep_reason", "run_batch"]

log = logging.getLogger(__name__)

# the ufuncs of the per-step path, bound once (out given positionally: the cheapest call)
_add, _sub, _mul, _abs, _max = np.add, np.subtract, np.multiply, np.abs, np.maximum
_le, _or = np.less_equal, np.logical_or

#: largest finite double: |x| <= it is "finite" (the bound of columns without a bound)
_FINITE = float(np.finfo(float).max)


class NotLockstep(Exception):
    """The batch cannot run in lockstep; ``str(err)`` says why (the caller runs it one at a time)."""


@dataclass(frozen=True)
class Member:
    """One closed loop of a lockstep batch.

    Attributes
    ----------
    controller : SlidingModeController
        The member's controller (built as for a single run: ``controllers.make_controller``).
    plant_parameters : mapping name -> value
        Every start value of the member's plant FMU (the loop's own, e.g. the scenario's initial
        state, and the member's, e.g. a Monte Carlo sample's Table 2 values).
    disturbance : ndarray (rows, 3), optional
        The member's disturbance samples (columns in the disturbance source's output order,
        sample k at t_k) instead of the scenario's.
    labels : mapping
        Passed to the result as :meth:`ClosedLoop.run <cosim.loop.closed_loop.ClosedLoop.run>`'s
        keywords (``plant=`` and ``controller=`` name them; the rest become ``RunResult.labels``).
    keep_series : bool
        Keep the member's time series (``RunResult.series``); otherwise it is an empty frame.
    """

    controller: Any
    plant_parameters: Mapping[str, Any] = field(default_factory=dict)
    disturbance: np.ndarray | None = None
    labels: Mapping[str, Any] = field(default_factory=dict)
    keep_series: bool = False


def lockstep_reason(loop: ClosedLoop) -> str | None:
    """Why the closed loop's runs cannot step in lockstep (None: they can); see the module doc."""
    from cosim.fmi.cs_slave import FMUSlave
    plant = loop.plant
    if type(plant) is not FMUSlave:
        return (f"the plant is a {type(plant).__name__} (a mapped FMU, a worker-process FMU, model exchange "
                "or a Python plant); lockstep steps in-process co-simulation FMUs")
    md = plant.model_description
    cs = md.coSimulation
    if cs is not None and getattr(cs, "canBeInstantiatedOnlyOncePerProcess", False):
        return f"{plant.path} may be instantiated only once per process"
    if (md.generationTool or "").lower().startswith("pythonfmu"):
        return f"{plant.path} is written in Python (PythonFMU)"
    if any(p.type != "Float64" for p in plant.inputs + plant.outputs):
        return f"{plant.path} has ports of other types than Float64"
    m = loop.master
    if m.method != "gauss-seidel":
        return f"the master steps {m.method}"
    if not (m.compiled_loop and steploop.enabled()):
        return "the compiled loop is off (VESSEL_COSIM_STEPLOOP=0 or Master(compiled_loop=False))"
    if steploop.load() is None:
        return "the compiled loop is unavailable (no C compiler)"
    expected = {plant.name, loop.controller.name, "ref"}
    if loop.allocation is not None:
        if type(loop.allocation) is not ThrustAllocation:
            return f"the allocation is a {type(loop.allocation).__name__}"
        reason = loop.allocation.vector_reason()
        if reason is not None:
            return reason
        expected.add(loop.allocation.name)
    if loop.disturbance is not None:
        expected.add(loop.disturbance.name)
    if set(m.slaves) != expected or any(m.multiples[s] != 1 for s in m.slaves):
        return f"the loop has other slaves than plant, controller, sources and allocation ({', '.join(m.slaves)})"
    if type(m.slave("ref")) is not TableSource or (loop.disturbance is not None
                                                  and type(loop.disturbance) is not TableSource):
        return "the loop's sources are not tables"
    return None


def _runs(pairs: Sequence[tuple[int, int]]) -> list[tuple[tuple[int, int], tuple[int, int]]]:
    """(destination, source) index pairs as runs of consecutive indices: ((d0, d1), (s0, s1))."""
    out: list[tuple[tuple[int, int], tuple[int, int]]] = []
    for d, s in sorted(pairs):
        if out and out[-1][0][1] == d and out[-1][1][1] == s:
            (d0, _), (s0, _) = out[-1]
            out[-1] = ((d0, d + 1), (s0, s + 1))
        else:
            out.append(((d, d + 1), (s, s + 1)))
    return out


class LockstepLoop:
    """N closed loops with the structure of ``template`` (a :class:`ClosedLoop`), stepped together.

    The template supplies the scenario, the plant FMU and its loop (connections, sources,
    allocation, bounds); members differ in controller, plant start values and disturbance
    (:class:`Member`). The batch keeps its FMU instances (extracted once) between runs, as a
    :class:`ClosedLoop` keeps its plant.

    Raises
    ------
    NotLockstep
        :func:`lockstep_reason` is not None.
    """

    def __init__(self, template: ClosedLoop):
        reason = lockstep_reason(template)
        if reason is not None:
            raise NotLockstep(reason)
        self.template = template
        m = template.master
        plant, ctrl = template.plant, template.controller
        self.plant_name = plant.name
        p_out = [p.name for p in plant.outputs]
        p_in = [p.name for p in plant.inputs]
        self.n_out, self.n_in = len(p_out), len(p_in)
        self.alloc = template.allocation
        n_a = len(self.alloc.outputs) if self.alloc is not None else 0
        # the batch's outputs, one row per member, in Fortran order (whole columns contiguous):
        # [plant outputs | tau | allocation outputs]; the plant inputs in an array of their own
        self.T0 = self.n_out
        self.A0 = self.T0 + 3
        self.U0 = self.A0 + n_a
        self.uvr = [p_out.index(n) for n in NU]
        # where each plant input comes from
        src_of: dict[str, tuple[str, str]] = {}
        for c in m.connections:
            s_name, _, s_port = c.src.partition(".")
            d_name, _, d_port = c.dst.partition(".")
            if d_name == plant.name:
                src_of[d_port] = (s_name, s_port)
            if d_name == ctrl.name and d_port not in TAU_DELIVERED + TAU_ALLOCATED:
                want = (plant.name, d_port) if d_port in NU else ("ref", d_port)
                if (s_name, s_port) != want:
                    raise NotLockstep(f"controller input {d_port} comes from {c.src}")
        self.u_from_tau: list[tuple[int, int]] = []      # (plant input, tau index)
        self.u_from_alloc: list[tuple[int, int]] = []    # (plant input, allocation output)
        self.u_from_dist: list[tuple[int, int]] = []     # (plant input, disturbance column)
        dist = template.disturbance
        for port, (s_name, s_port) in src_of.items():
            i = p_in.index(port)
            if s_name == ctrl.name:
                self.u_from_tau.append((i, TAU.index(s_port)))
            elif self.alloc is not None and s_name == self.alloc.name:
                self.u_from_alloc.append((i, [p.name for p in self.alloc.outputs].index(s_port)))
            elif dist is not None and s_name == dist.name:
                self.u_from_dist.append((i, [p.name for p in dist.outputs].index(s_port)))
            else:
                raise NotLockstep(f"plant input {port} comes from {s_name}.{s_port}")
        # what the plant offers the controller besides u v r (ClosedLoop.feedback): the columns of
        # the delivered force and of the allocated force in the batch's output block
        fb = template.feedback
        a_out = [p.name for p in self.alloc.outputs] if self.alloc is not None else []

        def out_cols(slave: str | None, ports) -> list[int] | None:
            if slave is None:
                return None
            if slave == plant.name:
                return [p_out.index(n) for n in ports]
            if self.alloc is not None and slave == self.alloc.name:
                return [self.A0 + a_out.index(n) for n in ports]
            raise NotLockstep(f"the controller's feedback comes from {slave}")
        self.delivered_cols = out_cols(fb.delivered, fb.delivered_ports)
        self.allocated_cols = out_cols(fb.allocated, TAU_ALLOCATED) if fb.allocated is not None else None
        self.sat_col = self.A0 + a_out.index("saturated") if "saturated" in a_out else None
        self.tau_slices = _runs(self.u_from_tau)
        self.alloc_slices = _runs(self.u_from_alloc)
        self.dist_slices = _runs(self.u_from_dist)
        # the raw record row of the master, column by column: (slave, signal, source, index, feedthrough)
        ref = m.slave("ref")
        assert isinstance(ref, TableSource)
        self.ref = ref
        self.columns: list[tuple[str, str, str, int, bool]] = []
        # the slaves of a lockstep loop declare their dependencies (none is decoupled on a cycle)
        ft = declared_feedthrough(m.slaves)
        for s in m.slaves.values():
            for i, p in enumerate(s.outputs):
                if s is plant:
                    where = ("out", i)
                elif s is ctrl:
                    where = ("out", self.T0 + i)
                elif s is self.alloc:
                    where = ("out", self.A0 + i)
                elif s is ref:
                    where = ("ref", i)
                else:
                    where = ("dist", i)
                self.columns.append((s.name, p.name, where[0], where[1], is_ft_output(ft, s, p.name)))
        self.n_record = len(self.columns)        # the master's bus outputs (its record's width)
        bounds = np.full(self.U0, _FINITE)
        self.limits: dict[int, float] = {}
        for key, value in template._limits.items():
            s_name, _, port = key.partition(".")
            if s_name != plant.name:
                raise NotLockstep(f"a bound on {key}")
            bounds[p_out.index(port)] = float(value)
            self.limits[p_out.index(port)] = float(value)
        self.bounds = bounds
        order = m.order()
        self.dist_before_plant = dist is not None and order.index(dist.name) < order.index(plant.name)
        self._unzipped: tuple[str, bool] | None = None
        self._pool: list[Any] = []          # FMUSlave instances, bound to rows of _ubuf, _ybuf
        self._ubuf = np.zeros((0, self.n_in))
        self._ybuf = np.zeros((0, self.n_out))
        self._alive = np.zeros(0, dtype=np.uint8)
        self._lock: steploop.Lockstep | None = None
        self._lock_natives: list[Any] = []
        self.broken: str | None = None
        #: batches run, members in them, members that ran alone (fallback)
        self.stats = {"batches": 0, "members": 0, "alone": 0}

    # -- instances ---------------------------------------------------------------------------------
    def _members(self, n: int) -> list[Any]:
        """The first n instances, each bound to its own row of the FMU buffers (grown as needed)."""
        from cosim.fmi.cs_slave import FMUSlave
        from cosim.fmi.instance import extract_fmu
        plant: Any = self.template.plant       # an FMUSlave: Lockstep takes FMU plants only
        if self._unzipped is None:
            self._unzipped = extract_fmu(Path(plant.path))
        if n > self._ybuf.shape[0]:
            cap = max(n, 2 * self._ybuf.shape[0])
            self._ubuf = np.zeros((cap, self.n_in))
            self._ybuf = np.zeros((cap, self.n_out))
            self._alive = np.zeros(cap, dtype=np.uint8)
            self._lock = None
            for j, inst in enumerate(self._pool):
                self._bind(inst, j)
        while len(self._pool) < n:
            # the plant's own path (its errors name it), one extracted copy for all
            first = self._pool[0] if self._pool else None
            inst = FMUSlave(plant.path, name=plant.name, logging=plant.logging, sibling=first,
                            unpacked=self._unzipped[0])
            self._bind(inst, len(self._pool))
            self._pool.append(inst)
        return self._pool[:n]

    def _bind(self, inst: Any, j: int) -> None:
        import ctypes
        u = (ctypes.c_double * self.n_in).from_buffer(self._ubuf.data, j * self.n_in * 8)
        y = (ctypes.c_double * self.n_out).from_buffer(self._ybuf.data, j * self.n_out * 8)
        inst.bind(u, y)

    def close(self) -> None:
        """Free the instances and the extracted FMU."""
        from cosim.fmi import archive
        for inst in self._pool:
            inst.terminate()
        self._pool = []
        self._lock = None
        if self._unzipped is not None and self._unzipped[1]:
            archive.remove_extracted(self._unzipped[0])
        self._unzipped = None

    def _lockstep(self, insts: Sequence[Any]) -> steploop.Lockstep:
        """The compiled batch step of these instances (made again when an instance changed)."""
        natives = [inst.native_step() for inst in insts]
        if any(nat is None for nat in natives):
            raise NotLockstep("an FMU instance has no compiled step")
        if any(nat.n_pre for nat in natives):
            # read before doStep (cosim.fmi.output_timing): the batch step reads outputs after it only
            raise NotLockstep("the FMU computes outputs with feedthrough on get")
        lock = self._lock
        if lock is None or len(natives) > len(self._lock_natives) or \
                any(a is not b for a, b in zip(natives, self._lock_natives)):
            loaded = steploop.load()
            assert loaded is not None
            lock = self._lock = steploop.Lockstep(*loaded, natives, self.template.scenario.step,
                                                  self._alive[:len(natives)])
            self._lock_natives = natives
        lock.n = len(natives)
        return lock

    # -- a batch -----------------------------------------------------------------------------------
    def run(self, members: Sequence[Member], fallback: Callable[[int], RunResult]) -> list[RunResult]:
        """Run every member; its result as :meth:`ClosedLoop.run` gives it (see the module doc).

        ``fallback(i)`` runs member ``i`` alone (the one-at-a-time path) and returns its result;
        it is called for the members that end otherwise than by completing or diverging.

        Raises
        ------
        NotLockstep
            A controller has no vectorised law, or an earlier Fatal status made the FMU unusable
            here; nothing has run.
        """
        from controllers.lockstep import law_groups
        if self.broken is not None:
            raise NotLockstep(self.broken)
        N = len(members)
        for mb in members:      # as ClosedLoop.set_controller does: the TDE input, anti-windup, free DOFs
            self.template.configure_controller(mb.controller)
        groups = law_groups([mb.controller for mb in members])
        if isinstance(groups, str):
            raise NotLockstep(groups)
        if N == 0:
            return []
        # the members of a law group side by side: each group works on slices (views) of the arrays
        order = [int(i) for idx, _g in groups for i in idx]
        if order != list(range(N)):
            members = [members[i] for i in order]
            groups = law_groups([mb.controller for mb in members])
            assert not isinstance(groups, str)
        run = _BatchRun(self, list(members), groups)
        with np.errstate(all="ignore"):
            run.go()
        out: list[RunResult | None] = [None] * N
        for j in range(N):
            if j not in run.rerun:
                out[order[j]] = run.result(j)
        self.stats["batches"] += 1
        self.stats["members"] += N
        self.stats["alone"] += len(run.rerun)
        for j in sorted(run.rerun, key=lambda j: order[j]):
            out[order[j]] = fallback(order[j])
        return [r for r in out if r is not None]


class _BatchRun:
    """One run of a batch: its arrays, the step loop, the members' ends (see LockstepLoop.run)."""

    def __init__(self, batch: LockstepLoop, members: list[Member], groups):
        self.b, self.members, self.groups = batch, members, groups
        tpl = batch.template
        sc = tpl.scenario
        self.n, self.h, self.t0 = sc.n_steps, sc.step, 0.0
        N = self.N = len(members)
        self.insts = batch._members(N)
        # what the master's bus holds of each member: its raw record row [plant outputs | tau |
        # allocation outputs] and the plant inputs, as (N, .) arrays in Fortran order
        out = self.out = np.zeros((N, batch.U0), order="F")
        self.Y = out[:, :batch.n_out]
        self.T = out[:, batch.T0:batch.A0]
        self.A = out[:, batch.A0:batch.U0]
        self.U = np.zeros((N, batch.n_in), order="F")
        self.chk = out
        u = batch.uvr[0]
        self.x = self.Y[:, u:u + 3] if batch.uvr == [u, u + 1, u + 2] else None
        # the reference, one table for all; rows of each step (TableSource.row_index)
        ref = batch.ref
        self.ref_rows = [ref.row_index(k, self.t0, self.h) for k in range(self.n + 1)]
        self.ref_table = ref.table
        # None without a disturbance source; Any so that the step loop indexes them unchecked
        self.dist_rows: Any = None
        self.dist_shared: Any = None
        self.dist_member: Any = None
        dist = tpl.disturbance
        if dist is not None:
            self.dist_rows = [dist.row_index(k, self.t0, self.h) for k in range(self.n + 1)]
            tables = [mb.disturbance for mb in members]
            if all(t is None for t in tables):
                self.dist_shared = dist.table
            else:
                self.dist_member = np.stack([dist.table if t is None else np.asarray(t, dtype=float)
                                             for t in tables])
                if self.dist_member.shape[1:] != dist.table.shape:
                    raise NotLockstep(f"a member's disturbance has shape {self.dist_member.shape[1:]}, "
                                      f"the loop's {dist.table.shape}")
        # the members' ends
        self.alive = batch._alive[:N]
        self.skip = np.zeros(N, dtype=bool)           # not checked any more (pending, ended)
        self.ended = np.zeros(N, dtype=bool)          # not stepped any more
        self.active = N
        self.pending: dict[int, tuple[int, DivergenceError]] = {}    # j -> (block end, divergence)
        self.diverged: dict[int, DivergenceError] = {}
        self.failed: dict[int, FMUError] = {}
        self.rerun: set[int] = set()
        self.keep = np.array([j for j, mb in enumerate(members) if mb.keep_series], dtype=np.intp)
        self.kept: Any = np.zeros((self.n + 1, len(self.keep), batch.U0)) if len(self.keep) else None
        # running sums of the metrics (cosim.vessel.metrics.MetricSums)
        z = lambda: np.zeros((N, 3), order="F")   # noqa: E731
        self.e, self.e2, self.t2, self.var, self.peak, self.tmp, self.prev = z(), z(), z(), z(), z(), z(), z()
        self.sat = np.zeros(N)
        self.demand: Any = np.zeros(N) if batch.alloc is not None else None
        self.demand_k: Any = np.zeros(N) if batch.alloc is not None else None

    # -- start -------------------------------------------------------------------------------------
    def _start(self) -> None:
        """Start every member as Master._start starts a loop: start values, tau = 0, the plant last."""
        b = self.b
        N = self.N
        for inst, mb in zip(self.insts, self.members):
            inst._log.clear()                 # its last message is then of this run (see _failed)
            inst.parameters.clear()
            inst.set_parameters(dict(mb.plant_parameters))
            inst.write_starts()
        self.U[...] = b._ubuf[:N]             # unconnected inputs keep their start values
        self.T[...] = 0.0
        self.A[...] = 0.0
        self._plant_inputs(self.dist_start())
        b._ubuf[:N] = self.U                  # what the FMUs see when they initialise
        for inst in self.insts:
            inst.start(self.t0)
        self.Y[...] = b._ybuf[:N]
        for _idx, g in self.groups:
            g.start()
        self.alive[...] = 1
        self.lock = b._lockstep(self.insts)
        self.lock.use(N, self.U, self.Y)

    def dist_start(self) -> Any:
        """The disturbance the plant inputs hold when the plant starts (the source's start values,
        or its first sample when it starts before the plant)."""
        b = self.b
        if not b.u_from_dist:
            return None
        if not b.dist_before_plant:
            source = b.template.disturbance
            assert source is not None, "u_from_dist implies a disturbance source"
            return np.array([p.start for p in source.outputs], dtype=float)
        return self._dist(0)

    def _dist(self, k: int) -> np.ndarray:
        row = self.dist_rows[k]
        return self.dist_shared[row] if self.dist_shared is not None else self.dist_member[:, row, :]

    def _dist_inputs(self, dist: Any) -> None:
        U = self.U
        for (u0, u1), (c0, c1) in self.b.dist_slices:
            U[:, u0:u1] = dist[..., c0:c1]

    def _plant_inputs(self, dist: Any) -> None:
        """The connected plant inputs from the controller, the allocation and the disturbance."""
        U = self.U
        for (u0, u1), (c0, c1) in self.b.tau_slices:
            U[:, u0:u1] = self.T[:, c0:c1]
        for (u0, u1), (c0, c1) in self.b.alloc_slices:
            U[:, u0:u1] = self.A[:, c0:c1]
        if dist is not None:
            for (u0, u1), (c0, c1) in self.b.dist_slices:
                U[:, u0:u1] = dist[..., c0:c1]

    # -- the loop ----------------------------------------------------------------------------------
    def go(self) -> None:
        self._start()
        b, n, h, t0, N = self.b, self.n, self.h, self.t0, self.N
        ok = np.zeros(self.chk.shape, dtype=bool, order="F")
        okr = np.zeros(N, dtype=bool)
        absb = np.zeros(self.chk.shape, order="F")
        bounds = np.asfortranarray(np.tile(b.bounds, (N, 1)))
        skip, chk = self.skip, self.chk
        x_gather = self.x is None
        x = self.x if self.x is not None else np.zeros((N, 3), order="F")
        e, T, prev = self.e, self.T, self.prev
        R = np.zeros((N, 3), order="F")
        # the law groups, each on its slice of the arrays (LockstepLoop.run puts a group's members together)
        out = self.out
        d: Any = out[:, b.delivered_cols[0]:b.delivered_cols[0] + 3] if b.delivered_cols else None
        a: Any = out[:, b.allocated_cols[0]:b.allocated_cols[0] + 3] if b.allocated_cols else None
        for cols in (b.delivered_cols, b.allocated_cols):
            if cols is not None and cols != list(range(cols[0], cols[0] + 3)):
                raise NotLockstep("the delivered or allocated force is not three adjacent outputs")
        laws = []
        for idx, g in self.groups:
            lo, hi = int(idx[0]), int(idx[-1]) + 1
            assert hi - lo == len(idx), "a law group's members are side by side"
            sl = slice(lo, hi)
            g.bind(e[sl], x[sl], T[sl], d[sl] if g.delivered else None, a[sl] if g.anti_windup else None, prev[sl])
            laws.append((g.step, g.preview))
        # the reference rows of every step: v_d(k) and v_d(k+1)
        ref = np.ascontiguousarray(self.ref_table[self.ref_rows])
        rk_rows, rn_rows = ref[:, 0:3], ref[:, 3:6]
        src_bad = self._source_bad()
        lock = self.lock
        lock_call, lock_args = lock._call, (lock.members, lock.n, lock._alive_p)
        lock_rest = (lock._calls_p, lock._status_p, lock._u, lock._y, lock._ld)
        alloc = b.alloc
        sums = self._sums
        dist = self._dist if b.u_from_dist else None
        # the plant inputs from the controller and the allocation: pairs of views, copied each step
        feeds = [(self.U[:, u0:u1], T[:, c0:c1]) for (u0, u1), (c0, c1) in b.tau_slices]
        feeds += [(self.U[:, u0:u1], self.A[:, c0:c1]) for (u0, u1), (c0, c1) in b.alloc_slices]
        kept = self.kept
        for k in range(n):
            # 1. the raw row k as the master records it: checked before the step (docs/lockstep.md)
            _abs(chk, absb)
            _le(absb, bounds, ok)
            ok.all(1, None, okr)
            _or(okr, skip, okr)
            if not okr.all() or k in src_bad:
                self._hits(k, okr, src_bad.get(k, ()))
            if self.pending:
                self._due(k)
            if not self.active:
                return                      # every member has ended
            if kept is not None:
                kept[k] = chk[self.keep]
            # 2. the controllers: tau(k) from v(k) and the reference at k
            if x_gather:
                np.take(self.Y, b.uvr, axis=1, out=x)
            rk = rk_rows[k]
            R[...] = rk                     # tiled: a broadcasting subtraction costs twice the copy
            _sub(R, x, e)
            prev[...] = T
            for law, preview in laws:
                law(rn_rows[k] if preview else rk)
            sums(k)
            # 3. the allocation, the plant's inputs, the FMUs from t_k to t_k+1
            if alloc is not None:
                alloc.step_arrays(T, self.A, self.demand_k)
                _max(self.demand, self.demand_k, out=self.demand)
                _add(self.sat, self.out[:, b.sat_col], self.sat)
            for dst, src in feeds:
                dst[...] = src
            if dist is not None:
                self._dist_inputs(dist(k))
            if lock_call(*lock_args, t0 + k * h, *lock_rest):
                self._failed(k)
        # the last row: states at t_N, feedthrough outputs held
        if self.pending:
            self._due(n)
        _abs(chk, absb)
        _le(absb, bounds, ok)
        ok.all(1, None, okr)
        _or(okr, skip, okr)
        if not okr.all() or n in src_bad:
            self._hits(n, okr, src_bad.get(n, ()))
        if self.pending:
            self._due(n + 1)
        if self.kept is not None:
            self.kept[n] = chk[self.keep]

    def _sums(self, k: int) -> None:
        """Add sample k to the running sums (in sample order, as MetricSums defines them)."""
        e, tau, t = self.e, self.T, self.tmp
        _mul(e, e, t)
        _add(self.e2, t, self.e2)
        _mul(tau, tau, t)
        _add(self.t2, t, self.t2)
        if k:
            _sub(tau, self.prev, t)
            _abs(t, t)
            _add(self.var, t, self.var)
        _abs(tau, t)
        _max(self.peak, t, out=self.peak)

    def _source_bad(self) -> dict[int, list[int]]:
        """Raw rows whose reference or disturbance samples are not finite: row -> members."""
        # finiteness per table row once, then gathered per raw row (a Python loop over the rows
        # with a numpy call each costs ~0.1 s per batch of 4000 steps)
        bad: dict[int, list[int]] = {}
        ref_bad = ~np.isfinite(self.ref_table).all(axis=1)
        for k in np.flatnonzero(ref_bad[self.ref_rows]):
            bad.setdefault(int(k), []).extend(range(self.N))
        if self.dist_rows is not None:
            rows = np.asarray(self.dist_rows)
            if self.dist_shared is not None:
                for k in np.flatnonzero(~np.isfinite(self.dist_shared).all(axis=1)[rows]):
                    bad.setdefault(int(k), []).extend(range(self.N))
            else:
                member_bad = ~np.isfinite(self.dist_member).all(axis=2)      # (N, table rows)
                for k in np.flatnonzero(member_bad[:, rows].any(axis=0)):
                    js = np.flatnonzero(member_bad[:, rows[k]])
                    bad.setdefault(int(k), []).extend(int(j) for j in js)
        return bad

    # -- the members' ends ---------------------------------------------------------------------------
    def _hits(self, k: int, okr: np.ndarray, from_sources: Sequence[int]) -> None:
        """Members whose raw row k has an offending value: their divergence, reported at the end of
        the block the master checks row k in."""
        js = set(int(j) for j in np.nonzero(~okr)[0]) | {j for j in from_sources if not self.skip[j]}
        b = self.b
        for j in sorted(js):
            hits = []
            for c, (_slave, _signal, where, i, ft) in enumerate(b.columns):
                if where == "out":
                    value = float(self.chk[j, i])
                    bad = not abs(value) <= b.bounds[i]
                elif where == "ref":
                    value = float(self.ref_table[self.ref_rows[k], i])
                    bad = not math.isfinite(value)
                else:
                    value = float(self._dist(k)[j, i] if self.dist_member is not None else self._dist(k)[i])
                    bad = not math.isfinite(value)
                if bad:
                    hits.append((max(0, k - (1 if ft else 0)), c, value))
            if not hits:
                continue
            sample, c, value = min(hits, key=lambda hit: (hit[0], hit[1]))
            slave, signal, where, i, _ft = b.columns[c]
            reason = "non-finite"
            if math.isfinite(value):
                reason = f"|{signal}| > {b.limits[i]:g}"
            err = DivergenceError(slave, signal, self.t0 + sample * self.h, value, reason, step_index=sample)
            self.pending[j] = (check_block_end(k, self.n, b.n_record, CHECK_EVERY), err)
            self.skip[j] = True

    def _due(self, k: int) -> None:
        """Pending divergences whose block ends at row k: the member stops (it ran to the block's end)."""
        for j, (end, err) in list(self.pending.items()):
            if end <= k:
                del self.pending[j]
                self._end(j)
                self._diverged(j, err)

    def _diverged(self, j: int, err: DivergenceError) -> None:
        if self.members[j].keep_series:
            self.rerun.add(j)       # its series ends at the divergence: the run alone records it
        else:
            self.diverged[j] = err

    def _end(self, j: int) -> None:
        """Member j is not stepped any more; its row is zeroed so that the arrays stay finite."""
        if not self.ended[j]:
            self.active -= 1
        self.ended[j] = True
        self.alive[j] = 0
        self.skip[j] = True
        self.out[j] = 0.0

    def _failed(self, k: int) -> None:
        """Members whose FMU call failed at step k (cosim_lockstep cleared their ``alive``)."""
        t = self.t0 + k * self.h
        for jj in np.nonzero((self.alive == 0) & ~self.ended)[0]:
            j = int(jj)
            try:
                self.lock.raise_failure(j, t, self.h)
            except SimulationTerminated:
                self.pending.pop(j, None)
                self.rerun.add(j)           # an early end: the run alone returns its record so far
            except FMUError as err:
                if j in self.pending:       # the master reports the divergence it has recorded
                    self._diverged(j, self.pending.pop(j)[1])
                elif err.fatal:
                    self._fatal(j, err)
                elif self.insts[j].last_log is None or self.members[j].keep_series:
                    # the FMU said nothing this run: alone, its message would end with an older one
                    self.rerun.add(j)
                else:                       # ClosedLoop.failed_result, for this member's instance
                    self.failed[j] = err
            except Exception:               # noqa: BLE001 - anything else: the run alone says it
                self.pending.pop(j, None)
                self.rerun.add(j)
            self.insts[j].terminate()       # a fresh instance for the next batch
            self._end(j)
        self.b._lock = None                 # terminated instances get new native steps

    def _fatal(self, j: int, err: FMUError) -> None:
        """Fatal: no FMU instance of this FMU may be called again in this process (FMI). Member j
        gets the one-at-a-time path's result; the others run alone (in a worker process)."""
        b = self.b
        tpl = b.template
        mb = self.members[j]
        self.fatal_result = getattr(self, "fatal_result", {})
        self.fatal_result[j] = tpl.failed_result(err, tpl.result_meta(mb.controller, mb.labels))
        b.broken = f"{err} (a Fatal status: the FMU is not called again in this process)"
        for i in range(self.N):
            if i != j and self.alive[i]:
                self.rerun.add(i)
                self.pending.pop(i, None)
                self._end(i)

    # -- results -----------------------------------------------------------------------------------
    def result(self, j: int) -> RunResult:
        mb = self.members[j]
        tpl = self.b.template
        fatal = getattr(self, "fatal_result", {})
        if j in fatal:
            return fatal[j]
        meta = tpl.result_meta(mb.controller, mb.labels)
        if j in self.failed:
            err = self.failed[j]
            return RunResult(series=pd.DataFrame(), metrics=None, failed=True, message=str(err),
                             diverged_at=err.time, **meta)
        if j in self.diverged:
            div = self.diverged[j]
            return RunResult(series=pd.DataFrame(), metrics=None, diverged=True, diverged_at=div.time,
                             message=str(div), **meta)
        alloc = self.b.alloc
        sums = MetricSums(self.n, self.e2[j].copy(), self.t2[j].copy(), self.var[j].copy(), self.peak[j].copy(),
                          None if alloc is None else int(self.sat[j]),
                          math.nan if self.demand is None else float(self.demand[j]))
        series = self._series(j) if mb.keep_series else pd.DataFrame()
        return RunResult(series=series, metrics=metrics_from_sums(sums, self.h), **meta)

    def _series(self, j: int) -> pd.DataFrame:
        """Member j's series, from its raw rows as the master's record would hold them."""
        b = self.b
        pos = int(np.nonzero(self.keep == j)[0][0])
        raw = np.empty((self.n + 1, b.n_record))
        ft = []
        for c, (_slave, _signal, where, i, is_ft) in enumerate(b.columns):
            if where == "out":
                raw[:, c] = self.kept[:, pos, i]
            elif where == "ref":
                raw[:, c] = self.ref_table[self.ref_rows, i]
            else:
                table = self.dist_shared if self.dist_shared is not None else self.dist_member[j]
                raw[:, c] = table[self.dist_rows, i]
            if is_ft:
                ft.append(c)
        if ft:
            raw[:-1, ft] = raw[1:, ft]          # feedthrough outputs of sample k are in raw row k + 1
        names = [f"{s}.{p}" for s, p, *_ in b.columns]
        d = pd.DataFrame(raw, index=pd.Index(self.t0 + np.arange(self.n + 1) * self.h, name="time"), columns=names)
        return loop_series(d, b.plant_name, b.template.controller.name, b.alloc)


# -- the Python API ---------------------------------------------------------------------------------
def run_batch(scenario: Any, plant: str | Path = "nonlinear", controllers: Sequence[Any] = ("ga-dsta",), *,
              plant_parameters: Sequence[Mapping[str, float]] | None = None,
              keep_series: bool | Sequence[int] = False, reference: str | None = None,
              nominal: str | None = None, tde_order: int | None = None, design: Any = None,
              fmi_version: int = 2, mapping: str | Path | None = None) -> list[RunResult]:
    """Run one closed loop per controller (and plant sample) together, in lockstep when possible.

    >>> from cosim import run_batch
    >>> results = run_batch("paper_s1", "nonlinear", ["dsta", "dsmr", "tuned.toml"], nominal="full")
    >>> [r.metrics.cost_J for r in results]

    Parameters
    ----------
    scenario, plant, reference, nominal, tde_order, design, fmi_version, mapping
        As :func:`cosim.loop.closed_loop.build_loop`; the controller options apply to every member.
    controllers : sequence
        One member per entry: a preset name, a gains file or a gains object.
    plant_parameters : sequence of mappings, optional
        Per member, FMU start values on top of the scenario's initial state (e.g. Table 2
        parameters of a Monte Carlo sample); one mapping per controller.
    keep_series : bool or member indices
        Whose time series to keep (``RunResult.series``); the others have an empty frame.

    Returns
    -------
    list of RunResult
        In member order, each equal to :func:`cosim.loop.closed_loop.run_closed_loop`'s for it. A
        loop that cannot run in lockstep (:func:`lockstep_reason`) runs one member at a time, and
        the debug log of ``cosim.loop.lockstep`` says why.
    """
    from cosim.core.errors import ConfigError
    from cosim.loop.closed_loop import build_loop, make_labelled_controller, plant_label
    specs = list(controllers)
    if not specs:
        raise ConfigError("no controller given")
    params = list(plant_parameters) if plant_parameters is not None else [{}] * len(specs)
    if len(params) != len(specs):
        raise ConfigError(f"{len(params)} plant parameter sets for {len(specs)} controllers")
    keep = set(range(len(specs))) if keep_series is True else set() if keep_series is False else set(keep_series)
    if isinstance(design, (str, Path)):
        from cosim.vessel.nominal import load_design
        design = load_design(design)
    options = dict(nominal=nominal, tde_order=tde_order, reference=reference, design=design)
    loop = build_loop(scenario, plant, specs[0], fmi_version=fmi_version, mapping=mapping, **options)
    base = dict(getattr(loop.plant, "parameters", {}) or {})
    label = plant_label(plant)
    ctrls = [make_labelled_controller(s, loop.scenario.step, **options) for s in specs]

    def alone(i: int) -> RunResult:
        loop.set_controller(ctrls[i])
        loop.plant.set_parameters({**base, **params[i]}) if hasattr(loop.plant, "set_parameters") else None
        r = loop.run(plant=label)
        if i not in keep:
            r.series = pd.DataFrame()
        return r

    try:
        try:
            batch = LockstepLoop(loop)
            members = [Member(c, {**base, **p}, labels={"plant": label}, keep_series=i in keep)
                       for i, (c, p) in enumerate(zip(ctrls, params))]
            results = batch.run(members, alone)
            batch.close()
            return results
        except NotLockstep as e:
            log.debug("%d runs of %s one at a time, not in lockstep: %s", len(specs), label, e)
            return [alone(i) for i in range(len(specs))]
    finally:
        loop.close()
