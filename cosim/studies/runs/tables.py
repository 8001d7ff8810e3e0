"""The tables our commands write, read back as untrusted input (``vessel-cosim plot DIR``).

A result folder may have been edited by hand, cut short by a full disk, or written by another
version: a tde_order of ``inf``, a metric that is text, a compare table without its metric
columns. Each reader names the columns it uses and their kind (:class:`Col`); :func:`read_table`
converts every value of those columns and refuses the first one that does not fit with one
ConfigError naming the file, the column and the line (``metrics.csv: column tde_order, line 3:
'inf' is not a whole number``), so that nothing downstream meets a value of the wrong kind.

Why by hand: pandas infers a column's dtype from its contents (one word makes a numeric column
text, one blank makes an integer column float) and says nothing about which value broke it.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from cosim.core.errors import ConfigError

__all__ = ["Col", "TEXT", "INT", "FLOAT", "BOOL", "read_table"]

TEXT, INT, FLOAT, BOOL = "text", "a whole number", "a number", "true or false"

_TRUE = {"true", "1", "1.0"}
_FALSE = {"false", "0", "0.0"}


@dataclass(frozen=True)
class Col:
    """A column a reader uses.

    ``kind``: :data:`TEXT` (not blank), :data:`INT` (a finite whole number), :data:`FLOAT` (a
    number; ``finite``: no inf or nan), :data:`BOOL`. ``blank``: empty cells are allowed (NaN,
    or False for a Boolean); ``optional``: the column may be missing.
    """

    name: str
    kind: str
    blank: bool = False
    optional: bool = False
    finite: bool = False


def _bad(path: Path, col: str, i: int, raw: object, kind: str) -> ConfigError:
    shown = repr(raw) if len(repr(raw)) <= 40 else repr(raw)[:37] + "..."
    return ConfigError(f"{path}: column {col}, line {i + 2}: {shown} is not {kind}")


def _convert(path: Path, c: Col, raw: pd.Series) -> pd.Series:
    text = raw.astype(str).str.strip()
    empty = raw.isna() | (text == "")
    if not c.blank and empty.any():
        i = int(np.flatnonzero(empty.to_numpy())[0])
        raise ConfigError(f"{path}: column {c.name}, line {i + 2}: empty, expected {c.kind}")
    if c.kind == TEXT:
        return text.where(~empty, "")
    if c.kind == BOOL:
        low = text.str.lower()
        ok = low.isin(_TRUE | _FALSE) | empty
        if not ok.all():
            i = int(np.flatnonzero(~ok.to_numpy())[0])
            raise _bad(path, c.name, i, raw.iloc[i], c.kind)
        return low.isin(_TRUE)
    num = pd.to_numeric(text.where(~empty, "nan"), errors="coerce").astype(float)
    broken = num.isna() & ~empty & ~text.str.lower().isin({"nan", "-nan"})
    if c.kind == INT or c.finite:
        broken |= ~empty & ~np.isfinite(num)
    if c.kind == INT:
        with np.errstate(invalid="ignore"):
            broken |= ~empty & np.isfinite(num) & (np.abs(num) >= 2.0 ** 53)
            broken |= ~empty & np.isfinite(num) & (num != np.floor(num))
    if broken.any():
        i = int(np.flatnonzero(broken.to_numpy())[0])
        raise _bad(path, c.name, i, raw.iloc[i], "a finite number" if c.finite and c.kind == FLOAT else c.kind)
    if c.kind == INT and not c.blank:
        return num.astype(np.int64)
    return num


def read_table(path: str | Path, cols: Sequence[Col], *, index: Col | None = None,
               numeric_rest: bool = False) -> pd.DataFrame:
    """Read a CSV file written by one of our commands, checking ``cols`` (see the module doc).

    ``index``: the first column is the index and is checked as that column (a series' time,
    which must also increase). ``numeric_rest``: every other column must be numbers too (a
    series file: its figures draw whichever columns are there). Columns not named are kept as
    read.
    """
    path = Path(path)
    try:
        df = pd.read_csv(path, dtype=str, keep_default_na=False)
    except (OSError, ValueError, UnicodeDecodeError, pd.errors.ParserError) as e:
        raise ConfigError(f"{path}: cannot be read as CSV ({' '.join(str(e).split())[:200]})") from None
    if df.columns.has_duplicates:
        dup = df.columns[df.columns.duplicated()][0]
        raise ConfigError(f"{path}: column {dup} appears twice")
    names = list(df.columns)
    if index is not None:
        if not names:
            raise ConfigError(f"{path}: no columns; was it written by vessel-cosim?")
        names = names[1:]
    lacking = [c.name for c in cols if not c.optional and c.name not in names]
    if lacking:
        raise ConfigError(f"{path}: no column {', '.join(lacking)}; was it written by vessel-cosim?")
    out = pd.DataFrame(index=df.index)
    checked = {c.name: c for c in cols}
    for name in names:
        c = checked.get(name) or (Col(name, FLOAT, blank=True) if numeric_rest else None)
        out[name] = _convert(path, c, df[name]) if c is not None else df[name]
    if index is not None:
        first = df.columns[0]
        idx = _convert(path, Col(first, index.kind, finite=index.finite), df[first])
        if index.kind in (INT, FLOAT) and len(idx) > 1:
            steps = np.diff(idx.to_numpy(dtype=float))
            if not np.all(steps > 0):
                i = int(np.flatnonzero(~(steps > 0))[0]) + 1
                raise ConfigError(f"{path}: column {first}, line {i + 2}: {df[first].iloc[i]!r} does not "
                                  "come after the line before (the times must increase)")
        out.index = pd.Index(idx.to_numpy(), name=first)
    return out

