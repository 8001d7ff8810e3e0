"""One option grammar for every command: walks every subcommand's parser (so a command added
later is checked too) and asserts the rules written in cosim/cli/options.py."""
from __future__ import annotations

import argparse
import re

import pytest

from cosim.cli import options
from cosim.cli.main import COMMANDS, _parser, main

FLAG_ACTIONS = (argparse._StoreTrueAction, argparse._StoreFalseAction, argparse._HelpAction,
                argparse._VersionAction, argparse._CountAction, argparse._StoreConstAction)

#: spellings that must not come back (the same thing has one name everywhere)
FORBIDDEN = {"--fmi": "--fmi-version", "--output": "--out", "--outdir": "--out", "--output-dir": "--out",
             "--plant-fmu": "--plant", "--nworkers": "--workers", "--no-plots": "--no-figures",
             "--verbose": "--log-level", "--controller-list": "--controllers"}
#: options defined once in cosim/cli/options.py: the same help text in every command that has them
SHARED = ("--workers", "--dask", "--quiet", "--no-figures", "--log-level", "--mapping")
#: plural names take a comma list
PLURAL = ("--plants", "--controllers", "--scenarios", "--mappings")


def _subparsers() -> dict[str, argparse.ArgumentParser]:
    p = _parser()
    sub = next(a for a in p._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


SUBPARSERS = _subparsers()


def _actions(name):
    return [a for a in SUBPARSERS[name]._actions if not isinstance(a, argparse._HelpAction)]


def test_every_registered_command_has_a_parser_with_arguments():
    assert set(SUBPARSERS) == set(COMMANDS)
    for name in COMMANDS:
        assert _actions(name), f"{name}: its module was not found or defines no arguments"
        assert SUBPARSERS[name].get_default("_run") is not None, name


@pytest.mark.parametrize("name", list(COMMANDS))
def test_every_option_has_help_and_states_its_default(name):
    for a in _actions(name):
        where = f"{name} {'/'.join(a.option_strings) or a.dest}"
        assert a.help and a.help.strip() and a.help is not argparse.SUPPRESS, f"{where}: no help"
        if not a.option_strings or isinstance(a, FLAG_ACTIONS) or a.required:
            continue
        assert "default" in a.help, f"{where}: the help does not state the default ({a.help!r})"
        # a default stated as None or False helps nobody
        assert not re.search(r"default:? (None|False)\b", a.help), where


@pytest.mark.parametrize("name", list(COMMANDS))
def test_lists_are_comma_separated_and_names_are_the_shared_ones(name):
    for a in _actions(name):
        where = f"{name} {'/'.join(a.option_strings)}"
        if a.option_strings:
            assert a.nargs not in ("+", "*", argparse.REMAINDER), f"{where}: a list must be one comma-separated word"
        for flag in a.option_strings:
            assert flag not in FORBIDDEN, f"{where}: spell it {FORBIDDEN[flag]}"
            assert flag == flag.lower() and "_" not in flag, f"{where}: options are lower-case-with-hyphens"
            if flag in PLURAL:
                assert getattr(a.type, "__name__", "") == "comma list", f"{where}: not a comma list"


def test_shared_options_have_one_help_text_everywhere():
    seen: dict[str, tuple[str, str]] = {}
    for name in COMMANDS:
        for a in _actions(name):
            for flag in a.option_strings:
                if flag in SHARED:
                    if flag in seen:
                        assert a.help == seen[flag][1], f"{flag}: {name} and {seen[flag][0]} differ"
                    seen[flag] = (name, a.help)
    assert "--log-level" in seen and "--workers" in seen


def test_the_same_destination_has_the_same_flag_in_every_command():
    flags: dict[str, set[str]] = {}
    for name in COMMANDS:
        for a in _actions(name):
            if a.option_strings:
                flags.setdefault(a.dest, set()).update(a.option_strings)
    for dest, fl in flags.items():
        assert len(fl) == 1, f"{dest} is spelled {sorted(fl)}"


@pytest.mark.parametrize("name", list(COMMANDS))
def test_help_renders(name):
    text = SUBPARSERS[name].format_help()
    assert "--log-level" in text
    # no word broken at its hyphen by the line wrapping ("ga-" / "dsta")
    assert not re.search(r"[a-z]-\n", text), text


def test_comma_lists_parse_and_check_their_items():
    sp = SUBPARSERS["analyze"]
    args = sp.parse_args(["--plants", "linear,nonlinear", "--controllers", "dsta,dsmr", "--tde", "1,2",
                          "--nominal", "paper,full", "--reference", "causal", "--out", "x"])
    assert args.plants == ["linear", "nonlinear"] and args.controllers == ["dsta", "dsmr"]
    assert args.tde == [1, 2] and args.nominal == ["paper", "full"] and args.reference == ["causal"]
    parse = options.comma_list(int, (1, 2))
    assert parse("1, 2") == [1, 2]
    with pytest.raises(argparse.ArgumentTypeError, match="'3' in '1,3' is not one of 1, 2"):
        parse("1,3")
    with pytest.raises(argparse.ArgumentTypeError):
        parse(" , ")


def test_the_option_tuples_agree_with_the_controllers_package():
    from controllers import CONTROLLER_NAMES, REFERENCE_OPTIONS, TDE_ORDERS
    assert options.CONTROLLER_CHOICES == CONTROLLER_NAMES
    assert options.REFERENCE_CHOICES == REFERENCE_OPTIONS
    assert options.TDE_CHOICES == TDE_ORDERS


def test_the_experiment_choices_agree_with_the_identification_package():
    from cosim.vessel.identification import EXPERIMENTS
    assert options.EXPERIMENT_CHOICES == EXPERIMENTS


def test_log_level_reaches_the_cosim_loggers(capsys):
    import logging
    assert main(["build-fmus", "--plants", "nominal", "--fmi-version", "2", "--log-level", "error"]) == 0
    assert logging.getLogger("cosim").level == logging.ERROR
    logging.getLogger("cosim.test").warning("hidden")
    logging.getLogger("cosim.test").error("shown")
    err = capsys.readouterr().err
    assert "vessel-cosim: error: shown" in err and "hidden" not in err
    logging.getLogger("cosim").setLevel(logging.NOTSET)


@pytest.mark.parametrize("argv, needle", [
    (["run", "paper_s1", "--tde", "3", "--out", "o"], "run: argument --tde: invalid choice: 3"),
    (["run", "paper_s1"], "run: the following arguments are required: --out"),
    (["analyze", "--tde", "1,5", "--out", "o"], "analyze: argument --tde: '5' in '1,5' is not one of 0, 1, 2"),
    (["compare", "--workers", "0", "--out", "o"], "compare: argument --workers: expected a whole number >= 1"),
    (["build-fmus", "--plants", "warp"], "build-fmus: argument --plants: 'warp' in 'warp' is not one of"),
    (["nope"], "argument COMMAND: invalid choice: 'nope'"),
])
def test_a_malformed_command_line_is_one_line_and_exit_2(tmp_path, monkeypatch, capsys, argv, needle):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("vessel-cosim: error: ") and needle in err[0], err
    assert not list(tmp_path.iterdir())


@pytest.mark.slow
def test_build_fmus_says_what_it_built_and_what_it_kept(capsys):
    assert main(["build-fmus", "--plants", "nominal", "--fmi-version", "2", "--force"]) == 0
    out = capsys.readouterr().out
    assert "(built)" in out and "1 FMUs: 1 built (" in out and "up to date" not in out
    assert main(["build-fmus", "--plants", "nominal", "--fmi-version", "2"]) == 0
    out = capsys.readouterr().out
    assert "(up to date, kept)" in out and "1 FMUs: 1 already up to date (" in out
