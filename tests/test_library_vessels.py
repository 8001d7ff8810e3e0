"""The vessel library's FMUs (fmus/src/library_vessel.c) against the vessels' published equations.

The truth is :mod:`cosim.vessel.library.reference`: the Otter's 6-DOF matrices built from
otter.py's constants and reduced to the horizontal plane, the supply vessel's bis-scaled linear
model, the thrusters' k n|n| with limited commands and first-order shaft speeds; written apart from
the C model and integrated with scipy's DOP853 (rtol 1e-11) with the inputs held as a master holds
them, restarting at every zero crossing of a shaft speed (the kink of k n|n|).

Acceptance (docs/vessels.md): over a 600 s excitation in every DOF the FMU's u, v, r are within a
relative error (max |error| / max |value|) of 1e-6 of the reference, for the bare plants (the Otter
through the forces its propellers can make, tau_Y = 0, and also with a sway force), the thruster-
driven plants with dynamics (rpm commands through zero) and without (``:limited``).
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from external_fmus import unzipped
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave
from fmpy.validation import validate_fmu

from cosim.vessel.fmu_build import build_fmus
from cosim.vessel.library import LIBRARY_FMUS, PLANT_NAMES, VESSELS, library_plant
from cosim.vessel.library.reference import ReferenceODE, integrate_held
from cosim.vessel.sea.parameters import SEA_PARAMETERS

T = 0.01          # communication step, s
PIECE = 1.0       # the excitation is held over pieces of 1 s (100 communication steps)
DURATION = 600.0  # s
TOL = 1e-6        # relative error in u, v, r


@pytest.fixture(scope="module")
def fmus() -> dict[tuple[str, int], str]:
    paths = build_fmus(list(LIBRARY_FMUS), versions=(2, 3))
    keys = [(n, v) for n in LIBRARY_FMUS for v in (2, 3)]
    return {k: str(p) for k, p in zip(keys, paths)}


class Driven:
    """A CS FMU stepped directly with fmpy (FMI 2.0 or 3.0): inputs set per piece, outputs read per piece."""

    def __init__(self, path: str, start: dict | None = None):
        md = read_model_description(path)
        self.v3 = md.fmiVersion.startswith("3")
        self.vars = {v.name: v for v in md.modelVariables}
        self.vr = {n: v.valueReference for n, v in self.vars.items()}
        cls = FMU3Slave if self.v3 else FMU2Slave
        self.fmu = cls(guid=md.guid, unzipDirectory=unzipped(path), modelIdentifier=md.coSimulation.modelIdentifier,
                       instanceName="plant")
        self.messages: list[str] = []
        if self.v3:
            self.fmu.instantiate(logMessage=lambda env, status, cat, msg: self.messages.append(msg.decode()))
            self.fmu.enterInitializationMode(startTime=0.0)
        else:
            self.fmu.instantiate()
            self.fmu.setupExperiment(startTime=0.0)
            self.fmu.enterInitializationMode()
        for k, val in (start or {}).items():
            self.set(k, val)

    def set(self, name: str, value) -> None:
        integer = self.vars[name].type in ("Integer", "Int32")
        if self.v3:
            (self.fmu.setInt32 if integer else self.fmu.setFloat64)([self.vr[name]], [value])
        else:
            (self.fmu.setInteger if integer else self.fmu.setReal)([self.vr[name]], [value])

    def get(self, names) -> list[float]:
        vr = [self.vr[n] for n in names]
        return list(self.fmu.getFloat64(vr) if self.v3 else self.fmu.getReal(vr))

    def run(self, inputs: list[str], commands: np.ndarray, outputs: list[str], steps_per_piece: int) -> np.ndarray:
        """Outputs at the start and at the end of every piece."""
        self.fmu.exitInitializationMode()
        rows = [self.get(outputs)]
        t = 0.0
        for k in range(len(commands)):
            for name, value in zip(inputs, commands[k]):
                self.set(name, float(value))
            for _ in range(steps_per_piece):
                self.fmu.doStep(t, T)
                t += T
            rows.append(self.get(outputs))
        return np.array(rows)

    def close(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()


def excitation(vessel, thruster_driven: bool, sway: bool = True, n: int = int(DURATION / PIECE)) -> tuple[list[str], np.ndarray]:
    """Held inputs over the pieces: sines of different periods plus square waves in every channel,
    sized by the vessel's thrusters (rpm commands through zero and beyond their limits)."""
    t = np.arange(n) * PIECE
    if thruster_driven:
        names = [f"n_{th.name}" for th in vessel.thrusters]
        cols = [th.n_max * (1.1 * np.sin(2 * np.pi * t / (47 + 19 * i) + i)
                            + 0.3 * np.sign(np.sin(2 * np.pi * t / (130 + 7 * i)))) for i, th in enumerate(vessel.thrusters)]
        return names, np.column_stack(cols)
    names = ["tau_X", "tau_Y", "tau_N"]
    reach = np.abs(vessel.B) @ np.array([th.T_max for th in vessel.thrusters])   # what the thrusters could make
    if reach[1] == 0.0:
        reach[1] = 0.5 * reach[0]          # the Otter: a sway force it cannot make, for the bare plant
    cols = [reach[j] * (0.35 * np.sin(2 * np.pi * t / (90 + 31 * j) + j) + 0.25 * np.sign(np.sin(2 * np.pi * t / (150 + 20 * j))))
            for j in range(3)]
    if not sway:
        cols[1] = np.zeros(n)
    return names, np.column_stack(cols)


def relative_errors(fmu_uvr: np.ndarray, ref_uvr: np.ndarray) -> dict[str, float]:
    return {s: float(np.max(np.abs(fmu_uvr[:, j] - ref_uvr[:, j])) / np.max(np.abs(ref_uvr[:, j])))
            for j, s in enumerate("uvr")}


CASES = [  # plant, sway force in the bare plant's excitation
    ("otter", False), ("otter", True), ("otter:limited", None), ("otter:actuated", None),
    ("supply", True), ("supply:limited", None), ("supply:actuated", None),
]


@pytest.mark.slow
@pytest.mark.parametrize("plant,sway", CASES, ids=[f"{p}{'' if s is None else ('+sway' if s else '')}" for p, s in CASES])
def test_fmu_follows_the_published_equations_over_600_s(fmus, plant, sway):
    lib = library_plant(plant)
    vessel = lib.vessel
    names, commands = excitation(vessel, lib.thruster_driven, sway=bool(sway))
    fmu = Driven(fmus[(lib.fmu, 2)], start=lib.parameters())
    try:
        y = fmu.run(names, commands, ["u", "v", "r"], int(round(PIECE / T)))
    finally:
        fmu.close()
    ode = ReferenceODE(vessel, thrusters=lib.thruster_driven, instantaneous=lib.rung == "limited")
    ref = integrate_held(ode, np.zeros(ode.n_states), np.arange(len(commands) + 1) * PIECE, commands)
    err = relative_errors(y, ref[:, 0:3])
    assert max(err.values()) <= TOL, err
    # the excitation moved the vessel in every DOF (a relative error of a signal that stays 0 says nothing)
    assert np.all(np.max(np.abs(ref[:, 0:3]), axis=0) > [0.3, 0.05, 0.01]), np.max(np.abs(ref[:, 0:3]), axis=0)
    if plant == "otter" and not sway:
        # the propellers make no sway force, yet the Otter slides sideways in turns (C_RB, C_A, M_23)
        assert np.max(np.abs(ref[:, 1])) > 0.05


def agree(want: np.ndarray, got: np.ndarray, rtol: float = 1e-13) -> None:
    """Each component within rtol of its largest magnitude over the samples (rows)."""
    scale = np.max(np.abs(want), axis=0)
    assert np.all(scale > 0.0), scale
    err = np.max(np.abs(got - want), axis=0) / scale
    assert np.all(err <= rtol), err


@pytest.mark.parametrize("name", ["otter", "supply"])
def test_the_plain_hull_equations_are_the_published_matrix_form(name):
    """nu_dot_plain (what the reference integrates) against nu_dot (the published matrices; for the
    Otter its 6-DOF C_RB, C_A, D and cross-flow at w = p = q = 0) at random states, currents, forces."""
    hull = VESSELS[name].published()
    vessel = VESSELS[name]
    rng = np.random.default_rng(11)
    speed = np.array([vessel.max_speed, 0.4 * vessel.max_speed, 4.0 * vessel.max_speed / vessel.length])
    reach = np.abs(vessel.B) @ np.array([th.T_max for th in vessel.thrusters])
    reach[1] = max(reach[1], 0.5 * reach[0])
    want, got = [], []
    for _ in range(2000):
        nu = rng.uniform(-1.0, 1.0, 3) * speed
        force = rng.uniform(-1.0, 1.0, 3) * reach
        nu_c = np.array([*rng.uniform(-1.0, 1.0, 2) * 0.3 * vessel.max_speed, 0.0])
        want.append(hull.nu_dot(nu, force, nu_c))
        got.append(hull.nu_dot_plain(*nu.tolist(), *force.tolist(), float(nu_c[0]), float(nu_c[1])))
    agree(np.array(want), np.array(got))


@pytest.mark.parametrize("plant,current", [("otter", (0.3, 1.0)), ("otter:limited", (0.0, 0.0)),
                                           ("otter:actuated", (0.5, -2.0)), ("supply", (0.4, 2.5)),
                                           ("supply:limited", (0.0, 0.0)), ("supply:actuated", (0.6, 0.3))])
def test_the_held_reference_is_the_reference_rhs(plant, current):
    """ReferenceODE.held_rhs (plain floats, what integrate_held integrates) against ReferenceODE.rhs
    (arrays, the hull's nu_dot) at random states, shaft speeds of both signs, commands beyond the
    limits, tau_ext, a_ext and currents."""
    lib = library_plant(plant)
    vessel = lib.vessel
    ode = ReferenceODE(vessel, thrusters=lib.thruster_driven, instantaneous=lib.rung == "limited", current=current)
    rng = np.random.default_rng(12)
    n_max = np.array([th.n_max for th in vessel.thrusters])
    speed = np.array([vessel.max_speed, 0.4 * vessel.max_speed, 4.0 * vessel.max_speed / vessel.length])
    reach = np.abs(vessel.B) @ np.array([th.T_max for th in vessel.thrusters]) + 1.0
    want, got = [], []
    for _ in range(500):
        x = np.concatenate([rng.uniform(-1.0, 1.0, 3) * speed, rng.uniform(-100.0, 100.0, 2), rng.uniform(-4.0, 4.0, 1),
                            rng.uniform(-1.0, 1.0, ode.n_states - 6) * n_max[:ode.n_states - 6]])
        command = rng.uniform(-1.3, 1.3, len(n_max)) * n_max if lib.thruster_driven else rng.uniform(-1.0, 1.0, 3) * reach
        tau_ext = rng.uniform(-0.1, 0.1, 3) * reach
        a_ext = rng.uniform(-0.02, 0.02, 3)
        for te, ae in ((None, None), (tau_ext, a_ext)):
            want.append(ode.rhs(0.0, x, command, te, ae))
            got.append(ode.held_rhs(command, te, ae)(0.0, x))
    agree(np.array(want), np.array(got))


def test_disturbances_and_current_reach_the_hull_as_published(fmus):
    """tau_ext, a_ext (applied as M a_ext) and a current (sea parameters) on the bare Otter over 120 s."""
    vessel = VESSELS["otter"]
    names, commands = excitation(vessel, False, n=120)
    t = np.arange(120) * PIECE
    tau_ext = np.column_stack([10 * np.sin(t / 7), 5 * np.cos(t / 11), 2 * np.sin(t / 5)])
    a_ext = np.column_stack([0.02 * np.cos(t / 9), 0.01 * np.sin(t / 4), 0.005 * np.cos(t / 6)])
    current = (0.3, 1.0)              # m/s, coming from 1 rad (clockwise from north)
    fmu = Driven(fmus[("otter", 3)], start={"current_speed": current[0], "current_dir": current[1]})
    try:
        y = fmu.run(names + ["tau_ext_X", "tau_ext_Y", "tau_ext_N", "a_ext_u", "a_ext_v", "a_ext_r"],
                    np.hstack([commands, tau_ext, a_ext]), ["u", "v", "r", "x", "y", "psi"], 100)
    finally:
        fmu.close()
    ode = ReferenceODE(vessel, current=current)
    ref = integrate_held(ode, np.zeros(6), t.tolist() + [120.0], commands, tau_ext=tau_ext, a_ext=a_ext)
    err = relative_errors(y[:, 0:3], ref[:, 0:3])
    assert max(err.values()) <= TOL, err
    assert np.max(np.abs(y[:, 3:5] - ref[:, 3:5])) <= 1e-5 * np.max(np.abs(ref[:, 3:5]))
    # the current drifts the hull: the same run without it ends elsewhere
    calm = integrate_held(ReferenceODE(vessel), np.zeros(6), t.tolist() + [120.0], commands, tau_ext=tau_ext, a_ext=a_ext)
    assert np.hypot(*(calm[-1, 3:5] - ref[-1, 3:5])) > 10.0


def test_fmi2_and_fmi3_builds_agree(fmus):
    for name in LIBRARY_FMUS:
        vessel = VESSELS[name.partition("_")[0]]
        names, commands = excitation(vessel, name.endswith("_actuated"), n=60)
        runs = []
        for v in (2, 3):
            fmu = Driven(fmus[(name, v)])
            try:
                runs.append(fmu.run(names, commands, ["u", "v", "r", "x", "y", "psi"], 100))
            finally:
                fmu.close()
        assert np.max(np.abs(runs[0] - runs[1])) <= 1e-12 * max(1.0, np.max(np.abs(runs[0]))), name


def test_every_library_fmu_validates_and_has_the_plant_interface(fmus):
    for (name, v), path in fmus.items():
        assert validate_fmu(path) == [], (name, v)
        md = read_model_description(path)
        assert md.modelExchange is None and md.coSimulation is not None   # co-simulation only
        by = {x.name: x for x in md.modelVariables}
        vessel = VESSELS[name.partition("_")[0]]
        driven = name.endswith("_actuated")
        inputs = {x.name for x in md.modelVariables if x.causality == "input"}
        outputs = {x.name for x in md.modelVariables if x.causality == "output"}
        force = {"tau_X", "tau_Y", "tau_N"}
        rpm = {f"n_{t.name}" for t in vessel.thrusters}
        disturbances = {"tau_ext_X", "tau_ext_Y", "tau_ext_N", "a_ext_u", "a_ext_v", "a_ext_r"}
        assert inputs == (rpm if driven else force) | disturbances, (name, inputs)
        expected = {"u", "v", "r", "x", "y", "psi", "x_meas", "y_meas", "psi_meas", "zeta"}
        if driven:
            expected |= {f"n_{t.name}_act" for t in vessel.thrusters} | {f"T_{t.name}" for t in vessel.thrusters}
            expected |= {"tau_X_delivered", "tau_Y_delivered", "tau_N_delivered"}
        assert outputs == expected, (name, outputs ^ expected)
        # every field of the sea is an FMU parameter, with the sea table's start value and type
        for sp in SEA_PARAMETERS:
            var = by[sp.name]
            assert var.causality == "parameter"
            assert var.type in (("Integer", "Int32") if sp.type == "Integer" else ("Real", "Float64"))
            assert float(var.start) == float(sp.start), sp.name
        # the hull's SeaHull values are parameters with the vessel's numbers
        for key, val in vessel.sea_hull.parameters().items():
            assert float(by[key].start) == val
        # no output depends directly on an input (states, or computed from states)
        ms = md.outputs
        assert all(not u.dependencies for u in ms), [u.variable.name for u in ms if u.dependencies]


def test_measured_pose_and_wave_elevation_come_from_the_sea(fmus):
    """Calm placeholder sea: the sensors give the true pose plus the initial biases, zeta is 0."""
    fmu = Driven(fmus[("supply", 2)], start={"pos_bias_x": 0.5, "pos_bias_y": -0.25, "psi_bias": 0.01})
    try:
        y = fmu.run(["tau_X", "tau_Y", "tau_N"], np.array([[1e5, 5e4, 1e6]] * 20),
                    ["x", "y", "psi", "x_meas", "y_meas", "psi_meas", "zeta"], 100)
    finally:
        fmu.close()
    assert np.max(np.abs(y[:, 3:6] - y[:, 0:3] - [0.5, -0.25, 0.01])) < 1e-12
    assert np.all(y[:, 6] == 0.0)
    assert abs(y[-1, 0]) > 0.1


def test_the_limited_rung_follows_its_limited_command_at_once(fmus):
    """supply:limited is the actuated FMU with T_n = 0: the shaft speed is the command, limited."""
    lib = library_plant("supply:limited")
    fmu = Driven(fmus[(lib.fmu, 2)], start=lib.parameters())
    names = [f"n_{t.name}" for t in lib.vessel.thrusters]
    cmd = np.array([[100.0, -300.0, 50.0, 400.0, -120.0, 500.0]])
    try:
        y = fmu.run(names, cmd, [f"{n}_act" for n in names] + [f"T_{t.name}" for t in lib.vessel.thrusters], 1)
    finally:
        fmu.close()
    limited = np.clip(cmd[0], [t.n_min for t in lib.vessel.thrusters], [t.n_max for t in lib.vessel.thrusters])
    assert np.array_equal(y[1, :6], limited)
    assert np.allclose(y[1, 6:], [t.k_fwd * n * abs(n) for t, n in zip(lib.vessel.thrusters, limited)], rtol=1e-15)


@pytest.mark.parametrize("name,value,message", [
    ("M_22", -1.0, "not positive definite"),
    ("n_min_port", 10.0, "n_min <= 0 <= n_max"),
    ("T_n_stbd", -1.0, "time constant"),
])
def test_bad_parameters_are_refused_at_initialisation_saying_which(fmus, name, value, message):
    fmu = Driven(fmus[("otter_actuated", 3)], start={name: value})
    try:
        with pytest.raises(FMICallException):
            fmu.fmu.exitInitializationMode()
        assert any(message in m for m in fmu.messages), fmu.messages
    finally:
        fmu.fmu.freeInstance()


def test_fmu_state_round_trip_repeats_a_step_to_the_bit(fmus):
    fmu = Driven(fmus[("otter_actuated", 2)])
    try:
        fmu.fmu.exitInitializationMode()
        fmu.set("n_port", 700.0)
        fmu.set("n_stbd", -300.0)
        for k in range(50):
            fmu.fmu.doStep(k * T, T)
        state = fmu.fmu.getFMUstate()
        outs = ["u", "v", "r", "x", "y", "psi", "n_port_act", "T_stbd", "x_meas"]
        fmu.fmu.doStep(50 * T, T)
        first = fmu.get(outs)
        fmu.fmu.setFMUstate(state)
        fmu.fmu.doStep(50 * T, T)
        assert fmu.get(outs) == first
        fmu.fmu.freeFMUstate(state)
    finally:
        fmu.close()


def test_plant_names_and_their_fmus():
    assert PLANT_NAMES == ("otter", "otter:limited", "otter:actuated", "supply", "supply:limited", "supply:actuated")
    assert library_plant("otter:actuated").fmu == "otter_actuated"
    assert library_plant("otter").parameters() == {}
    assert library_plant("otter:limited").parameters() == {"T_n_port": 0.0, "T_n_stbd": 0.0}
    assert library_plant("otter:fast") is None and library_plant("nonlinear") is None


def test_the_otter_cannot_make_a_sway_force():
    otter = VESSELS["otter"]
    assert otter.producible == ("tau_X", "tau_N")
    assert np.all(otter.B[1] == 0.0)
    # the propellers' speeds are published in rad/s: our rpm limits are theirs times 60 / (2 pi)
    from cosim.vessel.library.otter import OtterPublished
    p = OtterPublished()
    port = otter.thrusters[0]
    assert port.n_max == pytest.approx(p.n_max_rad * 60 / (2 * math.pi), rel=1e-15)
    assert port.T_max == pytest.approx(p.k_pos * p.n_max_rad ** 2, rel=1e-12)    # the same thrust at the limit
    assert port.T_min == pytest.approx(-p.k_neg * p.n_min_rad ** 2, rel=1e-12)


@pytest.mark.parametrize("plant", ["supply:actuated", "otter"])
def test_the_compiled_stepping_loop_runs_library_fmus_to_the_bit(plant):
    """Float64 ports only: an all-FMU run of a library plant steps in C, bit-identical to the Python loop."""
    from cosim.core.master import Master
    from cosim.core.sources import TableSource
    from cosim.vessel.plants import open_plant
    lib = library_plant(plant)
    names, commands = excitation(lib.vessel, lib.thruster_driven, n=20)
    signals = {n: np.repeat(commands[:, j], 100) for j, n in enumerate(names)}
    records, loops = [], []
    for compiled in (True, False):
        m = Master(T, compiled_loop=compiled)
        m.add(open_plant(plant))
        m.add(TableSource("cmd", signals, T))
        m.connect_all("cmd", "plant", names)
        try:
            records.append(m.run(19.99).data)
            loops.append(m.last_loop)
        finally:
            m.terminate()
    assert loops == ["compiled", "python"]
    assert records[0].equals(records[1])
    assert np.max(np.abs(records[0]["plant.u"])) > 0.01
