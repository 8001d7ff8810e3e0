"""Redraw the figures of a result folder from its files (``vessel-cosim plot DIR``).

A folder is recognised by what the commands write into it:

==============  ==========================================  =======================================
kind            files read                                  figures
==============  ==========================================  =======================================
``reproduce``   ``report.md``, ``metrics.csv``, ``series/``  the paper's figures (with its values)
``run``         ``metrics.csv``, ``series/*.csv``           :func:`cosim.studies.run_outputs.figure_specs`
``compare``     ``compare.csv``                             heat maps and grouped bars per metric
``tune``        ``history.csv`` (``summary.json``: title)   ``convergence.png``
==============  ==========================================  =======================================

The files are read as untrusted input: every column used is checked, a series file is looked for
only under the name its metrics row gives (made safe, inside the folder), and figures are
written only inside the output folder.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pandas as pd

from cosim.core.errors import ConfigError
from cosim.core.io import confined

__all__ = ["KINDS", "folder_kind", "redraw"]

KINDS = ("reproduce", "run", "compare", "tune")

_RUN_COLUMNS = ("scenario", "plant", "controller", "reference", "nominal", "tde_order", "u_rmse", "v_rmse",
                "r_rmse", "energy_fro")
_COMPARE_COLUMNS = ("scenario", "plant", "controller", "sample", "diverged", "failed")
_HISTORY_COLUMNS = ("generation", "best_J", "gen_best_J", "mean_J", "diverged", "mean_distance", "evaluations",
                    "runs", "wall_time")


def folder_kind(folder: Path) -> str:
    """Which command wrote ``folder`` (one of :data:`KINDS`); ConfigError if none did."""
    if (folder / "compare.csv").is_file():
        return "compare"
    if (folder / "history.csv").is_file():
        return "tune"
    if (folder / "metrics.csv").is_file():
        report = folder / "report.md"
        if report.is_file() and report.read_text(encoding="utf-8", errors="replace").startswith("# Reproduction of"):
            return "reproduce"
        return "run"
    raise ConfigError(f"{folder}: not a result folder of run, compare, tune or reproduce (no metrics.csv, "
                      "compare.csv or history.csv in it)")


def _csv(path: Path, needed: tuple[str, ...], **kw) -> pd.DataFrame:
    try:
        df = pd.read_csv(path, **kw)
    except (OSError, ValueError, pd.errors.ParserError) as e:
        raise ConfigError(f"{path}: cannot be read as CSV ({' '.join(str(e).split())[:200]})") from None
    lacking = [c for c in needed if c not in df.columns]
    if lacking:
        raise ConfigError(f"{path}: no column {', '.join(lacking)}; was it written by vessel-cosim?")
    return df


def _runs(folder: Path) -> tuple[list[tuple[dict[str, Any], pd.DataFrame]], list[str]]:
    """(metrics row, series) of every run whose series file is there; the rows without one."""
    from cosim.studies.run_outputs import series_name
    df = _csv(folder / "metrics.csv", _RUN_COLUMNS)
    runs, missing = [], []
    for row in df.to_dict("records"):
        try:
            name = series_name(row)
        except (TypeError, ValueError):
            raise ConfigError(f"{folder / 'metrics.csv'}: a row with tde_order {row.get('tde_order')!r}, "
                              "not a whole number") from None
        path = confined(folder, "series", name)
        if not path.is_file():
            missing.append(name)
            continue
        s = _csv(path, ("u", "v", "r"), index_col=0)
        if not pd.api.types.is_numeric_dtype(s.index):
            raise ConfigError(f"{path}: its first column (time, s) is not numeric")
        runs.append((row, s))
    return runs, missing


def _convergence(folder: Path, out: Path) -> Path:
    from cosim.studies import plots
    from cosim.studies.tuning.result import GenerationRecord, convergence_figure
    df = _csv(folder / "history.csv", _HISTORY_COLUMNS)
    try:
        history = [GenerationRecord(**{k: (int(r[k]) if k in ("generation", "diverged", "evaluations", "runs")
                                           else float(r[k])) for k in _HISTORY_COLUMNS})
                   for r in df.to_dict("records")]
    except (TypeError, ValueError):
        raise ConfigError(f"{folder / 'history.csv'}: a value that is not a number") from None
    title = "tuning convergence"
    try:
        s = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
        title = (f"{str(s.get('optimizer', '')).upper()} tuning of {str(s.get('law', '')).upper()} on "
                 f"{Path(str(s.get('plant', ''))).stem} ({Path(str(s.get('scenario', ''))).stem})")[:200]
    except (OSError, ValueError, AttributeError):
        pass                                     # the title is a courtesy; the history is the data
    return plots.save(convergence_figure(history, title), confined(out, "convergence.png"))


def redraw(folder: str | Path, out: str | Path | None = None) -> tuple[str, list[Path], list[str]]:
    """Redraw the figures of ``folder`` into ``out`` (default: the folder itself).

    Returns (kind, figure paths, notes): the notes say what could not be drawn and why.
    """
    from cosim.studies import plots
    folder = Path(folder)
    if not folder.is_dir():
        raise ConfigError(f"{folder}: no such result folder")
    out = Path(out) if out is not None else folder
    kind = folder_kind(folder)
    notes: list[str] = []
    if kind == "tune":
        return kind, [_convergence(folder, out)], notes
    if kind == "compare":
        from cosim.studies.compare import compare_figures
        return kind, compare_figures(_csv(folder / "compare.csv", _COMPARE_COLUMNS), out), notes
    runs, missing = _runs(folder)
    if missing:
        notes.append(f"{len(missing)} run{'s' * (len(missing) != 1)} without a series file in {folder / 'series'} "
                     f"(not drawn): {', '.join(missing[:3])}{' ...' if len(missing) > 3 else ''}")
    if not runs:
        raise ConfigError(f"{folder}: no run has its series file in series/; nothing to draw")
    if kind == "reproduce":
        from cosim.studies.reproduce import paper_figure_specs
        specs = paper_figure_specs(runs, out)
    else:
        from cosim.studies.run_outputs import figure_specs
        specs = figure_specs(runs, out)
    return kind, plots.render_all(specs), notes
