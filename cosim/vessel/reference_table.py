"""Scenario signals from a CSV table: references (or disturbances) recorded or designed elsewhere.

In a scenario file a signal is either piecewise expressions (``pieces = [...]``) or a column of
a CSV table, as fmpy's input tables are::

    [reference.u_d]
    table = "refs.csv"          # relative to the scenario file, inside its folder
    column = "u_d"              # default: the signal's name (u_d, v_d, r_d; u, v, r)
    time = "time"               # the time column, s (default "time")
    interpolation = "linear"    # or "hold": the last row at or before t (default "linear")

The table is untrusted input (:func:`resolve_table_path`): the path must be relative, stay inside
the scenario file's folder (no ``..`` out of it, no symbolic link out of it), name a regular file
of at most :data:`MAX_TABLE_BYTES`; times must be finite and strictly increasing, start at or
before 0 and reach the last sampled step; values must be finite. Beyond the last row the last
value is held (the preview reference reads one step past the end). The run samples the signal at
t_k = k T and holds it over [t_k, t_k+1), like the piecewise signals.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cosim.core import values
from cosim.core.errors import ConfigError

__all__ = ["INTERPOLATIONS", "MAX_TABLE_BYTES", "MAX_TABLE_ROWS", "TABLE_FIELDS", "TableSignal", "load_table_signal",
           "resolve_table_path"]

TABLE_FIELDS = ("table", "column", "time", "interpolation")
INTERPOLATIONS = ("linear", "hold")
#: largest CSV table read, bytes (10 million samples of three signals in text fit in ~1 GB;
#: 256 MB is a day at 100 Hz with room to spare)
MAX_TABLE_BYTES = 256 * 1024 * 1024
MAX_TABLE_ROWS = 20_000_000


@dataclass(frozen=True)
class TableSignal:
    """A signal interpolated in a table: ``values`` at ``times`` (s), linear or held."""

    name: str
    times: np.ndarray = field(repr=False)
    values: np.ndarray = field(repr=False)
    interpolation: str
    source: str

    @property
    def boundaries(self) -> tuple[float, ...]:
        """Times where the signal may jump: every row (held) or none (linear)."""
        return tuple(float(x) for x in self.times) if self.interpolation == "hold" else ()

    def __call__(self, t) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        if self.interpolation == "linear":
            return np.interp(t, self.times, self.values)          # holds the end values outside
        # the last row at or before t (with the boundary slack of the piecewise signals)
        idx = np.searchsorted(self.times, t + 1e-9, side="right") - 1
        return self.values[np.clip(idx, 0, len(self.values) - 1)]


def resolve_table_path(text: str, scenario: Path, where: str) -> Path:
    """The table file named ``text`` in ``scenario``: relative to its folder and inside it."""
    rel = Path(text)
    if not text.strip() or rel.is_absolute() or text.startswith("~"):
        raise ConfigError(f"{where}: {text!r} must be a path relative to the scenario file's folder")
    if ".." in rel.parts:
        raise ConfigError(f"{where}: {text!r} leaves the scenario file's folder ('..' is not allowed)")
    base = Path(os.path.realpath(scenario.parent))
    path = Path(os.path.realpath(base / rel))
    if not (path == base or base in path.parents):
        raise ConfigError(f"{where}: {text!r} resolves to {path}, outside the scenario file's folder {base}")
    if not path.is_file():
        raise ConfigError(f"{where}: table file {text!r} not found next to {scenario.name} ({base})")
    size = path.stat().st_size
    if size > MAX_TABLE_BYTES:
        raise ConfigError(f"{where}: {text!r} is {size} bytes; at most {MAX_TABLE_BYTES} are read")
    return path


def _read(path: Path, where: str, cache: dict[Path, Any]):
    import pandas as pd
    if path not in cache:
        try:
            df = pd.read_csv(path, nrows=MAX_TABLE_ROWS + 1, skipinitialspace=True)
        except (OSError, ValueError, UnicodeDecodeError, pd.errors.ParserError) as e:
            raise ConfigError(f"{where}: {path.name} is not a readable CSV table "
                              f"({' '.join(str(e).split())[:200]})") from None
        if len(df) > MAX_TABLE_ROWS:
            raise ConfigError(f"{where}: {path.name} has more than {MAX_TABLE_ROWS} rows")
        df.columns = [str(c).strip() for c in df.columns]
        cache[path] = df
    return cache[path]


def _column(df, name: str, path: Path, where: str) -> np.ndarray:
    import pandas as pd
    if name not in df.columns:
        raise ConfigError(f"{where}: {path.name} has no column {name!r} (columns: {', '.join(df.columns)[:300]})")
    col = pd.to_numeric(df[name], errors="coerce").to_numpy(dtype=float)
    bad = ~np.isfinite(col)
    if bad.any():
        row = int(np.argmax(bad))
        raise ConfigError(f"{where}: {path.name} column {name!r}, row {row + 2}: {df[name].iloc[row]!r} is not a "
                          "finite number")
    return col


def load_table_signal(tbl: dict[str, Any], name: str, where: str, scenario: Path, duration: float, step: float,
                      cache: dict[Path, Any]) -> TableSignal:
    """The signal ``name`` of a scenario field ``tbl`` = ``{table, column, time, interpolation}``."""
    for key in tbl:
        if key not in TABLE_FIELDS:
            raise ConfigError(f"{scenario}: {where}.{key}: unknown field; allowed with a table: "
                              f"{', '.join(TABLE_FIELDS)}")
    w = f"{scenario}: {where}"
    text = values.text(tbl["table"], f"{w}.table", max_length=1024, nonempty=True)
    column = values.text(tbl.get("column", name), f"{w}.column", max_length=200, nonempty=True)
    tcol = values.text(tbl.get("time", "time"), f"{w}.time", max_length=200, nonempty=True)
    interp = values.choice(tbl.get("interpolation", "linear"), f"{w}.interpolation", INTERPOLATIONS)
    path = resolve_table_path(text, scenario, f"{w}.table")
    df = _read(path, f"{w}.table", cache)
    if len(df) < 1:
        raise ConfigError(f"{w}.table: {path.name} has no rows")
    t = _column(df, tcol, path, f"{w}.time")
    v = _column(df, column, path, f"{w}.column")
    if len(t) > 1 and not np.all(np.diff(t) > 0):
        row = int(np.argmax(~(np.diff(t) > 0))) + 1
        raise ConfigError(f"{w}.time: {path.name} times must increase strictly; row {row + 2} has t = {t[row]:g} s "
                          f"after {t[row - 1]:g} s")
    if t[0] > 1e-9:
        raise ConfigError(f"{w}.time: {path.name} starts at t = {t[0]:g} s; the table must start at or before 0 s")
    last = duration - step
    if t[-1] < last - 1e-9:
        raise ConfigError(f"{w}.time: {path.name} ends at t = {t[-1]:g} s, before the last step at {last:g} s "
                          f"(duration {duration:g} s)")
    return TableSignal(name, t, v, str(interp), f"{path.name}:{column}")
