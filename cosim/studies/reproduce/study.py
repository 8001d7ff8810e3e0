"""Reproduce the paper's Tables 4-7 and Figs. 6-17 and say, from computed figures, how close we are.

``vessel-cosim reproduce`` runs both paper scenarios with the three controllers (Table 3 gains) on
F0 ``nominal`` and F2 ``nonlinear``, for both reference options (``preview``: v_d+ = v_d(k+1) as
eq. 17 is written; ``causal``: v_d+ = v_d(k)), with the paper's nominal model and second-order
TDE. Beyond the paper it adds F2 with the ``full`` nominal model (stable on F2, where the paper's
nominal model is not). It writes ``report.md`` (our tables beside the paper's with relative
differences, a computed verdict per setting and computed explanations), ``metrics.csv``, every
run's time series and the figures.

Every number in the report is computed here; the paper's values (:mod:`cosim.studies.reproduce.paper`) appear only
as the reference they are compared with.
"""
from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np

from cosim.loop.closed_loop import RunResult, run_controllers
from cosim.studies.reproduce import paper
from cosim.vessel.model import VesselParameters
from cosim.vessel.names import NU
from cosim.vessel.scenario import REFERENCE_NAMES, Scenario, load_scenario


@dataclass(frozen=True)
class Setting:
    """One column of the comparison: plant fidelity, reference option, nominal model, TDE order."""

    plant: str
    reference: str
    nominal: str = "paper"
    tde_order: int = 2

    @property
    def label(self) -> str:
        extra = "" if self.nominal == "paper" else f", {self.nominal} nominal"
        return f"{self.plant}, {self.reference}{extra}"

    @property
    def key(self) -> str:
        return f"{self.plant}/{self.reference}/{self.nominal}/tde{self.tde_order}"


DEFAULT_SETTINGS = (
    Setting("nominal", "preview"), Setting("nominal", "causal"),
    Setting("nonlinear", "preview"), Setting("nonlinear", "causal"),
    Setting("nonlinear", "causal", nominal="full"),
)
SCENARIOS = ("paper_s1", "paper_s2")

#: a setting "reproduces" a table entry within this relative difference
TOLERANCE = 0.10


@dataclass
class Reproduction:
    results: list[RunResult]
    settings: Sequence[Setting]
    scenarios: dict[str, Scenario]
    seconds: float = 0.0
    runs: dict[tuple[str, str, str], RunResult] = field(default_factory=dict)

    def __post_init__(self):
        for r in self.results:
            self.runs[(r.scenario, self._key(r), r.controller)] = r

    @staticmethod
    def _key(r: RunResult) -> str:
        return f"{r.labels.get('fidelity', r.plant)}/{r.reference}/{r.nominal}/tde{r.tde_order}"

    def get(self, scenario: str, setting: Setting, controller: str) -> RunResult:
        return self.runs[(scenario, setting.key, controller)]


def run_reproduction(settings: Sequence[Setting] = DEFAULT_SETTINGS, scenarios: Sequence[str] = SCENARIOS,
                     controllers: Sequence[str] = paper.CONTROLLERS, progress: bool = True) -> Reproduction:
    """Run every (scenario, setting) with the three controllers; one loaded FMU per pair."""
    from tqdm import tqdm
    t0 = time.perf_counter()
    loaded = {s: load_scenario(s) for s in scenarios}
    results: list[RunResult] = []
    pairs = [(s, st) for s in scenarios for st in settings]
    bar = tqdm(total=len(pairs) * len(controllers), desc="reproduce", unit="run", disable=not progress,
               leave=False)
    for s, st in pairs:
        # the paper's TDE: eq. 14 with the commanded force, whatever the plant
        rs = run_controllers(loaded[s], st.plant, controllers, reference=st.reference, nominal=st.nominal,
                             tde_order=st.tde_order, tde_input="commanded")
        for r in rs:
            r.labels["fidelity"] = st.plant
        results.extend(rs)
        bar.update(len(rs))
    bar.close()
    return Reproduction(results, list(settings), loaded, time.perf_counter() - t0)


# -- computed explanations ------------------------------------------------------------------------
def reference_jumps(scenario: Scenario) -> dict[str, list[tuple[float, float]]]:
    """Discontinuities of the sampled references at the pieces' boundaries (and at t = 0 from the
    initial state): {dof: [(t_k, v_d(k) - v_d(k-1))]}, keeping only steps far larger than the
    reference's change per sample next to them."""
    refs = scenario.reference_samples()
    T = scenario.step
    out: dict[str, list[tuple[float, float]]] = {}
    for dof, name in zip(NU, REFERENCE_NAMES):
        x = refs[name]
        found = []
        for start in scenario.reference[name].boundaries:
            k = int(round(start / T))
            if not 0 <= k < len(x) - 1:
                continue
            before = x[k - 1] if k > 0 else scenario.initial.get(dof, 0.0)
            d = float(x[k] - before)
            nearby = max(abs(x[k + 1] - x[k]), abs(before - x[k - 2]) if k > 1 else 0.0)
            if abs(d) > 1e-9 and abs(d) > 10 * nearby:
                found.append((k * T, d))
        out[dof] = found
    return out


def decay_factor(controller: str) -> tuple[float, float, float]:
    """Per-DOF factor by which the error after a reference jump decays per sample on the design
    model with a causal reference: K_1 (DSTA, Omega terms neglected) or 1 - qT (DSMR)."""
    from controllers.gains import PRESETS, DSMRGains
    g = PRESETS[controller]
    if isinstance(g, DSMRGains):
        q_u, q_v, q_r = g.q
        return 1.0 - q_u * 0.01, 1.0 - q_v * 0.01, 1.0 - q_r * 0.01
    return g.K_1


def predicted_rmse(scenario: Scenario, controller: str) -> tuple[float, float, float]:
    """RMSE if tracking were exact except for the transients after the reference jumps, each
    decaying geometrically by :func:`decay_factor`: sqrt(sum Delta^2 / (N (1 - rho^2)))."""
    jumps = reference_jumps(scenario)
    rho = decay_factor(controller)
    n = scenario.n_steps
    u, v, r = (math.sqrt(sum(d * d for _, d in jumps[dof]) / (n * (1.0 - rho[i] ** 2)))
               for i, dof in enumerate(NU))
    return u, v, r


def loop_radii(T: float = 0.01, params: VesselParameters | None = None) -> list[dict]:
    """Closed-loop spectral radius of each Table 3 gain set on F0 and F1 (= F2 at rest), per
    nominal-model option and TDE order, from python-control (cosim.studies.analysis)."""
    import control as ct

    from controllers.gains import PRESETS
    from cosim.studies.analysis.closed_loop import spectral_radius
    from cosim.studies.analysis.linearize import signal_names
    p = params or VesselParameters()
    plants = {"F0 nominal": (np.diag([p.m, p.m, p.I_z]), np.diag([-p.X_u, -p.Y_v, -p.N_r])),
              "F1 linear / F2 at rest": (p.M, p.D_L)}
    rows = []
    for name, (M, D) in plants.items():
        Minv = np.linalg.inv(M)
        sys = ct.c2d(ct.ss(-Minv @ D, Minv, np.eye(3), np.zeros((3, 3))), T, "zoh")
        plant = ct.ss(sys.A, sys.B, sys.C, sys.D, dt=T, inputs=signal_names("u_p"), outputs=signal_names("v"),
                      states=list(NU), name="plant")
        for nominal in ("paper", "diagonal", "full"):
            for order in (1, 2):
                row: dict[str, Any] = {"plant": name, "nominal": nominal, "tde_order": order}
                for c in paper.CONTROLLERS:
                    row[c] = spectral_radius(plant, PRESETS[c], nominal=nominal, tde_order=order, params=p)
                rows.append(row)
    return rows


def rel(ours: float, ref: float) -> float:
    return (ours - ref) / ref


# -- the report -------------------------------------------------------------------------------------
def _fmt(x: float, digits: int = 4) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "—"
    if abs(x) >= 1e4 or (abs(x) < 1e-3 and x != 0):
        return f"{x:.{digits - 1}e}"
    return f"{x:.{digits}f}"


def _pct(x: float) -> str:
    return "—" if math.isnan(x) else f"{100 * x:+.1f} %"


def _entry(run: RunResult, what: str, i: int = 0) -> float:
    if run.metrics is None:
        return math.nan
    m = run.metrics
    return (m.u_rmse, m.v_rmse, m.r_rmse)[i] if what == "rmse" else m.energy_fro


def verdict_rows(rep: Reproduction) -> list[dict]:
    """Per setting: stability, how far the RMSE and energy entries are from the paper, rankings."""
    rows = []
    for st in rep.settings:
        rms_d, en_d, stable, n = [], [], 0, 0
        rank_ok_rmse, rank_ok_en = True, True
        for sc in rep.scenarios:
            runs = {c: rep.get(sc, st, c) for c in paper.CONTROLLERS}
            for c, r in runs.items():
                n += 1
                stable += r.metrics is not None
                for i in range(3):
                    rms_d.append(abs(rel(_entry(r, "rmse", i), paper.RMSE[sc][c][i])))
                en_d.append(abs(rel(_entry(r, "energy"), paper.ENERGY[sc][c])))
            for i in range(3):
                ours = [_entry(runs[c], "rmse", i) for c in paper.CONTROLLERS]
                ref = [paper.RMSE[sc][c][i] for c in paper.CONTROLLERS]
                rank_ok_rmse &= bool(np.all(np.isfinite(ours))) and list(np.argsort(ours)) == list(np.argsort(ref))
            ours_e = [_entry(runs[c], "energy") for c in paper.CONTROLLERS]
            ref_e = [paper.ENERGY[sc][c] for c in paper.CONTROLLERS]
            rank_ok_en &= bool(np.all(np.isfinite(ours_e))) and list(np.argsort(ours_e)) == list(np.argsort(ref_e))
        rms = np.array(rms_d)
        en = np.array(en_d)
        within = int(np.sum(np.nan_to_num(rms, nan=np.inf) <= TOLERANCE))
        rows.append(dict(setting=st, stable=stable, runs=n,
                         rmse_median=float(np.median(rms)) if np.all(np.isfinite(rms)) else math.nan,
                         rmse_max=float(np.max(rms)) if np.all(np.isfinite(rms)) else math.nan,
                         rmse_within=within, rmse_total=len(rms),
                         energy_median=float(np.median(en)) if np.all(np.isfinite(en)) else math.nan,
                         rank_rmse=rank_ok_rmse, rank_energy=rank_ok_en))
    return rows


def _paper_order(controller: str) -> int:
    return paper.CONTROLLERS.index(controller) if controller in paper.CONTROLLERS else len(paper.CONTROLLERS)


def write_report(rep: Reproduction, out: Path, figures: Sequence[Path] = ()) -> Path:
    """report.md: tables beside the paper's, a computed verdict, computed explanations."""
    from cosim.core.io import atomic_write_text
    L: list[str] = []
    p = VesselParameters()
    sc1 = rep.scenarios[next(iter(rep.scenarios))]
    orders = sorted({st.tde_order for st in rep.settings})
    L += ["# Reproduction of Derbew, Ko & You (Sensors 2024, 24, 1262), Tables 4-7", "",
          f"Generated by `vessel-cosim reproduce` on {datetime.now(timezone.utc):%Y-%m-%d %H:%M UTC} "
          f"in {rep.seconds:.1f} s of simulation ({len(rep.results)} closed-loop runs of "
          f"{sc1.n_steps} steps at T = {sc1.step} s; plant FMUs stepped by our master, controllers "
          f"with the paper's Table 3 gains and TDE order {', '.join(map(str, orders))}, the TDE fed the "
          "commanded force as eq. 14 is printed).", "",
          f"Scope: scenarios {', '.join(rep.scenarios)}; controllers "
          f"{', '.join(sorted({r.controller for r in rep.results}, key=_paper_order))}; settings "
          f"{'; '.join(st.label for st in rep.settings)}. The verdicts and explanations below are about "
          "these runs only.", "",
          "Settings (columns below): plant fidelity (F0 `nominal` = the controllers' design model, "
          "F2 `nonlinear` = the paper's eq. 3), reference option (`preview`: v_d+ = v_d(k+1) as eq. 17 is "
          "written; `causal`: v_d+ = v_d(k)), nominal model of the controllers (`paper` = "
          "(diag(m, m, I_z), diag(-X_u, -Y_v, -N_r)) per Assumption 1; `full` = (M_RB + M_A, D_L), "
          "beyond the paper). Relative differences are (ours - paper) / paper. "
          f"An entry *reproduces* when it is within {TOLERANCE:.0%} of the paper.", ""]

    # verdict
    rows = verdict_rows(rep)
    L += ["## Verdict (computed)", "",
          "| setting | stable runs | RMSE entries within 10 % | median abs. rel. diff. RMSE | max | "
          "median abs. rel. diff. energy | RMSE ranking as paper | energy ranking as paper |",
          "|---|---|---|---|---|---|---|---|"]
    for row in rows:
        L.append(f"| {row['setting'].label} | {row['stable']}/{row['runs']} | {row['rmse_within']}/{row['rmse_total']} | "
                 f"{_pct(row['rmse_median'])} | {_pct(row['rmse_max'])} | {_pct(row['energy_median'])} | "
                 f"{'yes' if row['rank_rmse'] else 'no'} | {'yes' if row['rank_energy'] else 'no'} |")
    ok = [r for r in rows if r["stable"] == r["runs"] and not math.isnan(r["rmse_median"])]
    best = min(ok, key=lambda r: r["rmse_median"]) if ok else None
    L.append("")
    if best is not None:
        L.append(f"Closest to the paper's RMSE tables: **{best['setting'].label}** ({best['rmse_within']} of "
                 f"{best['rmse_total']} RMSE entries within {TOLERANCE:.0%}; median |difference| "
                 f"{best['rmse_median']:.1%}).")
    unstable = [r["setting"].label for r in rows if r["stable"] < r["runs"]]
    if unstable:
        L.append(f"Settings where runs diverge: {', '.join(unstable)} (see the tables and *Why* below).")
    L.append("")

    # tables
    for sc in rep.scenarios:
        for what in ("rmse", "energy"):
            num = paper.TABLE_NUMBERS[(sc, what)]
            title = "RMSE" if what == "rmse" else "control energy ||U||_F (eq. 47)"
            L += [f"## Table {num}: {title}, {sc}", ""]
            head = "| controller | DOF | paper | " + " | ".join(s.label for s in rep.settings) + " |"
            L += [head, "|---|---|---|" + "---|" * len(rep.settings)]
            for c in paper.CONTROLLERS:
                dofs = NU if what == "rmse" else ("all",)
                for i, dof in enumerate(dofs):
                    ref = paper.RMSE[sc][c][i] if what == "rmse" else paper.ENERGY[sc][c]
                    cells = []
                    for st in rep.settings:
                        r = rep.get(sc, st, c)
                        if r.metrics is None:
                            cells.append(f"diverged at {r.diverged_at:.2f} s" if r.diverged else "failed")
                        else:
                            v = _entry(r, what, i)
                            cells.append(f"{_fmt(v)} ({_pct(rel(v, ref))})")
                    L.append(f"| {c.upper()} | {dof} | {_fmt(ref)} | " + " | ".join(cells) + " |")
            L.append("")

    # why
    L += ["## Why (computed)", ""]
    L += ["### 1. The paper's RMSE is the transient after the reference jumps, with a causal reference", "",
          "The references (eqs. 43-45) jump at t = 0, 10, 20, 30 s. With a `causal` reference the controller "
          "sees a jump of size Delta one sample late, and on the design model the error then decays per sample "
          "by the reaching law's factor rho (K_1 for DSTA with the Omega terms neglected, 1 - qT for DSMR), "
          "so RMSE ~ sqrt(sum Delta^2 / (N (1 - rho^2))). With `preview` the jump is anticipated and the "
          "RMSE is orders of magnitude smaller. Jumps found in the sampled references of "
          f"{sc1.name}:", ""]
    jumps = reference_jumps(sc1)
    for dof in NU:
        L.append(f"- {dof}_d: " + ", ".join(f"{d:+.3f} at t = {t:g} s" for t, d in jumps[dof]))
    L += ["", "| controller | rho (u, v, r) | DOF | predicted | ours (F0, causal) | ours (F0, preview) | paper |",
          "|---|---|---|---|---|---|---|"]
    f0c = next((s for s in rep.settings if s.plant == "nominal" and s.reference == "causal"), None)
    f0p = next((s for s in rep.settings if s.plant == "nominal" and s.reference == "preview"), None)
    for c in paper.CONTROLLERS:
        pred = predicted_rmse(sc1, c)
        rho = decay_factor(c)
        for i, dof in enumerate(NU):
            oc = _entry(rep.get(sc1.name, f0c, c), "rmse", i) if f0c else math.nan
            op = _entry(rep.get(sc1.name, f0p, c), "rmse", i) if f0p else math.nan
            L.append(f"| {c.upper()} | {', '.join(f'{x:g}' for x in rho)} | {dof} | {_fmt(pred[i])} | "
                     f"{_fmt(oc)} | {_fmt(op)} | {_fmt(paper.RMSE[sc1.name][c][i])} |")
    L += ["", "The prediction uses only the jump sizes and Table 3's gains; its agreement with both our causal "
          "runs and the paper, and the gap to our preview runs, is what identifies the paper's tables as "
          "causal-reference results.", ""]
    if f0c is not None:
        ratios = {i: [paper.RMSE[sc1.name][c][i] / _entry(rep.get(sc1.name, f0c, c), "rmse", i)
                      for c in paper.CONTROLLERS] for i in range(3)}
        L += ["Ratio paper / ours (F0, causal) per DOF, for GA-DSTA, DSTA, DSMR:", ""]
        for i, dof in enumerate(NU):
            ri = ratios[i]
            L.append(f"- {dof}: " + ", ".join(f"{x:.3f}" for x in ri) + f" (spread {max(ri) - min(ri):.3f})")
        ru = ratios[0]
        if max(ru) - min(ru) < 0.01:
            jumps_u = reference_jumps(sc1)["u"]
            s2 = sum(d * d for _, d in jumps_u)
            L += ["", f"The surge ratio is the same for the three controllers ({np.mean(ru):.3f}), so the "
                  "difference lies in what the three share (the surge reference or the surge channel of the "
                  "plant), not in a control law: with the transients dominating, the paper's u RMSE corresponds "
                  f"to a sum of squared surge jumps {1 - np.mean(ru) ** 2:.1%} smaller than eq. 43 gives "
                  f"({s2:.1f} m^2/s^2). We have not found which detail of the paper's Simulink model causes it."]
        L.append("")

    L += ["### 2. On F1/F2 the paper's nominal model makes the closed loop unstable", "",
          "Spectral radius of the linear part of each closed loop (TDE + law, |s|^1/2 and sgn terms as bounded "
          "inputs), built with python-control by `cosim.studies.analysis.closed_loop.analyze_loop` from the ZOH "
          "discretisation of each fidelity's linearisation at rest (F2 linearised at nu = 0 equals F1); > 1 is "
          "unstable. `vessel-cosim analyze` gives the same from the FMUs at any operating point "
          "(docs/analysis.md).", "",
          "| plant | nominal model | TDE order | " + " | ".join(c.upper() for c in paper.CONTROLLERS) + " |",
          "|---|---|---|" + "---|" * len(paper.CONTROLLERS)]
    for row in (radii := loop_radii(T=sc1.step)):
        L.append(f"| {row['plant']} | {row['nominal']} | {row['tde_order']} | "
                 + " | ".join(f"{row[c]:.3f}" for c in paper.CONTROLLERS) + " |")
    div = [r for r in rep.results if r.diverged or r.failed]
    if div:
        L += ["", "Diverged runs in this reproduction:", ""]
        for r in div:
            L.append(f"- {r.scenario}, {r.plant}, {r.reference}, {r.nominal} nominal, {r.controller.upper()}: {r.message}")
    stable_all = [r for r in radii if all(r[c] < 1 for c in paper.CONTROLLERS)]
    unstable_all = [r for r in radii if all(r[c] > 1 for c in paper.CONTROLLERS)]
    fmt_rows = lambda rows: "; ".join(f"{r['plant']} with {r['nominal']} nominal and TDE order {r['tde_order']}"
                                      for r in rows) or "none"
    L += ["", f"All three gain sets are stable for: {fmt_rows(stable_all)}.",
          f"All three are unstable for: {fmt_rows(unstable_all)}.", "",
          "With the paper's Assumption 1 (M_hat = diag(m, m, I_z)) the TDE must absorb the added mass, above "
          f"all the yaw inertia (I_z = {p.I_z} kg m^2 against m_33 = {p.M[2, 2]:.2f} kg m^2) and the sway-yaw "
          f"coupling m_23 = {p.M[1, 2]:.2f} kg m, which enters the loop through the TDE's use of tau(k-1).", ""]

    L += ["### 3. Control energy", "",
          "Our ||U||_F is of tau in N and N m; the paper prints its values as \"RPM\". Ratio ours / paper and "
          "the share of sum tau^2 spent within 0.1 s after the reference jumps:", "",
          "| scenario | controller | setting | ours | paper | ratio | share after jumps | chattering (total variation, N) |",
          "|---|---|---|---|---|---|---|---|"]
    for sc, scen in rep.scenarios.items():
        jt = sorted({t for js in reference_jumps(scen).values() for t, _ in js})
        for st in rep.settings:
            if st.plant != "nominal":
                continue
            for c in paper.CONTROLLERS:
                r = rep.get(sc, st, c)
                if r.metrics is None:
                    continue
                tau = r.series[["tau_X", "tau_Y", "tau_N"]].to_numpy()[: scen.n_steps]
                e2 = np.sum(tau ** 2, axis=1)
                tt = scen.time[: scen.n_steps]
                mask = np.zeros(len(tt), bool)
                for t in jt:
                    mask |= (tt >= t - 1e-9) & (tt < t + 0.1)
                share = float(e2[mask].sum() / e2.sum())
                ref = paper.ENERGY[sc][c]
                L.append(f"| {sc} | {c.upper()} | {st.label} | {_fmt(r.metrics.energy_fro)} | {_fmt(ref)} | "
                         f"{r.metrics.energy_fro / ref:.3f} | {share:.1%} | {_fmt(r.metrics.chattering)} |")
    L += ["", "The energy is dominated by the few samples that follow the reference jumps (the controllers are "
          "nearly deadbeat there). A constant unit factor between the paper's \"RPM\" and our N would give the "
          "same ratio for every controller; the ratios above say whether one exists.", ""]

    if figures:
        L += ["## Figures", ""]
        for f in figures:
            L.append(f"- [{Path(f).name}]({Path(f).name})")
        L.append("")
    path = Path(out) / "report.md"
    atomic_write_text("\n".join(L), path)
    return path


def reproduce(out: str | Path = "results/reproduce", settings: Sequence[Setting] = DEFAULT_SETTINGS,
              figures: bool = True, progress: bool = True) -> tuple[Reproduction, Path]:
    """Run the reproduction and write report.md, metrics.csv, series/ and figures into ``out``."""
    from cosim.studies.runs.outputs import write_run_outputs
    out = Path(out)
    rep = run_reproduction(settings, progress=progress)
    # the paper's settings: the commanded TDE (eq. 14 as printed) on force-driven plants, every DOF
    # controlled; metrics.csv keeps the reproduction's columns (the report states both)
    write_run_outputs(rep.results, out, figures=False, quiet=True, omit=("tde_input", "free_dofs"))
    figs = _paper_figures(rep, out) if figures else []
    return rep, write_report(rep, out, figs)


def _paper_figures(rep: Reproduction, out: Path) -> list[Path]:
    from cosim.studies.figures import plots
    return plots.render_all(paper_figure_specs([(r.row(), r.series) for r in rep.results], out))


def paper_figure_specs(runs, out: Path) -> list:
    """Figs. 6-17 for each (scenario, setting) of runs given as (metrics row, series) pairs:
    tracking (6-8, 12-14) with the error at the jumps and the North-East path, and for settings
    whose runs all converged the control signals (11, 17) and the RMSE and energy bars (9-10,
    15-16) with the paper's values beside ours. Also used by ``vessel-cosim plot``."""
    import math

    from cosim.core.io import confined, safe_name
    from cosim.studies.figures import bars as bar_figures
    from cosim.studies.figures import runs as rf
    from cosim.studies.runs.outputs import run_notes
    groups: dict[tuple, dict] = {}
    for row, s in runs:
        fid = row.get("fidelity", row["plant"])
        fid = row["plant"] if not isinstance(fid, str) else fid
        key = (row["scenario"], fid, row["reference"], row["nominal"], int(row["tde_order"]))
        groups.setdefault(key, {})[row["controller"]] = (row, s)
    specs: list = []
    for (sc, fid, ref, nom, order), members in groups.items():
        fig_no = {"paper_s1": ("6-8", "11", "9", "10"), "paper_s2": ("12-14", "17", "15", "16")}.get(sc, ("", "", "", ""))
        st = Setting(fid, ref, nom, order)
        tag = "_".join(safe_name(x) for x in (sc, fid, ref, nom))
        title = f"{sc}, {st.label}"
        series = {c: s for c, (_, s) in members.items() if len(s)}
        if not series:
            continue
        notes = {c: run_notes(row) for c, (row, _) in members.items() if run_notes(row)}
        specs.append((rf.tracking_figure, (series, f"Figs. {fig_no[0]}: tracking, {title}", notes),
                      confined(out, f"{tag}_tracking.png")))
        specs.append((rf.jumps_figure, (series, title, 0.4, 6, notes),
                      confined(out, f"{tag}_jumps.png")))
        specs.append((rf.path_figure, (series, f"North-East path, {title}", 8, notes), confined(out, f"{tag}_path.png")))
        rows = {c: row for c, (row, _) in members.items()}
        if all(math.isfinite(float(r.get("u_rmse", math.nan))) for r in rows.values()):
            specs.append((rf.control_figure, (series, f"Fig. {fig_no[1]}: control signals, {title}", notes),
                          confined(out, f"{tag}_control.png")))
            rm = {c: (float(r["u_rmse"]), float(r["v_rmse"]), float(r["r_rmse"])) for c, r in rows.items()}
            en = {c: float(r["energy_fro"]) for c, r in rows.items()}
            known = set(rows) <= set(paper.CONTROLLERS)
            specs.append((bar_figures.bars_figure, (rm, en, paper.RMSE.get(sc) if known else None,
                                                    paper.ENERGY.get(sc) if known else None,
                                                    f"Figs. {fig_no[2]}-{fig_no[3]}: RMSE and energy, {title}"),
                          confined(out, f"{tag}_bars.png")))
    return specs
