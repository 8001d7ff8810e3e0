"""The result files of a set of closed-loop runs: ``metrics.csv``, one CSV series per run, figures."""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import pandas as pd

__all__ = ["METRICS_CSV_COLUMNS", "metrics_frame", "series_name", "write_figures", "write_run_outputs"]

METRICS_CSV_COLUMNS = ("scenario", "plant", "controller", "reference", "nominal", "u_rmse", "v_rmse",
                       "r_rmse", "energy_fro", "cost_J", "chattering", "peak_tau")


def metrics_frame(results) -> pd.DataFrame:
    """One row per run: the standard columns first, then the extra metrics and divergence flags."""
    df = pd.DataFrame([r.row() for r in results])
    first = [c for c in METRICS_CSV_COLUMNS if c in df]
    return df[first + [c for c in df.columns if c not in first]]


def series_name(r) -> str:
    return f"{r.scenario}_{r.plant}_{r.controller}_{r.reference}_{r.nominal}_tde{r.tde_order}.csv"


def write_run_outputs(results: Sequence, out: Path, figures: bool = True, quiet: bool = False) -> pd.DataFrame:
    """metrics.csv, one CSV per run's time series, and the tracking/control/bar figures."""
    from cosim.core.io import atomic_write_csv
    out = Path(out)
    (out / "series").mkdir(parents=True, exist_ok=True)
    df = metrics_frame(results)
    for r in results:
        atomic_write_csv(r.series, out / "series" / series_name(r))
    atomic_write_csv(df, out / "metrics.csv", index=False)
    if figures:
        write_figures(results, out)
    if not quiet:
        show = df[[c for c in ("scenario", "plant", "controller", "u_rmse", "v_rmse", "r_rmse",
                               "energy_fro", "cost_J", "diverged") if c in df]]
        print(show.to_string(index=False, float_format=lambda x: f"{x:.4g}"))
        for r in results:
            if r.diverged:
                print(f"{r.controller} on {r.plant}: diverged: {r.message}")
        print(f"wrote {out / 'metrics.csv'}")
    for r in results:
        if r.failed:
            # the plant refused a step (not a divergence): the user must see why, on stderr
            import sys
            print(f"vessel-cosim: error: {r.controller} on {r.plant}: {r.message}", file=sys.stderr)
    return df


def write_figures(results: Sequence, out: Path, prefix: str = "") -> list[Path]:
    from cosim.studies import plots
    out = Path(out)
    paths = []
    groups: dict[tuple, dict] = {}
    for r in results:
        groups.setdefault((r.scenario, r.plant, r.reference, r.nominal), {})[r.controller] = r
    for (sc, pl, ref, nom), runs in groups.items():
        tag = f"{prefix}{sc}_{pl}_{ref}_{nom}"
        title = f"{sc} on {pl} ({ref} reference, {nom} nominal model)"
        series = {k: v.series for k, v in runs.items()}
        paths.append(plots.save(plots.tracking_figure(series, "Tracking: " + title), out / f"{tag}_tracking.png"))
        paths.append(plots.save(plots.control_figure(series, "Control: " + title), out / f"{tag}_control.png"))
        ok = {k: v for k, v in runs.items() if v.metrics is not None}
        if ok:
            rm = {k: (v.metrics.u_rmse, v.metrics.v_rmse, v.metrics.r_rmse) for k, v in ok.items()}
            paths.append(plots.save(plots.rmse_bar_figure(rm, None, "RMSE: " + title), out / f"{tag}_rmse.png"))
            en = {k: v.metrics.energy_fro for k, v in ok.items()}
            paths.append(plots.save(plots.energy_bar_figure(en, None, "Energy: " + sc), out / f"{tag}_energy.png"))
    return paths
