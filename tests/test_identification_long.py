"""The long experiment: identification of vessels that are large, slow and never at rest
(cosim.vessel.identification.long, lowfreq, capacity; docs/design_models.md, "The long experiment").

The truths: the supply vessel's and the Otter's published matrices (the bis formulas of Fossen,
Sagatun & Sorensen 1996 and otter.py, :mod:`cosim.vessel.library`), a vessel integrated by scipy's
DOP853 apart from any FMU (with a current, wave-frequency and slowly varying forces and a noisy
pose), the thrusters' capacity worked out by hand from their limits, and a plant whose yaw force
never arrives although the sea turns it.
"""
from __future__ import annotations

import ctypes
import json
import math

import numpy as np
import pytest
from cli_calls import cli

from cosim.core.errors import ConfigError
from cosim.core.slave import Slave
from cosim.vessel.identification import IdentificationError, IdentificationSettings, identify_plant
from cosim.vessel.identification.capacity import thrust_capacity
from cosim.vessel.identification.excitation import log_lines
from cosim.vessel.identification.fit import entrywise_error
from cosim.vessel.identification.long import complete_inverse_mass, wave_band
from cosim.vessel.identification.lowfreq import LowFrequencySignals, continuous_model, fit_low_frequency
from cosim.vessel.library import VESSELS, library_plant
from cosim.vessel.library.supply import SupplyPublished
from cosim.vessel.nominal import load_design

SEA = """
[environment]
seed = {seed}
current = {{ speed = 0.5, direction = 30 }}
wind = {{ speed = 10, direction = 60, gusts = true }}
waves = {{ Hs = 2.5, Tp = 9, direction = 45, spectrum = "jonswap", gamma = 3.3 }}

[sensors]
position = {{ std = 0.2, bias = [0.0, 0.0], drift = 0.002 }}
heading = {{ std = 0.05, bias = 0.0, drift = 0.001 }}
"""


def supply_truth() -> tuple[np.ndarray, np.ndarray]:
    p = SupplyPublished()          # M = m T^-1 Mbis T^-1, D = m sqrt(g/L) T^-1 Dbis T^-1, by the paper's formulas
    return p.M, p.D


# -- the thrusters' capacity -------------------------------------------------------------------------
def test_the_supply_vessels_capacity_is_what_its_thrusters_give_by_hand():
    cap = thrust_capacity(library_plant("supply:actuated").vessel.allocation().core)
    main = 17.6 * 160.0 ** 2              # N: k n_max^2 of each main propeller
    tunnel = 2.4 * 250.0 ** 2             # N: of each tunnel
    # surge: both mains; sway: four tunnels (their moments balanced by the mains' differential
    # thrust); yaw: the tunnels at their arms 30, 22, 26, 30 m and the mains at +-5 m, all at their limit
    want = (2 * main, 4 * tunnel, tunnel * (30 + 22 + 26 + 30) + 2 * main * 5.0)
    assert np.allclose(cap.upper, want, rtol=1e-9) and np.allclose(cap.lower, [-x for x in want], rtol=1e-9)
    assert cap.producible == (True, True, True)


def test_the_otter_cannot_push_sway_and_its_capacity_says_so():
    cap = thrust_capacity(library_plant("otter:actuated").vessel.allocation().core)
    port = next(t for t in VESSELS["otter"].thrusters if t.name == "port")
    fwd, rev = port.k_fwd * port.n_max ** 2, port.k_rev * port.n_min ** 2
    assert cap.producible == (True, False, True)
    assert cap.upper[1] == 0.0 and cap.lower[1] == 0.0
    assert math.isclose(cap.upper[0], 2 * fwd, rel_tol=1e-9) and math.isclose(cap.lower[0], -2 * rev, rel_tol=1e-9)
    # a yaw moment alone: one propeller forward, one in reverse, at the smaller (reverse) limit
    assert math.isclose(cap.upper[2], 2 * abs(port.y) * rev, rel_tol=1e-9)


def test_log_lines_are_disjoint_within_their_bands_and_on_the_grid():
    P = 2048.0
    bands = [(0.003, 0.18), (0.006, 0.18), None]
    lines = log_lines(P, bands, 10)
    d = 2 * math.pi / P
    assert lines[2].size == 0 and lines[0].size == 10 and lines[1].size == 10
    assert not set(np.round(lines[0] / d)) & set(np.round(lines[1] / d))
    for w, (lo, hi) in zip(lines[:2], bands[:2]):
        k = w / d
        assert np.allclose(k, np.round(k)) and w.min() >= lo - 2 * d and w.max() <= hi + 2 * d
        assert np.all(np.diff(np.log(w))[-3:] > 0.2)      # log-spaced: the top lines an octave-fraction apart


# -- the fit, on a vessel integrated apart from any FMU ---------------------------------------------------
def _vessel_at_sea(slow: bool, seed: int = 5):
    """The supply vessel's M, D by scipy's DOP853: M nu_dot + D (nu - nu_c(psi)) = tau + tau_env, eta_dot = R(psi) nu,
    a current of 0.5 m/s from 030, wave-frequency forces (0.6-1.2 rad/s, 0.3 MN, 5 MN m), a constant force and,
    with ``slow``, a slowly varying one (0.003-0.05 rad/s, 20-30 kN, 0.2 MN m); the pose with the noise of a DGNSS."""
    from scipy.integrate import solve_ivp
    M, D = supply_truth()
    T, P = 0.05, 1024.0
    n = int(2 * P / T)
    rng = np.random.default_rng(seed)
    lines = log_lines(P, [(0.006, 0.18), (0.012, 0.18), (0.03, 0.18)], 8)
    exc = [(w, a, rng.uniform(0, 2 * np.pi, w.size)) for w, a in zip(lines, (6e4, 8e4, 1.5e6))]
    wl, wp = rng.uniform(0.6, 1.2, 20), rng.uniform(0, 2 * np.pi, 20)
    sl, sp = rng.uniform(0.003, 0.05, 12), rng.uniform(0, 2 * np.pi, 12)
    Fw, Fs = np.array([3e5, 3e5, 5e6]) / math.sqrt(10), np.array([2e4, 3e4, 2e5]) / math.sqrt(6)
    f_c = np.array([1e4, -2e4, 3e5])
    vc = 0.5 * np.array([math.cos(math.radians(210.0)), math.sin(math.radians(210.0))])
    Minv = np.linalg.inv(M)

    def tau(t):
        return np.array([(a * np.sin(w * t + ph)).sum() for w, a, ph in exc])

    def taus(t):         # tau at each of the times t (n,): row i what tau(t[i]) gives, with the same operations
        return np.column_stack([(a * np.sin(np.multiply.outer(t, w) + ph)).sum(axis=1) for w, a, ph in exc])

    def rhs(t, x):
        c, s = math.cos(x[5]), math.sin(x[5])
        nuc = np.array([c * vc[0] + s * vc[1], -s * vc[0] + c * vc[1], 0.0])
        env = Fw * np.sin(wl * t + wp).sum() + f_c + (Fs * np.sin(sl * t + sp).sum() if slow else 0.0)
        nu_dot = Minv @ (tau(t) + env - D @ (x[:3] - nuc))
        return np.array([nu_dot[0], nu_dot[1], nu_dot[2], c * x[0] - s * x[1], s * x[0] + c * x[1], x[2]])
    sol = solve_ivp(rhs, (0.0, n * T), np.zeros(6), method="DOP853", max_step=0.5, rtol=1e-9, atol=1e-9,
                    dense_output=True)
    tk = np.arange(n + 1) * T
    eta = sol.sol(tk)[3:].T + rng.normal(0.0, 1.0, (n + 1, 3)) * np.array([0.2, 0.2, math.radians(0.05)])
    t0 = tk[:-1]
    force = (taus(t0) + 4 * taus(t0 + T / 2) + taus(t0 + T)) / 6          # the mean over each sample
    sig = LowFrequencySignals(T, 0.3, None, eta, force, None, pose=True)
    return sig, sig.window(n // 4, n, 10.0), (M, D)


@pytest.mark.slow
def test_the_low_frequency_fit_recovers_a_vessel_that_waves_current_and_noise_move():
    # the waves' forces are 2-5 times the excitation's, the pose noise 0.2 m, the current turns with the
    # heading: below the cutoff the fit is exact up to what differencing and filtering leave
    sig, rec, (M, D) = _vessel_at_sea(slow=False)
    Mh, Dh, _ = continuous_model(fit_low_frequency(sig, rec))
    assert entrywise_error(Mh, M) < 1e-3 and entrywise_error(Dh, D) < 2e-3       # measured 1.2e-4, 4.6e-4
    assert np.all(np.abs(np.diag(Mh) / np.diag(M) - 1) < 5e-3) and np.all(np.abs(np.diag(Dh) / np.diag(D) - 1) < 5e-3)


@pytest.mark.slow
def test_a_slowly_varying_force_in_the_excitations_band_costs_little():
    sig, rec, (M, D) = _vessel_at_sea(slow=True)
    Mh, Dh, _ = continuous_model(fit_low_frequency(sig, rec))
    assert entrywise_error(Mh, M) < 0.01 and entrywise_error(Dh, D) < 0.01      # measured 1.8e-3, 1.0e-3


def test_the_underactuated_completion_keeps_what_was_identified():
    o = VESSELS["otter"].hull
    M, D = np.array(o.M), np.array(o.D)
    Minv = np.linalg.inv(M)
    B = Minv.copy()
    B[:, 1] = 0.0                           # no sway force: its column was never seen
    full = complete_inverse_mass(B, (True, False, True))
    Mc = np.linalg.inv(full)
    assert np.allclose(full[:, [0, 2]], Minv[:, [0, 2]], rtol=1e-12, atol=0)       # the identified columns kept
    assert np.all(np.linalg.eigvalsh(0.5 * (Mc + Mc.T)) > 0) and math.isclose(Mc[1, 1], Mc[0, 0], rel_tol=1e-9)
    A = -Minv @ D
    Dc = -Mc @ A                             # the design pair built on the completed M has the identified A_c
    assert np.allclose(-np.linalg.solve(Mc, Dc), A, atol=1e-12)


def test_the_wave_band_of_a_quiet_record():
    T = 0.01
    t = np.arange(int(300 / T)) * T
    rng = np.random.default_rng(2)
    w = np.zeros((t.size, 3))
    for om in rng.uniform(0.55, 1.0, 40):         # a sea peaking near 0.7 rad/s, nothing below 0.55
        w += np.outer(np.sin(om * t + rng.uniform(0, 6.3)), [0.05, 0.03, 0.001])
    band = wave_band(w + 0.01 * np.outer(t / t[-1], [1, 1, 0]), T)     # and a slow drift
    assert 0.5 <= band["peak"] <= 1.0 and band["edge"] <= 0.6 and band["cutoff"] <= 0.5 * band["peak"]
    assert band["cutoff"] < 0.55 and wave_band(np.zeros((t.size, 3)), T)["peak"] is None


# -- the experiment's open-loop blocks ---------------------------------------------------------------------
def _sea_plant(name: str, tmp_path):
    from cosim.vessel.plants import open_plant
    from cosim.vessel.sea.environment import load_environment
    from cosim.vessel.sea.plants import environment_start_values
    env_file = tmp_path / "sea.toml"
    env_file.write_text(SEA.format(seed=3))
    slave = open_plant(name)
    if library_plant(name) is not None:                 # our F3 takes a current only: calm here
        slave.set_parameters(environment_start_values(slave.variable_names(), load_environment(env_file), name))
    return slave


@pytest.mark.parametrize("plant,compiled", [("supply:actuated", True), ("supply:actuated", False),
                                            ("actuated", True), ("supply", True)])
def test_an_open_loop_block_is_the_step_by_step_loop_to_the_bit(plant, compiled, tmp_path, monkeypatch):
    """PlantRig.run_open_loop (the allocation of the whole block at once, the FMU stepped in the
    compiled loop or, with it off, in a plain loop) against step, sampler and saturated called per
    sample on a second instance: every sample, the saturated count and the state left behind equal,
    with forces inside and beyond the thrusters' capacity (the allocation's quadratic program)."""
    from cosim.vessel.identification.rig import PlantRig
    if not compiled:
        monkeypatch.setenv("VESSEL_COSIM_STEPLOOP", "0")
    lib = library_plant(plant)
    rigs = []
    for _ in range(2):
        alloc = lib.vessel.allocation() if lib is not None and lib.thruster_driven else None
        rigs.append(PlantRig(_sea_plant(plant, tmp_path), 0.01, plant, allocation=alloc, pose_only=True))
    ref, fast = rigs
    try:
        cap = ref.capacity()
        scale = np.where(np.isfinite(cap.upper), cap.upper, [1e5, 1e5, 1e6])   # the supply's own scale
        rng = np.random.default_rng(4)
        blocks = [np.zeros((700, 3)), rng.uniform(-0.5, 0.5, (900, 3)) * scale,
                  rng.uniform(-1.5, 1.5, (600, 3)) * scale]          # the last beyond the capacity
        want, got = [], []
        for rig in rigs:
            rig.differencing = False
            rig.start()
        sample, n_ref = ref.sampler(), 0
        for forces in blocks:
            rows = []
            for X, Y, N in forces.tolist():
                ref.step(X, Y, N)
                rows.append(sample())
                n_ref += ref.saturated()
            want.append(np.array(rows))
        n_fast = 0
        for forces in blocks:
            rows, n = fast.run_open_loop(forces)
            got.append(rows)
            n_fast += n
        for a, b in zip(want, got):
            assert a.shape == b.shape and np.array_equal(a, b)
        assert n_fast == n_ref and (plant == "supply" or n_ref > 0)
        assert fast.k == ref.k == sum(len(b) for b in blocks)
        assert fast.saturated() == ref.saturated() and fast.sampler()() == sample()
        assert list(fast._u) == list(ref._u)
    finally:
        for rig in rigs:
            rig.close()


def test_the_allocation_of_a_block_is_its_steps_to_the_bit():
    alloc = library_plant("supply:actuated").vessel.allocation()
    rng = np.random.default_rng(7)
    cap = thrust_capacity(alloc.core)
    tau = rng.uniform(-1.3, 1.3, (400, 3)) * cap.upper
    tau[::7] = 0.0
    u, y = (ctypes.c_double * 3)(), (ctypes.c_double * len(alloc.outputs))()
    alloc.bind(u, y)
    alloc.start(0.0)
    want = []
    for X, Y, N in tau.tolist():
        u[0], u[1], u[2] = X, Y, N
        alloc.step(0.0, 0.01)
        want.append(list(y))
    got = alloc.step_rows(tau)
    assert np.array_equal(np.array(want), got)
    assert 0 < got[:, alloc.output_index("saturated")].sum() < len(tau)     # both paths taken


# -- through the plant: the library vessels ---------------------------------------------------------------
@pytest.mark.slow
def test_supply_actuated_in_calm_water_gets_the_long_experiment_and_its_own_matrices():
    ident = identify_plant("supply:actuated")
    e = ident.points[0].experiment
    M, D = supply_truth()
    assert e.design == "long" and "capacity" in e.notes[0]       # the short one would need more thrust than there is
    assert entrywise_error(e.M, M) < 1e-4 and entrywise_error(e.D, D) < 1e-4     # measured 7e-6, 1.1e-5
    assert np.all(ident.points[0].quality["explained"] > 0.999)


def test_the_otter_through_its_two_propellers_identifies_surge_and_yaw_and_says_sway_it_cannot():
    ident = identify_plant("otter:actuated")
    p = ident.points[0]
    e, q = p.experiment, p.quality
    o = VESSELS["otter"].hull
    Minv, D = np.linalg.inv(np.array(o.M)), np.array(o.D)
    assert e.design == "long" and q["producible"] == [True, False, True]
    # what the propellers let it see: the response of surge and yaw to surge force and yaw moment, and
    # their damping (the sway they cause is mostly the Coriolis force m u r of the excited surge and
    # yaw, which a linear model at rest has not: its row is not asserted)
    B = e.long.fit.B
    sub, ref = B[np.ix_([0, 2], [0, 2])], Minv[np.ix_([0, 2], [0, 2])]
    assert np.max(np.abs(sub - ref)) < 0.03 * np.max(np.abs(ref))
    assert abs(B[0, 0] / Minv[0, 0] - 1) < 0.02 and abs(B[2, 2] / Minv[2, 2] - 1) < 0.05
    A = -Minv @ D
    assert abs(e.long.fit.A[0, 0] / A[0, 0] - 1) < 0.02 and abs(e.long.fit.A[2, 2] / A[2, 2] - 1) < 0.1
    assert any("sway: the thrusters cannot push it" in n for n in e.notes)
    assert np.all(np.linalg.eigvalsh(0.5 * (e.M + e.M.T)) > 0)
    assert q["explained"][0] > 0.99 and q["explained"][2] > 0.99


def test_the_otter_with_its_generalised_force_keeps_the_short_experiment():
    ident = identify_plant("otter")
    o = VESSELS["otter"].hull
    e = ident.points[0].experiment
    assert e.design == "short"
    assert entrywise_error(e.M, np.array(o.M)) < 1e-4 and entrywise_error(e.D, np.array(o.D)) < 0.02


class _NoYaw(Slave):
    """The bare supply vessel whose yaw moment never arrives (a broken mapping): the sea still turns it."""

    def __init__(self, inner):
        self.inner, self.name = inner, "no_yaw"
        self.inputs, self.outputs = inner.inputs, inner.outputs
        self._n = [p.name for p in inner.inputs].index("tau_N")

    def bind(self, u, y):
        super().bind(u, y)
        self._iu = (ctypes.c_double * len(self.inputs))()
        self.inner.bind(self._iu, y)

    def start(self, t):
        self.inner.start(t)

    def step(self, t, dt):
        ctypes.memmove(self._iu, self.u, ctypes.sizeof(self._iu))      # every input as given, but tau_N
        self._iu[self._n] = 0.0
        self.inner.step(t, dt)

    def reset(self):
        self.inner.reset()

    def terminate(self):
        self.inner.terminate()

    def variable_names(self):
        return self.inner.variable_names()

    def set_parameters(self, values):
        self.inner.set_parameters(values)


@pytest.mark.slow
def test_a_wave_cannot_pass_for_a_response(tmp_path):
    # the sea turns the vessel at wave frequency and slowly; the probe must not take that for the
    # response to a yaw moment that never arrives
    from cosim.vessel.identification.experiment import run_point
    from cosim.vessel.identification.rig import PlantRig
    from cosim.vessel.plants import open_plant
    from cosim.vessel.sea.environment import load_environment
    from cosim.vessel.sea.plants import environment_start_values
    env_file = tmp_path / "sea.toml"
    env_file.write_text(SEA.format(seed=1))
    inner = open_plant("supply")
    inner.set_parameters(environment_start_values(inner.variable_names(), load_environment(env_file), "supply"))
    rig = PlantRig(_NoYaw(inner), 0.01, "no_yaw", pose_only=True)
    try:
        rig.start()
        with pytest.raises(IdentificationError) as e:
            run_point(rig, np.zeros(3), IdentificationSettings(), "identify no_yaw at nu0 = (0, 0, 0)")
    finally:
        rig.close()
    msg = str(e.value)
    assert "yaw does not respond beyond the plant's own motion" in msg and "the quiet record's" in msg
    assert "\n" not in msg


@pytest.mark.slow
def test_supply_actuated_in_the_full_sea_from_its_pose_alone(tmp_path, capsys):
    """The whole command, as a user runs it: current 0.5 m/s, wind 10 m/s with gusts, Hs 2.5 m Tp 9 s,
    the pose measured with 0.2 m and 0.05 deg of noise and drift; M within 10 %, D within 25 %."""
    env_file = tmp_path / "sea.toml"
    env_file.write_text(SEA.format(seed=1))
    out = tmp_path / "ident"
    code, stdout, err = cli(capsys, "identify", "--plant", "supply:actuated", "--environment", env_file,
                            "--pose-only", "--no-figures", "--out", out)
    assert code == 0, err
    d = load_design(out / "design.toml")
    M, D = supply_truth()
    assert entrywise_error(d.M, M) < 0.10 and entrywise_error(d.D, D) < 0.25       # measured 1.0 %, 1.1 %
    # the inertias and the sway and yaw damping on their own scale too (the surge damping, the least
    # excited against the sea's slow forces, is the loosest: 2-28 % over seeds 1-5)
    assert np.all(np.abs(np.diag(d.M) / np.diag(M) - 1) < 0.10)
    assert np.all(np.abs(np.diag(d.D)[1:] / np.diag(D)[1:] - 1) < 0.25)
    info = json.loads((out / "identification.json").read_text())
    p = info["points"][0]
    assert info["pose_only"] and p["experiment"] == "long" and p["design"]["pose"] and p["design"]["delivered"]
    assert p["quiet"]["wave_peak"] and 0.5 < p["quiet"]["wave_peak"] < 0.9          # Tp 9 s: 0.70 rad/s
    assert p["design"]["top"] < p["quiet"]["wave_edge"]                          # the excitation below the waves
    assert min(p["quality"]["explained"][1:]) > 0.9 and p["quality"]["explained"][0] > 0.5
    report = (out / "report.md").read_text()
    assert "low-frequency motion explained (held out)" in report and "wave-frequency motion RMS (not explained)" in report
    assert "long experiment" in stdout and "-> " in stdout


def test_the_long_experiment_is_for_a_vessel_at_rest(tmp_path, capsys):
    env_file = tmp_path / "sea.toml"
    env_file.write_text(SEA.format(seed=1))
    code, _, err = cli(capsys, "identify", "--plant", "supply:actuated", "--environment", env_file, "--at", "1,0,0",
                       "--no-figures", "--out", tmp_path / "o")
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "the long experiment identifies a vessel at rest only" in err
    assert not (tmp_path / "o" / "design.toml").exists()


def test_environment_option_takes_a_scenarios_sea(tmp_path):
    """--environment SCENARIO.toml takes the scenario's sea (its base's too), so that identify runs
    in the sea a ladder scenario runs in; a misspelt table of an environment file is still refused."""
    from cosim.vessel.scenario import load_scenario, load_sea
    from cosim.vessel.sea.environment import CALM
    path = load_scenario("supply_dp_sea").source
    sea = load_sea(path)
    assert sea == load_scenario("supply_dp_sea").environment and sea != CALM
    assert sea.waves.Hs == 2.5
    bad = tmp_path / "env.toml"
    bad.write_text("[enviroment]\nseed = 1\n")
    with pytest.raises(ConfigError, match=r"env\.toml: enviroment: unknown table"):
        load_sea(bad)


def test_a_long_fit_that_explains_nothing_is_poor_and_gives_no_design():
    """A share explained that is NaN (an overflowing model) or below zero is poor, and
    explains_nothing names the DOF; a DOF the thrusters cannot push is not judged."""
    from cosim.studies.designs.identify import explains_nothing, poor
    q = {"explained": [0.97, float("nan"), -0.4], "producible": [True, True, False]}
    assert explains_nothing(q) == ["sway"]
    assert [v.split(":")[0] for v in poor(q)] == ["sway"]
    q["explained"][0] = -2.0
    assert explains_nothing(q) == ["surge", "sway"]
    assert explains_nothing({"one_step_rel": [0.0] * 3, "free_run_rel": [0.0] * 3}) == []


def test_a_fit_whose_exponential_overflows_explains_nothing_without_an_error():
    """exp(A T_d) of a wildly unstable fit (a vendor's noise gave one) leaves the float range: the
    free run and the one-step prediction are then inf, the share explained -inf, the model
    unstable; the LinAlgError numpy's eig raised on the overflowed matrix no longer escapes."""
    import dataclasses

    from cosim.vessel.identification.lowfreq import LowFrequencySignals, explained, fit_low_frequency
    rng = np.random.default_rng(3)
    n, T = 4000, 0.1
    applied = np.cumsum(rng.normal(size=(n, 3)), axis=0)
    nu = np.vstack([np.zeros(3), 0.01 * applied])
    sig = LowFrequencySignals(T, 0.05, nu, None, applied, None, pose=False)
    rec = sig.window(0, n)
    fit = fit_low_frequency(sig, rec)
    sane = explained(fit, sig, rec)
    assert np.all(np.isfinite(sane["free_run"])) and np.all(np.isfinite(sane["one_step"]))
    for A in (np.diag([5e3, -1.0, -1.0]), np.diag([np.nan, -1.0, -1.0])):
        q = explained(dataclasses.replace(fit, A=A), sig, rec)
        assert np.all(np.isinf(q["free_run"])) and np.all(np.isinf(q["one_step"]))
        assert np.all(q["explained"] == -np.inf) and q["stable"] is False
