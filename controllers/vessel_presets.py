"""Gains files of the library vessels, named ``VESSEL:NAME`` (``supply:dsta``; docs/vessels.md).

Table 3's presets (``ga-dsta``, ``dsta``, ``dsmr``) are the paper's gains for its 125 kg hull;
they stay that on every plant. A library vessel's own gains are files in
``controllers/presets/VESSEL/NAME.toml`` (shipped with the package), each with the options it was
made with (design model, TDE order and filter, reference) and a comment saying how it was made:
time-scaled from Table 3 (:mod:`controllers.scaling`) or tuned by the project's GA
(:mod:`cosim.studies.vessels.dp_tuning`). ``make_controller("supply:dsta")`` and ``--controllers
supply:dsta`` load them like any gains file.
"""
from __future__ import annotations

from pathlib import Path

__all__ = ["PRESET_DIR", "vessel_presets", "presets_of"]

PRESET_DIR = Path(__file__).resolve().parent / "presets"
"""Where the vessels' gains files are: one folder per vessel."""


def vessel_presets() -> dict[str, Path]:
    """``{"VESSEL:NAME": path}`` of every shipped gains file, sorted by name."""
    if not PRESET_DIR.is_dir():
        return {}
    found = {f"{d.name}:{f.stem}": f for d in PRESET_DIR.iterdir() if d.is_dir() for f in d.glob("*.toml")}
    return dict(sorted(found.items()))


def presets_of(vessel: str) -> list[str]:
    """The preset names of one vessel (``["supply:ga-dsta", ...]``), in the order ga-dsta, dsta, dsmr,
    tuned-dsta, tuned-dsmr, others."""
    order = {"ga-dsta": 0, "dsta": 1, "dsmr": 2, "tuned-dsta": 3, "tuned-dsmr": 4}
    names = [n for n in vessel_presets() if n.partition(":")[0] == vessel]
    return sorted(names, key=lambda n: (order.get(n.partition(":")[2], 3), n))
