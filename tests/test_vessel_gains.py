"""Gains for the library vessels: the time scaling of Table 3 (against the law's continuous-time
form), the thrusters' capacity along each axis (against the thruster table by hand), the
low-frequency filter, the shipped gains files and their names."""
from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from controllers import PRESETS, DSMRGains, DSTAGains, load_gains, make_controller
from controllers.scaling import matched_filter, reaching_rate, time_scaled
from controllers.vessel_presets import presets_of, vessel_presets
from cosim.core.errors import ConfigError
from cosim.studies.vessels.dp_tuning import axis_capacity
from cosim.studies.vessels.low_frequency import lf_cutoff, low_frequency_rmse, low_pass
from cosim.vessel.library import library_plant

T = 0.01


def _dsta_run(g: DSTAGains, s0: float, n: int) -> np.ndarray:
    """Eq. 11 for one DOF (the u entries), from s(0) = s0: s(k+1) = K_1 s - T O_1 |s|^.5 sgn s + T zeta."""
    k1, k2, o1, o2 = g.K_1[0], g.K_2[0], g.Omega_1[0], g.Omega_2[0]
    s, z, out = s0, 0.0, np.empty(n)
    for k in range(n):
        out[k] = s
        sg = math.copysign(1.0, s) if s else 0.0
        s, z = k1 * s - T * o1 * math.sqrt(abs(s)) * sg + T * z, k2 * z - T * o2 * sg
    return out


def test_time_scaling_runs_the_law_slower_by_kappa():
    """The time-scaled law's s at kappa t is the original's at t (the continuous-time form of the
    module doc): checked on gains whose per-sample terms are small (the law near its continuous form)."""
    g = DSTAGains(K_p=(0.4,) * 3, K_1=(math.exp(-2.0 * T),) * 3, K_2=(math.exp(-1.0 * T),) * 3,
                  Omega_1=(0.3,) * 3, Omega_2=(0.5,) * 3)
    kappa = 20.0
    slow = time_scaled(g, 2.0 / kappa, T)
    assert reaching_rate(slow, T) == pytest.approx((2.0 / kappa,) * 3, rel=1e-12)
    a = _dsta_run(g, 0.2, 400)                       # 4 s
    b = _dsta_run(slow, 0.2, int(400 * kappa))       # 80 s
    # the two discretisations of one continuous law differ by O(T lambda) = 2 % of s, most where
    # the sgn terms switch
    np.testing.assert_allclose(b[::int(kappa)], a, atol=0.02 * 0.2)
    assert np.max(np.abs(a)) > 0.19 and np.min(a) < -0.01      # the law crossed zero: the sgn terms acted


def test_time_scaling_of_the_linear_parts_is_exact():
    for name in ("ga-dsta", "dsta"):
        g = PRESETS[name]
        s = time_scaled(g, 0.05, T)
        kappa = np.array(reaching_rate(g, T)) / 0.05
        np.testing.assert_allclose(np.array(s.K_1) ** kappa, g.K_1, rtol=1e-9)
        np.testing.assert_allclose(np.array(s.K_2) ** kappa, g.K_2, rtol=1e-9)
        np.testing.assert_allclose(np.array(s.Omega_2) * kappa ** 2, g.Omega_2, rtol=1e-12)
        assert s.K_p == g.K_p
    d = time_scaled(PRESETS["dsmr"], 0.05, T)
    kappa = reaching_rate(PRESETS["dsmr"], T)[0] / 0.05
    assert (1 - d.q[0] * T) ** kappa == pytest.approx(1 - PRESETS["dsmr"].q[0] * T, rel=1e-9)
    assert d.epsilon[0] * kappa == pytest.approx(PRESETS["dsmr"].epsilon[0], rel=1e-12)
    assert matched_filter(d, T) == pytest.approx((20.0,) * 3, rel=1e-9)
    with pytest.raises(ConfigError, match="must lie in"):
        reaching_rate(DSMRGains(K_p=(1,) * 3, q=(200.0,) * 3, epsilon=(0,) * 3), T)


def test_axis_capacity_is_the_thruster_table_by_hand():
    # docs/vessels.md: four tunnels of 150 kN at x = 30, 22, -26, -30 m; two mains of 17.6 x 160^2 N at y = -+5 m
    cap = axis_capacity(library_plant("supply:actuated").vessel.allocation())
    mains = 17.6 * 160.0 ** 2
    assert cap == pytest.approx((2 * mains, 4 * 150e3, 150e3 * (30 + 22 + 26 + 30) + 2 * 5 * mains), rel=1e-9)
    # the Otter: no sway force; surge limited by the reverse thrust (the smaller sign)
    otter = library_plant("otter:actuated").vessel
    cap = axis_capacity(otter.allocation())
    rev = min(t.k_rev * t.n_min ** 2 for t in otter.thrusters)
    assert cap[1] == 0.0 and cap[0] == pytest.approx(2 * rev, rel=1e-6)


def test_low_frequency_part_keeps_the_slow_and_drops_the_wave_band():
    t = np.arange(0, 600, T)
    cut = lf_cutoff(9.0)
    slow, wave = 0.1 * np.sin(0.03 * t), 0.2 * np.sin(0.7 * t)
    lf = low_pass(slow + wave, T, cut)
    inner = slice(10000, -10000)                                 # away from the ends
    np.testing.assert_allclose(lf[inner], slow[inner], atol=0.002)  # zero phase: no lag
    series = pd.DataFrame({"e_u": slow + wave, "e_v": wave, "e_r": slow})
    u, v, r = low_frequency_rmse(series, len(t), T, cut)
    want = float(np.sqrt(np.mean(slow ** 2)))
    assert u == pytest.approx(want, rel=0.01) and v < 0.005 and r == pytest.approx(want, rel=0.01)


def test_the_supply_vessels_gains_files_are_named_and_not_the_papers():
    names = vessel_presets()
    assert {"supply:dsta", "supply:dsmr"} <= set(names)
    assert presets_of("supply")[:2] in (["supply:ga-dsta", "supply:dsta"], ["supply:dsta", "supply:dsmr"])
    for name, path in names.items():
        text = path.read_text()
        assert "not the paper's gains" in text, name         # never presented as Table 3
        law, gains, options = load_gains(path)
        assert gains != PRESETS.get(name.partition(":")[2], None)
        assert options["tde_filter"] and options["nominal"] == "full"
        ctrl = make_controller(name)
        # the vessel's own design model, not the paper's hull
        assert ctrl.model.M_hat[0][0] == pytest.approx(library_plant("supply").vessel.nominal_model("full")[0][0, 0])
    with pytest.raises(ConfigError, match="unknown controller 'supply:pid'; the library vessels' gains are"):
        make_controller("supply:pid")


def test_dp_job_runs_the_dp_system_and_its_cost():
    """A DPJob run (10 s of the full sea): the observer's estimate feeds the controller, the cost of
    cosim/studies/vessels/dp_tuning.py replaces eq. 42 and equals its formula on the run, the TDE filter is
    matched to the gains, the low-frequency RMSE is in the labels."""
    import dataclasses

    from cosim.loop.jobs import LoopSpec, LoopTask
    from cosim.studies.vessels.dp_tuning import DPJob, dp_cost
    from cosim.vessel.observer.settings import ObserverSettings, WaveSettings
    from cosim.vessel.scenario import load_scenario

    sc = dataclasses.replace(load_scenario("supply_dp_sea"), duration=10.0)
    spec = LoopSpec.create("supply_dp_sea", "supply:actuated", reference="causal").resolved()
    cost = dp_cost(sc, "supply:actuated", 9.0)
    job = DPJob(spec, observer=ObserverSettings("waves", WaveSettings(Tp=9.0)), tde_filter="matched", cost=cost,
                lf_cutoff=lf_cutoff(9.0))
    g = time_scaled(PRESETS["dsta"], 0.05, T)
    ctx = job.setup()                                # what a worker does, here in this process
    try:
        ctx.loop.scenario = sc                       # 10 s instead of 600 s
        r = job.run(ctx, LoopTask(g))
    finally:
        job.close(ctx)
    assert r.labels["tde_filter"] == "20 20 20" and "lf_u_rmse" in r.labels
    m = r.metrics
    want = cost(r.series, sc.n_steps, sc.step, m.peak_thrust_demand, m.saturation_time)
    assert m.cost_J == want
    tau = r.series[["tau_X", "tau_Y", "tau_N"]].to_numpy()[:sc.n_steps]
    lf = np.asarray(low_frequency_rmse(r.series, sc.n_steps, sc.step, cost.cutoff))
    by_hand = (np.sum((lf / np.asarray(cost.error_scale)) ** 2) + np.sum(np.mean((tau / np.asarray(cost.force_scale)) ** 2, 0))
               + np.sum(np.mean((np.diff(tau, axis=0) / np.asarray(cost.rate_scale)) ** 2, 0)))
    assert want == pytest.approx(by_hand + 1000.0 * max(0.0, m.peak_thrust_demand - 1.0), rel=1e-12)
    # the controller read the observer's estimate, not the FMU's velocities
    assert "u_hat" in r.series and not np.allclose(r.series.u_hat, r.series.u)
