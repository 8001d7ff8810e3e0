"""Redraw the figures of a result folder from its files (``vessel-cosim plot DIR``).

A folder is recognised by what the commands write into it:

==============  ==========================================  =======================================
kind            files read                                  figures
==============  ==========================================  =======================================
``reproduce``   ``report.md``, ``metrics.csv``, ``series/``  the paper's figures (with its values)
``run``         ``metrics.csv``, ``series/*.csv``           :func:`cosim.studies.runs.outputs.figure_specs`
``compare``     ``compare.csv``                             heat maps and grouped bars per metric
``tune``        ``history.csv`` (``summary.json``: title)   ``convergence.png``
==============  ==========================================  =======================================

The files are read as untrusted input: every column used is checked for its kind, value by value
(:mod:`cosim.studies.runs.tables`: one line naming the file, the column and the line), a series
file is looked for only under the name its metrics row gives (made safe, inside the folder), and
figures are written only inside the output folder.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pandas as pd

from cosim.core.errors import ConfigError
from cosim.core.io import confined
from cosim.studies.runs.tables import BOOL, FLOAT, INT, TEXT, Col, read_table

__all__ = ["KINDS", "folder_kind", "redraw"]

KINDS = ("reproduce", "run", "compare", "tune")

_WHO = tuple(Col(c, TEXT) for c in ("scenario", "plant", "controller"))
_OUTCOME = (Col("diverged", BOOL, blank=True, optional=True), Col("failed", BOOL, blank=True, optional=True),
            Col("saturated", BOOL, blank=True, optional=True), Col("diverged_at", FLOAT, blank=True, optional=True))
#: metrics.csv of run and reproduce: who ran, the metrics the bars draw, how the run ended
_RUN_COLUMNS = _WHO + (Col("reference", TEXT), Col("nominal", TEXT), Col("tde_order", INT)) + tuple(
    Col(c, FLOAT, blank=True) for c in ("u_rmse", "v_rmse", "r_rmse", "energy_fro")) + _OUTCOME
#: compare.csv: every metric a heat map draws
_COMPARE_COLUMNS = _WHO + (Col("sample", INT), Col("diverged", BOOL), Col("failed", BOOL),
                           Col("tde_order", INT, optional=True)) + tuple(
    Col(c, FLOAT, blank=True) for c in ("u_rmse", "v_rmse", "r_rmse", "energy_fro", "cost_J", "chattering")) + tuple(
    Col(c, FLOAT, blank=True, optional=True) for c in ("peak_thrust_demand", "saturation_time"))
#: history.csv of tune (J may be inf: a generation in which every candidate diverged)
_HISTORY_COLUMNS = tuple(Col(c, INT) for c in ("generation", "diverged", "evaluations", "runs")) + tuple(
    Col(c, FLOAT) for c in ("best_J", "gen_best_J", "mean_J", "mean_distance", "wall_time"))
#: a run's series: time first, the velocities and forces every figure draws; all columns numbers
_SERIES_COLUMNS = tuple(Col(c, FLOAT, blank=True) for c in ("u", "v", "r", "tau_X", "tau_Y", "tau_N"))
_TIME = Col("time", FLOAT, finite=True)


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


def _runs(folder: Path) -> tuple[list[tuple[dict[str, Any], pd.DataFrame]], list[str]]:
    """(metrics row, series) of every run whose series file is there; the rows without one."""
    from cosim.studies.runs.outputs import series_name
    df = read_table(folder / "metrics.csv", _RUN_COLUMNS)
    runs, missing = [], []
    for row in df.to_dict("records"):
        name = series_name(row)
        path = confined(folder, "series", name)
        if not path.is_file():
            missing.append(name)
            continue
        runs.append((row, read_table(path, _SERIES_COLUMNS, index=_TIME, numeric_rest=True)))
    return runs, missing


def _convergence(folder: Path, out: Path) -> Path:
    from cosim.studies.figures import plots
    from cosim.studies.tuning.result import GenerationRecord, convergence_figure
    df = read_table(folder / "history.csv", _HISTORY_COLUMNS)
    names = [c.name for c in _HISTORY_COLUMNS]
    history = [GenerationRecord(**{k: r[k] for k in names}) for r in df[names].to_dict("records")]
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
    from cosim.studies.figures import plots
    folder = Path(folder)
    if not folder.is_dir():
        raise ConfigError(f"{folder}: no such result folder")
    out = Path(out) if out is not None else folder
    kind = folder_kind(folder)
    notes: list[str] = []
    if kind == "tune":
        return kind, [_convergence(folder, out)], notes
    if kind == "compare":
        from cosim.studies.compare.study import compare_figures
        return kind, compare_figures(read_table(folder / "compare.csv", _COMPARE_COLUMNS), out), notes
    runs, missing = _runs(folder)
    if missing:
        notes.append(f"{len(missing)} run{'s' * (len(missing) != 1)} without a series file in {folder / 'series'} "
                     f"(not drawn): {', '.join(missing[:3])}{' ...' if len(missing) > 3 else ''}")
    if not runs:
        raise ConfigError(f"{folder}: no run has its series file in series/; nothing to draw")
    if kind == "reproduce":
        from cosim.studies.reproduce.study import paper_figure_specs
        specs = paper_figure_specs(runs, out)
    else:
        from cosim.studies.runs.outputs import figure_specs
        specs = figure_specs(runs, out)
    return kind, plots.render_all(specs), notes
