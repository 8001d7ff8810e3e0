"""Identification of design models (cosim.vessel.identification, `vessel-cosim identify`).

The truths: F1's M and D_L (Table 2 by hand, tests/test_design_files.py), the Jacobian of F2's
own model-exchange derivatives (`analyze`'s linearisation), exact fits of a simulated linear
model, and error paths on plants that cannot be identified.
"""
from __future__ import annotations

import numpy as np
import pytest
from external_fmus import MAPPINGS

from cosim.cli.main import main
from cosim.studies.analysis.linearize import linearize_plant
from cosim.vessel.identification import IdentificationError, IdentificationSettings, identify_plant
from cosim.vessel.identification.excitation import MultisineDesign, multisine
from cosim.vessel.identification.fit import (
    actuator_force,
    continuous_pair,
    entrywise_error,
    fit_velocity,
    prediction_errors,
)
from cosim.vessel.model import VesselParameters
from cosim.vessel.nominal import load_design


def jacobian_pair(plant: str, nu0) -> tuple[np.ndarray, np.ndarray]:
    """(M, D) of the continuous Jacobian analyze derives from the ME derivatives: B_c^-1, -B_c^-1 A_c."""
    lin = linearize_plant(plant, nu0)
    M = np.linalg.inv(lin.continuous.B)
    return M, -M @ lin.continuous.A


# -- the fit alone, on a simulated linear model ---------------------------------------------------
def _simulate(M, D, T, tau, tc=0.0, f0=None):
    """ZOH-exact simulation of M nu_dot + D nu = f + f0, f = tau through a first-order lag tc."""
    import scipy.linalg
    Ac, Bc = -np.linalg.solve(M, D), np.linalg.inv(M)
    Z = np.zeros((7, 7))
    Z[:3, :3], Z[:3, 3:6] = Ac, Bc
    Z[:3, 6] = Bc @ (np.zeros(3) if f0 is None else f0)
    E = scipy.linalg.expm(Z * T)
    f = actuator_force(tau, tc, T)
    nu = np.zeros((len(tau) + 1, 3))
    for k in range(len(tau)):
        nu[k + 1] = E[:3, :3] @ nu[k] + E[:3, 3:6] @ f[k] + E[:3, 6]
    return nu


@pytest.fixture(scope="module")
def excitation():
    return multisine(MultisineDesign(), 0.01, 2048, 3) * np.array([30.0, 25.0, 3.0])


def test_the_fit_recovers_a_linear_model_exactly(excitation):
    p = VesselParameters()
    f0 = np.array([3.0, -1.0, 0.5])
    nu = _simulate(p.M, p.D_L, 0.01, excitation, f0=f0)
    M, D, f, _imag = continuous_pair(fit_velocity(nu, excitation), 0.01)
    assert entrywise_error(M, p.M) < 1e-9 and entrywise_error(D, p.D_L) < 1e-9 and np.allclose(f, f0, atol=1e-7)


def test_from_the_pose_alone_f1_is_recovered_as_from_its_velocities():
    # our F1 FMU mapped positions-only: its u v r are never read. The mean velocity over each sample
    # is exactly G nu + H tau for a held force; only the rotation by the heading is approximate
    # (second order in r T), so M and D_L come back far better than differencing would give
    from cosim.vessel.plants import plant_fmu
    p = VesselParameters()
    ident = identify_plant(plant_fmu("linear"), mapping=MAPPINGS / "positions_only.toml")
    e = ident.points[0].experiment
    assert ident.pose_only and entrywise_error(e.M, p.M) < 1e-4 and entrywise_error(e.D, p.D_L) < 1e-3


def test_an_actuator_lag_is_fitted_and_left_out_of_the_design_pair(excitation):
    p = VesselParameters()
    nu = _simulate(p.M, p.D_L, 0.01, excitation, tc=0.05)
    plain = fit_velocity(nu, excitation)
    lagged = fit_velocity(nu, excitation, 0.05, 0.01)
    M, D, _f, _ = continuous_pair(lagged, 0.01)
    assert entrywise_error(M, p.M) < 1e-3 and entrywise_error(D, p.D_L) < 1e-2
    e_plain = prediction_errors(plain, nu, excitation, 0.01, free_run=False)["one_step_rel"]
    e_lag = prediction_errors(lagged, nu, excitation, 0.01, free_run=False)["one_step_rel"]
    assert np.all(e_lag < 1e-3 * e_plain)


def test_multisine_lines_are_zippered_and_unit_rms():
    d = MultisineDesign(period=10.24, f_min=0.3, f_max=40.0)
    lines = d.lines(0.01)
    assert not (set(lines[0]) & set(lines[1])) and not (set(lines[1]) & set(lines[2]))
    e = multisine(d, 0.01, 1024, 0)
    assert np.allclose(np.sqrt(np.mean(e ** 2, axis=0)), 1.0, rtol=1e-9)
    assert np.allclose((e[:, 0] * e[:, 1]).mean(), 0.0, atol=1e-9)       # orthogonal over a period


# -- through the plant interface ----------------------------------------------------------------------
def test_f1_recovers_M_and_D_L_within_1_percent():
    p = VesselParameters()
    ident = identify_plant("linear")
    e = ident.points[0].experiment
    # the bound is 1 %; a noise-free linear plant does far better (RK4 in the FMU: ~1e-10)
    assert entrywise_error(e.M, p.M) < 0.01 and entrywise_error(e.D, p.D_L) < 0.01
    assert entrywise_error(e.M, p.M) < 1e-6 and entrywise_error(e.D, p.D_L) < 1e-6
    q = ident.points[0].quality
    assert np.all(q["one_step_rel"] < 1e-6) and q["stable"] and q["cond"] < 100


@pytest.fixture(scope="module")
def f2_at_rest():
    """F2 identified at rest (two tests read it: computed once)."""
    return identify_plant("nonlinear", points=[(0.0, 0.0, 0.0)])


@pytest.mark.parametrize("nu0", [(0.0, 0.0, 0.0), (2.0, 0.0, 0.0)])
def test_f2_agrees_with_the_jacobian_analyze_derives_within_2_percent(nu0, request):
    ident = request.getfixturevalue("f2_at_rest") if nu0 == (0.0, 0.0, 0.0) else identify_plant("nonlinear", points=[nu0])
    e = ident.points[0].experiment
    M, D = jacobian_pair("nonlinear", nu0)
    assert entrywise_error(e.M, M) < 0.02 and entrywise_error(e.D, D) < 0.02
    assert not ident.points[0].quality["stable"] if nu0[0] else ident.points[0].quality["stable"]


def test_f2_from_its_pose_alone_agrees_with_the_jacobian(own_fmu):
    ident = identify_plant(own_fmu, mapping=MAPPINGS / "positions_only.toml", points=[(2.0, 0.0, 0.0)])
    assert ident.pose_only
    M, D = jacobian_pair("nonlinear", (2.0, 0.0, 0.0))
    e = ident.points[0].experiment
    assert entrywise_error(e.M, M) < 0.02 and entrywise_error(e.D, D) < 0.02


def test_the_mapped_pythonfmu_vessel_is_identified_through_its_frames_and_thrusters(sea_vessel_fmu):
    # FLU/NWU, knots and degrees, two azimuths and a bow thruster: the same vessel as F2
    ident = identify_plant(sea_vessel_fmu, mapping=MAPPINGS / "sea_vessel.toml")
    M, D = jacobian_pair("nonlinear", (0.0, 0.0, 0.0))
    e = ident.points[0].experiment
    assert entrywise_error(e.M, M) < 0.02 and entrywise_error(e.D, D) < 0.02


def test_f3_fit_quality_says_how_far_a_linear_model_goes(f2_at_rest):
    from cosim.studies.designs.identify import poor
    f3 = identify_plant("actuated").points[0]
    f2 = f2_at_rest.points[0]
    assert poor(f3.quality) and not poor(f2.quality)
    assert any("actuators lag" in n for n in f3.experiment.notes)     # the motor lag is found
    assert np.mean(f3.quality["one_step_rel"]) > 100 * np.mean(f2.quality["one_step_rel"])


# -- what cannot be identified ----------------------------------------------------------------------
def test_a_dof_that_does_not_respond_is_a_one_line_error(tmp_path):
    # F3 through the rpm mapping with its bow thruster delivering nothing: sway has no actuator
    text = (MAPPINGS / "actuated_rpm.toml").read_text() + "\n[parameters]\nT_max_bow = 0.0\n"
    mapping = tmp_path / "broken_bow.toml"
    mapping.write_text(text.replace("[[thrusters]]", "[[thrusters]]", 1))
    from cosim.vessel.plants import plant_fmu
    with pytest.raises(IdentificationError) as e:
        identify_plant(plant_fmu("actuated"), mapping=mapping)
    msg = str(e.value)
    assert "sway does not respond" in msg and "Y 1 N" in msg and "from t = " in msg and "\n" not in msg


def test_an_experiment_that_diverges_is_a_one_line_error():
    # F2 at 5 m/s is directionally unstable (+5.9 1/s); a hold loop of 30 s (and its three
    # faster retries, down to 1.1 s) cannot hold it there
    settings = IdentificationSettings(hold_time_constant=30.0)
    with pytest.raises(IdentificationError) as e:
        identify_plant("nonlinear", points=[(5.0, 0.0, 0.0)], settings=settings)
    msg = str(e.value)
    assert "diverged" in msg and " at t = " in msg and ("sway" in msg or "yaw" in msg) and "\n" not in msg


# -- the command -------------------------------------------------------------------------------------
def test_cli_writes_a_design_file_a_report_and_a_figure(tmp_path, capsys):
    out = tmp_path / "ident"
    assert main(["identify", "--plant", "linear", "--at", "0,0,0", "--at", "1,0,0", "--out", str(out)]) == 0
    d0, d1 = load_design(out / "design.toml"), load_design(out / "design_P1.toml")
    p = VesselParameters()
    assert entrywise_error(d0.M, p.M) < 1e-6 and entrywise_error(d1.D, p.D_L) < 1e-6 and d0.label == "identified"
    report = (out / "report.md").read_text()
    assert "vessel-cosim identify --plant linear --at 0,0,0 --at 1,0,0" in report
    assert "one-step error (held out)" in report and "Condition number" in report
    assert (out / "fit.png").stat().st_size > 10_000 and (out / "identification.json").is_file()
    assert "identified in" in capsys.readouterr().out


@pytest.mark.parametrize("argv, text", [
    (["--at", "1,2"], "expected three numbers"),
    (["--plant", "nope"], "unknown plant 'nope'"),
])
def test_cli_errors_are_one_line(tmp_path, capsys, argv, text):
    assert main(["identify", *argv, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert text in err and len(err.splitlines()) == 1
    assert not (tmp_path / "o" / "design.toml").exists()


def test_cli_failed_identification_exits_2_without_a_design_file(tmp_path, capsys):
    text = (MAPPINGS / "actuated_rpm.toml").read_text() + "\n[parameters]\nT_max_bow = 0.0\n"
    mapping = tmp_path / "broken_bow.toml"
    mapping.write_text(text)
    from cosim.vessel.plants import plant_fmu
    out = tmp_path / "o"
    assert main(["identify", "--plant", str(plant_fmu("actuated")), "--mapping", str(mapping), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "sway does not respond" in err and len(err.splitlines()) == 1
    assert not (out / "design.toml").exists()


def test_cli_diverged_identification_exits_2_without_an_output_folder(tmp_path, capsys):
    # F2 at 50 m/s: the hold loop and its three faster retries cannot hold the vessel there
    out = tmp_path / "o"
    assert main(["identify", "--plant", "nonlinear", "--at", "50,0,0", "--no-figures", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("vessel-cosim: error: identify nonlinear at nu0 = (50, 0, 0)")
    assert "the experiment diverged" in err and " at t = " in err and "excitation RMS" in err
    assert not out.exists()
