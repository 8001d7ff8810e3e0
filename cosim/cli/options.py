"""Command-line options shared by the commands: one spelling, one help text, one default each.

The grammar every command follows (``tests/test_cli_options.py`` walks every subcommand's parser
and checks it, so a command added later is held to it too):

* A list is one argument with commas, never several words: ``--controllers ga-dsta,dsmr``,
  ``--plants nominal,actuated``, ``--tde 1,2``, ``--fmi-version 2,3``.
* The same thing has the same name in every command: ``--plant`` (one plant) / ``--plants``
  (several), ``--controller`` / ``--controllers``, ``--scenario`` / ``--scenarios``,
  ``--fmi-version``, ``--mapping``, ``--workers`` / ``--dask``, ``--out``, ``--no-figures``,
  ``--quiet``, ``--log-level``. Helpers below define each once; a command calls them.
* Every option has a help text, and the help text states the default (``default: ...``) unless
  the option is required or a plain on/off flag.

Values are checked here only for their shape (a comma list of known choices, a positive number);
what needs a file or an FMU to check (a plant name, a gains file) is checked by the command, which
raises a :class:`cosim.core.errors.ConfigError` naming the option.
"""
from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from cosim.vessel.names import FIDELITIES, LIBRARY_PLANTS, NOMINAL_CHOICES, NOMINAL_OPTIONS

__all__ = [
    "ArgumentParser", "CONTROLLER_CHOICES", "EXPERIMENT_CHOICES", "FMI_VERSIONS", "HelpFormatter", "LOG_LEVELS", "PLANT_HELP",
    "REFERENCE_CHOICES", "RESULT_FORMATS", "TDE_CHOICES", "TDE_INPUT_CHOICES", "add_common_options",
    "add_controller_options", "add_controllers_option", "add_environment_option", "add_executor_options",
    "add_figures_option", "add_fmi_version_option", "add_identification_options", "add_lockstep_option",
    "environment_option", "add_mapping_option", "add_observer_design_option", "add_observer_options",
    "add_out_option", "add_output_options", "add_plant_options", "add_points_option",
    "add_progress_option", "add_scenarios_option", "apply_common_options", "comma_list", "design_option",
    "int_in_range", "parse_point", "positive_float", "positive_int", "split_list",
]

#: the paper's three controller presets (Table 3); gains TOML files are accepted beside them
CONTROLLER_CHOICES: tuple[str, ...] = ("ga-dsta", "dsta", "dsmr")
#: the controller options (docs/controllers.md); defined once in the controllers package, repeated
#: here as plain tuples so that ``--help`` does not import numpy (tests check they agree)
REFERENCE_CHOICES: tuple[str, ...] = ("preview", "causal")
TDE_CHOICES: tuple[int, ...] = (0, 1, 2)
TDE_INPUT_CHOICES: tuple[str, ...] = ("commanded", "delivered")
FMI_VERSIONS: tuple[int, ...] = (2, 3)
LOG_LEVELS: tuple[str, ...] = ("debug", "info", "warning", "error")
#: the closed loop's observer (cosim.vessel.observer.settings.OBSERVER_KINDS, repeated for --help;
#: tests check they agree)
OBSERVER_CHOICES: tuple[str, ...] = ("none", "pose", "waves", "ins")
#: the identification's experiments (cosim.vessel.identification.experiment.EXPERIMENTS, repeated for
#: --help; tests check they agree)
EXPERIMENT_CHOICES: tuple[str, ...] = ("auto", "short", "long")

PLANT_HELP = (f"plant fidelity ({', '.join(FIDELITIES)}), a library vessel ({', '.join(LIBRARY_PLANTS)}; "
              "vessel-cosim vessels), PATH.fmu, a system of FMUs (SYSTEM.ssd, .ssp or OspSystemStructure.xml, "
              "with --mapping), or linear:DESIGN.toml (a design model as a plant)")


# -- value types -----------------------------------------------------------------------------------
def split_list(text: str) -> list[str]:
    """``"a, b,,c"`` -> ``["a", "b", "c"]`` (blanks dropped)."""
    return [s.strip() for s in str(text).split(",") if s.strip()]


def comma_list(item: Callable[[str], Any] = str, choices: Sequence[Any] | None = None,
               allow_empty: bool = False) -> Callable[[str], list]:
    """An argparse ``type`` for a comma list: ``"1,2"`` -> ``[1, 2]``, each item converted by
    ``item`` and, with ``choices``, checked against them."""
    def parse(text: str) -> list:
        parts = split_list(text)
        if not parts and not allow_empty:
            raise argparse.ArgumentTypeError(f"expected a comma-separated list, got {text!r}")
        out = []
        for s in parts:
            try:
                v = item(s)
            except (TypeError, ValueError):
                kind = getattr(item, "__name__", "value")
                raise argparse.ArgumentTypeError(f"{s!r} in {text!r} is not a valid {kind}") from None
            if choices is not None and v not in choices:
                raise argparse.ArgumentTypeError(
                    f"{s!r} in {text!r} is not one of {', '.join(map(str, choices))}")
            out.append(v)
        return out
    parse.__name__ = "comma list"
    return parse


def positive_float(text: str) -> float:
    """An argparse ``type``: a finite, normal number > 0 (``0``, ``nan``, ``inf``, ``1e-320`` are refused)."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    if v < sys.float_info.min:
        raise argparse.ArgumentTypeError(f"{text!r} is subnormal (below {sys.float_info.min:.3g}); "
                                         "give a normal number")
    return v


def int_in_range(low: int, high: int | None = None) -> Callable[[str], int]:
    """An argparse ``type``: an integer ``low <= n`` (and ``<= high``)."""
    def parse(text: str) -> int:
        try:
            n = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number, got {text[:40]!r}") from None
        if n < low or (high is not None and n > high):
            within = f">= {low}" if high is None else f"in [{low}, {high}]"
            raise argparse.ArgumentTypeError(f"expected a whole number {within}, got {text[:40]}")
        return n
    parse.__name__ = "whole number"
    return parse


#: largest count an option may give (generations, population, stall, budget): far beyond any
#: computation that ends, small enough for every array size and product made of it
MAX_COUNT = 10 ** 9


def positive_int(text: str) -> int:
    """An argparse ``type``: an integer from 1 to :data:`MAX_COUNT`."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}")
    if v > MAX_COUNT:
        raise argparse.ArgumentTypeError(f"expected a whole number from 1 to {MAX_COUNT:.0e}, got {text!r}")
    return v


def _joined(values: Sequence[Any]) -> str:
    return ",".join(map(str, values))


# -- option groups ---------------------------------------------------------------------------------
def add_plant_options(p: argparse.ArgumentParser, default: str | Sequence[str] = "nonlinear",
                      multiple: bool = False, matrix: bool = False) -> None:
    """``--plant`` (or ``--plants``, a comma list, with ``multiple``), ``--mapping``, ``--fmi-version``.

    ``matrix`` (compare): the entries may also be ``PATH.fmu=MAPPING.toml`` and ``identified:PLANT``,
    and ``--mappings F1,F2`` gives one mapping per FMU entry without its own, in order."""
    if multiple:
        default = list(default) if not isinstance(default, str) else split_list(default)
        extra = (", PATH.fmu=MAPPING.toml (an FMU with its own mapping), identified:PLANT (the identified linear "
                 "model of PLANT as a plant, identified on first use into the output folder)") if matrix else ""
        p.add_argument("--plants", type=comma_list(), default=default, metavar="P1,P2",
                       help=f"comma list of plants: {PLANT_HELP}{extra} (default: {_joined(default)})")
    else:
        p.add_argument("--plant", default=default, metavar="PLANT", help=f"{PLANT_HELP} (default: {default})")
    add_mapping_option(p)
    if matrix:
        p.add_argument("--mappings", type=comma_list(Path), default=None, metavar="F1,F2",
                       help="comma list of plant mapping TOML files (docs/plant_mapping.md), one per PATH.fmu plant "
                            "without its own =MAPPING.toml, in their order; instead of --mapping, which serves them all "
                            "(default: none)")
    add_fmi_version_option(p)


def add_mapping_option(p: argparse.ArgumentParser) -> None:
    """``--mapping FILE``: how an external vessel FMU maps onto the plant interface."""
    p.add_argument("--mapping", type=Path, default=None, metavar="FILE",
                   help="plant mapping TOML for a PATH.fmu or system plant (docs/plant_mapping.md; a system's "
                        "signals are Component.variable) (default: none, the FMU must offer tau_X tau_Y tau_N -> "
                        "u v r itself)")


def add_environment_option(p: argparse.ArgumentParser) -> None:
    """``--environment FILE``: current, wind, waves and pose sensors for a command without a scenario
    (a TOML file of ``[environment]`` and ``[sensors]`` tables, docs/sea.md)."""
    p.add_argument("--environment", type=Path, default=None, metavar="FILE",
                   help="TOML file with [environment] (current, wind, waves, seed) and [sensors] tables for the "
                        "plant, or a scenario file whose sea to take (docs/sea.md): all of it for a library "
                        "vessel, the current for actuated (default: none, a calm sea)")


def environment_option(args: argparse.Namespace) -> Any:
    """The :class:`~cosim.vessel.sea.environment.Environment` of ``--environment`` (calm when not given)."""
    from cosim.vessel.scenario import load_sea
    from cosim.vessel.sea.environment import CALM
    path = getattr(args, "environment", None)
    return CALM if path is None else load_sea(path)


def add_identification_options(p: argparse.ArgumentParser) -> None:
    """``--pose-only`` and ``--experiment``: what an identification reads and which experiment it runs
    (docs/design_models.md, "identify")."""
    p.add_argument("--pose-only", action="store_true",
                   help="fit from the pose alone, never the plant's velocity outputs: a library vessel is read at "
                        "its sensors (x_meas y_meas psi_meas: the noise, bias and drift of --environment's [sensors]); "
                        "a mapping with [velocity] is pose-only anyway")
    p.add_argument("--experiment", choices=EXPERIMENT_CHOICES, default="auto",
                   help="short: seconds of excitation (a small vessel in calm water); long: minutes below the wave "
                        "band, for a large, slow vessel or one that a sea moves; auto (default): short unless the "
                        "plant moves on its own, its thrusters cannot give the short excitation or they lag too much")


def add_fmi_version_option(p: argparse.ArgumentParser, multiple: bool = False) -> None:
    """``--fmi-version``: which build of our own plant FMUs (a comma list with ``multiple``)."""
    if multiple:
        p.add_argument("--fmi-version", type=comma_list(int, FMI_VERSIONS), default=list(FMI_VERSIONS),
                       metavar="2,3", help=f"comma list of FMI versions (default: {_joined(FMI_VERSIONS)})")
    else:
        p.add_argument("--fmi-version", type=int, choices=FMI_VERSIONS, default=2,
                       help="FMI version of our plant FMUs (default: 2; an external PATH.fmu is used as it is)")


def add_controller_options(p: argparse.ArgumentParser, multiple: bool = False) -> None:
    """``--reference``, ``--nominal``, ``--tde``: the controller options of docs/controllers.md.

    One value each (``run``, ``tune``, ``compare``, ``export-controller``), or with ``multiple`` a
    comma list of the values to analyse (``analyze``), default all of them.
    """
    if multiple:
        p.add_argument("--reference", type=comma_list(str, REFERENCE_CHOICES), default=list(REFERENCE_CHOICES),
                       metavar="R1,R2", help="comma list of reference options (preview: v_d(k+1) as in eq. 17; "
                                             f"causal: v_d(k)) (default: {_joined(REFERENCE_CHOICES)})")
        p.add_argument("--nominal", type=comma_list(str, NOMINAL_CHOICES), default=list(NOMINAL_OPTIONS),
                       metavar="N1,N2", help="comma list of nominal models (M_hat, D_hat) of the controllers: the "
                                             "paper's built-in ones, identified (each plant's, identified on first use), "
                                             f"robust (docs/design_models.md) (default: {_joined(NOMINAL_OPTIONS)})")
        p.add_argument("--design", type=comma_list(Path, allow_empty=True), default=[], metavar="F1,F2",
                       help="comma list of design model files (M_hat, D_hat; docs/design_models.md) analysed beside "
                            "the --nominal options (default: none)")
        p.add_argument("--tde", type=comma_list(int, TDE_CHOICES), default=[1, 2], metavar="1,2",
                       help="comma list of TDE orders (0: none, 1: eq. 14, 2: eqs. 15-16) (default: 1,2)")
        p.add_argument("--tde-input", choices=TDE_INPUT_CHOICES, default=None,
                       help="what the TDE takes for the force applied: commanded (eq. 14 as printed) or delivered (the "
                            "force the thrusters delivered) (default: each plant's: delivered where the plant has "
                            "thrusters, commanded otherwise)")
        return
    note = "; a gains file's [options] apply when this is not given"
    p.add_argument("--reference", choices=REFERENCE_CHOICES, default=None,
                   help=f"v_d+ in the control law: v_d(k+1) (preview, eq. 17) or v_d(k) (causal) (default: preview{note})")
    p.add_argument("--nominal", choices=NOMINAL_CHOICES, default=None,
                   help="nominal model (M_hat, D_hat) of the controllers: paper, diagonal, full (the paper's vessel), "
                        "identified (the plant's, identified on first use and kept in the output folder), robust "
                        f"(one model for a set of plants; docs/design_models.md) (default: paper{note})")
    p.add_argument("--design", type=Path, default=None, metavar="FILE",
                   help="design model file (M_hat, D_hat; docs/design_models.md) for the controllers instead of a "
                        f"built-in --nominal (default: none{note})")
    p.add_argument("--tde", type=int, choices=TDE_CHOICES, default=None,
                   help=f"TDE order: 0 none, 1 eq. 14, 2 eqs. 15-16 (default: 2{note})")
    p.add_argument("--tde-input", choices=TDE_INPUT_CHOICES, default=None,
                   help="what the TDE takes for the force applied over the last sample: commanded (eq. 14 as "
                        "printed) or delivered (the force the plant reports delivered, else the allocation's limited "
                        "command; with an allocation also the anti-windup) (default: delivered where the plant "
                        f"reports a delivered force or has a thrust allocation, commanded otherwise{note})")


def add_observer_options(p: argparse.ArgumentParser) -> None:
    """``--observer``, ``--wave-period``: the closed loop's observer (docs/observer.md)."""
    p.add_argument("--observer", choices=OBSERVER_CHOICES, default=None,
                   help="what the controllers read: none (the plant's velocities), pose (the observer's estimate from "
                        "the plant's pose and the force), waves (the same with the wave model: the low-frequency "
                        "velocity), ins (the aided INS on the plant's accelerometer, gyro and position reference) "
                        "(default: the scenario's [observer], else the plant mapping's, else none)")
    p.add_argument("--wave-period", type=positive_float, default=None, metavar="S",
                   help="peak period Tp of the sea for --observer waves, s (default: the scenario's [observer] waves "
                        "Tp, else its [environment] waves Tp)")


def add_observer_design_option(p: argparse.ArgumentParser) -> None:
    """``--design FILE`` where it gives the observer of a pose-only mapping its model (check-fmu)."""
    p.add_argument("--design", type=Path, default=None, metavar="FILE",
                   help="design model file (M_hat, D_hat; docs/design_models.md) for the observer of a mapping with "
                        "[velocity] method = \"observer\" (default: identify the plant)")


def add_points_option(p: argparse.ArgumentParser, default: str) -> None:
    """``--at u0,v0,r0`` (repeatable): operating points, m/s, m/s, rad/s (:func:`parse_point`)."""
    p.add_argument("--at", action="append", metavar="u0,v0,r0", default=None,
                   help=f"operating point in m/s, m/s, rad/s; repeat for several points (default: {default})")


#: largest |u0|, |v0| (m/s) and |r0| (rad/s) of an operating point: no surface vessel comes near
#: (the fastest make about 40 m/s and 1 rad/s); beyond, an identification's approach ramp alone
#: would be more steps than a run can count
MAX_POINT = (100.0, 100.0, 10.0)


def parse_point(text: str) -> tuple[float, float, float]:
    """``"u0,v0,r0"`` -> three finite floats within :data:`MAX_POINT`; ConfigError naming the bad value."""
    from cosim.core.errors import ConfigError
    parts = [s.strip() for s in str(text).split(",")]
    try:
        vals = tuple(float(s) for s in parts)
    except ValueError:
        vals = ()
    if len(vals) != 3 or not all(math.isfinite(x) for x in vals):
        raise ConfigError(f"--at {text!r}: expected three numbers u0,v0,r0 (m/s, m/s, rad/s), e.g. --at 5,0,0")
    for name, x, lim, unit in zip(("u0", "v0", "r0"), vals, MAX_POINT, ("m/s", "m/s", "rad/s")):
        if abs(x) > lim:
            raise ConfigError(f"--at {text!r}: {name} = {x:g} {unit} is beyond what a surface vessel does "
                              f"(|{name}| <= {lim:g} {unit})")
    return vals


def design_option(args: argparse.Namespace, plant: Any = None, out: Any = None, T: float = 0.01,
                  mapping: Any = None, controllers: Any = ()) -> tuple[str | None, Any]:
    """``(nominal, design)`` from ``--nominal`` and ``--design``: a built-in name, a loaded design file,
    or (``--nominal identified``, ``robust``) the design found for the plant, its work kept in the
    folder ``out``. ``out=None`` for a command whose ``--out`` is one file (an FMU, an .ssp): the
    work then goes to a temporary folder removed afterwards, never beside that file."""
    from cosim.studies.designs.nominal import resolve_nominal

    def resolve(folder: Any, progress: Any) -> tuple[str | None, Any]:
        return resolve_nominal(args.nominal, getattr(args, "design", None), plant=plant,
                               mapping=mapping if mapping is not None else getattr(args, "mapping", None),
                               out=folder, fmi_version=getattr(args, "fmi_version", 2), T=T, progress=progress,
                               controllers=controllers)
    if out is not None or args.nominal not in ("identified", "robust"):
        return resolve(out, print)
    import tempfile
    with tempfile.TemporaryDirectory(prefix="vessel-cosim-design-") as tmp:
        return resolve(tmp, lambda text: print(text.split(" (first use; kept in")[0].split(" (kept in")[0]
                                               + " (in a temporary folder, removed afterwards)"))


def add_controllers_option(p: argparse.ArgumentParser, default: Sequence[str] = CONTROLLER_CHOICES,
                           flag: str = "--controllers") -> None:
    """``--controllers``: a comma list of presets and/or gains TOML files."""
    p.add_argument(flag, type=comma_list(allow_empty=True), default=list(default), metavar="C1,C2",
                   help=f"comma list of controllers: presets ({', '.join(CONTROLLER_CHOICES)}: the paper's "
                        "Table 3), a library vessel's gains (supply:ga-dsta, supply:dsta, ...; docs/vessels.md) "
                        f"and/or gains TOML files (default: {_joined(default)})")


def add_scenarios_option(p: argparse.ArgumentParser, default: Sequence[str] = ("paper_s1", "paper_s2")) -> None:
    """``--scenarios``: a comma list of scenario names (in scenarios/) and/or TOML files."""
    p.add_argument("--scenarios", type=comma_list(), default=list(default), metavar="S1,S2",
                   help=f"comma list of scenario names in scenarios/ and/or TOML files (default: {_joined(default)})")


def add_executor_options(p: argparse.ArgumentParser) -> None:
    """``--workers N`` or ``--dask ADDR`` (exclusive): where the batch of runs goes."""
    g = p.add_mutually_exclusive_group()
    g.add_argument("--workers", type=positive_int, default=None, metavar="N",
                   help="local worker processes; 1 runs in this process (default: all cores)")
    g.add_argument("--dask", default=None, metavar="ADDR",
                   help="run on Dask: 'local' (a LocalCluster on loopback) or a scheduler tcp://HOST:PORT "
                        "(default: not used, local worker processes)")


def add_lockstep_option(p: argparse.ArgumentParser) -> None:
    """``--no-lockstep``: every closed loop alone instead of in lockstep batches (docs/lockstep.md)."""
    p.add_argument("--no-lockstep", action="store_true",
                   help="run every closed loop alone instead of each worker's share in one lockstep batch "
                        "(the same results to the bit, several times slower; docs/lockstep.md)")


def add_out_option(p: argparse.ArgumentParser, default: str | Path | None = None, metavar: str = "DIR",
                   what: str = "output directory") -> None:
    """``--out``: required unless the command has a default folder."""
    if default is None:
        p.add_argument("--out", type=Path, required=True, metavar=metavar, help=f"{what} (required)")
    else:
        p.add_argument("--out", type=Path, default=Path(default), metavar=metavar,
                       help=f"{what} (default: {default})")


#: result formats of ``--format`` (the list of cosim.studies.runs.outputs.FORMATS, kept here so that
#: ``--help`` does not import pandas; a test checks they agree)
RESULT_FORMATS: tuple[str, ...] = ("csv", "mat", "hdf5")


def add_output_options(p: argparse.ArgumentParser) -> None:
    """``--record``, ``--output-interval``, ``--format``: what is written of each run's series."""
    g = p.add_argument_group("what is written of each run")
    g.add_argument("--record", type=comma_list(), default=None, metavar="S1,S2",
                   help="comma list of the series columns to write besides time, e.g. u,v,r,tau_X "
                        "(default: all: references, u v r x y psi, tau, errors, thruster signals)")
    g.add_argument("--output-interval", type=positive_float, default=None, metavar="S",
                   help="time between written samples, s, a multiple of the scenario's step; the metrics and "
                        "figures always use every sample (default: every sample)")
    g.add_argument("--format", type=comma_list(str, RESULT_FORMATS), default=["csv"], metavar="F1,F2",
                   help="comma list of result formats: csv, mat (MATLAB: series/*.mat, metrics.mat), hdf5 "
                        "(results.h5; needs the hdf5 extra); CSV is always written (default: csv)")


def add_figures_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--no-figures", action="store_true",
                   help="skip the PNG figures (draw them later with `vessel-cosim plot OUT`)")


def add_progress_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--quiet", action="store_true", help="no progress bar")


class ArgumentParser(argparse.ArgumentParser):
    """argparse whose mistakes are one line and exit code 2, like every other user mistake: raises
    :class:`~cosim.core.errors.ConfigError` (``run: argument --tde: invalid choice: '3' ...``)
    instead of printing the usage block."""

    def error(self, message: str):
        from cosim.core.errors import ConfigError
        cmd = self.prog.split(" ", 1)[1] + ": " if " " in self.prog else ""
        raise ConfigError(f"{cmd}{message} (see `{self.prog} --help`)")


class HelpFormatter(argparse.HelpFormatter):
    """argparse's formatter without line breaks inside hyphenated words (``ga-dsta``, ``--out``)."""

    def _split_lines(self, text, width):
        import textwrap
        return textwrap.wrap(" ".join(text.split()), width, break_on_hyphens=False)


# -- options of every command ----------------------------------------------------------------------
def add_common_options(p: argparse.ArgumentParser) -> None:
    """``--log-level`` and ``--fmi-logging``: added to every subcommand by :mod:`cosim.cli.main`."""
    g = p.add_argument_group("logging")
    g.add_argument("--log-level", choices=LOG_LEVELS, default="warning",
                   help="messages shown on stderr: debug, info, warning or error (default: warning)")
    g.add_argument("--fmi-logging", nargs="?", const="all", default=None, metavar="CATEGORIES",
                   help="show the FMUs' own log messages (FMI logging on; OK as info, Warning and Discard as "
                        "warning, Error as error), of all their log categories or of a comma list of them, "
                        "e.g. logEvents,logStatusError (default: off; errors still end the error message)")


def apply_common_options(args: argparse.Namespace) -> None:
    """Configure what :func:`add_common_options` asked for, before the command runs (and for the
    worker processes it starts)."""
    from cosim.core import logs
    fmi = getattr(args, "fmi_logging", None)
    logs.configure(str(getattr(args, "log_level", "warning")), verbose=("cosim.fmi",) if fmi else ())
    from cosim.fmi.instance import FMILogging, set_fmi_logging
    set_fmi_logging(FMILogging.parse(fmi))
