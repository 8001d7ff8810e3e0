"""The result files of a set of closed-loop runs: ``metrics.csv``, one CSV series per run, figures.

File names are made from the runs' labels (scenario name, plant, controller) with
:func:`cosim.core.io.safe_name` and written only inside the output folder
(:func:`cosim.core.io.confined`): a scenario named ``"../../x"`` or ``"/tmp/x"`` gives
``x_...csv`` and ``tmp_x_...csv`` in ``OUT/series``. :func:`unique_labels` keeps the labels of
one command distinct, so that no run's files overwrite another's.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import pandas as pd

from cosim.core.io import confined, safe_name

__all__ = ["METRICS_CSV_COLUMNS", "metrics_frame", "series_name", "unique_labels", "write_figures",
           "write_run_outputs"]

METRICS_CSV_COLUMNS = ("scenario", "plant", "controller", "reference", "nominal", "u_rmse", "v_rmse",
                       "r_rmse", "energy_fro", "cost_J", "chattering", "peak_tau")


def metrics_frame(results) -> pd.DataFrame:
    """One row per run: the standard columns first, then the extra metrics and divergence flags."""
    df = pd.DataFrame([r.row() for r in results])
    first = [c for c in METRICS_CSV_COLUMNS if c in df]
    return df[first + [c for c in df.columns if c not in first]]


def series_name(r) -> str:
    """``<scenario>_<plant>_<controller>_<reference>_<nominal>_tde<order>.csv``, each part made safe."""
    parts = (r.scenario, r.plant, r.controller, r.reference, r.nominal)
    return "_".join(safe_name(p) for p in parts) + f"_tde{int(r.tde_order)}.csv"


def unique_labels(specs: Sequence, label: Callable[[object], str]) -> list[str]:
    """``label(spec)`` for every spec, made distinct where two specs would share one.

    Two gains files ``a/g.toml`` and ``b/g.toml`` are both labelled ``g``: they become ``a/g``
    and ``b/g`` (as many parent folders as it takes); what is still equal (the same spec given
    twice) gets ``#2``, ``#3``... in order. Labels that were distinct are kept as they are.
    """
    base = [str(label(s)) for s in specs]
    out = list(base)
    for name in {b for b in base if base.count(b) > 1}:
        idx = [i for i, b in enumerate(base) if b == name]
        paths = [Path(str(specs[i])).absolute() for i in idx]
        for depth in range(1, 8):
            cand = ["/".join(p.parent.parts[-depth:] + (name,)) if len(p.parts) > 1 else name for p in paths]
            if len(set(cand)) == len(set(paths)):        # distinct files, distinct labels
                for i, c in zip(idx, cand):
                    out[i] = c
                break
    seen: dict[str, int] = {}
    for i, name in enumerate(out):
        k = seen.get(name, 0) + 1
        seen[name] = k
        if k > 1:
            out[i] = f"{name}#{k}"
    return out


def write_run_outputs(results: Sequence, out: Path, figures: bool = True, quiet: bool = False) -> pd.DataFrame:
    """metrics.csv, one CSV per run's time series, and the tracking/control/bar figures."""
    from cosim.core.io import atomic_write_csv
    out = Path(out)
    (out / "series").mkdir(parents=True, exist_ok=True)
    df = metrics_frame(results)
    for r in results:
        atomic_write_csv(r.series, confined(out, "series", series_name(r)))
    atomic_write_csv(df, confined(out, "metrics.csv"), index=False)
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
        tag = (safe_name(prefix) if prefix else "") + "_".join(safe_name(x) for x in (sc, pl, ref, nom))
        title = f"{sc} on {pl} ({ref} reference, {nom} nominal model)"
        series = {k: v.series for k, v in runs.items()}
        paths.append(plots.save(plots.tracking_figure(series, "Tracking: " + title), confined(out, f"{tag}_tracking.png")))
        paths.append(plots.save(plots.control_figure(series, "Control: " + title), confined(out, f"{tag}_control.png")))
        ok = {k: v for k, v in runs.items() if v.metrics is not None}
        if ok:
            rm = {k: (v.metrics.u_rmse, v.metrics.v_rmse, v.metrics.r_rmse) for k, v in ok.items()}
            paths.append(plots.save(plots.rmse_bar_figure(rm, None, "RMSE: " + title), confined(out, f"{tag}_rmse.png")))
            en = {k: v.metrics.energy_fro for k, v in ok.items()}
            paths.append(plots.save(plots.energy_bar_figure(en, None, "Energy: " + sc), confined(out, f"{tag}_energy.png")))
    return paths
