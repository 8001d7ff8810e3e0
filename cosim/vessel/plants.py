"""Plant FMUs by fidelity name or by file (docs/model.md fidelity ladder).

``plant_fmu("nonlinear")`` returns a current ``vessel_nonlinear.fmu``, built on demand (see
:mod:`cosim.vessel.fmu_build`); ``plant_fmu("my_vessel.fmu")`` returns an existing FMU exported by
another tool as is (it is mapped onto the project's plant interface elsewhere).
"""
from __future__ import annotations

import dataclasses
import os
from collections.abc import Mapping
from pathlib import Path

from cosim.core.errors import FMUError
from cosim.core.slave import Slave
from cosim.vessel.model import ThrusterLayout
from cosim.vessel.names import FIDELITIES


def plant_fmu(plant: str | os.PathLike, fmi_version: int = 2) -> Path:
    """Path of the plant FMU ``plant``: a fidelity name (built on demand) or an ``.fmu`` file.

    ``fmi_version`` (2 or 3) selects the build of a fidelity; it is ignored for a file.
    Raises :class:`~cosim.core.errors.FMUError` naming the plant if it is neither.
    """
    if isinstance(plant, str) and plant in FIDELITIES:
        from cosim.vessel.fmu_build import fmu_path
        return fmu_path(plant, fmi_version)
    path = Path(plant).expanduser()
    if path.suffix.lower() == ".fmu" and path.is_file():
        return path.resolve()
    if path.suffix.lower() == ".fmu":
        raise FMUError(f"plant FMU file {str(plant)!r} does not exist")
    raise FMUError(f"unknown plant {str(plant)!r}: give one of {', '.join(FIDELITIES)} "
                   "or the path of an existing .fmu file")


def open_plant(plant: str | os.PathLike, *, fmi_version: int = 2, parameters: Mapping[str, float] | None = None,
               mapping: str | os.PathLike | None = None, name: str = "plant", isolated: bool = False) -> Slave:
    """A plant slave: a fidelity name (our FMU, built on demand) or a path to an FMU.

    With ``mapping`` (a plant mapping TOML, see docs/plant_mapping.md) an external FMU is wrapped
    so that it shows the project's plant interface (tau_* in, u v r x y psi out). ``isolated``
    runs the FMU in a worker process whatever the mapping says (after it returned Fatal here).
    """
    if mapping is not None:
        from cosim.vessel.mapping import MappedPlant
        return MappedPlant.from_files(plant, mapping, name=name, parameters=parameters,
                                      out_of_process=True if isolated else None)
    from cosim.fmi.importer import open_fmu_slave
    # open_fmu_slave picks co-simulation or model exchange, and a worker process for FMUs that
    # may be instantiated only once per process; our own FMUs take the in-process CS path
    return open_fmu_slave(plant_fmu(plant, fmi_version=fmi_version), name=name, parameters=parameters,
                          out_of_process=True if isolated else "auto")


def layout_from(parameters: Mapping[str, float]) -> ThrusterLayout:
    """The F3 thruster layout of a plant from its parameter values (the rest at their defaults)."""
    names = {f.name for f in dataclasses.fields(ThrusterLayout)}
    return ThrusterLayout(**{k: float(v) for k, v in parameters.items() if k in names})
