"""The result files of a set of closed-loop runs: ``metrics.csv``, each run's series, figures.

Written by ``vessel-cosim run`` and ``reproduce``, and read back by ``vessel-cosim plot``:

* ``metrics.csv``: one row per run (:data:`METRICS_CSV_COLUMNS` first, then the other metrics and
  the flags ``diverged``, ``failed``, ``saturated``);
* ``series/<scenario>_<plant>_<controller>_<reference>_<nominal>_tde<order>.csv``: the run's time
  series, all columns or the ``record`` selection, every sample or decimated to an output
  interval (the metrics are always of the full-rate run);
* on request the same as MATLAB files (``series/*.mat`` and ``metrics.mat``, scipy.io.savemat)
  and as one HDF5 file ``results.h5`` (h5py, extra ``hdf5``);
* the figures of :mod:`cosim.studies.figures.runs` and :mod:`cosim.studies.figures.bars` per
  (scenario, plant, reference, nominal model).

File names are made from the runs' labels (scenario name, plant, controller) with
:func:`cosim.core.io.safe_name` and written only inside the output folder
(:func:`cosim.core.io.confined`): a scenario named ``"../../x"`` or ``"/tmp/x"`` gives
``x_...csv`` and ``tmp_x_...csv`` in ``OUT/series``. :func:`unique_labels` keeps the labels of
one command distinct, so that no run's files overwrite another's.
"""
from __future__ import annotations

import math
import os
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from cosim.core.errors import ConfigError
from cosim.core.io import confined, safe_name
from cosim.vessel.names import TAU_DELIVERED

__all__ = ["FORMATS", "METRICS_CSV_COLUMNS", "OutputOptions", "figure_specs", "metrics_frame", "run_notes",
           "series_name", "unique_labels", "write_figures", "write_run_outputs"]

METRICS_CSV_COLUMNS = ("scenario", "plant", "controller", "reference", "nominal", "u_rmse", "v_rmse",
                       "r_rmse", "energy_fro", "cost_J", "chattering", "peak_tau")

FORMATS = ("csv", "mat", "hdf5")
"""Result formats: CSV always; ``mat`` (MATLAB, scipy.io.savemat) and ``hdf5`` (h5py) on request."""


@dataclass(frozen=True)
class OutputOptions:
    """What is written of each run's series (``run --record --output-interval --format``).

    Attributes
    ----------
    record : series columns to write besides ``time`` (None: all of them)
    output_interval : s between written samples, a multiple of the scenario's step (None: every
        sample); the metrics and figures always use every sample
    formats : subset of :data:`FORMATS`; CSV is always written
    """

    record: Sequence[str] | None = None
    output_interval: float | None = None
    formats: Sequence[str] = ("csv",)

    def __post_init__(self):
        bad = [f for f in self.formats if f not in FORMATS]
        if bad:
            raise ConfigError(f"--format: {', '.join(bad)} is not one of {', '.join(FORMATS)}")
        if self.output_interval is not None and not (math.isfinite(self.output_interval) and self.output_interval > 0):
            raise ConfigError(f"--output-interval: expected a positive time in s, got {self.output_interval!r}")

    def select(self, series: pd.DataFrame, step: float) -> pd.DataFrame:
        """The part of ``series`` to write: the recorded columns, every k-th sample."""
        df = series
        if self.record is not None:
            unknown = [c for c in self.record if c not in series.columns]
            if unknown:
                raise ConfigError(f"--record: no signal {', '.join(map(repr, unknown))} in the run; recorded "
                                  f"signals: {', '.join(series.columns)}")
            df = series[list(dict.fromkeys(self.record))]
        if self.output_interval is not None and len(df):
            df = df.iloc[:: self.samples_per_output(step)]
        return df

    def samples_per_output(self, step: float) -> int:
        """k with output_interval = k T; ConfigError naming --output-interval unless k is a whole
        number that can be counted (checked by ``run`` before the runs, and again here)."""
        assert self.output_interval is not None
        from cosim.core.values import step_count
        where = f"--output-interval {self.output_interval:g} s"
        k = step_count(self.output_interval, step, where) if self.output_interval >= step else 0
        if k < 1 or abs(self.output_interval / step - k) > 1e-9 * max(1.0, k):
            raise ConfigError(f"{where}: not a multiple of the scenario's step T = {step:g} s")
        return k


def metrics_frame(results) -> pd.DataFrame:
    """One row per run: the standard columns first, then the extra metrics and divergence flags."""
    df = pd.DataFrame([r.row() for r in results])
    first = [c for c in METRICS_CSV_COLUMNS if c in df]
    return df[first + [c for c in df.columns if c not in first]]


def _get(r: Any, key: str) -> Any:
    return r[key] if isinstance(r, Mapping) else getattr(r, key)


def series_name(r: Any) -> str:
    """``<scenario>_<plant>_<controller>_<reference>_<nominal>_tde<order>.csv``, each part made
    safe, from a RunResult or a metrics.csv row."""
    parts = (_get(r, k) for k in ("scenario", "plant", "controller", "reference", "nominal"))
    return "_".join(safe_name(p) for p in parts) + f"_tde{int(_get(r, 'tde_order'))}.csv"


def _spec_file(spec: object) -> Path | None:
    """The file a spec names (a ``.toml`` or ``.fmu`` path), or None (a preset, a name, an object)."""
    if isinstance(spec, (str, os.PathLike)) and Path(spec).suffix.lower() in (".toml", ".fmu"):
        return Path(spec)
    return None


def unique_labels(specs: Sequence, label: Callable[[Any], str],
                  path: Callable[[Any], Path | None] = _spec_file) -> list[str]:
    """``label(spec)`` for every spec, made distinct where two specs would share one.

    Two gains files ``a/g.toml`` and ``b/g.toml`` are both labelled ``g``: they become ``a/g``
    and ``b/g`` (as many parent folders as it takes; ``path(spec)`` is the file a spec names, or
    None for one that names none, such as a preset); what is still equal (the same spec given
    twice, or specs that are not files) gets ``#2``, ``#3``... in order. Labels that were
    distinct are kept as they are.
    """
    base = [str(label(s)) for s in specs]
    out = list(base)
    for name in {b for b in base if base.count(b) > 1}:
        idx = [i for i, b in enumerate(base) if b == name]
        named = [path(specs[i]) for i in idx]
        if any(f is None for f in named):
            continue
        files = [f.absolute() for f in named if f is not None]
        if len(set(files)) == 1:                          # one file, given twice: the folder tells nothing
            continue
        for depth in range(1, 8):
            cand = ["/".join(f.parent.parts[-depth:] + (name,)) for f in files]
            if len(set(cand)) == len(set(files)):         # distinct files, distinct labels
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


def run_notes(row: Mapping[str, Any]) -> str:
    """The legend note of a run: ``diverged at 0.25 s``, ``failed``, ``at a limit 100%``, or ''."""
    if bool(row.get("failed")):
        return "failed"
    if bool(row.get("diverged")):
        t = row.get("diverged_at")
        return f"diverged at {t:.2f} s" if isinstance(t, float) and math.isfinite(t) else "diverged"
    if bool(row.get("saturated")):
        return "saturated"
    return ""


def _step(series: pd.DataFrame) -> float:
    return float(series.index[1] - series.index[0]) if len(series) > 1 else math.nan


def write_run_outputs(results: Sequence, out: Path, figures: bool = True, quiet: bool = False,
                      options: OutputOptions | None = None, omit: Sequence[str] = ()) -> pd.DataFrame:
    """metrics.csv, each run's series (CSV, and MAT/HDF5 on request) and the figures; unless
    ``quiet``, a summary on stdout: the metrics table, free DOFs, warnings for saturated runs, the
    files. ``omit``: metrics.csv columns not to write (reproduce keeps the paper's columns)."""
    from cosim.core.io import atomic_write_csv
    options = options or OutputOptions()
    out = Path(out)
    df = metrics_frame(results)
    df = df.drop(columns=[c for c in omit if c in df])
    # select first: a bad --record or --output-interval fails before any file is written
    written = {series_name(r): options.select(r.series, _step(r.series)) for r in results if len(r.series)}
    (out / "series").mkdir(parents=True, exist_ok=True)
    for name, s in written.items():
        atomic_write_csv(s, confined(out, "series", name))
    atomic_write_csv(df, confined(out, "metrics.csv"), index=False)
    extra = []
    if "mat" in options.formats:
        extra += _write_mat(df, written, out)
    if "hdf5" in options.formats:
        extra.append(_write_hdf5(df, written, out))
    pngs = write_figures(results, out) if figures else []
    if not quiet:
        _print_summary(df, results, out, written, extra, pngs, options)
    for r in results:
        if r.failed:
            # the plant refused a step (not a divergence): the user must see why, on stderr
            print(f"vessel-cosim: error: {r.controller} on {r.plant}: {r.message}", file=sys.stderr)
    return df


def _print_summary(df, results, out: Path, written, extra, pngs, options: OutputOptions) -> None:
    cols = [c for c in ("scenario", "plant", "controller", "u_rmse", "v_rmse", "r_rmse", "energy_fro", "cost_J",
                        "saturation_time") if c in df and not (c == "saturation_time" and df[c].isna().all())]
    show = df[cols].assign(status=[("failed" if r.failed else "diverged" if r.diverged else
                                    "SATURATED" if r.saturated else "ok") for r in results])
    show = show.rename(columns={"u_rmse": "u_rmse m/s", "v_rmse": "v_rmse m/s", "r_rmse": "r_rmse rad/s",
                                    "energy_fro": "||U||_F", "saturation_time": "saturated s"})
    print(show.to_string(index=False, float_format=lambda x: f"{x:.4g}"))
    _DOF_NAME = {"u": "surge (u)", "v": "sway (v)", "r": "yaw rate (r)"}
    for plant, free in dict.fromkeys((r.plant, getattr(r, "free_dofs", "")) for r in results):
        if free:
            dofs = [_DOF_NAME[d] for d in free.split()]
            print(f"note: on {plant} the thrusters cannot produce {' and '.join(dofs)}: "
                  f"{'it is' if len(dofs) == 1 else 'they are'} left free (not controlled, its force 0); "
                  f"the {'RMSE there measures' if len(dofs) == 1 else 'RMSEs there measure'} how the vessel "
                  "drifts, not the control law")
    for note in table3_notes(results):
        print(note)
    for r in results:
        if r.diverged:
            print(f"{r.controller} on {r.plant}: diverged: {r.message}")
        elif r.saturated:
            m = r.metrics
            dur = len(r.series.index) - 1
            share = m.saturation_time / (dur * _step(r.series)) if dur > 0 else math.nan
            # a mapped FMU's own allocation says when it saturates, not by how much, and draws no thrust figure
            demand = (f"; the law commanded up to {m.peak_thrust_demand:.3g} x the thrust limit"
                      if math.isfinite(m.peak_thrust_demand) else "")
            figure = " (see the *_thrust.png figure)" if set(TAU_DELIVERED) <= set(r.series.columns) else ""
            print(f"vessel-cosim: warning: {r.controller} on {r.plant}: a thruster was at its limit "
                  f"{m.saturation_time:.2f} s ({share:.0%} of the run){demand}, so these metrics measure what "
                  f"the thrusters could deliver, not the control law{figure}", file=sys.stderr)
    what = "all signals" if options.record is None else ", ".join(options.record)
    every = "every sample" if options.output_interval is None else f"every {options.output_interval:g} s"
    print(f"wrote {out / 'metrics.csv'}, {len(written)} series in {out / 'series'} ({what}; {every})"
          + (f", {', '.join(str(p) for p in extra)}" if extra else "")
          + (f" and {len(pngs)} figures in {out}" if pngs else ""))


def table3_notes(results) -> list[str]:
    """A note per library vessel run with Table 3's presets: they are the paper's gains for its hull,
    and the vessel's own gains files by name (controllers/vessel_presets.py)."""
    from controllers import CONTROLLER_NAMES
    from controllers.vessel_presets import presets_of
    from cosim.vessel.library import library_plant
    notes = []
    for plant in dict.fromkeys(r.plant for r in results):
        lib = library_plant(plant)
        if lib is None:
            continue
        used = [c for c in dict.fromkeys(r.controller for r in results if r.plant == plant) if c in CONTROLLER_NAMES]
        own = presets_of(lib.vessel.name)
        if used and own:
            notes.append(f"note: {', '.join(used)} on {plant} {'is' if len(used) == 1 else 'are'} the paper's Table 3 "
                         f"gains, tuned for its 125 kg hull; {lib.vessel.name} has gains of its own: "
                         f"--controllers {','.join(own)} (docs/vessels.md)")
    return notes


def _numeric(v: pd.Series) -> bool:
    """A metrics column stored as numbers (flags as 0/1); text columns are stored as strings."""
    return pd.api.types.is_numeric_dtype(v) or pd.api.types.is_bool_dtype(v)


def _write_mat(df: pd.DataFrame, written: Mapping[str, pd.DataFrame], out: Path) -> list[Path]:
    """series/<run>.mat (one variable per signal, ``time`` first) and metrics.mat (one variable per
    metrics.csv column; text columns as cell arrays of strings)."""
    from scipy.io import savemat

    from cosim.core.io import atomic_path
    paths = []
    for name, s in written.items():
        path = confined(out, "series", Path(name).stem + ".mat")
        with atomic_path(path) as tmp:
            savemat(tmp, {"time": s.index.to_numpy(dtype=float),
                          **{c: s[c].to_numpy(dtype=float) for c in s.columns}}, do_compression=True, oned_as="column")
        paths.append(path)
    path = confined(out, "metrics.mat")
    cols: dict[str, Any] = {}
    for c in df.columns:
        v = df[c]
        cols[c] = v.to_numpy(dtype=float) if _numeric(v) else np.array(v.astype(str).tolist(), dtype=object)
    with atomic_path(path) as tmp:
        savemat(tmp, cols, oned_as="column")
    return [path]


def _write_hdf5(df: pd.DataFrame, written: Mapping[str, pd.DataFrame], out: Path) -> Path:
    """results.h5: ``/metrics/<column>`` and ``/runs/<run>/<signal>`` (with ``time``), the run's
    identification as attributes of its group."""
    from cosim.core.extras import require
    from cosim.core.io import atomic_path
    h5py = require("h5py", "--format hdf5")
    path = confined(out, "results.h5")
    rows = {series_name(r): r for r in df.to_dict("records")}
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
        g = f.create_group("metrics")
        for c in df.columns:
            v = df[c]
            g[c] = v.to_numpy(dtype=float) if _numeric(v) else np.array(v.astype(str).tolist(), dtype="S")
        runs = f.create_group("runs")
        for name, s in written.items():
            rg = runs.create_group(Path(name).stem)
            rg["time"] = s.index.to_numpy(dtype=float)
            rg["time"].attrs["unit"] = "s"
            for c in s.columns:
                rg[c] = s[c].to_numpy(dtype=float)
            for k in ("scenario", "plant", "controller", "reference", "nominal", "tde_order"):
                if name in rows and k in rows[name]:
                    rg.attrs[k] = rows[name][k] if not isinstance(rows[name][k], float) else float(rows[name][k])
    return path


# -- figures ----------------------------------------------------------------------------------------
def figure_specs(runs: Sequence[tuple[Mapping[str, Any], pd.DataFrame]], out: Path, prefix: str = "") -> list:
    """Figure specs (:func:`cosim.studies.figures.plots.render_all`) for runs given as (metrics row, series)
    pairs, one set per (scenario, plant, reference, nominal model): tracking with error panels,
    jump zooms, control, North-East path, RMSE and energy bars, and thrust for thruster plants."""
    from cosim.studies.figures import bars as bf
    from cosim.studies.figures import runs as rf
    out = Path(out)
    groups: dict[tuple, dict[str, tuple[Mapping[str, Any], pd.DataFrame]]] = {}
    for row, s in runs:
        groups.setdefault((row["scenario"], row["plant"], row["reference"], row["nominal"]), {})[row["controller"]] = (row, s)
    specs: list = []
    for (sc, pl, ref, nom), members in groups.items():
        tag = (safe_name(prefix) if prefix else "") + "_".join(safe_name(x) for x in (sc, pl, ref, nom))
        title = f"{sc} on {pl} ({ref} reference, {nom} nominal model)"
        series = {k: s for k, (_, s) in members.items() if len(s)}
        if not series:
            continue
        notes = {k: run_notes(row) for k, (row, _) in members.items() if run_notes(row)}
        specs += [(rf.tracking_figure, (series, "Tracking: " + title, notes), confined(out, f"{tag}_tracking.png")),
                  (rf.jumps_figure, (series, "Jumps: " + title, 0.4, 6, notes), confined(out, f"{tag}_jumps.png")),
                  (rf.control_figure, (series, "Control: " + title, notes), confined(out, f"{tag}_control.png")),
                  (rf.path_figure, (series, "Path: " + title, 8, notes), confined(out, f"{tag}_path.png"))]
        if any(rf.has_thrusters(s) for s in series.values()):
            specs.append((rf.thrust_figure, (series, "Thrust: " + title, notes), confined(out, f"{tag}_thrust.png")))
        ok = {k: row for k, (row, _) in members.items() if np.isfinite(float(row.get("u_rmse", math.nan)))}
        if ok:
            rm = {k: (float(r["u_rmse"]), float(r["v_rmse"]), float(r["r_rmse"])) for k, r in ok.items()}
            specs.append((bf.rmse_bar_figure, (rm, None, "RMSE: " + title), confined(out, f"{tag}_rmse.png")))
            en = {k: float(r["energy_fro"]) for k, r in ok.items()}
            specs.append((bf.energy_bar_figure, (en, None, "Energy: " + title), confined(out, f"{tag}_energy.png")))
    return specs


def write_figures(results: Sequence, out: Path, prefix: str = "") -> list[Path]:
    """The figures of a set of runs (RunResult objects)."""
    from cosim.studies.figures import plots
    return plots.render_all(figure_specs([(r.row(), r.series) for r in results], out, prefix))
