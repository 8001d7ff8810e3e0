"""Identification through thruster models that lag and add noise (docs/design_models.md, "Thrusters
that report what they deliver"): a mapped plant whose thrusters report their delivered force is
identified from that force, so the hull comes out as it is, not the hull with its thrusters.

Truth: :class:`plants_py.ThrusterHullPlant`, a hull with known M and D integrated exactly (ZOH)
behind three thruster models with a 0.1 s lag, 90 % efficiency and noise that accumulates in their
state (as the ReVolt's vendor thrusters, docs/revolt.md), seeded.
"""
from __future__ import annotations

import numpy as np
import pytest
from plants_py import ThrusterHullPlant

from cosim.vessel.identification import IdentificationError, IdentificationSettings
from cosim.vessel.identification.experiment import run_point
from cosim.vessel.identification.rig import PlantRig
from cosim.vessel.mapping import MappedPlant
from cosim.vessel.mapping.resolve import resolve_mapping
from cosim.vessel.mapping.schema import parse_mapping

M = np.array([[200.0, 0.0, 0.0], [0.0, 250.0, -10.0], [0.0, -10.0, 40.0]])
D = np.array([[20.0, 0.0, 0.0], [0.0, 40.0, 2.0], [0.0, 2.0, 15.0]])


def _rig(delivered: bool, **plant) -> PlantRig:
    inner = ThrusterHullPlant(M, D, **plant)
    res = resolve_mapping(parse_mapping(ThrusterHullPlant.mapping(delivered), "m.toml"), inner.description())
    return PlantRig(MappedPlant(inner, res), 0.01, "thruster hull")


#: the short experiment, which these tests are about: its noise moves the hull at rest, so ``auto`` would
#: hand it over to the long experiment (docs/design_models.md)
SHORT = IdentificationSettings(experiment="short")


def _identify(rig: PlantRig):
    rig.start()
    return run_point(rig, (0.0, 0.0, 0.0), SHORT, "identify the thruster hull")


def test_the_delivered_force_gives_the_hull_behind_lagging_noisy_thrusters():
    rig = _rig(True)
    assert rig.reports_delivered and rig.free == ()
    exp = _identify(rig)
    # the hull's own pair, to the relative 1e-3 of its largest entries (the noise is excitation here)
    assert np.max(np.abs(exp.M - M)) < 1e-3 * M.max(), exp.M
    assert np.max(np.abs(exp.D - D)) < 1e-3 * D.max(), exp.D
    # the delivered force is held over each step (the hull integrates it so): the fit took its value
    # after the step, and no actuator lag
    assert exp.timing == "end" and exp.fit.actuator_tc == 0.0
    assert any("force the thrusters report delivered" in n for n in exp.notes)
    assert max(exp.quality["one_step_rel"]) < 1e-6


def test_without_the_delivered_force_the_probe_stops_at_the_thrusters():
    # the same plant mapped without delivered_force: the commanded force is 10 % efficiency and a lag
    # away from what acts, plus the noise, and the probe's doublets find no mass matrix (what the
    # ReVolt's identification did before its thrusters' delivered force was mapped)
    with pytest.raises(IdentificationError, match="does not respond on its own"):
        _identify(_rig(False))


@pytest.mark.parametrize("noise", [0.0, 0.5])
def test_the_probe_finds_a_rough_mass_matrix_from_the_delivered_force(noise):
    from cosim.vessel.identification.experiment import _probe, _Runner
    rig = _rig(True, noise=noise)
    rig.start()
    B, probe = _probe(_Runner(rig, SHORT, "probe"), SHORT)
    # rough (the hold loop's gains, the excitation's first scale): the velocity change per sample
    # against the delivered force, damping neglected; within 30 % here, where the commanded force's
    # doublets find no mass matrix at all (the test above)
    M_r = 0.01 * np.linalg.inv(B)
    np.testing.assert_allclose(np.diag(M_r), np.diag(M), rtol=0.3)
