"""Plant mapping files: an external vessel FMU onto the project's plant interface.

A mapping (TOML, documented in ``docs/plant_mapping.md``, examples in
``docs/examples/mappings/``) says which FMU variables carry u, v, r, x, y, psi and the force and
disturbance inputs, in which units and frames; which parameters and start values to set; how
tau = (X, Y, N) becomes thruster commands for a thruster-driven FMU; and how to estimate the
velocities of an FMU that outputs positions only.

Three steps, each usable on its own:

* :func:`load_mapping` reads and checks the file itself -> :class:`PlantMapping`;
* :func:`resolve_mapping` checks it against an FMU's modelDescription (variables exist with the
  right causality, declared units agree, every required signal is mapped) -> :class:`Resolution`,
  which lists every problem and note (``vessel-cosim check-fmu`` prints them);
* :class:`MappedPlant` presents the project's plant interface around an inner FMU slave: inputs ``tau_X
  tau_Y tau_N`` (and ``tau_ext_* a_ext_*`` when mapped), outputs ``u v r`` (and ``x y psi`` when
  mapped; ``saturated`` with thrusters).

Every number in a mapping is written in the FMU's own conventions (its units, its BODY and earth
frames); ``[frames]`` says what those frames are and the mapped plant converts to Fossen's
FRD/NED and SI, which the rest of the project uses.
"""
from __future__ import annotations

from cosim.vessel.mapping.plant import MappedPlant, mapped_plant
from cosim.vessel.mapping.resolve import Resolution, ResolvedSignal, resolve_mapping
from cosim.vessel.mapping.schema import (
                                         BODY_FRAMES,
                                         EARTH_FRAMES,
                                         QUANTITY_UNIT,
                                         VELOCITY_METHODS,
                                         PlantMapping,
                                         SignalSpec,
                                         ThrusterSpec,
                                         load_mapping,
                                         parse_mapping,
)

__all__ = ["BODY_FRAMES", "EARTH_FRAMES", "MappedPlant", "PlantMapping", "QUANTITY_UNIT", "Resolution",
           "ResolvedSignal", "SignalSpec", "ThrusterSpec", "VELOCITY_METHODS", "load_mapping", "mapped_plant",
           "parse_mapping", "resolve_mapping"]
