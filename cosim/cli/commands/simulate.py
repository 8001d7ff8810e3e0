"""``vessel-cosim simulate``: run a system file (SSP or OSP) and write its results."""
from __future__ import annotations

from pathlib import Path

from cosim.cli.options import add_controller_options


def _comma_list(text: str) -> list[str]:
    return [s.strip() for s in text.split(",") if s.strip()]


def _positive(text: str) -> float:
    import argparse
    import math
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return v


def add_arguments(p) -> None:
    p.add_argument("system", metavar="SYSTEM",
                   help="an .ssp archive, an .ssd file, an OspSystemStructure.xml, or a folder holding one")
    p.add_argument("--stop", type=_positive, default=None, metavar="T",
                   help="stop time in s (default: the file's stopTime / EndTime)")
    p.add_argument("--step", type=_positive, default=None, metavar="H",
                   help="base step in s (default: the file's fixed-step annotation / BaseStepSize)")
    p.add_argument("--algorithm", choices=("gauss-seidel", "jacobi"), default="gauss-seidel",
                   help="gauss-seidel passes direct-feedthrough outputs on within a step; jacobi is libcosim's "
                        "fixed-step algorithm (default: gauss-seidel)")
    p.add_argument("--record", type=_comma_list, default=None, metavar="C.V,...",
                   help="comma list of Component.variable outputs to record (default: every output)")
    p.add_argument("--set", action="append", default=[], metavar="C.V=VALUE", dest="set_values",
                   help="a start value that wins over the file's; may be repeated (default: none)")
    p.add_argument("--replace", action="append", default=[], metavar="COMPONENT=CONTROLLER",
                   help="swap a component for one of our controllers (a preset or a gains TOML file); "
                        "may be repeated, one --ports each (default: none)")
    p.add_argument("--ports", action="append", default=[], type=Path, metavar="PORTS.toml",
                   help="which connector each port of the --replace controller takes over (docs/systems.md)")
    add_controller_options(p)
    p.add_argument("--out-of-process", choices=("auto", "always", "never"), default="auto",
                   help="FMUs in worker processes: only those that may be instantiated once per process "
                        "(auto), all, or none (default: auto)")
    p.add_argument("--out", required=True, type=Path, metavar="DIR", help="output folder (required)")


def run(args) -> int:
    from cosim.core.errors import ConfigError
    from cosim.studies.system_replace import parse_replacements
    from cosim.studies.system_run import simulate_system
    overrides = {}
    for item in args.set_values:
        key, eq, value = item.partition("=")
        if not eq or "." not in key.strip(".") or not value.strip():
            raise ConfigError(f"--set {item!r}: write COMPONENT.VARIABLE=VALUE")
        overrides[key.strip()] = value
    replace = parse_replacements(args.replace, [str(p) for p in args.ports])
    options = {"nominal": args.nominal, "tde_order": args.tde, "reference": args.reference}
    oop = {"auto": "auto", "always": True, "never": False}[args.out_of_process]
    run_ = simulate_system(args.system, args.out, stop=args.stop, step=args.step, algorithm=args.algorithm,
                           record=args.record, overrides=overrides, replace=replace, controller_options=options,
                           out_of_process=oop)
    for note in run_.notes:
        print(f"note: {note}")
    print(f"wrote {run_.files[0]} ({len(run_.result.data.columns)} signals, {len(run_.result.data)} samples) "
          f"and {run_.files[1].name}")
    print(run_.summary())
    return 0
