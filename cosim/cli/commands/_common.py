"""Options and outputs shared by the commands."""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import pandas as pd

PLANT_HELP = "plant fidelity (nominal, linear, nonlinear, actuated) or PATH.fmu"
METRICS_CSV_COLUMNS = ("scenario", "plant", "controller", "reference", "nominal", "u_rmse", "v_rmse",
                       "r_rmse", "energy_fro", "cost_J", "chattering", "peak_tau")


def add_plant_options(p, default: str = "nonlinear") -> None:
    p.add_argument("--plant", default=default, help=f"{PLANT_HELP} (default: {default})")
    p.add_argument("--mapping", type=Path, default=None, help="plant mapping TOML for an external FMU")
    p.add_argument("--fmi", type=int, choices=(2, 3), default=2, help="FMI version of our plant FMUs (default 2)")


def add_controller_options(p) -> None:
    p.add_argument("--reference", choices=("preview", "causal"), default=None,
                   help="v_d+ in the control law: v_d(k+1) (preview, eq. 17) or v_d(k) (causal); default preview")
    p.add_argument("--nominal", choices=("paper", "diagonal", "full"), default=None,
                   help="nominal model (M_hat, D_hat) of the controllers (default paper)")
    p.add_argument("--tde", type=int, choices=(0, 1, 2), default=None, help="TDE order (default 2)")


def metrics_frame(results) -> pd.DataFrame:
    """One row per run: the SPEC columns first, then the extra metrics and divergence flags."""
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
