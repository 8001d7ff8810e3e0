"""Plant FMUs by fidelity name or by file (docs/model.md fidelity ladder).

``plant_fmu("nonlinear")`` returns a current ``vessel_nonlinear.fmu``, built on demand (see
:mod:`cosim.vessel.fmu_build`); ``plant_fmu("my_vessel.fmu")`` returns an existing FMU exported by
another tool as is (it is mapped onto the project's plant interface elsewhere).
"""
from __future__ import annotations

import os
from pathlib import Path

from cosim.core.errors import FMUError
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
