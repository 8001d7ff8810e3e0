"""``vessel-cosim analyze``: linearised analyses with python-control beside the closed-loop runs.

For every plant and operating point: the plant FMU's linearisation (ME and CS) and its mismatch
to the design models; for every controller and option (nominal model, TDE order, reference): the
linear closed loop's poles, spectral radius, margins and sensitivities; for every DSTA gain set:
Theorem 1's LMI and ball radius, with the Lipschitz constant of Assumption 3 estimated from a
Scenario 1 run. Writes ``DIR/analysis.json``, PNG figures and ``DIR/summary.md``
(:func:`cosim.studies.analysis.study.run_analysis`). See ``docs/analysis.md``.

Examples::

    vessel-cosim analyze --out results/analysis                  # everything, default points
    vessel-cosim analyze --plants nonlinear --controllers ga-dsta,dsta --at 5,0,0 --out /tmp/a
"""
from __future__ import annotations

import argparse
import math
from pathlib import Path

__all__ = ["add_arguments", "parse_point", "run"]

from cosim.cli.options import (
    add_controller_options,
    add_controllers_option,
    add_environment_option,
    add_figures_option,
    add_out_option,
    add_plant_options,
    add_points_option,
    add_progress_option,
    environment_option,
    parse_point,
    positive_float,
)
from cosim.core.errors import ConfigError
from cosim.vessel.names import FIDELITIES


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_plant_options(p, default=FIDELITIES, multiple=True)
    add_environment_option(p)
    add_controllers_option(p)
    add_points_option(p, "seven points covering the paper's scenarios, listed in summary.md")
    add_controller_options(p, multiple=True)
    p.add_argument("--step", type=positive_float, default=0.01, metavar="T",
                   help="sampling time T, s (default: 0.01)")
    p.add_argument("--lipschitz", metavar="Lu,Lv,Lr", default=None,
                   help="L_gamma of Assumption 3 per DOF, m/s^2 (default: estimated from a run of --scenario)")
    p.add_argument("--scenario", default="paper_s1",
                   help="scenario of the run that estimates L_gamma (default: paper_s1)")
    add_figures_option(p)
    add_progress_option(p)
    add_out_option(p)


def _parse_triple(text: str, flag: str) -> tuple[float, float, float]:
    try:
        vals = tuple(float(s) for s in text.split(","))
    except ValueError:
        vals = ()
    if len(vals) != 3 or not all(math.isfinite(x) and x >= 0 for x in vals):
        raise ConfigError(f"{flag} {text!r}: expected three non-negative numbers separated by commas")
    return vals


def run(args: argparse.Namespace) -> int:
    from cosim.studies.analysis.study import DEFAULT_POINTS, AnalysisSettings, run_analysis
    from cosim.vessel.nominal import load_design

    if args.at:
        points = [parse_point(a) for a in args.at]
        notes = ["given with --at"] * len(points)
    else:
        points = [p for p, _ in DEFAULT_POINTS]
        notes = [n for _, n in DEFAULT_POINTS]
    settings = AnalysisSettings(
        plants=list(args.plants), controllers=list(args.controllers),
        points=points, point_notes=notes, mapping=args.mapping, nominal=list(args.nominal),
        designs=[load_design(f) for f in args.design],
        tde=list(args.tde), reference=list(args.reference), tde_input=args.tde_input, step=args.step,
        fmi_version=args.fmi_version,
        lipschitz=_parse_triple(args.lipschitz, "--lipschitz") if args.lipschitz else None,
        scenario=args.scenario, figures=not args.no_figures, command=_command_line(args),
        environment=environment_option(args))
    if not settings.controllers:
        raise ConfigError("--controllers: give at least one controller")
    out = Path(args.out)
    doc = run_analysis(settings, out, progress=None if args.quiet else print, bar=not args.quiet)
    print(f"wrote {out / 'analysis.json'}, {out / 'summary.md'} and {len(doc['figures'])} figures "
          f"in {doc['seconds']:.1f} s")
    return 0


def _command_line(args) -> str:
    """The canonical command line that reproduces this analysis."""
    parts = ["vessel-cosim analyze"]
    parts.append("--plants " + ",".join(args.plants))
    if args.environment:
        parts.append(f"--environment {args.environment}")
    if args.mapping:
        parts.append(f"--mapping {args.mapping}")
    parts.append("--controllers " + ",".join(args.controllers))
    for a in args.at or ():
        parts.append(f"--at {a}")
    parts.append("--nominal " + ",".join(args.nominal))
    if args.design:
        parts.append("--design " + ",".join(map(str, args.design)))
    parts.append("--tde " + ",".join(map(str, args.tde)))
    parts.append("--reference " + ",".join(args.reference))
    if args.tde_input:
        parts.append(f"--tde-input {args.tde_input}")
    if args.lipschitz:
        parts.append(f"--lipschitz {args.lipschitz}")
    parts.append(f"--out {args.out}")
    return " ".join(parts)
