"""Model-exchange FMUs (FMI 1.0, 2.0 and 3.0) as numerical models with events, on top of fmpy.

A model-exchange (ME) FMU exposes the right-hand side of its ODE and its events: the importer
sets time, continuous states and inputs, and reads the state derivatives, event indicators and
outputs; at an event it lets the FMU update its discrete states. :class:`FMUModel` is a small,
explicit access layer for that: it does *not* integrate (:class:`~cosim.fmi.me_slave.MEFMUSlave`
integrates with it) and has no notion of steps.

Typical use (the linearisation of :mod:`cosim.studies.analysis.linearize`)::

    with FMUModel("fmus/build/vessel_nonlinear.fmu", parameters={"u0": 1.0}) as model:
        model.initialize(0.0)
        tau = model.refs(["tau_X", "tau_Y", "tau_N"])      # value references resolved once
        model.set_real(tau, [12.0, 0.0, 0.0])
        x = model.get_states()                              # numpy, in model.state_names order
        model.set_states(x + [1e-7, 0, 0, 0, 0, 0])
        xdot = model.get_derivatives()

Life cycle (FMI 2.0 section 3.2.1 / FMI 3.0 section 3.2): instantiate -> start values ->
initialization mode -> event mode (discrete-state iteration) -> continuous-time mode, where
:meth:`set_time`, :meth:`set_states`, :meth:`set_real` and the getters may be called in any
order; an event (:meth:`event`) goes back to event mode, iterates ``newDiscreteStates`` /
``updateDiscreteStates`` until the FMU needs no more, and returns to continuous-time mode. FMI
1.0 has no modes: its event iteration is ``fmiEventUpdate`` until ``iterationConverged``.

The shared life cycle is :class:`~cosim.fmi.instance.FMUInstance`'s; what differs between
versions here is the small :class:`_MEApi` table. Every FMI call is checked and a failure raises
:class:`~cosim.core.errors.FMUError` with one line naming the file.
"""
from __future__ import annotations

import ctypes
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cosim.core.errors import FMUError, SimulationTerminated
from cosim.fmi.instance import FMILogging, FMUInstance
from cosim.fmi.variables import port_table

__all__ = ["FMUModel", "ValueRefs", "EventInfo"]

_DOUBLE_P = ctypes.POINTER(ctypes.c_double)

#: event iterations allowed at one event before the FMU is declared broken
MAX_EVENT_ITERATIONS = 100


@dataclass(frozen=True)
class EventInfo:
    """What the FMU said at the end of an event iteration.

    Attributes
    ----------
    terminate : bool
        The FMU asked to end the simulation.
    next_time_event : float or None
        Time of its next time event, s.
    values_changed : bool
        The continuous states were changed (an integrator must restart).
    nominals_changed : bool
    """

    terminate: bool = False
    next_time_event: float | None = None
    values_changed: bool = False
    nominals_changed: bool = False


def _update2(fmu: Any) -> tuple[bool, EventInfo]:
    needed, term, nom, val, defined, t_next = fmu.newDiscreteStates()
    return bool(needed), EventInfo(bool(term), float(t_next) if defined else None, bool(val), bool(nom))


def _update3(fmu: Any) -> tuple[bool, EventInfo]:
    needed, term, nom, val, defined, t_next = fmu.updateDiscreteStates()
    return bool(needed), EventInfo(bool(term), float(t_next) if defined else None, bool(val), bool(nom))


def _update1(fmu: Any) -> tuple[bool, EventInfo]:
    return _info1(fmu.eventUpdate())


def _info1(info: Any) -> tuple[bool, EventInfo]:
    converged, _svr, values, term, upcoming, t_next = info
    return (not converged), EventInfo(bool(term), float(t_next) if upcoming else None, bool(values), False)


def _completed2(fmu: Any) -> tuple[bool, bool]:
    enter, term = fmu.completedIntegratorStep()
    return bool(enter), bool(term)


def _completed1(fmu: Any) -> tuple[bool, bool]:
    return bool(fmu.completedIntegratorStep()), False


def _noop(fmu: Any) -> None:
    pass


@dataclass(frozen=True)
class _MEApi:
    """What differs between FMI versions for a model-exchange instance."""

    vr_type: Any                     # the value-reference C type (a ctypes integer type)
    set_real: str
    get_real: str
    set_time: str
    set_states: str
    get_states: str
    get_derivatives: str
    get_indicators: str
    get_nominals: str
    counted: bool                    # FMI 3 get/set array functions take an extra nValues argument
    update: Callable[[Any], tuple[bool, EventInfo]]
    completed: Callable[[Any], tuple[bool, bool]]
    enter_event: Callable[[Any], None]
    enter_continuous: Callable[[Any], None]


def _enter_event(fmu: Any) -> None:
    fmu.enterEventMode()


def _enter_ct(fmu: Any) -> None:
    fmu.enterContinuousTimeMode()


_ME_API = {
    1: _MEApi(ctypes.c_uint, "fmi1SetReal", "fmi1GetReal", "fmi1SetTime", "fmi1SetContinuousStates",
              "fmi1GetContinuousStates", "fmi1GetDerivatives", "fmi1GetEventIndicators",
              "fmi1GetNominalContinuousStates", False, _update1, _completed1, _noop, _noop),
    2: _MEApi(ctypes.c_uint, "fmi2SetReal", "fmi2GetReal", "fmi2SetTime", "fmi2SetContinuousStates",
              "fmi2GetContinuousStates", "fmi2GetDerivatives", "fmi2GetEventIndicators",
              "fmi2GetNominalsOfContinuousStates", False, _update2, _completed2, _enter_event, _enter_ct),
    3: _MEApi(ctypes.c_uint32, "fmi3SetFloat64", "fmi3GetFloat64", "fmi3SetTime", "fmi3SetContinuousStates",
              "fmi3GetContinuousStates", "fmi3GetContinuousStateDerivatives", "fmi3GetEventIndicators",
              "fmi3GetNominalsOfContinuousStates", True, _update3, _completed2, _enter_event, _enter_ct),
}


@dataclass(frozen=True)
class ValueRefs:
    """Real variables resolved once into a ctypes value-reference array (see :meth:`FMUModel.refs`).

    Attributes
    ----------
    names : tuple of str
        Variable names, in the order values are passed and returned.
    vr : ctypes array
        Their value references.
    """

    names: tuple[str, ...]
    vr: Any

    def __len__(self) -> int:
        return len(self.names)


class FMUModel(FMUInstance):
    """A model-exchange FMU (FMI 1.0, 2.0 or 3.0): states, events, inputs and outputs.

    Parameters
    ----------
    path : path-like
        The ``.fmu`` file (or an extracted FMU directory).
    name : str
        Instance name (appears in the FMU's log messages).
    parameters : mapping name -> value, optional
        Start values (parameters, initial states, input start values) applied before every
        :meth:`initialize`; more can be added with :meth:`set_start_values`.
    logging : FMILogging, optional

    Attributes
    ----------
    path : Path
    model_description : fmpy ModelDescription
    fmi_version : str
        ``"1"``, ``"2"`` or ``"3"``.
    state_names : tuple of str
        Names of the continuous states, in the FMU's state-vector order (the order of
        ``ModelStructure/Derivatives``; an array state's elements ``x[1]``, ``x[2]``, ...).
    derivative_names : tuple of str
        Names of the derivative variables, same order.
    n_event_indicators : int
    inputs, outputs : tuple of :class:`~cosim.core.slave.Port`
        Inputs and outputs of every supported type (:mod:`cosim.fmi.variables`).

    Raises
    ------
    FMUError
        Missing or corrupt file, no model-exchange interface, no binary for this platform, an
        unknown or unsettable start value, or a status worse than Warning from any FMI call. The
        message is one line and names the file.
    """

    def __init__(self, path: str | Path, name: str = "model", parameters: Mapping[str, Any] | None = None,
                 logging: FMILogging | None = None):
        super().__init__(path, name, "me", parameters, logging)
        md = self.model_description
        self.fmi_version = str(self.fmi)
        self._api = _ME_API[self.fmi]
        states, ders = self._state_variables()
        self.state_names = tuple(states)
        self.derivative_names = tuple(ders)
        self.n_states = len(self.state_names)
        self.n_event_indicators = int(md.numberOfEventIndicators or 0)
        self.input_table = port_table(md, "input", split_discrete=True)
        self.output_table = port_table(md, "output")
        self.inputs = self.input_table.ports
        self.outputs = self.output_table.ports
        real_out = [p.name for p, pv in zip(self.outputs, self.output_table.vars)
                    if p.type == "Float64" and not pv.var.dimensions]
        self._output_refs = self.refs(real_out) if real_out else None
        self._ref_cache: dict[tuple[str, ...], ValueRefs] = {}
        # preallocated buffers: get_states/get_derivatives return copies of these
        self._x = np.zeros(self.n_states)
        self._dx = np.zeros(self.n_states)
        self._z = np.zeros(self.n_event_indicators)
        self._f: dict[str, Any] = {}

    def _state_variables(self) -> tuple[list[str], list[str]]:
        md = self.model_description
        if self.fmi == 1:
            # FMI 1.0 links no variable to a state: the states are numbered
            n = int(md.numberOfContinuousStates or 0)
            return [f"x[{i + 1}]" for i in range(n)], [f"der(x[{i + 1}])" for i in range(n)]
        states: list[str] = []
        ders: list[str] = []
        for u in md.derivatives:
            der = u.variable
            st = der.derivative
            n = len(self._elements(der))
            if n == 1 and not der.dimensions:
                states.append(st.name if st is not None else der.name)
                ders.append(der.name)
            else:
                states += [f"{st.name if st is not None else der.name}[{i + 1}]" for i in range(n)]
                ders += [f"{der.name}[{i + 1}]" for i in range(n)]
        return states, ders

    # -- configuration ---------------------------------------------------------------------------
    @property
    def start_values(self) -> dict[str, Any]:
        return self.parameters

    def set_start_values(self, values: Mapping[str, Any]) -> None:
        """Start values by name for the next :meth:`initialize` (checked against the FMU now)."""
        self.set_parameters(values)

    def refs(self, names: Sequence[str]) -> ValueRefs:
        """Resolve Float64 variables by name once, for :meth:`set_real` / :meth:`get_real`.

        Raises FMUError naming the first unknown or non-real variable.
        """
        names = tuple(names)
        vrs = []
        for n in names:
            var = self._vars.get(n)
            if var is None:
                raise FMUError(f"{self.path}: no variable named {n!r}", path=str(self.path))
            if var.type not in ("Real", "Float64") or var.dimensions:
                raise FMUError(f"{self.path}: variable {n!r} is {var.type}, not a scalar 64-bit real",
                               path=str(self.path))
            vrs.append(var.valueReference)
        return ValueRefs(names, (self._api.vr_type * len(vrs))(*vrs))

    def _cached_refs(self, names: Sequence[str]) -> ValueRefs:
        key = tuple(names)
        r = self._ref_cache.get(key)
        if r is None:
            r = self._ref_cache[key] = self.refs(key)
        return r

    # -- life cycle -------------------------------------------------------------------------------
    def instantiate(self) -> None:
        super().instantiate()
        f = self._fmu._functions
        api = self._api
        self._c = self._fmu.component
        self._f = {k: f[getattr(api, k)] for k in ("set_real", "get_real", "set_time", "set_states",
                                                    "get_states", "get_derivatives", "get_indicators",
                                                    "get_nominals")}

    def _check(self, function: str, status: int, t: float | None = None) -> None:
        # OK (0) and Warning (1) pass; Discard, Error, Fatal, Pending are failures here
        if status > 1:
            self.fail(function, status, t)

    def _require(self) -> None:
        if not self._initialised:
            raise FMUError(f"{self.path}: model used before initialize()", path=str(self.path))

    def initialize(self, start_time: float = 0.0, set_inputs: Callable[[], None] = lambda: None,
                   tolerance: float | None = None) -> EventInfo:
        """Instantiate (once), apply the start values, initialise at ``start_time`` (s).

        ``set_inputs`` sets the inputs in initialisation mode. Runs the initial event iteration
        and leaves the FMU in continuous-time mode with the time set to ``start_time``. Calling
        it again resets the instance first. Returns the :class:`EventInfo` of the initial
        iteration; an FMU that asks to terminate there raises SimulationTerminated.
        """
        out = super().initialize(start_time, set_inputs, tolerance)
        fmu = self._fmu
        try:
            if self.fmi == 1:
                needed, info = _info1(out)
                if needed:
                    info = self._iterate(start_time)
            else:
                info = self._iterate(start_time)
            if info.terminate:
                raise SimulationTerminated(self.name, float(start_time), "during initialisation"
                                           + (f": {self.last_log}" if self.last_log else ""), path=str(self.path))
            self._api.enter_continuous(fmu)
        except (FMUError, SimulationTerminated):
            raise
        except Exception as e:
            raise self._wrap("initialisation", e, start_time) from None
        self.set_time(start_time)
        return info

    def _iterate(self, t: float | None) -> EventInfo:
        update = self._api.update
        for _ in range(MAX_EVENT_ITERATIONS):
            needed, info = update(self._fmu)
            if info.terminate or not needed:
                return info
        raise FMUError(f"{self.path}: the event iteration did not converge in {MAX_EVENT_ITERATIONS} "
                       f"iterations" + (f" at t = {t:.6g} s" if t is not None else ""), path=str(self.path), time=t)

    def event(self, t: float, set_discrete: Callable[[], None] = lambda: None) -> EventInfo:
        """Handle an event at ``t``: event mode, ``set_discrete()`` (discrete inputs), the
        discrete-state iteration, back to continuous-time mode."""
        self._require()
        fmu = self._fmu
        try:
            self._api.enter_event(fmu)
            set_discrete()
            info = self._iterate(t)
            if not info.terminate:
                self._api.enter_continuous(fmu)
        except FMUError:
            raise
        except Exception as e:
            raise self._wrap("the event iteration", e, t) from None
        return info

    def completed_integrator_step(self) -> tuple[bool, bool]:
        """(step event: enter event mode, terminate) after an accepted integrator step."""
        try:
            return self._api.completed(self._fmu)
        except Exception as e:
            raise self._wrap("completedIntegratorStep", e) from None

    def __enter__(self) -> FMUModel:
        return self

    def __exit__(self, *exc) -> None:
        self.terminate()

    # -- continuous-time mode ------------------------------------------------------------------------
    def set_time(self, t: float) -> None:
        """Set the independent variable, s."""
        self._require()
        self._check(self._api.set_time, self._f["set_time"](self._c, float(t)), t)

    def set_states(self, x: Sequence[float] | np.ndarray) -> None:
        """Set the continuous states (length :attr:`n_states`, order :attr:`state_names`)."""
        self._require()
        arr = np.ascontiguousarray(x, dtype=float)
        if arr.shape != (self.n_states,):
            raise FMUError(f"{self.path}: expected {self.n_states} states "
                           f"({', '.join(self.state_names)}), got shape {arr.shape}", path=str(self.path))
        self._x[:] = arr
        self._check(self._api.set_states, self._f["set_states"](self._c, self._x.ctypes.data_as(_DOUBLE_P),
                                                                self.n_states))

    def get_states(self) -> np.ndarray:
        """The continuous states (a new array, order :attr:`state_names`)."""
        self._require()
        self._check(self._api.get_states, self._f["get_states"](self._c, self._x.ctypes.data_as(_DOUBLE_P),
                                                                self.n_states))
        return self._x.copy()

    def get_derivatives(self) -> np.ndarray:
        """State derivatives at the current time, states and inputs (a new array)."""
        self._require()
        self._check(self._api.get_derivatives,
                    self._f["get_derivatives"](self._c, self._dx.ctypes.data_as(_DOUBLE_P), self.n_states))
        return self._dx.copy()

    def get_event_indicators(self) -> np.ndarray:
        """The event indicators at the current time, states and inputs (a new array)."""
        self._require()
        if not self.n_event_indicators:
            return np.zeros(0)
        self._check(self._api.get_indicators,
                    self._f["get_indicators"](self._c, self._z.ctypes.data_as(_DOUBLE_P), self.n_event_indicators))
        return self._z.copy()

    def get_nominals(self) -> np.ndarray:
        """Nominal values of the continuous states (ones when the FMU gives none)."""
        self._require()
        out = np.ones(self.n_states)
        if self.n_states:
            s = self._f["get_nominals"](self._c, out.ctypes.data_as(_DOUBLE_P), self.n_states)
            if s > 1:
                return np.ones(self.n_states)
        return out

    def set_real(self, refs: ValueRefs, values: Sequence[float] | np.ndarray) -> None:
        """Set real variables (inputs, or tunable parameters) resolved with :meth:`refs`."""
        self._require()
        n = len(refs)
        buf = np.ascontiguousarray(values, dtype=float)
        if buf.shape != (n,):
            raise FMUError(f"{self.path}: expected {n} values for {', '.join(refs.names)}, got shape {buf.shape}",
                           path=str(self.path))
        args = (self._c, refs.vr, n, buf.ctypes.data_as(_DOUBLE_P)) + ((n,) if self._api.counted else ())
        self._check(self._api.set_real, self._f["set_real"](*args))

    def get_real(self, refs: ValueRefs) -> np.ndarray:
        """Current values of real variables resolved with :meth:`refs` (a new array)."""
        self._require()
        n = len(refs)
        out = np.empty(n)
        args = (self._c, refs.vr, n, out.ctypes.data_as(_DOUBLE_P)) + ((n,) if self._api.counted else ())
        self._check(self._api.get_real, self._f["get_real"](*args))
        return out

    def set_inputs(self, values: Mapping[str, float]) -> None:
        """Set real inputs by name (references are resolved once per set of names and cached)."""
        refs = self._cached_refs(tuple(values))
        self.set_real(refs, list(values.values()))

    def get_outputs(self) -> np.ndarray:
        """All scalar Float64 outputs, in :attr:`outputs` order (a new array)."""
        if self._output_refs is None:
            return np.zeros(0)
        return self.get_real(self._output_refs)

    # -- FMU state (optional capability) -----------------------------------------------------------
    def get_fmu_state(self):
        self._require()
        return super().get_fmu_state()

    def __repr__(self) -> str:
        return f"FMUModel({str(self.path)!r}, fmi={self.fmi_version}, states={self.state_names})"
