"""FMUs that declare their units wrongly: the mapping's ``override_declared_unit``, the contradiction
message with both definitions, and check-fmu's flags (cosim/fmi/units.py, cosim/vessel/mapping).

The test FMU is ``VendorVessel_degbug.fmu`` (tests/external_fmus.py): the vendor-style vessel whose
UnitDefinitions define ``deg`` as exactly 1 rad while its code computes in degrees. Truths: the
FMU's own force law (thrust in kN at an angle in degrees, at the documented thruster positions,
tests/fmu_sources/VendorVessel.py) applied to the inputs it receives, and our F2 FMU, which has
the vendor vessel's equations.
"""
from __future__ import annotations

import ctypes
import math
import re
from types import SimpleNamespace

import numpy as np
import pytest
from cli_calls import cli, one_error
from external_fmus import MAPPINGS

from cosim.core.errors import ConfigError
from cosim.fmi.units import BASE, Unit, misdeclared, parse_unit, suspicious_units
from cosim.loop.closed_loop import run_controllers
from cosim.vessel.mapping import MappedPlant, load_mapping, parse_mapping, resolve_mapping
from cosim.vessel.plants import plant_fmu

DEG = math.pi / 180.0
OVERRIDE = MAPPINGS / "vendor_deg_override.toml"
DECLARED = MAPPINGS / "vendor_earth_velocity.toml"       # follows the FMU's declarations






# -- descriptions without an FMU ----------------------------------------------------------------------
def _unit(name, factor=1.0, offset=0.0, **exps):
    return SimpleNamespace(name=name, baseUnit=SimpleNamespace(factor=factor, offset=offset, **exps))


def _var(name, unit, causality="output"):
    return SimpleNamespace(name=name, causality=causality, unit=unit, type="Real", initial=None,
                           variability="continuous", declaredType=None)


def _md(*variables, units=()):
    return SimpleNamespace(modelVariables=list(variables), unitDefinitions=list(units))


# deg as 1 rad (the vendor's mistake), kn without its factor, kN without its 1000, rpm as 1/min
# (revolutions counted as 1, not 2 pi rad), m/s as m; and definitions that are right
WRONG = [_unit("deg", rad=1), _unit("kn", m=1, s=-1), _unit("kN", kg=1, m=1, s=-2),
         _unit("rpm", factor=1 / 60, s=-1), _unit("m/s", m=1)]
RIGHT = [_unit("deg/s", factor=0.0174533, rad=1, s=-1),     # six digits are enough
         _unit("rev/min", factor=2 * math.pi / 60, s=-1),     # the radian counts as 1 (SI)
         _unit("N.m", kg=1, m=2, s=-2), _unit("myUnit", factor=3.0, m=1)]   # a name not known here


def test_definitions_that_disagree_with_the_known_unit_of_their_name_are_flagged():
    md = _md(_var("heading", "deg"), _var("azi", "deg", "input"), _var("speed", "kn"), _var("rate", "deg/s"),
             units=WRONG + RIGHT)
    found = {s.declared.name: s for s in suspicious_units(md)}
    assert list(found) == ["deg", "kn", "kN", "rpm", "m/s"]
    assert found["deg"].variables == ("heading", "azi") and found["kN"].variables == ()
    # the usual definitions, independently: pi/180 rad, 1852 m per 3600 s, 1000 N, 2 pi rad per 60 s
    assert found["deg"].usual.factor == pytest.approx(math.pi / 180, rel=1e-15)
    assert found["kn"].usual.factor == pytest.approx(1852 / 3600, rel=1e-15)
    assert found["kN"].usual.factor == 1000.0
    assert found["rpm"].usual.factor == pytest.approx(2 * math.pi / 60, rel=1e-15)
    line = found["deg"].describe()
    assert line == ("deg is defined as BaseUnit rad=1 factor=1 offset=0 (1 deg = 1 rad), but the usual deg is "
                    "1 deg = 0.0174533 rad; used by heading, azi")
    assert "used by no variable" in found["kN"].describe()
    assert misdeclared(parse_unit("deg")) is None


def test_unit_definitions_in_words():
    assert parse_unit("kn").definition() == "1 kn = 0.514444 m/s"
    assert parse_unit("m/s").definition() == "m/s, SI"
    kelvin = tuple(int(b == "K") for b in BASE)
    assert Unit("degF", kelvin, 5 / 9, 255.372).definition() == "x degF = 0.555556 x +255.372 K"
    assert parse_unit("kN").base_unit() == "BaseUnit kg=1 m=1 s=-2 factor=1000 offset=0"
    assert parse_unit("1").base_unit() == "BaseUnit (no exponents) factor=1 offset=0"


def _resolve(outputs, units=WRONG):
    data = {"outputs": {"u": "u", "v": "v", "r": "r", **outputs},
            "inputs": {"tau_X": "X", "tau_Y": "Y", "tau_N": "N"}}
    md = _md(_var("u", None), _var("speed_ms", "m/s"), _var("v", None), _var("r", None), _var("heading", "deg"),
             _var("speed", "kn"),
             _var("X", "N", "input"), _var("Y", "N", "input"), _var("N", None, "input"), units=units)
    return resolve_mapping(parse_mapping(data, "vendor.toml"), md)


def test_the_contradiction_shows_both_definitions_and_the_override_on_one_line():
    res = _resolve({"psi": {"var": "heading", "unit": "deg"}})
    assert len(res.problems) == 1 and "\n" not in res.problems[0]
    assert res.problems[0] == (
        "vendor.toml: [outputs] psi: the mapping says 'heading' is in deg (1 deg = 0.0174533 rad), but the FMU "
        "declares deg, defined in its UnitDefinitions as BaseUnit rad=1 factor=1 offset=0 (1 deg = 1 rad); "
        "if its values really are in deg, add override_declared_unit = true to [outputs] psi")
    # a scale says the same through its numbers; the declared definition is shown as well
    res = _resolve({"psi": {"var": "heading", "scale": DEG}})
    assert re.fullmatch(r"vendor\.toml: \[outputs\] psi: scale 0\.0174533, offset 0 \(to rad\) contradict the unit "
                        r"the FMU declares for 'heading', deg, defined in its UnitDefinitions as BaseUnit rad=1 "
                        r"factor=1 offset=0 \(1 deg = 1 rad\), which would be scale 1, offset 0; if the scale is "
                        r"right whatever the FMU declares, add override_declared_unit = true to \[outputs\] psi",
                        res.problems[0]), res.problems[0]
    # a unit declared by its name only (no definition): the name's meaning is shown
    res = _resolve({"u": {"var": "speed", "unit": "m/s"}}, units=())
    assert ("the mapping says 'speed' is in m/s (m/s, SI), but the FMU declares kn (1 kn = 0.514444 m/s, by its "
            "name)") in res.problems[0]
    # a definition of the wrong kind, used as declared
    res = _resolve({"u": "speed_ms"})
    assert res.problems == ["vendor.toml: [outputs] u: the FMU declares 'speed_ms' in m/s, defined in its "
                            "UnitDefinitions as BaseUnit m=1 factor=1 offset=0 (1 m/s = 1 m), which is not a speed "
                            "(m/s); if its values really are a speed, give their unit with unit = \"...\" and "
                            "override_declared_unit = true"]
    with pytest.raises(ConfigError, match=r"^vendor\.toml: \[outputs\] psi: the mapping says"):
        _resolve({"psi": {"var": "heading", "unit": "deg"}}).check()


def test_the_override_uses_the_mappings_unit_and_is_recorded():
    res = _resolve({"psi": {"var": "heading", "unit": "deg", "override_declared_unit": True},
                    "u": {"var": "speed", "scale": 1852 / 3600, "override_declared_unit": True}})
    assert res.ok, res.problems
    psi, u = res.get("outputs", "psi"), res.get("outputs", "u")
    assert psi.gain == pytest.approx(math.pi / 180, rel=1e-15) and psi.bias == 0.0
    assert u.gain == pytest.approx(1852 / 3600, rel=1e-15)
    over = {o.where: o for o in res.overrides}
    assert sorted(over) == ["[outputs] psi", "[outputs] u"]
    assert over["[outputs] psi"].describe() == (
        "[outputs] psi 'heading': the FMU declares deg, defined in its UnitDefinitions as BaseUnit rad=1 factor=1 "
        "offset=0 (1 deg = 1 rad); the mapping's deg (1 deg = 0.0174533 rad) is used instead")
    assert over["[outputs] u"].describe().endswith("the FMU declares kn, defined in its UnitDefinitions as BaseUnit "
                                                   "m=1 s=-1 factor=1 offset=0 (1 kn = 1 m/s); the mapping's scale "
                                                   "0.514444, offset 0 (to m/s) is used instead")
    assert "overriding the FMU's unit" in psi.unit_note
    # the override does not make an angle of a speed
    res = _resolve({"psi": {"var": "heading", "unit": "m/s", "override_declared_unit": True}})
    assert any("unit m/s of 'heading' is not an angle" in p for p in res.problems), res.problems


def test_an_override_with_nothing_to_override_is_a_note():
    res = _resolve({"psi": {"var": "heading", "unit": "deg", "override_declared_unit": True},
                    "r": {"var": "r", "unit": "deg/s", "override_declared_unit": True}},
                   units=[_unit("deg", factor=DEG, rad=1)])
    assert res.ok and res.overrides == []
    assert any("[outputs] psi: override_declared_unit = true, but the mapping's deg (1 deg = 0.0174533 rad) agrees "
               "with the FMU's deg" in n for n in res.notes), res.notes
    assert any("[outputs] r: override_declared_unit = true, but the FMU declares no unit for 'r'" in n
               for n in res.notes), res.notes


def test_a_wrong_definition_used_as_declared_is_noted():
    res = _resolve({"psi": "heading"})
    assert res.ok
    assert res.get("outputs", "psi").gain == 1.0                 # as declared: 1 deg = 1 rad
    assert res.get("outputs", "psi").misdeclared.factor == pytest.approx(DEG)
    assert any(n.startswith("[outputs] psi: 'heading' is read as the FMU declares it, in deg, defined in its "
                            "UnitDefinitions as BaseUnit rad=1") and 'unit = "deg" and override_declared_unit = true'
               in n for n in res.notes), res.notes


@pytest.mark.parametrize("value,message", [
    ("yes", r"^m\.toml: \[outputs\] psi: override_declared_unit must be true or false, got string 'yes'$"),
    (1, r"^m\.toml: \[outputs\] psi: override_declared_unit must be true or false, got integer 1$"),
    ([True], r"^m\.toml: \[outputs\] psi: override_declared_unit must be true or false, got array \[True\]$"),
])
def test_a_bad_override_value_is_one_line_naming_file_and_field(value, message):
    with pytest.raises(ConfigError, match=message):
        parse_mapping({"outputs": {"psi": {"var": "h", "unit": "deg", "override_declared_unit": value}}}, "m.toml")


def test_an_override_needs_a_unit_to_use():
    with pytest.raises(ConfigError, match=r"^m\.toml: \[\[thrusters\]\] a angle: override_declared_unit = true "
                                          r"needs the unit to use instead of the FMU's"):
        parse_mapping({"thrusters": [{"name": "a", "type": "azimuth", "x": 0, "y": 0, "force": "f",
                                      "angle": {"var": "d", "override_declared_unit": True}}]}, "m.toml")
    with pytest.raises(ConfigError, match="did you mean 'override_declared_unit'"):
        parse_mapping({"outputs": {"psi": {"var": "h", "unit": "deg", "override_declared_units": True}}}, "m.toml")
    spec = parse_mapping({"outputs": {"psi": {"var": "h", "unit": "deg", "override_declared_unit": False}}}, "m.toml")
    assert spec.outputs[0].override_declared_unit is False
    assert [s.override_declared_unit for s in load_mapping(OVERRIDE).outputs if s.key == "psi"] == [True]


# -- the FMU ----------------------------------------------------------------------------------------------
def _vendor_force(v):
    """tau (X, Y, N) the vendor vessel applies for its inputs ``v``, as its code computes it: thrust
    in kN at an angle in degrees from ahead, azimuths at (-1.3, -+0.4) m, the tunnel at x = 1.4 m."""
    X = Y = N = 0.0
    for side, y in (("port", -0.4), ("stbd", 0.4)):
        f, a = 1000.0 * v[f"azi_{side}_kN"], math.radians(v[f"azi_{side}_deg"])
        fx, fy = f * math.cos(a), f * math.sin(a)
        X, Y, N = X + fx, Y + fy, N + (-1.3) * fy - y * fx
    return X, Y + v["tunnel_N"], N + 1.4 * v["tunnel_N"]


def _one_step(fmu, mapping, tau):
    plant = MappedPlant.from_files(fmu, mapping, out_of_process=False)
    try:
        u = (ctypes.c_double * len(plant.inputs))()
        y = (ctypes.c_double * len(plant.outputs))()
        plant.bind(u, y)
        plant.start(0.0)
        u[0], u[1], u[2] = tau
        plant.step(0.0, 0.01)
        names = ("azi_port_kN", "azi_port_deg", "azi_stbd_kN", "azi_stbd_deg", "tunnel_N")
        return plant, {n: plant.get_value(n) for n in names}, [math.degrees(a) for a in plant._alloc.angles]
    finally:
        plant.terminate()


def test_with_the_override_the_fmu_applies_the_commanded_force(vendor_fmus):
    tau = (120.0, 45.0, -20.0)                         # needs both azimuths turned (and the tunnel)
    plant, got, alloc_deg = _one_step(vendor_fmus["degbug"], OVERRIDE, tau)
    assert [o.var for o in plant.resolution.overrides] == ["heading_deg", "azi_port_deg", "azi_stbd_deg"]
    assert abs(got["azi_port_deg"]) > 5.0 and abs(got["azi_stbd_deg"]) > 5.0
    # the angles the FMU receives are the allocation's angles in degrees
    assert got["azi_port_deg"] == pytest.approx(alloc_deg[0], rel=1e-12)
    assert got["azi_stbd_deg"] == pytest.approx(alloc_deg[1], rel=1e-12)
    # and the force the FMU computes from them is the commanded tau (no limit is hit)
    np.testing.assert_allclose(_vendor_force(got), tau, rtol=1e-9, atol=1e-9)
    # following the wrong declaration, it receives radians, and pushes about a different direction
    _, wrong, alloc_deg = _one_step(vendor_fmus["degbug"], DECLARED, tau)
    assert wrong["azi_port_deg"] == pytest.approx(math.radians(alloc_deg[0]), rel=1e-12)
    assert abs(_vendor_force(wrong)[1] - tau[1]) > 10.0


@pytest.mark.filterwarnings("ignore::RuntimeWarning")        # the diverging run's overflow, in the FMU
def test_with_the_override_the_loop_runs_as_on_f2(vendor_fmus, short_scenario):
    # the vendor vessel has F2's equations: through the override mapping the wrongly declared FMU
    # must give our F2 FMU's run (heading and azimuth angles really in degrees)
    a = run_controllers(short_scenario, plant_fmu("nonlinear"), ["dsta"], nominal="full")[0]
    b = run_controllers(short_scenario, vendor_fmus["degbug"], ["dsta"], nominal="full", mapping=OVERRIDE)[0]
    cols = ["u", "v", "r", "x", "y", "psi", "tau_X", "tau_Y", "tau_N"]
    diff = np.abs(a.series[cols].to_numpy() - b.series[cols].to_numpy())
    assert np.max(diff[:, :6]) < 1e-8 and np.max(diff[:, 6:]) < 1e-5
    assert np.max(np.abs(a.series.psi.to_numpy())) > 0.1          # the heading turns: psi's unit matters
    # following the declaration instead (angles sent in radians, the heading read in degrees as
    # radians), the same loop diverges within a fraction of a second
    c = run_controllers(short_scenario, vendor_fmus["degbug"], ["dsta"], nominal="full", mapping=DECLARED)[0]
    assert c.diverged and c.diverged_at < 1.0


# -- check-fmu --------------------------------------------------------------------------------------------
DEG_LINE = ("unit definition looks wrong: deg is defined as BaseUnit rad=1 factor=1 offset=0 (1 deg = 1 rad), "
            "but the usual deg is 1 deg = 0.0174533 rad; used by azi_port_deg, azi_stbd_deg, heading_deg; if the "
            "FMU computes in deg, map these with unit = \"deg\" and override_declared_unit = true")


def test_check_fmu_refuses_the_contradiction_with_both_definitions(capsys, vendor_fmus, tmp_path):
    m = tmp_path / "vendor.toml"
    m.write_text(OVERRIDE.read_text().replace(
        '{ var = "heading_deg", unit = "deg", override_declared_unit = true }', '{ var = "heading_deg", unit = "deg" }'))
    line = one_error(capsys, "check-fmu", vendor_fmus["degbug"], "--mapping", m, "--in-process")
    assert line == (f"vessel-cosim: error: {m}: [outputs] psi: the mapping says 'heading_deg' is in deg "
                    "(1 deg = 0.0174533 rad), but the FMU declares deg, defined in its UnitDefinitions as BaseUnit "
                    "rad=1 factor=1 offset=0 (1 deg = 1 rad); if its values really are in deg, add "
                    "override_declared_unit = true to [outputs] psi")
    # run refuses it the same way, before anything runs
    line = one_error(capsys, "run", "paper_s1", "--plant", vendor_fmus["degbug"], "--mapping", m,
                     "--controllers", "dsmr", "--out", tmp_path / "out", "--no-figures")
    assert "the FMU declares deg, defined in its UnitDefinitions as BaseUnit rad=1 factor=1" in line
    assert not (tmp_path / "out").exists()


def test_check_fmu_reports_the_overrides_and_flags_the_definition(capsys, vendor_fmus):
    code, out, err = cli(capsys, "check-fmu", vendor_fmus["degbug"], "--mapping", OVERRIDE, "--in-process",
                         "--duration", "0.1")
    assert code == 0, err
    assert DEG_LINE in out
    assert ("override of the declared unit: [[thrusters]] azi_port angle 'azi_port_deg': the FMU declares deg, "
            "defined in its UnitDefinitions as BaseUnit rad=1 factor=1 offset=0 (1 deg = 1 rad); the mapping's deg "
            "(1 deg = 0.0174533 rad) is used instead") in out
    assert out.count("override of the declared unit:") == 3
    assert "thrusters azi_port angle <- azi_port_deg  [deg (mapping, overriding the FMU's unit), x 0.0174533]" in out
    assert out.rstrip().endswith("result: usable")                 # every wrong definition is overridden


def test_check_fmu_flags_the_definition_with_or_without_a_mapping(capsys, vendor_fmus):
    # with the mapping that follows the declarations: usable, but the result says what is suspicious
    code, out, err = cli(capsys, "check-fmu", vendor_fmus["degbug"], "--mapping", DECLARED, "--in-process",
                         "--duration", "0.1")
    assert code == 0, err
    assert DEG_LINE in out
    assert ("psi            <- heading_deg  [deg (declared by the FMU: 1 deg = 1 rad, which looks wrong)]") in out
    assert out.rstrip().endswith("result: usable; but azi_port_deg, azi_stbd_deg, heading_deg are in a unit whose "
                                 "definition looks wrong (see above)")
    # without a mapping (not usable as a plant: no plant interface), the flag is there too
    code, out, err = cli(capsys, "check-fmu", vendor_fmus["degbug"])
    assert code == 2 and DEG_LINE in out
    # the FMU that defines deg right is not flagged
    code, out, err = cli(capsys, "check-fmu", vendor_fmus["earth"], "--mapping", DECLARED, "--in-process",
                         "--duration", "0.1")
    assert code == 0 and "looks wrong" not in out and out.rstrip().endswith("result: usable")


def test_check_fmu_with_a_bad_override_value(capsys, vendor_fmus, tmp_path):
    m = tmp_path / "vendor.toml"
    m.write_text(OVERRIDE.read_text().replace('unit = "deg", override_declared_unit = true }   # really degrees',
                                              'unit = "deg", override_declared_unit = "yes" }'))
    line = one_error(capsys, "check-fmu", vendor_fmus["degbug"], "--mapping", m)
    assert line == (f"vessel-cosim: error: {m}: [outputs] psi: override_declared_unit must be true or false, "
                    "got string 'yes'")
