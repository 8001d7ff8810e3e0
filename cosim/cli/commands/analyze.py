"""``vessel-cosim analyze``: linearised analyses with python-control beside the closed-loop runs.

For every plant and operating point: the plant FMU's linearisation (ME and CS) and its mismatch
to the design models; for every controller and option (nominal model, TDE order, reference): the
linear closed loop's poles, spectral radius, margins and sensitivities; for every DSTA gain set:
Theorem 1's LMI and ball radius, with the Lipschitz constant of Assumption 3 estimated from a
Scenario 1 run. Writes ``DIR/analysis.json``, PNG figures and ``DIR/summary.md``. See
``docs/analysis.md``.

Examples::

    vessel-cosim analyze --out results/analysis                  # everything, default points
    vessel-cosim analyze --plant nonlinear --controller ga-dsta --at 5,0,0 --out /tmp/a
"""
from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from cosim.core.errors import ConfigError
from controllers import CONTROLLER_NAMES
from cosim.vessel.names import FIDELITIES, FIDELITY_IDS, NOMINAL_OPTIONS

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


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--plant", nargs="+", metavar="PLANT", default=None,
                   help=f"plant(s): {', '.join(FIDELITIES)} or PATH.fmu (default: all four fidelities)")
    p.add_argument("--mapping", metavar="FILE", default=None,
                   help="plant mapping TOML for an external FMU (see docs/plant_mapping.md)")
    p.add_argument("--controller", nargs="+", metavar="CTRL", default=None,
                   help="ga-dsta, dsta, dsmr or GAINS.toml (default: the paper's three Table 3 sets)")
    p.add_argument("--at", action="append", metavar="u0,v0,r0", default=None,
                   help="operating point in m/s, m/s, rad/s (repeatable; default: points covering the "
                        "paper's scenarios, listed in summary.md)")
    p.add_argument("--nominal", nargs="+", choices=NOMINAL_OPTIONS, default=list(NOMINAL_OPTIONS),
                   help="nominal-model options (default: all)")
    p.add_argument("--tde", nargs="+", type=int, choices=(0, 1, 2), default=[1, 2],
                   help="TDE orders (default: 1 2)")
    p.add_argument("--reference", nargs="+", choices=("preview", "causal"), default=["preview", "causal"],
                   help="reference options (default: both)")
    p.add_argument("--step", type=float, default=0.01, help="sampling time T, s (default 0.01)")
    p.add_argument("--fmi-version", type=int, choices=(2, 3), default=2, help="FMI version of our plant FMUs")
    p.add_argument("--lipschitz", metavar="Lu,Lv,Lr", default=None,
                   help="L_gamma of Assumption 3 per DOF, m/s^2 (default: estimated from a Scenario 1 run)")
    p.add_argument("--scenario", default="paper_s1",
                   help="scenario of the run that estimates L_gamma (default paper_s1)")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")


def parse_point(text: str) -> tuple[float, float, float]:
    """``"u0,v0,r0"`` -> three finite floats; ConfigError naming the bad value."""
    parts = [s.strip() for s in str(text).split(",")]
    try:
        vals = tuple(float(s) for s in parts)
    except ValueError:
        vals = ()
    if len(vals) != 3 or not all(math.isfinite(x) for x in vals):
        raise ConfigError(f"--at {text!r}: expected three numbers u0,v0,r0 (m/s, m/s, rad/s), e.g. --at 5,0,0")
    return vals  # type: ignore[return-value]


def _parse_triple(text: str, flag: str) -> tuple[float, float, float]:
    try:
        vals = tuple(float(s) for s in text.split(","))
    except ValueError:
        vals = ()
    if len(vals) != 3 or not all(math.isfinite(x) and x >= 0 for x in vals):
        raise ConfigError(f"{flag} {text!r}: expected three non-negative numbers separated by commas")
    return vals  # type: ignore[return-value]


@dataclass
class _Controller:
    label: str
    gains: Any


def _resolve_controllers(specs: Sequence[str]) -> list[_Controller]:
    from controllers import make_controller
    out = []
    for spec in specs:
        ctrl = make_controller(spec)              # ConfigError for an unknown one
        label = spec if spec in CONTROLLER_NAMES else Path(spec).stem
        out.append(_Controller(label, ctrl.gains))
    return out


def _check_plants(plants: Sequence[str], fmi_version: int) -> None:
    from cosim.vessel.plants import plant_fmu
    for p in plants:
        if p not in FIDELITIES:
            plant_fmu(p, fmi_version=fmi_version)     # FMUError: unknown plant / missing file


def _finite(x):
    if x is None:
        return None
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def run(args: argparse.Namespace) -> int:
    from cosim.studies.analysis.closed_loop import analyze_loop
    from cosim.studies.analysis.linearize import format_mismatch, linearize_plant
    from cosim.loop.closed_loop import plant_label
    from cosim.core.io import atomic_write_text
    from cosim.vessel.model import VesselParameters

    t_start = time.time()
    if args.at:
        points = [parse_point(a) for a in args.at]
        point_notes = ["given with --at"] * len(points)
    else:
        points = [p for p, _ in DEFAULT_POINTS]
        point_notes = [n for _, n in DEFAULT_POINTS]
    if not (isinstance(args.step, float) and math.isfinite(args.step) and args.step > 0):
        raise ConfigError(f"--step {args.step!r}: must be a positive number of seconds")
    plants = list(args.plant or FIDELITIES)
    _check_plants(plants, args.fmi_version)
    controllers = _resolve_controllers(args.controller or CONTROLLER_NAMES)
    lipschitz = _parse_triple(args.lipschitz, "--lipschitz") if args.lipschitz else None
    out = Path(args.out)
    T = float(args.step)
    params = VesselParameters()
    labels = [plant_label(p) for p in plants]

    # 1. plant linearisations
    lins: dict[tuple[str, int], Any] = {}
    for plant, lab in zip(plants, labels):
        for i, nu0 in enumerate(points):
            lin = linearize_plant(plant, nu0, T=T, fmi_version=args.fmi_version, mapping=args.mapping)
            lins[(lab, i)] = lin
            print(format_mismatch(lin, params))

    # 2. closed-loop analyses
    cases: list[dict[str, Any]] = []
    analyses: dict[tuple, Any] = {}
    for lab in labels:
        for i, nu0 in enumerate(points):
            P = lins[(lab, i)].analysis_system()
            for c in controllers:
                for nom in args.nominal:
                    for order in args.tde:
                        freq_done = None
                        for ref in args.reference:
                            a = analyze_loop(P, c.gains, nominal=nom, tde_order=order, reference=ref,
                                             params=params, frequency=freq_done is None,
                                             labels={"plant": lab, "controller": c.label,
                                                     "point": i, "nu0": list(nu0)})
                            if freq_done is not None:
                                # d enters inside the loop: e/d and u_p/d do not depend on the
                                # reference block, so the peaks are those of the first option
                                a.S_peak, a.Ed_peak = freq_done.S_peak, freq_done.Ed_peak
                            else:
                                freq_done = a
                            analyses[(lab, i, c.label, nom, order, ref)] = a
                            cases.append(a.as_dict())

    # 3. Theorem 1 (DSTA gain sets)
    lmi_section = _theorem1(controllers, labels, plants, args, T, lipschitz, params)
    lmi_index = {(e["plant"], e["controller"], e["nominal"], e["tde_order"]): e for e in lmi_section["cases"]}
    for case in cases:
        e = lmi_index.get((case["plant"], case["controller"], case["nominal"], case["tde_order"]))
        case["lmi_feasible"] = None if e is None else e["feasible"]
        case["r_b"] = None if e is None else [d["r_b"] for d in e["per_dof"]]

    doc = {
        "tool": "vessel-cosim analyze",
        "command": _command_line(args),
        "T": T,
        "fmi_version": args.fmi_version,
        "operating_points": [{"index": i, "nu0": list(p), "note": n} for i, (p, n) in enumerate(zip(points, point_notes))],
        "plants": {lab: {"points": [lins[(lab, i)].as_dict(params) for i in range(len(points))]} for lab in labels},
        "controllers": {c.label: {"law": c.gains.law, "gains": c.gains.as_dict()} for c in controllers},
        "options": {"nominal": list(args.nominal), "tde_order": list(args.tde), "reference": list(args.reference)},
        "closed_loop": cases,
        "lmi": lmi_section,
    }
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(json.dumps(_json_clean(doc), indent=1), out / "analysis.json")

    figures: list[str] = []
    if not args.no_figures:
        figures = _figures(out, lins, analyses, labels, points, controllers, args, params)
    summary = _summary(doc, labels, points, point_notes, controllers, args, figures)
    atomic_write_text(summary, out / "summary.md")
    print(f"wrote {out / 'analysis.json'}, {out / 'summary.md'} and {len(figures)} figures "
          f"in {time.time() - t_start:.1f} s")
    return 0


def _command_line(args) -> str:
    """The canonical command line that reproduces this analysis."""
    parts = ["vessel-cosim analyze"]
    if args.plant:
        parts.append("--plant " + " ".join(args.plant))
    if args.mapping:
        parts.append(f"--mapping {args.mapping}")
    if args.controller:
        parts.append("--controller " + " ".join(args.controller))
    for a in args.at or ():
        parts.append(f"--at {a}")
    parts.append("--nominal " + " ".join(args.nominal))
    parts.append("--tde " + " ".join(map(str, args.tde)))
    parts.append("--reference " + " ".join(args.reference))
    if args.lipschitz:
        parts.append(f"--lipschitz {args.lipschitz}")
    parts.append(f"--out {args.out}")
    return " ".join(parts)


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


def _theorem1(controllers, labels, plants, args, T, lipschitz, params) -> dict[str, Any]:
    """Theorem 1 per DSTA gain set and TDE order; L_gamma per (plant, nominal, TDE) from a run."""
    from cosim.studies.analysis.lmi import lipschitz_from_series, theorem1_gains
    from cosim.loop.closed_loop import build_loop

    out: dict[str, Any] = {"cases": [], "skipped": []}
    ref = args.reference[0]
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
                        loop = build_loop(args.scenario, plant, c.gains, reference=ref, nominal=nom,
                                          tde_order=order, fmi_version=args.fmi_version, mapping=args.mapping)
                        try:
                            res = loop.run()
                            model = loop.controller.model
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
                    g = theorem1_gains(c.gains, T=T, L_gamma=Lg, tde_order=order)
                    e = {"plant": lab, "controller": c.label, "nominal": nom, "tde_order": order,
                         "L_gamma_source": note, "run_diverged": diverged, **g.as_dict()}
                    out["cases"].append(e)
    return out


def _figures(out: Path, lins, analyses, labels, points, controllers, args, params) -> list[str]:
    from cosim.studies.analysis import figures as F

    files: list[str] = []
    for lab in labels:
        fig = F.linearization_figure([lins[(lab, i)] for i in range(len(points))], params)
        files.append(F.save(fig, out / f"linearization_{lab}.png").name)
    ref0 = args.reference[0]
    for c in controllers:
        rho = {(lab, i, nom, order): analyses[(lab, i, c.label, nom, order, ref0)].spectral_radius
               for lab in labels for i in range(len(points)) for nom in args.nominal for order in args.tde}
        fig = F.stability_map_figure(rho, c.label, labels, points, args.nominal, args.tde)
        files.append(F.save(fig, out / f"stability_{c.label}.png").name)
    # pole-zero and Bode figures at one representative point: u0 = 5 m/s if analysed, else the first
    ip = next((i for i, p in enumerate(points) if tuple(p) == (5.0, 0.0, 0.0)), 0)
    for lab in labels:
        for c in controllers:
            sel = {(nom, order): analyses[(lab, ip, c.label, nom, order, ref0)]
                   for nom in args.nominal for order in args.tde}
            where = f"{lab}, {c.label}, nu0 = {F.point_label(points[ip])}"
            files.append(F.save(F.pzmap_figure(sel, f"Closed-loop poles: {where}"),
                                out / f"pzmap_{lab}_{c.label}.png").name)
            files.append(F.save(F.bode_figure(sel, f"Disturbance sensitivity (stable loops): {where}"),
                                out / f"bode_{lab}_{c.label}.png").name)
    return files


# -- summary ---------------------------------------------------------------------------------------
def _fmt_point(p) -> str:
    return "(" + ", ".join(f"{x:g}" for x in p) + ")"


def _summary(doc, labels, points, point_notes, controllers, args, figures) -> str:
    cases = doc["closed_loop"]
    ref0 = args.reference[0]
    by = {(c["plant"], c["point"], c["controller"], c["nominal"], c["tde_order"], c["reference"]): c for c in cases}
    L: list[str] = []
    L.append("# Linearised analysis: summary\n")
    L.append(f"Produced by `vessel-cosim analyze` (T = {doc['T']} s). Every number below is computed "
             "from the plant FMUs' linearisations and the controllers' linear part (see "
             "`docs/analysis.md`); `analysis.json` holds all of them.\n")
    L.append("Operating points (u0 m/s, v0 m/s, r0 rad/s):\n")
    for i, (p, n) in enumerate(zip(points, point_notes)):
        L.append(f"- P{i} {_fmt_point(p)}: {n}")
    L.append("")
    L.append("Stability criterion: the linear closed loop (plant linearisation from the CS map, "
             "controller's linear part, |s|^(1/2) sgn s and sgn s as bounded inputs) is stable iff "
             "its spectral radius rho < 1.\n")

    # Q1: paper nominal model
    L.append("## 1. With the paper's nominal model: where are the Table 3 gain sets stable?\n")
    if "paper" not in args.nominal:
        L.append("The `paper` nominal option was not analysed (see --nominal).\n")
    else:
        head = "| controller | TDE order | " + " | ".join(f"{lab} ({FIDELITY_IDS.get(lab, 'ext')})" for lab in labels) + " |"
        L.append(head)
        L.append("|" + "---|" * (2 + len(labels)))
        for c in controllers:
            for order in args.tde:
                cells = []
                for lab in labels:
                    rhos = [by[(lab, i, c.label, "paper", order, ref0)]["spectral_radius"] for i in range(len(points))]
                    st = [i for i, r in enumerate(rhos) if r < 1]
                    if len(st) == len(points):
                        cells.append(f"stable at all {len(points)} (rho <= {max(rhos):.3f})")
                    elif not st:
                        cells.append(f"**unstable at all {len(points)}** (rho >= {min(rhos):.3f})")
                    else:
                        un = [f"P{i}" for i in range(len(points)) if i not in st]
                        cells.append(f"stable at {len(st)}/{len(points)}; **unstable at {', '.join(un)}** "
                                     f"(rho max {max(rhos):.3f})")
                L.append(f"| {c.label} | {order} | " + " | ".join(cells) + " |")
        L.append("")
        L.append("Spectral radius per operating point (nominal `paper`):\n")
        L.append("| controller | TDE | plant | " + " | ".join(f"P{i}" for i in range(len(points))) + " |")
        L.append("|" + "---|" * (3 + len(points)))
        for c in controllers:
            for order in args.tde:
                for lab in labels:
                    vals = []
                    for i in range(len(points)):
                        r = by[(lab, i, c.label, "paper", order, ref0)]["spectral_radius"]
                        vals.append(f"**{r:.4f}**" if r >= 1 else f"{r:.4f}")
                    L.append(f"| {c.label} | {order} | {lab} | " + " | ".join(vals) + " |")
        L.append("")

    # Q2: which nominal option makes them stable on F2
    L.append("## 2. Which nominal-model option makes them stable on F2 (nonlinear)?\n")
    if "nonlinear" not in labels:
        L.append("F2 (`nonlinear`) was not analysed (see --plant).\n")
    else:
        L.append("| controller | TDE order | " + " | ".join(f"`{o}`" for o in args.nominal) + " |")
        L.append("|" + "---|" * (2 + len(args.nominal)))
        verdict: dict[str, list[str]] = {}
        for c in controllers:
            for order in args.tde:
                cells = []
                for nom in args.nominal:
                    rhos = [by[("nonlinear", i, c.label, nom, order, ref0)]["spectral_radius"] for i in range(len(points))]
                    ok = sum(r < 1 for r in rhos)
                    cells.append(f"{ok}/{len(points)} stable, rho in [{min(rhos):.3f}, {max(rhos):.3f}]")
                    if ok == len(points):
                        verdict.setdefault(nom, []).append(f"{c.label}/TDE {order}")
                L.append(f"| {c.label} | {order} | " + " | ".join(cells) + " |")
        L.append("")
        combos = [f"{c.label}/TDE {o}" for c in controllers for o in args.tde]
        for nom in args.nominal:
            got = verdict.get(nom, [])
            if len(got) == len(combos):
                L.append(f"- **`{nom}` makes every analysed gain set stable on F2 at every operating point "
                         f"with every analysed TDE order.**")
            elif got:
                L.append(f"- `{nom}` makes these stable on F2 at every operating point: {', '.join(got)}; "
                         f"not: {', '.join(x for x in combos if x not in got)}.")
            else:
                L.append(f"- `{nom}`: no analysed gain set is stable on F2 at every operating point.")
        L.append("")

    # reference option
    if len(args.reference) > 1:
        diffs = []
        for key, c in by.items():
            if key[5] == args.reference[0]:
                other = by.get(key[:5] + (args.reference[1],))
                if other is not None:
                    diffs.append(abs(c["spectral_radius"] - other["spectral_radius"]))
        L.append("## 3. Reference option\n")
        L.append(f"The reference enters outside the feedback path, so the poles do not depend on it: the "
                 f"largest difference in rho between `{args.reference[0]}` and `{args.reference[1]}` over all "
                 f"{len(diffs)} cases is {max(diffs) if diffs else float('nan'):.1e}. The option changes "
                 "the tracking response only (a step reaches s one sample later with `causal`).\n")

    # LMI
    L.append("## 4. Theorem 1 (LMI)\n")
    lmi = doc["lmi"]
    seen = set()
    for e in lmi["cases"]:
        key = (e["controller"], e["tde_order"])
        if key in seen:
            continue
        seen.add(key)
        dofs = e["per_dof"]
        L.append(f"- {e['controller']}, TDE order {e['tde_order']}: LMI "
                 f"{'feasible' if e['feasible'] else '**infeasible**'} per DOF "
                 + ", ".join(f"{d['dof']}: {'yes' if d['feasible'] else 'no'} (r_max = {d['r_max']:.4f})" for d in dofs)
                 + ". The LMI depends on (K_1, K_2) only: it certifies max(K_1, K_2) < sqrt(1 - r).")
    if lmi["cases"]:
        L.append("")
        L.append("Ball radius r_b = sigma / r (bound on limsup V >= s^2; the paper's printed sigma / (1 - r) is in "
                 "`analysis.json` as `r_b_as_printed`), with L_gamma from a run of the same loop:\n")
        L.append("| controller | plant | nominal | TDE | L_gamma (m/s^2) u, v, r | r_b u, v, r |")
        L.append("|---|---|---|---|---|---|")
        for e in lmi["cases"]:
            lg = ", ".join("inf" if x is None else f"{x:.3g}" for x in e["L_gamma"])
            rb = ", ".join("unbounded" if d["r_b"] is None else f"{d['r_b']:.3g}" for d in e["per_dof"])
            L.append(f"| {e['controller']} | {e['plant']} | {e['nominal']} | {e['tde_order']} | {lg} | {rb} |")
        L.append("")
    for s in lmi["skipped"]:
        L.append(f"- {s['controller']}: {s['reason']} = {', '.join(f'{x:.3f}' for x in s['contraction'])}.")
    L.append("")

    # plant linearisation
    L.append("## 5. Plant linearisations\n")
    L.append("| plant | point | CS vs c2d(ME): ‖ΔA‖₂ | " + " | ".join(
        f"`{o}`: ‖Φ − A_d‖₂/T (1/s); eig(Γ B_d⁻¹)" for o in NOMINAL_OPTIONS) + " |")
    L.append("|" + "---|" * (3 + len(NOMINAL_OPTIONS)))
    for lab in labels:
        for i, pt in enumerate(doc["plants"][lab]["points"]):
            m = pt["mismatch"]
            c2d = m.get("cs_vs_c2d", {}).get("dA")
            cells = []
            for o in NOMINAL_OPTIONS:
                e = m[o]["cs"]
                g = ", ".join(f"{a:.3g}" for a, _ in e["tde_gain_eigenvalues"])
                cells.append(f"{e['dA']:.3g}; {g}")
            L.append(f"| {lab} | P{i} | {'-' if c2d is None else f'{c2d:.1e}'} | " + " | ".join(cells) + " |")
    L.append("")
    L.append("eig(Γ B_d⁻¹) is the fraction of a commanded one-step velocity change that the plant delivers; "
             "the TDE needs it well inside (0, 2) (order 1) and tighter for order 2.\n")
    if figures:
        L.append("## Figures\n")
        for f in figures:
            L.append(f"- `{f}`")
        L.append("")
    return "\n".join(L) + "\n"
