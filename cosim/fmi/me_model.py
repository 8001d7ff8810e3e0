"""Model-exchange FMUs (FMI 2.0 and 3.0) as plain numerical models, on top of fmpy.

A model-exchange (ME) FMU exposes the right-hand side of its ODE: the importer sets time,
continuous states and inputs, and reads the state derivatives and outputs. :class:`FMUModel` is a
small, explicit access layer for that: it does *not* integrate (a model-exchange slave that
integrates with a solver can be built on top of it) and has no notion of steps.

Typical use (the linearisation of :mod:`cosim.studies.analysis.linearize`)::

    with FMUModel("fmus/build/vessel_nonlinear.fmu", parameters={"u0": 1.0}) as model:
        model.initialize(0.0)
        tau = model.refs(["tau_X", "tau_Y", "tau_N"])      # value references resolved once
        model.set_real(tau, [12.0, 0.0, 0.0])
        x = model.get_states()                              # numpy, in model.state_names order
        model.set_states(x + [1e-7, 0, 0, 0, 0, 0])
        xdot = model.get_derivatives()

Life cycle (FMI 2.0 §3.2.1 / FMI 3.0 §3.2): instantiate -> start values -> initialization mode
-> event mode (discrete-state iteration) -> continuous-time mode, where :meth:`set_time`,
:meth:`set_states`, :meth:`set_real` and the getters may be called in any order.

Like :mod:`cosim.fmi.cs_slave`, the versions differ only in a small :class:`_MEApi` table (the
fmpy class, the C function names, whether array functions take a value count, how
initialisation and the event iteration are entered); the class itself is shared. Every FMI call
is checked and a failure raises :class:`~cosim.core.errors.FMUError` with one line naming the file.
"""
from __future__ import annotations

import ctypes
import shutil
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import fmpy
import numpy as np
from fmpy.model_description import ModelDescription

from cosim.core.errors import FMUError
from cosim.fmi.cs_slave import (
    _CONVERT,
    _SETTERS,
    _STATUS,
    check_platform,
    fmi2_callbacks,
    fmu_state_call,
    read_description,
    real_ports,
)

__all__ = ["FMUModel", "ValueRefs"]

_DOUBLE_P = ctypes.POINTER(ctypes.c_double)


def _fmi2_enter_init(fmu, start_time: float) -> None:
    fmu.setupExperiment(startTime=start_time)
    fmu.enterInitializationMode()


def _fmi3_enter_init(fmu, start_time: float) -> None:
    fmu.enterInitializationMode(startTime=start_time)


def _fmi2_update_discrete(fmu) -> tuple[bool, bool]:
    """One event-iteration step -> (another iteration needed, terminate requested)."""
    needed, terminate, *_ = fmu.newDiscreteStates()
    return bool(needed), bool(terminate)


def _fmi3_update_discrete(fmu) -> tuple[bool, bool]:
    needed, terminate, *_ = fmu.updateDiscreteStates()
    return bool(needed), bool(terminate)


@dataclass(frozen=True)
class _MEApi:
    """What differs between FMI versions for a model-exchange instance."""

    model_class: Callable[..., Any]
    vr_type: type                    # fmi2ValueReference (unsigned int) / fmi3ValueReference (uint32)
    set_real: str
    get_real: str
    set_time: str
    set_states: str
    get_states: str
    get_derivatives: str
    counted: bool                    # FMI 3 get/set array functions take an extra nValues argument
    enter_init: Callable[[Any, float], None]
    update_discrete: Callable[[Any], tuple[bool, bool]]


_ME_API = {
    "2": _MEApi(fmpy.fmi2.FMU2Model, ctypes.c_uint, "fmi2SetReal", "fmi2GetReal", "fmi2SetTime",
                "fmi2SetContinuousStates", "fmi2GetContinuousStates", "fmi2GetDerivatives",
                False, _fmi2_enter_init, _fmi2_update_discrete),
    "3": _MEApi(fmpy.fmi3.FMU3Model, ctypes.c_uint32, "fmi3SetFloat64", "fmi3GetFloat64",
                "fmi3SetTime", "fmi3SetContinuousStates", "fmi3GetContinuousStates",
                "fmi3GetContinuousStateDerivatives", True, _fmi3_enter_init, _fmi3_update_discrete),
}

#: event iterations allowed at initialisation before the FMU is declared broken
_MAX_EVENT_ITERATIONS = 100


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


class FMUModel:
    """A model-exchange FMU (FMI 2.0 or 3.0): states, inputs, derivatives and outputs by name.

    Parameters
    ----------
    path : path-like
        The ``.fmu`` file (or an extracted FMU directory).
    name : str
        Instance name (appears in the FMU's log messages).
    parameters : mapping name -> value, optional
        Start values (parameters, initial states, input start values) applied before every
        :meth:`initialize`; more can be added with :meth:`set_start_values`.

    Attributes
    ----------
    path : Path
    model_description : fmpy ModelDescription
    fmi_version : str
        ``"2"`` or ``"3"``.
    state_names : tuple of str
        Names of the continuous states, in the FMU's state-vector order (the order of
        ``ModelStructure/Derivatives`` / ``ContinuousStateDerivative``).
    derivative_names : tuple of str
        Names of the derivative variables, same order.
    inputs, outputs : tuple of :class:`~cosim.core.slave.Port`
        Real inputs and outputs (name, unit, start value, description).

    Raises
    ------
    FMUError
        Missing or corrupt file, no model-exchange interface, FMI version other than 2.0/3.0, no
        binary for this platform, an unknown or unsettable start value, or a status worse than
        Warning from any FMI call. The message is one line and names the file.
    """

    def __init__(self, path: str | Path, name: str = "model", parameters: Mapping[str, float] | None = None):
        self.path = Path(path)
        self.name = name
        md = read_description(self.path)
        self.model_description: ModelDescription = md
        major = md.fmiVersion.split(".")[0]
        if major not in _ME_API:
            raise FMUError(f"{self.path}: FMI {md.fmiVersion} model exchange is not supported here "
                           f"(supported: 2.0, 3.0)")
        if md.modelExchange is None:
            raise FMUError(f"{self.path}: the FMU has no model-exchange interface (co-simulation only)")
        check_platform(self.path, md)
        self.fmi_version = major
        self._api = _ME_API[major]
        self._vars = {v.name: v for v in md.modelVariables}
        self.state_names = tuple(u.variable.derivative.name for u in md.derivatives)
        self.derivative_names = tuple(u.variable.name for u in md.derivatives)
        self.n_states = len(self.state_names)
        _, self.inputs = real_ports(md, "input")
        _, self.outputs = real_ports(md, "output")
        self._output_refs = self.refs([p.name for p in self.outputs]) if self.outputs else None
        self._ref_cache: dict[tuple[str, ...], ValueRefs] = {}
        self.start_values: dict[str, float] = {}
        self.set_start_values(parameters or {})
        self._unzipdir: str | None = None
        self._fmu = None
        self._initialised = False
        self._log: list[str] = []
        # preallocated buffers: get_states/get_derivatives return copies of these
        self._x = np.zeros(self.n_states)
        self._dx = np.zeros(self.n_states)

    # -- configuration ---------------------------------------------------------------------------
    def set_start_values(self, values: Mapping[str, float]) -> None:
        """Start values by name for the next :meth:`initialize` (checked against the FMU now)."""
        for k, v in values.items():
            var = self._vars.get(k)
            if var is None:
                raise FMUError(f"{self.path}: no variable named {k!r} to set")
            if var.causality == "output" or var.variability == "constant":
                raise FMUError(f"{self.path}: variable {k!r} is {var.causality or var.variability} "
                               f"and cannot be set")
            self.start_values[k] = v

    def refs(self, names: Sequence[str]) -> ValueRefs:
        """Resolve real variables by name once, for :meth:`set_real` / :meth:`get_real`.

        Raises FMUError naming the first unknown or non-real variable.
        """
        names = tuple(names)
        vrs = []
        for n in names:
            var = self._vars.get(n)
            if var is None:
                raise FMUError(f"{self.path}: no variable named {n!r}")
            if var.type not in ("Real", "Float64"):
                raise FMUError(f"{self.path}: variable {n!r} is {var.type}, not a 64-bit real")
            vrs.append(var.valueReference)
        return ValueRefs(names, (self._api.vr_type * len(vrs))(*vrs))

    def _cached_refs(self, names: Sequence[str]) -> ValueRefs:
        key = tuple(names)
        r = self._ref_cache.get(key)
        if r is None:
            r = self._ref_cache[key] = self.refs(key)
        return r

    # -- life cycle -------------------------------------------------------------------------------
    def _instantiate(self) -> None:
        md = self.model_description
        if self._unzipdir is None:
            self._unzipdir = fmpy.extract(str(self.path)) if self.path.is_file() else str(self.path)
        kw = dict(guid=md.guid, unzipDirectory=self._unzipdir,
                  modelIdentifier=md.modelExchange.modelIdentifier, instanceName=self.name)
        try:
            fmu = self._api.model_class(**kw)
            if self.fmi_version == "2":
                self._callbacks = fmi2_callbacks(self._logger2)   # alive as long as the instance
                fmu.instantiate(callbacks=self._callbacks)
            else:
                fmu.instantiate(logMessage=self._logger3)
        except OSError as e:
            raise FMUError(f"{self.path}: cannot load the FMU's binary ({e})") from None
        except Exception as e:
            raise FMUError(f"{self.path}: model-exchange instantiation failed ({e}){self._last_log()}") from None
        self._fmu = fmu
        f = fmu._functions
        self._c = fmu.component
        api = self._api
        self._f_set, self._f_get = f[api.set_real], f[api.get_real]
        self._f_time, self._f_setx, self._f_getx = f[api.set_time], f[api.set_states], f[api.get_states]
        self._f_der = f[api.get_derivatives]

    def _logger2(self, env, instance, status, category, message):
        self._log.append(message.decode("utf-8", "replace") if isinstance(message, bytes) else str(message))
        del self._log[:-20]

    def _logger3(self, env, status, category, message):
        self._logger2(env, None, status, category, message)

    def _last_log(self) -> str:
        return f": {self._log[-1]}" if self._log else ""

    def _check(self, function: str, status: int) -> None:
        # OK (0) and Warning (1) pass; Discard, Error, Fatal, Pending are failures here
        if status > 1:
            name = _STATUS[status] if 0 <= status < len(_STATUS) else str(status)
            raise FMUError(f"{self.path}: {function} returned {name}{self._last_log()}")

    def _require(self) -> None:
        if not self._initialised:
            raise FMUError(f"{self.path}: model used before initialize()")

    def initialize(self, start_time: float = 0.0) -> None:
        """Instantiate (once), apply the start values, initialise at ``start_time`` (s).

        Runs the initial event iteration and leaves the FMU in continuous-time mode with the
        time set to ``start_time``. Calling it again resets the instance first.
        """
        if self._fmu is None:
            self._instantiate()
        elif self._initialised:
            self.reset()
        fmu = self._fmu
        try:
            self._apply_start_values()
            self._api.enter_init(fmu, float(start_time))
            fmu.exitInitializationMode()
            for _ in range(_MAX_EVENT_ITERATIONS):
                needed, terminate = self._api.update_discrete(fmu)
                if terminate:
                    raise FMUError(f"{self.path}: the FMU asked to terminate during initialisation"
                                   f"{self._last_log()}")
                if not needed:
                    break
            else:
                raise FMUError(f"{self.path}: event iteration at initialisation did not converge in "
                               f"{_MAX_EVENT_ITERATIONS} iterations")
            fmu.enterContinuousTimeMode()
        except FMUError:
            raise
        except Exception as e:
            raise FMUError(f"{self.path}: initialisation failed ({e}){self._last_log()}") from None
        self._initialised = True
        self.set_time(start_time)

    def _apply_start_values(self) -> None:
        fmu = self._fmu
        fmi3 = self.fmi_version == "3"
        for k, v in self.start_values.items():
            var = self._vars[k]
            setter = _SETTERS.get((fmi3, var.type))
            if setter is None:
                raise FMUError(f"{self.path}: cannot set {k!r} of type {var.type}")
            try:
                getattr(fmu, setter)([var.valueReference], [_CONVERT[var.type](v)])
            except Exception as e:
                raise FMUError(f"{self.path}: setting {k!r} = {v!r} failed ({e}){self._last_log()}") from None

    def reset(self) -> None:
        """Return the instance to the state after instantiation (start values are kept)."""
        if self._fmu is not None and self._initialised:
            try:
                self._fmu.reset()
            except Exception as e:
                raise FMUError(f"{self.path}: reset failed ({e}){self._last_log()}") from None
            self._initialised = False

    def terminate(self) -> None:
        """Terminate and free the instance and its extracted files. Idempotent."""
        fmu, self._fmu = self._fmu, None
        if fmu is not None:
            try:
                if self._initialised:
                    fmu.terminate()
                fmu.freeInstance()
            except Exception:
                pass  # freeing a failed instance must not mask the original error
            self._initialised = False
        if self._unzipdir is not None and self.path.is_file():
            shutil.rmtree(self._unzipdir, ignore_errors=True)
        self._unzipdir = None

    def __enter__(self) -> FMUModel:
        return self

    def __exit__(self, *exc) -> None:
        self.terminate()

    def __del__(self):
        try:
            self.terminate()
        except Exception:
            pass

    # -- continuous-time mode ------------------------------------------------------------------------
    def set_time(self, t: float) -> None:
        """Set the independent variable, s."""
        self._require()
        self._check(self._api.set_time, self._f_time(self._c, float(t)))

    def set_states(self, x: Sequence[float]) -> None:
        """Set the continuous states (length :attr:`n_states`, order :attr:`state_names`)."""
        self._require()
        x = np.ascontiguousarray(x, dtype=float)
        if x.shape != (self.n_states,):
            raise FMUError(f"{self.path}: expected {self.n_states} states "
                           f"({', '.join(self.state_names)}), got shape {x.shape}")
        self._x[:] = x
        self._check(self._api.set_states, self._f_setx(self._c, self._x.ctypes.data_as(_DOUBLE_P), self.n_states))

    def get_states(self) -> np.ndarray:
        """The continuous states (a new array, order :attr:`state_names`)."""
        self._require()
        self._check(self._api.get_states, self._f_getx(self._c, self._x.ctypes.data_as(_DOUBLE_P), self.n_states))
        return self._x.copy()

    def get_derivatives(self) -> np.ndarray:
        """State derivatives at the current time, states and inputs (a new array)."""
        self._require()
        self._check(self._api.get_derivatives,
                    self._f_der(self._c, self._dx.ctypes.data_as(_DOUBLE_P), self.n_states))
        return self._dx.copy()

    def set_real(self, refs: ValueRefs, values: Sequence[float]) -> None:
        """Set real variables (inputs, or tunable parameters) resolved with :meth:`refs`."""
        self._require()
        n = len(refs)
        buf = np.ascontiguousarray(values, dtype=float)
        if buf.shape != (n,):
            raise FMUError(f"{self.path}: expected {n} values for {', '.join(refs.names)}, got shape {buf.shape}")
        args = (self._c, refs.vr, n, buf.ctypes.data_as(_DOUBLE_P)) + ((n,) if self._api.counted else ())
        self._check(self._api.set_real, self._f_set(*args))

    def get_real(self, refs: ValueRefs) -> np.ndarray:
        """Current values of real variables resolved with :meth:`refs` (a new array)."""
        self._require()
        n = len(refs)
        out = np.empty(n)
        args = (self._c, refs.vr, n, out.ctypes.data_as(_DOUBLE_P)) + ((n,) if self._api.counted else ())
        self._check(self._api.get_real, self._f_get(*args))
        return out

    def set_inputs(self, values: Mapping[str, float]) -> None:
        """Set real inputs by name (references are resolved once per set of names and cached)."""
        refs = self._cached_refs(tuple(values))
        self.set_real(refs, list(values.values()))

    def get_outputs(self) -> np.ndarray:
        """All real outputs, in :attr:`outputs` order (a new array)."""
        if self._output_refs is None:
            return np.zeros(0)
        return self.get_real(self._output_refs)

    def get_value(self, name: str) -> float:
        """Current value of one real variable by name (slow path, for inquiries)."""
        return float(self.get_real(self._cached_refs((name,)))[0])

    # -- FMU state (optional capability) -----------------------------------------------------------
    @property
    def can_get_and_set_state(self) -> bool:
        """Whether the FMU's model-exchange interface declares canGetAndSetFMUstate."""
        return bool(self.model_description.modelExchange.canGetAndSetFMUstate)

    def get_fmu_state(self):
        """An opaque FMU state handle; free it with :meth:`free_fmu_state`."""
        self._require()
        if not self.can_get_and_set_state:
            raise FMUError(f"{self.path}: the FMU cannot get and set its state (canGetAndSetFMUstate is false)")
        return fmu_state_call(self._fmu, self.path, "get")

    def set_fmu_state(self, state) -> None:
        fmu_state_call(self._fmu, self.path, "set", state)

    def free_fmu_state(self, state) -> None:
        fmu_state_call(self._fmu, self.path, "free", state)

    # -- inquiry --------------------------------------------------------------------------------------
    def variable_names(self) -> list[str]:
        return list(self._vars)

    def __repr__(self) -> str:
        return f"FMUModel({str(self.path)!r}, fmi={self.fmi_version}, states={self.state_names})"
