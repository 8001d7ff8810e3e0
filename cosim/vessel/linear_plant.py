"""Design models as plants: the matrix plant FMU with a design file's M_hat, D_hat and f0.

A plant given as ``linear:FILE.toml`` is the project's matrix plant (``vessel_matrix.fmu``, one
binary built from the same C model as F0-F3, FMI 2.0 and 3.0) whose parameters are set, at
instantiation, from a design file (``docs/design_models.md``):

    M nu_dot + D nu = tau + tau_ext + M a_ext + f0,      eta_dot = J(psi) nu

with M = M_hat, D = D_hat and the constant force f0 (N, N, N m) that ``vessel-cosim identify``
writes into the file's ``[provenance]`` (the force that holds the operating point the model was
identified at; zero when the file has none). So an identified model runs as a plant beside the
FMU it was identified from, and a hand-written design file is a plant too.

>>> from cosim.vessel.linear_plant import LinearPlantModel
>>> model = LinearPlantModel.load("ident/design.toml")
>>> model.parameters()["M_11"]          # the FMU's start values: M_11..M_33, D_11..D_33, f0_X f0_Y f0_N
"""
from __future__ import annotations

import math
import numbers
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cosim.core.errors import ConfigError
from cosim.vessel.model import MatrixODE
from cosim.vessel.names import LINEAR_PLANT_PREFIX
from cosim.vessel.nominal import Matrix3, NominalModel, load_design

__all__ = ["LinearPlantModel", "is_linear_plant", "linear_plant_path", "linear_plant_spec", "load_linear_plant"]

Vector3 = tuple[float, float, float]


def is_linear_plant(plant: Any) -> bool:
    """Whether ``plant`` is a ``linear:FILE.toml`` plant spec."""
    return isinstance(plant, (str, os.PathLike)) and str(plant).startswith(LINEAR_PLANT_PREFIX)


def linear_plant_path(plant: str | os.PathLike) -> Path:
    """The design file of a ``linear:FILE.toml`` spec (ConfigError if the spec names none)."""
    text = str(plant)[len(LINEAR_PLANT_PREFIX):].strip()
    if not text:
        raise ConfigError(f"plant {str(plant)!r}: give the design file, e.g. linear:ident/design.toml")
    return Path(text).expanduser()


def linear_plant_spec(path: str | os.PathLike) -> str:
    """``linear:/absolute/path.toml``: the spec of a design file as a plant (hashable, picklable)."""
    return LINEAR_PLANT_PREFIX + str(Path(path).expanduser().resolve())


@dataclass(frozen=True)
class LinearPlantModel:
    """The matrix plant's parameters: M, D (3x3, SI, FRD, rows and columns u, v, r) and f0.

    Attributes
    ----------
    M : 3x3 tuple
        Mass matrix including added mass, kg / kg m / kg m^2.
    D : 3x3 tuple
        Linear damping matrix, kg/s / kg m/s / kg m^2/s.
    f0 : 3 floats
        Constant force, N, N, N m (M nu_dot + D nu = tau + f0).
    label : str
        How results name the plant (``plant`` column): ``identified:<plant>`` for a model written
        by ``vessel-cosim identify`` (with the operating point when it is not rest), else
        ``linear:<design label>``.
    source : str
        The design file, for messages.
    """

    M: Matrix3
    D: Matrix3
    f0: Vector3 = (0.0, 0.0, 0.0)
    label: str = "linear"
    source: str = field(default="", compare=False)

    @classmethod
    def from_nominal(cls, nominal: NominalModel, source: str | None = None) -> LinearPlantModel:
        """The plant of a design model; f0 from its provenance (identify writes it), else zero."""
        where = source or nominal.source or nominal.label
        prov = dict(nominal.provenance)
        f0 = _vector(prov["f0"], f"{where}: [provenance] f0") if "f0" in prov else (0.0, 0.0, 0.0)
        return cls(nominal.M_hat, nominal.D_hat, f0, _label(nominal, prov), where)

    @classmethod
    def load(cls, path: str | os.PathLike) -> LinearPlantModel:
        """The plant of a design file (checked as every design file is: ConfigError naming the field)."""
        return cls.from_nominal(load_design(Path(path)), str(path))

    def parameters(self) -> dict[str, float]:
        """Start values of the matrix plant FMU: ``M_11`` .. ``M_33``, ``D_11`` .. ``D_33``, ``f0_X f0_Y f0_N``."""
        out: dict[str, float] = {}
        for sym, matrix in (("M", self.M), ("D", self.D)):
            for i in range(3):
                for j in range(3):
                    out[f"{sym}_{i + 1}{j + 1}"] = float(matrix[i][j])
        out.update(zip(("f0_X", "f0_Y", "f0_N"), map(float, self.f0)))
        return out

    def ode(self) -> MatrixODE:
        """The reference model (:class:`cosim.vessel.model.MatrixODE`) of this plant, for solve_ivp."""
        return MatrixODE(M=np.array(self.M, float), D=np.array(self.D, float), f0=np.array(self.f0, float))


def load_linear_plant(plant: str | os.PathLike) -> LinearPlantModel:
    """The model of a ``linear:FILE.toml`` spec."""
    return LinearPlantModel.load(linear_plant_path(plant))


def _vector(value: Any, where: str) -> Vector3:
    if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple)) or len(value) != 3:
        raise ConfigError(f"{where}: expected three numbers (N, N, N m), got {value!r}"[:200])
    out = []
    for x in value:
        if isinstance(x, bool) or not isinstance(x, numbers.Real) or not math.isfinite(float(x)):
            raise ConfigError(f"{where}: expected three finite numbers (N, N, N m), got {value!r}"[:200])
        out.append(float(x))
    return out[0], out[1], out[2]


def _label(nominal: NominalModel, prov: dict[str, Any]) -> str:
    """``identified:<plant>[ u0=..]`` for a model identify wrote, else ``linear:<label>``."""
    plant = prov.get("plant")
    if isinstance(plant, str) and plant and str(prov.get("tool", "")).endswith("identify"):
        name = plant.removesuffix(".fmu").removesuffix(".toml")
        name = name.removeprefix(LINEAR_PLANT_PREFIX).rsplit("/", 1)[-1]
        nu0 = prov.get("nu0")
        point = ""
        if isinstance(nu0, list) and len(nu0) == 3 and all(isinstance(x, (int, float)) for x in nu0):
            point = "".join(f" {k}={x:g}" for k, x in zip(("u0", "v0", "r0"), nu0) if x)
        return f"identified:{name}{point}"
    return f"linear:{nominal.label}"
