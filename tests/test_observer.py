"""Vessels that publish their pose only, or earth-frame velocities (cosim.vessel.observer, mappings).

Truths: an exactly simulated linear model (the observer's own), our F2 FMU's own velocity
outputs read behind the mapping's back, and the vendor-style vessel against F2 (the same equations).
"""
from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from external_fmus import MAPPINGS

from cosim.core.errors import ConfigError
from cosim.core.slave import Port
from cosim.loop.closed_loop import ClosedLoop, make_labelled_controller, run_controllers
from cosim.vessel.mapping import MappedPlant, load_mapping, parse_mapping, resolve_mapping
from cosim.vessel.model import J, VesselParameters
from cosim.vessel.observer import PoseObserver
from cosim.vessel.plants import plant_fmu
from cosim.vessel.scenario import load_scenario

CONTROLLERS = ("ga-dsta", "dsta", "dsmr")


class TruthPlant(MappedPlant):
    """The mapped plant plus the FMU's own u v r as outputs ``*_true`` (what the mapping hides)."""

    def __init__(self, *a, **k):
        super().__init__(*a, **k)
        names = [p.name for p in self.inner.outputs]
        self._truth = [names.index(n) for n in ("u", "v", "r")]
        self._n0 = len(self.outputs)
        self.outputs = self.outputs + tuple(Port(f"{n}_true", "") for n in ("u", "v", "r"))

    def _read_outputs(self, dt):
        super()._read_outputs(dt)
        for i, j in enumerate(self._truth):
            self.y[self._n0 + i] = self._iy[j]


def true_rmse(mapping, controller, scenario) -> np.ndarray:
    """RMSE per DOF of v_d - nu, nu the FMU's own velocities (a diverging run raises DivergenceError)."""
    sc = load_scenario(scenario)
    plant = TruthPlant.from_files(plant_fmu("nonlinear"), mapping)
    with ClosedLoop(plant, make_labelled_controller(controller, sc.step, nominal="full"), sc) as loop:
        d = loop.simulate().data
    n = sc.n_steps
    e = [d[f"ref.{r}"].to_numpy()[:n] - d[f"plant.{v}_true"].to_numpy()[:n] for r, v in zip(("u_d", "v_d", "r_d"), "uvr")]
    return np.sqrt(np.mean(np.square(e), axis=1))


# -- the observer on its own model -----------------------------------------------------------------
def test_the_observer_converges_on_its_own_model_and_finds_a_constant_force():
    # the truth: the observer's model M nu_dot + D nu = tau + f_ext exactly (ZOH), and the pose
    # eta_dot = J(psi) nu integrated by RK4 with 20 sub-steps per sample (the heading turns by ~1 rad)
    p = VesselParameters()
    T, n_sub = 0.01, 20
    obs = PoseObserver(p.M, p.D_L, T)
    Ac, Bc = -np.linalg.solve(p.M, p.D_L), np.linalg.inv(p.M)
    h = T / n_sub
    Ah, Bh = scipy.linalg.expm(Ac * h), np.linalg.solve(Ac, scipy.linalg.expm(Ac * h) - np.eye(3)) @ Bc
    rng = np.random.default_rng(1)
    f_ext = np.array([3.0, -2.0, 0.5])           # a force the model does not know
    nu, eta = np.zeros(3), np.zeros(3)
    obs.reset()
    obs.update(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    errs = []
    for _ in range(3000):
        tau = 20.0 * rng.standard_normal(3) * np.array([1, 1, 0.05])
        for _ in range(n_sub):
            nu_next = Ah @ nu + Bh @ (tau + f_ext)
            mid = 0.5 * (nu + nu_next)           # nu is smooth over h: the midpoint rule is O(h^3)
            eta = eta + h * (J(eta[2] + 0.5 * h * mid[2]) @ mid)
            nu = nu_next
        nu_hat = obs.update(*eta, *tau)
        errs.append(np.abs(np.array(nu_hat) - nu))
    assert abs(eta[2]) > 0.5                     # the heading did turn
    assert np.max(errs[-500:]) < 1e-5 and np.mean(errs[-500:]) < 2e-6
    assert np.allclose(obs.bias, f_ext, rtol=0.05, atol=0.1)


@pytest.mark.parametrize("channels", [(1.0, 1.0, 0.0), (0.0, 0.0, 1.0)])
def test_the_observers_lti_is_the_observer(channels):
    # where the rotations by the heading are exactly the identity (no heading at all), or act on a
    # zero horizontal displacement (yaw alone), the observer is its linearisation
    p = VesselParameters()
    M, D = np.diag(np.diag(p.M)), np.diag(np.diag(p.D_L))      # no sway-yaw coupling
    obs = PoseObserver(M, D, 0.01)
    sys = obs.lti()
    rng = np.random.default_rng(2)
    y = 1e-2 * rng.standard_normal((60, 3)) * np.array(channels)
    tau = 10.0 * rng.standard_normal((60, 3)) * np.array(channels)
    obs.reset()
    obs.update(*y[0], 0.0, 0.0, 0.0)
    xi = np.concatenate([y[0], np.zeros(6)]) - obs.L @ y[0]     # the LTI's state after the first update
    for k in range(1, 60):
        xi = sys.A @ xi + sys.B @ np.concatenate([y[k - 1], tau[k - 1]])
        lti = sys.C @ xi + sys.D @ np.concatenate([y[k], tau[k]])
        got = obs.update(*y[k], *tau[k - 1])
        assert np.allclose(got, lti, rtol=1e-9, atol=1e-12)


# -- mappings --------------------------------------------------------------------------------------
BASE = {"inputs": {"tau_X": "a", "tau_Y": "b", "tau_N": "c"}}


@pytest.mark.parametrize("outputs, velocity, message", [
    ({"x": "x", "y": "y", "psi": "p", "x_dot": "xd", "y_dot": "yd", "r": "r", "u": "u"}, None, "use one or the other"),
    ({"x": "x", "y": "y", "x_dot": "xd", "y_dot": "yd", "r": "r"}, None, "map psi too"),
    ({"psi": "p", "x_dot": "xd", "y_dot": "yd"}, None, "map the yaw rate once"),
    ({"psi": "p", "x_dot": "xd", "y_dot": "yd", "r": "r", "psi_dot": "pd"}, None, "map the yaw rate once"),
    ({"x": "x", "y": "y", "psi": "p", "x_dot": "xd", "y_dot": "yd", "r": "r"}, {"method": "backward"}, "use one or the other"),
])
def test_earth_velocity_mappings_are_checked(vendor_fmus, outputs, velocity, message):
    from cosim.fmi.cs_slave import read_description
    names = {"x": "pos_north", "y": "pos_east", "p": "heading_deg", "xd": "vel_north", "yd": "vel_east",
             "r": "yaw_rate_deg", "pd": "yaw_rate_deg", "u": "vel_north", "a": "tunnel_N", "b": "azi_port_kN",
             "c": "azi_stbd_kN"}
    doc = {"outputs": {k: names[v] for k, v in outputs.items()},
           "inputs": {k: names[v] for k, v in BASE["inputs"].items()}}
    if velocity:
        doc["velocity"] = velocity
    res = resolve_mapping(parse_mapping(doc, "m.toml"), read_description(vendor_fmus["earth"]))
    assert any(message in p for p in res.problems), res.problems


@pytest.mark.parametrize("velocity, message", [
    ({"method": "backward", "position_noise": [1, 1, 1]}, "needs method = \"observer\""),
    ({"method": "observer", "position_noise": [1, 1]}, "three numbers"),
    ({"method": "observer", "bias_noise": [1, 1, -1]}, "must be > 0"),
    ({"method": "observer", "gain": 3}, "unknown key 'gain'"),
])
def test_observer_settings_are_checked(velocity, message):
    with pytest.raises(ConfigError, match=message):
        parse_mapping({"outputs": {"x": "x", "y": "y", "psi": "psi"}, "velocity": velocity}, "m.toml")


def test_earth_frame_velocities_rotated_into_body_reproduce_f2(vendor_fmus, short_scenario):
    # the vendor vessel at scale 1 has F2's equations (C(nu) of M is C_RB + C_A): through its mapping
    # (earth-frame velocities, degrees, two azimuths and a tunnel) it must give F2's runs
    a = run_controllers(short_scenario, plant_fmu("nonlinear"), ["dsta"], nominal="full")[0]
    b = run_controllers(short_scenario, vendor_fmus["earth"], ["dsta"], nominal="full",
                        mapping=MAPPINGS / "vendor_earth_velocity.toml")[0]
    cols = ["u", "v", "r", "x", "y", "tau_X", "tau_Y", "tau_N"]
    diff = np.abs(a.series[cols].to_numpy() - b.series[cols].to_numpy())
    assert np.max(diff[:, :5]) < 1e-8 and np.max(diff[:, 5:]) < 1e-5
    # the heading the FMU wraps to [0, 360) deg comes back continuous
    assert np.max(np.abs(a.series.psi.to_numpy() - b.series.psi.to_numpy())) < 1e-8


def test_an_observer_without_a_model_is_refused_at_start():
    plant = MappedPlant.from_files(plant_fmu("nonlinear"), MAPPINGS / "positions_only_observer.toml")
    import ctypes
    plant.bind((ctypes.c_double * 3)(), (ctypes.c_double * 6)())
    with pytest.raises(ConfigError, match="needs the controllers' design model"):
        plant.start(0.0)
    plant.terminate()


# -- the loop: positions only ----------------------------------------------------------------------
@pytest.mark.slow
def test_positions_only_with_the_observer_tracks_within_2x_of_the_velocity_outputs():
    gentle = "gentle"
    assert load_mapping(MAPPINGS / "positions_only_observer.toml").velocity == "observer"
    for c in CONTROLLERS:
        ref = run_controllers(gentle, plant_fmu("nonlinear"), [c], nominal="full")[0]
        assert not ref.diverged
        base = np.array([ref.metrics.u_rmse, ref.metrics.v_rmse, ref.metrics.r_rmse])
        # the backward difference of the same pose diverges (the estimate's lag in the deadbeat loop)
        diff = run_controllers(gentle, plant_fmu("nonlinear"), [c], nominal="full",
                               mapping=MAPPINGS / "positions_only.toml")[0]
        assert diff.diverged and diff.diverged_at < 2.0
        got = true_rmse(MAPPINGS / "positions_only_observer.toml", c, gentle)
        assert np.all(got <= 2.0 * base), (c, got / base)
