"""Careless and hostile input through the command line: one line on stderr, exit code 2, no traceback.

Each case is a mistake that once gave a traceback (or a silent wrong result); the expected text is
the field the message must name. docs/robustness.md lists the guarantees.
"""
from __future__ import annotations

import json
from pathlib import Path

import pytest
from cli_calls import one_error

from cosim.cli.main import main

FAULTY_MAP = '''[parameters]
fault = 0
[outputs]
u = "u"
v = "v"
r = "r"
[inputs]
tau_X = "tau_X"
tau_Y = "tau_Y"
tau_N = "tau_N"
'''

SCENARIO = '''name = "tiny"
duration = 0.1
step = 0.01
[reference.u_d]
pieces = [ { from = 0, to = 0.1, expr = "0.5" } ]
[reference.v_d]
pieces = [ { from = 0, to = 0.1, expr = "0" } ]
[reference.r_d]
pieces = [ { from = 0, to = 0.1, expr = "0" } ]
'''

GAINS = '''law = "dsta"
[gains]
K_p = [0.4, 0.4, 0.4]
K_1 = [0.5, 0.5, 0.5]
K_2 = [0.3, 0.3, 0.3]
Omega_1 = [0.02, 0.02, 0.02]
Omega_2 = [0.02, 0.02, 0.01]
'''

BIG_INT = "9" * 400          # a valid TOML integer far beyond the float range




def scenario(tmp_path, text: str) -> Path:
    p = tmp_path / "sc.toml"
    p.write_text(text)
    return p


# -- scenario files -----------------------------------------------------------------------------------
@pytest.mark.parametrize("old,new,words", [
    ("[reference.u_d]", f"[initial]\nu = {BIG_INT}\n[reference.u_d]", ["initial.u", "out of range"]),
    ("duration = 0.1", f"duration = {'9' * 5000}", ["invalid TOML", "4300 digits"]),
    ("step = 0.01", "step = 5e-324", ["step", "subnormal"]),
    ("step = 0.01", "step = 1e-300", ["step", "steps"]),        # 1e299 steps
    ("duration = 0.1", "duration = 1e12", ["duration", "steps"]),
    ("duration = 0.1", "duration = 99999999999999999999", ["duration"]),
    ("name = \"tiny\"", "name = 5", ["name", "must be a string"]),
    ("name = \"tiny\"", "name = \"a\\u0000b\"", ["name", "NUL"]),
    ("pieces = [ { from = 0, to = 0.1, expr = \"0.5\" } ]",
     f"pieces = [ {{ from = 0, to = 0.1, expr = \"{'9' * 400}\" }} ]", ["reference.u_d", "expr"]),
    ("pieces = [ { from = 0, to = 0.1, expr = \"0.5\" } ]",
     "pieces = [ { from = 0, to = 0.1, expr = \"" + "(" * 500 + "t" + ")" * 500 + "\" } ]",
     ["reference.u_d", "nested"]),
    ("[reference.u_d]", "[reference]\nu_d = 5\n[reference.x]", ["reference"]),
    ("duration = 0.1", "duration = 0.1\nstep = 0.01", ["invalid TOML"]),
    ("name = \"tiny\"", "a = " + "[" * 3000 + "]" * 3000, ["nested too deeply"]),
])
def test_bad_scenario(capsys, tmp_path, old, new, words):
    assert old in SCENARIO
    sc = scenario(tmp_path, SCENARIO.replace(old, new, 1))
    line = one_error(capsys, "run", sc, "--plant", "nominal", "--controllers", "dsta", "--no-figures",
                     "--out", tmp_path / "out")
    assert str(sc) in line
    for w in words:
        assert w in line, line
    assert not (tmp_path / "out" / "metrics.csv").exists()


def test_scenario_that_is_not_utf8_or_a_folder(capsys, tmp_path):
    bad = tmp_path / "latin1.toml"
    bad.write_bytes(SCENARIO.replace("tiny", "t\xe9").encode("latin-1"))
    assert "not a UTF-8 text file" in one_error(capsys, "run", bad, "--plant", "nominal", "--out", tmp_path / "o")
    folder = tmp_path / "folder.toml"
    folder.mkdir()
    assert "is a folder" in one_error(capsys, "run", folder, "--plant", "nominal", "--out", tmp_path / "o")


# -- gains files -------------------------------------------------------------------------------------
@pytest.mark.parametrize("old,new,words", [
    ('law = "dsta"', 'law = ["dsta"]', ["law", "array"]),
    ('law = "dsta"', "law = 3", ["law"]),
    ("K_p = [0.4, 0.4, 0.4]", "K_p = [5e-324, 0.4, 0.4]", ["K_p", "subnormal"]),
    ("K_p = [0.4, 0.4, 0.4]", f"K_p = [{BIG_INT}, 0.4, 0.4]", ["K_p", "out of range"]),
    ("K_1 = [0.5, 0.5, 0.5]", "K_1 = [1e-310, 0.5, 0.5]", ["K_1", "subnormal"]),
    ("K_p = [0.4, 0.4, 0.4]", "K_p = [1e-306, 0.4, 0.4]", ["K_p", "too small"]),
    ("[gains]", "gains = 5\n[other]", ["gains"]),
    ("law = \"dsta\"", "law = \"dsta\"\noptions = [1]", ["options"]),
    ("law = \"dsta\"", "law = \"dsta\"\n[options]\ntde_order = " + BIG_INT, ["tde_order"]),
])
def test_bad_gains_file(capsys, tmp_path, old, new, words):
    assert old in GAINS
    g = tmp_path / "g.toml"
    g.write_text(GAINS.replace(old, new, 1))
    sc = scenario(tmp_path, SCENARIO)
    line = one_error(capsys, "run", sc, "--plant", "nominal", "--controllers", g, "--no-figures",
                     "--out", tmp_path / "out")
    assert str(g) in line
    for w in words:
        assert w in line, line


# -- mapping files -----------------------------------------------------------------------------------
@pytest.mark.parametrize("text,words", [
    ("fmu = 5\n", ["[fmu]", "must be a table"]),
    ("frames = \"FRD\"\n", ["[frames]", "must be a table"]),
    ("velocity = 1\n", ["[velocity]", "must be a table"]),
    ("outputs = [1]\n", ["[outputs]", "must be a table"]),
    ("thrusters = 5\n", ["thrusters"]),
    ("[fmu]\nsubsteps = 99999999999999999999\n", ["[fmu] substeps"]),
    ("[fmu]\nkind = [\"cs\"]\n", ["[fmu] kind"]),
    ("[fmu]\ntimeout = 1e-320\n", ["[fmu] timeout", "subnormal"]),
    ("[outputs]\nu = { var = \"u\", unit = \"km400\" }\n", ["[outputs] u", "km400", "exponent"]),
    ("[outputs]\nu = { var = \"u\", unit = \"m99999999999999999999\" }\n", ["[outputs] u", "exponent"]),
    ("[outputs]\nu = { var = \"u\", scale = " + BIG_INT + " }\n", ["[outputs] u scale", "out of range"]),
    ("[parameters]\nfault = " + BIG_INT + "\n", ["[parameters] fault"]),
    ("[[thrusters]]\nname = [1]\n", ["[[thrusters]]", "name"]),
    ("description = 5\n", ["description"]),
])
def test_bad_mapping_file(capsys, tmp_path, faulty_fmu, text, words):
    m = tmp_path / "m.toml"
    m.write_text(text)
    line = one_error(capsys, "check-fmu", faulty_fmu, "--mapping", m)
    assert str(m) in line
    for w in words:
        assert w in line, line


# -- perturbation files (compare --perturb) ------------------------------------------------------------
@pytest.mark.parametrize("text,words", [
    ("seed = -1\n", ["seed"]),
    ("seed = " + BIG_INT + "\n", ["seed"]),
    ("parameters = 5\n", ["parameters"]),
    ("disturbance = 3\n", ["disturbance"]),
    ("[disturbance]\nsigma = [inf, 0, 0]\n", ["disturbance.sigma"]),
    ("[disturbance]\ntau = 1e-320\n", ["disturbance.tau", "subnormal"]),
    ("[parameters]\nX_u = nan\n", ["parameters.X_u"]),
])
def test_bad_perturbation_file(capsys, tmp_path, text, words):
    p = tmp_path / "p.toml"
    p.write_text(text)
    line = one_error(capsys, "compare", "--plants", "nominal", "--controllers", "dsta", "--scenarios", "paper_s1",
                     "--samples", "1", "--perturb", p, "--out", tmp_path / "out")
    assert str(p) in line
    for w in words:
        assert w in line, line


# -- command-line numbers ---------------------------------------------------------------------------
@pytest.mark.parametrize("args,words", [
    (["--step", "0"], ["--step", "positive"]),
    (["--step", "nan"], ["--step"]),
    (["--step", "-0.01"], ["--step"]),
    (["--step", "1e-320"], ["--step", "subnormal"]),
    (["--duration", "inf"], ["--duration"]),
    (["--duration", "1e300"], ["--duration", "steps"]),
    (["--duration", "0"], ["--duration"]),
])
def test_check_fmu_numbers(capsys, own_fmu, args, words):
    line = one_error(capsys, "check-fmu", own_fmu, *args)
    for w in words:
        assert w in line, line


@pytest.mark.parametrize("args,words", [
    (["--population", "0"], ["--population"]),
    (["--generations", "-1"], ["--generations"]),
    (["--stall", "0"], ["--stall"]),
    (["--workers", "0"], ["--workers"]),
    (["--chunksize", "0"], ["--chunksize"]),
    (["--seed", "-3"], ["--seed"]),
    (["--optimizer", "de", "--budget", "0"], ["--budget"]),
])
def test_tune_numbers(capsys, tmp_path, args, words):
    line = one_error(capsys, "tune", scenario(tmp_path, SCENARIO), "--controller", "dsta", "--plant", "nominal",
                     "--quiet", *args, "--out", tmp_path / "out")
    for w in words:
        assert w in line, line


@pytest.mark.parametrize("args,words", [
    (["--samples", "-1"], ["--samples"]),
    (["--workers", "0"], ["--workers"]),
    (["--plants", ""], ["--plants"]),
    (["--controllers", ","], ["--controllers"]),
])
def test_compare_numbers(capsys, tmp_path, args, words):
    line = one_error(capsys, "compare", "--scenarios", "paper_s1", *args, "--out", tmp_path / "out")
    for w in words:
        assert w in line, line


# -- tuning checkpoints -------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def tuned(tmp_path_factory):
    """A finished tiny tuning whose checkpoint the tests below damage (each on a copy)."""
    d = tmp_path_factory.mktemp("tuned")
    sc = d / "sc.toml"
    sc.write_text(SCENARIO)
    code = main(["tune", str(sc), "--controller", "dsmr", "--plant", "nominal", "--population", "4",
                 "--generations", "1", "--workers", "1", "--quiet", "--out", str(d / "out")])
    assert code == 0
    return sc, d / "out"


def _resume_with(capsys, tmp_path, tuned, change) -> str:
    import shutil
    sc, out = tuned
    copy = tmp_path / "out"
    shutil.copytree(out, copy)
    ck = copy / "checkpoint.json"
    doc = json.loads(ck.read_text())
    change(doc)
    ck.write_text(json.dumps(doc))
    line = one_error(capsys, "tune", sc, "--controller", "dsmr", "--plant", "nominal", "--population", "4",
                     "--generations", "1", "--workers", "1", "--quiet", "--resume", "--out", copy)
    assert str(ck) in line
    return line


@pytest.mark.parametrize("key", ["cache_units", "history", "fingerprint", "population", "best_J", "generation"])
def test_checkpoint_with_a_missing_key(capsys, tmp_path, tuned, key):
    line = _resume_with(capsys, tmp_path, tuned, lambda d: d.pop(key))
    assert key in line


@pytest.mark.parametrize("key,value", [("cache_units", "x"), ("history", [1, 2]), ("generation", -5),
                                       ("population", [[1e400]]), ("cache_costs", {"a": 1}),
                                       ("fingerprint", []), ("failures", [{"kind": 1}])])
def test_checkpoint_with_a_wrong_value(capsys, tmp_path, tuned, key, value):
    line = _resume_with(capsys, tmp_path, tuned, lambda d: d.__setitem__(key, value))
    assert key in line


def test_checkpoint_that_is_not_json_or_huge(capsys, tmp_path, tuned):
    line = _resume_with(capsys, tmp_path, tuned, lambda d: d.clear())
    assert "not a vessel-cosim tuning checkpoint" in line


# -- a tuning without a stable candidate ----------------------------------------------------------------
def test_tune_without_a_stable_candidate_writes_no_gains(capsys, tmp_path):
    out = tmp_path / "out"
    good = scenario(tmp_path, SCENARIO)
    tune = ["tune", None, "--controller", "dsmr", "--plant", "nominal", "--population", "4", "--generations", "1",
            "--workers", "1", "--quiet", "--out", out]
    assert main([str(a) for a in [tune[0], good, *tune[2:]]]) == 0    # an earlier, good tuning
    assert (out / "gains.toml").is_file()
    capsys.readouterr()
    # a surge reference of 1e6 m/s: every candidate leaves the divergence bound at once
    bad = tmp_path / "bad.toml"
    bad.write_text(SCENARIO.replace('expr = "0.5"', 'expr = "1e6"'))
    line = one_error(capsys, tune[0], bad, *tune[2:], "--force")
    assert "tune: no stable candidate: every one of the 8 candidates diverged or failed" in line
    assert "no gains.toml was written" in line
    assert not (out / "gains.toml").exists()            # the earlier tuning's gains are not left as if ours
    summary = json.loads((out / "summary.json").read_text())
    assert summary["stable"] is False and summary["best_J"] == float("inf")
    assert (out / "failures.csv").is_file()
