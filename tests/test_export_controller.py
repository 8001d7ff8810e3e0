"""Controllers exported as FMI 2.0 co-simulation FMUs (PythonFMU) against the Python controllers."""
from __future__ import annotations

import ctypes
import dataclasses
import json
import subprocess
import sys
import textwrap
import zipfile

import numpy as np
import pytest

pytest.importorskip("pythonfmu")

from controllers import DSTAGains, make_controller, save_gains
from cosim.cli.main import main
from cosim.core.errors import ConfigError
from cosim.export import CONTROLLER_SCRIPT, bundled_modules, export_controller
from cosim.fmi.cs_slave import FMUSlave, read_description
from cosim.loop.closed_loop import ClosedLoop, make_plant
from cosim.vessel.nominal import NominalModel, builtin_nominal
from cosim.vessel.scenario import load_scenario

SIGNALS = ["u", "v", "r", "x", "y", "psi", "tau_X", "tau_Y", "tau_N"]
INPUTS = ["u_d", "v_d", "r_d", "u_d_next", "v_d_next", "r_d_next", "u", "v", "r"]


@pytest.fixture(scope="module")
def short_s1():
    """The first 3 s of Scenario 1 (300 samples: ramps and the r_d step are in it)."""
    return dataclasses.replace(load_scenario("paper_s1"), duration=3.0)


@pytest.fixture(scope="module")
def dsta_fmu(tmp_path_factory):
    return export_controller("dsta", tmp_path_factory.mktemp("fmu") / "dsta.fmu",
                             nominal="full", reference="causal")


def run_loop(controller, scenario, **kw):
    with ClosedLoop(make_plant("nonlinear"), controller, scenario, **kw) as loop:
        return loop.run()


# -- the modelDescription ------------------------------------------------------------------
@pytest.mark.parametrize("spec, n_gains", [("dsta", 15), ("dsmr", 9)])
def test_interface_is_the_controller_slaves_ports(tmp_path, spec, n_gains):
    fmu = export_controller(spec, tmp_path / f"{spec}.fmu")
    md = read_description(fmu)
    ctrl = make_controller(spec)
    by = lambda c: [v for v in md.modelVariables if v.causality == c]  # noqa: E731
    assert [(v.name, v.unit) for v in by("input")] == [(p.name, p.unit) for p in ctrl.inputs]
    assert [(v.name, v.unit) for v in by("output")] == [(p.name, p.unit) for p in ctrl.outputs]
    params = {v.name: v for v in by("parameter")}
    gains = [n for n in params if n not in ("T", "nominal", "tde_order", "reference", "tde_input")]
    assert params["tde_input"].start == "commanded"
    assert gains == list(type(ctrl.gains).GENE_NAMES) and len(gains) == n_gains
    assert [float(params[g].start) for g in gains] == ctrl.gains.to_vector().tolist()
    assert all(params[g].variability == "fixed" for g in gains)
    # explicit direct feedthrough of every output from every input
    for u in md.outputs:
        assert [d.name for d in u.dependencies] == INPUTS
    assert FMUSlave(fmu, name="ctrl").feedthrough == {p.name: tuple(INPUTS) for p in ctrl.outputs}


def test_the_delivered_tde_exports_with_its_inputs(tmp_path):
    # the delivered force: three more inputs, no direct feedthrough from them; inside, the TDE takes
    # the trapezoidal mean of the samples (a plant FMU's output), as the closed loop does for F3
    fmu = export_controller("dsmr", tmp_path / "d.fmu", nominal="full", tde_input="delivered")
    md = read_description(fmu)
    names = [v.name for v in md.modelVariables if v.causality == "input"]
    assert names == INPUTS + ["tau_X_delivered", "tau_Y_delivered", "tau_N_delivered"]
    for u in md.outputs:
        assert [d.name for d in u.dependencies] == INPUTS
    slave = FMUSlave(fmu, name="ctrl")
    ref = make_controller("dsmr", nominal="full", tde_input="delivered")
    ref.configure("delivered", delivered_mean=True)
    u, y = (ctypes.c_double * 12)(), (ctypes.c_double * 3)()
    ru, ry = (ctypes.c_double * 12)(), (ctypes.c_double * 3)()
    slave.bind(u, y)
    ref.bind(ru, ry)
    slave.start(0.0)
    ref.start(0.0)
    rng = np.random.default_rng(5)
    for k in range(20):
        row = rng.normal(0, 1, 12) * ([0.5] * 9 + [200.0] * 3)
        u[:] = row.tolist()
        ru[:] = row.tolist()
        slave.step(k * 0.01, 0.01)
        ref.step(k * 0.01, 0.01)
        assert list(y) == list(ry)
    slave.terminate()


def test_fmpy_validation_is_clean(dsta_fmu):
    from fmpy.validation import validate_fmu
    assert validate_fmu(str(dsta_fmu)) == []


def test_options_and_exact_gains_travel_from_a_gains_file(tmp_path):
    # 17 significant digits: PythonFMU's own %.16g start values would not round-trip them
    gains = DSTAGains(K_p=(0.1234567890123456789, 0.2, 0.3), K_1=(0.5, 0.5, 0.5),
                      K_2=(0.3, 0.3, 0.3), Omega_1=(0.02, 0.02, 0.02), Omega_2=(0.02, 0.02, 0.01))
    path = save_gains(tmp_path / "tuned.toml", "dsta", gains,
                      {"nominal": "full", "tde_order": 1, "reference": "causal"})
    md = read_description(export_controller(path, tmp_path / "tuned.fmu", step=0.02))
    start = {v.name: v.start for v in md.modelVariables if v.causality == "parameter"}
    assert float(start["K_p_u"]) == gains.K_p[0]
    assert (start["nominal"], int(start["tde_order"]), start["reference"], float(start["T"])) == \
        ("full", 1, "causal", 0.02)
    assert "tuned" in md.description


def test_bundle_holds_the_controllers_package_and_only_the_cosim_modules_it_imports(dsta_fmu):
    names = set(zipfile.ZipFile(dsta_fmu).namelist())
    assert {"resources/controller_fmu.py", "resources/controller_gains.toml",
            "resources/controllers/dsta.py", "resources/controllers/tde.py",
            "resources/cosim/core/slave.py", "resources/cosim/vessel/model.py"} <= names
    assert not any(n.startswith(("resources/cosim/master", "resources/cosim/fmu_slave",
                                 "resources/cosim/closed_loop")) for n in names)
    rel = {p.name for p in bundled_modules(CONTROLLER_SCRIPT)}
    assert "master.py" not in rel and "dsmr.py" in rel


# -- the same trajectories as the Python controller ------------------------------------------
@pytest.mark.parametrize("spec, options", [
    ("dsta", dict(nominal="full", reference="causal")),          # full A, B kernel, TDE order 2
    ("ga-dsta", dict(nominal="full", reference="preview", tde_order=1)),
    ("dsmr", dict(nominal="full", reference="causal", tde_order=0)),
    ("dsta", dict(nominal="paper", reference="preview")),        # diagonal kernel (diverges on F2)
    # a design model that is none of the built-in ones travels inside the FMU
    ("dsta", dict(design=NominalModel(tuple(tuple(1.1 * x for x in r) for r in builtin_nominal("full").M_hat),
                                      builtin_nominal("full").D_hat, "scaled"), reference="causal")),
])
def test_fmu_in_our_master_reproduces_the_python_controller(tmp_path, short_s1, spec, options):
    fmu = export_controller(spec, tmp_path / "ctrl.fmu", step=short_s1.step, **options)
    ref = run_loop(make_controller(spec, T=short_s1.step, **options), short_s1)
    got = run_loop(FMUSlave(fmu, name="ctrl"), short_s1)
    assert (got.diverged, got.diverged_at) == (ref.diverged, ref.diverged_at)
    assert got.series.shape == ref.series.shape
    diff = np.abs(got.series[SIGNALS].to_numpy() - ref.series[SIGNALS].to_numpy())
    assert np.nanmax(diff) <= 1e-12


def test_parameters_set_by_the_master_are_the_gains_used(dsta_fmu, short_s1):
    gains = DSTAGains(K_p=(0.3, 0.35, 0.4), K_1=(0.4, 0.5, 0.6), K_2=(0.3, 0.3, 0.3),
                      Omega_1=(0.02, 0.02, 0.02), Omega_2=(0.02, 0.02, 0.01))
    values = dict(zip(DSTAGains.GENE_NAMES, gains.to_vector()), tde_order=1)
    got = run_loop(FMUSlave(dsta_fmu, name="ctrl", parameters=values), short_s1)
    ref = run_loop(make_controller(gains, nominal="full", reference="causal", tde_order=1), short_s1)
    assert np.array_equal(got.series[SIGNALS].to_numpy(), ref.series[SIGNALS].to_numpy())


def test_a_second_run_restarts_the_controller(dsta_fmu, short_s1):
    with ClosedLoop(make_plant("nonlinear"), FMUSlave(dsta_fmu, name="ctrl"), short_s1) as loop:
        first, second = loop.run(), loop.run()
    assert np.array_equal(first.series.to_numpy(), second.series.to_numpy())


@pytest.mark.parametrize("parameters, why", [({"T": 0.02}, "Discard"), ({"nominal": "bogus"}, "Discard")])
def test_a_refused_configuration_fails_the_run_with_one_line(dsta_fmu, short_s1, parameters, why):
    # T = 0.02 s in a 0.01 s loop: the law's design step differs from the communication step
    result = run_loop(FMUSlave(dsta_fmu, name="ctrl", parameters=parameters), short_s1)
    assert result.failed and why in result.message and "\n" not in result.message


# -- the FMU outside this process's modules ---------------------------------------------------
def test_the_fmu_runs_on_its_bundled_modules_in_a_fresh_process(dsta_fmu):
    """fmpy alone in a new interpreter: the FMU imports its own copy of the packages."""
    script = textwrap.dedent(f"""
        import json, sys, fmpy
        res = fmpy.simulate_fmu({str(dsta_fmu)!r}, output_interval=0.01, stop_time=0.02,
                                start_values={{"u_d": 1.0, "r_d": 0.5}}, output=["tau_X", "tau_N"])
        print(json.dumps({{"tau_X": res["tau_X"].tolist(), "tau_N": res["tau_N"].tolist(),
                          "files": [sys.modules[m].__file__ for m in ("controllers", "cosim", "cosim.core.slave")]}}))
    """)
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60,
                         cwd=dsta_fmu.parent)
    assert out.returncode == 0, out.stderr
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert all("/resources/" in f for f in got["files"]), got["files"]
    # fmpy records after each doStep: row 1 is tau(0), computed from the inputs at t = 0
    ctrl = make_controller("dsta", nominal="full", reference="causal")
    u, y = (ctypes.c_double * 9)(), (ctypes.c_double * 3)()
    ctrl.bind(u, y)
    ctrl.start(0.0)
    u[0], u[2] = 1.0, 0.5
    ctrl.step(0.0, 0.01)
    assert got["tau_X"][0] == 0.0 and got["tau_X"][1] == y[0] and got["tau_N"][1] == y[2]


def test_export_after_loading_an_fmu_in_the_same_process(dsta_fmu, tmp_path):
    """Loading an FMU first imports its bundled PythonFMU (no binaries): export must still work."""
    script = textwrap.dedent(f"""
        import dataclasses, sys
        from cosim.loop.closed_loop import ClosedLoop, make_plant
        from cosim.fmi.cs_slave import FMUSlave
        from cosim.vessel.scenario import load_scenario
        sc = dataclasses.replace(load_scenario("paper_s1"), duration=0.2)
        def run(path):
            with ClosedLoop(make_plant("nonlinear"), FMUSlave(path, name="ctrl"), sc) as loop:
                return loop.run().series
        first = run({str(dsta_fmu)!r})
        assert "/resources/" in sys.modules["pythonfmu"].__file__
        from cosim.export import export_controller
        again = export_controller("dsta", {str(tmp_path / "again.fmu")!r}, nominal="full", reference="causal")
        assert run(again).equals(first)
        print("ok")
    """)
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60,
                         cwd=tmp_path)
    assert out.returncode == 0 and out.stdout.strip().endswith("ok"), out.stderr


# -- the command line --------------------------------------------------------------------------
def test_cli_writes_the_fmu(tmp_path, capsys):
    out = tmp_path / "sub" / "dsmr.fmu"
    assert main(["export-controller", "--controller", "dsmr", "--tde", "1", "--nominal", "full",
                 "--out", str(out)]) == 0
    assert out.is_file() and "9 gain parameters" in capsys.readouterr().out
    start = {v.name: v.start for v in read_description(out).modelVariables}
    assert (start["nominal"], int(start["tde_order"]), start["reference"]) == ("full", 1, "preview")


@pytest.mark.parametrize("argv, text", [
    (["--controller", "nope", "--out", "x.fmu"], "unknown controller 'nope'"),
    (["--controller", "dsta", "--out", "x.zip"], "must end in .fmu"),
    (["--controller", "dsta", "--step", "0", "--out", "x.fmu"], "--step"),
    (["--controller", "missing.toml", "--out", "x.fmu"], "gains file not found"),
])
def test_cli_errors_are_one_line(tmp_path, monkeypatch, capsys, argv, text):
    monkeypatch.chdir(tmp_path)
    assert main(["export-controller", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert text in err and len(err.splitlines()) == 1
    assert not (tmp_path / "x.fmu").exists()


def test_api_rejects_a_bad_step(tmp_path):
    with pytest.raises(ConfigError, match="sampling time"):
        export_controller("dsta", tmp_path / "x.fmu", step=float("nan"))


def test_ports_are_declared_with_the_pythonfmu_copy_the_model_derives_from():
    """A process can hold two copies of PythonFMU (an FMU's bundled one, imported from its
    resources, and the installed one, which later imports put back in sys.modules; seen in a test
    worker). register_real_ports declares a model's variables with its own copy's classes: with the
    copy sys.modules held, set_integer and set_real refused them (isinstance against the other
    copy), and the test vessels' fmi2SetInteger of substeps returned Fatal now and then in the
    suite. A fresh process: sys.modules is edited."""
    script = textwrap.dedent("""
        import sys
        from pythonfmu import Fmi2Slave
        from cosim.export.pythonfmu_ports import register_real_ports

        class Boat(Fmi2Slave):
            def __init__(self, **kw):
                super().__init__(**kw)
                register_real_ports(self, [("f", "force")], [("u", "speed")], [("m", 1.0, "mass")], substeps=4)

            def do_step(self, t, h):
                return True

        for name in [n for n in sys.modules if n == "pythonfmu" or n.startswith("pythonfmu.")]:
            del sys.modules[name]
        import pythonfmu
        assert pythonfmu.Fmi2Slave is not Fmi2Slave        # two copies now
        b = Boat(instance_name="b")
        vr = {v.name: v.value_reference for v in b.vars.values()}
        b.set_integer([vr["substeps"]], [3])
        b.set_real([vr["f"], vr["m"]], [2.0, 5.0])
        print(b.substeps, b.f, b.m, [v.name for v in b.vars.values() if v.causality.name == "output"])
    """)
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["3", "2.0", "5.0", "['u']"]
