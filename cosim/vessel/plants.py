"""Plant FMUs by fidelity name, by library vessel, by file, or as a design model (docs/model.md fidelity ladder).

``plant_fmu("nonlinear")`` returns a current ``vessel_nonlinear.fmu``, built on demand (see
:mod:`cosim.vessel.fmu_build`); ``plant_fmu("supply:limited")`` the library vessel's FMU
(``vessel_supply_actuated.fmu``; :func:`plant_parameters` adds what the name implies, here the
time constants 0; :mod:`cosim.vessel.library`); ``plant_fmu("my_vessel.fmu")`` returns an existing
FMU exported by another tool as is (it is mapped onto the project's plant interface elsewhere);
``plant_fmu("linear:ident/design.toml")`` returns the matrix plant ``vessel_matrix.fmu``, which
:func:`open_plant` opens with the design file's M, D and f0 as its parameters
(:mod:`cosim.vessel.linear_plant`). A plant may also be a system file (``revolt/SystemStructure.ssd``,
an ``.ssp``, an ``OspSystemStructure.xml``: a vessel assembled from vendor FMUs), which takes a
mapping naming ``Component.variable`` (:func:`is_system_plant`, docs/plant_mapping.md).
"""
from __future__ import annotations

import dataclasses
import os
from collections.abc import Mapping

from cosim.core.errors import ConfigError
from cosim.core.slave import VariableSlave
from cosim.vessel.model import ThrusterLayout
from cosim.vessel.plant_specs import is_system_plant, plant_files, plant_fmu, plant_parameters

# what a plant spec names (its FMU, parameters, files) lives one module down, where the mapped
# plant reads it too; it is also imported from here
__all__ = ["is_system_plant", "layout_from", "open_plant", "plant_files", "plant_fmu", "plant_parameters"]


def open_plant(plant: str | os.PathLike, *, fmi_version: int = 2, parameters: Mapping[str, float] | None = None,
               mapping: str | os.PathLike | None = None, name: str = "plant", isolated: bool = False) -> VariableSlave:
    """A plant slave: a fidelity name (our FMU, built on demand), a library plant (``supply:actuated``),
    a path to an FMU, a system file (with a mapping), or ``linear:FILE.toml`` (the matrix plant with
    the design file's M, D, f0).

    With ``mapping`` (a plant mapping TOML, see docs/plant_mapping.md) an external FMU is wrapped
    so that it shows the project's plant interface (tau_* in, u v r x y psi out). ``isolated``
    runs the FMU in a worker process whatever the mapping says (after it returned Fatal here).
    """
    from cosim.vessel.library import is_library_plant
    from cosim.vessel.linear_plant import is_linear_plant
    if is_linear_plant(plant) or is_library_plant(plant):
        if mapping is not None:
            kind = "a linear: plant" if is_linear_plant(plant) else "a library plant"
            raise ConfigError(f"plant {str(plant)!r}: {kind} has the plant interface itself; "
                              f"it takes no mapping (got {mapping})")
        # the design's M, D, f0 (a library plant's rung) first, so that explicit parameters (a perturbation) win
        parameters = {**plant_parameters(plant), **(parameters or {})} or None
    if mapping is not None:
        from cosim.vessel.mapping import MappedPlant
        return MappedPlant.from_files(plant, mapping, name=name, parameters=parameters,
                                      out_of_process=True if isolated else None)
    if is_system_plant(plant):
        raise ConfigError(f"plant {str(plant)!r} is a system of FMUs: give a plant mapping (--mapping FILE) that names "
                          "its Component.variable signals (docs/plant_mapping.md, System plants)")
    from cosim.fmi.importer import open_fmu_slave
    # open_fmu_slave picks co-simulation or model exchange, and a worker process for FMUs that
    # may be instantiated only once per process; our own FMUs take the in-process CS path
    return open_fmu_slave(plant_fmu(plant, fmi_version=fmi_version), name=name, parameters=parameters,
                          out_of_process=True if isolated else "auto")


def layout_from(parameters: Mapping[str, float]) -> ThrusterLayout:
    """The F3 thruster layout of a plant from its parameter values (the rest at their defaults)."""
    names = {f.name for f in dataclasses.fields(ThrusterLayout)}
    return ThrusterLayout(**{k: float(v) for k, v in parameters.items() if k in names})
