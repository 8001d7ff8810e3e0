"""The ``analyze`` study's ``summary.md``: what the computed cases say, in tables."""
from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from cosim.vessel.names import FIDELITY_IDS, NOMINAL_OPTIONS

__all__ = ["summary_markdown"]


def _fmt_point(p) -> str:
    return "(" + ", ".join(f"{x:g}" for x in p) + ")"


def _at_points(n: int) -> str:
    """Where a claim holds, in words that do not claim more points than were analysed."""
    return f"at every one of the {n} operating points" if n > 1 else "at the one operating point analysed (P0)"


def _with_orders(orders: Sequence[int]) -> str:
    if len(orders) > 1:
        return f"with every analysed TDE order ({', '.join(map(str, orders))})"
    return f"with TDE order {orders[0]} (the only one analysed)"


def scope_text(labels: Sequence[str], controllers: Sequence[str], points: Sequence, args: Any) -> str:
    """Which plants, controllers, operating points and options the summary's claims cover."""
    n = len(points)
    return (f"Scope: plants {', '.join(labels)}; controllers {', '.join(controllers)}; {n} operating "
            f"point{'s' * (n != 1)} (below); nominal options {', '.join(args.nominal)}; TDE orders "
            f"{', '.join(map(str, args.tde))}; reference options {', '.join(args.reference)} (the tables use "
            f"`{args.reference[0]}`; the poles do not depend on it, section 3). A claim below covers "
            "these and nothing else.\n")


def summary_markdown(doc: dict[str, Any], labels: Sequence[str], points: Sequence, point_notes: Sequence[str],
                     controllers: Sequence[str], args: Any, figures: Sequence[str]) -> str:
    """The summary of an analysis document (``args``: the :class:`AnalysisSettings`)."""
    cases = doc["closed_loop"]
    ref0 = args.reference[0]
    by = {(c["plant"], c["point"], c["controller"], c["nominal"], c["tde_order"], c["reference"]): c for c in cases}
    L: list[str] = []
    L.append("# Linearised analysis: summary\n")
    L.append(f"Produced by `vessel-cosim analyze` (T = {doc['T']} s). Every number below is computed "
             "from the plant FMUs' linearisations and the controllers' linear part (see "
             "`docs/analysis.md`); `analysis.json` holds all of them.\n")
    L.append(scope_text(labels, controllers, points, args))
    L.append("Operating points (u0 m/s, v0 m/s, r0 rad/s):\n")
    for i, (p, n) in enumerate(zip(points, point_notes)):
        L.append(f"- P{i} {_fmt_point(p)}: {n}")
    L.append("")
    L.append("Stability criterion: the linear closed loop (plant linearisation from the CS map, "
             "controller's linear part, |s|^(1/2) sgn s and sgn s as bounded inputs) is stable iff "
             "its spectral radius rho < 1.\n")

    # Q1: paper nominal model
    L.append("## 1. With the paper's nominal model: where are the analysed gain sets stable?\n")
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
                    rhos = [by[(lab, i, c, "paper", order, ref0)]["spectral_radius"] for i in range(len(points))]
                    st = [i for i, r in enumerate(rhos) if r < 1]
                    if len(points) == 1:
                        cells.append(f"stable at P0 (rho = {rhos[0]:.3f})" if st else
                                     f"**unstable at P0** (rho = {rhos[0]:.3f})")
                    elif len(st) == len(points):
                        cells.append(f"stable at all {len(points)} (rho <= {max(rhos):.3f})")
                    elif not st:
                        cells.append(f"**unstable at all {len(points)}** (rho >= {min(rhos):.3f})")
                    else:
                        un = [f"P{i}" for i in range(len(points)) if i not in st]
                        cells.append(f"stable at {len(st)}/{len(points)}; **unstable at {', '.join(un)}** "
                                     f"(rho max {max(rhos):.3f})")
                L.append(f"| {c} | {order} | " + " | ".join(cells) + " |")
        L.append("")
        L.append("Spectral radius per operating point (nominal `paper`):\n")
        L.append("| controller | TDE | plant | " + " | ".join(f"P{i}" for i in range(len(points))) + " |")
        L.append("|" + "---|" * (3 + len(points)))
        for c in controllers:
            for order in args.tde:
                for lab in labels:
                    vals = []
                    for i in range(len(points)):
                        r = by[(lab, i, c, "paper", order, ref0)]["spectral_radius"]
                        vals.append(f"**{r:.4f}**" if r >= 1 else f"{r:.4f}")
                    L.append(f"| {c} | {order} | {lab} | " + " | ".join(vals) + " |")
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
                    rhos = [by[("nonlinear", i, c, nom, order, ref0)]["spectral_radius"] for i in range(len(points))]
                    ok = sum(r < 1 for r in rhos)
                    cells.append(f"{ok}/{len(points)} stable, rho in [{min(rhos):.3f}, {max(rhos):.3f}]")
                    if ok == len(points):
                        verdict.setdefault(nom, []).append(f"{c}/TDE {order}")
                L.append(f"| {c} | {order} | " + " | ".join(cells) + " |")
        L.append("")
        combos = [f"{c}/TDE {o}" for c in controllers for o in args.tde]
        where = _at_points(len(points))
        sets = (f"every analysed gain set ({', '.join(controllers)})" if len(controllers) > 1
                else f"the one analysed gain set ({controllers[0]})")
        for nom in args.nominal:
            got = verdict.get(nom, [])
            if len(got) == len(combos):
                L.append(f"- **`{nom}` makes {sets} stable on F2 {where} {_with_orders(list(args.tde))}.**")
            elif got:
                L.append(f"- `{nom}` makes these stable on F2 {where}: {', '.join(got)}; "
                         f"not: {', '.join(x for x in combos if x not in got)}.")
            else:
                L.append(f"- `{nom}`: none of {', '.join(combos)} is stable on F2 {where}.")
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
        law_order = (e["controller"], e["tde_order"])
        if law_order in seen:
            continue
        seen.add(law_order)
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
                if o not in m:            # a library vessel without this built-in pair
                    cells.append("n/a")
                    continue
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
