"""Controllers designed for a vessel unlike the paper's: the paper's hull at 10 and 0.1 times its
displacement, with two stern azimuths and a bow tunnel thruster, against F1 with the `full` model.

What it does (every number in the result comes from this run):

1. builds ``ScaledVessel.fmu`` (``tests/fmu_sources/ScaledVessel.py``, PythonFMU: the `export` or
   `test` extra) into ``--out``, unless ``--fmu`` names a build;
2. runs the three controllers (GA-DSTA, DSTA, DSMR presets, causal reference, TDE order 2) with
   ``vessel-cosim run`` in this process: on F1 (``linear``) with ``--nominal full``, and on the
   vessel at scale 10 and 0.1 (mappings ``docs/examples/mappings/scaled_vessel_{10,0.1}.toml``)
   with ``--nominal identified`` and with ``--nominal paper``, on ``scenarios/smooth_s1.toml``
   (Scenario 1 at 0.2 times its amplitudes with its jumps blended over 2 s, so that the thrusters'
   limits hold); F1 also on ``paper_s1``, for the force its jumps ask for;
3. computes the stability hint (``cosim.studies.analysis.hint``) for ``--nominal paper`` on each
   scaled vessel, and the same spectral radii on the vessel's own linear model at rest;
4. writes a markdown result with the command line, the tables and the commentary.

Run from the repository root::

    python benchmarks/scaled_vessel.py --out results/scaled_vessel --markdown docs/results/scaled_vessel.md
    python benchmarks/scaled_vessel.py --build-only --out DIR        # ScaledVessel.fmu only
"""
from __future__ import annotations

import argparse
import contextlib
import io
import math
import shlex
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

from external_fmus import build_scaled_vessel  # noqa: E402 - the PythonFMU vessels live with the tests

from cosim.cli.main import main as vessel_cosim  # noqa: E402
from cosim.core.io import atomic_write_text  # noqa: E402
from cosim.vessel.identification.fit import entrywise_error  # noqa: E402
from cosim.vessel.model import VesselParameters  # noqa: E402

SCALES = (10.0, 0.1)
CONTROLLERS = ("ga-dsta", "dsta", "dsmr")
SCENARIO = "smooth_s1"
TOLERANCE = 0.25          #: the target: every RMSE within 25 % of F1's with the full model
DOFS = (("u", "m/s"), ("v", "m/s"), ("r", "rad/s"))


def mapping_for(k: float) -> Path:
    return ROOT / "docs" / "examples" / "mappings" / f"scaled_vessel_{k:g}.toml"


def rel(p: Path | str) -> str:
    """A path as the markdown shows it: relative to the current folder when inside it."""
    p = Path(p).resolve()
    try:
        return str(p.relative_to(Path.cwd()))
    except ValueError:
        return str(p)


@dataclass
class Runs:
    command: str
    metrics: pd.DataFrame
    hint_stderr: str = ""


def run(argv: list[str], out: Path) -> Runs:
    """``vessel-cosim run ARGV --out OUT`` in this process; its metrics.csv (read at once: a later
    run into the same folder, which reuses its identified model, rewrites it)."""
    full = ["run", *argv, "--out", rel(out)]
    command = shlex.join(["vessel-cosim", *full])
    print(command, flush=True)
    buf_out, buf_err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(buf_out), contextlib.redirect_stderr(buf_err):
        code = vessel_cosim(full)
    sys.stderr.write(buf_err.getvalue())
    if code != 0:
        raise SystemExit(f"{command} failed (exit {code}): {buf_err.getvalue().strip()}")
    df = pd.read_csv(out / "metrics.csv").set_index("controller")
    return Runs(command, df, buf_err.getvalue())


@dataclass
class Identified:
    M: np.ndarray
    D: np.ndarray
    M_err: float
    D_err: float
    D_diag_err: np.ndarray
    one_step: float
    free_run: float
    linearity: float
    seconds: float
    report: Path


@dataclass
class Vessel:
    k: float
    params: VesselParameters
    limits: dict[str, float]
    y_azimuth: float
    identified: Identified | None = None
    runs: dict[str, Runs] = field(default_factory=dict)       #: "causal", "preview" (identified), "paper"
    hint_radii: dict[str, float] = field(default_factory=dict)
    hint_text: str = ""
    true_radii_paper: dict[str, float] = field(default_factory=dict)
    true_radii_identified: dict[str, float] = field(default_factory=dict)


@dataclass
class Study:
    f1_paper_s1: Runs                 #: F1, full, paper_s1 (causal): the force its jumps ask for
    f1: dict[str, Runs]               #: F1, full, smooth_s1, by reference option
    f2_preview: Runs                  #: F2, full, smooth_s1, preview: the same equations as the scaled vessels
    vessels: list[Vessel]


def read_identified(folder: Path, params: VesselParameters) -> Identified:
    import json

    from cosim.vessel.nominal import load_design
    [case] = [p for p in (folder / "identified").iterdir() if (p / "design.toml").is_file()]
    d = load_design(case / "design.toml")
    info = json.loads((case / "identification.json").read_text())
    q = info["points"][0]["quality"]
    M, D = np.asarray(d.M), np.asarray(d.D)
    return Identified(M, D, entrywise_error(M, params.M), entrywise_error(D, params.D_L),
                      np.abs(np.diag(D) - np.diag(params.D_L)) / np.abs(np.diag(params.D_L)),
                      float(max(q["one_step_rel"])), float(max(q["free_run_rel"])), float(q["linearity"]),
                      float(info["seconds"]), case / "report.md")


def radii(design_of, M: np.ndarray, D: np.ndarray, T: float) -> dict[str, float]:
    """Spectral radius of each controller's linear loop on M nu_dot + D nu = tau at rest."""
    from controllers import make_controller
    from cosim.studies.analysis.closed_loop import controller_lti, loop_radius
    from cosim.studies.analysis.hint import pair_system
    P = pair_system(M, D, T)
    out = {}
    for c in CONTROLLERS:
        ctrl = make_controller(c, T=T, **design_of)
        out[c] = loop_radius(P, controller_lti(ctrl.gains, ctrl.model, ctrl.tde_order))
    return out


def options(reference: str) -> list[str]:
    return ["--controllers", ",".join(CONTROLLERS), "--reference", reference, "--no-figures"]


def study(out: Path, fmu: Path) -> Study:
    from cosim.studies.analysis.hint import stability_hint
    from cosim.vessel.mapping import load_mapping
    from cosim.vessel.nominal import load_design
    T = 0.01
    full = ["--nominal", "full"]
    f1_paper = run(["paper_s1", "--plant", "linear", *full, *options("causal")], out / "f1_paper_s1")
    f1 = {ref: run([SCENARIO, "--plant", "linear", *full, *options(ref)], out / f"f1_full_{ref}")
          for ref in ("causal", "preview")}
    f2 = run([SCENARIO, "--plant", "nonlinear", *full, *options("preview")], out / "f2_full_preview")
    vessels = []
    for k in SCALES:
        params = VesselParameters().hull_scaled(k)
        m = load_mapping(mapping_for(k))
        v = Vessel(k, params, {t.name: float(t.max_force) for t in m.thrusters},
                   max(abs(t.y) for t in m.thrusters if t.azimuth))
        # one folder per vessel: the later runs (and the paper run's hint) reuse the identified model
        folder = out / f"scale_{k:g}"
        plant = [SCENARIO, "--plant", rel(fmu), "--mapping", rel(mapping_for(k))]
        v.runs["causal"] = run([*plant, "--nominal", "identified", *options("causal")], folder)
        v.identified = read_identified(folder, params)
        v.runs["preview"] = run([*plant, "--nominal", "identified", *options("preview")], folder)
        v.runs["paper"] = run([*plant, "--nominal", "paper", *options("causal")], folder)
        hint = stability_hint(fmu, list(CONTROLLERS), nominal="paper", mapping=mapping_for(k), out=folder, T=T)
        if hint is not None:
            v.hint_radii, v.hint_text = dict(hint.radii), hint.text()
        v.true_radii_paper = radii({"nominal": "paper"}, params.M, params.D_L, T)
        design = load_design(v.identified.report.parent / "design.toml")
        v.true_radii_identified = radii({"design": design}, params.M, params.D_L, T)
        vessels.append(v)
    return Study(f1_paper, f1, f2, vessels)


# -- the markdown ------------------------------------------------------------------------------------
def g(x: float, digits: int = 4) -> str:
    return "—" if x is None or not math.isfinite(x) else f"{x:.{digits}g}"


def pct(x: float, digits: int = 2) -> str:
    return f"{100 * x:.{digits}g} %"


def status(row: pd.Series, duration: float) -> str:
    if bool(row["diverged"]):
        return f"diverged at {row['diverged_at']:.2f} s"
    sat = row.get("saturation_time", math.nan)
    if isinstance(sat, float) and math.isfinite(sat) and sat > 0:
        return f"saturated {sat:.1f} s ({sat / duration:.0%} of the run)"
    return "ok"


def git_commit(result: Path | None) -> str:
    """The commit of the code that ran: the last one that changed anything but the result itself
    (a result committed on top cannot name its own commit), "+ local changes" when there are some."""
    def git(*argv: str) -> str:
        return subprocess.run(["git", "-C", str(ROOT), *argv], capture_output=True, text=True, check=True).stdout
    exclude = [f":!{Path(result).resolve().relative_to(ROOT)}"] if result is not None and \
        Path(result).resolve().is_relative_to(ROOT) else []
    try:
        commit = git("log", "-1", "--format=%h", "--", ".", *exclude).strip()
        dirty = git("status", "--porcelain", "--untracked-files=no", "--", ".", *exclude).strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return commit + (" + local changes" if dirty else "")


def reference_rate(name: str) -> dict[str, float]:
    """RMS over the run of the reference's change per sample, v_d(k+1) - v_d(k), per DOF."""
    from cosim.vessel.scenario import load_scenario
    sc = load_scenario(name)
    r = sc.reference_samples()
    return {d: float(np.sqrt(np.mean(np.diff(np.asarray(r[f"{d}_d"]))[:sc.n_steps] ** 2))) for d, _ in DOFS}


@dataclass
class Check:
    """RMSE ratios of the scaled vessels' runs to a baseline, per controller and DOF."""

    rows: list[tuple[str, str, float, list[tuple[float, float]]]]   #: controller, dof, base, [(rmse, ratio)]
    misses: list[tuple[Vessel, str, str, float]]
    total: int
    worst: tuple[float, str]


def check(base: Runs, vessels: list[Vessel], option: str) -> Check:
    rows, misses, total, worst = [], [], 0, (0.0, "")
    for c in CONTROLLERS:
        for dof, _ in DOFS:
            b = float(base.metrics.loc[c, f"{dof}_rmse"])
            cells = []
            for v in vessels:
                got = float(v.runs[option].metrics.loc[c, f"{dof}_rmse"])
                ratio = got / b
                total += 1
                if not (math.isfinite(ratio) and abs(ratio - 1.0) <= TOLERANCE):
                    misses.append((v, c, dof, ratio))
                if math.isfinite(ratio) and abs(ratio - 1.0) > worst[0]:
                    worst = (abs(ratio - 1.0), f"{c}, {dof}, k = {v.k:g}")
                cells.append((got, ratio))
            rows.append((c, dof, b, cells))
    return Check(rows, misses, total, worst)


def within(ratio: float) -> str:
    return "yes" if math.isfinite(ratio) and abs(ratio - 1.0) <= TOLERANCE else "**no**"


def markdown(command: str, st: Study, seconds: float, result: Path | None = None) -> str:
    from cosim.vessel.scenario import load_scenario
    sc = load_scenario(SCENARIO)
    duration = sc.duration
    vessels = st.vessels
    p0 = VesselParameters()
    units = dict(DOFS)
    L: list[str] = []
    add = L.append
    add("# A vessel unlike the paper's: controllers designed for the vessel under test\n")
    add(f"Generated by `{command}` (code at commit {git_commit(result)}, {seconds:.0f} s on this machine). Every number "
        "below is computed by that command from the runs it makes; rerun it to check. The runs are "
        "`vessel-cosim run` commands, listed at the end with their output folders.\n")

    add("## The vessels\n")
    add("`ScaledVessel.fmu` (`tests/fmu_sources/ScaledVessel.py`, built with PythonFMU) is the paper's "
        "2.53 m hull at the same length with k times its displacement: beam and draft times sqrt(k) "
        "(`VesselParameters.hull_scaled`, docs/design_models.md). Mass, yaw inertia and the added masses "
        "scale with the displacement, so M = k M_0 exactly; the linear damping and the sway and yaw "
        "quadratic drag follow the wetted and lateral areas (times sqrt(k)), the surge quadratic drag the "
        "frontal area (times k). Its equations are F2's with these coefficients. It has two stern azimuth "
        "thrusters (x = -1.2 m, y = -+0.3 sqrt(k) m) and a bow tunnel thruster (x = 1.1 m), commanded in "
        "newtons and degrees through the mapping's thrust allocation, each limited (400 k N per azimuth, "
        "150 k N for the tunnel) by the allocation and by the FMU. The paper's vessel has no thrusters: its "
        "controllers command the generalised force directly, as on F1.\n")
    add("| vessel | m (kg) | I_z (kg m^2) | M_11, M_22, M_33 | D_L diagonal | M_ii / D_ii (s) "
        "| azimuths at y = (m) | limits: azimuth, tunnel (N) |")
    add("|---|---|---|---|---|---|---|---|")
    table: list[tuple[str, VesselParameters, Vessel | None]] = [("paper (k = 1, F1)", p0, None)]
    table += [(f"k = {v.k:g}", v.params, v) for v in vessels]
    for name, p, v in table:
        Md, Dd = np.diag(p.M), np.diag(p.D_L)
        lim = "none (tau commanded)" if v is None else f"{v.limits['azi_port']:g}, {v.limits['tunnel']:g}"
        yaz = "—" if v is None else f"-+{v.y_azimuth:.3g}"
        add(f"| {name} | {p.m:.4g} | {p.I_z:.4g} | {', '.join(g(x) for x in Md)} | {', '.join(g(x) for x in Dd)} "
            f"| {', '.join(f'{x:.3g}' for x in Md / Dd)} | {yaz} | {lim} |")
    add("")

    add("## The reference\n")
    pk = {n: float(st.f1_paper_s1.metrics[f"peak_tau_{n}"].max()) for n in "XYN"}
    ps = {n: float(st.f1["causal"].metrics[f"peak_tau_{n}"].max()) for n in "XYN"}
    add(f"`paper_s1`'s references jump (surge by 23 m/s at 10 s); on F1 with the `full` model the three "
        f"controllers answer with up to |tau_X| = {pk['X']:.3g} N, |tau_Y| = {pk['Y']:.3g} N, "
        f"|tau_N| = {pk['N']:.3g} N m in one sample, {pk['X'] / p0.M[0, 0]:.3g} m/s^2 on its "
        f"{p0.M[0, 0]:.4g} kg surge mass: no thruster delivers that, and with thrusters the tracking would "
        f"measure their limits, not the control law. The study uses `{SCENARIO}` "
        f"(`scenarios/{SCENARIO}.toml`: {sc.description}): eqs. (43)-(45) times 0.2 between 2 s "
        "raised-cosine blends that replace the jumps (and the step of r_d from rest at 0 s). On F1 it asks "
        f"for up to |tau_X| = {ps['X']:.3g} N, |tau_Y| = {ps['Y']:.3g} N, |tau_N| = {ps['N']:.3g} N m; the "
        "vessel of scale k needs k times as much for its inertia and less than that for its damping, within "
        "the limits above (the saturated times below say whether they held). The reference is the same for "
        "every vessel (the same length, so the same speeds are plausible), so the RMSEs compare directly.\n")

    add("## Identification (`--nominal identified`)\n")
    add("Each scaled vessel is identified at rest through its mapping on first use (`vessel-cosim identify`'s "
        "experiment; the report is in the run's folder). Errors are entry-wise, relative to the largest "
        "entry of each matrix, against the vessel's own M = k M_0 and its Jacobian at rest (D = D_L of the "
        "scaled coefficients: the quadratic and Coriolis terms vanish at rest).\n")
    add("| vessel | M_hat error | D_hat error | D_hat diagonal, relative per entry (u, v, r) "
        "| one-step error (held out, worst DOF) | free-run error | linear-range check | time |")
    add("|---|---|---|---|---|---|---|---|")
    for v in vessels:
        i = v.identified
        assert i is not None
        add(f"| k = {v.k:g} | {pct(i.M_err)} | {pct(i.D_err)} | {', '.join(pct(x) for x in i.D_diag_err)} "
            f"| {pct(i.one_step)} | {pct(i.free_run)} | {pct(i.linearity)} | {i.seconds:.2f} s |")
    add("")

    causal = check(st.f1["causal"], vessels, "causal")
    add("## Tracking: `--nominal identified` on the scaled vessels against F1 with `--nominal full`\n")
    add(f"RMSE over the {duration:g} s run (causal reference, as the paper's tables; TDE order 2; Table 3's "
        f"gains); ratio = scaled vessel / F1; the target is every ratio within 1 +- {TOLERANCE:g}.\n")
    add("| controller | DOF | F1, full |" + "".join(f" k = {v.k:g} | ratio | within 25 % |" for v in vessels))
    add("|---|---|---|" + "---|---|---|" * len(vessels))
    for c, dof, b, cells in causal.rows:
        add(f"| {c} | {dof} ({units[dof]}) | {g(b)} |" + "".join(f" {g(x)} | {g(q, 4)} | {within(q)} |"
                                                               for x, q in cells))
    add("")
    add("| run | " + " | ".join(CONTROLLERS) + " |")
    add("|---|" + "---|" * len(CONTROLLERS))
    add("| F1, full: status | " + " | ".join(status(st.f1["causal"].metrics.loc[c], duration)
                                            for c in CONTROLLERS) + " |")
    for v in vessels:
        m = v.runs["causal"].metrics
        add(f"| k = {v.k:g}, identified: status | " + " | ".join(status(m.loc[c], duration) for c in CONTROLLERS)
            + " |")
        add(f"| k = {v.k:g}, identified: peak abs tau_X (N), tau_Y (N), tau_N (N m) | " + " | ".join(
            ", ".join(g(float(m.loc[c, f'peak_tau_{n}']), 3) for n in "XYN") for c in CONTROLLERS) + " |")
    add("")

    preview = check(st.f1["preview"], vessels, "preview")
    add("### The same with the preview reference\n")
    add("With the `preview` reference (eq. 17: the law reads v_d(k+1)) the one-sample lag is gone and what "
        "remains is what the TDE and the design model leave: a far stricter comparison, shown for what it "
        "says, not as the target. Beside F1, F2 (`nonlinear`) with its exact `full` model: the scaled "
        "vessels have F2's equations.\n")
    add("| controller | DOF | F1, full | F2, full |" + "".join(f" k = {v.k:g} | ratio to F1 | ratio to F2 |"
                                                           for v in vessels))
    add("|---|---|---|---|" + "---|---|---|" * len(vessels))
    for c, dof, b, cells in preview.rows:
        b2 = float(st.f2_preview.metrics.loc[c, f"{dof}_rmse"])
        add(f"| {c} | {dof} ({units[dof]}) | {g(b)} | {g(b2)} |"
            + "".join(f" {g(x)} | {g(q, 3)} | {g(x / b2, 3)} |" for x, q in cells))
    add("")

    add("## `--nominal paper` on the scaled vessels\n")
    add("The paper's design model is its 125 kg vessel's (diag(m, m, I_z), Assumption 1). The hint is what "
        "`run` prints before it starts: the spectral radius of each controller's linear loop at rest on the "
        "plant's identified model; beside it the same radius on the vessel's own linear model at rest "
        "(M = k M_0, D = D_L of the scaled coefficients), and, for contrast, with the identified design "
        "model on that same plant.\n")
    add("| vessel | controller | status | u, v, r RMSE | hint: radius (identified plant) "
        "| radius on the vessel's own model | radius with `identified` |")
    add("|---|---|---|---|---|---|---|")
    for v in vessels:
        m = v.runs["paper"].metrics
        for c in CONTROLLERS:
            r = m.loc[c]
            rm = ", ".join(g(float(r[f"{d}_rmse"]), 3) for d, _ in DOFS)
            add(f"| k = {v.k:g} | {c} | {status(r, duration)} | {rm} | {g(v.hint_radii.get(c, math.nan), 4)} "
                f"| {g(v.true_radii_paper[c], 4)} | {g(v.true_radii_identified[c], 4)} |")
    add("")
    for v in vessels:
        add(f"k = {v.k:g}, the hint " + (f"(stderr of `run`): `vessel-cosim: warning: {v.hint_text}`" if v.hint_text
                                          else "was silent (every loop stable at rest)") + "\n")

    add("## Commentary\n")
    add(f"**Tracking.** {causal.total - len(causal.misses)} of {causal.total} RMSE entries of the "
        "identified-model runs are within 25 % of F1's with the `full` model; the largest deviation is "
        f"{pct(causal.worst[0], 3)} ({causal.worst[1]})." + (" Entries that miss the target:\n" if causal.misses
                                                               else "\n"))
    for v, c, dof, ratio in causal.misses:
        r = v.runs["causal"].metrics.loc[c]
        assert v.identified is not None
        add(f"- k = {v.k:g}, {c}, {dof}: ratio {g(ratio, 4)}; run status {status(r, duration)}; identified "
            f"M_hat error {pct(v.identified.M_err)}, D_hat error {pct(v.identified.D_err)}.")
    if causal.misses:
        add("")
    rate = reference_rate(SCENARIO)
    lag = ", ".join(f"{dof} {g(float(st.f1['causal'].metrics.loc['ga-dsta', f'{dof}_rmse']) / rate[dof], 3)}"
                    for dof, _ in DOFS)
    sat = [(v, c, float(v.runs[o].metrics.loc[c, "saturation_time"])) for v in vessels for o in ("causal", "preview")
           for c in CONTROLLERS]
    sat_any = [(v, c, t) for v, c, t in sat if not (math.isfinite(t) and t == 0.0)]
    limits = ("No thruster reached its limit in any identified-model run (saturated time 0 s in every one)"
              if not sat_any else "A thruster reached its limit in " + ", ".join(
                  f"k = {v.k:g} {c} ({g(t, 3)} s)" for v, c, t in sat_any))
    add("Why they agree so closely: with the causal reference the law is one sample behind a reference that "
        "changes, and that lag sets the RMSE: GA-DSTA's RMSE on F1 is this many times the RMS of the "
        f"reference's change per sample: {lag}; DSTA's and DSMR's reaching laws multiply it. With a design "
        "model that matches the plant's inertia, the TDE absorbs what the linear pair leaves out (the "
        "quadratic drag, the Coriolis terms, the surge damping that the short identification sees poorly: "
        "see its diagonal error above), so the lag is the same on any vessel. The agreement says that the "
        "identified model makes the loop on a 10 times heavier or lighter vessel with thrusters behave as the "
        "paper's loop on its own model; it does not say how well a vessel tracks beyond its thrust limits. "
        f"{limits}.\n")
    pmiss = [(v, c, dof, q, float(v.runs["preview"].metrics.loc[c, f"{dof}_rmse"])
              / float(st.f2_preview.metrics.loc[c, f"{dof}_rmse"])) for v, c, dof, q in preview.misses]
    text = (f"**With the preview reference** {preview.total - len(pmiss)} of {preview.total} entries are within "
            "25 % of F1's.")
    if pmiss:
        text += " The others, against F1 and against F2: " + "; ".join(
            f"k = {v.k:g} {c} {dof}: {g(q, 3)} x F1, {g(q2, 3)} x F2" for v, c, dof, q, q2 in pmiss) + "."
        if all(abs(q2 - 1.0) <= TOLERANCE for *_, q2 in pmiss):
            text += (" Each is within 25 % of F2's with its exact model: what separates them from F1 is the "
                     "nonlinear vessel (Coriolis and quadratic drag, which the TDE can only estimate from past "
                     "samples), not the identified model.")
        else:
            text += (" Those outside 25 % of F2's too are not explained by the nonlinear equations alone; the "
                     "identified model's errors (above) are the candidates.")
    add(text + "\n")
    paper_runs = [(v, c) for v in vessels for c in CONTROLLERS]
    paper_div = [(v, c) for v, c in paper_runs if bool(v.runs["paper"].metrics.loc[c, "diverged"])]
    paper_sat = [(v, c) for v, c in paper_runs if (v, c) not in paper_div]
    hinted = all(v.hint_radii and min(v.hint_radii.values()) >= 1.0 for v in vessels)
    own = all(min(v.true_radii_paper.values()) >= 1.0 for v in vessels)
    shares = [float(v.runs["paper"].metrics.loc[c, "saturation_time"]) / duration for v, c in paper_sat]
    if paper_sat and all(math.isfinite(x) for x in shares):
        others = (f"the other {len(paper_sat)} do not diverge only because the thrusters' limits bound the force: "
                  f"a thruster is at its limit {min(shares):.0%}-{max(shares):.0%} of the run, and their RMSE is "
                  "of the order of the reference itself")
    else:
        others = "for the others see the table"
    M_paper, _ = VesselParameters().nominal_model("paper")
    ratios = "; ".join(f"k = {v.k:g}: " + ", ".join(f"{x:.2g}" for x in np.diag(M_paper) / np.diag(v.params.M))
                       for v in vessels)
    add(f"**The paper's model.** On the scaled vessels {len(paper_div)} of {len(paper_runs)} "
        f"`--nominal paper` runs diverge (a velocity leaves its bound); {others}. "
        + ("The hint warned before every one of these runs, with a spectral radius above 1 for every "
           "controller on both vessels" if hinted else "The hint did not warn for every vessel (see the table)")
        + (", and the vessel's own linear model gives the same radii above 1. " if own else
           "; on the vessel's own linear model some radii are below 1 (see the table). ")
        + "The paper's M_hat = diag(m, m, I_z) is, entry by entry, this many times the vessel's diagonal "
          f"inertias (surge, sway, yaw): {ratios}. The radius is far larger where the model is heavier than "
          "the vessel; either way the nearly deadbeat TDE loop tolerates an M_hat only close to the plant's "
          "inertia, which the identified model is.\n")

    add("## Commands\n")
    add("```")
    add(st.f1_paper_s1.command)
    for r in (*st.f1.values(), st.f2_preview):
        add(r.command)
    for v in vessels:
        for o in ("causal", "preview", "paper"):
            add(v.runs[o].command)
    add("```\n")
    add("The identified models and their reports: " + ", ".join(
        f"`{rel(v.identified.report)}`" for v in vessels if v.identified is not None)
        + " (in the output folder, not committed).\n")
    return "\n".join(L)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True, type=Path, help="folder for the FMU, the runs and their outputs")
    ap.add_argument("--markdown", type=Path, help="where to write the result (default: OUT/scaled_vessel.md)")
    ap.add_argument("--fmu", type=Path, help="an existing ScaledVessel.fmu build (default: build it into OUT)")
    ap.add_argument("--build-only", action="store_true", help="only build OUT/ScaledVessel.fmu")
    args = ap.parse_args()
    command = shlex.join(["python", rel(Path(sys.argv[0])), *sys.argv[1:]])
    args.out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    fmu = args.fmu if args.fmu is not None else build_scaled_vessel(args.out)
    print(f"ScaledVessel: {rel(fmu)}")
    if args.build_only:
        return 0
    target = args.markdown if args.markdown is not None else args.out / "scaled_vessel.md"
    text = markdown(command, study(args.out, fmu), time.perf_counter() - t0, target)
    atomic_write_text(text, target)
    print(f"wrote {rel(target)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
