"""One variable of the generated plant FMUs' tables (:mod:`~cosim.vessel.fmu_build.variables` for the
paper's vessel, :mod:`~cosim.vessel.fmu_build.library_variables` for the library's): both tables are
made of it, and each reads the other's only through :func:`~cosim.vessel.fmu_build.variables.variables_for`.
"""
from __future__ import annotations

from dataclasses import dataclass

from cosim.vessel.names import PLANT_MODELS

__all__ = ["Variable"]


@dataclass(frozen=True)
class Variable:
    """One FMU variable.

    ``kind`` says where it lives in the C model: ``state`` (``x[index]``), ``aux`` (computed:
    ``c`` is a field of ``VesselAux``), ``input`` / ``param`` (``c`` is a field of
    ``VesselModel``). ``fidelities`` lists the FMUs that have it.
    """

    name: str
    vr: int
    causality: str            # output | local | input | parameter
    variability: str          # continuous | fixed
    unit: str | None
    start: float | int | None
    description: str
    kind: str                 # state | aux | input | param
    c: str                    # C field (see kind); for states the state index
    fidelities: tuple[str, ...] = PLANT_MODELS
    type: str = "Real"        # Real (Float64) | Integer (Int32)
    derivative_of: str | None = None
    minimum: int | None = None   # Integer parameters: the smallest value the FMU accepts

    def start_value(self) -> float | int:
        """The start value of an input or a parameter (each has one; the C header and the
        dependency points read it)."""
        if self.start is None:
            raise ValueError(f"FMU variable {self.name!r} ({self.kind}) has no start value")
        return self.start
