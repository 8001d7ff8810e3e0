"""The ``vessel-cosim`` command line (also ``python -m cosim``).

Each subcommand lives in ``cosim/cli/commands/<name>.py`` with ``add_arguments(parser)`` and
``run(args) -> int``; modules are imported only when their command runs, so ``--help`` and a
short command stay fast. A :class:`cosim.core.errors.CosimError` (any user mistake) prints one line
and exits with code 2; Ctrl-C exits with 130.
"""
from __future__ import annotations

import argparse
import importlib
import sys

#: command name -> (module under cosim.cli.commands, one-line help)
COMMANDS = {
    "reproduce": ("reproduce", "reproduce the paper's Tables 4-7 and Figs. 6-17 (report.md, CSV, PNG)"),
    "run": ("run", "run a scenario with one or more controllers on a plant"),
    "tune": ("tune", "tune controller gains with a genetic algorithm (FMU in the loop)"),
    "analyze": ("analyze", "linearised analyses with python-control (poles, margins, LMI)"),
    "compare": ("compare", "compare controllers across plant fidelities (and Monte Carlo)"),
    "identify": ("identify", "identify a plant's design model (M_hat, D_hat) by an experiment on it"),
    "check-fmu": ("check_fmu", "inspect an FMU and a plant mapping: what loads, what is missing"),
    "export-controller": ("export_controller", "export a configured controller as an FMI 2.0 FMU"),
    "build-fmus": ("build_fmus", "(re)build the vessel plant FMUs that are not current (fmus/build or the user cache)"),
}


def _parser(only: str | None = None) -> argparse.ArgumentParser:
    from cosim import __version__
    from cosim.cli.options import ArgumentParser, HelpFormatter, add_common_options
    p = ArgumentParser(
        prog="vessel-cosim",
        description="FMI co-simulation of marine surface vessels and their discrete sliding-mode controllers.")
    p.add_argument("--version", action="version", version=f"vessel-cosim {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    for name, (module, help_) in COMMANDS.items():
        sp = sub.add_parser(name, help=help_, description=help_, formatter_class=HelpFormatter)
        if only is None or only == name:
            try:
                mod = importlib.import_module(f"cosim.cli.commands.{module}")
            except ModuleNotFoundError as e:
                if e.name != f"cosim.cli.commands.{module}":
                    raise
                continue
            mod.add_arguments(sp)
            add_common_options(sp)
            sp.set_defaults(_run=mod.run)
    return p


def main(argv: list[str] | None = None) -> int:
    from cosim.core.errors import CosimError
    argv = sys.argv[1:] if argv is None else argv
    only = next((a for a in argv if a in COMMANDS), None)
    parser = _parser(only)
    try:
        args = parser.parse_args(argv)    # a mistake raises ConfigError (one line, below)
        if not getattr(args, "_run", None):
            parser.print_help()
            return 0 if args.command is None else 2
        from cosim.cli.options import apply_common_options
        apply_common_options(args)
        return int(args._run(args) or 0)
    except CosimError as e:
        print(f"vessel-cosim: error: {e}", file=sys.stderr)
        return e.exit_code
    except KeyboardInterrupt:
        print("vessel-cosim: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
