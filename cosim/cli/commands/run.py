"""``vessel-cosim run``: a scenario with one or more controllers on a plant."""
from __future__ import annotations

from pathlib import Path

from cosim.cli.options import add_controller_options, add_plant_options
from cosim.studies.run_outputs import write_run_outputs


def add_arguments(p) -> None:
    p.add_argument("scenario", help="scenario TOML file or name in scenarios/ (e.g. paper_s1)")
    add_plant_options(p)
    p.add_argument("--controllers", default="ga-dsta,dsta,dsmr",
                   help="comma-separated presets (ga-dsta, dsta, dsmr) and/or gains TOML files")
    p.add_argument("--gains", action="append", default=[], metavar="FILE",
                   help="a gains TOML file (from `tune` or hand-written); may be repeated")
    add_controller_options(p)
    p.add_argument("--out", required=True, type=Path, help="output directory")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")


def run(args) -> int:
    from cosim.core.errors import ConfigError
    from cosim.loop.closed_loop import run_controllers
    specs = [c for c in args.controllers.split(",") if c] + list(args.gains)
    if not specs:
        raise ConfigError("--controllers: give at least one controller")
    results = run_controllers(args.scenario, args.plant, specs, reference=args.reference,
                              nominal=args.nominal, tde_order=args.tde, fmi_version=args.fmi,
                              mapping=args.mapping)
    write_run_outputs(results, args.out, figures=not args.no_figures)
    # runs that the plant refused are reported above; the command then fails like any FMU error
    return 2 if any(r.failed for r in results) else 0
