"""The master's record of a run: rows that grow in chunks, typed columns, the result object.

Why chunks: a run's length is known, but allocating its whole record up front costs memory the
run may never use (a diverging or terminated run stops early) and fails with a raw
``MemoryError`` before the first step when it is large. The record grows instead in chunks of
about :data:`CHUNK_BYTES`; each full chunk keeps only the recorded columns. A record that cannot
fit is reported as :class:`~cosim.core.errors.RecordTooLarge` naming its size: before the run
when it exceeds the machine's physical memory, else when a chunk or the final table cannot be
allocated.

Rows are written raw, once per step at its start: row k then holds the states at t_k and the
feedthrough outputs of t_(k-1). :meth:`Record.result` moves the feedthrough columns up one row at
the end (so row k holds everything valid at t_k) instead of a second copy per step. The last
row's feedthrough columns come from :meth:`Record.final_feedthrough` (what the slaves' ``finish``
wrote after the last step: held, or an FMU's y(t_N) with its inputs held).
"""
from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from cosim.core.errors import RecordTooLarge

if TYPE_CHECKING:
    from cosim.core.errors import SimulationTerminated

#: target size of one chunk of the record, bytes (a few thousand rows of a vessel loop)
CHUNK_BYTES = 1 << 20


def chunk_rows(n_rows: int, width: int) -> int:
    """Rows per chunk of a record of ``n_rows`` raw rows of ``width`` doubles."""
    return max(16, min(n_rows, CHUNK_BYTES // (8 * max(width, 1))))


@dataclass
class SimulationResult:
    """A recorded run: one row per sample t_k = t_0 + k T, k = 0..N.

    ``data`` has a ``time`` index (s) and one column per recorded signal, named
    ``"slave.port"``, of the port's type (float64, int32, bool, object for strings, ...). Row k
    holds the values valid at t_k: states at t_k and feedthrough outputs (e.g. the control)
    computed at t_k; in the last row feedthrough outputs are held.

    ``terminated`` is set when an FMU ended the run early (see
    :class:`~cosim.core.errors.SimulationTerminated`): the rows then stop at the time it did.
    """

    data: pd.DataFrame
    step_size: float
    units: dict[str, str] = field(default_factory=dict)
    terminated: SimulationTerminated | None = None

    @property
    def time(self) -> np.ndarray:
        return self.data.index.to_numpy()

    def __getitem__(self, signal: str) -> np.ndarray:
        return self.data[signal].to_numpy()

    @property
    def message(self) -> str:
        """Why the run ended before its stop time ("" when it ran to the end)."""
        return str(self.terminated) if self.terminated is not None else ""

    def to_csv(self, path) -> None:
        """Write the time series as CSV (atomically: a partial file never remains)."""
        from cosim.core.io import atomic_write_csv
        atomic_write_csv(self.data, path)


@dataclass(frozen=True)
class Layout:
    """What the record stores: the output columns of the bus and how to type them."""

    columns: list[str]                 # every output, "slave.port", in bus order
    dtypes: list[np.dtype]             # its column type
    units: dict[str, str]
    ft_cols: np.ndarray                # columns of feedthrough outputs (lag one row when raw)
    obj_cols: np.ndarray               # columns carried on the object bus


def _physical_memory() -> float:
    try:
        return float(os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):  # not on every platform
        return float("inf")


def _size(n: float) -> str:
    for unit in ("B", "kB", "MB", "GB", "TB"):
        if n < 1024 or unit == "TB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n:.1f} TB"


class Record:
    """Raw rows of one run, in chunks (see the module doc).

    Parameters
    ----------
    layout : Layout
    keep : sequence of int
        The columns to keep (indices into ``layout.columns``).
    n_rows : int
        Rows of the whole run (N + 1).
    n_out : int
        Width of the bus's output region (the raw row length).
    objects : bool
        Whether an object record is kept beside the real one.
    """

    def __init__(self, layout: Layout, keep: Sequence[int], n_rows: int, n_out: int, objects: bool):
        self.layout = layout
        self.keep = np.asarray(keep, dtype=int)
        self.n_rows = n_rows
        self.width = max(n_out, 1)
        self.objects = objects
        need = n_rows * (max(len(self.keep), 1) * 8 + (8 * len(self.keep) if objects else 0))
        if need > _physical_memory():
            raise RecordTooLarge(self._too_large(need))
        self.chunk_rows = chunk_rows(n_rows, self.width)
        self._done: list[np.ndarray] = []        # full chunks, kept columns only
        self._done_obj: list[np.ndarray] = []
        self.rows_done = 0                        # rows in self._done
        self._consumed = False
        self._final: tuple[np.ndarray, np.ndarray | None] | None = None

    def _too_large(self, need: float) -> str:
        return (f"the record of this run ({self.n_rows} samples x {len(self.keep)} signals, about "
                f"{_size(need)}) does not fit in memory (the machine has {_size(_physical_memory())}); record fewer "
                "signals (record=[...]) or run a shorter span")

    def new_chunk(self) -> tuple[np.ndarray, np.ndarray | None]:
        """Buffers for the next chunk of raw rows (real, and object when kept)."""
        rows = min(self.chunk_rows, self.n_rows - self.rows_done)
        try:
            buf = np.empty((rows, self.width))
            obj = np.empty((rows, self.width), dtype=object) if self.objects else None
        except MemoryError:
            raise RecordTooLarge(self._too_large(self.n_rows * 8.0 * len(self.keep))) from None
        return buf, obj

    def commit(self, buf: np.ndarray, obj: np.ndarray | None, rows: int) -> None:
        """Keep the first ``rows`` raw rows of a chunk (its kept columns only)."""
        try:
            self._done.append(np.ascontiguousarray(buf[:rows, self.keep]) if len(self.keep) < buf.shape[1]
                              else buf[:rows])
            if obj is not None:
                self._done_obj.append(obj[:rows, self.keep])
        except MemoryError:
            raise RecordTooLarge(self._too_large(self.n_rows * 8.0 * len(self.keep))) from None
        self.rows_done += rows

    def final_feedthrough(self, row: np.ndarray, obj: np.ndarray | None) -> None:
        """The feedthrough values of the last committed row (a raw bus row, copied)."""
        self._final = (row[self.keep].copy(), obj[self.keep].copy() if obj is not None else None)

    def result(self, t0: float, h: float, rows: int | None = None, shift: bool = True) -> SimulationResult:
        """The first ``rows`` committed rows (all by default) as a :class:`SimulationResult`."""
        if self._consumed:
            raise RuntimeError("Record.result() builds the result once (it shifts the rows in place)")
        self._consumed = True
        lay = self.layout
        n = self.rows_done if rows is None else min(rows, self.rows_done)
        try:
            real = np.concatenate(self._done) if len(self._done) > 1 else \
                (self._done[0] if self._done else np.empty((0, len(self.keep))))
            obj = np.concatenate(self._done_obj) if self._done_obj else None
        except MemoryError:
            raise RecordTooLarge(self._too_large(self.n_rows * 8.0 * len(self.keep))) from None
        pos = {int(c): i for i, c in enumerate(self.keep)}
        ft = [pos[int(c)] for c in lay.ft_cols if int(c) in pos]
        if shift and ft and real.shape[0] > 1:
            # before cutting at n: the feedthrough values of sample n - 1 are in raw row n
            real[:-1, ft] = real[1:, ft]           # the last row keeps the held value
            if obj is not None:
                obj[:-1, ft] = obj[1:, ft]
        if shift and ft and self._final is not None and n == self.rows_done and n > 0:
            real[n - 1, ft] = self._final[0][ft]
            if obj is not None and self._final[1] is not None:
                obj[n - 1, ft] = self._final[1][ft]
        real = real[:n]
        obj = obj[:n] if obj is not None else None
        names = [lay.columns[c] for c in self.keep]
        index = pd.Index(t0 + np.arange(n) * h, name="time")
        obj_set = set(lay.obj_cols.tolist())
        if obj is None and all(lay.dtypes[c] == np.float64 for c in self.keep):
            df = pd.DataFrame(real, index=index, columns=names)
        else:
            cols: dict[str, Any] = {}
            for i, c in enumerate(self.keep):
                dt = lay.dtypes[c]
                if int(c) in obj_set and obj is not None:
                    col = obj[:, i]
                    cols[names[i]] = col.astype(dt) if dt != np.dtype(object) else col
                elif dt == np.bool_:
                    cols[names[i]] = real[:, i] != 0.0
                else:
                    cols[names[i]] = real[:, i].astype(dt)
            df = pd.DataFrame(cols, index=index)
        return SimulationResult(df, h, {c: lay.units[c] for c in names})
