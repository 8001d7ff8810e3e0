"""Closed loops of plant FMU + controller: theory-predicted behaviour, divergence reports, the run CLI."""
from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from cosim.cli.main import main
from cosim.loop.closed_loop import build_loop, run_closed_loop, run_controllers
from cosim.studies.reproduce.study import decay_factor, predicted_rmse, reference_jumps
from cosim.vessel.scenario import load_scenario


@pytest.fixture(scope="module")
def s1():
    return load_scenario("paper_s1")


@pytest.mark.parametrize("controller", ["ga-dsta", "dsta", "dsmr"])
def test_causal_rmse_on_f0_is_the_decay_of_the_reference_jumps(s1, controller):
    """On F0 (plant = design model) with a causal reference, each jump Delta leaves an error that
    decays per sample by rho = K_1 (DSTA) or 1 - qT (DSMR): RMSE = sqrt(sum Delta^2 / (N (1 - rho^2))).
    The Omega/epsilon terms and the smooth parts add a little; u and v agree within 1 %."""
    r = run_closed_loop(s1, "nominal", controller, reference="causal")
    pred = predicted_rmse(s1, controller)
    assert r.metrics.u_rmse == pytest.approx(pred[0], rel=0.01)
    assert r.metrics.v_rmse == pytest.approx(pred[1], rel=0.01)
    assert r.metrics.r_rmse == pytest.approx(pred[2], rel=0.05)


@pytest.mark.parametrize("controller", ["dsta", "dsmr"])
def test_error_after_the_surge_jump_decays_by_the_predicted_factor(s1, controller):
    r = run_closed_loop(s1, "nominal", controller, reference="causal")
    e = r.series["e_u"].to_numpy()
    k0 = int(round(10.0 / s1.step))
    rho = decay_factor(controller)[0]
    ratios = e[k0 + 1: k0 + 6] / e[k0: k0 + 5]
    np.testing.assert_allclose(ratios, rho, atol=0.02)


def test_preview_reference_anticipates_the_jumps(s1):
    causal = run_closed_loop(s1, "nominal", "dsta", reference="causal")
    preview = run_closed_loop(s1, "nominal", "dsta", reference="preview")
    assert preview.metrics.u_rmse < 1e-2 * causal.metrics.u_rmse


def test_jumps_found_in_the_paper_references(s1):
    j = reference_jumps(s1)
    assert [t for t, _ in j["u"]] == [10.0, 20.0, 30.0]
    assert j["u"][0][1] == pytest.approx(-10 * math.sin(1.0) + 5 * math.cos(math.pi) - 0.1 * 9.99 ** 2)
    assert [t for t, _ in j["r"]] == [0.0, 10.0, 20.0, 30.0]


def test_a_diverging_run_is_reported_with_its_time_not_as_nan_rows(s1):
    # the paper's nominal model with the second-order TDE destabilises F2 (see the report)
    r = run_closed_loop(s1, "nonlinear", "dsta", reference="causal")
    assert r.diverged and r.metrics is None
    assert 0.0 < r.diverged_at < 5.0
    assert "plant." in r.message and "t =" in r.message
    row = r.row()
    assert row["diverged"] is True and row["diverged_at"] == r.diverged_at and math.isnan(row["u_rmse"])
    assert np.isfinite(r.series[["u", "v", "r"]].to_numpy()).all()


def test_loop_reuses_its_fmu_across_controllers_and_runs(s1):
    once = run_controllers(s1, "nominal", ["dsta", "dsmr"], reference="causal")
    again = [run_closed_loop(s1, "nominal", c, reference="causal") for c in ("dsta", "dsmr")]
    for a, b in zip(once, again):
        pd.testing.assert_frame_equal(a.series, b.series)


def test_fmi2_and_fmi3_plants_give_the_same_closed_loop(s1):
    a = run_closed_loop(s1, "nonlinear", "dsta", reference="causal", nominal="full", fmi_version=2)
    b = run_closed_loop(s1, "nonlinear", "dsta", reference="causal", nominal="full", fmi_version=3)
    np.testing.assert_allclose(a.series.to_numpy(), b.series.to_numpy(), rtol=0, atol=1e-9)


def test_disturbance_channels_enter_the_plant(tmp_path):
    s2 = load_scenario("paper_s2")
    acc = run_closed_loop(s2, "nominal", "dsta", reference="causal")
    force = run_closed_loop(s2.with_channel("force"), "nominal", "dsta", reference="causal")
    none = run_closed_loop(s2.without_disturbance(), "nominal", "dsta", reference="causal")
    assert acc.metrics.energy_fro != none.metrics.energy_fro
    assert force.metrics.energy_fro != acc.metrics.energy_fro


def test_actuated_plant_goes_through_the_thrust_allocation(s1):
    loop = build_loop(s1, "actuated", "dsta", reference="causal", nominal="full")
    try:
        assert loop.allocation is not None
        r = loop.run()
    finally:
        loop.close()
    assert {"n_port", "n_stbd", "n_bow", "saturated"} <= set(r.series.columns)
    # the paper's references ask for far more thrust than a 125 kg vessel's thrusters give
    assert r.metrics is not None and r.metrics.saturation_time > 1.0


def test_run_cli_writes_metrics_series_and_figures(tmp_path, capsys):
    out = tmp_path / "out"
    code = main(["run", "paper_s1", "--plant", "nominal", "--controllers", "dsta,dsmr",
                 "--reference", "causal", "--out", str(out)])
    assert code == 0
    df = pd.read_csv(out / "metrics.csv")
    assert list(df.columns[:12]) == ["scenario", "plant", "controller", "reference", "nominal", "u_rmse",
                                     "v_rmse", "r_rmse", "energy_fro", "cost_J", "chattering", "peak_tau"]
    assert list(df.controller) == ["dsta", "dsmr"] and (df.reference == "causal").all()
    assert len(list((out / "series").glob("*.csv"))) == 2
    assert len(list(out.glob("*.png"))) >= 3


def test_run_cli_gains_file(tmp_path):
    from controllers import PRESETS, save_gains
    g = tmp_path / "mine.toml"
    save_gains(g, "dsta", PRESETS["dsta"], {"reference": "causal"})
    code = main(["run", "paper_s1", "--plant", "nominal", "--controllers", "", "--gains", str(g),
                 "--out", str(tmp_path / "o"), "--no-figures"])
    assert code == 0
    df = pd.read_csv(tmp_path / "o" / "metrics.csv")
    assert list(df.controller) == ["mine"]
    assert df.reference[0] == "causal"


@pytest.mark.parametrize("argv, needle", [
    (["run", "nope_scenario", "--out", "X"], "nope_scenario"),
    (["run", "paper_s1", "--plant", "warp-drive", "--out", "X"], "warp-drive"),
    (["run", "paper_s1", "--plant", "nominal", "--controllers", "pid", "--out", "X"], "pid"),
])
def test_run_cli_bad_input_is_one_line_exit_2(tmp_path, capsys, argv, needle):
    argv = [a if a != "X" else str(tmp_path / "o") for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0]
    assert not (tmp_path / "o" / "metrics.csv").exists()
