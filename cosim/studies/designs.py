"""Design models derived from the plant: ``--nominal identified`` (and the robust design's entry).

``identified`` identifies the plant (:mod:`cosim.vessel.identification`) on first use and keeps the
result in the output folder, under ``identified/<plant>-<key>/`` (``design.toml``, ``report.md``,
``fit.png``), keyed by the content of the FMU and of the mapping and by the identification's
settings: a second run into the same folder, or another command with the same ``--out``, reuses
it; a changed FMU or mapping is identified again.

:func:`resolve_nominal` turns a command's ``--nominal`` / ``--design`` into what the controllers
take: ``(nominal, design)`` with ``design`` a :class:`~cosim.vessel.nominal.NominalModel` or None.
"""
from __future__ import annotations

import hashlib
import os
import re
from collections.abc import Sequence
from pathlib import Path

from cosim.core.errors import ConfigError
from cosim.vessel.names import DERIVED_NOMINALS
from cosim.vessel.nominal import NominalModel, load_design

__all__ = ["CACHE_FOLDER", "cache_key", "identified_design", "resolve_nominal"]

CACHE_FOLDER = "identified"
#: operating point of ``--nominal identified``: the vessel at rest (the scenarios' start)
IDENTIFY_AT: tuple[tuple[float, float, float], ...] = ((0.0, 0.0, 0.0),)
_VERSION = "identify-1"        # bump when the experiment or the fit changes what they give


def _digest(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def cache_key(plant: str | os.PathLike, mapping: str | os.PathLike | None, *, fmi_version: int = 2,
              T: float = 0.01, points: Sequence[Sequence[float]] = IDENTIFY_AT) -> str:
    """sha256 of the FMU's bytes, the mapping's bytes and what the identification is asked for."""
    from cosim.vessel.plants import plant_fmu
    h = hashlib.sha256(_VERSION.encode())
    h.update(_digest(plant_fmu(plant, fmi_version=fmi_version)).encode())
    if mapping is not None:
        h.update(_digest(Path(mapping)).encode())
    h.update(repr((float(T), [tuple(map(float, p)) for p in points])).encode())
    return h.hexdigest()


def _safe(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", text)[:40] or "plant"


def identified_design(plant: str | os.PathLike, out: str | os.PathLike, *, mapping: str | os.PathLike | None = None,
                      fmi_version: int = 2, T: float = 0.01, progress=None) -> NominalModel:
    """The plant's identified design model, from ``out/identified/`` or identified now and kept there."""
    from cosim.studies.identify import run_identification
    from cosim.vessel.identification import IdentificationSettings
    key = cache_key(plant, mapping, fmi_version=fmi_version, T=T)
    stem = Path(str(plant)).stem if str(plant).endswith(".fmu") else str(plant)
    folder = Path(out) / CACHE_FOLDER / f"{_safe(stem)}-{key[:16]}"
    design = folder / "design.toml"
    if design.is_file():
        return load_design(design).relabel("identified")
    if progress is not None:
        progress(f"identifying {stem} (first use; kept in {folder})")
    command = (f"vessel-cosim identify --plant {plant}" + (f" --mapping {mapping}" if mapping else "")
               + f" --out {folder}")
    ident = run_identification(str(plant), folder, mapping=str(mapping) if mapping else None, points=IDENTIFY_AT,
                               fmi_version=fmi_version, settings=IdentificationSettings(T=T), command=command)
    return ident.nominal.relabel("identified")


def resolve_nominal(nominal: str | None, design: str | os.PathLike | NominalModel | None, *,
                    plant: str | os.PathLike | None = None, mapping: str | os.PathLike | None = None,
                    out: str | os.PathLike | None = None, fmi_version: int = 2, T: float = 0.01,
                    progress=None) -> tuple[str | None, NominalModel | None]:
    """``(nominal, design)`` for the controllers from a command's ``--nominal`` and ``--design``.

    A built-in name passes through; ``identified`` becomes the plant's identified model
    (:func:`identified_design`, needs ``plant`` and ``out``); a design file is loaded.
    """
    if design is not None and nominal is not None:
        raise ConfigError(f"--nominal {nominal} and --design {design}: give the design model once")
    if design is not None:
        return None, design if isinstance(design, NominalModel) else load_design(design)
    if nominal == "identified":
        if plant is None or out is None:
            raise ConfigError("--nominal identified needs the plant (--plant) and an output folder (--out)")
        return None, identified_design(plant, out, mapping=mapping, fmi_version=fmi_version, T=T, progress=progress)
    if nominal in DERIVED_NOMINALS:
        raise ConfigError(f"--nominal {nominal}: not available in this command")
    return nominal, None
