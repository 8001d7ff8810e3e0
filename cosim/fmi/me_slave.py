"""Model-exchange FMUs as co-simulation slaves: the FMU's ODE and events handled inside ``step``.

A model-exchange FMU (:class:`~cosim.fmi.me_model.FMUModel`) gives the right-hand side
x_dot = f(t, x, u) and its events; :class:`MEFMUSlave` integrates it over each master step with
the inputs held (sample and hold, the same contract as a co-simulation FMU's ``doStep``) and
handles every kind of event the FMI standard defines, as fmpy's own model-exchange loop does:

* state events: an event indicator changing its domain, located by the integrator
  (:mod:`cosim.fmi.me_integrators`: bisection for RK4, CVode's root finding);
* time events: the FMU's next event time from its last event iteration; the integration stops
  exactly there;
* step events: ``completedIntegratorStep`` asking for event mode after an accepted step (called
  when the FMU declares ``needsCompletedIntegratorStep``, and always in FMI 1.0);
* input events: discrete inputs (Integer, Boolean, String, enumerations, discrete reals) whose
  value changed at a master step are set in event mode, as FMI requires, never in
  continuous-time mode.

Outputs with direct feedthrough that respond to the inputs are read at t_k, after the inputs
and the events at t_k, before integrating (their value at t_k); the others at t_k + h
(:mod:`cosim.fmi.output_timing`).

At each event the FMU is put in event mode and its discrete states are iterated to a fixed point
(``fmi2NewDiscreteStates`` / ``fmi3UpdateDiscreteStates`` / ``fmiEventUpdate``), then the
integrator restarts. An FMU that asks to terminate ends the run
(:class:`~cosim.core.errors.SimulationTerminated`, with the time).
"""
from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from cosim.core.errors import ConfigError, FMUError, SimulationTerminated
from cosim.core.slave import VariableSlave
from cosim.fmi.access import Access, reader, writer
from cosim.fmi.cs_slave import port_assumed_feedthrough, port_feedthrough
from cosim.fmi.instance import FMILogging
from cosim.fmi.me_integrators import INTEGRATORS, RK4, CVode
from cosim.fmi.me_model import EventInfo, FMUModel
from cosim.fmi.output_timing import OutputTiming, split_group

__all__ = ["MEFMUSlave", "INTEGRATORS"]

#: events one master step may hold before the FMU is declared to chatter
MAX_EVENTS_PER_STEP = 10000


class MEFMUSlave(OutputTiming, VariableSlave):
    """A model-exchange FMU (FMI 1.0, 2.0 or 3.0) stepped with events by RK4 or CVode.

    Parameters
    ----------
    path : path-like
        The ``.fmu`` file.
    name : str
        Slave name.
    parameters : mapping name -> value, optional
        Start values applied before every initialisation (any type; an input's wins over the
        modelDescription's, as for co-simulation).
    integrator : {"rk4", "cvode"}
        See :mod:`cosim.fmi.me_integrators`.
    substeps : int
        RK4 sub-steps per master step (``rk4``); at T = 0.01 s, 4 keeps the paper's vessel's error
        below 1e-9 m/s (docs/model.md).
    rtol : float
        CVode relative tolerance (``cvode``); the absolute tolerance is rtol times the states'
        nominal values.
    logging : FMILogging, optional

    Raises
    ------
    FMUError
        As :class:`~cosim.fmi.me_model.FMUModel`; also when a state becomes non-finite in a step.
    """

    can_evaluate = True

    def __init__(self, path: str | Path, name: str = "plant", parameters: Mapping[str, Any] | None = None,
                 integrator: str = "rk4", substeps: int = 4, rtol: float = 1e-8,
                 logging: FMILogging | None = None):
        if integrator not in INTEGRATORS:
            raise ConfigError(f"unknown model-exchange integrator {integrator!r}; choose one of "
                              f"{', '.join(INTEGRATORS)}")
        if int(substeps) != substeps or substeps < 1:
            raise ConfigError(f"substeps must be a positive integer, got {substeps!r}")
        if not (rtol > 0):
            raise ConfigError(f"rtol must be positive, got {rtol!r}")
        self.path = Path(path)
        self.name = name
        self.model = FMUModel(path, name=name, parameters=None, logging=logging)
        md = self.model.model_description
        self.model_description = md
        self._in, self._out = self.model.input_table, self.model.output_table
        self.inputs = self._in.ports
        self.outputs = self._out.ports
        self.unsupported = self._in.unsupported + self._out.unsupported
        self.feedthrough = port_feedthrough(md, self._in, self._out, self.path)
        self.assumed_feedthrough = port_assumed_feedthrough(md, self._out, self.path)
        self.integrator = integrator
        self.substeps = int(substeps)
        self.rtol = float(rtol)
        self._needs_completed = self.model.fmi == 1 or bool(getattr(md.modelExchange, "needsCompletedIntegratorStep", True))
        self._input_vars = {pv.var.name for pv in self._in.vars}
        self._integ: RK4 | CVode = RK4(self.model, self.substeps) if integrator == "rk4" else CVode(self.model, rtol)
        self._access: Access | None = None
        self._attached_to: Any = None
        self._cont_writers: list[Callable] = []
        self._disc_writers: list[Callable] = []
        self._readers: list[Callable] = []          # every output group, in port order
        self._early = frozenset()   # output variables read before integrating
        self._pre_readers: list[Callable] = []
        self._post_readers: list[Callable] = []
        self._t = 0.0
        self._next_event: float | None = None
        self._step_event = False
        self._last_cont: np.ndarray | None = None
        self._last_disc: tuple | None = None
        self.set_parameters(parameters or {})

    # -- configuration ---------------------------------------------------------------------------
    @property
    def parameters(self) -> dict[str, Any]:
        return self.model.parameters

    def set_parameters(self, values: Mapping[str, Any]) -> None:
        """Start values by name for the next :meth:`start` (checked against the FMU now); an
        input's value becomes its port's start value."""
        self.model.set_parameters(values)
        from cosim.fmi.cs_slave import FMUSlave
        self.inputs = FMUSlave._with_starts(self, self._in, self.inputs, values)   # type: ignore[arg-type]
        if hasattr(self, "u"):
            FMUSlave.write_input_starts(self)                                     # type: ignore[arg-type]

    def variable_names(self) -> list[str]:
        return self.model.variable_names()

    # -- bus access -------------------------------------------------------------------------------
    def _attach(self) -> None:
        m = self.model
        if self._access is not None:
            self._access.close()
        a = self._access = Access(m.fmi, m.library_path, m.component, m.model_identifier, self._fail)
        self._cont_writers, self._disc_writers = [], []
        for t, first, n, vs, discrete in self._in.groups:
            w = writer(a, t, [v.valueReference for v in vs], n, self.u, self.su, first)
            (self._disc_writers if discrete else self._cont_writers).append(w)
        self._readers, self._pre_readers, self._post_readers = [], [], []
        for t, first, n, vs, _d in self._out.groups:
            for f0, n0, vs0, before in split_group(self._out, first, n, vs, self._early):
                r = reader(a, t, [v.valueReference for v in vs0], n0, self.y, self.sy, f0)
                self._readers.append(r)
                (self._pre_readers if before else self._post_readers).append(r)
        cont = [i for g in self._in.groups if not g[4] for i in range(g[1], g[1] + g[2])]
        disc = [i for g in self._in.groups if g[4] for i in range(g[1], g[1] + g[2])]
        self._cont_idx = np.array(cont, dtype=int)
        self._disc_idx = disc

    def bind(self, u, y) -> None:
        super().bind(u, y)
        if self._attached_to is not None:
            self._attach()              # the group functions point into the buffers

    def _fail(self, function: str, status: int, t: float | None) -> None:
        self.model.fail(function, status, t)

    def _discrete_values(self) -> tuple:
        obj = self.su
        return tuple(obj[i] if (obj is not None and self.inputs[i].on_object_bus) else self.u[i]
                     for i in self._disc_idx)

    def _write_outputs(self, t: float | None) -> None:
        for f in self._readers:
            f(t)

    def _write_late_outputs(self, t: float | None) -> None:
        """The outputs valid at the end of a step (all but those read before it)."""
        for f in self._post_readers:
            f(t)

    def _probe_write(self, t: float) -> None:
        for f in self._cont_writers:
            f(t)

    def _probe_read(self, t: float) -> None:
        self._write_outputs(t)

    def _rebuild_readers(self) -> None:
        self._attach()

    def finish(self, t: float) -> None:
        """The outputs read before each step, read once more at the stop time (inputs held)."""
        for f in self._pre_readers:
            f(t)

    # -- life cycle -------------------------------------------------------------------------------
    def start(self, start_time: float) -> None:
        """Initialise the FMU at ``start_time`` (s) with the current inputs; write the outputs."""
        m = self.model
        if m._fmu is not None and m._initialised:
            m.reset()                   # FMI 1.0 model exchange: a new instance
        if m._fmu is None:
            m.instantiate()
        if self._attached_to is not m._fmu:
            self._attach()
            self._attached_to = m._fmu

        def set_inputs() -> None:
            for f in self._cont_writers + self._disc_writers:
                f(None)

        tol = self.rtol if self.integrator == "cvode" else None
        info = m.initialize(start_time, set_inputs, tol)
        self._t = float(start_time)
        self._next_event = info.next_time_event
        self._step_event = False
        self._last_disc = self._discrete_values()
        self._last_cont = np.ctypeslib.as_array(self.u)[self._cont_idx].copy() if len(self.u) else None
        if isinstance(self._integ, CVode):
            self._integ.close()
        self._write_outputs(start_time)
        self._time_outputs(start_time)
        self._integ.restart(start_time)

    def _inputs_at(self, t: float) -> bool:
        """Set the inputs valid at ``t``: discrete ones in event mode when they changed.
        Returns whether anything changed (the integrator must restart)."""
        changed = False
        if self._disc_idx:
            now = self._discrete_values()
            if now != self._last_disc:
                self._last_disc = now
                writers = self._disc_writers

                def set_discrete() -> None:
                    for f in writers:
                        f(t)
                self._after_event(self.model.event(t, set_discrete), t)
                changed = True
        for f in self._cont_writers:
            f(t)
        if self._last_cont is not None and self._cont_idx.size:
            cur = np.ctypeslib.as_array(self.u)[self._cont_idx]
            if not np.array_equal(cur, self._last_cont):
                self._last_cont[...] = cur
                changed = True
        return changed

    def _after_event(self, info: EventInfo, t: float) -> None:
        if info.terminate:
            self._write_late_outputs(t)
            raise SimulationTerminated(self.name, t, "terminateSimulation at an event"
                                       + (f": {self.model.last_log}" if self.model.last_log else ""),
                                       path=str(self.path))
        self._next_event = info.next_time_event

    def _step_done(self, t: float) -> bool:
        if not self._needs_completed:
            return False
        enter, term = self.model.completed_integrator_step()
        if term:
            self._write_late_outputs(t)
            raise SimulationTerminated(self.name, t, "terminateSimulation after an integrator step",
                                       path=str(self.path))
        self._step_event = enter
        return enter

    def step(self, t: float, dt: float) -> None:
        """Integrate from ``t`` to ``t + dt`` (s) with the inputs held at their values at ``t``,
        handling every event on the way (see the module doc)."""
        if not (dt > 0.0):
            raise FMUError(f"{self.path}: step size {dt} s must be positive", path=str(self.path), time=t)
        m = self.model
        integ = self._integ
        if self._inputs_at(t):
            integ.restart(t)
        t_end = t + dt
        eps = 1e-10 * max(1.0, abs(t_end))
        tc = t
        events = 0
        pre = self._pre_readers         # read once, after the events at t
        while True:
            te = self._next_event
            if te is not None and te <= tc + eps:          # a time event now
                events += 1
                if events > MAX_EVENTS_PER_STEP:
                    raise FMUError(f"{self.path}: more than {MAX_EVENTS_PER_STEP} events in the step from "
                                   f"t = {t:.4f} s (time events that do not advance)", path=str(self.path), time=t)
                self._after_event(m.event(tc), tc)
                integ.restart(tc)
                continue
            if pre:
                for f in pre:
                    f(t)
                pre = []
            if tc >= t_end - eps:
                break
            target = t_end if te is None or te >= t_end - eps else te
            self._step_event = False
            tc, state_event = integ.advance(tc, target, dt, self._step_done)
            if state_event or self._step_event:
                events += 1
                if events > MAX_EVENTS_PER_STEP:
                    raise FMUError(f"{self.path}: more than {MAX_EVENTS_PER_STEP} events in the step from "
                                   f"t = {t:.4f} s (chattering)", path=str(self.path), time=t)
                self._after_event(m.event(tc), tc)
                integ.restart(tc)
        if self.integrator == "rk4":
            x = m.get_states()
            if not np.all(np.isfinite(x)):
                bad = m.state_names[int(np.argmax(~np.isfinite(x)))]
                raise FMUError(f"{self.path}: state {bad} became non-finite in the step from t = {t:.4f} s",
                               path=str(self.path), time=t)
        self._t = t_end
        self._write_late_outputs(t_end)

    def evaluate(self, t: float) -> None:
        """Set the inputs at ``t`` (discrete ones through an event) and read the outputs."""
        if self._inputs_at(t):
            self._integ.restart(t)
        self._write_outputs(t)

    def reset(self) -> None:
        self.model.reset()
        self._attached_to = None if self.model.fmi == 1 else self._attached_to
        if isinstance(self._integ, CVode):
            self._integ.close()

    def terminate(self) -> None:
        if isinstance(self._integ, CVode):
            self._integ.close()
        if self._access is not None:
            self._access.close()
            self._access = None
        self._attached_to = None
        self._cont_writers, self._disc_writers, self._readers = [], [], []
        self.model.terminate()

    # -- state -------------------------------------------------------------------------------------
    def get_state(self):
        """(time, continuous states, outputs, next time event): enough to continue a smooth
        model, since inputs are held (discrete states are the FMU's own)."""
        return (self._t, self.model.get_states(), np.ctypeslib.as_array(self.y).copy(), self._next_event)

    def set_state(self, state) -> None:
        t, x, y, nxt = state
        self._t = t
        self.model.set_time(t)
        self.model.set_states(x)
        if len(self.y):
            np.ctypeslib.as_array(self.y)[:] = y
        self._next_event = nxt
        self._integ.restart(t)

    def free_state(self, state) -> None:
        """States are plain arrays: nothing to free (present for the linearisation's interface)."""

    def get_value(self, name: str) -> Any:
        return self.model.get_value(name)

