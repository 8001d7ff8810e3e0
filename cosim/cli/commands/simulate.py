"""``vessel-cosim simulate``: run a system file (SSP or OSP) and write its results."""
from __future__ import annotations

from pathlib import Path

from cosim.cli.options import (
    add_controller_options,
    add_out_option,
    add_progress_option,
    comma_list,
    design_option,
    positive_float,
)


def add_arguments(p) -> None:
    p.add_argument("system", metavar="SYSTEM",
                   help="an .ssp archive, an .ssd file, an OspSystemStructure.xml, or a folder holding one")
    p.add_argument("--stop", type=positive_float, default=None, metavar="T",
                   help="stop time in s (default: the file's stopTime / EndTime)")
    p.add_argument("--step", type=positive_float, default=None, metavar="H",
                   help="base step in s (default: the file's fixed-step annotation / BaseStepSize)")
    p.add_argument("--algorithm", choices=("gauss-seidel", "jacobi"), default="gauss-seidel",
                   help="gauss-seidel passes direct-feedthrough outputs on within a step; jacobi is libcosim's "
                        "fixed-step algorithm (default: gauss-seidel)")
    p.add_argument("--record", type=comma_list(), default=None, metavar="C.V,C.V",
                   help="comma list of Component.variable outputs to record (default: every output)")
    p.add_argument("--set", action="append", default=[], metavar="C.V=VALUE", dest="set_values",
                   help="a start value that wins over the file's; may be repeated (default: none)")
    p.add_argument("--replace", action="append", default=[], metavar="COMPONENT=CONTROLLER",
                   help="swap a component for one of our controllers (a preset or a gains TOML file); "
                        "may be repeated, with one --ports each (default: none)")
    p.add_argument("--ports", action="append", default=[], type=Path, metavar="PORTS.toml",
                   help="which connector of the replaced component each port of our controller takes over "
                        "(docs/systems.md); one per --replace, in order (default: none)")
    add_controller_options(p)
    p.add_argument("--out-of-process", choices=("auto", "always", "never"), default="auto",
                   help="FMUs in worker processes: only those that may be instantiated once per process "
                        "(auto), all, or none (default: auto)")
    add_progress_option(p)
    add_out_option(p)


def run(args) -> int:
    from cosim.core.errors import ConfigError
    from cosim.studies.systems.replace import parse_replacements
    from cosim.studies.systems.simulate import simulate_system
    overrides = {}
    for item in args.set_values:
        key, eq, value = item.partition("=")
        if not eq or "." not in key.strip(".") or not value.strip():
            raise ConfigError(f"--set {item!r}: write COMPONENT.VARIABLE=VALUE")
        overrides[key.strip()] = value
    replace = parse_replacements(args.replace, [str(p) for p in args.ports])
    if args.nominal == "identified":
        raise ConfigError("--nominal identified: simulate does not identify the system's plant; identify it "
                          "with `vessel-cosim identify` and give the result with --design FILE")
    nominal, design = design_option(args)
    if args.tde_input == "delivered":
        raise ConfigError("--tde-input delivered: a replaced component gets the ports its --ports file maps, which "
                          "has no delivered force yet; use --tde-input commanded")
    options = {"nominal": nominal, "design": design, "tde_order": args.tde, "reference": args.reference,
               "tde_input": "commanded"}
    choices: dict[str, str | bool] = {"auto": "auto", "always": True, "never": False}
    oop = choices[args.out_of_process]
    run_ = simulate_system(args.system, args.out, stop=args.stop, step=args.step, algorithm=args.algorithm,
                           record=args.record, overrides=overrides, replace=replace, controller_options=options,
                           out_of_process=oop, progress=not args.quiet)
    for note in run_.notes:
        print(f"note: {note}")
    print(f"wrote {run_.files[0]} ({len(run_.result.data.columns)} signals, {len(run_.result.data)} samples) "
          f"and {run_.files[1].name}")
    print(run_.summary())
    return 0
