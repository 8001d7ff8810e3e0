"""The ``analyze`` study: plant linearisations, closed-loop analyses and Theorem 1, in one run.

For every plant and operating point: the plant FMU's linearisation (ME and CS) and its mismatch
to the design models; for every controller and option (nominal model, TDE order, reference): the
linear closed loop's poles, spectral radius, margins and sensitivities; for every DSTA gain set:
Theorem 1's LMI and ball radius, with the Lipschitz constant of Assumption 3 estimated from a
Scenario 1 run. :func:`run_analysis` writes ``analysis.json``, PNG figures and ``summary.md``
(:mod:`cosim.studies.analysis.report`). See ``docs/analysis.md``.
"""
from __future__ import annotations

import dataclasses
import json
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from controllers import CONTROLLER_NAMES, SlidingModeController
from cosim.core.errors import ConfigError
from cosim.core.io import atomic_write_text, confined, safe_name
from cosim.loop.closed_loop import plant_label
from cosim.studies.analysis.closed_loop import analyze_loop, gains_of
from cosim.studies.analysis.linearize import linearize_plant
from cosim.studies.analysis.lmi import require_cvxpy
from cosim.studies.analysis.mismatch import design_mismatch, format_mismatch
from cosim.studies.analysis.report import summary_markdown
from cosim.vessel.model import VesselParameters
from cosim.vessel.names import DERIVED_NOMINALS, FIDELITIES, NOMINAL_OPTIONS

__all__ = ["DEFAULT_POINTS", "AnalysisSettings", "run_analysis"]

#: (u0 m/s, v0 m/s, r0 rad/s) and where in the paper's scenarios the point comes from
DEFAULT_POINTS: tuple[tuple[tuple[float, float, float], str], ...] = (
    ((0.0, 0.0, 0.0), "rest: the initial state of both scenarios"),
    ((1.0, 0.0, 0.0), "slow ahead"),
    ((5.0, 0.0, 0.0), "cruise"),
    ((10.0, 0.0, round(math.pi / 4, 4)), "Scenario 1, end of phase 1: u_d = 0.1 t^2 = 10 m/s, r_d = pi/4"),
    ((-9.0, 1.4, 0.4), "Scenario 1, phase 2: u_d ~ -10 sin(0.1 t) + 5 cos(0.1 pi t) ~ -9, v_d = 2 sin(0.05 pi t), r_d = 0.4"),
    ((6.0, -1.5, 0.0), "Scenario 1, phase 3: u_d = 0.01 t^2 - 2 sin(0.05 pi t) ~ 4..11, v_d = -1.5"),
    ((1.5, 0.8, round(math.pi / 3, 4)), "Scenario 1, phase 4: |u_d| <= 2.4, |v_d| <= 0.8, r_d = pi/3"),
)




@dataclass
class AnalysisSettings:
    """What :func:`run_analysis` analyses (the ``vessel-cosim analyze`` options).

    Attributes
    ----------
    plants : fidelity names or FMU paths
    controllers : presets or gains TOML paths
    points : operating points (u0 m/s, v0 m/s, r0 rad/s), with ``point_notes`` saying where each comes from
    nominal, tde, reference : the controller options to analyse (every combination)
    tde_input : what the TDE is fed (one value; None: each plant's default); the actuators' lag in the
        loop is the plant's own (F3), else the design model's ``actuator_time_constant``
    designs : design models (NominalModel, docs/design_models.md) analysed beside the built-in ``nominal``
    step : sampling time T, s
    lipschitz : L_gamma of Assumption 3 per DOF (m/s^2); None estimates it from a ``scenario`` run
    environment : Environment, optional
        The sea of the linearisations and of the ``scenario`` run (docs/sea.md; default: calm, and the
        scenario's own)
    """

    plants: Sequence[str] = FIDELITIES
    controllers: Sequence[str] = CONTROLLER_NAMES
    points: Sequence[tuple[float, float, float]] = tuple(p for p, _ in DEFAULT_POINTS)
    point_notes: Sequence[str] = tuple(n for _, n in DEFAULT_POINTS)
    mapping: str | None = None
    nominal: Sequence[str] = NOMINAL_OPTIONS
    designs: Sequence[Any] = ()
    tde: Sequence[int] = (1, 2)
    reference: Sequence[str] = ("preview", "causal")
    tde_input: str | None = None      #: None: each plant's (delivered behind F3's thrusters, docs/controllers.md)
    step: float = 0.01
    fmi_version: int = 2
    lipschitz: tuple[float, float, float] | None = None
    scenario: str = "paper_s1"
    figures: bool = True
    command: str = field(default="vessel-cosim analyze")
    environment: Any = None


@dataclass
class _Controller:
    label: str
    gains: Any


def _resolve_controllers(specs: Sequence[str]) -> list[_Controller]:
    from controllers import make_controller
    from cosim.studies.runs.outputs import unique_labels
    labels = unique_labels(specs, lambda spec: spec if spec in CONTROLLER_NAMES else Path(spec).stem)
    out = []
    for spec, label in zip(specs, labels):
        ctrl = make_controller(spec)              # ConfigError for an unknown one
        out.append(_Controller(label, ctrl.gains))
    return out


def _check_plants(plants: Sequence[str], fmi_version: int) -> None:
    from cosim.vessel.plants import plant_fmu
    for p in plants:
        if p not in FIDELITIES:
            plant_fmu(p, fmi_version=fmi_version)     # FMUError: unknown plant / missing file


class _Bar:
    """The analysis's progress: a tqdm bar over its units of work (linearisations, closed-loop
    cases, Theorem 1 runs, figures) when ``show``, with the study's notes printed above it."""

    def __init__(self, total: int, show: bool, notes: Callable[[str], None] | None):
        from tqdm import tqdm
        self.bar = tqdm(total=total, desc="analyze", unit="step", disable=not show, leave=False, dynamic_ncols=True)
        self.notes = notes
        self.show = show
        self.total, self.done = total, 0

    def note(self, text: str) -> None:
        if self.notes is None:
            return
        if self.show:
            from tqdm import tqdm
            tqdm.write(text)
        else:
            self.notes(text)

    def step(self, what: str, n: int = 1) -> None:
        self.done += n
        self.bar.set_description_str(f"analyze: {what}", refresh=False)
        self.bar.update(n)

    def close(self) -> None:
        self.bar.close()


def _work(args, n_plants: int, n_points: int, controllers) -> int:
    """Units of work of the study, for the progress bar."""
    n_cases = n_plants * n_points * len(controllers) * len(args.nominal) * len(args.tde) * len(args.reference)
    dsta = sum(c.gains.law == "dsta" for c in controllers)
    n_lmi = dsta * n_plants * len(args.nominal) * sum(o != 0 for o in args.tde)
    n_fig = (n_plants + len(controllers) + 2 * n_plants * len(controllers)) if args.figures else 0
    return n_plants * n_points + n_cases + n_lmi + n_fig


def run_analysis(settings: AnalysisSettings, out: str | Path,
                 progress: Callable[[str], None] | None = None, bar: bool = False) -> dict[str, Any]:
    """Run the analyses of ``settings`` and write ``out/analysis.json``, figures, ``out/summary.md``.

    ``progress`` receives the study's notes (a line per linearisation); with ``bar`` a tqdm
    progress bar counts the units of work and the notes are printed above it.
    Returns the JSON document (plants' linearisations, closed-loop cases, Theorem 1)."""
    controllers0 = _resolve_controllers(settings.controllers)
    ticker = _Bar(_work(dataclasses.replace(settings, nominal=list(settings.nominal) + list(settings.designs)),
                        len(settings.plants), len(settings.points), controllers0), bar, progress)
    try:
        return _run_analysis(settings, out, ticker)
    finally:
        ticker.close()


def _run_analysis(settings: AnalysisSettings, out: str | Path, ticker: _Bar) -> dict[str, Any]:
    progress = ticker.note
    designs = {d.label: d for d in settings.designs}
    clash = [lab for lab in designs if lab in settings.nominal or lab in DERIVED_NOMINALS]
    if clash:
        raise ConfigError(f"design {clash[0]!r}: its label is also a --nominal option; relabel the design file")
    # from here on the design files are analysed as further nominal options, by label
    args = dataclasses.replace(settings, nominal=list(settings.nominal) + list(designs))
    t_start = time.time()
    points = [tuple(p) for p in args.points]
    point_notes = list(args.point_notes)
    if not (isinstance(args.step, float) and math.isfinite(args.step) and args.step > 0):
        raise ConfigError(f"step {args.step!r}: must be a positive number of seconds")
    plants = list(args.plants)
    _check_plants(plants, args.fmi_version)
    controllers = _resolve_controllers(args.controllers)
    if any(c.gains.law == "dsta" for c in controllers):
        require_cvxpy()     # before the runs: Theorem 1 is solved last
    lipschitz = args.lipschitz
    out = Path(out)
    T = float(args.step)
    params = VesselParameters()
    from cosim.studies.runs.outputs import unique_labels
    labels = unique_labels(plants, plant_label)
    # the design models per plant: the design files, and each plant's own identified model
    plant_designs: dict[str, dict[str, Any]] = {lab: dict(designs) for lab in labels}
    # a library vessel's built-in options are its own M and D (ConfigError for one it does not have)
    from cosim.vessel.library import design_source
    from cosim.vessel.nominal import builtin_nominal
    sources: dict[str, Any] = {}
    for plant, lab in zip(plants, labels):
        src = design_source(plant)
        sources[lab] = src or params
        if src is not None:
            for opt in args.nominal:
                if opt in NOMINAL_OPTIONS:
                    plant_designs[lab][opt] = builtin_nominal(opt, src)
    if "identified" in args.nominal:
        from cosim.studies.designs.identified import identified_design
        for plant, lab in zip(plants, labels):
            plant_designs[lab]["identified"] = identified_design(plant, out, mapping=args.mapping,
                                                                 fmi_version=args.fmi_version, T=T, progress=progress)
    if "robust" in args.nominal:
        raise ConfigError("--nominal robust: give the robust design to analyze as a design file (--design), "
                          "as `compare --nominal robust` writes it")

    # 1. plant linearisations (in the --environment's sea, docs/sea.md)
    from cosim.vessel.sea.plants import plant_environment_values
    lins: dict[tuple[str, int], Any] = {}
    for plant, lab in zip(plants, labels):
        sea = plant_environment_values(plant, args.environment, fmi_version=args.fmi_version, mapping=args.mapping)
        for i, nu0 in enumerate(points):
            lin = linearize_plant(plant, nu0, T=T, fmi_version=args.fmi_version, mapping=args.mapping,
                                  parameters=sea or None)
            lins[(lab, i)] = lin
            progress(format_mismatch(lin, sources[lab], list(plant_designs[lab].values())))
            ticker.step(f"linearising {lab}")

    # 2. closed-loop analyses
    cases: list[dict[str, Any]] = []
    analyses: dict[tuple, Any] = {}
    for lab in labels:
        for i, nu0 in enumerate(points):
            lin = lins[(lab, i)]
            P = lin.analysis_system()
            own = lin.actuator_time_constants           # F3's motor lag
            ti = args.tde_input or ("delivered" if own is not None else "commanded")
            if ti == "delivered" and own is None:
                raise ConfigError(f"--tde-input delivered: plant {lab!r} has no thrusters that report a delivered "
                                  "force; use --tde-input commanded")
            for c in controllers:
                for nom in args.nominal:
                    design = plant_designs[lab].get(nom)
                    act = own if own is not None else getattr(design, "actuator_time_constant", None)
                    # the paper's loop as before; the delivered TDE or a design model's lag: the actuated loop
                    loop_kw: dict[str, Any] = {} if ti == "commanded" and (own is not None or act is None) else \
                        {"tde_input": ti, "actuator": act, "delivered_mean": own is not None}
                    Pc = lin.lag_free_system() if loop_kw else P
                    for order in args.tde:
                        freq_done = None
                        for ref in args.reference:
                            with gains_of(c.label):
                                a = analyze_loop(Pc, c.gains, nominal=nom, tde_order=order, reference=ref,
                                                 params=params, frequency=freq_done is None, design=design,
                                                 labels={"plant": lab, "controller": c.label,
                                                         "point": i, "nu0": list(nu0), "tde_input": ti},
                                                 **loop_kw)
                            if freq_done is not None:
                                # d enters inside the loop: e/d and u_p/d do not depend on the
                                # reference block, so the peaks are those of the first option
                                a.S_peak, a.Ed_peak = freq_done.S_peak, freq_done.Ed_peak
                            else:
                                freq_done = a
                            analyses[(lab, i, c.label, nom, order, ref)] = a
                            cases.append(a.as_dict())
                            ticker.step("closed loops")

    # 3. Theorem 1 (DSTA gain sets)
    lmi_section = _theorem1(controllers, labels, plants, args, T, lipschitz, params, plant_designs, ticker)
    lmi_index = {(e["plant"], e["controller"], e["nominal"], e["tde_order"]): e for e in lmi_section["cases"]}
    for case in cases:
        e = lmi_index.get((case["plant"], case["controller"], case["nominal"], case["tde_order"]))
        case["lmi_feasible"] = None if e is None else e["feasible"]
        case["r_b"] = None if e is None else [d["r_b"] for d in e["per_dof"]]

    doc = {
        "tool": "vessel-cosim analyze",
        "command": args.command,
        "T": T,
        "fmi_version": args.fmi_version,
        "environment": (args.environment.describe() if args.environment is not None else "calm"),
        "operating_points": [{"index": i, "nu0": list(p), "note": n} for i, (p, n) in enumerate(zip(points, point_notes))],
        "plants": {lab: {"points": [{**lins[(lab, i)].as_dict(),
                                     "mismatch": design_mismatch(lins[(lab, i)], sources[lab], list(plant_designs[lab].values()))}
                                    for i in range(len(points))]} for lab in labels},
        "controllers": {c.label: {"law": c.gains.law, "gains": c.gains.as_dict()} for c in controllers},
        "options": {"nominal": list(args.nominal), "tde_order": list(args.tde), "reference": list(args.reference),
                    "tde_input": args.tde_input or "each plant's"},
        "closed_loop": cases,
        "lmi": lmi_section,
    }
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(json.dumps(_json_clean(doc), indent=1), out / "analysis.json")

    figures: list[str] = []
    if args.figures:
        figures = _figures(out, lins, analyses, labels, points, controllers, args, sources, ticker)
    summary = summary_markdown(doc, labels, points, point_notes, [c.label for c in controllers], args, figures)
    atomic_write_text(summary, out / "summary.md")
    doc["figures"] = figures
    doc["seconds"] = time.time() - t_start
    return doc


def _json_clean(x):
    """Replace non-finite floats by None (JSON has no inf/nan) recursively."""
    if isinstance(x, dict):
        return {k: _json_clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_clean(v) for v in x]
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def _theorem1(controllers, labels, plants, args, T, lipschitz, params, plant_designs, ticker) -> dict[str, Any]:
    """Theorem 1 per DSTA gain set and TDE order; L_gamma per (plant, nominal, TDE) from a run."""
    from cosim.loop.closed_loop import build_loop
    from cosim.studies.analysis.lmi import lipschitz_from_series, theorem1_gains
    from cosim.vessel.scenario import load_scenario
    out: dict[str, Any] = {"cases": [], "skipped": []}
    ref = args.reference[0]
    scenario = load_scenario(args.scenario)
    if args.environment is not None and not args.environment.is_calm:
        scenario = scenario.with_environment(args.environment)
    for c in controllers:
        if c.gains.law != "dsta":
            out["skipped"].append({"controller": c.label, "reason": "Theorem 1 is stated for the DSTA; "
                                   "the DSMR's reaching-law contraction is |1 - q T| per DOF",
                                   "contraction": [abs(1 - q * T) for q in c.gains.q]})
            continue
        for plant, lab in zip(plants, labels):
            for nom in args.nominal:
                for order in args.tde:
                    if order == 0:
                        continue
                    note = "given with --lipschitz"
                    diverged = None
                    if lipschitz is not None:
                        Lg = list(lipschitz)
                    else:
                        design = plant_designs[lab].get(nom)
                        loop = build_loop(scenario, plant, c.gains, reference=ref,
                                          nominal=None if design else nom, design=design,
                                          tde_order=order, fmi_version=args.fmi_version, mapping=args.mapping)
                        try:
                            res = loop.run()
                            ctrl = loop.controller      # build_loop's: a sliding-mode controller
                            assert isinstance(ctrl, SlidingModeController)
                            model = ctrl.model
                        finally:
                            loop.close()
                        diverged = res.diverged
                        if res.diverged:
                            Lg = [math.inf] * 3
                            note = (f"{args.scenario} run diverged at t = {res.diverged_at:.2f} s: "
                                    "Assumption 3 fails, r_b unbounded")
                        else:
                            s = res.series
                            n = len(s) - 1
                            Lg = lipschitz_from_series(s[["u", "v", "r"]].to_numpy()[:n],
                                                       s[["tau_X", "tau_Y", "tau_N"]].to_numpy()[:n], model).tolist()
                            note = f"max |Gamma(k) - Gamma(k-1)| / T along a {args.scenario} run ({ref} reference)"
                    with gains_of(c.label):
                        g = theorem1_gains(c.gains, T=T, L_gamma=Lg, tde_order=order)
                    e = {"plant": lab, "controller": c.label, "nominal": nom, "tde_order": order,
                         "L_gamma_source": note, "run_diverged": diverged, **g.as_dict()}
                    out["cases"].append(e)
                    ticker.step("Theorem 1")
    return out


def _figures(out: Path, lins, analyses, labels, points, controllers, args, sources, ticker) -> list[str]:
    from cosim.studies.analysis import figures as F

    files: list[str] = []
    for lab in labels:
        fig = F.linearization_figure([lins[(lab, i)] for i in range(len(points))], sources[lab])
        files.append(F.save(fig, confined(out, f"linearization_{safe_name(lab)}.png")).name)
        ticker.step("figures")
    ref0 = args.reference[0]
    for c in controllers:
        rho = {(lab, i, nom, order): analyses[(lab, i, c.label, nom, order, ref0)].spectral_radius
               for lab in labels for i in range(len(points)) for nom in args.nominal for order in args.tde}
        fig = F.stability_map_figure(rho, c.label, labels, points, args.nominal, args.tde)
        files.append(F.save(fig, confined(out, f"stability_{safe_name(c.label)}.png")).name)
        ticker.step("figures")
    # pole-zero and Bode figures at one representative point: u0 = 5 m/s if analysed, else the first
    ip = next((i for i, p in enumerate(points) if tuple(p) == (5.0, 0.0, 0.0)), 0)
    for lab in labels:
        for c in controllers:
            sel = {(nom, order): analyses[(lab, ip, c.label, nom, order, ref0)]
                   for nom in args.nominal for order in args.tde}
            where = f"{lab}, {c.label}, nu0 = {F.point_label(points[ip])}"
            files.append(F.save(F.pzmap_figure(sel, f"Closed-loop poles: {where}"),
                                confined(out, f"pzmap_{safe_name(lab)}_{safe_name(c.label)}.png")).name)
            files.append(F.save(F.bode_figure(sel, f"Disturbance sensitivity (stable loops): {where}"),
                                confined(out, f"bode_{safe_name(lab)}_{safe_name(c.label)}.png")).name)
            ticker.step("figures", 2)
    return files
