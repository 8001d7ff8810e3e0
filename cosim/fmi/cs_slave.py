"""Co-simulation FMUs (FMI 1.0, 2.0, 3.0) behind the slave protocol, on top of fmpy.

fmpy loads the FMU, reads its modelDescription and runs the life cycle (instantiate, set up,
initialise, reset, terminate). The per-step path does not use fmpy's list-building
``getReal``/``setReal`` wrappers: value references are resolved once into ctypes arrays, and
each step makes three raw ctypes calls (set inputs from the bus, do step, get outputs into the
bus) whose status codes are checked inline.

FMI versions differ only in a small :class:`_Api` table (function names, argument shapes, how an
instance is created and initialised); the slave itself is shared.
"""
from __future__ import annotations

import ctypes
import shutil
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import fmpy
from fmpy import read_model_description
from fmpy.model_description import ModelDescription

from cosim.core.errors import ConnectionError_, FMUError
from cosim.core.slave import Port, Slave

_REAL_TYPES = ("Real", "Float64", "Float32")
_STATUS = ["OK", "Warning", "Discard", "Error", "Fatal", "Pending"]


def read_description(path: str | Path) -> ModelDescription:
    """Read and check an FMU's modelDescription; one-line FMUError on any problem."""
    path = Path(path)
    if not path.exists():
        raise FMUError(f"{path}: no such FMU file")
    if path.is_dir() and not (path / "modelDescription.xml").exists():
        raise FMUError(f"{path}: a directory without modelDescription.xml is not an FMU")
    try:
        return read_model_description(str(path), validate=False)
    except Exception as e:  # fmpy raises zipfile/lxml/plain exceptions for corrupt files
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise FMUError(f"{path}: not a readable FMU ({first})") from None


def check_platform(path: Path, md: ModelDescription) -> None:
    """FMUError unless the FMU carries a binary for this platform (or sources only)."""
    platforms = fmpy.supported_platforms(str(path))
    here = fmpy.platform if md.fmiVersion.startswith(("1", "2")) else fmpy.platform_tuple
    # fmpy lists FMI 3 binaries under FMI 2 style names too (x86_64-linux -> linux64)
    if fmpy.platform not in platforms and fmpy.platform_tuple not in platforms:
        raise FMUError(f"{path}: no binary for this platform ({here}); the FMU has "
                       f"{', '.join(p for p in platforms if p != 'c-code') or 'no binaries'}"
                       + (" and C sources (compile them with fmpy.util.compile_platform_binary)"
                          if "c-code" in platforms else ""))


def read_xml_root(path: Path):
    """The root element of an FMU's modelDescription.xml (file or unzipped directory), or None.

    For what fmpy does not parse (FMI 1.0 capability flags and DirectDependency)."""
    import zipfile
    from xml.etree import ElementTree as ET
    try:
        if path.is_dir():
            return ET.parse(path / "modelDescription.xml").getroot()
        with zipfile.ZipFile(path) as z:
            return ET.fromstring(z.read("modelDescription.xml"))
    except (OSError, KeyError, zipfile.BadZipFile, ET.ParseError):
        return None


def fmu_state_call(fmu, path: Path, what: str, *args):
    """``fmu.getFMUState()`` / ``setFMUState(s)`` / ``freeFMUState(s)`` with a one-line FMUError."""
    try:
        return getattr(fmu, f"{what}FMUState")(*args)
    except Exception as e:
        raise FMUError(f"{path}: {what}ting the FMU state failed ({e})") from None


def real_ports(md: ModelDescription, causality: str) -> tuple[list, tuple[Port, ...]]:
    vars_ = [v for v in md.modelVariables if v.causality == causality and v.type in _REAL_TYPES]
    ports = tuple(Port(v.name, v.unit or (v.declaredType.unit if v.declaredType is not None else "") or "",
                       float(v.start) if v.start not in (None, "") else 0.0, v.description or "")
                  for v in vars_)
    return vars_, ports


def feedthrough_of(md: ModelDescription, outputs: list, inputs: list,
                   path: str | Path | None = None) -> dict[str, tuple[str, ...]]:
    """Direct feedthrough from the ModelStructure; a missing dependency list means 'all inputs'.

    FMI 1.0 has no ModelStructure: there an output's ``DirectDependency`` element (read from the
    file at ``path``; fmpy does not parse it) lists the inputs, and its absence means all inputs.
    """
    input_names = tuple(v.name for v in inputs)
    deps: dict[str, tuple[str, ...]] = {}
    if md.fmiVersion == "1.0" and path is not None:
        direct = _fmi1_direct_dependencies(Path(path))
        for v in outputs:
            d = direct.get(v.name)
            deps[v.name] = input_names if d is None else tuple(n for n in d if n in input_names)
        return deps
    unknowns = {u.variable.name: u for u in md.outputs}
    for v in outputs:
        u = unknowns.get(v.name)
        if u is None or u.dependencies is None:
            deps[v.name] = input_names
        else:
            deps[v.name] = tuple(d.name for d in u.dependencies if d.name in input_names)
    return deps


def _fmi1_direct_dependencies(path: Path) -> dict[str, tuple[str, ...]]:
    """``{output: (input names)}`` for the FMI 1.0 outputs that declare a DirectDependency."""
    root = read_xml_root(path)
    if root is None:
        return {}
    out = {}
    for sv in root.iter("ScalarVariable"):
        dd = sv.find("DirectDependency")
        if dd is not None and sv.get("causality") == "output":
            out[sv.get("name")] = tuple((n.text or "").strip() for n in dd.findall("Name"))
    return out


def fmi2_callbacks(logger: Callable):
    """FMI 2.0 callback functions whose logger is ``logger(env, instance, status, category, message)``.

    The caller must keep the returned structure alive as long as the instance."""
    cb = fmpy.fmi2.fmi2CallbackFunctions()
    cb.logger = fmpy.fmi2.fmi2CallbackLoggerTYPE(logger)
    cb.allocateMemory = fmpy.fmi2.fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
    cb.freeMemory = fmpy.fmi2.fmi2CallbackFreeMemoryTYPE(fmpy.free)
    try:
        from fmpy.logging import addLoggerProxy
        addLoggerProxy(ctypes.byref(cb))
    except Exception:  # pragma: no cover - proxy only formats varargs messages
        pass
    return cb


def _instantiate2(slave: FMUSlave, fmu) -> None:
    slave._callbacks = fmi2_callbacks(slave._logger)
    fmu.instantiate(callbacks=slave._callbacks)


def _instantiate3(slave: FMUSlave, fmu) -> None:
    fmu.instantiate(logMessage=slave._logger3)


def _instantiate1(slave: FMUSlave, fmu) -> None:
    # FMI 1.0 passes the callback structure by value; the FMU copies it, the slave keeps the
    # ctypes function objects alive
    cb = fmpy.fmi1.fmi1CallbackFunctions()
    cb.logger = fmpy.fmi1.fmi1CallbackLoggerTYPE(slave._logger)
    cb.allocateMemory = fmpy.fmi1.fmi1CallbackAllocateMemoryTYPE(fmpy.calloc)
    cb.freeMemory = fmpy.fmi1.fmi1CallbackFreeMemoryTYPE(fmpy.free)
    cb.stepFinished = None
    slave._callbacks = cb
    fmu.instantiate(functions=cb)


def _initialize2(fmu, start_time: float, set_inputs: Callable[[], None]) -> None:
    fmu.setupExperiment(startTime=start_time)
    fmu.enterInitializationMode()
    set_inputs()
    fmu.exitInitializationMode()


def _initialize3(fmu, start_time: float, set_inputs: Callable[[], None]) -> None:
    fmu.enterInitializationMode(startTime=start_time)
    set_inputs()
    fmu.exitInitializationMode()


def _initialize1(fmu, start_time: float, set_inputs: Callable[[], None]) -> None:
    # FMI 1.0: inputs are set before the single fmiInitializeSlave call
    set_inputs()
    fmu.initialize(tStart=start_time)


@dataclass(frozen=True)
class _Api:
    """What differs between FMI versions for a co-simulation slave.

    ``set_real``, ``get_real`` and ``do_step`` are the keys of fmpy's function table; ``cdef``
    declares the three per-step C functions for cffi (see :func:`_hot_functions`), with
    ``{p}`` where FMI 1.0 puts the ``<modelIdentifier>_`` prefix, and ``c_names`` are their C
    names without it.
    """

    slave_class: Callable[..., Any]
    set_real: str
    get_real: str
    do_step: str
    cdef: str
    instantiate: Callable[[FMUSlave, Any], None]
    initialize: Callable[[Any, float, Callable[[], None]], None]
    c_names: tuple[str, str, str] | None = None   # default: the fmpy keys
    prefixed: bool = False           # FMI 1.0: C names carry the model identifier
    status_ok_max: int = 1           # OK or Warning
    counted: bool = False            # FMI 3 array functions take an extra nValues argument

    def c_functions(self, model_identifier: str) -> tuple[str, str, str]:
        """C names of (set real, get real, do step) in the FMU's library."""
        names = self.c_names or (self.set_real, self.get_real, self.do_step)
        prefix = f"{model_identifier}_" if self.prefixed else ""
        return tuple(prefix + n for n in names)


_API = {
    # fmiBoolean is a C char in FMI 1.0: 'unsigned char' makes cffi take an int for newStep
    "1": _Api(fmpy.fmi1.FMU1Slave, "fmi1SetReal", "fmi1GetReal", "fmi1DoStep", """
        int {p}fmiSetReal(void*, const unsigned int*, size_t, const double*);
        int {p}fmiGetReal(void*, const unsigned int*, size_t, double*);
        int {p}fmiDoStep(void*, double, double, unsigned char);""",
              _instantiate1, _initialize1, ("fmiSetReal", "fmiGetReal", "fmiDoStep"), prefixed=True),
    "2": _Api(fmpy.fmi2.FMU2Slave, "fmi2SetReal", "fmi2GetReal", "fmi2DoStep", """
        int fmi2SetReal(void*, const unsigned int*, size_t, const double*);
        int fmi2GetReal(void*, const unsigned int*, size_t, double*);
        int fmi2DoStep(void*, double, double, int);""", _instantiate2, _initialize2),
    "3": _Api(fmpy.fmi3.FMU3Slave, "fmi3SetFloat64", "fmi3GetFloat64", "fmi3DoStep", """
        int fmi3SetFloat64(void*, const uint32_t*, size_t, const double*, size_t);
        int fmi3GetFloat64(void*, const uint32_t*, size_t, double*, size_t);
        int fmi3DoStep(void*, double, double, bool, bool*, bool*, bool*, double*);""",
              _instantiate3, _initialize3, counted=True),
}

_FFI: dict[str, Any] = {}


def _hot_functions(api: _Api, library_path: str, model_identifier: str = ""):
    """The per-step FMI functions through cffi's ABI mode.

    Why not fmpy's ctypes functions: on the machines we measured, one ctypes foreign call costs
    1.3-1.8 us, a cffi ABI call about a third of that, and a co-simulation step needs three of
    them. cffi opens the library fmpy already loaded (same handle, same instance pointer).
    """
    import cffi
    cdef = api.cdef.format(p=f"{model_identifier}_" if api.prefixed else "")
    ffi = _FFI.get(cdef)
    if ffi is None:
        ffi = _FFI[cdef] = cffi.FFI()
        ffi.cdef(cdef)
    lib = ffi.dlopen(library_path)
    return ffi, lib


class FMUSlave(Slave):
    """A co-simulation FMU (FMI 1.0, 2.0 or 3.0) as a slave.

    Parameters
    ----------
    path : path-like
        The ``.fmu`` file.
    name : str
        Slave name used in connections (``"plant.u"``).
    parameters : mapping name -> value, optional
        Start values applied before initialisation at every :meth:`start` (parameters, initial
        states, input start values), by variable name.

    Raises
    ------
    FMUError
        Missing or corrupt file, no co-simulation interface, no binary for this platform, an
        unknown parameter name, or a status worse than Warning from any FMI call.
    """

    def __init__(self, path: str | Path, name: str = "plant", parameters: Mapping[str, float] | None = None):
        self.path = Path(path)
        self.name = name
        md = read_description(self.path)
        self.model_description = md
        major = md.fmiVersion.split(".")[0]
        if major not in _API:
            raise FMUError(f"{self.path}: FMI {md.fmiVersion} co-simulation is not supported here "
                           f"(supported: 1.0, 2.0, 3.0)")
        if md.coSimulation is None:
            raise FMUError(f"{self.path}: the FMU has no co-simulation interface "
                           f"(model exchange only)")
        check_platform(self.path, md)
        self._api = _API[major]
        self._vars = {v.name: v for v in md.modelVariables}
        in_vars, self.inputs = real_ports(md, "input")
        out_vars, self.outputs = real_ports(md, "output")
        self.feedthrough = feedthrough_of(md, out_vars, in_vars, self.path)
        vr_t = ctypes.c_uint32 if major == "3" else ctypes.c_uint
        self._in_vr = (vr_t * len(in_vars))(*[v.valueReference for v in in_vars])
        self._out_vr = (vr_t * len(out_vars))(*[v.valueReference for v in out_vars])
        self.parameters: dict[str, float] = {}
        self.set_parameters(parameters or {})
        self._unzipdir: str | None = None
        self._fmu = None
        self._initialised = False
        self._log: list[str] = []

    # -- configuration ---------------------------------------------------------------------------
    def set_parameters(self, values: Mapping[str, float]) -> None:
        """Set start values by name for the next :meth:`start` (checked against the FMU now)."""
        for k, v in values.items():
            var = self._vars.get(k)
            if var is None:
                raise FMUError(f"{self.path}: no variable named {k!r} to set")
            if var.causality not in ("parameter", "input") and var.initial not in ("exact", "approx", None):
                raise FMUError(f"{self.path}: variable {k!r} ({var.causality}) cannot be set")
            if var.causality == "output" or var.variability == "constant":
                raise FMUError(f"{self.path}: variable {k!r} is {var.causality or var.variability} and cannot be set")
            self.parameters[k] = v

    # -- life cycle -------------------------------------------------------------------------------
    def _instantiate(self) -> None:
        md = self.model_description
        if self._unzipdir is None:
            self._unzipdir = fmpy.extract(str(self.path))
        kw = dict(guid=md.guid, unzipDirectory=self._unzipdir,
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName=self.name)
        try:
            fmu = self._api.slave_class(**kw)
            self._api.instantiate(self, fmu)
        except OSError as e:
            raise FMUError(f"{self.path}: cannot load the FMU's binary ({e})") from None
        except Exception as e:
            raise FMUError(f"{self.path}: instantiation failed ({e}){self._last_log()}") from None
        self._fmu = fmu
        f = fmu._functions
        self._c = fmu.component
        self._set = f[self._api.set_real]
        self._get = f[self._api.get_real]
        self._do = f[self._api.do_step]
        self._ffi, self._lib = _hot_functions(self._api, fmu.dll._name, md.coSimulation.modelIdentifier)
        if hasattr(self, "u"):
            self._build_step()

    def _logger(self, env, instance, status, category, message):
        self._log.append(message.decode("utf-8", "replace") if isinstance(message, bytes) else str(message))
        del self._log[:-20]

    def _logger3(self, env, status, category, message):
        self._logger(env, None, status, category, message)

    def _last_log(self) -> str:
        return f": {self._log[-1]}" if self._log else ""

    def _fail(self, function: str, status: int, t: float | None = None) -> None:
        when = f" at t = {t:.4f} s" if t is not None else ""
        raise FMUError(f"{self.path}: {function} returned {_STATUS[status] if 0 <= status < 6 else status}"
                       f"{when}{self._last_log()}")

    def _build_step(self) -> None:
        # The hot path: a closure over locals (no attribute look-ups per step), three cffi calls.
        api = self._api
        ffi, lib = self._ffi, self._lib
        c = ffi.cast("void *", self._c if isinstance(self._c, int) else (self._c.value or 0))
        vr_t = "uint32_t *" if api.counted else "unsigned int *"
        in_vr = ffi.cast(vr_t, ctypes.addressof(self._in_vr))
        out_vr = ffi.cast(vr_t, ctypes.addressof(self._out_vr))
        u = ffi.cast("double *", ctypes.addressof(self.u)) if len(self.u) else ffi.NULL
        y = ffi.cast("double *", ctypes.addressof(self.y))
        self._keep = (self.u, self.y, self._in_vr, self._out_vr)   # the memory the pointers see
        c_names = api.c_functions(self.model_description.coSimulation.modelIdentifier)
        set_, get, do = (getattr(lib, n) for n in c_names)
        n_set, n_get, n_do = c_names     # for the error message only
        ni, no = len(self._in_vr), len(self._out_vr)
        fail = self._fail
        if api.counted:
            flags = ffi.new("bool[3]")
            last = ffi.new("double *")
            ev, term, early = flags, flags + 1, flags + 2
            self._flags = (flags, last)

            def step(t: float, dt: float) -> None:
                if ni:
                    s = set_(c, in_vr, ni, u, ni)
                    if s > 1:
                        fail("fmi3SetFloat64", s, t)
                s = do(c, t, dt, True, ev, term, early, last)
                if s > 1:
                    fail("fmi3DoStep", s, t)
                s = get(c, out_vr, no, y, no)
                if s > 1:
                    fail("fmi3GetFloat64", s, t)
        else:
            def step(t: float, dt: float) -> None:
                if ni:
                    s = set_(c, in_vr, ni, u)
                    if s > 1:
                        fail(n_set, s, t)
                s = do(c, t, dt, 1)
                if s > 1:
                    fail(n_do, s, t)
                s = get(c, out_vr, no, y)
                if s > 1:
                    fail(n_get, s, t)
        self.step = step          # instance attribute shadows the method: the master binds it once

    def bind(self, u, y) -> None:
        super().bind(u, y)
        if self._fmu is not None:
            self._build_step()

    def step(self, t: float, dt: float) -> None:  # replaced per instance by _build_step
        raise FMUError(f"{self.path}: step before start (the master starts every slave)")

    def _apply_start_values(self) -> None:
        fmu = self._fmu
        for k, v in self.parameters.items():
            var = self._vars[k]
            setter = _SETTERS.get((self._api is _API["3"], var.type))
            if setter is None:
                raise FMUError(f"{self.path}: cannot set {k!r} of type {var.type}")
            try:
                getattr(fmu, setter)([var.valueReference], [_CONVERT[var.type](v)])
            except Exception as e:
                raise FMUError(f"{self.path}: setting {k!r} = {v!r} failed ({e}){self._last_log()}") from None

    def start(self, start_time: float) -> None:
        """Instantiate (once), apply start values, initialise at ``start_time``, read outputs."""
        if self._fmu is None:
            self._instantiate()
        elif self._initialised:
            self.reset()
        fmu = self._fmu
        try:
            self._apply_start_values()
            self._api.initialize(fmu, start_time, self._set_inputs)
        except FMUError:
            raise
        except Exception as e:
            raise FMUError(f"{self.path}: initialisation failed ({e}){self._last_log()}") from None
        self._initialised = True
        self._read_outputs()

    def _set_inputs(self) -> None:
        ni = len(self._in_vr)
        if ni:
            args = (self._c, self._in_vr, ni, self.u) + ((ni,) if self._api.counted else ())
            s = self._set(*args)
            if s > 1:
                self._fail(self._api.set_real, s)

    def _read_outputs(self) -> None:
        no = len(self._out_vr)
        args = (self._c, self._out_vr, no, self.y) + ((no,) if self._api.counted else ())
        s = self._get(*args)
        if s > 1:
            self._fail(self._api.get_real, s)

    def reset(self) -> None:
        if self._fmu is not None and self._initialised:
            try:
                self._fmu.reset()
            except Exception as e:
                raise FMUError(f"{self.path}: reset failed ({e}){self._last_log()}") from None
            self._initialised = False

    def terminate(self) -> None:
        fmu, self._fmu = self._fmu, None
        if getattr(self, "_lib", None) is not None:
            self.step = FMUSlave.step.__get__(self)   # drop the closure holding the pointers
            self._ffi.dlclose(self._lib)
            self._lib = None
        if fmu is not None:
            try:
                if self._initialised:
                    fmu.terminate()
                fmu.freeInstance()
            except Exception:
                pass  # terminating a failed instance must not mask the original error
            self._initialised = False
        if self._unzipdir is not None:
            shutil.rmtree(self._unzipdir, ignore_errors=True)
            self._unzipdir = None

    def __del__(self):
        try:
            self.terminate()
        except Exception:
            pass

    # -- FMU state ---------------------------------------------------------------------------------
    def get_state(self):
        """An FMU state handle (fmi2GetFMUstate / fmi3GetFMUState); free it with :meth:`free_state`."""
        if not self.model_description.coSimulation.canGetAndSetFMUstate:
            raise FMUError(f"{self.path}: the FMU cannot get and set its state (canGetAndSetFMUstate is false)")
        return fmu_state_call(self._fmu, self.path, "get")

    def set_state(self, state) -> None:
        fmu_state_call(self._fmu, self.path, "set", state)
        self._read_outputs()

    def free_state(self, state) -> None:
        fmu_state_call(self._fmu, self.path, "free", state)

    # -- inquiry ------------------------------------------------------------------------------------
    def variable_names(self) -> list[str]:
        return list(self._vars)

    def get_value(self, name: str) -> float:
        """Current value of a real variable by name (slow path, for tests and inquiries)."""
        var = self._vars.get(name)
        if var is None:
            raise ConnectionError_(f"{self.path}: no variable named {name!r}")
        getter = "getFloat64" if self._api is _API["3"] else "getReal"
        return float(getattr(self._fmu, getter)([var.valueReference])[0])


_SETTERS = {
    (False, "Real"): "setReal", (False, "Integer"): "setInteger", (False, "Boolean"): "setBoolean",
    (False, "Enumeration"): "setInteger", (False, "String"): "setString",
    (True, "Float64"): "setFloat64", (True, "Float32"): "setFloat32", (True, "Int32"): "setInt32",
    (True, "Int64"): "setInt64", (True, "UInt32"): "setUInt32", (True, "UInt64"): "setUInt64",
    (True, "Int16"): "setInt16", (True, "Int8"): "setInt8", (True, "UInt16"): "setUInt16",
    (True, "UInt8"): "setUInt8", (True, "Boolean"): "setBoolean", (True, "Enumeration"): "setInt64",
    (True, "String"): "setString",
}


def _to_int(v) -> int:
    if isinstance(v, float) and not v.is_integer():
        raise ValueError(f"{v} is not an integer")
    return int(v)


_CONVERT: dict[str, Callable] = {
    "Real": float, "Float64": float, "Float32": float, "Boolean": bool, "String": str,
    **{t: _to_int for t in ("Integer", "Enumeration", "Int32", "Int64", "UInt32", "UInt64",
                            "Int16", "Int8", "UInt16", "UInt8")},
}
