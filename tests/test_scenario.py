"""Tests of the scenario loader and the paper's scenarios (cosim.vessel.scenario)."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import scipy.signal

from cosim.core.errors import ConfigError
from cosim.vessel.scenario import Scenario, load_scenario, scenarios_dir

BASE = """\
name = "tiny"
duration = 2.0
step = 0.5

[initial]
u = 1.0

[reference.u_d]
pieces = [{ from = 0, to = 1, expr = "t" }, { from = 1, to = 2, expr = "10 + t" }]
[reference.v_d]
pieces = [{ from = 0, to = 2, expr = "0" }]
[reference.r_d]
pieces = [{ from = 0, to = 2, expr = "pi/4" }]
"""


def write(tmp_path: Path, text: str, name: str = "s.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def load_error(tmp_path: Path, text: str) -> str:
    p = write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        load_scenario(p)
    msg = str(info.value)
    assert msg.startswith(str(p) + ":"), msg   # names the file ...
    assert "\n" not in msg
    return msg


# -- a small valid file --------------------------------------------------------------------
def test_tiny_scenario_samples_and_holds(tmp_path):
    s = load_scenario(write(tmp_path, BASE))
    assert isinstance(s, Scenario) and s.name == "tiny" and s.description == ""
    assert s.n_steps == 4
    np.testing.assert_allclose(s.time, [0, 0.5, 1.0, 1.5, 2.0])
    ref = s.reference_samples()
    assert set(ref) == {"u_d", "v_d", "r_d"} and all(len(v) == 6 for v in ref.values())
    # t = 1 takes the new piece; t = 2 and 2.5 (beyond the duration) take the last piece.
    np.testing.assert_allclose(ref["u_d"], [0, 0.5, 11, 11.5, 12, 12.5])
    np.testing.assert_allclose(ref["r_d"], np.pi / 4)
    assert s.initial == {"u": 1.0, "v": 0.0, "r": 0.0, "x": 0.0, "y": 0.0, "psi": 0.0}
    # No disturbance: zeros on the default channel.
    assert not s.has_disturbance and s.disturbance_channel == "acceleration"
    d = s.disturbance_samples()
    assert list(d) == ["a_ext_u", "a_ext_v", "a_ext_r"]
    assert all(len(v) == 5 and not v.any() for v in d.values())


def test_disturbance_channels(tmp_path):
    text = BASE + """
[disturbance]
channel = "force"
[disturbance.v]
pieces = [{ from = 0, to = 2, expr = "2*t" }]
"""
    s = load_scenario(write(tmp_path, text))
    assert s.disturbance_channel == "force" and set(s.disturbance) == {"v"}
    d = s.disturbance_samples()
    assert list(d) == ["tau_ext_X", "tau_ext_Y", "tau_ext_N"]
    np.testing.assert_allclose(d["tau_ext_Y"], [0, 1, 2, 3, 4])
    assert not d["tau_ext_X"].any() and not d["tau_ext_N"].any()
    a = s.with_channel("acceleration")
    assert a.disturbance_channel == "acceleration" and s.disturbance_channel == "force"
    np.testing.assert_allclose(a.disturbance_samples()["a_ext_v"], [0, 1, 2, 3, 4])
    assert not s.without_disturbance().disturbance_samples()["tau_ext_Y"].any()
    with pytest.raises(ConfigError, match="disturbance.channel.*'wind'"):
        s.with_channel("wind")


def test_signal_call_at_arbitrary_times(tmp_path):
    sig = load_scenario(write(tmp_path, BASE)).reference["u_d"]
    np.testing.assert_allclose(sig([-1.0, 0.25, 0.999, 1.0, 1.5, 7.0]), [-1.0, 0.25, 0.999, 11, 11.5, 17])
    # k*T rounding must not send a boundary sample to the previous piece: 0.1*10 is 1.0 but
    # 3*0.1 + 0.7 = 0.9999999999999999.
    assert sig(3 * 0.1 + 0.7) == pytest.approx(11.0)


# -- refusals ------------------------------------------------------------------------------
@pytest.mark.parametrize("old, new, field, words", [
    # gap between pieces
    ('{ from = 1, to = 2, expr = "10 + t" }', '{ from = 1.5, to = 2, expr = "10 + t" }',
     "reference.u_d.pieces[1].from", "gap"),
    # overlap
    ('{ from = 1, to = 2, expr = "10 + t" }', '{ from = 0.5, to = 2, expr = "10 + t" }',
     "reference.u_d.pieces[1].from", "overlap"),
    # not starting at 0
    ('pieces = [{ from = 0, to = 2, expr = "0" }]', 'pieces = [{ from = 0.5, to = 2, expr = "0" }]',
     "reference.v_d.pieces[0].from", "start at 0"),
    # ending before the duration
    ('pieces = [{ from = 0, to = 2, expr = "0" }]', 'pieces = [{ from = 0, to = 1.5, expr = "0" }]',
     "reference.v_d.pieces[0].to", "gap"),
    # to <= from
    ('{ from = 1, to = 2, expr = "10 + t" }', '{ from = 1, to = 1, expr = "10 + t" }',
     "reference.u_d.pieces[1]", "greater"),
    # unknown fields at every level
    ('name = "tiny"', 'name = "tiny"\nduraton = 3', "duraton", "allowed: name, description, duration"),
    ("u = 1.0", "u = 1.0\nw = 2.0", "initial.w", "allowed: u, v, r, x, y, psi"),
    ("[reference.r_d]", "[reference.w_d]\npieces = []\n[reference.r_d]", "reference.w_d", "allowed: u_d, v_d, r_d"),
    ('expr = "pi/4" }', 'expr = "pi/4", until = 3 }', "reference.r_d.pieces[0].until", "allowed: from, to, expr"),
    ('pieces = [{ from = 0, to = 2, expr = "0" }]', 'pieces = [{ from = 0, to = 2, expr = "0" }]\nvalue = 0',
     "reference.v_d.value", "allowed: pieces"),
    # wrong types
    ("duration = 2.0", 'duration = "2"', "duration", "must be a number"),
    ("duration = 2.0", "duration = true", "duration", "must be a number"),
    ("u = 1.0", 'u = "fast"', "initial.u", "must be a number"),
    ('expr = "pi/4"', "expr = 0.785", "reference.r_d.pieces[0].expr", "must be a string"),
    ('name = "tiny"', "name = 3", "name", "must be a string"),
    ('{ from = 1, to = 2, expr = "10 + t" }', '{ from = "1", to = 2, expr = "10 + t" }',
     "reference.u_d.pieces[1].from", "must be a number"),
    ('pieces = [{ from = 0, to = 2, expr = "0" }]', 'pieces = "0"', "reference.v_d.pieces", "array"),
    ("[initial]\nu = 1.0", "initial = 3", "initial", "must be a table"),
    # bad values
    ("step = 0.5", "step = 0.3", "step", "whole number of steps"),
    ("step = 0.5", "step = -0.5", "step", "> 0"),
    ("duration = 2.0", "duration = 0", "duration", "> 0"),
    ("duration = 2.0", "duration = inf", "duration", "finite"),
    # bad expressions
    ('expr = "t" }', 'expr = "__import__(\'os\')" }', "reference.u_d.pieces[0].expr", "__import__"),
    ('expr = "t" }', 'expr = "np.sin(t)" }', "reference.u_d.pieces[0].expr", "np.sin"),
    ('expr = "t" }', 'expr = "t +" }', "reference.u_d.pieces[0].expr", "invalid"),
    ('expr = "t" }', 'expr = "log(t)" }', "reference.u_d.pieces[0].expr", "t = 0 s"),
    # missing fields
    ("step = 0.5\n", "", "step", "missing"),
    ('[reference.v_d]\npieces = [{ from = 0, to = 2, expr = "0" }]\n', "", "reference.v_d", "missing"),
    ('{ from = 0, to = 2, expr = "0" }', '{ from = 0, to = 2 }', "reference.v_d.pieces[0].expr", "missing"),
])
def test_loader_refuses(tmp_path, old, new, field, words):
    assert old in BASE
    msg = load_error(tmp_path, BASE.replace(old, new, 1))
    assert f": {field}" in msg, msg                  # ... and the field
    assert words in msg, msg


def test_loader_refuses_bad_disturbance(tmp_path):
    msg = load_error(tmp_path, BASE + '[disturbance]\nchannel = "wind"\n')
    assert "disturbance.channel" in msg and "acceleration, force" in msg
    msg = load_error(tmp_path, BASE + '[disturbance.psi]\npieces = []\n')
    assert "disturbance.psi" in msg and "allowed: channel, u, v, r" in msg
    msg = load_error(tmp_path, BASE + '[disturbance.r]\npieces = [{ from = 0, to = 1, expr = "0" }]\n')
    assert "disturbance.r.pieces[0].to" in msg


def test_missing_file_and_bad_toml(tmp_path):
    missing = tmp_path / "nope.toml"
    with pytest.raises(ConfigError, match=f"{missing}: scenario file not found"):
        load_scenario(missing)
    with pytest.raises(ConfigError, match="no_such_scenario.toml: scenario file not found.*paper_s1"):
        load_scenario("no_such_scenario")
    msg = load_error(tmp_path, "duration = = 3")
    assert "invalid TOML" in msg


# -- the paper's scenarios -----------------------------------------------------------------
@pytest.fixture(scope="module")
def s1() -> Scenario:
    return load_scenario("paper_s1")


@pytest.fixture(scope="module")
def s2() -> Scenario:
    return load_scenario("paper_s2")


def test_bare_names_resolve_to_the_bundled_files(s1, s2):
    assert s1.source == scenarios_dir() / "paper_s1.toml" and s1.source.is_file()
    assert load_scenario(str(s2.source)).name == "paper_s2"


def test_paper_grid(s1, s2):
    for s in (s1, s2):
        assert s.duration == 40.0 and s.step == 0.01 and s.n_steps == 4000
        assert len(s.time) == 4001 and s.time[-1] == pytest.approx(40.0)
        assert all(v == 0.0 for v in s.initial.values())
        assert all(len(v) == 4002 for v in s.reference_samples().values())
        assert all(len(v) == 4001 for v in s.disturbance_samples().values())


def at(samples: np.ndarray, t: float, step: float = 0.01) -> float:
    return float(samples[int(round(t / step))])


def test_paper_references_by_hand(s1):
    ref = s1.reference_samples()
    u, v, r = ref["u_d"], ref["v_d"], ref["r_d"]
    assert at(u, 5) == pytest.approx(2.5)                         # 0.1 * 5^2
    assert at(u, 10) == pytest.approx(-10 * math.sin(1) - 5)      # new piece at t = 10: cos(pi) = -1
    assert at(u, 9.99) == pytest.approx(0.1 * 9.99 ** 2)          # old piece just before
    assert at(u, 20) == pytest.approx(4.0)                        # 0.01*400 - 2 sin(pi)
    assert at(u, 25) == pytest.approx(6.25 - 2 * math.sin(1.25 * math.pi))
    assert at(u, 30) == pytest.approx(100 * math.exp(-3.75) * math.sin(24))
    assert at(v, 0) == 0.0 and at(v, 9.99) == 0.0
    assert at(v, 10) == pytest.approx(2.0)                        # 2 sin(pi/2)
    assert at(v, 25) == pytest.approx(-1.5)
    assert at(v, 35) == pytest.approx(0.8 * math.sin(17.5))
    assert at(r, 0) == pytest.approx(math.pi / 4)
    assert at(r, 10) == pytest.approx(0.4)
    assert at(r, 20) == pytest.approx(math.exp(-2.5) * math.sin(16))
    assert at(r, 30) == pytest.approx(math.pi / 3) and at(r, 39.99) == pytest.approx(math.pi / 3)
    # preview sample at t = 40.01 continues the last piece
    assert u[-1] == pytest.approx(100 * math.exp(-40.01 / 8) * math.sin(0.8 * 40.01))


def test_paper_s1_has_no_disturbance(s1):
    assert not s1.has_disturbance
    assert all(not v.any() for v in s1.disturbance_samples().values())


def test_paper_s2_references_equal_s1(s1, s2):
    for k, v in s1.reference_samples().items():
        np.testing.assert_array_equal(v, s2.reference_samples()[k])


def test_paper_disturbances_against_independent_code(s2):
    """Eqs. (48)-(50), written again with numpy/scipy and np.select."""
    assert s2.disturbance_channel == "acceleration"
    t = np.arange(4001) * 0.01
    saw = scipy.signal.sawtooth
    pi = np.pi
    seg = [t < 10, (t >= 10) & (t < 20), (t >= 20) & (t < 30), t >= 30]
    u = np.select(seg, [0 * t, 1.5 * np.sin(2 * pi * t) * np.cos(pi * t), 1.5 * saw(2 * pi * t), 0 * t])
    v = np.select(seg, [0 * t, 0.5 * saw(0.5 * pi * t), 0.5 * np.sin(0.2 * pi * t) * np.cos(0.2 * pi * t), 0 * t])
    r = np.select(seg, [0.2 * np.sin(0.5 * pi * t) * np.cos(0.4 * t) - 0.1 * np.sin(0.2 * t),
                        0 * t, 0.2 * saw(0.5 * pi * t), 0 * t])
    d = s2.disturbance_samples()
    # Samples exactly on a sawtooth jump (integer t for 2 pi t) may differ from scipy's rounding.
    on_jump = np.isclose(np.mod(t + 0.5, 1.0), 0.5) & seg[2]
    for got, want in [(d["a_ext_u"], u), (d["a_ext_v"], v), (d["a_ext_r"], r)]:
        np.testing.assert_allclose(got[~on_jump], want[~on_jump], atol=1e-12)
    # At the jumps the sawtooth takes the value after the jump (MATLAB: sawtooth(0) = -1).
    np.testing.assert_allclose(d["a_ext_u"][on_jump], -1.5)
    # hand values
    assert at(d["a_ext_u"], 10.25) == pytest.approx(1.5 * math.sin(20.5 * math.pi) * math.cos(10.25 * math.pi))
    assert at(d["a_ext_u"], 20.5) == pytest.approx(0.0, abs=1e-12)      # mid-ramp of sawtooth
    assert at(d["a_ext_u"], 20.25) == pytest.approx(-0.75)
    assert at(d["a_ext_v"], 12) == pytest.approx(-0.5)               # 0.5 sawtooth(6 pi), a jump: -1
    assert at(d["a_ext_v"], 14) == pytest.approx(0.0, abs=1e-12)     # 0.5 sawtooth(7 pi) = 0
    assert at(d["a_ext_r"], 22) == pytest.approx(0.0, abs=1e-12)     # 0.2 sawtooth(11 pi) = 0
    assert at(d["a_ext_r"], 1) == pytest.approx(0.2 * math.sin(0.5 * math.pi) * math.cos(0.4) - 0.1 * math.sin(0.2))
    # magnitudes as the paper states for u and v (+-1.5 m/s, +-0.5 m/s)
    assert np.max(np.abs(d["a_ext_u"])) == pytest.approx(1.5)
    assert np.max(np.abs(d["a_ext_v"])) == pytest.approx(0.5)


def test_paper_s2_force_channel(s2):
    f = s2.with_channel("force").disturbance_samples()
    a = s2.disturbance_samples()
    for fk, ak in zip(["tau_ext_X", "tau_ext_Y", "tau_ext_N"], ["a_ext_u", "a_ext_v", "a_ext_r"]):
        np.testing.assert_array_equal(f[fk], a[ak])
