"""Which files a plant FMU is generated from, and where its C sources are."""
from __future__ import annotations

from pathlib import Path

from cosim.vessel.resources import fmu_sources_dir

__all__ = ["C_HEADERS", "C_SOURCES", "GENERATED_HEADER", "GLUE", "GLUE_FMI1", "source_dir", "source_files"]

C_SOURCES = ("vessel_model.c", "fmu_common.c")
C_HEADERS = ("vessel_model.h", "fmu_common.h")
GLUE = {2: "fmi2_glue.c", 3: "fmi3_glue.c"}
GLUE_FMI1 = "fmi1_glue.c"
"""FMI 1.0 co-simulation glue: only :func:`build_fmu` variants use it (not a source of the
default FMUs, so adding or editing it does not rebuild them)."""
GENERATED_HEADER = "vessel_vars.h"


def source_dir() -> Path:
    """The C sources: ``fmus/src`` in a checkout, the copy in the package in an installed wheel
    (:func:`cosim.vessel.resources.fmu_sources_dir`)."""
    return fmu_sources_dir()


def source_files() -> list[Path]:
    """Everything an FMU is generated from: the C sources and the Python that writes its interface.

    Their contents make the FMU's token (:func:`~cosim.vessel.fmu_build.descriptions.token`), so a
    change to any of them rebuilds the FMU. The same bytes in a checkout and in a wheel give the
    same token, which is how a wheel's prebuilt FMUs are known to be current."""
    src = source_dir()
    here = Path(__file__).resolve().parent
    files = [src / f for f in C_SOURCES + C_HEADERS + tuple(GLUE.values())]
    return files + [here / "variables.py", here / "descriptions.py", here.parent / "model.py"]
