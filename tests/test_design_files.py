"""Design-model files (cosim.vessel.nominal): the forms, their units and frames, and every bad file."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from controllers import DSTAGains, load_gains, make_controller, save_gains
from cosim.cli.main import main
from cosim.core.errors import ConfigError
from cosim.vessel.nominal import NominalModel, builtin_nominal, load_design, save_design

# Table 2 by hand (docs/model.md): M = M_RB + M_A, D = D_L
M_TABLE2 = np.array([[125.37 + 3.5, 0, 0],
                     [0, 125.37 + 41.55, 125.37 * 0.232 + 14.0],
                     [0, 125.37 * 0.232 + 14.0, 1.5 + 28.0]])
D_TABLE2 = np.array([[4.27, 0, 0], [0, 25.63, 19.44], [0, 19.44, 32.65]])
UNITS_SI = '[units]\nmass = "kg"\nlength = "m"\ntime = "s"\n'
TABLE2 = """[coefficients]
m = 125.37
x_g = 0.232
I_z = 1.5
X_udot = -3.5
Y_vdot = -41.55
Y_rdot = -14.0
N_rdot = -28.0
X_u = -4.27
Y_v = -25.63
Y_r = -19.44
N_r = -32.65
"""


def write(tmp_path, text, name="design.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def matrices(M, D):
    rows = lambda X: "[" + ", ".join("[" + ", ".join(repr(float(x)) for x in r) + "]" for r in X) + "]"  # noqa: E731
    return f"[matrices]\nM_hat = {rows(M)}\nD_hat = {rows(D)}\n"


def test_table2_coefficients_give_the_hand_derived_matrices(tmp_path):
    d = load_design(write(tmp_path, UNITS_SI + TABLE2))
    assert np.allclose(d.M, M_TABLE2, rtol=0, atol=1e-12) and np.allclose(d.D, D_TABLE2, rtol=0, atol=1e-12)
    assert d.label == "design"          # the file's stem


@pytest.mark.parametrize("reduce, M, D", [
    ("paper", np.diag([125.37, 125.37, 1.5]), np.diag([4.27, 25.63, 32.65])),
    ("diagonal", np.diag(np.diag(M_TABLE2)), np.diag([4.27, 25.63, 32.65])),
])
def test_coefficients_reduced_as_the_paper_options(tmp_path, reduce, M, D):
    d = load_design(write(tmp_path, UNITS_SI + TABLE2 + f'reduce = "{reduce}"\n'))
    assert np.allclose(d.M, M, atol=1e-12) and np.allclose(d.D, D, atol=1e-12)


def test_matrices_in_tonnes_and_feet_are_converted_to_si(tmp_path):
    ft = 0.3048
    M = np.array([[2.0, 0, 0], [0, 3.0, 0.5], [0, 0.5, 40.0]])      # t, t ft, t ft^2
    D = np.array([[0.1, 0, 0], [0, 0.2, 0.05], [0, 0.05, 1.0]])      # t/s, t ft/s, t ft^2/s
    text = '[units]\nmass = "t"\nlength = "ft"\ntime = "s"\n' + matrices(M, D)
    d = load_design(write(tmp_path, text))
    lever = np.array([[1, 1, ft], [1, 1, ft], [ft, ft, ft * ft]])
    assert np.allclose(d.M, 1e3 * M * lever, rtol=1e-14) and np.allclose(d.D, 1e3 * D * lever, rtol=1e-14)


def test_an_flu_matrix_is_turned_into_frd(tmp_path):
    # FLU: y to port, z up; the sway-yaw coupling keeps its sign, the surge couplings flip
    M = np.array([[100.0, 1.0, 2.0], [1.0, 150.0, -40.0], [2.0, -40.0, 30.0]])
    d = load_design(write(tmp_path, 'frame = "FLU"\n' + UNITS_SI + matrices(M, np.eye(3))))
    S = np.diag([1.0, -1.0, -1.0])
    assert np.array_equal(d.M, S @ M @ S) and d.M[0, 1] == -1.0 and d.M[1, 2] == -40.0


def test_save_and_load_round_trip_exactly(tmp_path):
    d = dataclasses.replace(builtin_nominal("full").relabel("vessel_x"), tde_order=1,
                            provenance=(("plant", "vessel.fmu"),))
    back = load_design(save_design(tmp_path / "x.toml", d, comment="written by a test"))
    assert back == d and back.M_hat == d.M_hat and back.D_hat == d.D_hat and back.tde_order == 1
    assert dict(back.provenance) == {"plant": "vessel.fmu"}


def test_a_design_equal_to_full_steers_exactly_as_the_builtin_full(short_scenario):
    from cosim.loop.closed_loop import run_closed_loop
    same = builtin_nominal("full").relabel("copy_of_full")
    a = run_closed_loop(short_scenario, "linear", "dsta", nominal="full")
    b = run_closed_loop(short_scenario, "linear", "dsta", design=same)
    assert b.nominal == "copy_of_full"
    assert np.array_equal(a.series.to_numpy(), b.series.to_numpy())


def test_gains_files_carry_their_design_model(tmp_path):
    design = NominalModel(((200.0, 0, 0), (0, 300.0, 10.0), (0, 10.0, 50.0)),
                          ((10.0, 0, 0), (0, 20.0, 1.0), (0, 1.0, 30.0)), "my_vessel")
    gains = make_controller("dsta").gains
    path = save_gains(tmp_path / "g.toml", "dsta", gains, {"design": design, "tde_order": 1})
    _law, _g, options = load_gains(path)
    assert options["design"] == design.relabel("my_vessel") and options["tde_order"] == 1
    ctrl = make_controller(path)
    assert ctrl.nominal == "my_vessel" and np.allclose(ctrl.model.B, 0.01 * np.linalg.inv(design.M))
    # an explicit built-in nominal model wins over the file's design
    assert make_controller(path, nominal="full").nominal == "full"


def test_a_robust_design_brings_its_tde_order_unless_one_is_given(tmp_path):
    design = dataclasses.replace(builtin_nominal("full").relabel("robust"), tde_order=1)
    assert make_controller("dsta", design=design).tde_order == 1
    assert make_controller("dsta", design=design, tde_order=2).tde_order == 2


def test_nominal_and_design_together_are_refused():
    with pytest.raises(ConfigError, match="give the design model once"):
        make_controller("dsta", nominal="full", design=builtin_nominal("full"))


def test_a_gains_file_with_both_nominal_and_design_is_refused(tmp_path):
    text = ('law = "dsmr"\n[gains]\nK_p = [0.8, 0.8, 0.8]\nq = [20.0, 20.0, 20.0]\nepsilon = [0.02, 0.02, 0.02]\n'
            '[options]\nnominal = "full"\n[design]\n' + UNITS_SI.replace("[units]", "[design.units]")
            + matrices(np.eye(3), np.eye(3)).replace("[matrices]", "[design.matrices]"))
    with pytest.raises(ConfigError, match="both give the design model"):
        load_gains(write(tmp_path, text, "g.toml"))


BAD = {
    "singular": (UNITS_SI + matrices(np.diag([1.0, 1.0, 0.0]), np.eye(3)), "M_hat is singular"),
    "nearly singular": (UNITS_SI + matrices([[1.0, 1.0, 0], [1.0, 1.0 + 1e-15, 0], [0, 0, 1]], np.eye(3)),
                        "M_hat is singular"),
    "nan": (UNITS_SI + matrices(np.eye(3), np.eye(3)).replace("1.0]]\n", "nan]]\n", 1), "must be finite, got nan"),
    "inf in coefficients": (UNITS_SI + TABLE2.replace("X_u = -4.27", "X_u = inf"), "X_u: must be finite"),
    "two rows": (UNITS_SI + "[matrices]\nM_hat = [[1, 0, 0], [0, 1, 0]]\nD_hat = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\n",
                 "expected a 3x3 matrix"),
    "short row": (UNITS_SI + "[matrices]\nM_hat = [[1, 0, 0], [0, 1], [0, 0, 1]]\nD_hat = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\n",
                  "row v must have three numbers"),
    "a string entry": (UNITS_SI + matrices(np.eye(3), np.eye(3)).replace("0.0", '"zero"', 1), "expected a number"),
    "units missing": (matrices(np.eye(3), np.eye(3)), "state the units"),
    "a speed for mass": (UNITS_SI.replace('"kg"', '"m/s"') + matrices(np.eye(3), np.eye(3)), "is not a unit of mass"),
    "an unknown unit": (UNITS_SI.replace('"m"', '"furlong"') + matrices(np.eye(3), np.eye(3)), "unknown unit 'furlong'"),
    "time in degrees": (UNITS_SI.replace('"s"', '"deg"') + matrices(np.eye(3), np.eye(3)), "is not a unit of time"),
    "both forms": (UNITS_SI + TABLE2 + matrices(np.eye(3), np.eye(3)), "exactly one of them"),
    "no form": (UNITS_SI, "exactly one of them"),
    "unknown field": (UNITS_SI + matrices(np.eye(3), np.eye(3)) + "[gains]\nK_p = 1\n", "unknown field 'gains'"),
    "positive added mass": (UNITS_SI + TABLE2.replace("Y_vdot = -41.55", "Y_vdot = 400.0"), "not positive definite"),
    "missing mass": (UNITS_SI + TABLE2.replace("m = 125.37\n", ""), "missing m"),
    "a wrong frame": ('frame = "ENU"\n' + UNITS_SI + matrices(np.eye(3), np.eye(3)), "frame = 'ENU' is not valid"),
    "not TOML": ("[units\nmass = ", "invalid TOML"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_design_files_are_one_line_errors(tmp_path, case):
    text, message = BAD[case]
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace(")", r"\)")) as e:
        load_design(write(tmp_path, text))
    assert "\n" not in str(e.value) and "design.toml" in str(e.value)


@pytest.mark.parametrize("case", ["singular", "nan", "two rows", "a speed for mass"])
def test_bad_design_files_exit_2_from_every_command(tmp_path, capsys, short_scenario, case):
    path = write(tmp_path, BAD[case][0])
    out = tmp_path / "out"
    commands = [
        ["run", str(short_scenario), "--plant", "linear", "--controllers", "dsta", "--design", str(path), "--out", str(out)],
        ["tune", str(short_scenario), "--controller", "dsta", "--design", str(path), "--out", str(out)],
        ["compare", "--plants", "linear", "--scenarios", str(short_scenario), "--design", str(path), "--out", str(out)],
        ["export-controller", "--controller", "dsta", "--design", str(path), "--out", str(tmp_path / "c.fmu")],
        ["analyze", "--plants", "linear", "--at", "0,0,0", "--design", str(path), "--out", str(out)],
    ]
    for argv in commands:
        assert main(argv) == 2, argv[0]
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and BAD[case][1].split("(")[0].strip() in err, (argv[0], err)
    assert not out.exists() and not (tmp_path / "c.fmu").exists()


def test_design_and_nominal_on_one_command_line_are_refused(tmp_path, capsys, short_scenario):
    path = save_design(tmp_path / "d.toml", builtin_nominal("full"))
    assert main(["run", str(short_scenario), "--nominal", "full", "--design", str(path), "--out", str(tmp_path / "o")]) == 2
    assert "give the design model once" in capsys.readouterr().err


def test_dsta_gains_are_unchanged_by_a_design():
    g = DSTAGains(K_p=(0.4,) * 3, K_1=(0.5,) * 3, K_2=(0.3,) * 3, Omega_1=(0.02,) * 3, Omega_2=(0.02,) * 3)
    assert make_controller(g, design=builtin_nominal("diagonal").relabel("d")).gains == g


def test_a_huge_or_binary_design_file_is_refused_before_parsing(tmp_path):
    from cosim.core.values import MAX_INPUT_BYTES
    huge = tmp_path / "huge.toml"
    with huge.open("wb") as fh:              # sparse: the size is what is checked, not the bytes read
        fh.truncate(MAX_INPUT_BYTES + 1)
    with pytest.raises(ConfigError, match=r"huge\.toml: \d+ bytes is too large for a design file"):
        load_design(huge)
    binary = tmp_path / "binary.toml"
    binary.write_bytes(b"\xff\xfe\x00M_hat")
    with pytest.raises(ConfigError, match=r"binary\.toml: not a UTF-8 text file"):
        load_design(binary)
