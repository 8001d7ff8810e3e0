"""``--nominal identified``: the plant identified on first use and kept in the output folder.

The result lives under ``identified/<plant>-<key>/`` (``design.toml``, ``report.md``, ``fit.png``),
keyed by the content of the FMU and of the mapping and by the identification's settings: a second
run into the same folder, or another command with the same ``--out``, reuses it; a changed FMU or
mapping is identified again. The analyses (the stability hint, the robust design's plant set) read
it here; :mod:`cosim.studies.designs.nominal` turns a command's ``--nominal`` into a design model with it.
"""
from __future__ import annotations

import hashlib
import os
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Literal, overload

from cosim.core.errors import ConfigError
from cosim.vessel.nominal import NominalModel, load_design

__all__ = ["CACHE_FOLDER", "IDENTIFY_AT", "cache_key", "file_digest", "identified_design", "identified_design_file",
           "plant_mappings"]

CACHE_FOLDER = "identified"
#: operating point of ``--nominal identified``: the vessel at rest (the scenarios' start)
IDENTIFY_AT: tuple[tuple[float, float, float], ...] = ((0.0, 0.0, 0.0),)
_VERSION = "identify-1"        # bump when the experiment or the fit changes what they give


def file_digest(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def cache_key(plant: str | os.PathLike, mapping: str | os.PathLike | None, *, fmi_version: int = 2,
              T: float = 0.01, points: Sequence[Sequence[float]] = IDENTIFY_AT) -> str:
    """sha256 of the FMU's bytes, the mapping's bytes and what the identification is asked for."""
    from cosim.vessel.plants import plant_files
    h = hashlib.sha256(_VERSION.encode())
    for f in plant_files(plant, fmi_version=fmi_version):   # a linear: plant's design file too
        h.update(file_digest(f).encode())
    if mapping is not None:
        h.update(file_digest(Path(mapping)).encode())
    h.update(repr((float(T), [tuple(map(float, p)) for p in points])).encode())
    return h.hexdigest()


def _safe(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", text)[:40] or "plant"


@overload
def identified_design(plant: str | os.PathLike, out: str | os.PathLike, *, mapping: str | os.PathLike | None = None,
                      fmi_version: int = 2, T: float = 0.01, progress=None,
                      cached_only: Literal[False] = False) -> NominalModel: ...
@overload
def identified_design(plant: str | os.PathLike, out: str | os.PathLike, *, mapping: str | os.PathLike | None = None,
                      fmi_version: int = 2, T: float = 0.01, progress=None, cached_only: bool) -> NominalModel | None: ...
def identified_design(plant: str | os.PathLike, out: str | os.PathLike, *, mapping: str | os.PathLike | None = None,
                      fmi_version: int = 2, T: float = 0.01, progress=None, cached_only: bool = False) -> NominalModel | None:
    """The plant's identified design model, from ``out/identified/`` or identified now and kept there.

    ``cached_only``: None unless it was identified before (nothing runs the FMU).
    """
    design = identified_design_file(plant, out, mapping=mapping, fmi_version=fmi_version, T=T, progress=progress,
                                    cached_only=cached_only)
    return None if design is None else load_design(design).relabel("identified")


def _identified_folder(plant: str | os.PathLike, out: str | os.PathLike, mapping, fmi_version: int, T: float) -> Path:
    from cosim.loop.closed_loop import plant_label
    key = cache_key(plant, mapping, fmi_version=fmi_version, T=T)
    return Path(out) / CACHE_FOLDER / f"{_safe(plant_label(plant))}-{key[:16]}"


@overload
def identified_design_file(plant: str | os.PathLike, out: str | os.PathLike, *,
                           mapping: str | os.PathLike | None = None, fmi_version: int = 2, T: float = 0.01,
                           progress=None, cached_only: Literal[False] = False) -> Path: ...
@overload
def identified_design_file(plant: str | os.PathLike, out: str | os.PathLike, *,
                           mapping: str | os.PathLike | None = None, fmi_version: int = 2, T: float = 0.01,
                           progress=None, cached_only: bool) -> Path | None: ...
def identified_design_file(plant: str | os.PathLike, out: str | os.PathLike, *,
                           mapping: str | os.PathLike | None = None, fmi_version: int = 2, T: float = 0.01,
                           progress=None, cached_only: bool = False) -> Path | None:
    """``out/identified/<plant>-<key>/design.toml`` of the plant, identified now unless it is there
    (``cached_only``: None then). The ``identified:PLANT`` plants of ``compare`` run this file."""
    from cosim.studies.designs.identify import run_identification
    from cosim.vessel.identification import IdentificationSettings
    folder = _identified_folder(plant, out, mapping, fmi_version, T)
    design = folder / "design.toml"
    if design.is_file():
        return design
    if cached_only:
        return None
    if progress is not None:
        progress(f"identifying {folder.name.rsplit('-', 1)[0]} (first use; kept in {folder})")
    command = (f"vessel-cosim identify --plant {plant}" + (f" --mapping {mapping}" if mapping else "")
               + f" --out {folder}")
    run_identification(str(plant), folder, mapping=str(mapping) if mapping else None, points=IDENTIFY_AT,
                       fmi_version=fmi_version, settings=IdentificationSettings(T=T), command=command)
    return design


def plant_mappings(plants: Sequence[str], mapping) -> list[str | None]:
    """One mapping per plant: ``mapping`` is one file for every FMU plant (None: none), or already
    a list with one entry (or None) per plant."""
    if mapping is None or isinstance(mapping, (str, os.PathLike)):
        return [str(mapping) if mapping is not None and str(pl).endswith(".fmu") else None for pl in plants]
    mappings = [None if m is None else str(m) for m in mapping]
    if len(mappings) != len(plants):
        raise ConfigError(f"{len(mappings)} mappings for {len(plants)} plants")
    return mappings
