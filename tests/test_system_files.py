"""Hand-written SSP system files (tests/data/systems): read, built and run, against libcosim.

``mixed_fleet/SystemStructure.ssd``: an autopilot in knots, deg/s and kN (PythonFMU, FMI 2.0,
step 0.05 s, parameters from an .ssv with a unit), our F2 vessel (FMI 3.0, inline parameters),
a linear twin (FMI 1.0, half the thrust through a LinearTransformation) and a shadow hull (FMI
2.0 model exchange, flagged once-per-process); every unit conversion left to the connections.
``mixed_fleet/libcosim.ssd`` is the same system for libcosim 0.10 (FMI 2.0 vessel, no model
exchange, conversions written as LinearTransformations): what libcosim computes from it is the
independent truth our Jacobi run of the first file must match.
"""
from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from cosim.fmi.process_slave import ProcessSlave
from cosim.system import SystemFileError, load_system, read_system

KNOT = 1852.0 / 3600.0


@pytest.fixture(scope="session")
def fleet_runs(fleet):
    """Our Jacobi and Gauss-Seidel runs of the fleet, our run of the libcosim file, and libcosim's."""
    from cosim.studies.systems.libcosim import run_file
    runs = {}
    for alg in ("jacobi", "gauss-seidel"):
        m = load_system(fleet, algorithm=alg)
        runs[alg] = m.run().data
        if alg == "jacobi":
            runs["kinds"] = {n: type(s).__name__ for n, s in m.slaves.items()}
            runs["multiples"] = dict(m.multiples)
        m.terminate()
    m = load_system(fleet / "libcosim.ssd", algorithm="jacobi")
    runs["ours-libcosim-file"] = m.run().data
    m.terminate()
    cols = [c for c in runs["ours-libcosim-file"].columns if not c.startswith("pilot.")] + \
        ["pilot.thrust_kN", "pilot.yaw_moment_kNm", "pilot.speed_error_kn"]
    runs["libcosim"], runs["libcosim-raw"] = run_file(
        fleet / "libcosim.ssd", cols, 5.0, 0.01,
        feedthrough=["pilot.thrust_kN", "pilot.yaw_moment_kNm", "pilot.speed_error_kn"])
    return runs


def _agree(a, b, rtol=1e-9):
    """|a - b| <= rtol * |b| pointwise, with a floor of rtol times the signal's peak (zero crossings)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    ok = ~np.isnan(b)
    peak = np.max(np.abs(b[ok]))
    np.testing.assert_allclose(a[ok], b[ok], rtol=rtol, atol=rtol * peak)


def test_the_file_is_read_as_written(fleet):
    desc = read_system(fleet)
    try:
        assert desc.format == "SSP 1.0" and desc.step_size == 0.01 and desc.stop_time == 5.0
        assert list(desc.components) == ["pilot", "hull", "twin", "shadow"]
        assert desc.components["pilot"].step_size == 0.05
        assert desc.components["shadow"].implementation == "me"
        assert [p.name for p in desc.components["pilot"].parameters] == ["speed_set_kn", "speed_gain", "yaw_gain"]
        assert desc.components["hull"].connectors["u"].unit.name == "m/s"
        twin = [c for c in desc.connections if c.b == ("twin", "tau_X")][0]
        assert (twin.factor, twin.offset) == (0.5, 0.0)
        assert any("ElementGeometry" in s for s in desc.ignored)      # skipped on purpose, and said so
    finally:
        desc.close()


def test_every_fmi_version_and_kind_becomes_its_slave(fleet_runs):
    assert fleet_runs["multiples"] == {"pilot": 5, "hull": 1, "twin": 1, "shadow": 1}
    # the once-per-process model-exchange FMU runs in a worker; the stage wraps nothing else
    assert fleet_runs["kinds"]["shadow"] == "ProcessSlave"
    assert fleet_runs["kinds"]["hull"] == fleet_runs["kinds"]["twin"] == "FMUSlave"


def test_parameters_and_unit_conversions_are_applied(fleet_runs):
    for alg in ("jacobi", "gauss-seidel"):
        d = fleet_runs[alg]
        assert d["hull.u"].iloc[0] == 0.5 and d["hull.r"].iloc[0] == 0.05          # inline set
        # the .ssv gives the set-point as 2.0577... m/s: the FMU gets 4 kn; the pilot reads the
        # vessel's 0.5 m/s as knots (SSP's conversion on the connection)
        assert d["pilot.speed_error_kn"].iloc[0] == pytest.approx(4.0 - 0.5 / KNOT, rel=1e-12)
        assert d["pilot.thrust_kN"].iloc[0] == pytest.approx(0.05 * (4.0 - 0.5 / KNOT), rel=1e-12)


def test_the_slow_component_holds_its_outputs_over_its_step(fleet_runs):
    thrust = fleet_runs["jacobi"]["pilot.thrust_kN"].to_numpy()[:500]
    blocks = thrust.reshape(-1, 5)
    assert np.all(blocks == blocks[:, :1])          # constant over each 0.05 s step ...
    assert len(np.unique(blocks[:, 0])) > 50        # ... and changing from one to the next


def test_jacobi_matches_libcosim_on_the_same_system(fleet_runs):
    lc, raw = fleet_runs["libcosim"], fleet_runs["libcosim-raw"]
    assert raw.done == 500 and not raw.message
    # libcosim samples the 0.05 s autopilot every fifth step only
    assert list(raw.samples["pilot.thrust_kN"][0][:4]) == [0, 5, 10, 15]
    for ours in ("jacobi", "ours-libcosim-file"):
        for c in lc.columns:
            _agree(fleet_runs[ours][c], lc[c])
    # the two files say the same thing: unit conversions and FMI 3.0 equal the explicit factors
    # and FMI 2.0 (to the last bits of the conversion factors)
    for c in lc.columns:
        _agree(fleet_runs["jacobi"][c], fleet_runs["ours-libcosim-file"][c], rtol=1e-12)


def test_the_linear_map_follows_the_unit_conversion(fleet_runs):
    # twin.tau_X = 0.5 * (1000 * thrust_kN): SSP converts first, then applies the factor. The
    # twin starts at rest, so its first step is the linear model's response to that force
    from cosim.vessel.model import VesselParameters
    d = fleet_runs["jacobi"]
    tau = 0.5 * 1000.0 * d["pilot.thrust_kN"].iloc[0]
    p = VesselParameters()
    m_u, d_u = p.m - p.X_udot, -p.X_u                    # surge of the linear model, decoupled
    expected = tau / d_u * (1.0 - math.exp(-d_u / m_u * 0.01))
    assert d["twin.u"].iloc[1] == pytest.approx(expected, rel=1e-6)


def test_gauss_seidel_passes_the_pilots_thrust_on_in_the_same_step(fleet_runs):
    gs, jac = fleet_runs["gauss-seidel"]["hull.u"].to_numpy(), fleet_runs["jacobi"]["hull.u"].to_numpy()
    # Both start the pilot from the vessel's initial speed, so its first thrust is the same; at
    # its second step (k = 5) Gauss-Seidel hands the new thrust to the hull at once, Jacobi one
    # pilot step (0.05 s) later: the runs part from row 6 on
    assert (gs[:6] == jac[:6]).all()
    assert gs[6] != jac[6]
    assert np.max(np.abs(gs - jac)) < 0.05


def test_the_worker_process_gives_what_in_process_gives(fleet, fleet_runs):
    m = load_system(fleet, algorithm="jacobi", out_of_process=False)
    try:
        assert not isinstance(m.slave("shadow"), ProcessSlave)
        d = m.run().data
    finally:
        m.terminate()
    assert (d["shadow.u"].to_numpy() == fleet_runs["jacobi"]["shadow.u"].to_numpy()).all()


UNSUPPORTED = [
    ("<ssd:Elements>", "<ssd:Elements><ssd:System name=\"inner\"/>", "element ssd:System inside ssd:Elements"),
    ('<ssc:LinearTransformation factor="0.5"/>',
     '<ssc:BooleanMappingTransformation><ssc:MapEntry source="true" target="false"/></ssc:BooleanMappingTransformation>',
     "element ssc:BooleanMappingTransformation"),
    ('endElement="hull" endConnector="tau_N"/>', 'endElement="hull" endConnector="tau_N" startIndices="1"/>',
     "attribute startIndices"),
    ('<ssd:Component name="twin"', '<ssd:Component type="application/x-ssp-package" name="twin"',
     'attribute type="application/x-ssp-package"'),
    ("</ssd:Connections>", "</ssd:Connections><ssd:SignalDictionaries/>", "element ssd:SignalDictionaries"),
    ('<osp:FixedStepAlgorithm baseStepSize="0.01"/>', '<osp:EccoAlgorithm/>', "element osp:EccoAlgorithm"),
]


@pytest.mark.parametrize("old,new,named", UNSUPPORTED, ids=[u[2].split()[1] for u in UNSUPPORTED])
def test_an_unsupported_element_is_refused_by_name(fleet, tmp_path, old, new, named):
    d = tmp_path / "sys"
    shutil.copytree(fleet, d)
    ssd = d / "SystemStructure.ssd"
    text = ssd.read_text()
    assert old in text
    ssd.write_text(text.replace(old, new, 1))
    with pytest.raises(SystemFileError) as err:
        load_system(d)
    msg = str(err.value)
    assert named in msg and "SystemStructure.ssd:" in msg and "\n" not in msg
    assert err.value.where.line is not None


def test_step_hint_that_is_not_a_multiple_is_refused(fleet, tmp_path):
    d = tmp_path / "sys"
    shutil.copytree(fleet, d)
    ssd = d / "SystemStructure.ssd"
    ssd.write_text(ssd.read_text().replace('<osp:StepSizeHint value="0.05"/>', '<osp:StepSizeHint value="0.025"/>'))
    with pytest.raises(SystemFileError, match=r'attribute value="0.025": component \'pilot\': its step 0.025 s'):
        load_system(d, step=0.01)


def test_units_defined_in_the_file_must_agree_with_the_fmus(fleet, tmp_path):
    d = tmp_path / "sys"
    shutil.copytree(fleet, d)
    ssd = d / "SystemStructure.ssd"
    ssd.write_text(ssd.read_text().replace('name="speed_kn" kind="input"><ssc:Real unit="kn"/>',
                                           'name="speed_kn" kind="input"><ssc:Real unit="m/s"/>'))
    with pytest.raises(SystemFileError, match=r"connector 'speed_kn' is declared in 'm/s' but the FMU gives it in 'kn'"):
        load_system(d)


def test_set_overrides_the_files_parameter_with_the_variables_type(fleet):
    m = load_system(fleet, overrides={"pilot.speed_gain": "0.3"})
    try:
        d = m.run(0.05).data
    finally:
        m.terminate()
    assert d["pilot.thrust_kN"].iloc[0] == pytest.approx(0.3 * (4.0 - 0.5 / KNOT), rel=1e-12)
    assert math.isfinite(d["hull.u"].iloc[-1])


# -- OSP ------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def osp_fleet(fleet, tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("osp") / "osp_fleet"
    shutil.copytree(Path(__file__).resolve().parent / "data" / "systems" / "osp_fleet", d)
    for f in ("SpeedPilot.fmu", "vessel_nonlinear.fmu", "vessel_linear_fmi1.fmu"):
        shutil.copy2(fleet / "resources" / f, d / f)
    return d


def test_osp_configuration_matches_libcosim(osp_fleet):
    from cosim.studies.systems.libcosim import run_file
    m = load_system(osp_fleet, algorithm="jacobi")
    try:
        assert m.multiples == {"pilot": 5, "hull": 1, "twin": 1}
        # functions became linear maps, the group connection two plain ones, in group order
        assert m.transforms["pilot.speed_kn"] == (1.9438444924406046, 0.0)
        assert m.transforms["hull.tau_X"] == (1000.0, 0.0)
        pairs = {c.dst: c.src for c in m.connections}
        assert pairs["twin.tau_ext_X"] == "pilot.thrust_kN" and pairs["twin.tau_ext_N"] == "pilot.yaw_moment_kNm"
        assert any("passes unconverted" in n and "hull.x" in n for n in m.notes)
        ours = m.run().data
    finally:
        m.terminate()
    cols = ["hull.u", "hull.r", "twin.u", "twin.v", "twin.r", "pilot.thrust_kN", "pilot.yaw_moment_kNm"]
    lc, rec = run_file(osp_fleet / "OspSystemStructure.xml", cols, 5.0, 0.01, osp=True,
                       feedthrough=["pilot.thrust_kN", "pilot.yaw_moment_kNm"])
    assert rec.done == 500 and not rec.message
    assert ours["hull.u"].iloc[0] == 0.5
    for c in cols:
        _agree(ours[c], lc[c])
    assert np.max(np.abs(ours["twin.v"])) > 0            # the plain VariableConnection acts


OSP_CASES = [
    ('<Variable simulator="hull" name="x"/>', '<Variable simulator="ship" name="x"/>',
     '<Variable name="x" simulator="ship"> attribute simulator="ship": no simulator named \'ship\''),
    ('<VariableGroup simulator="pilot" name="command"/>', '<VariableGroup simulator="pilot" name="bridge"/>',
     "variable groups twin.external_force (2 variables, 0 groups) and pilot.bridge (1 variables, 1 groups) differ"),
    ('<VariableGroup simulator="twin" name="external_force"/>', '<VariableGroup simulator="twin" name="force"/>',
     "simulator 'twin' has no variable group 'force' (groups: external_force)"),
    ("</Functions>", '<Sum name="s" inputCount="2"/></Functions>', "element Sum inside Functions is not supported"),
    ("<Algorithm>fixedStep</Algorithm>", "<Algorithm>ecco</Algorithm>", "algorithm 'ecco' is not supported"),
    ('version="0.1"', 'version="0.2"', 'attribute version="0.2": must be 0.1'),
    ('<Signal function="to_knots" name="out"/>', '<Signal function="to_knots" name="output"/>',
     "a LinearTransformation has the signals 'in' and 'out'"),
]


@pytest.mark.parametrize("old,new,named", OSP_CASES, ids=[c[2].split(":")[0][:40] for c in OSP_CASES])
def test_a_bad_osp_configuration_is_refused_by_name(osp_fleet, tmp_path, old, new, named):
    d = tmp_path / "osp"
    shutil.copytree(osp_fleet, d)
    f = d / "OspSystemStructure.xml"
    text = f.read_text()
    assert old in text
    f.write_text(text.replace(old, new, 1))
    with pytest.raises(SystemFileError) as err:
        load_system(d)
    assert named in str(err.value) and "OspSystemStructure.xml:" in str(err.value)


def test_a_missing_osp_model_description_is_named(osp_fleet, tmp_path):
    d = tmp_path / "osp"
    shutil.copytree(osp_fleet, d)
    (d / "vessel_linear_OspModelDescription.xml").unlink()
    with pytest.raises(SystemFileError, match="no vessel_linear_OspModelDescription.xml beside the FMU"):
        load_system(d)
