"""The thrust-lines allocation (cosim.vessel.allocation.thrust_lines, docs/allocation.md): azimuths held on
their lines through the origin, the moment from deflecting them. Checked against the thrusters' own
generalised force (Thruster.column, the mapped plant's convention) and geometry worked by hand.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.core.errors import ConfigError
from cosim.vessel.allocation.thrust_lines import ThrustLineAllocation
from cosim.vessel.allocation.thrusters import Thruster
from cosim.vessel.mapping.schema import parse_mapping

#: the ReVolt's stern pair as the mapping has it (port mirrored to y = +0.2 m), and an asymmetric trio
REVOLT = [Thruster("port", -1.3, 0.2, azimuth=True, max_force=2000.0),
          Thruster("stbd", -1.3, -0.2, azimuth=True, max_force=2000.0)]
TRIO = [Thruster("a", -2.0, 0.5, azimuth=True), Thruster("b", -1.5, -0.7, azimuth=True),
        Thruster("c", 2.5, 0.1, azimuth=True)]


def _tau(thrusters, force, angle) -> np.ndarray:
    return sum(F * np.array(t.column(a)) for t, F, a in zip(thrusters, force, angle))


def _own_moment(t: Thruster, a: float) -> float:
    return t.column(a)[2]


@pytest.mark.parametrize("thrusters", [REVOLT, TRIO])
def test_within_reach_the_force_is_met_and_the_moment_too(thrusters):
    alloc = ThrustLineAllocation(thrusters)
    rng = np.random.default_rng(7)
    n = len(thrusters)
    for _ in range(200):
        X, Y = rng.uniform(-300, 300, 2)
        # a moment the deflection can make: up to a twentieth of the undeflected thrusts' |s_i| |p_i|
        e = [np.array([-t.x, -t.y]) / math.hypot(t.x, t.y) for t in thrusters]
        s = np.linalg.pinv(np.column_stack(e)) @ (X, Y)
        arm = sum(abs(si) * math.hypot(t.x, t.y) for si, t in zip(s, thrusters))
        N = rng.uniform(-0.05, 0.05) * arm
        force, angle = [0.0] * n, [0.0] * n
        assert not alloc.allocate(X, Y, N, force, angle)
        np.testing.assert_allclose(_tau(thrusters, force, angle), (X, Y, N), rtol=0, atol=1e-9 * max(abs(X), abs(Y), 1))
        np.testing.assert_allclose(alloc.allocated_tau, (X, Y, N), rtol=0, atol=1e-9 * max(abs(X), abs(Y), 1))
        # every azimuth is deflected off its line by the same angle (to the side its thrust's sign on the
        # line gives), and no more than the deflection allowed
        lines = [math.atan2(-t.y, -t.x) for t in thrusters]
        offs = [abs(math.remainder(a - ln, 2 * math.pi)) for a, ln in zip(angle, lines)]
        np.testing.assert_allclose(offs, offs[0], atol=1e-12)
        assert offs[0] <= alloc.max_deflection


def test_without_a_moment_every_thrust_line_passes_through_the_origin():
    alloc = ThrustLineAllocation(REVOLT)
    force, angle = [0.0, 0.0], [0.0, 0.0]
    for X, Y in ((100.0, 0.0), (20.0, 50.0), (-80.0, -30.0), (-80.0, 0.0)):
        alloc.allocate(X, Y, 0.0, force, angle)
        for t, a in zip(REVOLT, angle):
            assert abs(_own_moment(t, a)) < 1e-12        # a thrust error along it makes no moment
        # the lines from (-1.3, +-0.2) through the origin: -+8.746 deg (hand-worked), a thrust may reverse
        np.testing.assert_allclose(angle, [math.atan2(-0.2, 1.3), math.atan2(0.2, 1.3)], atol=1e-12)
    assert force[0] < 0 and force[1] < 0                # astern: both reversed, not turned round


def test_the_limits():
    alloc = ThrustLineAllocation(REVOLT, max_deflection=math.radians(10.0))
    force, angle = [0.0, 0.0], [0.0, 0.0]
    # at rest there is no thrust to deflect: the moment is not made, the azimuths stay on their lines
    assert alloc.allocate(0.0, 0.0, 5.0, force, angle)
    assert force == [0.0, 0.0] and alloc.allocated_tau == (0.0, 0.0, 0.0)
    np.testing.assert_allclose(angle, [math.atan2(-0.2, 1.3), math.atan2(0.2, 1.3)], atol=1e-12)
    # a moment beyond 10 deg of deflection: cut there, the force still met
    assert alloc.allocate(100.0, 0.0, 100.0, force, angle)
    assert alloc.deflection == pytest.approx(-math.radians(10.0))
    X, Y, N = _tau(REVOLT, force, angle)
    assert (X, Y) == pytest.approx((100.0, 0.0), abs=1e-9) and 0.0 < N < 100.0
    # thrust beyond max_force: scaled down together (the force keeps its direction)
    assert alloc.allocate(0.0, 1000.0, 0.0, force, angle)
    assert max(abs(f) for f in force) == pytest.approx(2000.0)
    X, Y, _ = _tau(REVOLT, force, angle)
    assert abs(X) < 1e-9 and 0.0 < Y < 1000.0


@pytest.mark.parametrize("thrusters,says", [
    ([REVOLT[0]], "needs two or more thrusters, all azimuths"),
    ([REVOLT[0], Thruster("fix", -1.3, -0.2)], "needs two or more thrusters, all azimuths"),
    ([Thruster("a", -1.0, 0.0, azimuth=True), Thruster("b", -2.0, 0.0, azimuth=True)], "lines through the origin are parallel"),
    ([Thruster("a", 0.0, 0.0, azimuth=True), REVOLT[1]], "azimuth a is at the origin"),
])
def test_layouts_it_cannot_allocate_are_refused(thrusters, says):
    with pytest.raises(ConfigError, match=says):
        ThrustLineAllocation(thrusters)


def test_the_mapping_section_is_checked():
    base = {"outputs": {"u": "a", "v": "b", "r": "c"},
            "thrusters": [{"name": "p", "type": "azimuth", "x": -1.3, "y": 0.2, "force": "F1", "angle": "A1"},
                          {"name": "s", "type": "azimuth", "x": -1.3, "y": -0.2, "force": "F2", "angle": "A2"}]}
    m = parse_mapping({**base, "allocation": {"method": "thrust-lines", "max_deflection_deg": 20.0}}, "m.toml")
    assert (m.allocation, m.max_deflection_deg) == ("thrust-lines", 20.0)
    for change, says in (({"method": "lines"}, r"\[allocation\] method must be one of least-thrust, thrust-lines"),
                         ({"max_deflection_deg": 20.0}, "max_deflection_deg is the \"thrust-lines\" method's"),
                         ({"method": "thrust-lines", "max_deflection_deg": 60.0}, "max_deflection_deg"),
                         ({"method": "thrust-lines", "turn": 1}, "unknown key 'turn'")):
        with pytest.raises(ConfigError, match=says):
            parse_mapping({**base, "allocation": change}, "m.toml")
    th = [dict(t) for t in base["thrusters"]]
    th[0]["max_rate_deg"] = 30.0
    with pytest.raises(ConfigError, match=r"\[\[thrusters\]\] p: max_rate_deg limits the least-thrust allocation's turns"):
        parse_mapping({**base, "thrusters": th, "allocation": {"method": "thrust-lines"}}, "m.toml")
    with pytest.raises(ConfigError, match=r"\[allocation\] allocates tau to the \[\[thrusters\]\], and there are none"):
        parse_mapping({"outputs": base["outputs"], "inputs": {"tau_X": "X"}, "allocation": {"method": "thrust-lines"}},
                      "m.toml")
