"""Structured errors: the facts of a failure are fields, set where they are known, kept across processes."""
from __future__ import annotations

import math
import pickle

import numpy as np
import pytest
from pyslaves import Clock, Integrator

from cosim.core.errors import DivergenceError, FMUError, SimulationTerminated
from cosim.core.master import Master
from cosim.fmi.importer import open_fmu_slave


def test_fmu_error_from_a_refused_step_has_its_fields_and_the_partial_record(faulty_fmu):
    m = Master(0.01)
    m.add(open_fmu_slave(faulty_fmu, "plant", parameters={"fault": 2, "fault_time": 0.25}))
    with pytest.raises(FMUError) as info:
        m.run(1.0)
    e = info.value
    assert (e.function, e.status, e.path) == ("fmi2DoStep", 3, str(faulty_fmu))
    assert e.time == pytest.approx(0.25) and e.step_index == 25
    assert e.log == "doStep failed: simulated fault" and str(e).endswith(": doStep failed: simulated fault")
    # the record up to t_k, the start of the refused step
    assert e.partial is not None and len(e.partial.data) == 26
    assert e.partial.time[-1] == pytest.approx(0.25)
    m.terminate()


def test_divergence_error_fields():
    m = Master(0.01)
    m.add(Clock("clk", nan_from=0.37))
    with pytest.raises(DivergenceError) as info:
        m.run(1.0)
    e = info.value
    assert (e.slave, e.signal, e.reason, e.step_index) == ("clk", "t", "non-finite", 37)
    assert e.time == pytest.approx(0.37) and math.isnan(e.value)
    assert e.fields()["partial"] is e.partial


@pytest.mark.parametrize("err", [
    FMUError.call_failed("a.fmu", "fmi3DoStep", 2, 1.5, "too stiff"),
    DivergenceError("plant", "u", 2.0, float("inf"), step_index=200),
    SimulationTerminated("plant", 3.25, "terminateSimulation", path="b.fmu", step_index=325),
])
def test_errors_survive_pickling_with_their_fields(err):
    back = pickle.loads(pickle.dumps(err))
    assert type(back) is type(err) and str(back) == str(err)
    assert back.fields() == err.fields()


def test_error_from_a_worker_process_keeps_its_fields(faulty_fmu):
    m = Master(0.01)
    m.add(open_fmu_slave(faulty_fmu, "plant", parameters={"fault": 1, "fault_time": 0.1}, out_of_process=True))
    try:
        with pytest.raises(FMUError) as info:
            m.run(0.5)
        e = info.value
        assert (e.function, e.status, e.log, e.step_index) == ("fmi2DoStep", 2, "doStep discarded: simulated fault", 10)
        assert e.time == pytest.approx(0.1)
    finally:
        m.terminate()


def test_a_slave_error_outside_a_run_has_no_step_index(faulty_fmu):
    import ctypes
    s = open_fmu_slave(faulty_fmu, "plant", parameters={"fault": 2, "fault_time": 0.0})
    s.bind((ctypes.c_double * len(s.inputs))(), (ctypes.c_double * len(s.outputs))())
    s.start(0.0)
    with pytest.raises(FMUError) as info:
        s.step(0.0, 0.01)
    assert info.value.step_index is None and info.value.partial is None and info.value.time == 0.0
    s.terminate()


def test_closed_loop_reports_the_failure_time_from_the_field(faulty_fmu, tmp_path):
    from external_fmus import write_short_scenario

    from controllers import make_controller
    from cosim.loop.closed_loop import ClosedLoop
    from cosim.vessel.mapping import MappedPlant
    from cosim.vessel.scenario import load_scenario
    sc = write_short_scenario(tmp_path, duration=1.0)
    mapping = tmp_path / "faulty.toml"
    mapping.write_text('[parameters]\nfault = 2\nfault_time = 0.3\n'
                       '[outputs]\nu = "u"\nv = "v"\nr = "r"\n[inputs]\ntau_X = "tau_X"\ntau_Y = "tau_Y"\ntau_N = "tau_N"\n')
    loop = ClosedLoop(MappedPlant.from_files(faulty_fmu, mapping), make_controller("dsmr", T=0.01, name="ctrl"),
                      load_scenario(sc))
    r = loop.run()
    loop.close()
    assert r.failed and r.diverged_at == pytest.approx(0.3)


def test_record_grows_in_chunks_and_a_huge_record_is_refused_up_front(monkeypatch):
    from cosim.core import record
    from cosim.core.errors import RecordTooLarge
    monkeypatch.setattr(record, "CHUNK_BYTES", 8 * 64)          # 64 rows of one column per chunk
    m = Master(0.01)
    m.add(Integrator("plant", x0=1.0))
    res = m.run(10.0)                                            # 1001 rows: 16 chunks
    np.testing.assert_array_equal(res.time, np.arange(1001) * 0.01)
    assert (res["plant.x"] == 1.0).all()
    monkeypatch.setattr(record, "_physical_memory", lambda: 1e6)
    with pytest.raises(RecordTooLarge, match=r"record of this run \(1000001 samples x 1 signals, about 7\.6 MB\)"):
        m.run(10000.0)
