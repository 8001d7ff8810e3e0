"""``vessel-cosim compare``: controllers x plant fidelities x scenarios (x Monte Carlo samples)."""
from __future__ import annotations

from pathlib import Path

from cosim.cli.options import add_controller_options


def add_arguments(p) -> None:
    p.add_argument("--plants", default="nominal,linear,nonlinear,actuated",
                   help="comma-separated fidelities and/or FMU paths (default: all four fidelities)")
    p.add_argument("--mapping", type=Path, default=None, help="plant mapping TOML for the FMU paths in --plants")
    p.add_argument("--controllers", default="ga-dsta,dsta,dsmr", help="presets and/or gains TOML files")
    p.add_argument("--scenarios", default="paper_s1,paper_s2", help="scenario names or TOML files")
    add_controller_options(p)
    p.add_argument("--samples", type=int, default=0, help="Monte Carlo samples per cell (with --perturb)")
    p.add_argument("--perturb", type=Path, default=None, help="perturbation TOML (see docs/compare.md)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--workers", type=int, default=None, help="local worker processes (default: all cores)")
    g.add_argument("--dask", default=None, metavar="ADDR", help="tcp://HOST:PORT of a Dask scheduler, or 'local'")
    p.add_argument("--fmi", type=int, choices=(2, 3), default=2, help="FMI version of our plant FMUs")
    p.add_argument("--out", required=True, type=Path, help="output directory")
    p.add_argument("--no-figures", action="store_true")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args) -> int:
    from cosim.core.errors import ConfigError
    from cosim.parallel import make_executor
    from cosim.studies.compare import CompareSettings, Perturbation, best_per_fidelity, compare
    if args.samples < 0:
        raise ConfigError("--samples: expected a non-negative number")
    pert = Perturbation.load(args.perturb) if args.perturb else None
    if args.samples and pert is None:
        raise ConfigError("--samples needs --perturb FILE (what a Monte Carlo sample changes)")
    settings = CompareSettings(
        plants=[x for x in args.plants.split(",") if x], controllers=[x for x in args.controllers.split(",") if x],
        scenarios=[x for x in args.scenarios.split(",") if x], samples=args.samples, perturbation=pert,
        mapping=str(args.mapping) if args.mapping else None, reference=args.reference, nominal=args.nominal,
        tde_order=args.tde, fmi_version=args.fmi)
    with make_executor(args.workers, args.dask) as ex:
        df, summary = compare(args.out, settings, ex, progress=not args.quiet, figures=not args.no_figures)
    print(best_per_fidelity(df).to_string(index=False))
    print(f"wrote {args.out / 'compare.csv'} and {summary}")
    return 0
