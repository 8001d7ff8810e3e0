"""Systems whose FMUs declare no dependencies, connected in a ring, run as libcosim runs them.

``tests/data/systems/dp_ring``: the layout of the OSP dp-ship demo (reference generator, DP
controller, thrusters, ship, observer) made of the project's FMUs. The four in the ring are FMI
1.0 co-simulation FMUs without DirectDependency (as 20-sim writes them): by the standard every
output depends on every input, so the ring looks like an algebraic loop through four
components. ``SystemStructure.ssd`` and ``OspSystemStructure.xml`` describe the same system (the
OSP file's model descriptions use the OSP interface specification's 1.0 and 1.0.1 namespaces).
libcosim, which needs no order, is the independent truth for both algorithms: with every output
of the ring read after its FMU's step, Gauss-Seidel has nothing to pass on within a step, so it
must give Jacobi's results, and Jacobi libcosim's.
"""
from __future__ import annotations

import json
import re
import shutil

import numpy as np
import pytest
from cli_calls import cli
from conftest import strip_direct_dependencies
from external_fmus import edit_fmu

from cosim.system import SystemFileError, load_system

RING = ("DP Controller", "Thrusters", "Ship", "Observer")
FILES = ("SystemStructure.ssd", "OspSystemStructure.xml")


@pytest.fixture(scope="module")
def ring_runs(dp_ring):
    runs, masters = {}, {}
    for f in FILES:
        for alg in ("gauss-seidel", "jacobi"):
            m = load_system(dp_ring / f, algorithm=alg)
            try:
                runs[(f, alg)] = m.run().data
                masters[(f, alg)] = (dict(m.decoupled), m.order(), list(m.notes))
            finally:
                m.terminate()
    return runs, masters


def test_the_ring_runs_under_both_algorithms_from_both_files(ring_runs):
    runs, masters = ring_runs
    for key, (decoupled, order, notes) in masters.items():
        # the four ring members, all their outputs; the FMI 2.0 reference declares its dependencies
        assert list(decoupled) == list(RING), key
        assert all(outs == ("u", "v", "r", "x", "y", "psi") for outs in decoupled.values())
        assert order[0] == "Reference Generator"
        assert any("declare no dependencies and lie on a cycle" in n and "Ship (u, v, r" in n for n in notes)
    first = runs[(FILES[0], "jacobi")].to_numpy()
    # nothing is passed on within a step, so Gauss-Seidel is Jacobi, and the two files are one system
    for key, df in runs.items():
        assert (df.to_numpy() == first).all(), key
    u = runs[(FILES[0], "jacobi")]["Ship.u"].to_numpy()
    assert 0.9 < u[-1] < 1.0 and np.isfinite(first).all()      # P control: short of the 1 m/s reference


def _agree(a, b, rtol=1e-9):
    a, b = np.asarray(a, float), np.asarray(b, float)
    ok = ~np.isnan(b)
    np.testing.assert_allclose(a[ok], b[ok], rtol=rtol, atol=rtol * np.max(np.abs(b[ok])))


def test_jacobi_agrees_with_libcosim_on_the_osp_file(dp_ring, ring_runs):
    from cosim.studies.systems.libcosim import run_file
    runs, _ = ring_runs
    ours = runs[("OspSystemStructure.xml", "jacobi")]
    lc, raw = run_file(dp_ring / "OspSystemStructure.xml", list(ours.columns), 20.0, 0.01, osp=True)
    assert raw.done == 2000 and not raw.message
    for c in ours.columns:
        _agree(ours[c], lc[c])
    # the SSD is the same system; libcosim's SSP loader skips the parameter values of FMI 1.0
    # parameters (causality "internal": "Non-input causality"), so its OSP run is the reference
    for c in ours.columns:
        _agree(runs[("SystemStructure.ssd", "jacobi")][c], lc[c])


def test_simulate_says_which_components_were_decoupled_and_why(dp_ring, tmp_path, capsys):
    for alg in ("gauss-seidel", "jacobi"):
        out = tmp_path / alg
        code, stdout, _ = cli(capsys, "simulate", dp_ring / "SystemStructure.ssd", "--algorithm", alg,
                              "--stop", "1", "--out", out)
        assert code == 0
        assert re.search(r"note: outputs that declare no dependencies and lie on a cycle .*DP Controller \(u, v, r", stdout)
        meta = json.loads((out / "results.json").read_text())
        assert [d["component"] for d in meta["decoupled"]] == list(RING)
        assert all("declares no output dependencies" in d["reason"] for d in meta["decoupled"])


def _declared(xml: str) -> str:
    """The FMI 1.0 vessel and matrix plant as if they declared u v r (and x y psi) to depend on
    tau_X tau_Y tau_N directly: the ring is then an algebraic loop of declared feedthrough."""
    names = "".join(f"<Name>{n}</Name>" for n in ("tau_X", "tau_Y", "tau_N"))
    return re.sub(r"<DirectDependency\s*/>", f"<DirectDependency>{names}</DirectDependency>", xml)


def test_a_ring_of_declared_feedthrough_is_refused_naming_its_ports_under_gauss_seidel(dp_ring, tmp_path):
    from cosim.vessel.fmu_build import build_fmu
    d = tmp_path / "declared"
    shutil.copytree(dp_ring, d)
    for name, plant in (("ship_fmi1.fmu", "nonlinear"), ("lag_fmi1.fmu", "matrix")):
        built = build_fmu(plant, 1, ("CS",), out_dir=tmp_path / "build")
        edit_fmu(built, d / name, description=_declared)
    with pytest.raises(SystemFileError) as err:
        load_system(d / "SystemStructure.ssd")
    msg = str(err.value)
    assert "form an algebraic loop (outputs that depend directly on their own inputs, as the FMUs declare)" in msg
    for link in ("DP Controller.u -> Thrusters.tau_X", "Thrusters.u -> Ship.tau_X", "Ship.u -> Observer.tau_X",
                 "Observer.u -> DP Controller.tau_X"):
        assert link in msg, msg
    assert "--algorithm jacobi runs it" in msg
    # Jacobi needs no order: it runs, with nothing decoupled (every dependency is declared)
    m = load_system(d / "SystemStructure.ssd", algorithm="jacobi")
    try:
        res = m.run(1.0)
        assert m.decoupled == {} and np.isfinite(res.data.to_numpy(dtype=float)).all()
    finally:
        m.terminate()


def test_stripping_leaves_the_fmus_without_any_declaration(dp_ring):
    from cosim.fmi.description import read_xml_root
    for name in ("ship_fmi1.fmu", "lag_fmi1.fmu"):
        root = read_xml_root(dp_ring / name)
        assert root is not None and root.find(".//DirectDependency") is None
    assert "<DirectDependency" not in strip_direct_dependencies('<a><DirectDependency /><b/></a>')


def test_any_osp_model_description_namespace_is_read_and_an_unknown_one_is_noted(dp_ring, tmp_path):
    d = tmp_path / "ns"
    shutil.copytree(dp_ring, d)
    md = d / "vessel_nonlinear_OspModelDescription.xml"
    md.write_text(md.read_text().replace("https://open-simulation-platform.com/OspModelDescription/1.0",
                                         "urn:example:groups"))
    m = load_system(d / "OspSystemStructure.xml")
    try:
        assert any("unknown namespace 'urn:example:groups'" in n for n in m.notes)
        assert "Ship.tau_X" in {c.dst for c in m.connections}
    finally:
        m.terminate()


def test_the_stepper_of_a_system_steps_in_c_as_its_run_does(dp_ring, ring_runs):
    runs, _ = ring_runs
    rec = runs[(FILES[0], "jacobi")]
    m = load_system(dp_ring / FILES[0], algorithm="jacobi")
    try:
        st = m.stepper(0.0)
        assert m.last_loop == "compiled"
        cols = list(rec.columns)
        slots = []
        for c in cols:
            comp, var = c.split(".", 1)
            slots.append(st.out_off[comp] + [p.name for p in m.slaves[comp].outputs].index(var))
        rows = []
        for k in range(0, 200, 2):            # two steps at a time, as a system inside a master at 2 h
            st.advance(k, k + 2)
            rows.append([st.bus[s] for s in slots])
        np.testing.assert_array_equal(np.array(rows), rec.to_numpy()[2:201:2])
    finally:
        m.terminate()


DEMO_CONSTRUCTS = [   # what the OSP demo cases write that is refused here, and the words that name it
    ("OspSystemStructure.xml", 'source="ship_fmi1.fmu"', 'source="proxyfmu://localhost?file=ship_fmi1.fmu"',
     "is not a relative file reference"),
    ("OspSystemStructure.xml", 'source="ship_fmi1.fmu"', 'source="../fmus/ship_fmi1.fmu"', "leads outside the system's folder"),
    ("OspSystemStructure.xml", '<Functions>', '<Functions><VectorSum name="w" inputCount="2" dimension="6"/>',
     "element VectorSum inside Functions is not supported"),
    ("OspSystemStructure.xml", '\n    version="0.1">', '>', "attribute version: must be 0.1"),
    ("SystemStructure.ssd", 'name="dp_ring" version="1.0"', 'name="dp_ring" version="Draft20181214"',
     'version="Draft20181214": must be 1.0 or 2.0'),
    ("SystemStructure.ssd", '<ssd:Elements>',
     '<ssd:SimulationInformation><ssd:FixedStepMaster stepSize="0.01"/></ssd:SimulationInformation><ssd:Elements>',
     "element ssd:SimulationInformation inside ssd:System is not supported"),
    ("SystemStructure.ssd", 'xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations"', '',
     "Namespace prefix osp on Algorithm is not defined"),
]


@pytest.mark.parametrize("file,old,new,says", DEMO_CONSTRUCTS, ids=[c[3].split(":")[0][:30] for c in DEMO_CONSTRUCTS])
def test_the_demo_cases_constructs_not_read_are_refused_by_name(dp_ring, tmp_path, file, old, new, says):
    d = tmp_path / "sys"
    shutil.copytree(dp_ring, d)
    f = d / file
    text = f.read_text()
    assert old in text
    f.write_text(text.replace(old, new, 1))
    with pytest.raises(SystemFileError) as err:
        load_system(f)
    assert says in str(err.value) and f"{file}:" in str(err.value) and "\n" not in str(err.value)


def test_the_demo_cases_constructs_that_are_read(dp_ring, tmp_path):
    # no EndTime / stopTime (the stop comes from --stop), component names with spaces (above),
    # xsi:schemaLocation on the root (the OSP file has it)
    d = tmp_path / "sys"
    shutil.copytree(dp_ring, d)
    osp, ssd = d / "OspSystemStructure.xml", d / "SystemStructure.ssd"
    osp.write_text(osp.read_text().replace("<EndTime>20.0</EndTime>", ""))
    ssd.write_text(ssd.read_text().replace('stopTime="20"', ""))
    for f in (osp, ssd):
        m = load_system(f)
        try:
            assert m.stop_time is None and "DP Controller" in m.slaves
            assert len(m.run(0.5).data) == 51
        finally:
            m.terminate()


def test_on_the_ssd_libcosim_differs_from_jacobi_only_by_the_fmi1_parameters_it_skips(dp_ring, tmp_path):
    # libcosim's SSP loader drops the parameter values of FMI 1.0 parameters (causality
    # "internal"); our Jacobi run of the same SSD without those bindings is what it computes
    from cosim.studies.systems.libcosim import run_file
    d = tmp_path / "skipped"
    shutil.copytree(dp_ring, d)
    ssd = d / "SystemStructure.ssd"
    text = ssd.read_text()
    for comp in RING[:1] + RING[1:2] + RING[3:]:        # the three matrix plants (the ship has none)
        start = text.index(f'<ssd:Component name="{comp}"')
        a = text.index("<ssd:ParameterBindings>", start)
        b = text.index("</ssd:ParameterBindings>", start) + len("</ssd:ParameterBindings>")
        text = text[:a] + text[b:]
    ssd.write_text(text)
    m = load_system(ssd, algorithm="jacobi")
    try:
        ours = m.run().data
    finally:
        m.terminate()
    lc, raw = run_file(dp_ring / "SystemStructure.ssd", list(ours.columns), 20.0, 0.01)
    assert raw.done == 2000
    for c in ours.columns:
        _agree(ours[c], lc[c])
    assert np.max(np.abs(ours["Ship.u"].to_numpy())) > 1e-4        # the ring moves the ship
