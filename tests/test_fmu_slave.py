"""FMUSlave: the per-step path against fmpy, feedthrough from ModelStructure, and bad input."""
from __future__ import annotations

import ctypes
import shutil
import zipfile

import numpy as np
import pytest

from cosim.cli.main import main
from cosim.core.errors import ConnectionError_, FMUError
from cosim.core.master import Master
from cosim.core.sources import TableSource
from cosim.fmi.cs_slave import FMUSlave
from cosim.vessel.plants import plant_fmu

T = 0.01


@pytest.fixture(scope="module")
def f2_path():
    return plant_fmu("nonlinear")


def _bound(slave):
    u = (ctypes.c_double * len(slave.inputs))()
    y = (ctypes.c_double * len(slave.outputs))()
    slave.bind(u, y)
    return u, y


@pytest.mark.parametrize("fmi", [2, 3])
def test_ports_units_and_feedthrough_come_from_the_model_description(fmi):
    s = FMUSlave(plant_fmu("nonlinear", fmi_version=fmi))
    assert [p.name for p in s.outputs][:6] == ["u", "v", "r", "x", "y", "psi"]
    units = {p.name: p.unit for p in s.inputs + s.outputs}
    assert units["u"] == "m/s" and units["r"] == "rad/s" and units["tau_N"] in ("N.m", "N m", "Nm")
    # the plant's outputs are states: no direct feedthrough, so a controller may read them first
    assert not s.has_feedthrough
    s.terminate()


@pytest.mark.parametrize("fmi", [2, 3])
def test_master_steps_an_fmu_like_fmpy_steps_it(fmi):
    """Our cffi hot path against fmpy's own FMU2Slave/FMU3Slave stepping the same FMU."""
    import fmpy
    path = plant_fmu("nonlinear", fmi_version=fmi)
    n = 300
    t = np.arange(n + 1) * T
    inp = {"tau_X": 150 * np.sin(0.7 * t) + 50, "tau_Y": 20 * np.cos(0.5 * t), "tau_N": 5 * np.sin(t)}
    m = Master(T)
    m.add(FMUSlave(path, "plant"))
    m.add(TableSource("inp", inp, T))
    m.connect_all("inp", "plant", list(inp))
    ours = m.run(n * T)
    m.terminate()

    md = fmpy.read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    cls = fmpy.fmi2.FMU2Slave if fmi == 2 else fmpy.fmi3.FMU3Slave
    unz = fmpy.extract(str(path))
    fmu = cls(guid=md.guid, unzipDirectory=unz, modelIdentifier=md.coSimulation.modelIdentifier)
    fmu.instantiate()
    if fmi == 2:
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        get, set_ = fmu.getReal, fmu.setReal
    else:
        fmu.enterInitializationMode(startTime=0.0)
        fmu.exitInitializationMode()
        get, set_ = fmu.getFloat64, fmu.setFloat64
    u = [get([vr["u"]])[0]]
    for k in range(n):
        set_([vr[c] for c in inp], [float(inp[c][k]) for c in inp])
        fmu.doStep(currentCommunicationPoint=k * T, communicationStepSize=T)
        u.append(get([vr["u"]])[0])
    fmu.terminate()
    fmu.freeInstance()
    shutil.rmtree(unz, ignore_errors=True)
    np.testing.assert_array_equal(ours["plant.u"], np.array(u))


def test_state_get_set_round_trip(f2_path):
    s = FMUSlave(f2_path)
    u, y = _bound(s)
    s.start(0.0)
    u[0] = 300.0
    for k in range(20):
        s.step(k * T, T)
    state = s.get_state()
    after = []
    for k in range(20, 40):
        s.step(k * T, T)
        after.append(list(y))
    s.set_state(state)
    again = []
    for k in range(20, 40):
        s.step(k * T, T)
        again.append(list(y))
    s.free_state(state)
    s.terminate()
    assert after == again


def test_parameters_are_applied_at_start(f2_path):
    s = FMUSlave(f2_path, parameters={"u0": 1.5, "psi0": 0.3})
    _, y = _bound(s)
    s.start(0.0)
    assert y[0] == 1.5 and y[5] == pytest.approx(0.3)
    s.terminate()


# -- bad input: one clear line naming the file or variable -------------------------------------------
def test_missing_fmu(tmp_path):
    with pytest.raises(FMUError, match=r"nope\.fmu: no such FMU file"):
        FMUSlave(tmp_path / "nope.fmu")


def test_corrupt_fmu(tmp_path):
    bad = tmp_path / "corrupt.fmu"
    bad.write_bytes(b"this is not a zip file")
    with pytest.raises(FMUError, match=r"corrupt\.fmu: not a readable FMU"):
        FMUSlave(bad)


def test_fmu_without_a_binary_for_this_platform(tmp_path, f2_path):
    stripped = tmp_path / "nobinary.fmu"
    with zipfile.ZipFile(f2_path) as zin, zipfile.ZipFile(stripped, "w") as zout:
        for item in zin.infolist():
            if not item.filename.startswith("binaries/"):
                zout.writestr(item, zin.read(item.filename))
    with pytest.raises(FMUError, match=r"nobinary\.fmu: no binary for this platform"):
        FMUSlave(stripped)


def test_unknown_parameter_is_named(f2_path):
    with pytest.raises(FMUError, match="no variable named 'mass'"):
        FMUSlave(f2_path, parameters={"mass": 100.0})


def test_unknown_variable_in_a_connection_is_named(f2_path):
    m = Master(T)
    m.add(FMUSlave(f2_path, "plant"))
    m.add(TableSource("inp", {"tau_Z": np.zeros(11)}, T))
    m.connect("inp.tau_Z", "plant.tau_Z")
    with pytest.raises(ConnectionError_, match="slave 'plant' has no input 'tau_Z'"):
        m.run(0.1)
    m.terminate()


def test_a_step_the_fmu_cannot_take_names_the_file_and_time(f2_path):
    m = Master(T)
    m.add(FMUSlave(f2_path, "plant"))
    # a finite but absurd force: the state overflows inside the step and the FMU refuses it
    m.add(TableSource("inp", {"tau_X": np.r_[np.zeros(5), np.full(6, 1e308)]}, T))
    m.connect("inp.tau_X", "plant.tau_X")
    with pytest.raises(FMUError, match=r"vessel_nonlinear\.fmu: fmi2DoStep returned Error at t = 0\.0500 s"):
        m.run(0.1)
    m.terminate()


@pytest.mark.parametrize("plant_arg, expected", [
    ("missing.fmu", "missing.fmu"),
    ("corrupt.fmu", "corrupt.fmu: not a readable FMU"),
])
def test_cli_reports_bad_fmus_in_one_line_with_exit_code_2(tmp_path, capsys, plant_arg, expected):
    (tmp_path / "corrupt.fmu").write_bytes(b"PK\x03\x04 broken")
    code = main(["run", "paper_s1", "--plant", str(tmp_path / plant_arg), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and expected in err[0] and "Traceback" not in err[0]
    assert not (tmp_path / "out" / "metrics.csv").exists()
