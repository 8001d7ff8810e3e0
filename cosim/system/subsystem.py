"""A system file as one slave of another master: :class:`SystemSlave`, and its variables as one
model description (:func:`system_model_description`).

A vessel assembled from vendor FMUs (a hull, thrusters, sensors in an SSD) is a plant: the
closed loop's master steps it as one slave, and a plant mapping names its variables
``Component.variable`` (``docs/plant_mapping.md``). Why one slave and not its components as
slaves of the closed loop: the mapping's conversions (thrust allocation, units, frames) sit
between the controller and the components' inputs and outputs, exactly as they sit around a
single FMU (:class:`cosim.vessel.mapping.MappedPlant` wraps either), and the system keeps its
own base step, algorithm, multi-rate latches and linear maps (:class:`SystemMaster`). The cost
per step is one call into the system's own master: its compiled loop
(:mod:`cosim.core.steploop`) steps all its FMUs in C when it can, and the system's inputs and
outputs are element copies between the two buses.

Ports: every input of a component that no connection of the system drives (``Hull.InputWindSpeed``,
``ThrusterPort.InputForce``) and every output of every component (``Hull.OutputHullPosition[5]``),
of the types that travel in a double. ``step(t, dt)`` advances the system by ``dt``, a whole
number of its base steps, from ``t``. An output depends on a system input directly when a chain
of declared (or assumed) feedthrough joins them inside the system, under the system's algorithm.
"""
from __future__ import annotations

import copy
import math
from collections.abc import Collection, Mapping
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np

from cosim.core.errors import ConfigError, CosimError
from cosim.core.master import Stepper
from cosim.core.slave import Port, Slave, VariableSlave
from cosim.system.builder import SystemMaster, load_system
from cosim.system.description import SystemDescription

__all__ = ["SystemSlave", "open_system_slave", "system_model_description", "describe_system"]


class SystemSlave(VariableSlave):
    """A :class:`SystemMaster` stepped as one slave (see the module doc).

    Parameters
    ----------
    master : SystemMaster
        The system, built and connected (:func:`cosim.system.load_system`); this slave owns it
        from now on (:meth:`terminate` terminates it).
    name : str
    """

    can_evaluate = False

    def __init__(self, master: SystemMaster, name: str = "plant") -> None:
        self.name = name
        self.system = master
        self.description = master.description
        driven = {c.dst for c in master.connections}
        plan = master._compile()
        self._h = master.step_size
        ins: list[Port] = []
        outs: list[Port] = []
        self._in_slots: list[int] = []          # the bus slot of each input
        out_slots: list[int] = []
        self.unsupported: list[tuple[str, str]] = []
        for comp, sl in master.slaves.items():
            for j, p in enumerate(sl.inputs):
                q = f"{comp}.{p.name}"
                if q in driven:
                    continue
                if p.on_object_bus:
                    self.unsupported.append((q, f"{p.type} input: only ports that travel in a double reach a system's outside"))
                    continue
                ins.append(Port(q, p.unit, p.start, p.description, p.type))
                self._in_slots.append(plan.in_off[comp] + j)
            for j, p in enumerate(sl.outputs):
                q = f"{comp}.{p.name}"
                if p.on_object_bus:
                    self.unsupported.append((q, f"{p.type} output: only ports that travel in a double reach a system's outside"))
                    continue
                outs.append(Port(q, p.unit, p.start, p.description, p.type))
                out_slots.append(plan.out_off[comp] + j)
        self.inputs, self.outputs = tuple(ins), tuple(outs)
        self._in_idx = np.asarray(self._in_slots, dtype=np.intp)
        self._out_slots = np.asarray(out_slots, dtype=np.intp)
        # the usual case, every output slot in bus order: one slice copy instead of a gather
        n = len(out_slots)
        self._out_slice = slice(0, n) if out_slots == list(range(n)) else None
        self.feedthrough, self.assumed_feedthrough = _reach(master, {p.name for p in ins})
        self._stepper: Stepper | None = None
        self._t0 = 0.0
        self._dt, self._m = -1.0, 0          # the last dt and its number of base steps

    # -- the bus ----------------------------------------------------------------------------------
    def bind(self, u, y) -> None:
        super().bind(u, y)
        self._y = np.ctypeslib.as_array(y) if len(y) else np.zeros(0)
        self._u = np.ctypeslib.as_array(u) if len(u) else np.zeros(0)

    def _write_inputs(self) -> None:
        bus, u = self.system._compile().bus, self.u
        for i, slot in enumerate(self._in_slots):
            bus[slot] = u[i]

    def _read_outputs(self) -> None:
        y, b = self._y, self._bus_np
        if self._out_slice is not None:
            np.copyto(y, b[self._out_slice])
        else:
            np.take(b, self._out_slots, out=y)

    # -- life cycle -------------------------------------------------------------------------------
    def start(self, start_time: float) -> None:
        self._t0 = float(start_time)
        self._stepper = self.system.stepper(start_time, before_start=self._write_inputs)
        self._bus = self._stepper.bus
        self._bus_np = np.ctypeslib.as_array(self._bus)
        self._read_outputs()

    def step(self, t: float, dt: float) -> None:
        """The inputs into the system's bus, ``dt / h`` steps of the system from ``t``, the outputs back."""
        np.put(self._bus_np, self._in_idx, self._u)     # the inputs into the system's bus
        if dt != self._dt:
            self._m = _steps_per(dt, self._h, self.name)
            self._dt = dt
        k0 = round((t - self._t0) / self._h)
        self._stepper.advance(k0, k0 + self._m)     # type: ignore[union-attr]
        self._read_outputs()

    def reset(self) -> None:
        """Nothing to do: the next :meth:`start` resets the components (their master's second run)."""

    def terminate(self) -> None:
        self.system.terminate()

    @property
    def isolated(self) -> bool:
        """Some component runs in a worker process."""
        return any(getattr(s, "isolated", False) for s in self.system.slaves.values())

    # -- variables --------------------------------------------------------------------------------
    def _split(self, name: str) -> tuple[Slave, str]:
        comp, dot, var = name.partition(".")
        if not dot or comp not in self.system.slaves:
            raise ConfigError(f"{name!r} is not a variable of the system (write Component.variable; components: "
                              f"{', '.join(self.system.slaves)})")
        return self.system.slaves[comp], var

    def model_description(self) -> SimpleNamespace:
        """:func:`system_model_description` of this system (the inputs its connections drive are local)."""
        if self.description is None:
            raise ConfigError(f"system slave {self.name!r}: its system was not read from a file, so it has no "
                              "variables to describe")
        return system_model_description(self.description, {c.dst for c in self.system.connections})

    def variable_names(self) -> list[str]:
        return [f"{c}.{v}" for c, s in self.system.slaves.items()
                for v in (s.variable_names() if hasattr(s, "variable_names") else [])]

    def set_parameters(self, values: Mapping[str, Any]) -> None:
        """Start values by ``Component.variable`` (each component's own units)."""
        per: dict[str, dict[str, Any]] = {}
        for k, v in values.items():
            s, var = self._split(k)
            per.setdefault(s.name, {})[var] = v
        for comp, vals in per.items():
            self.system.slaves[comp].set_parameters(vals)      # type: ignore[attr-defined]
        port = {p.name: i for i, p in enumerate(self.inputs)}
        if any(k in port for k in values):
            self.inputs = tuple(p if p.name not in values else Port(p.name, p.unit, values[p.name], p.description, p.type)
                                for p in self.inputs)
            if hasattr(self, "u"):
                for k, v in values.items():
                    if k in port:
                        self.u[port[k]] = float(v)

    @property
    def parameters(self) -> dict[str, Any]:
        return {f"{c}.{k}": v for c, s in self.system.slaves.items()
                for k, v in (getattr(s, "parameters", {}) or {}).items()}

    def get_value(self, name: str) -> Any:
        s, var = self._split(name)
        return s.get_value(var)      # type: ignore[attr-defined]

    # -- state ------------------------------------------------------------------------------------
    def get_state(self) -> Any:
        """Every component's state and the system's bus (raises what a component raises when it
        cannot save its state)."""
        states = {n: s.get_state() for n, s in self.system.slaves.items()}
        return states, list(self._bus)

    def set_state(self, state: Any) -> None:
        states, bus = state
        for n, st in states.items():
            self.system.slaves[n].set_state(st)
        self._bus[:] = bus
        self._read_outputs()

    def free_state(self, state: Any) -> None:
        for n, st in state[0].items():
            sl = self.system.slaves[n]
            if hasattr(sl, "free_state"):
                sl.free_state(st)


def _steps_per(dt: float, h: float, name: str) -> int:
    """``dt / h`` as a whole number of base steps (CosimError otherwise)."""
    m = round(dt / h)
    if m < 1 or not math.isclose(m * h, dt, rel_tol=1e-9):
        raise CosimError(f"{name}: the system steps in whole multiples of its base step {h:g} s, not {dt:g} s")
    return m


def _reach(master: SystemMaster, inputs: set[str]) -> tuple[dict[str, tuple[str, ...]], frozenset[str]]:
    """Which system inputs each system output depends on directly, and the outputs whose
    dependence rests on assumed feedthrough only (see the module doc)."""
    ft = master.feedthrough
    conns: dict[str, list[str]] = {}
    for c in master.connections:
        conns.setdefault(c.src, []).append(c.dst)
    gs = master.method == "gauss-seidel"
    deps: dict[str, set[str]] = {}
    declared: dict[str, set[str]] = {}
    for comp, sl in master.slaves.items():
        for o, ins in ft[comp].items():
            if ins:
                deps[f"{comp}.{o}"] = {f"{comp}.{i}" for i in ins}
                if o not in sl.assumed_feedthrough:
                    declared[f"{comp}.{o}"] = set(deps[f"{comp}.{o}"])

    def closure(direct: dict[str, set[str]]) -> dict[str, set[str]]:
        # an output reaches an input of another component through a connection (Gauss-Seidel
        # passes it on within the step); follow outputs -> inputs -> outputs to the system's inputs
        memo: dict[str, set[str]] = {}

        def of(out: str, seen: frozenset[str]) -> set[str]:
            if out in memo:
                return memo[out]
            found: set[str] = set()
            for i in direct.get(out, ()):
                if i in inputs:
                    found.add(i)
                elif gs:
                    src = next((s for s, dsts in conns.items() if i in dsts), None)
                    if src is not None and src not in seen:
                        found |= of(src, seen | {src})
            memo[out] = found
            return found
        return {o: of(o, frozenset({o})) for o in direct}

    full, sure = closure(deps), closure(declared)
    feedthrough = {o: tuple(sorted(v)) for o, v in full.items() if v}
    assumed = frozenset(o for o in feedthrough if not sure.get(o))
    return feedthrough, assumed


def open_system_slave(path: str | Path, name: str = "plant", *, algorithm: str = "gauss-seidel",
                      out_of_process: str | bool = "auto", step: float | None = None) -> SystemSlave:
    """Load the system file ``path`` (:func:`cosim.system.load_system`) as one slave."""
    master = load_system(path, algorithm=algorithm, out_of_process=out_of_process, step=step)
    try:
        return SystemSlave(master, name)
    except BaseException:
        master.terminate()
        raise


def system_model_description(desc: SystemDescription, driven: Collection[str]) -> SimpleNamespace:
    """The variables of every component of ``desc`` as one modelDescription-like object, for
    checks that read an FMU's (a plant mapping's resolution, ``check-fmu``); ``driven`` are the
    inputs (``Component.variable``) that a connection of the system drives.

    Variables are the components' own (fmpy's), renamed ``Component.variable``; a driven input
    becomes ``local`` (it is not an input of the system). ``unitDefinitions`` merges the
    components'; two components that define one unit name differently are refused (a check by
    name could not tell them apart). Reads the modelDescriptions only, no binary.
    """
    from cosim.fmi.description import read_description
    from cosim.fmi.units import BASE
    driven = set(driven)
    variables: list[Any] = []
    units: dict[str, Any] = {}
    owner: dict[str, str] = {}
    versions: set[str] = set()
    for comp in desc.components.values():
        md = read_description(comp.source)
        versions.add(md.fmiVersion)
        for v in md.modelVariables:
            w = copy.copy(v)
            w.name = f"{comp.name}.{v.name}"
            if w.causality == "input" and w.name in driven:
                w.causality = "local"
                w.description = f"driven inside the system ({v.description or 'input'})"
            variables.append(w)
        for u in getattr(md, "unitDefinitions", None) or ():
            b = u.baseUnit
            key = None if b is None else (tuple(int(getattr(b, k, 0) or 0) for k in BASE),
                                          float(b.factor or 1.0), float(b.offset or 0.0))
            if u.name in units and units[u.name][1] != key:
                raise ConfigError(f"{desc.path}: components {owner[u.name]} and {comp.name} define the unit "
                                  f"{u.name!r} differently; a mapping names units, so it cannot tell them apart")
            if u.name not in units:
                units[u.name] = (u, key)
                owner[u.name] = comp.name
    fmi = "/".join(sorted(versions))
    return SimpleNamespace(modelVariables=variables, unitDefinitions=[u for u, _ in units.values()],
                           fmiVersion=fmi, modelName=desc.name, description=f"system of {len(desc.components)} FMUs",
                           outputs=[], coSimulation=None, modelExchange=None, typeDefinitions=[])


def describe_system(path: str | Path) -> tuple[SystemDescription, SimpleNamespace, list[str]]:
    """(description, :func:`system_model_description`, notes) of a system file, checked against
    its FMUs' modelDescriptions without loading a binary; the caller closes the description."""
    from cosim.system.builder import read_system
    from cosim.system.resolve import resolve
    desc = read_system(path)
    try:
        resolved = resolve(desc)
        driven = {f"{lk.dst[0]}.{lk.dst[1]}" for lk in resolved.links}
        return desc, system_model_description(desc, driven), list(resolved.notes)
    except BaseException:
        desc.close()
        raise

