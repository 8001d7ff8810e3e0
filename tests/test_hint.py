"""The hint before a doomed run, and the closed-loop analysis with a velocity estimator in the loop."""
from __future__ import annotations

import numpy as np
import pytest
from external_fmus import MAPPINGS

from controllers import DesignModel, make_controller
from cosim.cli.main import main
from cosim.studies.analysis.closed_loop import analyze_loop, controller_lti, loop_radius
from cosim.studies.analysis.hint import stability_hint
from cosim.studies.analysis.linearize import linearize_plant, with_pose
from cosim.vessel.observer import PoseObserver, backward_difference_lti
from cosim.vessel.plants import plant_fmu

ESTIMATORS = {
    "none": None,
    "backward": lambda m: backward_difference_lti(m.T),
    "observer": lambda m: PoseObserver(m.M_hat, m.D_hat, m.T).lti(),
}


@pytest.fixture(scope="module")
def f2():
    return linearize_plant("nonlinear", (0.0, 0.0, 0.0)).analysis_system()


@pytest.mark.parametrize("estimator", list(ESTIMATORS))
@pytest.mark.parametrize("nominal, tde", [("paper", 2), ("full", 1), ("full", 2), ("diagonal", 0)])
def test_the_fast_loop_matrix_has_the_interconnected_loops_radius(f2, estimator, nominal, tde):
    est = ESTIMATORS[estimator]
    P = f2 if est is None else with_pose(f2)
    for c in ("ga-dsta", "dsta", "dsmr"):
        g = make_controller(c).gains
        slow = analyze_loop(P, g, nominal=nominal, tde_order=tde, estimator=est, frequency=False).spectral_radius
        model = DesignModel.from_vessel(None, 0.01, nominal)
        fast = loop_radius(P, controller_lti(g, model, tde), None if est is None else est(model))
        assert fast == pytest.approx(slow, rel=1e-9, abs=1e-12)


def test_with_pose_keeps_the_velocities_and_integrates_them(f2):
    # against an independent integration (scipy's RK45) of nu_dot = A_c nu + B_c u, eta_dot = nu
    # (at rest, heading 0) with the force held over each sample
    from scipy.integrate import solve_ivp

    from cosim.studies.analysis.linearize import continuous_from_discrete
    P = with_pose(f2)
    Ac, Bc = continuous_from_discrete(f2.A, f2.B, 0.01)
    rng = np.random.default_rng(0)
    u = 20.0 * rng.standard_normal((50, 3))
    b = np.zeros(P.A.shape[0])
    x = np.zeros(6)
    for k in range(50):
        rhs = lambda t, z, f=u[k]: np.concatenate([Ac @ z[:3] + Bc @ f, z[:3]])  # noqa: E731
        x = solve_ivp(rhs, (0.0, 0.01), x, rtol=1e-12, atol=1e-15).y[:, -1]
        b = P.A @ b + P.B @ u[k]
        y = P.C @ b
        assert np.allclose(y[:3], x[:3], rtol=1e-8, atol=1e-13) and np.allclose(y[3:], x[3:], rtol=1e-8, atol=1e-13)


def test_the_analysis_explains_positions_only_runs(f2):
    # what tests/test_observer.py sees in the runs: the differenced pose diverges with the exact
    # design model, the observer does not
    P = with_pose(f2)
    model = DesignModel.from_vessel(None, 0.01, "full")
    for c in ("ga-dsta", "dsta", "dsmr"):
        ctrl = controller_lti(make_controller(c).gains, model, 2)
        assert loop_radius(P, ctrl, backward_difference_lti(0.01)) > 1.1
        assert loop_radius(P, ctrl, PoseObserver(model.M_hat, model.D_hat, 0.01).lti()) < 1.0
        assert loop_radius(f2, ctrl) < 1.0


def test_a_doomed_design_model_gets_a_hint_with_the_stable_options():
    hint = stability_hint("nonlinear", ["ga-dsta", "dsta", "dsmr"], nominal="paper")
    assert hint is not None and set(hint.unstable) == {"ga-dsta", "dsta", "dsmr"}
    assert all(r > 1.0 for r in hint.radii.values())
    options = [o for o, _r in hint.alternatives]
    assert "--nominal full --tde 2" in options and all(r < 1.0 for _o, r in hint.alternatives)
    assert "spectral radius" in hint.text() and "Stable here: --nominal full" in hint.text()
    assert stability_hint("nonlinear", ["ga-dsta", "dsta", "dsmr"], nominal="full") is None


def test_the_hint_covers_the_velocity_estimator(tmp_path):
    own = plant_fmu("nonlinear")
    # a mapped FMU is never run by the hint: without its identified model there is no hint
    assert stability_hint(own, ["dsta"], nominal="full", mapping=MAPPINGS / "positions_only.toml", out=tmp_path) is None
    from cosim.studies.designs.nominal import identified_design
    identified_design(own, tmp_path, mapping=MAPPINGS / "positions_only.toml")
    hint = stability_hint(own, ["dsta"], nominal="full", mapping=MAPPINGS / "positions_only.toml", out=tmp_path)
    assert hint is not None and hint.radii["dsta"] > 1.0 and "identified model" in hint.text()
    assert stability_hint(own, ["dsta"], nominal="full", mapping=MAPPINGS / "positions_only_observer.toml",
                          out=tmp_path) is None


def test_run_says_so_before_running(tmp_path, capsys, short_scenario):
    assert main(["run", str(short_scenario), "--plant", "nonlinear", "--controllers", "dsta", "--nominal", "paper",
                 "--no-figures", "--out", str(tmp_path / "a")]) == 0
    err = capsys.readouterr().err
    assert "warning: nonlinear: the linear loop at rest" in err and "--nominal full" in err
    assert main(["run", str(short_scenario), "--plant", "nonlinear", "--controllers", "dsta", "--nominal", "full",
                 "--no-figures", "--out", str(tmp_path / "b")]) == 0
    assert "the linear loop" not in capsys.readouterr().err


# -- behind thrusters: the TDE's input and the actuators' lag --------------------------------------------
def test_f3_is_stable_with_the_delivered_tde_and_the_hint_says_which_input_to_use():
    # the run's default behind thrusters is the delivered force: stable, no hint
    assert stability_hint("actuated", ["ga-dsta", "dsta", "dsmr"], nominal="full") is None
    hint = stability_hint("actuated", ["ga-dsta", "dsta", "dsmr"], nominal="full", tde_input="commanded")
    assert hint is not None and set(hint.unstable) == {"ga-dsta", "dsta", "dsmr"}
    assert "the commanded force in the TDE" in hint.text()
    assert any("--nominal full --tde 2 --tde-input delivered" == o for o, _ in hint.alternatives)


def test_a_design_models_actuator_lag_is_in_the_loop():
    from cosim.vessel.nominal import builtin_nominal
    full = builtin_nominal("full")
    # F2 with the full model is stable; with a 50 ms actuator lag stated in the design model the
    # commanded TDE's loop is F3's (F2 + the motor lag) and unstable by the same radius
    assert stability_hint("nonlinear", ["dsta"], design=full, tde_input="commanded") is None
    lagged = stability_hint("nonlinear", ["dsta"], design=full.with_actuator(0.05), tde_input="commanded")
    f3 = stability_hint("actuated", ["dsta"], nominal="full", tde_input="commanded")
    assert lagged is not None and lagged.radii["dsta"] == pytest.approx(f3.radii["dsta"], rel=1e-3)


def test_a_plant_with_nothing_to_analyse_yet_does_not_load_python_control(tmp_path):
    """A mapped FMU not identified yet gets no hint, and the hint then costs no python-control import
    (~1.5 s of every such run's start-up), nor scipy.linalg's for the identification it looked for
    (~0.3 s): checked in a fresh interpreter."""
    import subprocess
    import sys

    from cosim.vessel.plants import plant_fmu
    code = ("import sys\n"
            "from cosim.studies.analysis.hint import hint_before_running\n"
            f"h = hint_before_running({str(plant_fmu('nominal'))!r}, ['dsta'], nominal='full',\n"
            f"                        mapping={str(MAPPINGS / 'positions_only.toml')!r}, out={str(tmp_path)!r})\n"
            "print(h is None, 'control' in sys.modules, 'scipy.linalg' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["True", "False", "False"]


def test_an_overflowing_loop_of_the_fast_paths_matrices_is_gains_too_large(f2):
    """loop_radius takes python-control systems and the fast path's Matrices (no name) alike."""
    from cosim.studies.analysis.closed_loop import GainsTooLarge, Matrices
    m = controller_lti(make_controller("dsta").gains, DesignModel.from_vessel(None, 0.01, "full"), 2)
    huge = Matrices(np.full_like(m.A, np.inf), m.B, m.C, m.D)
    with pytest.raises(GainsTooLarge, match="^the closed loop's state matrix with this plant overflows"):
        loop_radius(f2, huge)
