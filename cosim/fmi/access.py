"""Typed value access to an FMU instance: each port type through its own FMI function.

The per-step calls go through cffi's ABI mode on the library fmpy loaded (same handle, same
instance pointer). Why cffi rather than fmpy's ctypes functions: on the machines we measured one
ctypes foreign call costs 1.3-1.8 us, a cffi ABI call about a third of that.

:func:`reader` and :func:`writer` build, for one type group of ports (see
:mod:`cosim.fmi.variables`), a closure ``f(t)`` that moves the group's values between the FMU and
the slave's bus buffers with one FMI call, checking its status:

* Float64: the FMU reads from / writes into the bus itself (no copy);
* the other types a double holds exactly (Float32, 8-32-bit integers, Boolean, Enumeration): a
  typed C buffer and one numpy converting copy to or from the group's bus slots;
* Int64, UInt64, String, Binary: a typed C buffer and the object bus (Python ``int``, ``str``,
  ``bytes``).

The table :data:`C_TYPES` says which C type and function serve each port type in FMI 1.0, 2.0
and 3.0 (FMI 1.0 prefixes every name with the model identifier).
"""
from __future__ import annotations

import ctypes
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

__all__ = ["C_TYPES", "Access", "reader", "writer"]

#: (FMI major version, port type) -> (C element type, FMI function suffix)
C_TYPES: dict[tuple[int, str], tuple[str, str]] = {
    **{(v, "Float64"): ("double", "Real") for v in (1, 2)},
    **{(v, "Int32"): ("int", "Integer") for v in (1, 2)},
    **{(v, "Enumeration"): ("int", "Integer") for v in (1, 2)},
    **{(v, "String"): ("const char*", "String") for v in (1, 2)},
    (1, "Boolean"): ("unsigned char", "Boolean"),    # fmiBoolean is a C char
    (2, "Boolean"): ("int", "Boolean"),              # fmi2Boolean is an int
    (3, "Float64"): ("double", "Float64"), (3, "Float32"): ("float", "Float32"),
    (3, "Int8"): ("int8_t", "Int8"), (3, "UInt8"): ("uint8_t", "UInt8"),
    (3, "Int16"): ("int16_t", "Int16"), (3, "UInt16"): ("uint16_t", "UInt16"),
    (3, "Int32"): ("int32_t", "Int32"), (3, "UInt32"): ("uint32_t", "UInt32"),
    (3, "Int64"): ("int64_t", "Int64"), (3, "UInt64"): ("uint64_t", "UInt64"),
    (3, "Enumeration"): ("int64_t", "Int64"),        # FMI 3.0 enumerations are Int64 values
    (3, "Boolean"): ("bool", "Boolean"), (3, "String"): ("const char*", "String"),
    (3, "Binary"): ("const uint8_t*", "Binary"),
}

_NP = {"double": np.float64, "float": np.float32, "int": np.intc, "unsigned char": np.uint8,
       "bool": np.bool_, "int8_t": np.int8, "uint8_t": np.uint8, "int16_t": np.int16,
       "uint16_t": np.uint16, "int32_t": np.int32, "uint32_t": np.uint32, "int64_t": np.int64,
       "uint64_t": np.uint64}

_PREFIX = {1: "fmi", 2: "fmi2", 3: "fmi3"}


def _cdef(version: int, prefix: str) -> str:
    vr = "uint32_t" if version == 3 else "unsigned int"
    count = ", size_t" if version == 3 else ""
    lines = []
    for (v, _t), (ctype, fn) in C_TYPES.items():
        if v != version or fn == "Binary":
            continue
        line_get = f"int {prefix}{_PREFIX[v]}Get{fn}(void*, const {vr}*, size_t, {ctype}*{count});"
        const = "const char* const*" if ctype == "const char*" else f"const {ctype}*"
        line_set = f"int {prefix}{_PREFIX[v]}Set{fn}(void*, const {vr}*, size_t, {const}{count});"
        for ln in (line_get, line_set):
            if ln not in lines:
                lines.append(ln)
    if version == 3:
        lines += ["int fmi3GetBinary(void*, const uint32_t*, size_t, size_t*, const uint8_t**, size_t);",
                  "int fmi3SetBinary(void*, const uint32_t*, size_t, const size_t*, const uint8_t* const*, size_t);",
                  "int fmi3DoStep(void*, double, double, bool, bool*, bool*, bool*, double*);"]
    elif version == 2:
        lines.append("int fmi2DoStep(void*, double, double, int);")
    else:
        # fmiBoolean is a C char: 'unsigned char' makes cffi take an int for newStep
        lines.append(f"int {prefix}fmiDoStep(void*, double, double, unsigned char);")
    return "\n".join(lines)


_FFI: dict[str, Any] = {}


class Access:
    """The cffi view of one loaded FMU library and instance.

    Parameters
    ----------
    version : int
        FMI major version (1, 2, 3).
    library_path : str
        The shared library fmpy loaded.
    component : int or ctypes pointer
        The instance pointer.
    model_identifier : str
        FMI 1.0's function-name prefix.
    fail : callable
        ``fail(function, status, t)`` raises the FMUError for a failed call.
    """

    def __init__(self, version: int, library_path: str, component: Any, model_identifier: str,
                 fail: Callable[[str, int, float | None], None]):
        import cffi
        self.version = version
        self.prefix = f"{model_identifier}_" if version == 1 else ""
        cdef = _cdef(version, self.prefix)
        ffi = _FFI.get(cdef)
        if ffi is None:
            ffi = _FFI[cdef] = cffi.FFI()
            ffi.cdef(cdef)
        self.ffi = ffi
        self.lib = ffi.dlopen(library_path)
        c = component if isinstance(component, int) else (component.value or 0)
        self.c = ffi.cast("void *", c)
        self.fail = fail
        self.counted = version == 3           # FMI 3 array functions take an extra nValues
        self._keep: list[Any] = []            # memory the cffi pointers see

    def function(self, kind: str, ptype: str) -> tuple[Any, str]:
        """The cffi function ``Get``/``Set`` for a port type, and its FMI name."""
        fn = C_TYPES[(self.version, ptype)][1]
        name = f"{_PREFIX[self.version]}{kind}{fn}"
        return getattr(self.lib, self.prefix + name), name

    def do_step(self) -> tuple[Any, str]:
        name = f"{_PREFIX[self.version]}DoStep"
        return getattr(self.lib, self.prefix + name), name

    def vrs(self, vrs: Sequence[int]) -> Any:
        t = "uint32_t[]" if self.version == 3 else "unsigned int[]"
        buf = self.ffi.new(t, list(vrs) or [0])
        self._keep.append(buf)
        return buf

    def pointer(self, arr: ctypes.Array, offset: int, ctype: str = "double") -> Any:
        """A cffi pointer to element ``offset`` of a ctypes array (the bus)."""
        return self.ffi.cast(f"{ctype} *", ctypes.addressof(arr) + offset * ctypes.sizeof(ctypes.c_double))

    def close(self) -> None:
        self._keep.clear()
        lib, self.lib = self.lib, None
        if lib is not None:
            self.ffi.dlclose(lib)


def _args(a: Access, vrs: Sequence[int], n: int) -> tuple[Any, int, int]:
    return a.vrs(vrs), len(vrs), n


def reader(a: Access, ptype: str, vrs: Sequence[int], n: int, y: ctypes.Array, sy: np.ndarray | None,
           first: int) -> Callable[[float | None], None]:
    """``f(t)``: read a type group (``vrs``, ``n`` values in all) into ports first .. first+n-1."""
    c, fail, counted = a.c, a.fail, a.counted
    get, name = a.function("Get", ptype)
    vr, nvr, nv = _args(a, vrs, n)
    ctype = C_TYPES[(a.version, ptype)][0]
    if ptype == "Float64":
        dst = a.pointer(y, first)
        if counted:
            def read1(t: float | None = None) -> None:
                s = get(c, vr, nvr, dst, nv)
                if s > 1:
                    fail(name, s, t)
            return read1

        def read2(t: float | None = None) -> None:
            s = get(c, vr, nvr, dst)
            if s > 1:
                fail(name, s, t)
        return read2
    extra = (nv,) if counted else ()
    if ptype == "Binary":
        sizes = a.ffi.new("size_t[]", nv)
        ptrs = a.ffi.new("const uint8_t*[]", nv)
        a._keep += [sizes, ptrs]
        ffi = a.ffi

        def read3(t: float | None = None) -> None:
            s = get(c, vr, nvr, sizes, ptrs, nv)
            if s > 1:
                fail(name, s, t)
            for i in range(nv):
                sy[first + i] = bytes(ffi.buffer(ptrs[i], sizes[i])) if ptrs[i] != ffi.NULL else b""  # type: ignore[index]
        return read3
    buf = a.ffi.new(f"{ctype}[]", nv)
    a._keep.append(buf)
    if ptype == "String":
        ffi = a.ffi

        def read4(t: float | None = None) -> None:
            s = get(c, vr, nvr, buf, *extra)
            if s > 1:
                fail(name, s, t)
            for i in range(nv):
                sy[first + i] = ffi.string(buf[i]).decode("utf-8", "replace") if buf[i] != ffi.NULL else ""  # type: ignore[index]
        return read4
    view: np.ndarray = np.frombuffer(a.ffi.buffer(buf), dtype=_NP[ctype], count=nv)
    if sy is not None and ptype in ("Int64", "UInt64"):
        def read5(t: float | None = None) -> None:
            s = get(c, vr, nvr, buf, *extra)
            if s > 1:
                fail(name, s, t)
            sy[first:first + nv] = view.tolist()
        return read5
    yv = np.ctypeslib.as_array(y)[first:first + nv]

    def read6(t: float | None = None) -> None:
        s = get(c, vr, nvr, buf, *extra)
        if s > 1:
            fail(name, s, t)
        yv[...] = view
    return read6


def writer(a: Access, ptype: str, vrs: Sequence[int], n: int, u: ctypes.Array, su: np.ndarray | None,
           first: int) -> Callable[[float | None], None]:
    """``f(t)``: write ports first .. first+n-1 (one type group) into the FMU."""
    c, fail, counted = a.c, a.fail, a.counted
    set_, name = a.function("Set", ptype)
    vr, nvr, nv = _args(a, vrs, n)
    ctype = C_TYPES[(a.version, ptype)][0]
    if ptype == "Float64":
        src = a.pointer(u, first)
        if counted:
            def write1(t: float | None = None) -> None:
                s = set_(c, vr, nvr, src, nv)
                if s > 1:
                    fail(name, s, t)
            return write1

        def write2(t: float | None = None) -> None:
            s = set_(c, vr, nvr, src)
            if s > 1:
                fail(name, s, t)
        return write2
    extra = (nv,) if counted else ()
    ffi = a.ffi
    if ptype in ("String", "Binary"):
        ptrs = ffi.new(f"{ctype}[]", nv)
        sizes = ffi.new("size_t[]", nv)
        a._keep += [ptrs, sizes]
        held: list[Any] = []

        def write3(t: float | None = None) -> None:
            held.clear()
            for i in range(nv):
                v = su[first + i]                                     # type: ignore[index]
                data = v.encode("utf-8") if isinstance(v, str) else bytes(v if v is not None else b"")
                mem = ffi.new("char[]", data + b"\0") if ptype == "String" else ffi.new("uint8_t[]", data or b"\0")
                held.append(mem)
                ptrs[i] = ffi.cast(ctype, mem)
                sizes[i] = len(data)
            s = set_(c, vr, nvr, sizes, ptrs, nv) if ptype == "Binary" else set_(c, vr, nvr, ptrs, *extra)
            if s > 1:
                fail(name, s, t)
        return write3
    buf = ffi.new(f"{ctype}[]", nv)
    a._keep.append(buf)
    view: np.ndarray = np.frombuffer(ffi.buffer(buf), dtype=_NP[ctype], count=nv)
    if su is not None and ptype in ("Int64", "UInt64"):
        def write4(t: float | None = None) -> None:
            view[...] = [int(v) if v is not None else 0 for v in su[first:first + nv]]
            s = set_(c, vr, nvr, buf, *extra)
            if s > 1:
                fail(name, s, t)
        return write4
    uv = np.ctypeslib.as_array(u)[first:first + nv]

    def write5(t: float | None = None) -> None:
        view[...] = uv
        s = set_(c, vr, nvr, buf, *extra)
        if s > 1:
            fail(name, s, t)
    return write5
