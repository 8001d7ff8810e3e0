"""Running OSP's libcosim (libcosimpy) and reading what it recorded, in our recording convention.

Shared by the independent-master check (:mod:`cosim.studies.systems.independent_master`), the system
tests and ``benchmarks/bench_system.py``. libcosim's time-series observer stores, for each
simulator and each step that simulator *completes*, the values after that step: a component
with a step multiple m has a sample every m steps; a feedthrough output in the sample of step n
is the one computed at step n - 1. :func:`observed` maps that onto our master's rows (row k =
values valid at t_k; feedthrough outputs computed at t_k), leaving NaN where libcosim has no
sample.

libcosimpy 0.0.6 quirks worked around: ``CosimExecution.step`` calls the wrong C function, so
runs use ``simulate_until``; ``CosimObserver.time_series_real_samples`` drops a sample whenever
step 0 is included, so samples are read with ``cosim_observer_slave_get_real_samples`` directly.
"""
from __future__ import annotations

import ctypes
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd

from cosim.core.errors import CosimError

NS = 1_000_000_000          # libcosim's time unit is the nanosecond


def api() -> SimpleNamespace:
    """libcosimpy's classes and C entry points (CosimError when libcosimpy is missing)."""
    try:
        from libcosimpy._internal import get_last_error_message, libcosimc
        from libcosimpy.CosimEnums import CosimVariableType
        from libcosimpy.CosimExecution import CosimExecution
        from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
        from libcosimpy.CosimObserver import CosimObserver
        from libcosimpy.CosimSlave import CosimLocalSlave
    except ImportError as e:
        raise CosimError(f"running libcosim needs libcosimpy (pip install libcosimpy): {e}") from None
    return SimpleNamespace(Execution=CosimExecution, LocalSlave=CosimLocalSlave, Observer=CosimObserver,
                           VarType=CosimVariableType, LogLevel=CosimLogLevel, log_level=log_output_level,
                           last_error=get_last_error_message, c=libcosimc)


def step_ns(step: float) -> int:
    """``step`` in whole nanoseconds (CosimError if it is not one)."""
    ns = int(round(step * NS))
    if ns < 1 or abs(ns - step * NS) > 1e-3:
        raise CosimError(f"libcosim needs a step of whole nanoseconds, got {step!r} s")
    return ns


@dataclass
class Recording:
    """What a libcosim run recorded.

    ``samples[column] = (steps, values)``: the step numbers of the samples and the values after
    them. ``done`` is the number of steps completed, ``seconds`` the wall time of
    ``simulate_until``, ``message`` libcosim's last error when it stopped early.
    """

    samples: dict[str, tuple[np.ndarray, np.ndarray]]
    done: int
    seconds: float
    message: str = ""


def variable_refs(lc: SimpleNamespace, ex, name: str) -> tuple[int, dict[str, int]]:
    """(slave index, {variable name: value reference}) of instance ``name`` in execution ``ex``."""
    i = ex.slave_index_from_instance_name(name)
    if i is None or i < 0:
        raise CosimError(f"libcosim has no slave named {name!r}: {lc.last_error()}")
    return i, {v.name.decode(): v.reference for v in ex.slave_variables(i)}


def record(lc: SimpleNamespace, ex, columns: Sequence[str], n_steps: int, step: float,
           index: dict[str, int] | None = None, refs: dict[str, dict[str, int]] | None = None) -> Recording:
    """Observe the real signals ``columns`` (``"slave.variable"``) and run ``n_steps`` steps of ``step`` s."""
    index, refs = dict(index or {}), dict(refs or {})
    for c in columns:
        s = c.split(".", 1)[0]
        if s not in index:
            index[s], refs[s] = variable_refs(lc, ex, s)
    observer = lc.Observer.create_time_series(buffer_size=n_steps + 2)
    ex.add_observer(observer)
    for c in columns:
        s, p = c.split(".", 1)
        if p not in refs[s]:
            raise CosimError(f"libcosim: slave {s!r} has no variable {p!r}")
        observer.start_time_series(index[s], refs[s][p], lc.VarType.REAL)
    h_ns = step_ns(step)
    t = time.perf_counter()
    ok = ex.simulate_until(n_steps * h_ns)
    seconds = time.perf_counter() - t
    message = "" if ok else lc.last_error()
    done = int(ex.status().current_time // h_ns)
    get = lc.c().cosim_observer_slave_get_real_samples
    get.restype = ctypes.c_int64
    samples = {}
    for c in columns:
        s, p = c.split(".", 1)
        vals = (ctypes.c_double * (done + 1))()
        steps = (ctypes.c_int64 * (done + 1))()
        times = (ctypes.c_int64 * (done + 1))()
        got = get(observer.ptr(), ctypes.c_int(index[s]), ctypes.c_uint32(refs[s][p]), ctypes.c_int64(0),
                  ctypes.c_size_t(done + 1), vals, steps, times)
        if got < 0:
            raise CosimError(f"libcosim's observer returned no samples of {c}: {lc.last_error()}")
        # ctypes arrays export the buffer protocol (numpy's stubs list only bytes-like types)
        samples[c] = (np.frombuffer(memoryview(steps), dtype=np.int64)[:got].copy(),
                      np.frombuffer(memoryview(vals), dtype=np.float64)[:got].copy())
    del observer
    return Recording(samples, done, seconds, message)


def observed(rec: Recording, step: float, feedthrough: Iterable[str] = (), start_time: float = 0.0) -> pd.DataFrame:
    """The recording as our master's rows 0..done (NaN where libcosim has no sample).

    ``feedthrough`` columns are shifted up one step (libcosim's sample n holds the value computed
    at step n - 1, our row n - 1 does); their last row holds the previous value, as our master does.
    """
    n = rec.done + 1
    ft = set(feedthrough)
    cols = {}
    for c, (steps, vals) in rec.samples.items():
        col = np.full(n, np.nan)
        keep = steps < n
        rows = steps[keep] - (1 if c in ft else 0)
        ok = rows >= 0
        col[rows[ok]] = vals[keep][ok]
        if c in ft and n > 1:
            col[-1] = col[-2]
        cols[c] = col
    return pd.DataFrame(cols, index=pd.Index(start_time + np.arange(n) * step, name="time"))


def run_file(path: str | Path, columns: Sequence[str], stop: float, step: float, *, osp: bool = False,
             feedthrough: Iterable[str] = (), log_level: str = "ERROR", ssp_step: bool = False) -> tuple[pd.DataFrame, Recording]:
    """Load a system file in libcosim (``from_ssp_file`` or ``from_osp_config_file``) and run it.

    ``ssp_step``: pass ``step`` to ``from_ssp_file`` (overriding the file's algorithm).
    Returns the observed rows (:func:`observed`) and the raw recording.
    """
    lc = api()
    lc.log_level(getattr(lc.LogLevel, log_level))
    try:       # libcosimpy asserts that the execution was created
        if osp:
            ex = lc.Execution.from_osp_config_file(str(path))
        else:
            ex = lc.Execution.from_ssp_file(str(path), step_size=step_ns(step) if ssp_step else None)
    except AssertionError:
        raise CosimError(f"libcosim cannot load {path}: {lc.last_error()}") from None
    n = int(round(stop / step))
    rec = record(lc, ex, columns, n, step)
    del ex
    return observed(rec, step, feedthrough), rec
