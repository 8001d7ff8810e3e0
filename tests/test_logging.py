"""--log-level and --fmi-logging: what reaches stderr, in this process and in worker processes."""
from __future__ import annotations

import logging
import os
from dataclasses import dataclass

import pytest

from cosim.cli.main import main
from cosim.parallel import Job, LocalExecutor

FAULTY_MAP = '''[parameters]
fault = 2
[outputs]
u = "u"
v = "v"
r = "r"
[inputs]
tau_X = "tau_X"
tau_Y = "tau_Y"
tau_N = "tau_N"
'''


@pytest.fixture(autouse=True)
def _restore_logging():
    yield
    from cosim.fmi.instance import FMILogging, set_fmi_logging
    set_fmi_logging(FMILogging())
    os.environ.pop("VESSEL_COSIM_LOG", None)
    for name in ("cosim", "cosim.fmi"):
        logging.getLogger(name).setLevel(logging.NOTSET)


@pytest.mark.parametrize("flag", [[], ["--fmi-logging"]])
def test_fmi_logging_shows_the_fmus_own_messages(faulty_fmu, tmp_path, capsys, flag):
    m = tmp_path / "faulty.toml"
    m.write_text(FAULTY_MAP)
    assert main(["check-fmu", str(faulty_fmu), "--mapping", str(m), "--in-process", *flag]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    final = [line for line in err if line.startswith("vessel-cosim: error: ") and str(faulty_fmu) in line]
    assert len(final) == 1 and "doStep failed: simulated fault" in final[0]
    fmu_lines = [line for line in err if line not in final]
    if flag:       # the FMU's own logger call, as its own line, before the error it explains
        assert any("doStep failed: simulated fault" in line for line in fmu_lines), err
    else:
        assert fmu_lines == []


@dataclass(frozen=True)
class LogJob(Job):
    """Logs one message per task in the worker, at INFO on a ``cosim.fmi`` logger."""

    def setup(self):
        return None

    def run(self, ctx, task):
        logging.getLogger("cosim.fmi.worker").info(f"message {task} from pid {os.getpid()}")
        return task


def test_workers_show_what_the_command_asked_for(capfd):
    from cosim.core import logs
    logs.configure("warning", verbose=("cosim.fmi",))        # what --fmi-logging does
    with LocalExecutor(2) as ex:
        assert ex.map(LogJob(), [1, 2, 3]) == [1, 2, 3]
    err = capfd.readouterr().err
    assert all(f"vessel-cosim: info: message {k} from pid" in err for k in (1, 2, 3)), err
    assert str(os.getpid()) not in err                         # they came from the workers
    logs.configure("warning")
    with LocalExecutor(2) as ex:
        ex.map(LogJob(), [4])
    assert "message 4" not in capfd.readouterr().err


def test_log_level_names_agree():
    from cosim.cli.options import LOG_LEVELS
    from cosim.core.logs import LEVELS
    assert LOG_LEVELS == LEVELS


@pytest.mark.parametrize("fmi_version", [2, 3])
def test_each_instance_gets_its_own_fmus_messages(fmi_version):
    """Several instances of one FMU in a process (a lockstep batch has hundreds): an FMU's
    message reaches the instance that logged it, so that its FMUError ends with it. (fmpy's
    FMI 2.0 logger proxy keeps one Python logger per process; cosim.fmi.instance names the
    instance in componentEnvironment.)"""
    import ctypes

    from cosim.core.errors import FMUError
    from cosim.fmi.cs_slave import FMUSlave
    from cosim.vessel.plants import plant_fmu
    path = plant_fmu("nonlinear", fmi_version=fmi_version)
    slaves = []
    for i in range(3):
        s = FMUSlave(path, name=f"plant{i}")
        u, y = (ctypes.c_double * len(s.inputs))(), (ctypes.c_double * len(s.outputs))()
        s.bind(u, y)
        s.write_starts()
        s.start(0.0)
        slaves.append((s, u, y))
    try:
        for i, (s, u, _y) in enumerate(slaves):
            u[0] = 1e308                        # tau_X: the state overflows, the FMU says so
            with pytest.raises(FMUError, match=rf"doStep from t = {i} s over 0.01 s: state u became non-finite"):
                s.step(float(i), 0.01)
            assert [x.last_log is not None for x, _, _ in slaves] == [j <= i for j in range(3)]
    finally:
        for s, _u, _y in slaves:
            s.terminate()
