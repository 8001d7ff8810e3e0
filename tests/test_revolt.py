"""The ReVolt vessel assembled from its vendor FMUs (docs/examples/revolt, MIT): a system file as
the plant, checked against independent truth where the FMUs allow it.

* libcosim runs the same files (Jacobi) and agrees with ``simulate --algorithm jacobi`` on every
  signal that is deterministic: the thruster and sensor FMUs draw their noise from an unseeded
  ``std::random_device``, so no two runs of any master agree on those;
* the hull's inertia and damping from its C++ source (``libraries/hullModel.cpp``: m = 1000 kg,
  I_z = (m / 12) (L^2 + W^2) 1e-7 with L, W in cm, a linear yaw damping of 1.5 + 0.1 N m s) are
  what identification through the system must find;
* the closed loop through the system steps the hull exactly as the hull FMU alone behind the
  same allocation;
* through the whole vessel (``revolt_free_yaw.toml``: the stern azimuths along their thrust lines
  through the origin, the bow idle, yaw free) identification fitted on the force the thrusters
  report delivered finds that same hull, and the three controllers track surge and sway with it;
  mapped as the vendor built it (``revolt.toml``) a moment alone spins the hull, identification
  stops at its first probe and the controllers lose the yaw;
* with the azimuths deflected off those lines for the moment (``revolt_steered.toml``) the yaw is
  controlled too, from the hull's own yaw rate; from the vendor's gyro (through the INS) it is lost;
* through the vessel's own sensors (``revolt_sensors.toml``, the aided INS) surge and sway are
  tracked; the pose observer cannot use a GNSS that fixes every 2 s.

The vendor's noise is unseeded, so every run differs: the bounds sit around the ranges measured
over repeated runs (benchmarks/revolt_thrusters.py), each with the figure it is set against.
"""
from __future__ import annotations

import math
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from cli_calls import cli

from cosim.system import load_system

REVOLT = Path(__file__).resolve().parents[1] / "docs" / "examples" / "revolt"
HULL = [f"Hull.OutputHullPosition[{i}]" for i in range(6)] + [f"Hull.OutputHullVelocity[{i}]" for i in range(6)]
#: the hull's own numbers (hullModel.cpp, the FMU's parameter defaults)
MASS = 1000.0
I_Z = (MASS / 12.0) * (300.0 ** 2 + 80.0 ** 2) * 1e-7       # kg m^2, as the FMU computes it
YAW_DAMPING = 1.5 + 0.1                                       # N m s: water + air


def _bind(ssd: str, component: str, values: dict[str, float]) -> str:
    """``ssd`` with an inline parameter set for ``component`` (before its closing tag)."""
    params = "".join(f'<ssv:Parameter name="{k}"><ssv:Real value="{v!r}"/></ssv:Parameter>' for k, v in values.items())
    block = (f'<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>'
             f'<ssv:ParameterSet version="1.0" name="{component}_inputs"><ssv:Parameters>{params}'
             f'</ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>')
    start = ssd.index(f'<ssd:Component name="{component}"')
    end = ssd.index("</ssd:Component>", start)
    out = ssd[:end] + block + ssd[end:]
    return out.replace('xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"',
                       'xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"\n'
                       '    xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"', 1)


ENVIRONMENT = {"InputWindSpeed": 4.0, "InputWindAngle": 45.0, "InputWaterCurrentSpeed": 0.2,
               "InputWaterCurrentAngle": -30.0, "InputWaveHeight[0]": 0.05, "InputWaveHeight[1]": 0.02,
               "InputWaveHeight[3]": -0.02, "InputWaveHeight[4]": -0.05}
THRUST = {"InputThrusterPortForce": 120.0, "InputThrusterPortAngle": 10.0, "InputThrusterStarboardForce": 100.0,
          "InputThrusterStarboardAngle": -5.0, "InputThrusterBowForce": 15.0, "InputThrusterBowAngle": 90.0}


@pytest.fixture(scope="module")
def driven(tmp_path_factory):
    """Copies of the two systems with their open inputs set: the full vessel driven by wind, current
    and waves only (its thruster commands zero: a thruster model adds noise only to a nonzero
    command), and the hull with its sensors driven by constant thrust too."""
    d = tmp_path_factory.mktemp("revolt")
    for f in REVOLT.glob("*.fmu"):
        shutil.copy2(f, d / f.name)
    (d / "full.ssd").write_text(_bind((REVOLT / "SystemStructure.ssd").read_text(), "Hull", ENVIRONMENT))
    (d / "thrust.ssd").write_text(_bind((REVOLT / "HullSensors.ssd").read_text(), "Hull", {**ENVIRONMENT, **THRUST}))
    return d


def _ours(path, stop=20.0):
    m = load_system(path, algorithm="jacobi")
    try:
        data = m.run(stop).data
        ft = [f"{s}.{o}" for s, outs in m.feedthrough.items() for o, ins in outs.items() if ins]
    finally:
        m.terminate()
    return data, ft


def _agree(a, b, rtol=1e-9):
    a, b = np.asarray(a, float), np.asarray(b, float)
    ok = ~np.isnan(b)
    np.testing.assert_allclose(a[ok], b[ok], rtol=rtol, atol=rtol * max(np.max(np.abs(b[ok])), 1e-300))


@pytest.mark.parametrize("name,columns", [
    ("full.ssd", HULL + ["ThrusterBow.OutputForce", "ThrusterPort.OutputForce", "ThrusterStarboard.OutputForce"]),
    ("thrust.ssd", HULL),
])
def test_jacobi_agrees_with_libcosim_on_every_deterministic_signal(driven, name, columns):
    from cosim.studies.systems.libcosim import run_file
    ours, ft = _ours(driven / name)
    lc, raw = run_file(driven / name, columns, 20.0, 0.01, feedthrough=[c for c in columns if c in ft])
    assert raw.done == 2000 and not raw.message
    for c in columns:
        _agree(ours[c], lc[c])
    # the runs mean something: the hull moves in all six degrees of freedom
    moved = ours[HULL].iloc[-1].abs()
    assert (moved > 1e-4).sum() >= 8, moved
    if name == "full.ssd":      # the thrusters, commanded nothing, deliver exactly nothing
        assert (ours["ThrusterPort.OutputForce"] == 0.0).all()


def test_the_noise_of_the_vendor_thrusters_is_not_reproducible(driven):
    # why the libcosim comparison leaves the thruster angles and the sensors out: the FMUs seed
    # their noise from std::random_device at every step, so two runs of one master differ
    a, _ = _ours(driven / "full.ssd", 1.0)
    b, _ = _ours(driven / "full.ssd", 1.0)
    assert not np.array_equal(a["ThrusterBow.OutputAngle"], b["ThrusterBow.OutputAngle"])
    assert np.array_equal(a[HULL].to_numpy(), b[HULL].to_numpy())


def test_check_fmu_reports_the_system_and_what_the_mapping_resolves(capsys):
    code, out, err = cli(capsys, "check-fmu", REVOLT / "SystemStructure.ssd", "--mapping", REVOLT / "revolt.toml",
                         "--in-process")
    assert code == 0, err
    for line in ("SSP 1.0; 6 components; base step 0.01 s", "component Hull: HullFMU.fmu, FMI 2.0, co-simulation",
                 "component IMU: IMUFMU.fmu, FMI 2.0, co-simulation", "    Hull.InputWindSpeed [m/s]",
                 "    GNSS.OutputVelocitySpeed [m/s]",
                 "thrusters port angle     <- ThrusterPort.InputAngle  [deg (mapping, overriding the FMU's unit), x 0.0174533]",
                 "override of the declared unit: [[thrusters]] port angle 'ThrusterPort.InputAngle'",
                 "unit definition looks wrong: deg is defined as BaseUnit rad=1", "result: usable"):
        assert line in out, line
    # the hull's thruster inputs are driven by the thruster models: not inputs of the system
    assert "    Hull.InputThrusterBowForce" not in out
    assert re.search(r"open-loop run: 100 steps of 0.01 s with zero input: ok", out)
    code, out, err = cli(capsys, "check-fmu", REVOLT / "SystemStructure.ssd")
    assert code == 2 and "a system is a plant only through a mapping that names its Component.variable" in err


def _hull_only_mapping(tmp_path: Path) -> Path:
    """hull_sensors.toml for HullFMU.fmu alone: the same allocation, the variables without 'Hull.'."""
    text = (REVOLT / "hull_sensors.toml").read_text().replace('"Hull.', '"')
    out = tmp_path / "hull_only.toml"
    out.write_text(text)
    return out


def test_the_system_plant_steps_the_hull_as_the_hull_fmu_alone_does(tmp_path):
    from cosim.loop.closed_loop import run_closed_loop
    from cosim.vessel.nominal import NominalModel
    design = NominalModel(M_hat=((MASS, 0, 0), (0, MASS, 0), (0, 0, I_Z)), D_hat=((1, 0, 0), (0, 1, 0), (0, 0, YAW_DAMPING)),
                          label="source")
    via_system = run_closed_loop("scenarios/gentle.toml", REVOLT / "HullSensors.ssd", "dsmr",
                                 mapping=REVOLT / "hull_sensors.toml", design=design, reference="causal")
    alone = run_closed_loop("scenarios/gentle.toml", REVOLT / "HullFMU.fmu", "dsmr",
                            mapping=_hull_only_mapping(tmp_path), design=design, reference="causal")
    assert not via_system.diverged
    cols = ["u", "v", "r", "x", "y", "psi", "tau_X", "tau_Y", "tau_N"]
    assert np.array_equal(via_system.series[cols].to_numpy(), alone.series[cols].to_numpy())


@pytest.fixture(scope="module")
def identified(tmp_path_factory):
    from cosim.studies.designs.identify import run_identification
    out = tmp_path_factory.mktemp("ident")
    ident = run_identification(str(REVOLT / "HullSensors.ssd"), out, mapping=str(REVOLT / "hull_sensors.toml"),
                               figures=False)
    return ident, out / "design.toml"


def test_identification_through_the_system_finds_the_hull_of_the_source(identified):
    ident, design = identified
    M, D = ident.points[0].experiment.M, ident.points[0].experiment.D
    assert design.is_file()
    np.testing.assert_allclose(np.diag(M), [MASS, MASS, I_Z], rtol=0.015)
    # at rest the hull's surge and sway drag is quadratic (nothing linear to find); its yaw drag linear.
    # The 1 % in I_z: the hull integrates with explicit Euler, read here as a zero-order hold
    assert D[2, 2] == pytest.approx(YAW_DAMPING, rel=0.01)
    assert abs(D[0, 0]) < 1.0 and abs(D[1, 1]) < 2.0


def test_the_three_controllers_track_gentle_through_the_system_with_that_design(identified):
    from cosim.loop.closed_loop import run_controllers
    _, design = identified
    runs = run_controllers("scenarios/gentle.toml", str(REVOLT / "HullSensors.ssd"), ["ga-dsta", "dsta", "dsmr"],
                           mapping=str(REVOLT / "hull_sensors.toml"), design=str(design), reference="causal")
    for r in runs:
        m = r.metrics
        assert not r.diverged, r.controller
        # gentle asks for 0.5 m/s, 0.1 m/s and 0.05 rad/s: errors two orders of magnitude below
        assert m.u_rmse < 3e-3 and m.v_rmse < 1.5e-3 and m.r_rmse < 5e-4, (r.controller, m)
        assert m.saturation_time == 0.0, r.controller


def test_a_system_plant_without_a_mapping_is_refused_in_one_line(capsys, tmp_path):
    from cli_calls import one_error
    line = one_error(capsys, "run", "scenarios/gentle.toml", "--plant", REVOLT / "HullSensors.ssd",
                     "--controllers", "dsmr", "--out", tmp_path / "out")
    assert "is a system of FMUs: give a plant mapping (--mapping FILE)" in line


def test_system_slave_ports_feedthrough_and_steps():
    from cosim.core.errors import CosimError
    from cosim.system.subsystem import open_system_slave
    s = open_system_slave(REVOLT / "SystemStructure.ssd")
    try:
        ins = [p.name for p in s.inputs]
        outs = [p.name for p in s.outputs]
        assert "ThrusterPort.InputForce" in ins and "Hull.InputWindSpeed" in ins
        assert "Hull.InputThrusterPortForce" not in ins            # driven by the thruster model
        assert len(outs) == 32 and outs[:12] == HULL
        # under Gauss-Seidel a thruster command reaches the hull's pose within the step, through
        # dependencies that no FMU declared
        assert "ThrusterPort.InputForce" in s.feedthrough["Hull.OutputHullPosition[0]"]
        assert "Hull.OutputHullPosition[0]" in s.assumed_feedthrough
        import ctypes
        u = (ctypes.c_double * len(ins))()
        y = (ctypes.c_double * len(outs))()
        s.bind(u, y)
        s.start(0.0)
        s.step(0.0, 0.02)                       # two base steps
        assert math.isfinite(y[outs.index("Hull.OutputHullPosition[2]")])
        with pytest.raises(CosimError, match="whole multiples of its base step 0.01 s, not 0.015 s"):
            s.step(0.02, 0.015)
    finally:
        s.terminate()


@pytest.mark.parametrize("old,new,says", [
    ('force = "ThrusterPort.InputForce"', 'force = "Hull.InputThrusterPortForce"',
     "'Hull.InputThrusterPortForce' is local"),
    ('x = "Hull.OutputHullPosition[0]"', 'x = "Hul.OutputHullPosition[0]"', "did you mean 'Hull.OutputHullPosition[0]'?"),
    ('algorithm = "gauss-seidel"', 'algorithm = "fast"',
     '[fmu] algorithm (of a system plant) must be "gauss-seidel" or "jacobi"'),
])
def test_a_mapping_that_does_not_fit_the_system_is_refused_in_one_line(capsys, tmp_path, old, new, says):
    from cli_calls import one_error
    text = (REVOLT / "revolt.toml").read_text()
    assert old in text
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace(old, new, 1))
    line = one_error(capsys, "run", "scenarios/gentle.toml", "--plant", REVOLT / "SystemStructure.ssd", "--mapping", bad,
                     "--controllers", "dsmr", "--out", tmp_path / "out")
    assert says in line and "bad.toml" in line


# -- the whole vessel through its own thruster models ----------------------------------------------------
FREE_YAW = REVOLT / "revolt_free_yaw.toml"


def test_check_fmu_reports_the_free_yaw_mapping(capsys):
    code, out, err = cli(capsys, "check-fmu", REVOLT / "SystemStructure.ssd", "--mapping", FREE_YAW, "--in-process")
    assert code == 0, err
    for line in ("thrusters port delivered_force <- ThrusterPort.OutputForce  [N (declared by the FMU)]",
                 "thrusters port delivered_angle <- ThrusterPort.OutputAngle  [deg (mapping, overriding the FMU's unit)",
                 "thruster  port: fixed at -8.74616 deg at x = -1.3 m, y = 0.2 m, max 2000 N",
                 "note: [[thrusters]]: they cannot produce yaw (r), so it is a free DOF", "result: usable"):
        assert line in out, line
    assert re.search(r"open-loop run: 100 steps of 0.01 s with zero input: ok", out)


def test_the_free_yaw_thrust_lines_pass_through_the_origin():
    # the stern thrusters' directions make no moment about the origin in the hull's own torque formula
    # (x F sin a + y_hull F cos a, port at y_hull = -0.2 m): their force noise cannot turn the hull
    from cosim.vessel.mapping.schema import load_mapping
    m = load_mapping(FREE_YAW)
    for t in m.thrusters:
        a = math.radians(t.direction_deg)
        y_hull = -t.y                                   # the mapping mirrors y (see revolt.toml)
        assert abs(t.x * math.sin(a) + y_hull * math.cos(a)) < 1e-6, t.name
        assert m.parameters[t.force.var.replace("InputForce", "InputAngle")] == t.direction_deg
    assert "ThrusterBow.InputForce" not in {t.force.var for t in m.thrusters}      # idle: exactly 0


#: yaw-rate error (after 3 s) over the reference's RMS that tells a controlled yaw (below) from a
#: free one (above): measured 0.12-0.67 controlled, 0.78-1.34 free (the vendor's noise is unseeded)
YAW_FOLLOWS = 0.75


@pytest.fixture(scope="module")
def identified_whole(tmp_path_factory):
    # the short experiment, asked for: auto hands over to the long one, since the short excitation needs
    # 1.9 times the sway the stern pair can push along their lines (608 N), and the long one explains
    # nothing of this hull (docs/revolt.md); the short one halves its amplitude where a thruster saturates
    from cosim.studies.designs.identify import run_identification
    from cosim.vessel.identification.experiment import IdentificationSettings
    out = tmp_path_factory.mktemp("ident_whole")
    ident = run_identification(str(REVOLT / "SystemStructure.ssd"), out, mapping=str(FREE_YAW), figures=False,
                               settings=IdentificationSettings(experiment="short"))
    return ident, out / "design.toml"


def test_identification_through_the_whole_vessel_finds_the_hull(identified_whole):
    ident, design = identified_whole
    exp = ident.points[0].experiment
    assert design.is_file()
    # the thrusters lag and add noise; fitted on what they delivered, the hull of the source comes out,
    # its yaw (free: not excited) from the moment the thrusters' angle jitter gives it
    np.testing.assert_allclose(np.diag(exp.M), [MASS, MASS, I_Z], rtol=0.015)
    assert exp.D[2, 2] == pytest.approx(YAW_DAMPING, rel=0.01)
    assert exp.timing == "end" and exp.free == (2,)
    assert max(exp.quality["one_step_rel"]) < 1e-3


def test_left_to_choose_identify_hands_the_whole_vessel_to_the_long_experiment():
    # auto: the short excitation would need more sway than the stern pair along their lines can push
    # (2 x 2000 N x sin 8.746 deg = 608 N), so the long experiment runs (docs/revolt.md: its fit is not
    # usable here, which is why the fixture above asks for the short one: the vendor's unseeded thruster
    # noise makes its fit explain 94-97 % of surge and sway in some runs and nothing in others, and
    # then `identify` writes no design file, in one line)
    from cosim.vessel.identification import identify_plant
    ident = identify_plant(str(REVOLT / "SystemStructure.ssd"), mapping=str(FREE_YAW))
    exp = ident.points[0].experiment
    assert exp.design == "long"
    assert any("times the thrusters' capacity" in n for n in exp.notes), exp.notes


def test_the_three_controllers_track_surge_and_sway_through_the_whole_vessel(identified_whole):
    from cosim.loop.closed_loop import run_controllers
    _, design = identified_whole
    runs = run_controllers("scenarios/gentle.toml", str(REVOLT / "SystemStructure.ssd"), ["ga-dsta", "dsta", "dsmr"],
                           mapping=str(FREE_YAW), design=str(design), reference="causal")
    for r in runs:
        m, s = r.metrics, r.series
        assert not r.diverged, (r.controller, r.message)
        assert r.free_dofs == "r" and (s["tau_N"] == 0.0).all(), r.controller
        # gentle asks for 0.5 m/s and 0.1 m/s: errors below 1 % of that (measured 1.2-2.9e-3, 0.5-1.2e-3)
        assert m.u_rmse < 5e-3 and m.v_rmse < 2.5e-3, (r.controller, m)
        assert m.saturation_time == 0.0, r.controller
        # the free yaw is not turned by the thrusters' noise once they point along their lines (about
        # 0.3 s after the start, which turns the heading): its rate stays small
        late = s.index >= 3.0
        assert np.sqrt(np.mean(s["r"][late] ** 2)) < 0.1, r.controller
        # but it does not follow its reference: the error is about the reference itself (measured 0.90-1.34
        # of its RMS over 27 runs, once 0.78: the vendor's noise is unseeded), against 0.13-0.40 (once
        # 0.67) with the yaw controlled in the steered mapping below: YAW_FOLLOWS sits between the two
        e = np.sqrt(np.mean((s["r"] - s["r_d"])[late] ** 2))
        assert e > YAW_FOLLOWS * np.sqrt(np.mean(s["r_d"][late] ** 2)), (r.controller, e)


def test_a_moment_alone_spins_the_hull_through_the_vendor_thrusters():
    # open loop through revolt.toml, tau_N = 1 N m held: the hull alone would settle at a steady yaw rate
    # (I_z r_dot = N - 1.6 r: no spread); through the three thruster models' noise the yaw rate spreads by
    # 20-40 rad/s over 1-3 s (benchmarks/revolt_thrusters.py --parts 2)
    import ctypes

    from cosim.vessel.plants import open_plant
    p = open_plant(REVOLT / "SystemStructure.ssd", mapping=REVOLT / "revolt.toml")
    try:
        u = (ctypes.c_double * len(p.inputs))()
        y = (ctypes.c_double * len(p.outputs))()
        p.bind(u, y)
        p.start(0.0)
        u[2] = 1.0
        r = []
        for k in range(300):
            p.step(k * 0.01, 0.01)
            r.append(y[2])
    finally:
        p.terminate()
    assert np.std(r[100:]) > 5.0


def test_identification_through_the_vendor_mapping_stops_at_its_first_probe(capsys, tmp_path):
    # revolt.toml's bow thruster spins the hull (above): every doublet, however small, moves the vessel
    # as no mass matrix would, and identify stops in one line
    from cli_calls import one_error
    line = one_error(capsys, "identify", "--plant", REVOLT / "SystemStructure.ssd", "--mapping", REVOLT / "revolt.toml",
                     "--out", tmp_path / "ident", "--no-figures")
    assert "does not respond on its own" in line and "move the vessel as no mass matrix would" in line, line
    assert not (tmp_path / "ident" / "design.toml").exists()


def test_mapped_as_the_vendor_built_it_the_controllers_lose_the_yaw():
    # all three thruster models, the TDE fed what they deliver, the azimuths rate-limited: the bow's
    # noise (25 N per step on a 1.3 m arm) and the stern's (10 N on 0.2 m) turn the 0.80 kg m^2 hull
    from cosim.loop.closed_loop import run_controllers
    from cosim.vessel.nominal import NominalModel
    design = NominalModel(M_hat=((MASS, 0, 0), (0, MASS, 0), (0, 0, I_Z)), D_hat=((1, 0, 0), (0, 1, 0), (0, 0, YAW_DAMPING)),
                          label="source")
    runs = run_controllers("scenarios/gentle.toml", str(REVOLT / "SystemStructure.ssd"), ["ga-dsta", "dsta", "dsmr"],
                           mapping=str(REVOLT / "revolt.toml"), design=design, reference="causal")
    for r in runs:
        assert r.tde_input == "delivered", r.controller
        assert r.diverged and "plant.r" in r.message, r.controller


STEERED = REVOLT / "revolt_steered.toml"


def test_the_yaw_is_controlled_with_the_azimuths_held_on_their_lines(identified_whole):
    # revolt_steered.toml: the stern azimuths on their thrust lines through the origin, deflected for
    # the moment; the design identified through revolt_free_yaw.toml (the same hull)
    from cosim.loop.closed_loop import run_controllers
    _, design = identified_whole
    runs = run_controllers("scenarios/gentle.toml", str(REVOLT / "SystemStructure.ssd"), ["ga-dsta", "dsta", "dsmr"],
                           mapping=str(STEERED), design=str(design), reference="causal")
    for r in runs:
        m, s = r.metrics, r.series
        assert not r.diverged, (r.controller, r.message)
        assert r.free_dofs == "" and (s["tau_N"] != 0.0).any(), r.controller
        # surge and sway as with yaw free, but for GA-DSTA's start (measured over 11 runs: 1.3e-3-0.011
        # m/s and 8.5e-4-9.3e-3 m/s, the worst where the start kick saturates the allocation for 1.4 s)
        assert m.u_rmse < 0.02 and m.v_rmse < 0.02, (r.controller, m)
        # the yaw rate follows its reference once the azimuths are on their lines (they turn there from
        # 0 deg in the first 0.3 s, which kicks the hull): measured 0.12-0.49 of the reference's RMS
        # (0.035 rad/s) after 3 s over 35 runs, once DSMR 0.67 (unseeded vendor noise, in the design
        # identified too); with the yaw free the error is 0.90-1.34 of it (see YAW_FOLLOWS)
        late = s.index >= 3.0
        e = np.sqrt(np.mean((s["r"] - s["r_d"])[late] ** 2))
        assert e < YAW_FOLLOWS * np.sqrt(np.mean(s["r_d"][late] ** 2)), (r.controller, e)


def test_identification_through_the_steered_mapping_says_why_it_cannot(capsys, tmp_path):
    # at rest there is no thrust to deflect: the yaw cannot be probed (identify through revolt_free_yaw.toml)
    from cli_calls import one_error
    line = one_error(capsys, "identify", "--plant", REVOLT / "SystemStructure.ssd", "--mapping", STEERED,
                     "--out", tmp_path / "ident", "--no-figures")
    assert "yaw does not respond: the thrusters are at a limit for every doublet" in line
    assert "they cannot produce yaw at rest" in line


# -- the whole vessel through its own sensors -----------------------------------------------------------
SENSORS = REVOLT / "revolt_sensors.toml"


def test_check_fmu_reports_the_sensors_and_their_observer(capsys):
    code, out, err = cli(capsys, "check-fmu", REVOLT / "SystemStructure.ssd", "--mapping", SENSORS, "--in-process")
    assert code == 0, err
    for line in ("outputs   x_meas         <- GNSS.OutputAntenna1Position[0]  [m (declared by the FMU)]",
                 "outputs   x_ddot_meas    <- IMU.OutputAccelerationLinear[0]",
                 "outputs   r_meas         <- IMU.OutputVelocityAngular[2]  [rad/s (declared by the FMU)]",
                 "observer: ins, the closed loop's observer on this plant unless the command line or the scenario",
                 "position_noise 0.5, 0.5, 0.0058", "result: usable"):
        assert line in out, line


def test_the_three_controllers_track_through_the_vessels_own_sensors(identified_whole):
    # the mapping's [observer]: the aided INS on the GNSS (a fix every 2 s) and the IMU; the series
    # holds the hull's own velocity (what the metrics measure) beside the INS's estimate
    from cosim.loop.closed_loop import run_controllers
    _, design = identified_whole
    runs = run_controllers("scenarios/gentle.toml", str(REVOLT / "SystemStructure.ssd"), ["ga-dsta", "dsta", "dsmr"],
                           mapping=str(SENSORS), design=str(design), reference="causal")
    for r in runs:
        m, s = r.metrics, r.series
        assert not r.diverged, (r.controller, r.message)
        assert r.free_dofs == "r" and (s["tau_N"] == 0.0).all(), r.controller
        # measured 0.0072-0.026 m/s (u) and 0.0059-0.029 m/s (v): ten times the hull's own velocity's
        assert m.u_rmse < 0.08 and m.v_rmse < 0.08, (r.controller, m)
        # what is left is the estimate's error: the controllers follow the estimate itself closely, within
        # half its error or, when the INS happens to be good (the vendor noise is unseeded: est 0.007-0.03),
        # within the 5e-3 m/s the controllers track this hull to on its true velocity (1.2-3.3e-3, above)
        est = np.sqrt(np.mean((s["u_hat"] - s["u"]) ** 2))
        follow = np.sqrt(np.mean((s["u_hat"] - s["u_d"]) ** 2))
        assert follow < max(0.5 * est, 5e-3), (r.controller, follow, est)


def test_the_pose_observer_cannot_use_a_gnss_that_fixes_every_2_s(identified_whole):
    # the pose observer (made for a pose every sample) told the GNSS's 0.5 m: measured u RMSE 1.0-1.5 m/s,
    # where the INS on the same sensors gives 0.007-0.026 m/s (above)
    from cosim.loop.closed_loop import run_controllers
    from cosim.vessel.observer.settings import ObserverSettings
    _, design = identified_whole
    pose = ObserverSettings("pose", noise=(("position_noise", (0.5, 0.5, 0.0058)),), where="test")
    runs = run_controllers("scenarios/gentle.toml", str(REVOLT / "SystemStructure.ssd"), ["ga-dsta", "dsta", "dsmr"],
                           mapping=str(SENSORS), design=str(design), reference="causal", observer=pose)
    for r in runs:
        assert r.diverged or r.metrics.u_rmse > 0.3, (r.controller, r.metrics)


def _steered_with_sensors(folder: Path) -> Path:
    """revolt_steered.toml with revolt_sensors.toml's sensors and [observer] (the INS's gyro for r)."""
    text, steered = SENSORS.read_text(), STEERED.read_text()
    sensors = text[text.index("# the sensors"):text.index("\n# The hull's torque")]
    anchor = 'psi_dot = "Hull.OutputHullVelocity[5]"\n'
    assert anchor in steered
    path = folder / "steered_sensors.toml"
    path.write_text(steered.replace(anchor, anchor + sensors + "\n") + text[text.index("\n[observer]"):])
    return path


def test_the_steered_yaw_is_lost_through_the_vendor_gyro(identified_whole, tmp_path):
    # the same steered azimuths, the controllers reading the INS (its r from the IMU's gyro): the yaw-rate
    # error after 3 s is 14-44 times the reference's RMS (measured 0.47-1.5 rad/s), against 0.12-0.49 of
    # it with the hull's own yaw rate (above)
    from cosim.loop.closed_loop import run_controllers
    _, design = identified_whole
    runs = run_controllers("scenarios/gentle.toml", str(REVOLT / "SystemStructure.ssd"), ["ga-dsta", "dsta", "dsmr"],
                           mapping=str(_steered_with_sensors(tmp_path)), design=str(design), reference="causal")
    for r in runs:
        if r.diverged:                              # lost outright
            continue
        s = r.series
        late = s.index >= 3.0
        e = np.sqrt(np.mean((s["r"] - s["r_d"])[late] ** 2))
        assert e > 3.0 * np.sqrt(np.mean(s["r_d"][late] ** 2)), (r.controller, e)


def test_run_takes_the_mappings_observer_and_none_gives_the_hulls_velocity(capsys, tmp_path, identified_whole):
    _, design = identified_whole
    common = ("run", "scenarios/gentle.toml", "--plant", REVOLT / "SystemStructure.ssd", "--mapping", SENSORS,
              "--controllers", "dsmr", "--design", design, "--reference", "causal", "--no-figures")
    code, out, err = cli(capsys, *common, "--out", tmp_path / "ins")
    assert code == 0, err
    series = next((tmp_path / "ins").rglob("*dsmr*.csv"))
    assert "u_hat" in series.read_text().splitlines()[0]
    code, out, err = cli(capsys, *common, "--observer", "none", "--out", tmp_path / "none")
    assert code == 0, err
    series = next((tmp_path / "none").rglob("*dsmr*.csv"))
    assert "u_hat" not in series.read_text().splitlines()[0]
