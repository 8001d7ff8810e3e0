"""Our closed loop as SSP and OSP files, run by libcosim and by ``simulate``; a component replaced.

The loop: Scenario 1 (40 s) on the F2 plant FMU with DSTA, nominal ``full``, reference
``causal``, TDE order 0 (the configuration that stays stable under a Jacobi master, see
docs/independent_master.md). libcosim's fixed-step algorithm on the exported file is the
independent truth for ``simulate --algorithm jacobi`` on the same file; the project's own Python
loop (``run``) is the truth for Gauss-Seidel and for a replaced controller.
"""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

pytest.importorskip("libcosimpy")
pytest.importorskip("pythonfmu")

from cosim.cli.main import main  # noqa: E402

pytestmark = pytest.mark.slow

DATA = Path(__file__).resolve().parent / "data" / "systems"
OPTIONS = ["--nominal", "full", "--reference", "causal", "--tde", "0"]
NU = ["plant.u", "plant.v", "plant.r"]
TAU = ["ctrl.tau_X", "ctrl.tau_Y", "ctrl.tau_N"]


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    d = tmp_path_factory.mktemp("export")
    ssp, osp = d / "loop.ssp", d / "loop_osp"
    assert main(["export-system", "paper_s1", "--plant", "nonlinear", "--controller", "dsta", *OPTIONS,
                 "--out", str(ssp)]) == 0
    assert main(["export-system", "paper_s1", "--plant", "nonlinear", "--controller", "dsta", *OPTIONS,
                 "--format", "osp", "--out", str(osp)]) == 0
    return ssp, osp / "OspSystemStructure.xml", d


def _simulate(system, out, *extra) -> pd.DataFrame:
    assert main(["simulate", str(system), *extra, "--out", str(out)]) == 0
    return pd.read_csv(out / "results.csv", index_col="time")


def _agree(a, b, rtol=1e-9):
    a, b = np.asarray(a, float), np.asarray(b, float)
    np.testing.assert_allclose(a, b, rtol=rtol, atol=rtol * np.max(np.abs(b)))


@pytest.mark.parametrize("fmt", ["ssp", "osp"])
def test_exported_loop_runs_the_same_in_libcosim_and_in_simulate_jacobi(exported, fmt):
    from cosim.studies.systems.libcosim import run_file
    ssp, osp, d = exported
    system = ssp if fmt == "ssp" else osp
    lc, rec = run_file(system, NU + TAU, 40.0, 0.01, osp=fmt == "osp", feedthrough=TAU)
    assert rec.done == 4000 and not rec.message
    ours = _simulate(system, d / f"jacobi_{fmt}", "--algorithm", "jacobi")
    assert len(ours) == len(lc) == 4001
    for c in NU + TAU:
        _agree(ours[c].to_numpy(), lc[c].to_numpy())
    assert np.max(np.abs(ours["plant.u"])) > 5.0         # a run that did something


def test_the_exported_files_say_what_the_loop_is(exported):
    from cosim.system import read_system
    ssp, osp, _ = exported
    for path in (ssp, osp):
        desc = read_system(path)
        try:
            assert set(desc.components) == {"plant", "ctrl", "ref"}
            assert (desc.step_size, desc.stop_time, desc.start_time) == (0.01, 40.0, 0.0)
            ctrl = {p.name: p.value for p in desc.components["ctrl"].parameters}
            assert ctrl["K_p_u"] == 0.4 and ctrl["nominal"] == "full" and ctrl["tde_order"] == 0
            assert len(desc.connections) == 12                # 6 references, u v r, tau
        finally:
            desc.close()
    # the OSP export joins plant and controller through variable groups
    text = osp.read_text()
    assert text.count("<VariableGroupConnection>") == 4 and "<VariableConnection>" not in text


def test_gauss_seidel_run_of_the_export_is_the_python_loop(exported):
    from cosim.loop.closed_loop import run_closed_loop
    ssp, _, d = exported
    ours = _simulate(ssp, d / "gs", "--record", ",".join(NU + TAU))
    assert list(ours.columns) == NU + TAU
    py = run_closed_loop("paper_s1", "nonlinear", "dsta", nominal="full", reference="causal", tde_order=0)
    for c in NU + TAU:
        assert (ours[c].to_numpy() == py.series[c.split(".")[1]].to_numpy()).all(), c
    meta = json.loads((d / "gs" / "results.json").read_text())
    assert meta["units"]["plant.u"] == "m/s" and meta["units"]["ctrl.tau_N"] == "N.m"
    assert meta["algorithm"] == "gauss-seidel" and meta["samples"] == 4001


@pytest.fixture(scope="module")
def dp_loop(tmp_path_factory, own_fmu):
    from external_fmus import build_vendor_dp

    from cosim.export import export_scenario_sources
    d = tmp_path_factory.mktemp("dp") / "dp_loop"
    shutil.copytree(DATA / "dp_loop", d)
    res = d / "resources"
    res.mkdir()
    shutil.copy2(own_fmu, res / "vessel_nonlinear.fmu")
    export_scenario_sources("paper_s1", res)
    build_vendor_dp(res)
    return d


def test_a_controller_swapped_for_dsta_reproduces_the_run_commands_metrics(dp_loop, tmp_path):
    out_run, out_sys = tmp_path / "run", tmp_path / "sys"
    assert main(["run", "paper_s1", "--plant", "nonlinear", "--controllers", "dsta", "--nominal", "full",
                 "--reference", "causal", "--no-figures", "--out", str(out_run)]) == 0
    expected = pd.read_csv(out_run / "metrics.csv").iloc[0]
    data = _simulate(dp_loop, out_sys, "--replace", "dp=dsta", "--ports", str(dp_loop / "dsta_ports.toml"),
                     "--nominal", "full", "--reference", "causal")
    from cosim.loop.closed_loop import series_metrics
    from cosim.vessel.metrics import METRIC_COLUMNS
    # the run command's series, built from the system's columns, and its metrics function
    series = pd.DataFrame({**{f"e_{v}": data[f"guidance.{r}"] - data[f"vessel.{v}"]
                              for r, v in (("u_d", "u"), ("v_d", "v"), ("r_d", "r"))},
                           **{t: data[f"dp.{t}"] for t in ("tau_X", "tau_Y", "tau_N")}})
    got = series_metrics(series, 4000, 0.01).as_dict()
    assert not expected["diverged"]
    for c in METRIC_COLUMNS:
        assert got[c] == expected[c], c
    meta = json.loads((out_sys / "results.json").read_text())
    assert meta["replaced"] == [{"component": "dp", "controller": "dsta"}]


def test_ports_that_leave_a_connection_dangling_are_refused(dp_loop, tmp_path, capsys):
    ports = tmp_path / "ports.toml"
    text = (dp_loop / "dsta_ports.toml").read_text().replace('tau_N = "moment_yaw_kNm"\n', "")
    ports.write_text(text)
    code = main(["simulate", str(dp_loop), "--replace", "dp=dsta", "--ports", str(ports), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1
    assert "no output port takes over connector dp.moment_yaw_kNm" in err and str(ports) in err


from cosim.core.slave import Port, Slave  # noqa: E402


class _SurgeError(Slave):
    """A Python slave a script adds to a loaded system: e = u_d - u (direct feedthrough)."""

    def __init__(self):
        self.name = "monitor"
        self.inputs = (Port("u_d", unit="m/s"), Port("u", unit="m/s"))
        self.outputs = (Port("e", unit="m/s"),)
        self.feedthrough = {"e": ("u_d", "u")}

    def start(self, start_time):
        self.y[0] = self.u[0] - self.u[1]

    def step(self, t, dt):
        self.y[0] = self.u[0] - self.u[1]


def test_the_python_api_swaps_a_component_adds_a_slave_and_gives_the_command_lines_result(dp_loop, tmp_path):
    """load_system + replace_with_controller + add/connect a Python slave, in a script: the same
    tau as ``simulate --replace`` to the last bit, and the added slave sees the loop's signals."""
    from cosim.studies.systems.replace import replace_with_controller
    from cosim.system import load_system
    cli = _simulate(dp_loop, tmp_path / "cli", "--replace", "dp=dsta", "--ports", str(dp_loop / "dsta_ports.toml"),
                    "--nominal", "full", "--reference", "causal")
    m = load_system(dp_loop)
    replace_with_controller(m, "dp", "dsta", dp_loop / "dsta_ports.toml", nominal="full", reference="causal")
    m.add(_SurgeError())
    m.connect("guidance.u_d", "monitor.u_d")
    m.connect("vessel.u", "monitor.u")
    try:
        res = m.run(record=["dp.tau_X", "dp.tau_Y", "dp.tau_N", "vessel.u", "guidance.u_d", "monitor.e"])
    finally:
        m.terminate()
    data = res.data
    for c in ("dp.tau_X", "dp.tau_Y", "dp.tau_N", "vessel.u"):
        np.testing.assert_array_equal(data[c].to_numpy(), cli[c].to_numpy(), err_msg=c)
    # the added slave: e = u_d - u in SI (the reference FMU's u_d is m/s) at every sample; the
    # last row holds feedthrough outputs from the last step (the master's recording convention)
    e, want = data["monitor.e"].to_numpy(), (data["guidance.u_d"] - data["vessel.u"]).to_numpy()
    np.testing.assert_allclose(e[:-1], want[:-1], rtol=0, atol=1e-15)
    assert e[-1] == e[-2]
    assert np.max(np.abs(data["monitor.e"])) > 0.01      # the loop moved: not a trivially zero error
