"""Where the plant FMUs' C sources are, and which files an FMU is generated from."""
from __future__ import annotations

from pathlib import Path

__all__ = ["C_HEADERS", "C_SOURCES", "GENERATED_HEADER", "GLUE", "GLUE_FMI1", "SOURCE_DIR", "source_files"]

SOURCE_DIR = Path(__file__).resolve().parents[3] / "fmus"
"""``fmus/``: the C sources live in ``src/``, the FMUs are written to ``build/``."""

C_SOURCES = ("vessel_model.c", "fmu_common.c")
C_HEADERS = ("vessel_model.h", "fmu_common.h")
GLUE = {2: "fmi2_glue.c", 3: "fmi3_glue.c"}
GLUE_FMI1 = "fmi1_glue.c"
"""FMI 1.0 co-simulation glue: only :func:`build_fmu` variants use it (not a source of the
default FMUs, so adding or editing it does not rebuild them)."""
GENERATED_HEADER = "vessel_vars.h"


def source_files() -> list[Path]:
    """Everything an FMU is generated from: the C sources and the Python that writes its interface.

    Their contents make the FMU's token (:func:`~cosim.vessel.fmu_build.descriptions.token`), so a
    change to any of them rebuilds the FMU."""
    src = SOURCE_DIR / "src"
    here = Path(__file__).resolve().parent
    files = [src / f for f in C_SOURCES + C_HEADERS + tuple(GLUE.values())]
    return files + [here / "variables.py", here / "descriptions.py", here.parent / "model.py"]
