"""The supply vessel's own gains in the full sea (docs/results/vessel_library.md's targets), on the
first 360 s of the DP reference: ``supply:actuated`` behind the wave observer on the measured pose
(``supply_dp_sea``: current 0.5 m/s, wind 10 m/s, Hs 2.5 m, Tp 9 s, pose noise 0.2 m), against the
same plant, reference and controller in calm water (``supply_dp_calm``).

Targets: peak command / capacity <= 1.05, at a thruster limit <= 5 % of the run, low-frequency
RMSE in the sea within 3 x the calm water's (the wave-frequency motion, which the observer hides
from the controllers, is the same whatever they do: its own test below). Table 3's gains as
printed are what the gains files replace: their TDE passes the estimate's noise to the thrusters.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from cosim import run_closed_loop
from cosim.studies.vessels.low_frequency import lf_cutoff, low_frequency_rmse, low_pass
from cosim.vessel.observer.settings import ObserverSettings, WaveSettings
from cosim.vessel.scenario import load_scenario

pytestmark = pytest.mark.slow

DURATION = 360.0
"""s of the 600 s DP reference: the surge ramp and hold, the first sway bump (120-360 s) whole, a
period of the yaw-rate sine. Not 150 s: sway's reference is 0 before 120 s, so that its calm-water
error is nearly 0 (LF RMSE 0.0026 m/s at 150 s) and the sea's drift alone gives a ratio of 26 x; the
ratio target means something only where every DOF's reference moves."""
PLANT = "supply:actuated"
OWN = ("supply:ga-dsta", "supply:dsta", "supply:dsmr")
CUTOFF = lf_cutoff(9.0)
_REF = dataclasses.replace(load_scenario("supply_dp"), duration=DURATION)
REF_RMS = np.array([np.sqrt(np.mean(_REF.reference_samples()[k][:_REF.n_steps] ** 2)) for k in ("u_d", "v_d", "r_d")])


def _run(rung: str, controller: str):
    sc = dataclasses.replace(load_scenario(f"supply_dp_{rung}"), duration=DURATION)
    return run_closed_loop(sc, PLANT, controller, observer=ObserverSettings("waves", WaveSettings(Tp=9.0)))


@pytest.fixture(scope="module")
def runs():
    from controllers.vessel_presets import vessel_presets
    own = [c for c in OWN if c in vessel_presets()]
    return {(rung, c): _run(rung, c) for c in own for rung in ("calm", "sea")}


def _lf(r) -> np.ndarray:
    sc_steps = int(round(DURATION / 0.01))
    return np.asarray(low_frequency_rmse(r.series, sc_steps, 0.01, CUTOFF))


def test_own_gains_meet_the_targets_in_the_full_sea(runs):
    assert {c for _, c in runs} >= {"supply:dsta", "supply:dsmr"}
    for (rung, c), r in runs.items():
        assert not r.diverged and not r.failed, (rung, c, r.message)
        m = r.metrics
        assert m.peak_thrust_demand <= 1.05, (rung, c, m.peak_thrust_demand)
        assert m.saturation_time <= 0.05 * DURATION, (rung, c, m.saturation_time)
        assert r.tde_input == "delivered"
    for c in {c for _, c in runs}:
        sea, calm = _lf(runs[("sea", c)]), _lf(runs[("calm", c)])
        assert np.all(sea <= 3.0 * calm), (c, sea, calm)
        # and they track, if slowly: a loop that did not act would leave an error of about the
        # reference's RMS; the 20 s loop lags the ramps (measured: 0.21, 0.58, 0.44 of it in u, v, r)
        assert np.all(sea < 0.75 * REF_RMS), (c, sea / REF_RMS)


def test_the_wave_motion_is_left_to_the_sea(runs):
    """The wave-frequency part of the true velocity (above the low-frequency cut-off) is the same
    for every controller within 10 %: the controllers act on the observer's low-frequency estimate
    and do not fight the waves. It is what makes the RMSE of the true velocity in the sea
    (docs/results/vessel_library.md) many times the calm water's."""
    wf = {}
    for (rung, c), r in runs.items():
        if rung == "sea":
            v = r.series[["u", "v", "r"]].to_numpy()[1000:]
            wf[c] = np.std(v - low_pass(v, 0.01, CUTOFF), axis=0)
    ref = next(iter(wf.values()))
    for c, w in wf.items():
        np.testing.assert_allclose(w, ref, rtol=0.1, err_msg=c)
    # larger than any controller's low-frequency error in the sea
    assert np.all(ref > np.max([_lf(runs[("sea", c)]) for c in wf], axis=0)), ref


def test_table3_gains_as_printed_saturate_behind_the_wave_observer():
    """Table 3's DSTA (its TDE unfiltered, K_1 = 0.5 per sample): the command follows the
    estimate's noise with the gain M_hat / T and every thruster is at its limit most of the run."""
    r = _run("sea", "dsta")
    assert r.metrics.saturation_time > 0.5 * DURATION
    assert r.metrics.peak_thrust_demand > 10.0
