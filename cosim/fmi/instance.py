"""The life cycle every FMU instance shares, co-simulation or model exchange, FMI 1.0 to 3.0.

:class:`FMUInstance` reads and checks the FMU, extracts it (:func:`extract_fmu`, the one place
that unpacks an FMU), instantiates it with a logger, applies the user's start values of every
type, enters and leaves initialisation, resets, terminates and frees it, and turns every failed
call into one :class:`~cosim.core.errors.FMUError` carrying the function, the status, the time
and the FMU's last log message. The co-simulation slave (:mod:`cosim.fmi.cs_slave`) and the
model-exchange model (:mod:`cosim.fmi.me_model`) are subclasses that add their own calls.

What differs between FMI versions and interfaces is a small :class:`_LifeCycle` table (the
fmpy class, how an instance is created, how initialisation is entered and left, how a reset is
done); nothing is repeated per version.

Logging: by default the FMU is instantiated with logging on and, when it declares log
categories, only those for errors and warnings enabled; its messages go to a ring buffer
whose last entry ends every FMUError message (so that an FMU's reason for a Discard reaches the
user) and nowhere else. :class:`FMILogging` (``enabled=True``, optional categories) passes every
message through to Python's :mod:`logging` under ``cosim.fmi.<instance name>``;
:func:`set_fmi_logging` makes that the default of the process and of its worker processes.

Why one module of about 550 lines: it is the one place that makes the FMI calls every instance
shares, for three FMI versions and two interfaces; split further, the version table and the
calls it drives would sit apart from each other.
"""
from __future__ import annotations

import copy
import ctypes
import itertools
import logging as _logging
import os
import weakref
from collections import deque
from collections.abc import Callable, Collection, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import fmpy
from fmpy.model_description import ModelDescription, ModelVariable

from cosim.core import interrupt
from cosim.core.errors import FMUError, status_name
from cosim.fmi import archive
from cosim.fmi.description import check_platform, interface, read_description
from cosim.fmi.variables import check_settable, convert_value, element_values, port_type

__all__ = ["FMILogging", "FMUInstance", "extract_fmu", "set_fmi_logging", "default_logging"]

_ENV = "VESSEL_COSIM_FMI_LOGGING"
#: log-category names that carry errors and warnings (FMI's suggested names and PythonFMU's)
_QUIET_CATEGORIES = ("logStatusWarning", "logStatusDiscard", "logStatusError", "logStatusFatal",
                     "logStatusPending", "logError", "logWarning", "logEvents")
_LEVEL = {0: _logging.INFO, 1: _logging.WARNING, 2: _logging.WARNING, 3: _logging.ERROR, 4: _logging.CRITICAL,
          5: _logging.INFO}


@dataclass(frozen=True)
class FMILogging:
    """How an FMU's own log messages are passed through.

    Attributes
    ----------
    enabled : bool
        Pass every message to Python's logging (logger ``cosim.fmi.<instance name>``; OK at
        INFO, Warning and Discard at WARNING, Error at ERROR, Fatal at CRITICAL).
    categories : tuple of str
        The FMU's log categories to enable (FMI 2.0/3.0; empty: all it has).
    """

    enabled: bool = False
    categories: tuple[str, ...] = ()

    @classmethod
    def parse(cls, text: str | None) -> FMILogging:
        """``""``/None: off; ``"1"``/``"all"``: all categories; ``"logEvents,logStatusError"``: those."""
        if not text or text.strip().lower() in ("0", "off", "false", "no"):
            return cls()
        t = text.strip()
        if t.lower() in ("1", "on", "all", "true", "yes"):
            return cls(True)
        return cls(True, tuple(c.strip() for c in t.split(",") if c.strip()))

    def text(self) -> str:
        return "" if not self.enabled else (",".join(self.categories) or "all")


def set_fmi_logging(options: FMILogging) -> None:
    """Make ``options`` the default of every FMU opened from now on, in this process and in the
    worker processes it starts (the CLI's ``--fmi-logging``)."""
    if options.enabled:
        os.environ[_ENV] = options.text()
    else:
        os.environ.pop(_ENV, None)


def default_logging() -> FMILogging:
    """The process default (see :func:`set_fmi_logging`)."""
    return FMILogging.parse(os.environ.get(_ENV))


#: FMUs (resolved paths) that returned Fatal in this process. FMI: "the model computations are
#: irreparably corrupted for all FMU instances"; no function of them may be called again here, not
#: even freeInstance, so a later instance of the same FMU is refused too (a worker process is not
#: affected: :class:`~cosim.fmi.process_slave.ProcessSlave` starts a fresh one).
FATAL_FMUS: dict[str, str] = {}


#: instances abandoned after Fatal: kept referenced, so that no destructor ever calls into them
_ABANDONED: list[Any] = []


def _fatal_key(path: Path) -> str:
    return os.path.realpath(path)


def extract_fmu(path: Path) -> tuple[str, bool]:
    """Unpack an FMU for loading: ``(directory, whether it is ours to delete)``.

    An unpacked FMU directory is used as it is. The one place that extracts an FMU: within the
    limits of :mod:`cosim.fmi.archive` (size, members, member names), into a folder that a later
    process removes if this one is killed.
    """
    if path.is_dir():
        return str(path), False
    return archive.extract_fmu(path), True


def _fmi1_callbacks(logger: Callable) -> Any:
    # FMI 1.0 passes the callback structure by value; the FMU copies it, the instance keeps the
    # ctypes function objects alive
    cb = fmpy.fmi1.fmi1CallbackFunctions()
    cb.logger = fmpy.fmi1.fmi1CallbackLoggerTYPE(logger)
    cb.allocateMemory = fmpy.fmi1.fmi1CallbackAllocateMemoryTYPE(fmpy.calloc)
    cb.freeMemory = fmpy.fmi1.fmi1CallbackFreeMemoryTYPE(fmpy.free)
    cb.stepFinished = None
    return cb


# FMI 2.0 log messages are variadic C calls, which ctypes cannot receive: fmpy's native proxy
# (fmpy.logging.addLoggerProxy) formats them first and then calls ONE process-wide Python logger,
# the one of the last structure it was given. Registering a logger per instance (as we did)
# sent every FMU's messages to the instance created last, and once that instance was freed the
# proxy called a released ctypes thunk: the process crashed when any FMU logged (measured: the
# Reference FMUs run one after the other, fmpy's own FMI 1.0 runs included). So the proxy gets
# one logger for the life of the process, :func:`_route`, and each instance's callback structure
# carries its own key in ``componentEnvironment`` (which FMI 2.0 passes back with every message).
_ROUTES: dict[int, Callable[[], Callable | None]] = {}
_KEYS = itertools.count(1)


def _route(env: Any, instance: Any, status: int, category: Any, message: Any) -> None:
    key = int(env or 0)
    ref = _ROUTES.get(key)
    target = ref() if ref is not None else None
    if target is not None:
        target(env, instance, status, category, message)
    elif key == 0:
        # not one of ours (fmpy's own simulate_fmu uses the same proxy): what fmpy would do
        fmpy.fmi1.printLogMessage(env, instance, status, category, message)
    # else: an instance of ours being collected (its terminate's messages go nowhere)


_ROUTER = fmpy.fmi2.fmi2CallbackLoggerTYPE(_route)        # alive as long as the process
_TEMPLATE = fmpy.fmi2.fmi2CallbackFunctions()
_TEMPLATE.logger = _ROUTER
_TEMPLATE.allocateMemory = fmpy.fmi2.fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
_TEMPLATE.freeMemory = fmpy.fmi2.fmi2CallbackFreeMemoryTYPE(fmpy.free)
try:
    from fmpy.logging import addLoggerProxy
    addLoggerProxy(ctypes.byref(_TEMPLATE))     # now _TEMPLATE.logger is the proxy, which calls _route
except Exception:  # pragma: no cover - the messages then arrive unformatted
    pass


def fmi2_callbacks(logger: Callable) -> Any:
    """FMI 2.0 callback functions whose messages reach ``logger(env, instance, status, category,
    message)`` (formatted; a bound method is held weakly). Keep the structure as long as the instance."""
    key = next(_KEYS)

    def forget(_ref: Any) -> None:
        _ROUTES.pop(key, None)

    def strong() -> Callable | None:
        return logger
    ref: Callable[[], Callable | None] = weakref.WeakMethod(logger, forget) if hasattr(logger, "__self__") \
        else strong
    _ROUTES[key] = ref
    cb = fmpy.fmi2.fmi2CallbackFunctions()
    cb.logger = _TEMPLATE.logger
    cb.allocateMemory = _TEMPLATE.allocateMemory
    cb.freeMemory = _TEMPLATE.freeMemory
    cb.componentEnvironment = ctypes.c_void_p(key)
    return cb


# -- what differs between versions and interfaces ------------------------------------------------
def _inst_1cs(self: FMUInstance, fmu: Any, on: bool) -> None:
    self._callbacks = _fmi1_callbacks(self._logger)
    fmu.instantiate(functions=self._callbacks, loggingOn=on)


def _inst_1me(self: FMUInstance, fmu: Any, on: bool) -> None:
    self._callbacks = _fmi1_callbacks(self._logger)
    fmu.instantiate(functions=self._callbacks, loggingOn=on)


def _inst_2(self: FMUInstance, fmu: Any, on: bool) -> None:
    self._callbacks = fmi2_callbacks(self._logger)
    fmu.instantiate(callbacks=self._callbacks, loggingOn=on)


def _inst_3(self: FMUInstance, fmu: Any, on: bool) -> None:
    fmu.instantiate(loggingOn=on, logMessage=self._logger3)


def _enter_1cs(fmu: Any, t0: float, tol: float | None) -> None:
    pass                                 # FMI 1.0 co-simulation initialises in one call


def _enter_1me(fmu: Any, t0: float, tol: float | None) -> None:
    fmu.setTime(t0)


def _enter_2(fmu: Any, t0: float, tol: float | None) -> None:
    fmu.setupExperiment(tolerance=tol, startTime=t0)
    fmu.enterInitializationMode()


def _enter_3(fmu: Any, t0: float, tol: float | None) -> None:
    fmu.enterInitializationMode(tolerance=tol, startTime=t0)


def _exit_1cs(fmu: Any, t0: float, tol: float | None) -> Any:
    fmu.initialize(tStart=t0)


def _exit_1me(fmu: Any, t0: float, tol: float | None) -> Any:
    # fmiInitialize also runs the initial event iteration: its event info is the result
    return fmu.initialize(toleranceControlled=tol is not None, relativeTolerance=tol or 0.0)


def _exit_2(fmu: Any, t0: float, tol: float | None) -> Any:
    fmu.exitInitializationMode()


def _debug_1(fmu: Any, on: bool, categories: Sequence[str]) -> None:
    fmu.setDebugLogging(on)


def _debug_23(fmu: Any, on: bool, categories: Sequence[str]) -> None:
    fmu.setDebugLogging(on, list(categories))


@dataclass(frozen=True)
class _LifeCycle:
    fmpy_class: Callable[..., Any]
    instantiate: Callable[[FMUInstance, Any, bool], None]
    enter_init: Callable[[Any, float, float | None], None]
    exit_init: Callable[[Any, float, float | None], Any]
    debug_logging: Callable[[Any, bool, Sequence[str]], None]
    can_reset: bool = True               # FMI 1.0 model exchange has no reset: re-instantiate


_LIFE = {
    (1, "cs"): _LifeCycle(fmpy.fmi1.FMU1Slave, _inst_1cs, _enter_1cs, _exit_1cs, _debug_1),
    (1, "me"): _LifeCycle(fmpy.fmi1.FMU1Model, _inst_1me, _enter_1me, _exit_1me, _debug_1, can_reset=False),
    (2, "cs"): _LifeCycle(fmpy.fmi2.FMU2Slave, _inst_2, _enter_2, _exit_2, _debug_23),
    (2, "me"): _LifeCycle(fmpy.fmi2.FMU2Model, _inst_2, _enter_2, _exit_2, _debug_23),
    (3, "cs"): _LifeCycle(fmpy.fmi3.FMU3Slave, _inst_3, _enter_3, _exit_2, _debug_23),
    (3, "me"): _LifeCycle(fmpy.fmi3.FMU3Model, _inst_3, _enter_3, _exit_2, _debug_23),
}

_KIND_NAME = {"cs": "co-simulation", "me": "model exchange"}


class FMUInstance:
    """One instance of an FMU's co-simulation or model-exchange interface (see the module doc).

    Parameters
    ----------
    path : path-like
        The ``.fmu`` file (or an unpacked FMU directory).
    name : str
        Instance name (appears in the FMU's log messages).
    kind : {"cs", "me"}
    parameters : mapping name -> value, optional
        Start values (parameters, initial states, input start values; any FMI type; an array
        variable takes a sequence), applied before every initialisation.
    logging : FMILogging, optional
        Default: :func:`default_logging`.

    Raises
    ------
    FMUError
        Missing or corrupt file, no such interface, unsupported FMI version, no binary for this
        platform, an unknown or unsettable start value.
    """

    def __init__(self, path: str | Path, name: str, kind: str, parameters: Mapping[str, Any] | None = None,
                 logging: FMILogging | None = None, sibling: FMUInstance | None = None,
                 unpacked: str | None = None):
        self.path = Path(path)
        self.name = name
        self.kind = kind
        # an instance of an FMU already open here: its checked description and, at instantiation,
        # the function table fmpy loaded for it (fmpy binds every FMI function per object, about
        # 5 ms; a lockstep batch, cosim.loop.lockstep, makes hundreds of instances of one FMU)
        self._sibling = sibling
        md = read_description(self.path) if sibling is None else sibling.model_description
        self.model_description: ModelDescription = md
        major = md.fmiVersion.split(".")[0]
        if major not in ("1", "2", "3"):
            raise FMUError(f"{self.path}: FMI {md.fmiVersion} is not supported here (supported: 1.0, 2.0, 3.0)",
                           path=str(self.path))
        self.fmi = int(major)
        if interface(md, kind) is None:
            have = [n for k, n in _KIND_NAME.items() if interface(md, k) is not None]
            raise FMUError(f"{self.path}: the FMU has no {_KIND_NAME[kind]} interface "
                           f"({' and '.join(have) + ' only' if have else 'no interface this importer uses'})",
                           path=str(self.path))
        if sibling is None:
            check_platform(self.path, md, kind)
        self._life = _LIFE[(self.fmi, kind)]
        self.model_identifier: str = interface(md, kind).modelIdentifier
        self._vars: dict[str, ModelVariable] = {v.name: v for v in md.modelVariables}
        self.logging = logging if logging is not None else default_logging()
        self._log: deque[str] = deque(maxlen=20)
        self._last_status = 0          # FMI status of the last message (0 OK .. 4 Fatal)
        self._pylog = _logging.getLogger(f"cosim.fmi.{name}")
        self.parameters: dict[str, Any] = {}
        # unpacked: a folder the FMU is already extracted into (someone else's: it stays)
        self._unzipdir: str | None = unpacked
        self._owns_dir = False
        self._fmu: Any = None
        self._initialised = False
        self._callbacks: Any = None
        self.set_parameters(parameters or {})

    # -- configuration ---------------------------------------------------------------------------
    def set_parameters(self, values: Mapping[str, Any]) -> None:
        """Set start values by name for the next initialisation (checked against the FMU now)."""
        for k, v in values.items():
            var = self._vars.get(k)
            if var is None:
                raise FMUError(f"{self.path}: no variable named {k!r} to set", path=str(self.path))
            check_settable(self.path, var)
            t = port_type(var, self.model_description.fmiVersion)
            if t is None:
                raise FMUError(f"{self.path}: cannot set {k!r} of type {var.type}", path=str(self.path))
            try:
                count = len(self._elements(var))
                [convert_value(x, t) for x in element_values(v, count)]
            except (ValueError, TypeError) as e:
                raise FMUError(f"{self.path}: {k} = {v!r} is not a valid {t} value ({e})", path=str(self.path)) from None
            self.parameters[k] = v

    def _elements(self, var: ModelVariable) -> list[int]:
        shape = var.shape or ()
        n = 1
        for d in shape:
            n *= int(d)
        return list(range(n))

    def variable_names(self) -> list[str]:
        return list(self._vars)

    # -- logging ---------------------------------------------------------------------------------
    def _logger(self, env: Any, instance: Any, status: int, category: Any, message: Any) -> None:
        text = message.decode("utf-8", "replace") if isinstance(message, bytes) else str(message)
        self._log.append(text)
        self._last_status = int(status)
        if self.logging.enabled:
            cat = category.decode("utf-8", "replace") if isinstance(category, bytes) else str(category or "")
            self._pylog.log(_LEVEL.get(int(status), _logging.INFO), "[%s] %s: %s", status_name(int(status)), cat, text)

    def _logger3(self, env: Any, status: int, category: Any, message: Any) -> None:
        self._logger(env, None, status, category, message)

    @property
    def last_log(self) -> str | None:
        """The FMU's last log message, or None."""
        return self._log[-1] if self._log else None

    @property
    def last_log_is_error(self) -> bool:
        """Whether the FMU's last log message came with status Error or Fatal."""
        return bool(self._log) and self._last_status >= 3

    def fail(self, function: str, status: int, t: float | None = None) -> None:
        """Raise the FMUError for a call that returned ``status`` (with the last log message), or
        the pending Ctrl-C / SIGTERM when there is one (the call failed because of it)."""
        err = self._noted(FMUError.call_failed(self.path, function, status, t, self.last_log))
        interrupt.raise_if_requested()
        raise err

    def _noted(self, err: FMUError) -> FMUError:
        """``err`` with this instance's name; a Fatal status makes this FMU untouchable in this
        process (see FATAL_FMUS)."""
        err.slave = err.slave or self.name
        if err.fatal:
            self._fatal = True
            FATAL_FMUS.setdefault(_fatal_key(self.path), str(err))
        return err

    @property
    def fatal(self) -> bool:
        """The FMU returned Fatal: none of its functions is called again in this process."""
        return bool(getattr(self, "_fatal", False))

    def _wrap(self, what: str, e: Exception, t: float | None = None) -> FMUError:
        """An fmpy exception as an FMUError (fmpy's FMICallException carries function and status);
        raises the pending Ctrl-C / SIGTERM instead when there is one."""
        interrupt.raise_if_requested()
        function = getattr(e, "function", None)
        status = getattr(e, "status", None)
        if function is not None and status is not None:
            return self._noted(FMUError.call_failed(self.path, function, int(status), t, self.last_log,
                                                    what=f" ({what})" if what else ""))
        tail = f": {self.last_log}" if self.last_log else ""
        return FMUError(f"{self.path}: {what} failed ({e}){tail}", path=str(self.path), log=self.last_log, time=t,
                        slave=self.name)

    # -- life cycle -------------------------------------------------------------------------------
    def instantiate(self) -> None:
        """Load the binary and create the instance (once; :meth:`terminate` undoes it)."""
        earlier = FATAL_FMUS.get(_fatal_key(self.path))
        if earlier is not None:
            raise FMUError(f"{self.path}: the FMU returned Fatal earlier in this process, after which the FMI "
                           "standard allows no further call; run it in a worker process (a mapping with "
                           "[fmu] out_of_process = true)", path=str(self.path), status=4)
        if self._unzipdir is None:
            self._unzipdir, self._owns_dir = extract_fmu(self.path)
        kw = dict(guid=self.model_description.guid, unzipDirectory=self._unzipdir,
                  modelIdentifier=self.model_identifier, instanceName=self.name)
        sibling = self._sibling
        loaded = sibling._fmu if sibling is not None else None
        if loaded is not None and sibling is not None and sibling._unzipdir == self._unzipdir:
            # the sibling's function table, with a handle of our own on the library (freeInstance
            # unloads it once per load) and an instance of our own
            import ctypes
            fmu = copy.copy(loaded)
            fmu.dll = ctypes.cdll.LoadLibrary(loaded.dll._name)
            fmu.instanceName, fmu.component, fmu.callbacks = self.name, None, None
        else:
            try:
                with archive.restore_cwd():     # fmpy stays in the binary's folder when loading fails
                    fmu = self._life.fmpy_class(**kw)
            except Exception as e:  # fmpy: "Cannot find shared library", "Failed to load"
                raise FMUError(f"{self.path}: cannot load the FMU's binary ({e})", path=str(self.path)) from None
        try:
            self._life.instantiate(self, fmu, True)
            if not fmu.component:
                raise FMUError(f"{self.path}: instantiation failed (the FMU returned no instance)"
                               + (f": {self.last_log}" if self.last_log else ""), path=str(self.path),
                               log=self.last_log)
            self._set_debug_logging(fmu)
        except FMUError:
            raise
        except Exception as e:
            raise self._wrap("instantiation", e) from None
        self._fmu = fmu

    def _set_debug_logging(self, fmu: Any) -> None:
        declared = [c.name for c in getattr(self.model_description, "logCategories", [])]
        if self.logging.enabled:
            cats = [c for c in self.logging.categories if c in declared or not declared]
            self._life.debug_logging(fmu, True, cats)
        elif declared:
            quiet = [c for c in declared if c in _QUIET_CATEGORIES and c != "logEvents"]
            if quiet:
                self._life.debug_logging(fmu, True, quiet)

    @property
    def library_path(self) -> str:
        return self._fmu.dll._name

    @property
    def component(self) -> Any:
        return self._fmu.component

    def apply_start_values(self, skip: Collection[str] = ()) -> None:
        """Set the user's start values (each with its type's FMI function), but ``skip``."""
        fmu = self._fmu
        for k, v in self.parameters.items():
            if k in skip:
                continue
            var = self._vars[k]
            t = port_type(var, self.model_description.fmiVersion)
            assert t is not None
            values = [convert_value(x, t) for x in element_values(v, len(self._elements(var)))]
            try:
                self._setter(t)(fmu, var.valueReference, values)
            except Exception as e:
                raise self._wrap(f"setting {k} = {v!r}", e) from None

    def _setter(self, ptype: str) -> Callable[[Any, int, list[Any]], None]:
        if self.fmi == 3:
            fn = {"Enumeration": "Int64"}.get(ptype, ptype)
            return lambda fmu, vr, values: getattr(fmu, f"set{fn}")([vr], values)
        fn = {"Float64": "Real", "Int32": "Integer", "Enumeration": "Integer"}.get(ptype, ptype)
        return lambda fmu, vr, values: getattr(fmu, f"set{fn}")([vr], values)

    def initialize(self, start_time: float, set_inputs: Callable[[], None] = lambda: None,
                   tolerance: float | None = None) -> Any:
        """Instantiate (once) or reset, apply start values, initialise at ``start_time`` (s).

        ``set_inputs`` sets the inputs in initialisation mode (FMI 1.0: before the initialising
        call). Returns what leaving initialisation returned (FMI 1.0 model exchange: its event
        info), the FMU then being in its first mode after initialisation.
        """
        if self._fmu is None:
            self.instantiate()
        elif self._initialised:
            self.reset()
        fmu = self._fmu
        try:
            self.apply_start_values(self._bus_names())
            self._life.enter_init(fmu, float(start_time), tolerance)
            set_inputs()
            out = self._life.exit_init(fmu, float(start_time), tolerance)
        except FMUError:
            raise
        except Exception as e:
            raise self._wrap("initialisation", e, start_time) from None
        self._initialised = True
        return out

    def _bus_names(self) -> Collection[str]:
        """Start values that reach the FMU through the bus (its inputs), not as start values."""
        return ()

    def reset(self) -> None:
        """Return the instance to the state after instantiation (start values are kept)."""
        if self._fmu is None or not self._initialised:
            return
        if not self._life.can_reset:
            self._free()
            self.instantiate()
            return
        try:
            self._fmu.reset()
        except Exception as e:
            raise self._wrap("reset", e) from None
        self._initialised = False

    def _free(self) -> None:
        fmu, self._fmu = self._fmu, None
        if fmu is not None and self.fatal:
            # after Fatal not even freeInstance may be called (it is where a PythonFMU whose
            # do_step raised takes the process down): the instance is abandoned
            _ABANDONED.append(fmu)
            fmu = None
        if fmu is not None:
            try:
                if self._initialised:
                    fmu.terminate()
                fmu.freeInstance()
            except Exception:
                pass  # freeing a failed instance must not mask the original error
        self._initialised = False

    def terminate(self) -> None:
        """Terminate and free the instance and its extracted files. Idempotent."""
        self._free()
        if self._unzipdir is not None and self._owns_dir:
            archive.remove_extracted(self._unzipdir)
            self._unzipdir = None

    def __del__(self) -> None:
        try:
            self.terminate()
        except Exception:
            pass

    # -- FMU state ---------------------------------------------------------------------------------
    @property
    def can_get_and_set_state(self) -> bool:
        return self.fmi != 1 and bool(getattr(interface(self.model_description, self.kind),
                                              "canGetAndSetFMUstate", False))

    def get_fmu_state(self) -> Any:
        """An FMU state handle (fmi2GetFMUstate / fmi3GetFMUState); free it with :meth:`free_fmu_state`."""
        if not self.can_get_and_set_state:
            raise FMUError(f"{self.path}: the FMU cannot get and set its state (canGetAndSetFMUstate is false)",
                           path=str(self.path))
        return self._state_call("get")

    def set_fmu_state(self, state: Any) -> None:
        self._state_call("set", state)

    def free_fmu_state(self, state: Any) -> None:
        self._state_call("free", state)

    def _state_call(self, what: str, *args: Any) -> Any:
        try:
            return getattr(self._fmu, f"{what}FMUState" if self.fmi == 3 else f"{what}FMUstate")(*args)
        except Exception as e:
            raise self._wrap(f"{what}ting the FMU state", e) from None

    # -- inquiry ------------------------------------------------------------------------------------
    def get_value(self, name: str) -> Any:
        """Current value of a variable by name (slow path, for tests and inquiries)."""
        var = self._vars.get(name)
        if var is None:
            raise FMUError(f"{self.path}: no variable named {name!r}", path=str(self.path))
        t = port_type(var, self.model_description.fmiVersion)
        if t is None:
            raise FMUError(f"{self.path}: cannot read {name!r} of type {var.type}", path=str(self.path))
        n = len(self._elements(var))
        try:
            if self.fmi == 3:
                fn = {"Enumeration": "Int64"}.get(t, t)
                vals = getattr(self._fmu, f"get{fn}")([var.valueReference], n)
            else:
                fn = {"Float64": "Real", "Int32": "Integer", "Enumeration": "Integer"}.get(t, t)
                vals = getattr(self._fmu, f"get{fn}")([var.valueReference])
        except Exception as e:
            raise self._wrap(f"reading {name}", e) from None
        vals = [v.decode("utf-8") if isinstance(v, bytes) and t == "String" else v for v in vals]
        if t == "Boolean":
            vals = [bool(v) for v in vals]
        return vals[0] if n == 1 and not var.dimensions else vals
