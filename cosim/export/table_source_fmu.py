"""FMU-side script of an exported signal table (PythonFMU, FMI 2.0 co-simulation).

Wraps :class:`cosim.core.sources.TableSource`, the source our closed loop uses for references and
disturbances, so that an independent master can be fed the very same samples.
:func:`cosim.export.export_table_source` bundles it with two resource files:

* ``table.npy``: the samples, one column per output (``numpy.save``: bit-exact);
* ``table.json``: ``{"names": [...], "units": {...}, "sample_time": T_s}``.

Outputs only (no inputs, no feedthrough): after ``doStep(t, h)`` an output holds sample
k = round((t + h - t_0) / T_s), the value at t + h; after initialisation, sample 0. Past the
table's end the last sample is held.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from cosim.core.slave import Port
from cosim.core.sources import TableSource
from cosim.export.slave_fmu import SlaveFMU

DATA_FILE = "table.npy"
META_FILE = "table.json"


class SignalTable(SlaveFMU):
    """Sampled signals (sample-and-hold) as an FMI 2.0 CS FMU."""

    author = "vessel-cosim"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        resources = Path(self.resources)
        meta = json.loads((resources / META_FILE).read_text(encoding="utf-8"))
        self._names = list(meta["names"])
        self._units = dict(meta.get("units", {}))
        self._sample_time = float(meta["sample_time"])
        self._table = np.load(resources / DATA_FILE)
        self.description = meta.get("description") or "sampled signals (vessel-cosim TableSource)"
        first = self._table[0] if len(self._table) else np.zeros(len(self._names))
        # start = sample 0, so that a master reading outputs before initialisation sees it too
        self.declare_ports((), tuple(Port(n, self._units.get(n, ""), float(x))
                                     for n, x in zip(self._names, first)), {})
        self.parameter("sample_time", self._sample_time, "s", "T_s: sample k is the value at t_0 + k T_s")

    def build_slave(self):
        signals = {n: self._table[:, i] for i, n in enumerate(self._names)}
        return TableSource(self.instance_name, signals, float(self.sample_time), self._units)
