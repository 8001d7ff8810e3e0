"""docs/results/vessel_library.md: the library vessels in four seas, with the controllers made for them.

Vessel x environment (calm, current, current + wind, the full sea) x controller, each a closed
loop of the **DP system**: the thruster-driven FMU (``supply:actuated``, ``otter:actuated``), its
thrust allocation, the wave-filtering observer on the measured pose (``--observer waves`` with the
ladder's peak period on every rung, so that calm water runs the same controller as the sea) and
the TDE fed the delivered force. Per run: the RMSE of the true velocity against the reference
(the metrics' RMSE, wave motion included), the low-frequency RMSE (:mod:`cosim.studies.vessels.low_frequency`),
the peak command over the thrust limit, the time at a limit and ||U||_F. The Otter also runs its
``otter_speed`` manoeuvre on its true velocities (no observer), the result the controllers' page
states for it (sway free).

The targets (for the supply vessel's own gains in the full sea): peak command / capacity <= 1.05,
at a limit <= 5 % of the run, RMSE in the sea within 3 x the calm-water RMSE of the same plant,
reference and controller (both RMSEs are reported; the low-frequency one is what a DP engineer
judges). The page says which cells miss them.

Run: ``python benchmarks/vessel_library.py`` (writes the page and its figures; a few minutes on
two cores). The runs go to the project's executors (:class:`cosim.parallel.LocalExecutor`), one
batch per vessel and sea, the controllers in parallel.
"""
from __future__ import annotations

import math
import subprocess
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from cosim.loop.jobs import LoopSpec, LoopTask
from cosim.studies.vessels.dp_tuning import DPJob
from cosim.studies.vessels.low_frequency import lf_cutoff, low_pass

__all__ = ["Ladder", "LADDERS", "RUNGS", "TARGETS", "LibraryRuns", "run_library", "write_page"]

RUNGS = ("calm", "current", "wind", "sea")
RUNG_NAMES = {"calm": "calm", "current": "current", "wind": "current + wind", "sea": "full sea",
              "calm, true velocities": "calm, true velocities (no observer)"}
TARGETS = {"peak": 1.05, "saturated": 0.05, "ratio": 3.0}
"""peak command / capacity, share of the run at a limit, sea RMSE over calm RMSE."""
DECIMATE = 10
FIGURE_DPI = 110
"""The page's PNGs are committed with it: 110 dpi keeps each under 300 kB (150, the project's
default, made the tracking figures 350-380 kB)."""
"""Samples kept for the figures (every 0.1 s); the metrics use every sample."""


@dataclass(frozen=True)
class Ladder:
    """One vessel's runs: its plant, its sea ladder (``<prefix>_<rung>``), the sea's peak period (the
    observer's wave model on every rung), and the controllers: its own gains and Table 3's."""

    plant: str
    prefix: str
    Tp: float
    controllers: tuple[str, ...]
    own: tuple[str, ...]                  #: the controllers the targets apply to
    true_velocity: str | None = None      #: a scenario also run on the plant's true velocities
    scaled: tuple[tuple[str, float], ...] = ()   #: Table 3 presets time-scaled to a bandwidth (rad/s), not shipped

    def scaled_label(self, name: str, bandwidth: float) -> str:
        return f"{name}-scaled-{bandwidth:g}"

    @property
    def labels(self) -> tuple[str, ...]:
        """Every controller's label in the rows: the named ones, then the time-scaled ones."""
        return self.controllers + tuple(self.scaled_label(n, b) for n, b in self.scaled)


def _own(vessel: str) -> tuple[str, ...]:
    from controllers.vessel_presets import presets_of
    return tuple(presets_of(vessel))


LADDERS = (
    Ladder("supply:actuated", "supply_dp", 9.0, _own("supply") + ("ga-dsta", "dsta", "dsmr"), _own("supply")),
    Ladder("otter:actuated", "otter_speed", 2.5, ("ga-dsta", "dsta", "dsmr"), (), true_velocity="otter_speed",
           scaled=(("dsta", 1.0),)),
)


@dataclass
class LibraryRuns:
    """Every run's row (metrics, low-frequency RMSE, labels) and the decimated series by key."""

    rows: pd.DataFrame
    series: dict[tuple[str, str, str], pd.DataFrame] = field(default_factory=dict)
    seconds: float = 0.0


def _observer(Tp: float):
    from cosim.vessel.observer.settings import ObserverSettings, WaveSettings
    return ObserverSettings("waves", WaveSettings(Tp=Tp))


def _job(scenario: str, plant: str, Tp: float, observer: bool) -> DPJob:
    spec = LoopSpec.create(scenario, plant, reference="causal").resolved()
    return DPJob(spec, observer=_observer(Tp) if observer else None, lf_cutoff=lf_cutoff(Tp), decimate=DECIMATE)


def run_library(executor, ladders: Sequence[Ladder] = LADDERS, rungs: Sequence[str] = RUNGS,
                progress=None) -> LibraryRuns:
    """Run every cell (one executor batch per vessel and sea) -> :class:`LibraryRuns`."""
    import tempfile
    t0 = time.perf_counter()
    rows: list[dict[str, Any]] = []
    series: dict[tuple[str, str, str], pd.DataFrame] = {}
    batches: list[tuple[Ladder, str, str, bool]] = [(lad, r, f"{lad.prefix}_{r}", True) for lad in ladders for r in rungs]
    batches += [(lad, "calm, true velocities", lad.true_velocity, False) for lad in ladders if lad.true_velocity]
    tmp = Path(tempfile.mkdtemp(prefix="vessel_library_"))
    try:
        extra = {lad.plant: _scaled_files(lad, tmp) for lad in ladders}
        for lad, rung, scenario, observed in batches:
            _batch(executor, lad, rung, scenario, observed, extra[lad.plant] if observed else [], rows, series)
            if progress is not None:
                progress(f"{lad.plant} {rung}: done")
    finally:
        import shutil
        shutil.rmtree(tmp, ignore_errors=True)
    return LibraryRuns(pd.DataFrame(rows), series, time.perf_counter() - t0)


def _scaled_files(lad: Ladder, folder: Path) -> list[str]:
    """The ladder's time-scaled Table 3 presets as gains files in ``folder`` (their stems label them)."""
    from controllers.gains import PRESETS, save_gains
    from controllers.scaling import matched_filter, time_scaled
    out = []
    for name, bw in lad.scaled:
        g = time_scaled(PRESETS[name], bw, 0.01)
        path = folder / f"{lad.scaled_label(name, bw)}.toml"
        save_gains(path, g.law, g, {"nominal": "full", "tde_order": 1, "reference": "causal",
                                    "tde_filter": list(matched_filter(g, 0.01))},
                   comment=f"Table 3's {name.upper()} time-scaled to {bw:g} rad/s (docs/results/vessel_library.md)")
        out.append(str(path))
    return out


def _batch(executor, lad: Ladder, rung: str, scenario: str, observed: bool, extra: list[str],
           rows: list, series: dict) -> None:
    """One executor batch: every controller of ``lad`` (and ``extra`` gains files) on one scenario."""
    job = _job(scenario, lad.plant, lad.Tp, observed)
    tasks = [LoopTask(c, labels=(("rung", rung), ("observer", "waves" if observed else "none")))
             for c in (*lad.controllers, *extra)]
    for task, res in zip(tasks, executor.map(job, tasks)):
        label = Path(task.controller).stem if str(task.controller).endswith(".toml") else str(task.controller)
        if not hasattr(res, "row"):          # a TaskFailure: the worker died twice
            rows.append({"scenario": scenario, "plant": lad.plant, "controller": label,
                         "rung": rung, "failed": True, "message": getattr(res, "message", "")})
            continue
        row = res.row()
        row["message"] = res.message
        rows.append(row)
        series[(lad.plant, rung, label)] = res.series


# -- the page -------------------------------------------------------------------------------------

def g(x: Any, digits: int = 3) -> str:
    try:
        x = float(x)
    except (TypeError, ValueError):
        return "—"
    return "—" if not math.isfinite(x) else f"{x:.{digits}g}"


def pct(share: Any) -> str:
    """A share of the run (0-1) in per cent: two significant digits, whole numbers from 10 %."""
    try:
        x = 100.0 * float(share)
    except (TypeError, ValueError):
        return "—"
    return "—" if not math.isfinite(x) else (f"{x:.0f}" if x >= 10 else f"{x:.2g}")


def git_commit(root: Path, exclude: Sequence[str] = ()) -> str:
    """The last commit that changed anything but ``exclude`` (the page itself), + local changes."""
    def git(*argv: str) -> str:
        return subprocess.run(["git", "-C", str(root), *argv], capture_output=True, text=True, check=True).stdout
    try:
        ex = [f":(exclude){e}" for e in exclude]
        commit = git("log", "-1", "--format=%h", "--", ".", *ex).strip()
        dirty = git("status", "--porcelain", "--untracked-files=no", "--", ".", *ex).strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown (not a git checkout)"
    return commit + (" + local changes" if dirty else "")


def _cell(df: pd.DataFrame, plant: str, rung: str, controller: str) -> pd.Series | None:
    m = df[(df.plant == plant) & (df.rung == rung) & (df.controller == controller)]
    return None if m.empty else m.iloc[0]


def verdicts(df: pd.DataFrame, lad: Ladder) -> pd.DataFrame:
    """Per controller and rung: the targets' quantities and whether each holds (sea / calm ratios)."""
    out = []
    for c in lad.labels:
        calm = _cell(df, lad.plant, "calm", c)
        for rung in RUNGS:
            r = _cell(df, lad.plant, rung, c)
            if r is None:
                continue
            dur = float(r.get("duration", math.nan))
            share = r["saturation_time"] / dur if dur > 0 else math.nan
            row = {"controller": c, "rung": rung, "peak": r["peak_thrust_demand"], "share": share,
                   "diverged": bool(r.get("diverged", False)) or bool(r.get("failed", False))}
            for d in "uvr":
                row[f"{d}"] = r[f"{d}_rmse"]
                row[f"lf_{d}"] = r[f"lf_{d}_rmse"]
                if calm is not None:
                    row[f"ratio_{d}"] = r[f"{d}_rmse"] / calm[f"{d}_rmse"]
                    row[f"lf_ratio_{d}"] = r[f"lf_{d}_rmse"] / calm[f"lf_{d}_rmse"]
            out.append(row)
    return pd.DataFrame(out)


def write_page(runs: LibraryRuns, md: Path, figures: Path, command: str, root: Path) -> Path:
    """The markdown page and its figures (``figures`` folder, PNG); returns the page's path."""
    import matplotlib.pyplot as plt

    from cosim.studies.figures import plots  # noqa: F401  (its rcParams first, then the page's dpi over them)
    figures.mkdir(parents=True, exist_ok=True)
    with plt.rc_context({"savefig.dpi": FIGURE_DPI}):
        return _write_page(runs, md, figures, command, root)


def _write_page(runs: LibraryRuns, md: Path, figures: Path, command: str, root: Path) -> Path:
    from cosim.core.io import atomic_write_text
    from cosim.studies.figures import plots
    from cosim.studies.vessels.results_figures import pose_figure, thrust_figure, tracking_figure
    df = runs.rows.copy()
    rel = figures.relative_to(md.parent) if figures.is_relative_to(md.parent) else figures
    pngs: dict[str, Path] = {}
    for lad in LADDERS:
        own = [c for c in (lad.own or lad.controllers)]
        name = lad.plant.split(":")[0]
        sea = {c: runs.series[(lad.plant, "sea", c)] for c in own if (lad.plant, "sea", c) in runs.series}
        calm = {c: runs.series[(lad.plant, "calm", c)] for c in own if (lad.plant, "calm", c) in runs.series}
        cut = lf_cutoff(lad.Tp)
        if sea:
            pngs[f"{name}_tracking"] = plots.save(tracking_figure(sea, calm, cut, f"{lad.plant} in {lad.prefix}_sea"),
                                                  figures / f"{name}_tracking.png")
            first = own[0]
            if first in sea:
                pngs[f"{name}_thrust"] = plots.save(thrust_figure(sea[first], lad.plant, f"{first} on {lad.plant}, "
                                                                  f"{lad.prefix}_sea"), figures / f"{name}_thrust.png")
                pngs[f"{name}_pose"] = plots.save(pose_figure(sea[first], f"{first} on {lad.plant}, {lad.prefix}_sea"),
                                                  figures / f"{name}_pose.png")
    text = _page(df, runs, command, git_commit(root, exclude=(str(md.relative_to(root)) if md.is_relative_to(root)
                                                             else str(md), str(rel))), rel, pngs)
    atomic_write_text(text, md)
    return md


def _page(df: pd.DataFrame, runs: LibraryRuns, command: str, commit: str, rel: Path, pngs: dict[str, Path]) -> str:
    from controllers import load_gains
    from controllers.vessel_presets import vessel_presets
    L: list[str] = []
    add = L.append
    add("# The library vessels in four seas: results\n")
    add(f"Generated by `{command}` (code at commit {commit}, {runs.seconds:.0f} s on this machine, two worker "
        "processes). Every number below comes from the runs that command makes; rerun it to check.\n")
    add("## Conditions\n")
    add("Every run is the **DP system** of a library vessel: the thruster-driven FMU, its thrust allocation "
        "(docs/allocation.md), the wave-filtering observer on the measured pose `x_meas y_meas psi_meas` (docs/observer.md; "
        "`--observer waves` with the ladder's peak period on every rung, so that calm water runs the same controller "
        "as the sea, its low-frequency estimate `u_hat v_hat r_hat` what the controllers read), and the TDE fed the "
        "delivered force with the anti-windup (docs/controllers.md). Causal reference; design model `full` (the "
        "vessel's own M and linear D, the library's numbers, not identified: an identified design "
        "(`vessel-cosim identify`, `--nominal identified`) of this vessel in this sea is not used here; with "
        "the one identify finds from the pose in the full sea the supply vessel's files meet the targets alike: "
        "docs/controllers.md, \"Gains for other vessels\"). "
        "T = 0.01 s.\n")
    add("| vessel | scenario ladder | calm | current | current + wind | full sea |")
    add("|---|---|---|---|---|---|")
    add("| `supply:actuated` (76.2 m, 6000 t) | `supply_dp_*`: 600 s, surge to 0.4 m/s, sway bumps +0.2 / -0.15 m/s, "
        "yaw-rate sine 0.008 rad/s | exact pose | 0.5 m/s from 030 | and wind 10 m/s from 060, NORSOK gusts | "
        "and JONSWAP Hs 2.5 m, Tp 9 s from 045; pose std 0.2 m (DGNSS), heading 0.05 deg |")
    add("| `otter:actuated` (2 m, 80 kg) | `otter_speed_*`: 300 s, surge 1.5 then 0.8 m/s, yaw-rate sines 0.15 rad/s, "
        "sway free | exact pose | 0.2 m/s from 030 | and wind 5 m/s from 060 | and JONSWAP Hs 0.2 m, Tp 2.5 s; "
        "pose std 0.03 m (RTK), heading 0.1 deg |")
    add("")
    add("**RMSE** is that of the true velocity (the FMU's `u v r`) against the reference; in waves it holds the "
        "wave-frequency motion, which no DP controller removes and the observer hides from it. **LF RMSE** is the "
        "RMSE of the error's low-frequency part (zero-phase 4th-order Butterworth at 0.3 x 2 pi / Tp: "
        f"{g(lf_cutoff(9.0))} rad/s for the supply vessel, {g(lf_cutoff(2.5))} rad/s for the Otter; "
        "cosim/studies/vessels/low_frequency.py), what a DP engineer judges. **peak** is the largest commanded thrust over "
        "its limit (1 = at the limit), **at limit** the share of the run with a thruster at its limit.\n")
    add("## The controllers\n")
    presets = vessel_presets()
    add("Table 3's gains (`ga-dsta`, `dsta`, `dsmr`) are the paper's for its 125 kg hull. The supply vessel's "
        "own gains are files shipped in `controllers/presets/supply/` and named `supply:NAME` "
        f"(`--controllers {','.join(_own('supply'))}`); none of them is the paper's:\n")
    add("| name | law | how it was made | TDE | filter T_f (s) | K_1 or q | K_2 | Omega_1 or epsilon | Omega_2 |")
    add("|---|---|---|---|---|---|---|---|---|")
    for name, path in presets.items():
        law, gains, options = load_gains(path)
        how = _how(path)
        d = gains.as_dict()
        first = d.get("K_1") or d.get("q") or []
        third = d.get("Omega_1") or d.get("epsilon") or []
        tf = options.get("tde_filter", 0.0)
        add(f"| `{name}` | {law.upper()} | {how} | order {options.get('tde_order', 2)} | "
            f"{', '.join(g(x, 3) for x in np.broadcast_to(np.asarray(tf, float), (3,)))} | "
            f"{', '.join(g(x, 6) for x in first)} | "
            f"{', '.join(g(x, 6) for x in d['K_2']) if 'K_2' in d else '—'} | "
            f"{', '.join(g(x, 3) for x in third)} | "
            f"{', '.join(g(x, 3) for x in d['Omega_2']) if 'Omega_2' in d else '—'} |")
    add("")
    add("How they are made and why: docs/controllers.md, \"Gains for other vessels\"; the GA's run: docs/tuning.md, "
        "\"A DP vessel\". Regenerate them with `python benchmarks/vessel_gains.py`.\n")
    _summary(L, df)
    for lad in LADDERS:
        _vessel_section(L, df, lad, rel, pngs)
    _failures(L, df)
    _why(L, df, runs)
    return "\n".join(L) + "\n"


def _summary(L: list[str], df: pd.DataFrame) -> None:
    """Which of the supply vessel's controllers meet the targets in the full sea, on either RMSE."""
    lad = LADDERS[0]
    v = verdicts(df, lad)
    sea = v[v.rung == "sea"].set_index("controller")
    met_lf: list[str] = []
    met_raw: list[str] = []
    missed: list[str] = []
    for c in lad.controllers:
        if c not in sea.index:
            continue
        r = sea.loc[c]
        common = r["peak"] <= TARGETS["peak"] and r["share"] <= TARGETS["saturated"] and not r["diverged"]
        (met_lf if common and all(r[f"lf_ratio_{d}"] <= TARGETS["ratio"] for d in "uvr") else missed).append(c)
        if common and all(r[f"ratio_{d}"] <= TARGETS["ratio"] for d in "uvr"):
            met_raw.append(c)
    q = ", ".join
    L.append("## Summary\n")
    L.append(f"On `{lad.plant}` in the full sea (targets: peak command / capacity <= {TARGETS['peak']}, at a "
             f"limit <= {100 * TARGETS['saturated']:g} % of the run, RMSE within {TARGETS['ratio']:g} x calm water's): "
             f"{q(f'`{c}`' for c in met_lf) or 'no controller'} meet{'s' if len(met_lf) == 1 else ''} all of them "
             "with the low-frequency RMSE; with the RMSE of the true velocity, wave motion included, "
             f"{q(f'`{c}`' for c in met_raw) or 'none does'}{(' does' if len(met_raw) == 1 else ' do') if met_raw else ''} "
             "(the wave-frequency motion alone is several times the calm-water error: \"Why\" below). "
             f"Missing at least one target with the low-frequency RMSE: {q(f'`{c}`' for c in missed) or 'none'}"
             + (" (Table 3's gains as printed saturate the supply vessel's thrusters)" if
                any(c in missed for c in ("ga-dsta", "dsta", "dsmr")) else "") + ". Every cell and every miss: below.\n")


def _how(path: Path) -> str:
    """The gains file's first comment line (how it was made)."""
    for line in path.read_text(encoding="utf-8").splitlines():
        if line.startswith("#"):
            return line.lstrip("# ").rstrip(".")
        break
    return ""


def _vessel_section(L: list[str], df: pd.DataFrame, lad: Ladder, rel: Path, pngs: dict[str, Path]) -> None:
    add = L.append
    name = lad.plant.split(":")[0]
    v = verdicts(df, lad)
    add(f"## `{lad.plant}`\n")
    dof_units = (("u", "m/s"), ("v", "m/s"), ("r", "rad/s"))
    add("| controller | sea | RMSE u, v, r | LF RMSE u, v, r | peak | at limit | ||U||_F |")
    add("|---|---|---|---|---|---|---|")
    rungs = RUNGS + (("calm, true velocities",) if lad.true_velocity else ())
    for c in lad.labels:
        for rung in rungs:
            r = _cell(df, lad.plant, rung, c)
            if r is None:
                continue
            if bool(r.get("diverged", False)):
                add(f"| `{c}` | {RUNG_NAMES[rung]} | diverged at {g(r['diverged_at'])} s | | | | |")
                continue
            dur = float(r["duration"])
            add(f"| `{c}` | {RUNG_NAMES[rung]} | {', '.join(g(r[f'{d}_rmse']) for d, _ in dof_units)} | "
                f"{', '.join(g(r[f'lf_{d}_rmse']) for d, _ in dof_units)} | {g(r['peak_thrust_demand'])} | "
                f"{pct(r['saturation_time'] / dur)} % | {g(r['energy_fro'])} |")
    add("")
    add("Units: m/s, m/s, rad/s; ||U||_F in N and N m together, as the paper's eq. 47.\n")
    free = sorted({str(f) for f in df[df.plant == lad.plant].get("free_dofs", pd.Series(dtype=str)).dropna() if str(f)})
    if free:
        add(f"On `{lad.plant}` the thrusters cannot make {', '.join(free)}: the controllers leave it free (no force, "
            "its error not fed back; docs/controllers.md, \"Free DOFs\"), so its RMSE measures how the vessel drifts "
            "in turns, not the control law.\n")
    if lad.own:
        add(f"**Targets in the full sea** (peak <= {TARGETS['peak']}, at a limit <= {100 * TARGETS['saturated']:g} %, "
            f"RMSE within {TARGETS['ratio']:g} x calm; ratio = full sea / calm of the same controller):\n")
        add("| controller | peak | at limit | RMSE ratio u, v, r | LF RMSE ratio u, v, r | all targets (LF) "
            "| all targets (RMSE) |")
        add("|---|---|---|---|---|---|---|")
        for _, r in v[(v.rung == "sea") & v.controller.isin(lad.controllers)].iterrows():
            ok_common = r["peak"] <= TARGETS["peak"] and r["share"] <= TARGETS["saturated"] and not r["diverged"]
            ok_lf = ok_common and all(r[f"lf_ratio_{d}"] <= TARGETS["ratio"] for d in "uvr")
            ok_raw = ok_common and all(r[f"ratio_{d}"] <= TARGETS["ratio"] for d in "uvr")
            add(f"| `{r['controller']}` | {g(r['peak'])} | {pct(r['share'])} % | "
                f"{', '.join(g(r[f'ratio_{d}'], 2) for d in 'uvr')} | {', '.join(g(r[f'lf_ratio_{d}'], 2) for d in 'uvr')} | "
                f"{'yes' if ok_lf else 'no'} | {'yes' if ok_raw else 'no'} |")
        add("")
    for key, what in ((f"{name}_tracking", "Tracking in the full sea: the reference, the true velocity (grey: "
                       "with the wave motion) and its low-frequency part, per controller; the calm-water run of the "
                       "same controller dotted."),
                      (f"{name}_thrust", "Commanded against delivered thrust per thruster, with its limits, in the "
                       "full sea."),
                      (f"{name}_pose", "The measured pose against the observer's low-frequency estimate and the "
                       "true pose, in the full sea.")):
        if key in pngs:
            add(f"![{what}]({rel / pngs[key].name})\n")
            add(f"*{what}*\n")


def _failures(L: list[str], df: pd.DataFrame) -> None:
    add = L.append
    add("## What misses a target, and why\n")
    misses = []
    for lad in LADDERS:
        v = verdicts(df, lad)
        for _, r in v.iterrows():
            what = []
            if r["diverged"]:
                what.append("diverged")
            if r["peak"] > TARGETS["peak"]:
                what.append(f"peak {g(r['peak'])}")
            if r["share"] > TARGETS["saturated"]:
                what.append(f"at a limit {pct(r['share'])} %")
            if r["rung"] != "calm":
                lf = [d for d in "uvr" if r.get(f"lf_ratio_{d}", 0.0) > TARGETS["ratio"]]
                raw = [d for d in "uvr" if r.get(f"ratio_{d}", 0.0) > TARGETS["ratio"]]
                if lf:
                    what.append("LF RMSE over 3 x calm in " + ", ".join(lf))
                if raw and r["rung"] == "sea":
                    what.append("RMSE over 3 x calm in " + ", ".join(raw))
            if what:
                misses.append(f"`{r['controller']}` on `{lad.plant}`, {RUNG_NAMES[r['rung']]}: " + "; ".join(what))
    if misses:
        add("Computed from the tables above (every cell, not only the targets' own):\n")
        L.extend(f"- {m}" for m in misses)
        add("")
    else:
        add("No cell misses a target.\n")


def _differences(a: str, b: str) -> str:
    """Which gains and TDE filters two shipped gains files differ in (field and DOF)."""
    from controllers import load_gains
    from controllers.vessel_presets import vessel_presets
    files = vessel_presets()
    (_, ga, oa), (_, gb, ob) = load_gains(files[a]), load_gains(files[b])
    da, db = ga.as_dict(), gb.as_dict()
    da["T_f"] = list(np.broadcast_to(np.asarray(oa.get("tde_filter", 0.0), float), (3,)))
    db["T_f"] = list(np.broadcast_to(np.asarray(ob.get("tde_filter", 0.0), float), (3,)))
    out = [f"{k} in {d} ({g(x, 5)} instead of {g(y, 5)})" for k in da if k in db
           for d, x, y in zip("uvr", da[k], db[k]) if not math.isclose(x, y, rel_tol=1e-9)]
    return "; ".join(out) or "nothing"


def _wave_motion(runs: LibraryRuns, lad: Ladder, controllers: Sequence[str]) -> dict[str, np.ndarray]:
    """The wave-frequency part of the true velocity (std above the low-frequency cut-off) in the sea run of each controller."""
    out = {}
    for c in controllers:
        df = runs.series.get((lad.plant, "sea", c))
        if df is None or len(df) < 100:
            continue
        v = df[["u", "v", "r"]].to_numpy(dtype=float)
        step = float(df.index[1] - df.index[0])
        out[c] = np.std((v - low_pass(v, step, lf_cutoff(lad.Tp)))[len(v) // 10:], axis=0)
    return out


def _why(L: list[str], df: pd.DataFrame, runs: LibraryRuns) -> None:
    """Why the cells above miss, with the figures that show it (computed here from the runs)."""
    add = L.append
    add("### Why\n")
    sup, ott = LADDERS[0], LADDERS[1]
    own = [c for c in sup.own if c in set(df.controller)]
    scaled = [c for c in own if not c.startswith("supply:tuned")]
    wm = _wave_motion(runs, sup, own)
    if wm:
        w = np.array(list(wm.values()))
        spread = float(np.max(np.abs(w / w[0] - 1.0)))
        add(f"**The wave motion.** In the full sea the supply vessel's true velocity moves at the wave frequency by "
            f"{g(w[0][0], 2)} m/s, {g(w[0][1], 2)} m/s and {g(w[0][2], 2)} rad/s (standard deviation above the "
            f"low-frequency cut-off), the same within {100 * spread:.0f} % whatever the controller: the observer hides "
            "that motion from the controllers (docs/observer.md) and no DP system tries to stop it. It is what the RMSE of "
            "the true velocity in the sea holds beyond the calm water's, so that every controller misses the RMSE "
            "ratio; the low-frequency RMSE, what the targets are judged by here, leaves it out.\n")
    v = verdicts(df, sup)
    sea = v[v.rung == "sea"].set_index("controller")
    if scaled and all(c in sea.index for c in scaled):
        ok = [c for c in scaled if sea.loc[c, "peak"] <= TARGETS["peak"] and sea.loc[c, "share"] <= TARGETS["saturated"]
              and all(sea.loc[c, f"lf_ratio_{d}"] <= TARGETS["ratio"] for d in "uvr")]
        worst = max(float(sea.loc[c, f"lf_ratio_{d}"]) for c in scaled for d in "uvr")
        add(f"**The time-scaled gains** ({', '.join(f'`{c}`' for c in scaled)}) "
            f"{'meet' if len(ok) == len(scaled) else 'do not all meet'} the targets in the full sea with the "
            "low-frequency RMSE "
            f"({'all' if len(ok) == len(scaled) else ', '.join(f'`{c}`' for c in ok) or 'none'}: peak at most "
            f"{g(max(sea.loc[c, 'peak'] for c in scaled))}, low-frequency RMSE at most {g(worst, 2)} x calm). They "
            "are slow by design (omega_c = 0.05 rad/s, T_f = 20 s): the calm-water error is the lag of a 20 s loop "
            "behind the ramps of the reference, and in the sea the slowly varying wave drift and wind gusts, which "
            "such a loop rejects only below about 0.05 rad/s, add to it (most in sway, where the sea's drift acts "
            "on the long side; see the tracking figure). The three behave alike: time scaling makes "
            "the switching terms negligible, what is left is the filtered TDE with a linear reaching law.\n")
    tuned = [c for c in own if c.startswith("supply:tuned")]
    calm = v[v.rung == "calm"].set_index("controller")
    for c in tuned:
        if c not in sea.index or "supply:dsta" not in sea.index:
            continue
        r_calm = [float(calm.loc[c, f"lf_{d}"] / calm.loc["supply:dsta", f"lf_{d}"]) for d in "uvr"]
        r_sea = [float(sea.loc[c, f"lf_{d}"] / sea.loc["supply:dsta", f"lf_{d}"]) for d in "uvr"]
        r = sea.loc[c]
        meets = (r["peak"] <= TARGETS["peak"] and r["share"] <= TARGETS["saturated"] and not r["diverged"]
                 and all(r[f"lf_ratio_{d}"] <= TARGETS["ratio"] for d in "uvr"))
        add(f"**The GA's DSTA** (`{c}`) differs from the time-scaled DSTA in {_differences(c, 'supply:dsta')}. "
            f"Its low-frequency RMSE is {', '.join(g(x, 2) for x in r_calm)} times the time-scaled DSTA's in calm "
            f"water and {', '.join(g(x, 2) for x in r_sea)} times in the full sea (u, v, r); it "
            + ("meets" if meets else "misses") + " the targets with the low-frequency RMSE (peak "
            f"{g(r['peak'])}). Within its budget the GA found nothing lower on its cost within the thrust limits; "
            "gains that tracked several times closer asked beyond them (docs/tuning.md, \"A DP vessel\").\n")
    t3 = [c for c in ("ga-dsta", "dsta", "dsmr") if c in sea.index]
    if t3:
        add(f"**Table 3's gains as printed** put the supply vessel's thrusters at their limits "
            f"{', '.join(pct(sea.loc[c, 'share']) + ' %' for c in t3)} of the full-sea run "
            f"(peak {', '.join(g(sea.loc[c, 'peak']) for c in t3)} x the limit; {', '.join(t3)}): their reaching law "
            "acts within a few samples (K_1 = 0.5 per sample for DSTA) and their TDE passes the observer's noise and "
            "residual wave motion with the gain M_hat / T (docs/controllers.md, \"The TDE's low-pass filter\"). In "
            "calm water (the same observer, an exact pose) they are at a limit "
            f"{', '.join(pct(calm.loc[c, 'share']) + ' %' for c in t3 if c in calm.index)} of the run "
            f"(peak {', '.join(g(calm.loc[c, 'peak']) for c in t3 if c in calm.index)}); DSMR's switching term alone, "
            "epsilon I_z / K_p = 1.1e8 N m, is five times the yaw moment the thrusters give (docs/vessels.md).\n")
    ov = verdicts(df, ott).set_index(["controller", "rung"])
    t3o = [c for c in ("ga-dsta", "dsta", "dsmr") if (c, "sea") in ov.index]
    if t3o:
        true_r = [_cell(df, ott.plant, "calm, true velocities", c) for c in t3o]
        add(f"**The Otter** (Table 3's gains: the paper's hull is 125 kg, the Otter 80 kg) tracks surge and yaw rate "
            f"on its true velocities (yaw-rate RMSE {', '.join(g(r['r_rmse'], 2) for r in true_r if r is not None)} "
            f"rad/s), sway free. Behind the wave observer its yaw-rate error grows to "
            f"{', '.join(g(ov.loc[(c, 'calm'), 'r'], 2) for c in t3o)} rad/s in calm water: the observer runs on the "
            "design model (M, linear D), which lacks the Otter's quadratic yaw damping and cross-flow drag, larger than "
            "its linear damping at 0.15 rad/s, and its bias cannot follow a model error that changes within a turn "
            "(docs/observer.md, where there are no waves). In its full sea (Tp 2.5 s, RTK noise) Table 3's loop is "
            f"at a limit {', '.join(pct(ov.loc[(c, 'sea'), 'share']) + ' %' for c in t3o)} of the run. "
            "Time-scaled below the wave band "
            + (f"(`{ott.scaled_label(*ott.scaled[0])}`, {ott.scaled[0][1]:g} rad/s, not shipped) it stays within "
               f"the limits (peak {g(ov.loc[(ott.scaled_label(*ott.scaled[0]), 'sea'), 'peak'])}) but its yaw rate "
               f"lags the 0.15 rad/s sines (low-frequency RMSE {g(ov.loc[(ott.scaled_label(*ott.scaled[0]), 'sea'), 'lf_r'], 2)} "
               "rad/s): the Otter's manoeuvre turns too fast for a loop below its sea's wave band, and no Otter gains "
               "are shipped." if ott.scaled and (ott.scaled_label(*ott.scaled[0]), "sea") in ov.index else "")
            + "\n")
    sup_rows = df[(df.plant == sup.plant) & df.cost_J.notna()]
    if not sup_rows.empty:
        n = sup_rows["duration"] / 0.01
        share = 1.5 * n * (sup_rows.u_rmse ** 2 + sup_rows.v_rmse ** 2 + sup_rows.r_rmse ** 2) / sup_rows.cost_J
        add(f"**Eq. 42 on this vessel.** On these supply-vessel runs the paper's J (Q = 1.5 I, R = 0.01 I) has an "
            f"error term of at most {g(float(share.max()), 2)} of J: it measures the yaw moment, which is why the "
            "GA's gains here come from a DP cost (docs/tuning.md, \"A DP vessel\").\n")
