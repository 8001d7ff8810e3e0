"""The matrix plant (vessel_matrix.fmu) and design models as plants (``linear:FILE.toml``).

Independent truth: scipy's DOP853 of nu_dot = M^-1 (tau + tau_ext + M a_ext + f0 - D nu),
eta_dot = R(psi) nu written out here (not the project's reference model), interval by interval
with the inputs held; F1's own FMU for the identified model of F1 (F1 is linear, so its
identified model is F1 itself).
"""
from __future__ import annotations

import functools

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu
from scipy.integrate import solve_ivp
from test_plant_fmus import STATES, Plant, T, input_table

from cosim.core.errors import ConfigError
from cosim.vessel.linear_plant import LinearPlantModel, is_linear_plant, linear_plant_spec
from cosim.vessel.model import VesselParameters
from cosim.vessel.nominal import NominalModel, save_design
from cosim.vessel.plants import open_plant, plant_fmu, plant_parameters

P = VesselParameters()
#: a full, non-symmetric M and D (every coupling present) and a constant force
M_TEST = P.M + np.array([[0.0, 3.0, -2.0], [1.5, 0.0, 4.0], [-1.0, 2.5, 0.0]])
D_TEST = P.D_L + np.array([[0.0, 1.0, -2.0], [0.5, 0.0, 1.0], [-1.0, 0.3, 0.0]])
F0_TEST = (1.0, -2.0, 0.5)


def _t(a):
    return tuple(tuple(float(x) for x in row) for row in np.asarray(a))


@pytest.fixture(scope="module")
def design_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("matrix") / "full.toml"
    save_design(path, NominalModel(_t(M_TEST), _t(D_TEST), "full-test", provenance=(("f0", list(F0_TEST)),)))
    return path


@functools.cache
def truth(M: tuple, D: tuple, f0: tuple, n_steps: int = 4000) -> np.ndarray:
    """u v r x y psi on the 0.01 s grid: DOP853 (rtol 1e-11) of the linear model, inputs held."""
    Mi, Dm, f = np.linalg.inv(np.array(M)), np.array(D), np.array(f0)
    Mm = np.array(M)
    table = input_table("linear", n_steps)
    cols = lambda names: np.stack([table[n] for n in names], axis=1)  # noqa: E731
    tau, tau_ext, a_ext = (cols(("tau_X", "tau_Y", "tau_N")), cols(("tau_ext_X", "tau_ext_Y", "tau_ext_N")),
                           cols(("a_ext_u", "a_ext_v", "a_ext_r")))

    def rhs(t, x, force):
        nu, psi = x[:3], x[5]
        c, s = np.cos(psi), np.sin(psi)
        return np.concatenate([Mi @ (force - Dm @ nu), [c * nu[0] - s * nu[1], s * nu[0] + c * nu[1], nu[2]]])

    x = np.zeros(6)
    out = [x]
    for k in range(n_steps):
        force = tau[k] + tau_ext[k] + Mm @ a_ext[k] + f
        sol = solve_ivp(rhs, (k * T, (k + 1) * T), x, method="DOP853", rtol=1e-11, atol=1e-13, args=(force,))
        assert sol.success
        x = sol.y[:, -1]
        out.append(x)
    return np.array(out)


def run_fmu(path, start: dict, n_steps: int = 4000) -> np.ndarray:
    plant = Plant(str(path), start=start)
    try:
        return plant.run(input_table("linear", n_steps))
    finally:
        plant.close()


@pytest.mark.parametrize("fmi_version", (2, 3))
def test_matrix_plant_matches_solve_ivp(design_file, fmi_version):
    model = LinearPlantModel.load(design_file)
    assert model.f0 == F0_TEST
    fmu = run_fmu(plant_fmu(linear_plant_spec(design_file), fmi_version), model.parameters())
    ref = truth(_t(M_TEST), _t(D_TEST), F0_TEST)
    err = np.abs(fmu - ref).max(axis=0)
    print(f"matrix FMI{fmi_version}: max |error| over 40 s " + " ".join(f"{n}={e:.1e}" for n, e in zip(STATES, err)))
    # the input is rich: several m/s, turning; every state moves
    assert np.abs(ref[:, 0]).max() > 3.0 and np.abs(ref[:, 1]).max() > 0.3 and np.abs(ref[:, 2]).max() > 0.1
    assert err[:3].max() <= 1e-8
    assert err[3:].max() <= 1e-7      # the pose integrates the velocities over 40 s


def test_default_matrix_plant_is_f1():
    """Start values M = M_RB + M_A, D = D_L, f0 = 0: the matrix plant is F1 (its own FMU)."""
    a = run_fmu(plant_fmu("matrix"), {}, 2000)
    b = run_fmu(plant_fmu("linear"), {}, 2000)
    assert np.abs(a - b).max() <= 1e-9
    assert np.abs(a[:, :3]).max() > 1.0


@pytest.mark.parametrize("fmi_version", (2, 3))
def test_matrix_fmu_is_valid_and_has_the_parameters(fmi_version):
    path = plant_fmu("matrix", fmi_version)
    assert validate_fmu(str(path)) == []
    md = read_model_description(str(path))
    by_name = {v.name: v for v in md.modelVariables}
    for name, unit in (("M_11", "kg"), ("M_23", "kg.m"), ("M_33", "kg.m2"), ("D_13", "kg.m/s"),
                       ("D_33", "kg.m2/s"), ("f0_X", "N"), ("f0_N", "N.m")):
        assert by_name[name].causality == "parameter" and by_name[name].unit == unit
    assert "m" not in by_name and "X_u" not in by_name        # no Table 2 parameters
    # with full matrices, surge depends on sway and yaw (F1's structure would say it does not)
    der_u = next(u for u in md.derivatives if u.variable.name == "der(u)")
    assert {"v", "r", "tau_Y", "tau_N"} <= {d.name for d in der_u.dependencies}


def test_singular_mass_matrix_is_refused_by_the_fmu():
    singular = {f"M_{i}{j}": 1.0 for i in (1, 2, 3) for j in (1, 2, 3)}
    with pytest.raises(FMICallException):
        Plant(str(plant_fmu("matrix")), start=singular)


def test_linear_plant_specs(design_file, tmp_path):
    spec = "linear:" + str(design_file)
    assert is_linear_plant(spec) and not is_linear_plant("linear")
    assert plant_fmu(spec).name == "vessel_matrix.fmu"
    params = plant_parameters(spec)
    assert params["M_12"] == 3.0 and params["D_31"] == -1.0 and params["f0_Y"] == -2.0
    slave = open_plant(spec, parameters={"u0": 0.5})
    try:
        assert slave.parameters["M_12"] == 3.0 and slave.parameters["u0"] == 0.5
    finally:
        slave.terminate()
    with pytest.raises(ConfigError, match="design file not found"):
        open_plant("linear:" + str(tmp_path / "missing.toml"))
    with pytest.raises(ConfigError, match="takes no mapping"):
        open_plant(spec, mapping=tmp_path / "m.toml")
    bad = tmp_path / "bad_f0.toml"
    bad.write_text(design_file.read_text().replace("f0 = [", "f0 = [7.0, "))
    with pytest.raises(ConfigError, match=r"\[provenance\] f0: expected three"):
        plant_parameters("linear:" + str(bad))


def test_identified_f1_as_a_plant_reproduces_f1(tmp_path):
    """identify F1, run its identified model as a plant: the same trajectory as F1 (F1 is linear)."""
    from cosim.studies.designs.identify import run_identification
    ident = run_identification("linear", tmp_path / "id", points=[(0.0, 0.0, 0.0)], figures=False)
    model = LinearPlantModel.load(tmp_path / "id" / "design.toml")
    assert model.label == "identified:linear"
    a = run_fmu(plant_fmu("matrix"), model.parameters())
    b = run_fmu(plant_fmu("linear"), {})
    diff = np.abs(a - b).max(axis=0)
    print("identified F1 vs F1 over 40 s: " + " ".join(f"{n}={d:.1e}" for n, d in zip(STATES, diff)))
    assert ident.nominal.distance(NominalModel(_t(P.M), _t(P.D_L)))[0] < 1e-6
    assert diff[:3].max() <= 1e-6 and diff[3:].max() <= 1e-5


def test_identify_recovers_the_matrix_plant(design_file):
    """identify on linear:FILE finds the file's M, D and f0 again (the plant is exactly that model)."""
    from cosim.vessel.identification import identify_plant
    ident = identify_plant("linear:" + str(design_file))
    dM, dD = ident.nominal.distance(NominalModel(_t(M_TEST), _t(D_TEST)))
    f0 = np.array(dict(ident.nominal.provenance)["f0"])
    assert dM < 1e-9 and dD < 1e-9
    assert np.allclose(f0, F0_TEST, rtol=1e-5, atol=1e-9)


def test_run_on_a_linear_plant_and_its_errors(design_file, short_scenario, tmp_path, capsys):
    from cosim.cli.main import main
    spec = "linear:" + str(design_file)
    out = tmp_path / "run"
    assert main(["run", str(short_scenario), "--plant", spec, "--controllers", "dsta", "--design", str(design_file),
                 "--out", str(out), "--no-figures"]) == 0
    import pandas as pd
    row = pd.read_csv(out / "metrics.csv").iloc[0]
    assert row.plant == "linear:full-test" and not row.diverged and row.u_rmse < 1e-3
    capsys.readouterr()
    missing = tmp_path / "nowhere" / "design.toml"
    code = main(["run", str(short_scenario), "--plant", f"linear:{missing}", "--controllers", "dsta",
                 "--out", str(tmp_path / "bad"), "--no-figures"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "design file not found" in err[0] and str(missing) in err[0]
    assert not (tmp_path / "bad").exists()
    code = main(["run", str(short_scenario), "--plant", "identified:linear", "--controllers", "dsta",
                 "--out", str(tmp_path / "bad"), "--no-figures"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "linear:DIR/design.toml" in err[0]
