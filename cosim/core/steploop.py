"""The compiled per-step loop: the master's steps in C when every slave is an FMU it can call.

The Python loop of :class:`cosim.core.master._Run` costs a few microseconds per step of Python
work per slave (the row copy, the connection copies, one closure call and three cffi calls per
FMU). When every slave of a run can hand the master its FMU's function pointers (an in-process
co-simulation FMU whose ports are all Float64, see :meth:`Slave.native_step`), possibly behind
an input stage of linear maps and latches, the master runs its rows through ``cosim_steploop``
in ``_steploop.c`` instead: the same operations in the same order, so the record is
bit-identical, without the interpreter between them. Any other run keeps the Python loop.

Why written by hand: no library provides an FMU stepping loop callable from Python that keeps
the master's bus (the FMUs read and write it in place; the record is copied from it).

Building: a wheel carries the library, compiled when the wheel was built (``setup.py``, into
``cosim/core/_native``). Elsewhere (a checkout, or a wheel from another source tree), the first
run that can use it compiles the C file with the system's C compiler (``$CC``, else ``cc``,
``gcc``, ``clang``) into a plain shared library (no Python headers, no setuptools at run time),
in the checkout's ``build/native`` folder or else ``$XDG_CACHE_HOME/vessel-cosim/native``. The
library is loaded with cffi's ABI mode, like the FMUs; its name carries a hash of the source and
the compiler flags, so that a changed file is rebuilt. Without a compiler (or on any build
error) the Python loop runs, and one INFO line says why.

Off switch: ``VESSEL_COSIM_STEPLOOP=0`` in the environment, or ``Master(..., compiled_loop=False)``.
"""
from __future__ import annotations

import ctypes
import logging
import os
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cosim.core import native

__all__ = ["NativeStep", "FMU", "TABLE", "ENV", "enabled", "load", "build", "CompiledLoop", "Failed", "Lockstep"]

log = logging.getLogger(__name__)

#: environment variable: "0" (or "off", "false", "no") turns the compiled loop off
ENV = "VESSEL_COSIM_STEPLOOP"

_SOURCE = Path(__file__).with_name("_steploop.c")
_PREBUILT = Path(__file__).with_name("_native")       # a wheel's copy (setup.py)

_CDEF = """
typedef struct {
    int64_t kind; int64_t multiple; double dt; const int64_t *copies; int64_t n_copies;
    const int64_t *latch_i; const int64_t *latch_p; double *held; int64_t n_latch;
    int64_t *count; int64_t stage_multiple;
    const int64_t *aff_i; const double *aff_a; const double *aff_b; int64_t n_aff;
    int64_t fmi; void *set; void *dostep; void *get; void *c;
    const void *in_vr; int64_t n_in_vr; int64_t n_in; double *u;
    const void *out_vr; int64_t n_out_vr; int64_t n_out; double *y;
    const void *pre_vr; int64_t n_pre_vr; int64_t n_pre; double *pre_y;
    bool *flags; double *last;
    const double *table; int64_t n_rows; double t_start; double sample_time;
} cosim_slave;
typedef struct { int64_t k; int64_t slave; int64_t call; int64_t status; } cosim_stop;
int64_t cosim_steploop(double *bus, int64_t width, double *rows, int64_t base, int64_t k0, int64_t k1,
                       double t0, double h, const int64_t *pre, int64_t n_pre,
                       const cosim_slave *slaves, int64_t n_slaves, cosim_stop *stop);
int64_t cosim_exit_guard(void (*report)(int));
int64_t cosim_lockstep(const cosim_slave *members, int64_t n, uint8_t *alive, double t,
                       int64_t *call, int64_t *status, const double *ucols, double *ycols, int64_t ld);
"""

#: ``raise_stop(call, status, t, dt)``: raise the error the slave's Python step raises when its
#: call ``call`` (0 set, 1 doStep, 2 get, 3 FMI 3.0 terminateSimulation) returned ``status``
RaiseStop = Callable[[int, int, float, float], None]


#: NativeStep.kind: an FMU's three calls, or a table source's row copy
FMU, TABLE = 0, 1


@dataclass(frozen=True)
class NativeStep:
    """What the compiled loop needs to step one slave: an FMU's calls and its input stage, or a
    table source's samples.

    Addresses are plain integers (``ffi.cast("uintptr_t", p)``, ``ctypes.addressof``); the
    memory behind them is the slave's for as long as its step closure lives (``keep`` holds what
    must stay alive).

    Attributes
    ----------
    kind : int
        :data:`FMU` or :data:`TABLE`.
    fmi : int
        FMI major version (the calling convention of the three functions).
    set, dostep, get : int
        The FMU's SetReal/SetFloat64, DoStep, GetReal/GetFloat64.
    component : int
        The instance pointer.
    in_vr, n_in_vr, n_in, u : int
        Input value references, their number, the number of values, the input buffer.
    out_vr, n_out_vr, n_out, y : int
        The same for the outputs read after doStep (a table source: ``n_out`` and ``y`` only).
    pre_vr, n_pre_vr, n_pre, pre_y : int
        The outputs read before doStep, after the inputs are set (feedthrough outputs the FMU
        computes on get, :mod:`cosim.fmi.output_timing`); ``n_pre = 0``: none.
    flags, last : int
        FMI 3.0's doStep flags (bool[3]) and lastSuccessfulTime (double); 0 otherwise.
    raise_stop : callable
        Raises the error of a failed call, exactly as the slave's Python step does.
    affine : tuple of (input index, a, b)
        ``u[i] = a * u[i] + b`` before the step (an input stage's linear maps).
    latches : tuple of (input index, period)
        The stage's latches, with ``held`` (a double per latch) and ``count`` (the stage's step
        counter, int64) as addresses of the stage's own state, and ``stage_multiple``.
    table, n_rows, t_start, sample_time
        A table source's samples (row-major doubles, ``n_rows`` x ``n_out``), its start time
        and sample time (s).
    """

    kind: int = FMU
    fmi: int = 0
    set: int = 0
    dostep: int = 0
    get: int = 0
    component: int = 0
    in_vr: int = 0
    n_in_vr: int = 0
    n_in: int = 0
    u: int = 0
    out_vr: int = 0
    n_out_vr: int = 0
    n_out: int = 0
    y: int = 0
    pre_vr: int = 0
    n_pre_vr: int = 0
    n_pre: int = 0
    pre_y: int = 0
    flags: int = 0
    last: int = 0
    raise_stop: RaiseStop | None = None
    keep: tuple[Any, ...] = ()
    affine: tuple[tuple[int, float, float], ...] = ()
    latches: tuple[tuple[int, int], ...] = ()
    held: int = 0
    count: int = 0
    stage_multiple: int = 1
    table: int = 0
    n_rows: int = 0
    t_start: float = 0.0
    sample_time: float = 1.0


def enabled() -> bool:
    """False when the environment turns the compiled loop off."""
    return os.environ.get(ENV, "").strip().lower() not in ("0", "off", "false", "no")


# -- building and loading ------------------------------------------------------------------------
_LOCK = threading.Lock()
_LOADED: dict[str, Any] = {}          # "lib" -> (ffi, lib), or "error" -> the reason it is off


def build(out_dir: Path | None = None) -> Path:
    """Compile ``_steploop.c`` (if its current library is not there yet); the library's path
    (:func:`cosim.core.native.compile_library`; a wheel's prebuilt copy first).

    Raises OSError/RuntimeError with the reason when it cannot be built."""
    return native.compile_library("steploop", [_SOURCE], out_dir, prebuilt=_PREBUILT)


def load() -> tuple[Any, Any] | None:
    """``(ffi, lib)`` of the compiled loop, building it once per process; None when unavailable."""
    with _LOCK:
        if "lib" in _LOADED:
            return _LOADED["lib"]
        if "error" in _LOADED:
            return None
        try:
            import cffi
            path = build()
            ffi = cffi.FFI()
            ffi.cdef(_CDEF)
            lib = ffi.dlopen(str(path))
        except Exception as e:   # noqa: BLE001 - any failure means: the Python loop runs
            _LOADED["error"] = str(e)
            log.info("the compiled stepping loop is unavailable (%s); the master steps in Python", e)
            return None
        _LOADED["lib"] = (ffi, lib)
        log.debug("compiled stepping loop: %s", path)
        return _LOADED["lib"]


def _fill(ffi: Any, s: Any, nat: NativeStep, m: int, dt: float, copies: Any, n_copies: int,
          ints: Callable[[Sequence[int]], Any], doubles: Callable[[Sequence[float]], Any]) -> None:
    """One ``cosim_slave`` from a :class:`NativeStep` (``ints``/``doubles`` keep their arrays alive)."""
    def ptr(ctype: str, addr: int) -> Any:
        return ffi.cast(ctype, addr)

    s.kind, s.multiple, s.dt = nat.kind, m, dt
    s.copies, s.n_copies = copies, n_copies
    s.latch_i, s.latch_p = ints([i for i, _ in nat.latches]), ints([p for _, p in nat.latches])
    s.n_latch = len(nat.latches)
    s.held = ptr("double *", nat.held)
    s.count = ptr("int64_t *", nat.count) if nat.latches else ffi.NULL
    s.stage_multiple = nat.stage_multiple
    s.aff_i = ints([i for i, _, _ in nat.affine])
    s.aff_a = doubles([a for _, a, _ in nat.affine])
    s.aff_b = doubles([b for _, _, b in nat.affine])
    s.n_aff = len(nat.affine)
    s.fmi = nat.fmi
    s.set, s.dostep, s.get = ptr("void *", nat.set), ptr("void *", nat.dostep), ptr("void *", nat.get)
    s.c = ptr("void *", nat.component)
    s.in_vr, s.n_in_vr, s.n_in = ptr("void *", nat.in_vr), nat.n_in_vr, nat.n_in
    s.u = ptr("double *", nat.u)
    s.out_vr, s.n_out_vr, s.n_out = ptr("void *", nat.out_vr), nat.n_out_vr, nat.n_out
    s.y = ptr("double *", nat.y)
    s.pre_vr, s.n_pre_vr, s.n_pre = ptr("void *", nat.pre_vr), nat.n_pre_vr, nat.n_pre
    s.pre_y = ptr("double *", nat.pre_y)
    s.flags, s.last = ptr("bool *", nat.flags), ptr("double *", nat.last)
    s.table, s.n_rows = ptr("double *", nat.table), nat.n_rows
    s.t_start, s.sample_time = nat.t_start, nat.sample_time


def _c_arrays(ffi: Any, keep: list[Any]) -> tuple[Callable[[Sequence[int]], Any], Callable[[Sequence[float]], Any]]:
    """(ints, doubles): C arrays of int64 and double from Python values (a one-element array for an
    empty list), each kept alive in ``keep`` for as long as the loop that points at them."""
    def ints(values: Sequence[int]) -> Any:
        arr = ffi.new("int64_t[]", list(values) or [0])
        keep.append(arr)
        return arr

    def doubles(values: Sequence[float]) -> Any:
        arr = ffi.new("double[]", list(values) or [0.0])
        keep.append(arr)
        return arr
    return ints, doubles


# -- one run ------------------------------------------------------------------------------------
class CompiledLoop:
    """The C structures of one run: the slaves in stepping order, their copies, the 'pre' copies.

    Parameters
    ----------
    bus : ctypes double array
        The master's bus.
    width : int
        The record row length (the bus's output region, at least 1).
    pre : pairs (dst, src)
        Copies at the start of every step.
    steps : sequence of (NativeStep, multiple, copies, dt)
        The slaves in stepping order.
    """

    def __init__(self, ffi: Any, lib: Any, bus: ctypes.Array, width: int, pre: Sequence[tuple[int, int]],
                 steps: Sequence[tuple[NativeStep, int, Sequence[tuple[int, int]], float]]):
        self.ffi, self.lib = ffi, lib
        self.natives = [st[0] for st in steps]
        keep: list[Any] = []
        ints, doubles = _c_arrays(ffi, keep)

        self.bus = ffi.cast("double *", ctypes.addressof(bus))
        self.width = width
        self.pre = ints([v for pair in pre for v in pair])
        self.n_pre = len(pre)
        self.slaves = ffi.new("cosim_slave[]", max(len(steps), 1))
        for j, (nat, m, copies, dt) in enumerate(steps):
            _fill(ffi, self.slaves[j], nat, m, dt, ints([v for pair in copies for v in pair]), len(copies), ints, doubles)
        self.n_slaves = len(steps)
        self.dts = [st[3] for st in steps]
        self.stop = ffi.new("cosim_stop *")
        self._keep = keep
        self._call = lib.cosim_steploop

    def rows(self, rows_addr: int) -> Any:
        """The chunk at ``rows_addr`` as the pointer :meth:`run` takes (cast once, for a caller that
        steps into the same rows again and again)."""
        return self.ffi.cast("double *", rows_addr)

    def run(self, rows_addr: Any, base: int, k0: int, k1: int, t0: float, h: float) -> None:
        """Rows k0 .. k1-1 (of the chunk at ``rows_addr``, an address or a :meth:`rows` pointer,
        whose first row is ``base``).

        A failed call raises what the slave's Python step raises, as ``(error, k)`` through
        :class:`Failed`."""
        rows = self.ffi.cast("double *", rows_addr) if isinstance(rows_addr, int) else rows_addr
        if self._call(self.bus, self.width, rows, base, k0, k1, t0, h,
                      self.pre, self.n_pre, self.slaves, self.n_slaves, self.stop):
            st = self.stop
            k, j = int(st.k), int(st.slave)
            t = t0 + k * h
            raise_stop = self.natives[j].raise_stop
            try:
                if raise_stop is not None:
                    raise_stop(int(st.call), int(st.status), t, self.dts[j])
            except Exception as err:
                raise Failed(err, k) from err
            raise Failed(RuntimeError(f"the compiled loop stopped at step {k} but slave {j} raised nothing"), k)


class Failed(Exception):
    """Internal: the compiled loop stopped at step ``k`` with the slave's error ``err``."""

    def __init__(self, err: Exception, k: int):
        super().__init__(str(err))
        self.err, self.k = err, k


# -- a lockstep batch -----------------------------------------------------------------------------
class Lockstep:
    """The C structures of a lockstep batch: N instances of one FMU stepped by one call per step.

    The batch (:mod:`cosim.loop.lockstep`) keeps the members' inputs and outputs as column-major
    arrays, shape (N, n_in) and (N, n_out) in Fortran order (a column is contiguous: numpy works on
    whole columns); :meth:`step` makes every live member's three calls from t to t + dt in
    ``cosim_lockstep`` (``_steploop.c``), in member order, copying its inputs into its FMU's
    buffers before and its outputs out after. Nothing is allocated per step.

    Parameters
    ----------
    natives : sequence of NativeStep
        The members, all FMUs (kind :data:`FMU`) without an input stage.
    dt : float
        The step, s.
    alive : numpy uint8 array (N,)
        1 for a member that is stepped; ``cosim_lockstep`` clears a member whose call fails.
    """

    def __init__(self, ffi: Any, lib: Any, natives: Sequence[NativeStep], dt: float, alive: Any):
        import numpy as np
        if any(nat.kind != FMU or nat.affine or nat.latches for nat in natives):
            raise ValueError("a lockstep batch steps FMUs without input stages only")
        if any(nat.n_pre for nat in natives):
            raise ValueError("a lockstep batch steps FMUs whose outputs are all read after the step only")
        if alive.dtype != np.uint8 or alive.shape != (len(natives),) or not alive.flags.c_contiguous:
            raise ValueError("alive must be a contiguous uint8 array with one entry per member")
        self.ffi, self.lib = ffi, lib
        self.natives = list(natives)
        keep: list[Any] = []
        ints, doubles = _c_arrays(ffi, keep)

        n = len(natives)
        self.members = ffi.new("cosim_slave[]", max(n, 1))
        none = ints(())
        for j, nat in enumerate(natives):
            _fill(ffi, self.members[j], nat, 1, dt, none, 0, ints, doubles)
        self.n = n
        self.alive = alive
        self.calls = np.zeros(max(n, 1), dtype=np.int64)
        self.statuses = np.zeros(max(n, 1), dtype=np.int64)
        self._alive_p = ffi.cast("uint8_t *", alive.ctypes.data)
        self._calls_p = ffi.cast("int64_t *", self.calls.ctypes.data)
        self._status_p = ffi.cast("int64_t *", self.statuses.ctypes.data)
        self._keep = keep
        self._call = lib.cosim_lockstep
        self._u = self._y = ffi.NULL
        self._ld = 0
        self._arrays: tuple[Any, ...] = ()

    def use(self, n: int, inputs: Any, outputs: Any) -> None:
        """Step the first ``n`` members with these column-major input and output arrays."""
        if n > len(self.natives) or inputs.shape[0] != n or outputs.shape[0] != n or \
                not (inputs.flags.f_contiguous and outputs.flags.f_contiguous):
            raise ValueError("the lockstep arrays must be Fortran-ordered with one row per member")
        if inputs.shape[1] < max((nat.n_in for nat in self.natives[:n]), default=0) or \
                outputs.shape[1] < max((nat.n_out for nat in self.natives[:n]), default=0):
            raise ValueError("the lockstep arrays have fewer columns than the FMU has ports")
        self.n = n
        self._arrays = (inputs, outputs)
        self._u = self.ffi.cast("double *", inputs.ctypes.data)
        self._y = self.ffi.cast("double *", outputs.ctypes.data)
        self._ld = n

    def step(self, t: float) -> int:
        """Step every live member from t; the number of members whose call failed (0 normally)."""
        return self._call(self.members, self.n, self._alive_p, t, self._calls_p, self._status_p,
                          self._u, self._y, self._ld)

    def raise_failure(self, j: int, t: float, dt: float) -> None:
        """Raise the error member ``j``'s own Python step raises for its failed call."""
        raise_stop = self.natives[j].raise_stop
        if raise_stop is not None:
            raise_stop(int(self.calls[j]), int(self.statuses[j]), t, dt)
        raise RuntimeError(f"lockstep member {j} stopped at t = {t} s but raised nothing")
