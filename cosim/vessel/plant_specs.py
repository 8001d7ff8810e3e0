"""A plant spec -> what it names: its FMU (built on demand) or system file, the parameters it implies,
the files it is made of.

A spec is a fidelity name (``nonlinear``), a library plant (``supply:limited``), an ``.fmu`` file,
a system file (``.ssd``, ``.ssp``, ``OspSystemStructure.xml``) or ``linear:FILE.toml``
(:mod:`cosim.vessel.plants` says what each is and opens them as slaves). Below both
:mod:`cosim.vessel.plants` and :mod:`cosim.vessel.mapping.plant`, which read the specs through it.
"""
from __future__ import annotations

import os
from pathlib import Path

from cosim.core.errors import ConfigError, FMUError
from cosim.vessel.names import FIDELITIES, IDENTIFIED_PLANT_PREFIX, LINEAR_PLANT_PREFIX, MATRIX_PLANT, PLANT_MODELS

__all__ = ["is_system_plant", "plant_files", "plant_fmu", "plant_parameters"]


def is_system_plant(plant: object) -> bool:
    """Whether the plant spec names a system file (SSP archive, SSD, OSP ``.xml``, or a folder
    with one) rather than an FMU or a fidelity."""
    from cosim.system import is_system_path
    return isinstance(plant, (str, os.PathLike)) and not str(plant).startswith(LINEAR_PLANT_PREFIX) \
        and is_system_path(Path(plant))


def plant_fmu(plant: str | os.PathLike, fmi_version: int = 2) -> Path:
    """Path of the plant FMU ``plant``: a fidelity name (built on demand), an ``.fmu`` file, or
    ``linear:FILE.toml`` (the matrix plant, built on demand; the file is not read here).

    ``fmi_version`` (2 or 3) selects the build of our FMUs; it is ignored for a file.
    Raises :class:`~cosim.core.errors.FMUError` naming the plant if it is none of these.
    """
    from cosim.vessel.library import library_plant
    from cosim.vessel.linear_plant import is_linear_plant
    if isinstance(plant, str) and (plant in PLANT_MODELS or is_linear_plant(plant)):
        from cosim.vessel.fmu_build import fmu_path
        return fmu_path(MATRIX_PLANT if is_linear_plant(plant) else plant, fmi_version)
    lib = library_plant(plant)
    if lib is not None:
        from cosim.vessel.fmu_build import fmu_path
        return fmu_path(lib.fmu, fmi_version)
    path = Path(plant).expanduser()
    if path.suffix.lower() == ".fmu" and path.is_file():
        return path.resolve()
    if is_system_plant(plant):
        if not path.exists():
            raise FMUError(f"plant system file {str(plant)!r} does not exist")
        return path.resolve()     # a system plant: its file (open_plant opens it with a mapping)
    if path.suffix.lower() == ".fmu":
        raise FMUError(f"plant FMU file {str(plant)!r} does not exist")
    if str(plant).startswith(IDENTIFIED_PLANT_PREFIX):
        raise FMUError(f"plant {str(plant)!r}: identified:PLANT plants are made by compare (its --out keeps the "
                       "identification); elsewhere run `vessel-cosim identify --plant PLANT --out DIR` and give "
                       "linear:DIR/design.toml")
    from cosim.vessel.library import PLANT_NAMES
    raise FMUError(f"unknown plant {str(plant)!r}: give one of {', '.join(FIDELITIES)}, a library vessel "
                   f"({', '.join(PLANT_NAMES)}), the path of an existing .fmu file, a system file (.ssd, .ssp, "
                   "OspSystemStructure.xml) with --mapping, or linear:DESIGN.toml")


def plant_parameters(plant: str | os.PathLike) -> dict[str, float]:
    """The FMU parameters a plant spec implies: a ``linear:FILE.toml`` plant's M, D and f0 (the
    design file read and checked now), a library plant's (``NAME:limited``: its time constants
    0), nothing for the others."""
    from cosim.vessel.library import library_plant
    from cosim.vessel.linear_plant import is_linear_plant, load_linear_plant
    if is_linear_plant(plant):
        return load_linear_plant(plant).parameters()
    lib = library_plant(plant)
    return lib.parameters() if lib is not None else {}


def plant_files(plant: str | os.PathLike, fmi_version: int = 2) -> list[Path]:
    """The files whose bytes make the plant what it is (to key caches by content): its FMU, and
    for ``linear:FILE.toml`` the design file too."""
    from cosim.vessel.linear_plant import is_linear_plant, linear_plant_path
    if is_system_plant(plant):
        from cosim.system import system_files
        return system_files(plant_fmu(plant))
    files = [plant_fmu(plant, fmi_version=fmi_version)]
    if is_linear_plant(plant):
        path = linear_plant_path(plant)
        if not path.is_file():
            raise ConfigError(f"plant {str(plant)!r}: design file {path} not found")
        files.append(path)
    return files
