"""Co-simulation FMUs (FMI 1.0, 2.0, 3.0) behind the slave protocol, on top of fmpy.

The life cycle (load, instantiate, start values, initialise, reset, terminate, logging) is
:class:`~cosim.fmi.instance.FMUInstance`'s. The per-step path does not use fmpy's list-building
getters and setters: value references are resolved once, and a step is, per type group of ports
(:mod:`cosim.fmi.variables`), one set call before and one get call after ``doStep``, each a cffi
call (:mod:`cosim.fmi.access`) whose status is checked inline. An FMU with only Float64 ports
makes exactly three calls per step, with the FMU reading and writing the master's bus directly;
it also describes those calls to the master's compiled loop (:meth:`FMUSlave.native_step`,
:mod:`cosim.core.steploop`), which then makes them itself.

Outputs with direct feedthrough that the FMU computes from the inputs just set are read after
the inputs are set and before ``doStep`` (their value at t_k); every other output after it
(:mod:`cosim.fmi.output_timing` says why and how the two are told apart).

An FMU asking to end the simulation (FMI 2.0: ``fmi2DoStep`` returns Discard and
``fmi2Terminated`` is true; FMI 3.0: ``terminateSimulation``) raises
:class:`~cosim.core.errors.SimulationTerminated` with the last time it reached: the master ends
the run there and returns the record so far.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from cosim.core.errors import ConnectionError_, FMUError, SimulationTerminated
from cosim.core.slave import Port, Slave, VariableSlave
from cosim.core.steploop import NativeStep, RaiseStop
from cosim.fmi.access import Access, reader, writer
from cosim.fmi.description import (
    check_platform,
    feedthrough_of,
    read_description,
    read_xml_root,
    undeclared_dependencies,
)
from cosim.fmi.instance import FMILogging, FMUInstance, fmi2_callbacks
from cosim.fmi.output_timing import OutputTiming, split_group
from cosim.fmi.variables import PortTable, port_table

__all__ = ["FMUSlave", "read_description", "check_platform", "read_xml_root", "feedthrough_of",
           "real_ports", "fmi2_callbacks", "port_feedthrough", "port_assumed_feedthrough"]


def real_ports(md, causality: str) -> tuple[list, tuple[Port, ...]]:
    """The Float64 ports of one causality and their variables (the real-valued part of a slave)."""
    table = port_table(md, causality)
    idx = [i for i, p in enumerate(table.ports) if p.type == "Float64"]
    return [table.vars[i].var for i in idx], tuple(table.ports[i] for i in idx)


def port_feedthrough(md, ins: PortTable, outs: PortTable, path: Path | None) -> dict[str, tuple[str, ...]]:
    """Port-level feedthrough from the variables' (an array's dependency covers its elements)."""
    in_vars = list(dict.fromkeys(pv.var.name for pv in ins.vars))
    out_vars = list(dict.fromkeys(pv.var.name for pv in outs.vars))
    by_name = {v.name: v for v in md.modelVariables}
    deps = feedthrough_of(md, [by_name[n] for n in out_vars], [by_name[n] for n in in_vars], path)
    ports_of: dict[str, list[str]] = {}
    for p, pv in zip(ins.ports, ins.vars):
        ports_of.setdefault(pv.var.name, []).append(p.name)
    ft: dict[str, tuple[str, ...]] = {}
    for p, pv in zip(outs.ports, outs.vars):
        ft[p.name] = tuple(n for v in deps.get(pv.var.name, ()) for n in ports_of.get(v, ()))
    return ft


def port_assumed_feedthrough(md, outs: PortTable, path: Path | None) -> frozenset[str]:
    """The output ports whose feedthrough :func:`port_feedthrough` assumed (the FMU declares none)."""
    out_vars = list(dict.fromkeys(pv.var.name for pv in outs.vars))
    by_name = {v.name: v for v in md.modelVariables}
    undeclared = undeclared_dependencies(md, [by_name[n] for n in out_vars], path)
    return frozenset(p.name for p, pv in zip(outs.ports, outs.vars) if pv.var.name in undeclared)


class FMUSlave(FMUInstance, OutputTiming, VariableSlave):
    """A co-simulation FMU (FMI 1.0, 2.0 or 3.0) as a slave.

    Parameters
    ----------
    path : path-like
        The ``.fmu`` file.
    name : str
        Slave name used in connections (``"plant.u"``).
    parameters : mapping name -> value, optional
        Start values applied before initialisation at every :meth:`start` (parameters, initial
        states, input start values), by variable name, of any type. An input's start value is
        its value until something connected to it says otherwise: the user's wins over the
        modelDescription's.
    logging : FMILogging, optional
        How the FMU's log messages are passed through (:mod:`cosim.fmi.instance`).
    sibling : FMUSlave, optional
        An instance of the same FMU (same ``path``) already made: this one shares its checked
        model description and, while the sibling is instantiated, the library and FMI function
        table loaded for it, so that many instances are cheap to make (a lockstep batch).
    unpacked : str, optional
        A folder into which the FMU is already extracted (someone else's: it is not removed);
        instances of one FMU can share one.

    Attributes
    ----------
    inputs, outputs : tuple of Port
        Every input and output of a supported type (:mod:`cosim.fmi.variables`), grouped by type.
    unsupported : list of (name, reason)
        Inputs and outputs that are not ports, and why.

    Raises
    ------
    FMUError
        Missing or corrupt file, no co-simulation interface, no binary for this platform, an
        unknown parameter name, or a status worse than Warning from any FMI call.
    """

    can_evaluate = True

    def __init__(self, path: str | Path, name: str = "plant", parameters: Mapping[str, Any] | None = None,
                 logging: FMILogging | None = None, sibling: FMUSlave | None = None,
                 unpacked: str | None = None):
        FMUInstance.__init__(self, path, name, "cs", None, logging, sibling, unpacked)
        md = self.model_description
        self._in: PortTable
        self._out: PortTable
        if sibling is not None:         # the same FMU: its port tables (immutable) as they are
            self._in, self._out = sibling._in, sibling._out
            self.feedthrough = sibling.feedthrough
        else:
            self._in = port_table(md, "input")
            self._out = port_table(md, "output")
            self.feedthrough = port_feedthrough(md, self._in, self._out, self.path)
        self.inputs = self._in.ports
        self.outputs = self._out.ports
        self.unsupported = self._in.unsupported + self._out.unsupported
        self.feedthrough = port_feedthrough(md, self._in, self._out, self.path)
        self.assumed_feedthrough = port_assumed_feedthrough(md, self._out, self.path)
        self._input_vars = {pv.var.name for pv in self._in.vars}
        self._access: Access | None = None
        self._writers: list[Callable] = []
        self._readers: list[Callable] = []          # every output group, in port order
        self._early = frozenset()   # output variables read before doStep
        self._pre_readers: list[Callable] = []
        self._post_readers: list[Callable] = []
        self._native: tuple[NativeStep, Callable] | None = None
        self.set_parameters(parameters or {})

    # -- configuration ---------------------------------------------------------------------------
    def set_parameters(self, values: Mapping[str, Any]) -> None:
        """Set start values by name for the next :meth:`start` (checked against the FMU now).

        An input's value becomes its port's start value (and its bus value, when bound)."""
        FMUInstance.set_parameters(self, values)
        if not hasattr(self, "_in"):
            return
        self.inputs = self._with_starts(self._in, self.inputs, values)
        if hasattr(self, "u"):
            self.write_input_starts()

    def _with_starts(self, table: PortTable, current: tuple[Port, ...], values: Mapping[str, Any]) -> tuple[Port, ...]:
        from cosim.fmi.variables import convert_value, element_values
        ports = list(current)
        for i, pv in enumerate(table.vars):
            if pv.var.name in values:
                v = element_values(values[pv.var.name], pv.count)[pv.element]
                ports[i] = dataclasses.replace(ports[i], start=convert_value(v, pv.type))
        return tuple(ports)

    def write_input_starts(self) -> None:
        """Write the inputs' start values into the bound input buffers."""
        for i, p in enumerate(self.inputs):
            if p.on_object_bus:
                if self.su is not None:
                    self.su[i] = p.start
            else:
                self.u[i] = p.start

    def _bus_names(self) -> set[str]:
        return self._input_vars

    # -- the per-step path ------------------------------------------------------------------------
    def _groups(self, a: Access) -> tuple[list[Callable], list[Callable]]:
        """Writers of the input groups and readers of the output groups (Float64 first); the
        readers also go to ``_pre_readers`` / ``_post_readers`` by when a step makes them."""
        writers = [writer(a, t, [v.valueReference for v in vs], n, self.u, self.su, first)
                   for t, first, n, vs, _d in self._in.groups]
        readers: list[Callable] = []
        self._pre_readers, self._post_readers = [], []
        for t, first, n, vs, _d in self._out.groups:
            for f0, n0, vs0, before in split_group(self._out, first, n, vs, self._early):
                r = reader(a, t, [v.valueReference for v in vs0], n0, self.y, self.sy, f0)
                readers.append(r)
                (self._pre_readers if before else self._post_readers).append(r)
        return writers, readers

    def _build_step(self) -> None:
        # The hot path: a closure over locals (no attribute look-ups per step), one cffi call per
        # type group and one doStep. The all-Float64 case (every plant FMU) has closures of its
        # own with the three cffi calls inline, the FMU reading and writing the bus: a Python
        # call per group function would add ~0.1 us each per step.
        a = self._access
        assert a is not None
        writers, readers = self._groups(a)
        self._writers, self._readers = writers, readers
        self._native = None
        do, n_do = a.do_step()
        c = a.c
        fail = a.fail
        pre, post = self._pre_readers, self._post_readers
        inline = all(g[0] == "Float64" for g in self._in.groups + self._out.groups) and len(pre) <= 1 \
            and len(post) <= 1
        if inline:
            self.step = self._inline_step(a, do, n_do)     # type: ignore[method-assign, assignment]
            return
        terminated = self._terminated
        if self.fmi == 3:
            ev, term, early, last = self._fmi3_flags(a)

            def step(t: float, dt: float) -> None:
                for f in writers:
                    f(t)
                for f in pre:
                    f(t)
                s = do(c, t, dt, True, ev, term, early, last)
                if s > 1:
                    fail(n_do, s, t)
                for f in post:
                    f(t)
                if term[0]:
                    terminated(t, dt, last[0])
        else:
            discard = self._discarded

            def step(t: float, dt: float) -> None:
                for f in writers:
                    f(t)
                for f in pre:
                    f(t)
                s = do(c, t, dt, 1)
                if s > 1:
                    discard(n_do, s, t) if s == 2 else fail(n_do, s, t)
                for f in post:
                    f(t)
        self.step = step          # type: ignore[method-assign]  # the master binds it once

    @staticmethod
    def _fmi3_flags(a: Access) -> tuple[Any, Any, Any, Any]:
        flags = a.ffi.new("bool[3]")
        last = a.ffi.new("double *")
        a._keep += [flags, last]
        return flags, flags + 1, flags + 2, last

    def _inline_step(self, a: Access, do: Any, n_do: str) -> Callable[[float, float], None]:
        """The step of an FMU whose ports are all Float64: set inputs, [get the outputs read
        before the step,] doStep, get the others (each at most one contiguous run of ports).

        It also describes itself for the master's compiled loop (:meth:`native_step`): the same
        three calls through the same pointers, and ``raise_stop`` raising what this closure
        raises when one of them fails."""
        c, fail = a.c, a.fail
        set_, n_set = a.function("Set", "Float64")
        get, n_get = a.function("Get", "Float64")
        in_vars = self._in.groups[0][3] if self._in.groups else []
        ni = len(self.inputs)
        # before/after doStep: first port, number of ports, variables
        runs: dict[bool, tuple[int, int, list[Any]]] = {True: (0, 0, []), False: (0, 0, [])}
        if self._out.groups:
            _t, first, n, vs, _d = self._out.groups[0]
            for f0, n0, vs0, before in split_group(self._out, first, n, vs, self._early):
                runs[before] = (f0, n0, vs0)
        p0, npre, pre_vars = runs[True]
        o0, no, out_vars = runs[False]
        in_vr = a.vrs([v.valueReference for v in in_vars])
        out_vr = a.vrs([v.valueReference for v in out_vars])
        pre_vr = a.vrs([v.valueReference for v in pre_vars])
        u = a.pointer(self.u, 0) if ni else a.ffi.NULL
        y = a.pointer(self.y, o0) if no else a.ffi.NULL
        py = a.pointer(self.y, p0) if npre else a.ffi.NULL
        niv, nov, npv = len(in_vars), len(out_vars), len(pre_vars)   # value references (arrays: fewer)
        names = (n_set, n_do, n_get)

        def addr(p: Any) -> int:
            return int(a.ffi.cast("uintptr_t", p))

        def native(nvr_in: int, nvr_out: int, flags: Any, last: Any, raise_stop: RaiseStop) -> NativeStep:
            return NativeStep(fmi=self.fmi, set=addr(set_), dostep=addr(do), get=addr(get), component=addr(c),
                              in_vr=addr(in_vr), n_in_vr=nvr_in, n_in=ni, u=addr(u),
                              out_vr=addr(out_vr), n_out_vr=nvr_out, n_out=no, y=addr(y),
                              pre_vr=addr(pre_vr), n_pre_vr=npv, n_pre=npre, pre_y=addr(py),
                              flags=addr(flags) if flags is not None else 0,
                              last=addr(last) if last is not None else 0, raise_stop=raise_stop,
                              keep=(a, in_vr, out_vr, pre_vr, flags, last))
        if self.fmi == 3:
            ev, term, early, last = self._fmi3_flags(a)
            terminated = self._terminated

            def step3(t: float, dt: float) -> None:
                if ni:
                    s = set_(c, in_vr, niv, u, ni)
                    if s > 1:
                        fail(n_set, s, t)
                if npre:
                    s = get(c, pre_vr, npv, py, npre)
                    if s > 1:
                        fail(n_get, s, t)
                s = do(c, t, dt, True, ev, term, early, last)
                if s > 1:
                    fail(n_do, s, t)
                if no:
                    s = get(c, out_vr, nov, y, no)
                    if s > 1:
                        fail(n_get, s, t)
                if term[0]:
                    terminated(t, dt, last[0])

            def raise_stop3(call: int, s: int, t: float, dt: float) -> None:
                if call == 3:
                    terminated(t, dt, last[0])
                fail(names[call], s, t)
            self._native = native(niv, nov, ev, last, raise_stop3), step3
            return step3
        discard = self._discarded

        def step12(t: float, dt: float) -> None:
            if ni:
                s = set_(c, in_vr, ni, u)
                if s > 1:
                    fail(n_set, s, t)
            if npre:
                s = get(c, pre_vr, npre, py)
                if s > 1:
                    fail(n_get, s, t)
            s = do(c, t, dt, 1)
            if s > 1:
                discard(n_do, s, t) if s == 2 else fail(n_do, s, t)
            if no:
                s = get(c, out_vr, no, y)
                if s > 1:
                    fail(n_get, s, t)

        def raise_stop12(call: int, s: int, t: float, dt: float) -> None:
            if call == 1 and s == 2:
                discard(n_do, s, t)
            fail(names[call], s, t)
        self._native = native(ni, no, None, None, raise_stop12), step12
        return step12

    def native_step(self) -> NativeStep | None:
        """The compiled loop's description of the all-Float64 step, while it is the step."""
        native = self._native
        if native is None or self.__dict__.get("step") is not native[1]:
            return None
        return native[0]

    def _terminated(self, t: float, dt: float, last: float) -> None:
        """FMI 3.0 terminateSimulation: the run ends at lastSuccessfulTime (when the FMU filled
        it in with a time inside the step; else at the step's end)."""
        end = last if t < last <= t + dt * (1.0 + 1e-12) else t + dt
        raise SimulationTerminated(self.name, end, "terminateSimulation"
                                   + (f": {self.last_log}" if self.last_log else ""), path=str(self.path))

    def _discarded(self, function: str, status: int, t: float) -> None:
        """A Discard from doStep: FMI 2.0's request to terminate, or a refusal (an FMUError).

        A request is a Discard with ``fmi2Terminated`` true. PythonFMU and cppfmu report every
        Discard that way, also a step they refuse (a controller exported with a bad parameter
        logs why and discards each step); a Discard whose doStep logged an Error is therefore a
        refusal, reported with its message, not the FMU ending the run."""
        if self.fmi == 2:
            from fmpy.fmi2 import fmi2LastSuccessfulTime, fmi2Terminated
            try:
                ended = self._fmu.getBooleanStatus(fmi2Terminated) and not self.last_log_is_error
                last = self._fmu.getRealStatus(fmi2LastSuccessfulTime) if ended else t
            except Exception:   # noqa: BLE001 - an FMU without the status functions: a failure
                ended = False
            if ended:
                for f in self._post_readers:   # the outputs at the time it reached
                    f(t)
                raise SimulationTerminated(self.name, float(last), f"{function} returned Discard with fmi2Terminated"
                                           + (f": {self.last_log}" if self.last_log else ""), path=str(self.path))
        self.fail(function, status, t)

    def bind(self, u, y) -> None:
        Slave.bind(self, u, y)
        if self._fmu is not None:
            self._attach()

    def step(self, t: float, dt: float) -> None:  # replaced per instance by _build_step
        raise FMUError(f"{self.path}: step before start (the master starts every slave)", path=str(self.path))

    def evaluate(self, t: float) -> None:
        """Set the inputs and read the outputs at the current communication point (no doStep)."""
        for f in self._writers:
            f(t)
        for f in self._readers:
            f(t)

    # -- life cycle -------------------------------------------------------------------------------
    def _attach(self) -> None:
        """The cffi view of the instance and the step closure (after instantiation or rebinding)."""
        if self._access is not None:
            self._access.close()
        self._access = Access(self.fmi, self.library_path, self.component, self.model_identifier, self.fail)
        self._build_step()

    def start(self, start_time: float) -> None:
        """Instantiate (once), apply start values, initialise at ``start_time``, read outputs."""
        fresh = self._fmu is None
        if fresh:
            self.instantiate()
        elif self._initialised:
            self.reset()
        if (fresh or self._access is None) and hasattr(self, "u"):
            self._attach()
        self.initialize(start_time, self._set_inputs)
        for f in self._readers:
            f(start_time)
        self._time_outputs(start_time)

    def _probe_write(self, t: float) -> None:
        for f in self._writers:
            f(t)

    def _probe_read(self, t: float) -> None:
        for f in self._readers:
            f(t)

    def _rebuild_readers(self) -> None:
        if self._access is not None:
            self._build_step()

    def finish(self, t: float) -> None:
        """The outputs read before each step, read once more after the last one (inputs held)."""
        for f in self._pre_readers:
            f(t)

    def _set_inputs(self) -> None:
        for f in self._writers:
            f(None)

    def reset(self) -> None:
        FMUInstance.reset(self)

    def terminate(self) -> None:
        self.step = FMUSlave.step.__get__(self)   # type: ignore[method-assign]  # drop the closure
        self._writers, self._readers, self._pre_readers, self._post_readers = [], [], [], []
        self._native = None
        if self._access is not None:
            self._access.close()
            self._access = None
        FMUInstance.terminate(self)

    # -- FMU state ---------------------------------------------------------------------------------
    def get_state(self):
        """An FMU state handle (fmi2GetFMUstate / fmi3GetFMUState); free it with :meth:`free_state`."""
        return self.get_fmu_state()

    def set_state(self, state) -> None:
        self.set_fmu_state(state)
        for f in self._readers:
            f(None)

    def free_state(self, state) -> None:
        self.free_fmu_state(state)

    def get_value(self, name: str) -> Any:
        """Current value of a variable by name (slow path, for tests and inquiries)."""
        if name not in self._vars:
            raise ConnectionError_(f"{self.path}: no variable named {name!r}")
        return FMUInstance.get_value(self, name)

    __del__ = FMUInstance.__del__

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.terminate()


_unused = read_description, read_xml_root, check_platform   # re-exported for existing importers
