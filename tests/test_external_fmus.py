"""FMUs from other exporters and other FMI versions, plugged in as plants (docs/plant_mapping.md, docs/fmi_import.md).

* The F2 vessel exported with PythonFMU (tests/fmu_sources/SeaVessel.py: FLU/NWU frames,
  knots and degrees, azimuth thrusters), mapped with docs/examples/mappings/sea_vessel.toml,
  gives the closed-loop metrics of our own F2 FMU on Scenario 1 for GA-DSTA, DSTA and DSMR.
* FMI 1.0 co-simulation and FMI 3.0 model exchange (only) builds of our own plant import.
* Worker processes: same results as in-process; a crash is an FMUError with the time.
"""
from __future__ import annotations

import ctypes
import importlib.util
import math

import numpy as np
import pytest
from external_fmus import MAPPINGS, SOURCES, edit_fmu, write_short_scenario

from cosim.core.errors import ConfigError, FMUError
from cosim.fmi.cs_slave import FMUSlave
from cosim.fmi.importer import inspect_fmu, open_fmu_slave
from cosim.fmi.me_slave import MEFMUSlave
from cosim.fmi.process_slave import ProcessSlave
from cosim.loop.closed_loop import ClosedLoop, run_controllers
from cosim.vessel.mapping import MappedPlant
from cosim.vessel.scenario import load_scenario

CONTROLLERS = ("ga-dsta", "dsta", "dsmr")
METRICS = ("u_rmse", "v_rmse", "r_rmse", "energy_fro", "cost_J", "chattering", "peak_tau")


def _bound(slave):
    u = (ctypes.c_double * len(slave.inputs))()
    y = (ctypes.c_double * len(slave.outputs))()
    slave.bind(u, y)
    return u, y


def _drive(slave, n: int = 200, T: float = 0.01) -> np.ndarray:
    """Outputs after each of n steps of a rich tau input (our plant input names)."""
    u, y = _bound(slave)
    names = [p.name for p in slave.inputs]
    slave.start(0.0)
    rows = []
    for k in range(n):
        t = k * T
        for name, val in (("tau_X", 200.0 + 80.0 * math.sin(0.9 * t)), ("tau_Y", 10.0 * math.cos(1.3 * t)),
                          ("tau_N", 3.0 * math.sin(2.1 * t) + 1.0)):
            if name in names:
                u[names.index(name)] = val
        slave.step(t, T)
        rows.append(list(y)[:6])
    return np.array(rows)


# -- the PythonFMU vessel ---------------------------------------------------------------------------
def test_sea_vessel_equations_are_the_reference_model():
    spec = importlib.util.spec_from_file_location("SeaVessel", SOURCES / "SeaVessel.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    from cosim.vessel.model import VesselODE
    ode = VesselODE("nonlinear")
    rng = np.random.default_rng(1)
    for _ in range(20):
        nu, f = rng.normal(size=3) * (3.0, 1.0, 0.5), rng.normal(size=3) * (500.0, 100.0, 30.0)
        np.testing.assert_allclose(mod.nu_dot(*nu, *f), ode.nu_dot(nu, f), rtol=1e-12, atol=1e-12)


def test_pythonfmu_fmu_runs_in_the_masters_process(sea_vessel_fmu):
    # PythonFMU embeds Python; loaded into a Python process it uses that interpreter (finding:
    # no worker process is needed for it)
    slave = open_fmu_slave(sea_vessel_fmu, "plant")
    assert isinstance(slave, FMUSlave)
    u, y = _bound(slave)
    slave.start(0.0)
    u[slave.input_index("azi_port_thrust")] = 0.1        # kN, straight ahead
    u[slave.input_index("azi_stbd_thrust")] = 0.1
    for k in range(50):
        slave.step(k * 0.01, 0.01)
    assert y[slave.output_index("surge_speed_knots")] > 0.0
    assert y[slave.output_index("yaw_rate_deg")] == 0.0
    slave.terminate()


def _compare(ref, got, rtol):
    for a, b in zip(ref, got):
        assert not a.diverged and not b.diverged, (a.message, b.message)
        for k in METRICS:
            x, z = getattr(a.metrics, k), getattr(b.metrics, k)
            assert abs(x - z) <= rtol * abs(x), (a.controller, k, x, z)


@pytest.mark.slow
def test_mapped_pythonfmu_vessel_gives_the_f2_metrics_on_scenario_1(sea_vessel_fmu, tmp_path):
    """Scenario 1 (40 s), nominal "full" (stable on F2), causal reference, three controllers.

    Tolerance, derived: SeaVessel integrates the same equations with the same scheme (RK4, 4
    sub-steps, inputs held) as our F2 FMU, so the two differ by round-off only, amplified by the
    closed loop (measured: 4e-15 relative on every metric); 1e-10 relative is asserted. With
    8 sub-steps in SeaVessel the runs differ by the integrators' difference, which is measured on
    our own FMU (substeps 4 vs 8, up to 8e-7 relative, in the J of DSTA): the mapped PythonFMU
    must then agree with F2 at 4 sub-steps within that difference (x 1.5) and with F2 at 8
    sub-steps to round-off.

    The mapped vessel allocates to its thrusters, so by default its TDE is fed the allocation's
    force (docs/controllers.md); no limit is hit, so that is the command up to the round-off of
    B W^-1 B^T (B W^-1 B^T)^-1 tau, which the loop amplifies to ~3e-9 relative (measured; 1e-7
    asserted). With the paper's commanded TDE the round-off comparison above holds.
    """
    mapping = MAPPINGS / "sea_vessel.toml"
    kw = dict(nominal="full", reference="causal", tde_input="commanded")
    f2 = run_controllers("paper_s1", "nonlinear", CONTROLLERS, **kw)
    ext = run_controllers("paper_s1", str(sea_vessel_fmu), CONTROLLERS, mapping=mapping, **kw)
    _compare(f2, ext, 1e-10)
    delivered = run_controllers("paper_s1", str(sea_vessel_fmu), CONTROLLERS, mapping=mapping, nominal="full",
                                reference="causal")
    assert {r.tde_input for r in delivered} == {"delivered"}
    _compare(f2, delivered, 1e-7)

    m8 = tmp_path / "sea_vessel_8.toml"
    m8.write_text(mapping.read_text().replace("substeps = 4", "substeps = 8"))
    ext8 = run_controllers("paper_s1", str(sea_vessel_fmu), CONTROLLERS, mapping=m8, **kw)
    f2_8 = run_controllers("paper_s1", "nonlinear", CONTROLLERS, plant_parameters={"substeps": 8}, **kw)
    _compare(f2_8, ext8, 1e-10)
    for a4, a8, b8 in zip(f2, f2_8, ext8):
        for k in METRICS:
            integ = abs(getattr(a4.metrics, k) - getattr(a8.metrics, k))
            assert integ <= 2e-6 * abs(getattr(a4.metrics, k))           # what "integrators' difference" means
            assert abs(getattr(b8.metrics, k) - getattr(a4.metrics, k)) <= 1.5 * integ + 1e-12 * abs(getattr(a4.metrics, k))


def test_mapped_pythonfmu_vessel_diverges_with_f2_under_the_papers_nominal_model(sea_vessel_fmu):
    """With the paper's nominal model the controllers diverge on F2 (a finding of the project):
    the mapped PythonFMU vessel diverges at the same instants."""
    kw = dict(nominal="paper", reference="causal")
    f2 = run_controllers("paper_s1", "nonlinear", CONTROLLERS, **kw)
    ext = run_controllers("paper_s1", str(sea_vessel_fmu), CONTROLLERS, mapping=MAPPINGS / "sea_vessel.toml", **kw)
    for a, b in zip(f2, ext):
        assert a.diverged and b.diverged
        assert b.diverged_at == pytest.approx(a.diverged_at, abs=1e-9), (a.controller, a.diverged_at, b.diverged_at)


def test_scenario_initial_state_goes_through_the_mapping(sea_vessel_fmu, tmp_path):
    sc = write_short_scenario(tmp_path, duration=0.5, initial={"u": 2.0, "v": 0.3, "r": 0.1, "psi": 0.5, "y": 1.0})
    f2 = run_controllers(sc, "nonlinear", ("dsmr",), nominal="full", reference="causal")[0]
    ext = run_controllers(sc, str(sea_vessel_fmu), ("dsmr",), nominal="full", reference="causal",
                          mapping=MAPPINGS / "sea_vessel.toml")[0]
    for c in ("u", "v", "r", "x", "y", "psi", "tau_X", "tau_Y", "tau_N"):
        np.testing.assert_allclose(ext.series[c], f2.series[c], rtol=1e-9, atol=1e-9)


# -- FMI 1.0 and FMI 3.0 model exchange ------------------------------------------------------------------
def test_fmi1_cosimulation_import(fmi1_fmu, own_fmu):
    info = inspect_fmu(fmi1_fmu)
    assert info.fmi_version == "1.0" and info.kinds == ("CS",)
    assert info.flags["CS"]["canGetAndSetFMUstate"] is False
    slave = open_fmu_slave(fmi1_fmu, "plant")
    assert isinstance(slave, FMUSlave)
    ref = FMUSlave(own_fmu, "plant")
    a, b = _drive(slave), _drive(ref)
    np.testing.assert_array_equal(a, b)          # same C model, same RK4: bit for bit
    again = _drive(slave)                        # restart: fmiResetSlave, fmiInitializeSlave
    np.testing.assert_array_equal(again, a)
    with pytest.raises(FMUError, match="cannot get and set its state"):
        slave.get_state()
    with pytest.raises(FMUError, match=r"fmiDoStep returned Error at t = 1\.0000 s: .*step size"):
        slave.step(1.0, -0.01)
    slave.terminate()
    ref.terminate()


def test_fmi1_plant_runs_the_closed_loop(fmi1_fmu, tmp_path):
    sc = write_short_scenario(tmp_path, duration=2.0)
    a = run_controllers(sc, "nonlinear", ("dsta",), nominal="full", reference="causal")[0]
    b = run_controllers(sc, str(fmi1_fmu), ("dsta",), nominal="full", reference="causal")[0]
    assert a.metrics.as_dict() == b.metrics.as_dict()


def test_fmi3_model_exchange_only_import(fmi3_me_fmu, own_fmu):
    info = inspect_fmu(fmi3_me_fmu)
    assert info.fmi_version == "3.0" and info.kinds == ("ME",)
    with pytest.raises(FMUError, match="no co-simulation interface"):
        FMUSlave(fmi3_me_fmu)
    with pytest.raises(FMUError, match=r"no co-simulation interface \(model exchange only\); use kind"):
        open_fmu_slave(fmi3_me_fmu, kind="cs")
    slave = open_fmu_slave(fmi3_me_fmu, "plant")
    assert isinstance(slave, MEFMUSlave)
    cs = FMUSlave(own_fmu.with_name("vessel_nonlinear_fmi3.fmu"), "plant")
    me, ref = _drive(slave, 100), _drive(cs, 100)
    # ME stepped by RK4 (4 sub-steps) is the scheme of the CS FMU's doStep: round-off apart
    np.testing.assert_allclose(me, ref, rtol=1e-13, atol=1e-13)
    state = slave.get_state()
    y = np.array(slave.y[:6])
    slave.step(1.0, 0.01)
    slave.set_state(state)
    np.testing.assert_array_equal(np.array(slave.y[:6]), y)
    slave.terminate()
    cs.terminate()


def test_fmi3_model_exchange_with_cvode(fmi3_me_fmu, own_fmu):
    slave = MEFMUSlave(fmi3_me_fmu, "plant", integrator="cvode", rtol=1e-10)
    cs = FMUSlave(own_fmu.with_name("vessel_nonlinear_fmi3.fmu"), "plant")
    me, ref = _drive(slave, 50), _drive(cs, 50)
    np.testing.assert_allclose(me, ref, rtol=0, atol=1e-6)    # CVode tolerance vs RK4 error
    slave.terminate()
    cs.terminate()
    with pytest.raises(ConfigError, match="unknown model-exchange integrator"):
        MEFMUSlave(fmi3_me_fmu, integrator="euler")


def test_fmi3_model_exchange_plant_through_a_mapping(fmi3_me_fmu, tmp_path):
    sc = write_short_scenario(tmp_path, duration=1.0)
    a = run_controllers(sc, "nonlinear", ("ga-dsta",), nominal="full", reference="causal", fmi_version=3)[0]
    b = run_controllers(sc, str(fmi3_me_fmu), ("ga-dsta",), nominal="full", reference="causal",
                        mapping=MAPPINGS / "own_fmu_model_exchange.toml")[0]
    for k in METRICS:
        assert getattr(b.metrics, k) == pytest.approx(getattr(a.metrics, k), rel=1e-12)


# -- thrusters in rpm, velocities from positions --------------------------------------------------------
def test_rpm_thruster_mapping_reproduces_the_builtin_allocation(tmp_path):
    sc = write_short_scenario(tmp_path, duration=2.0)
    a = run_controllers(sc, "actuated", ("dsmr",), nominal="full", reference="causal")[0]
    b = run_controllers(sc, "actuated", ("dsmr",), nominal="full", reference="causal",
                        mapping=MAPPINGS / "actuated_rpm.toml")[0]
    for c in ("u", "v", "r", "x", "y", "psi"):
        np.testing.assert_allclose(b.series[c], a.series[c], rtol=1e-12, atol=1e-12)


def test_velocity_estimate_from_positions(own_fmu):
    """Second-order backward difference of the NED pose, rotated to BODY (docs/plant_mapping.md).

    No lag; error (h^2/3) |d3 eta/dt3| (the norm is kept by the rotation), asserted with 50 %
    margin against the third differences of the true pose. The first step is a first-order
    difference: the mean velocity over [0, h], i.e. an error of (h/2) |nu_dot|.
    """
    h = 0.01
    true = FMUSlave(own_fmu, "plant")
    est = MappedPlant.from_files(own_fmu, MAPPINGS / "positions_only.toml")
    a, b = _drive(true, 250), _drive(est, 250)
    np.testing.assert_allclose(b[:, 3:], a[:, 3:], rtol=0, atol=1e-12)   # the pose itself is exact
    jerk = np.abs(np.diff(np.vstack([np.zeros(6), a])[:, 3:], 3, axis=0) / h**3).max(axis=0)
    bound = 1.5 * h**2 / 3 * jerk
    err = np.abs(a[2:, :3] - b[2:, :3]).max(axis=0)
    assert np.linalg.norm(err[:2]) <= np.linalg.norm(bound[:2]) and err[2] <= bound[2], (err, bound)
    assert err.max() < 1e-3
    nu_dot0 = (a[1, :3] - a[0, :3]) / h
    np.testing.assert_allclose(np.abs(b[0, :3] - a[0, :3]), h / 2 * np.abs(nu_dot0), rtol=0.05, atol=1e-9)
    true.terminate()
    est.terminate()


# -- worker processes ------------------------------------------------------------------------------------
def test_worker_process_gives_the_in_process_results(own_fmu):
    inproc = open_fmu_slave(own_fmu, "plant", out_of_process=False)
    worker = open_fmu_slave(own_fmu, "plant", out_of_process=True)
    assert isinstance(worker, ProcessSlave)
    assert [p.name for p in worker.inputs] == [p.name for p in inproc.inputs]
    np.testing.assert_array_equal(_drive(worker, 100), _drive(inproc, 100))
    # FMU states stay in the worker; the parent holds ids
    s = worker.get_state()
    y = list(worker.y)
    worker.step(1.0, 0.01)
    worker.set_state(s)
    assert list(worker.y) == y
    worker.free_state(s)
    with pytest.raises(FMUError, match="no variable named 'nope'"):
        worker.set_parameters({"nope": 1.0})
    worker.terminate()
    inproc.terminate()


def test_only_once_per_process_flag_selects_a_worker(sea_vessel_fmu, tmp_path):
    flagged = edit_fmu(sea_vessel_fmu, tmp_path / "Once.fmu", description=lambda xml: xml.replace(
        'canBeInstantiatedOnlyOncePerProcess="false"', 'canBeInstantiatedOnlyOncePerProcess="true"'))
    assert inspect_fmu(flagged).only_once("CS")
    slave = open_fmu_slave(flagged, "plant")
    assert isinstance(slave, ProcessSlave)
    slave.terminate()
    assert isinstance(open_fmu_slave(flagged, "plant", out_of_process=False), FMUSlave)


@pytest.mark.parametrize("fault,expected", [(1, r"fmi2DoStep returned Discard at t = 0\.5000 s: doStep discarded"),
                                            (2, r"fmi2DoStep returned Error at t = 0\.5000 s: doStep failed")])
def test_error_status_from_dostep_is_one_fmu_error(faulty_fmu, fault, expected):
    slave = open_fmu_slave(faulty_fmu, "plant", parameters={"fault": fault})
    u, y = _bound(slave)
    slave.start(0.0)
    with pytest.raises(FMUError, match=expected):
        for k in range(100):
            slave.step(k * 0.01, 0.01)
    slave.terminate()


def test_crashing_fmu_in_a_worker_is_an_error_not_a_dead_master(faulty_fmu, tmp_path):
    sc = write_short_scenario(tmp_path, duration=1.0)
    mapping = tmp_path / "faulty.toml"
    mapping.write_text('[fmu]\nout_of_process = true\n[parameters]\nfault = 3\n'
                       '[outputs]\nu = "u"\nv = "v"\nr = "r"\n[inputs]\ntau_X = "tau_X"\ntau_Y = "tau_Y"\ntau_N = "tau_N"\n')
    from controllers import make_controller
    plant = MappedPlant.from_files(faulty_fmu, mapping)
    loop = ClosedLoop(plant, make_controller("dsmr", T=0.01, name="ctrl"), load_scenario(sc))
    result = loop.run()
    assert result.failed and not result.diverged
    assert "worker process died during doStep at t = 0.5000 s (killed by signal SIGSEGV)" in result.message
    assert str(faulty_fmu) in result.message
    loop.close()


def test_pythonfmu_process_exit_in_a_worker(sea_vessel_fmu):
    slave = open_fmu_slave(sea_vessel_fmu, "plant", parameters={"fault": 2, "fault_time": 0.2}, out_of_process=True)
    _bound(slave)
    slave.start(0.0)
    with pytest.raises(FMUError, match=r"died during doStep at t = 0\.2000 s \(exit code 3\)"):
        for k in range(50):
            slave.step(k * 0.01, 0.01)
    with pytest.raises(FMUError, match="died"):      # and stays dead, with the same message
        slave.step(1.0, 0.01)
    slave.terminate()


def test_tune_and_analyze_take_a_mapped_fmu(sea_vessel_fmu, tmp_path):
    """`--plant PATH.fmu --mapping FILE` in tune (through LoopSpec) and analyze (linearize_plant)."""
    from cosim.cli.main import main
    from cosim.studies.analysis.linearize import linearize_plant
    sc = write_short_scenario(tmp_path, duration=0.3)
    code = main(["tune", str(sc), "--controller", "dsmr", "--plant", str(sea_vessel_fmu), "--mapping",
                 str(MAPPINGS / "sea_vessel.toml"), "--nominal", "full", "--population", "4", "--generations", "1",
                 "--workers", "1", "--quiet", "--out", str(tmp_path / "tune")])
    assert code == 0 and (tmp_path / "tune" / "gains.toml").is_file()
    ext = linearize_plant(str(sea_vessel_fmu), (1.0, 0.0, 0.0), mapping=MAPPINGS / "sea_vessel.toml")
    ref = linearize_plant("nonlinear", (1.0, 0.0, 0.0))
    np.testing.assert_allclose(ext.tau0, ref.tau0, atol=1e-9)
    np.testing.assert_allclose(ext.discrete.A, ref.discrete.A, atol=1e-8)
    np.testing.assert_allclose(ext.discrete.B, ref.discrete.B, rtol=1e-8, atol=1e-12)
