"""``vessel-cosim run``: a scenario with one or more controllers on a plant."""
from __future__ import annotations

from cosim.cli.options import (
    add_controller_options,
    add_controllers_option,
    add_figures_option,
    add_observer_options,
    add_out_option,
    add_output_options,
    add_plant_options,
    comma_list,
    design_option,
)
from cosim.studies.runs.outputs import write_run_outputs


def add_arguments(p) -> None:
    p.add_argument("scenario", help="scenario TOML file or name in scenarios/ (e.g. paper_s1)")
    add_plant_options(p)
    add_controllers_option(p)
    p.add_argument("--gains", type=comma_list(), action="extend", default=[], metavar="F1,F2",
                   help="comma list of gains TOML files (from `tune` or hand-written), run beside "
                        "--controllers; may be repeated (default: none)")
    add_controller_options(p)
    add_observer_options(p)
    add_out_option(p)
    add_output_options(p)
    add_figures_option(p)


def run(args) -> int:
    from cosim.core.errors import ConfigError
    from cosim.loop.closed_loop import controller_label, run_controllers
    from cosim.studies.runs.outputs import OutputOptions, unique_labels
    specs = list(args.controllers) + list(args.gains)
    if not specs:
        raise ConfigError("--controllers: give at least one controller")
    options = OutputOptions(record=args.record, output_interval=args.output_interval, formats=args.format)
    if "hdf5" in options.formats:
        from cosim.core.extras import require
        require("h5py", "--format hdf5")          # before the runs, not after them
    from cosim.vessel.observer import observer_option, sea_state
    from cosim.vessel.scenario import load_scenario
    scenario = load_scenario(args.scenario)
    T = scenario.step
    base = scenario.observer
    if base is None and args.mapping:
        # the plant mapping's [observer]: the vessel's own sensors and navigation, and their noise
        from cosim.vessel.mapping.schema import load_mapping
        base = load_mapping(args.mapping).closed_loop_observer
    observer = observer_option(args.observer, base, args.wave_period)
    if options.output_interval is not None:
        options.samples_per_output(T)             # before the runs, not when writing them
    nominal, design = design_option(args, plant=args.plant, out=args.out, T=T, controllers=specs)
    from cosim.studies.analysis.hint import hint_before_running
    hint_before_running(args.plant, specs, nominal=nominal, design=design, tde_order=args.tde,
                        tde_input=args.tde_input, mapping=args.mapping, T=T, fmi_version=args.fmi_version,
                        out=args.out, observer=observer, sea=sea_state(scenario))
    results = run_controllers(args.scenario, args.plant, specs, reference=args.reference, design=design,
                              nominal=nominal, tde_order=args.tde, tde_input=args.tde_input,
                              fmi_version=args.fmi_version, mapping=args.mapping,
                              labels=unique_labels(specs, controller_label), observer=observer)
    write_run_outputs(results, args.out, figures=not args.no_figures, options=options)
    # runs that the plant refused are reported above; the command then fails like any FMU error
    return 2 if any(r.failed for r in results) else 0
