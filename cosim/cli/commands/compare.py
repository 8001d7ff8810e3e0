"""``vessel-cosim compare``: controllers x plant fidelities x scenarios (x Monte Carlo samples)."""
from __future__ import annotations

from pathlib import Path

from cosim.cli.options import (
    add_controller_options,
    add_controllers_option,
    add_executor_options,
    add_figures_option,
    add_lockstep_option,
    add_out_option,
    add_plant_options,
    add_progress_option,
    add_scenarios_option,
    design_option,
    int_in_range,
)
from cosim.vessel.names import FIDELITIES


def add_arguments(p) -> None:
    add_plant_options(p, default=FIDELITIES, multiple=True, matrix=True)
    add_controllers_option(p)
    add_scenarios_option(p)
    add_controller_options(p)
    p.add_argument("--samples", type=int_in_range(0, 100_000), default=0, metavar="N",
                   help="Monte Carlo: N perturbed samples per cell, drawn from --perturb; the nominal plant "
                        "(sample 0) is run as well, so a cell has N + 1 runs (default: 0, the nominal plant only)")
    p.add_argument("--perturb", type=Path, default=None, metavar="FILE",
                   help="perturbation TOML: what a sample changes (docs/compare.md) (default: none; "
                        "required with --samples)")
    add_executor_options(p)
    add_lockstep_option(p)
    add_out_option(p)
    add_figures_option(p)
    add_progress_option(p)


def run(args) -> int:
    from cosim.core.errors import ConfigError
    from cosim.parallel import make_executor
    from cosim.studies.compare.study import CompareSettings, Perturbation, best_per_fidelity, compare
    if args.samples < 0:
        raise ConfigError("--samples: expected a non-negative number")
    if not args.controllers:
        raise ConfigError("--controllers: give at least one controller")
    pert = Perturbation.load(args.perturb) if args.perturb else None
    if args.samples and pert is None:
        raise ConfigError("--samples needs --perturb FILE (what a Monte Carlo sample changes)")
    from cosim.vessel.names import DERIVED_NOMINALS
    # identified and robust are per matrix: each plant's own model, or one model for all of them
    nominal, design = (args.nominal, None) if args.nominal in DERIVED_NOMINALS else design_option(args)
    from cosim.studies.compare.plants import matrix_plants
    from cosim.vessel.scenario import load_scenario
    if not args.scenarios:
        raise ConfigError("--scenarios: give at least one")
    T = load_scenario(args.scenarios[0]).step
    # each plant with its own mapping and label; identified: plants are identified now (kept in --out)
    if args.mapping is not None and args.mappings:
        raise ConfigError("--mapping and --mappings: give one mapping for every FMU plant (--mapping) or one per "
                          "FMU plant (--mappings), not both")
    mapping = [str(m) for m in args.mappings] if args.mappings else (str(args.mapping) if args.mapping else None)
    plants = matrix_plants(args.plants, mapping=mapping,
                           out=args.out, fmi_version=args.fmi_version, T=T, progress=None if args.quiet else print)
    settings = CompareSettings(
        plants=plants, controllers=list(args.controllers), scenarios=list(args.scenarios),
        samples=args.samples, perturbation=pert, reference=args.reference, nominal=nominal, design=design,
        tde_order=args.tde, tde_input=args.tde_input, fmi_version=args.fmi_version,
        lockstep=not args.no_lockstep)
    from cosim.studies.analysis.hint import hint_before_running
    from cosim.studies.compare.study import MonteCarloJob
    with make_executor(args.workers, args.dask) as ex:
        # the workers start (importing the loop's modules) while the hints are computed here
        ex.start(MonteCarloJob)
        # (the robust design is chosen for stability on these very plants: its summary says how it fares)
        for mp in plants if nominal != "robust" else ():
            hint_before_running(mp.plant, settings.controllers, nominal=nominal if nominal != "robust" else None,
                                design=design, tde_order=args.tde, tde_input=args.tde_input, T=T,
                                fmi_version=args.fmi_version,
                                mapping=mp.mapping, out=args.out, label=mp.label)
        df, summary = compare(args.out, settings, ex, progress=not args.quiet, figures=not args.no_figures)
    best = best_per_fidelity(df)[["scenario", "plant", "best", "median", "margin", "lost"]]
    pct = lambda x: "—" if x != x else f"{x:.2%}"           # noqa: E731 - a column format
    best = best.assign(margin=best.margin.map(pct), lost=best.lost.map(pct))
    print(best.rename(columns={"median": "J" if not args.samples else "median J", "margin": "next higher by",
                               "lost": "runs lost"}).to_string(index=False, float_format=lambda x: f"{x:.4g}"))
    print(f"wrote {args.out / 'compare.csv'} and {summary}")
    return 0
