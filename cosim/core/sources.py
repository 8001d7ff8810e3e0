"""Sampled signal sources (references, disturbances) as slaves."""
from __future__ import annotations

import ctypes
from collections.abc import Mapping

import numpy as np

from cosim.core.errors import CosimError
from cosim.core.slave import OBJECT_TYPES, Port, Slave
from cosim.core.steploop import TABLE, NativeStep


class TableSource(Slave):
    """Outputs the samples of precomputed signals: sample k at t_k = t_0 + k T_s (held between).

    Outputs have no direct feedthrough, so (slave contract) ``step(t, dt)`` writes the sample at
    ``t + dt`` and :meth:`start` the one at ``t_0``. A row is moved into the outputs with one
    numpy copy from a prepared view of a contiguous table.

    Parameters
    ----------
    name : str
        Slave name.
    signals : mapping name -> 1-D array
        Samples at ``t_0 + k * sample_time``, all of one length.
    sample_time : float
        T_s, s.
    units : mapping name -> unit, optional
    types : mapping name -> port type, optional
        Port types other than Float64 (of those a double holds exactly: Int32, Boolean, ...),
        e.g. to drive an FMU's Integer input; the samples must be values of that type.
    """

    def __init__(self, name: str, signals: Mapping[str, np.ndarray], sample_time: float,
                 units: Mapping[str, str] | None = None, types: Mapping[str, str] | None = None):
        self.name = name
        units = units or {}
        types = types or {}
        names = list(signals)
        lengths = {len(np.asarray(v)) for v in signals.values()}
        if len(lengths) > 1:
            raise CosimError(f"source {name!r}: signals have different lengths {sorted(lengths)}")
        for n, t in types.items():
            if t in OBJECT_TYPES:
                raise CosimError(f"source {name!r}: signal {n!r} of type {t} does not fit a table of doubles")
        self.outputs = tuple(Port(n, units.get(n, ""), type=types.get(n, "Float64")) for n in names)
        self.feedthrough = {}
        self.sample_time = float(sample_time)
        self._table = np.ascontiguousarray(np.column_stack([np.asarray(signals[n], float) for n in names])
                                           if names else np.zeros((1, 0)))
        self._n = self._table.shape[0]
        self._t0 = 0.0

    @property
    def table(self) -> np.ndarray:
        """The samples, one row per sample and one column per output (a read-only view)."""
        view = self._table.view()
        view.setflags(write=False)
        return view

    def row_index(self, k: int, start_time: float, step: float) -> int:
        """The row the outputs hold at master step k of a run from ``start_time`` with steps of
        ``step`` s (row 0 after :meth:`start`; after step k - 1, the sample at its end time)."""
        if k == 0:
            return 0
        i = int(round((start_time + (k - 1) * step + step - start_time) / self.sample_time))
        return i if i < self._n else self._n - 1

    def set_signals(self, signals: Mapping[str, np.ndarray]) -> None:
        """Replace the samples (same names and length), e.g. another scenario for a reused master."""
        table = np.column_stack([np.asarray(signals[p.name], float) for p in self.outputs])
        if table.shape != self._table.shape:
            raise CosimError(f"source {self.name!r}: new signals have shape {table.shape}, expected {self._table.shape}")
        self._table[...] = table

    def _write(self, k: int) -> None:
        if k >= self._n:
            k = self._n - 1       # hold the last sample
        self._yview[...] = self._rows[k]

    def bind(self, u, y) -> None:
        super().bind(u, y)
        # row views made once: a step is one numpy copy into the bound outputs
        self._yview = np.ctypeslib.as_array(y) if len(self.outputs) else np.zeros(0)
        self._rows = list(self._table)

    def start(self, start_time: float) -> None:
        self._t0 = start_time
        self._write(0)

    def step(self, t: float, dt: float) -> None:
        self._write(int(round((t + dt - self._t0) / self.sample_time)))

    def native_step(self) -> NativeStep | None:
        """The row copy of :meth:`step` for the compiled loop (:mod:`cosim.core.steploop`)."""
        if "step" in self.__dict__ or type(self).step is not TableSource.step or not self.outputs:
            return None
        return NativeStep(kind=TABLE, n_out=len(self.outputs), y=ctypes.addressof(self.y),
                          table=self._table.ctypes.data, n_rows=self._n, t_start=self._t0,
                          sample_time=self.sample_time, keep=(self._table,))

    def get_state(self):
        return None

    def set_state(self, state) -> None:
        pass
