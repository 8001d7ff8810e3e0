"""Velocity (and low-frequency pose) estimates from the measured pose: DP observers (docs/observer.md).

* :class:`PoseObserver` (:mod:`~cosim.vessel.observer.kalman`): the steady-state Kalman filter on
  the controllers' design model with a bias state, optionally with the wave-frequency motion model
  of :mod:`~cosim.vessel.observer.waves` (wave filtering);
* :class:`~cosim.vessel.observer.ins.AidedINS` (:mod:`~cosim.vessel.observer.ins`): velocities from
  an IMU (accelerometer, gyro) corrected by a slow position reference, for a vessel whose GNSS fixes
  too seldom for the pose observer;
* :mod:`~cosim.vessel.observer.settings`: the ``waves`` tables of plant mappings and scenarios,
  the closed loop's ``[observer]`` option, and the sea's peak period from a scenario;
* :class:`ObservedPlant` (:mod:`~cosim.vessel.observer.plant`): a plant whose controllers get the
  observer's estimates from its pose instead of its own velocities;
* :mod:`~cosim.vessel.observer.differences`: the pose differences of plant mappings as linear systems.
"""
from __future__ import annotations

from cosim.vessel.observer.differences import backward_difference_lti, filtered_difference_lti
from cosim.vessel.observer.ins import AidedINS, InsTuning
from cosim.vessel.observer.kalman import ObserverTuning, PoseObserver
from cosim.vessel.observer.plant import ObservedPlant
from cosim.vessel.observer.settings import (
    OBSERVER_KINDS,
    ObserverSettings,
    WaveSettings,
    observer_option,
    parse_observer,
    parse_waves,
    sea_state,
)
from cosim.vessel.observer.waves import WaveModel

__all__ = ["OBSERVER_KINDS", "AidedINS", "InsTuning", "ObservedPlant", "ObserverSettings", "ObserverTuning",
           "PoseObserver", "WaveModel",
           "WaveSettings", "backward_difference_lti", "filtered_difference_lti", "observer_option", "parse_observer",
           "parse_waves", "sea_state"]
