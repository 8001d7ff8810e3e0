"""Nominal (design) models of the controllers: the pair (M_hat, D_hat), built in or from a file.

The controllers' design model (paper eq. 7) needs a linear model of the vessel,

    M_hat nu_dot + D_hat nu = tau          (SI, Fossen's FRD BODY frame)

The paper's vessel has three built-in pairs (``--nominal paper|diagonal|full``,
:meth:`cosim.vessel.model.VesselParameters.nominal_model`); any other vessel gets its pair from a
**design file** (TOML, ``docs/design_models.md``), written by hand, by ``vessel-cosim identify`` or
by the robust design. Two forms:

* ``[matrices]``: M_hat and D_hat as 3x3 arrays, rows and columns in the order (u, v, r);
* ``[coefficients]``: the vessel's physical and hydrodynamic coefficients in the form of the
  paper's Table 2 (``m x_g I_z X_udot ... N_r``), from which M_hat = M_RB + M_A and D_hat = D_L
  are derived (``reduce = "full"``), or the ``paper`` / ``diagonal`` reductions of them.

Both forms state their units (``[units] mass, length, time``, converted to SI here) and the BODY
frame of the numbers (``frame = "FRD"`` or ``"FLU"``). Either may give the actuators' bandwidth,
``actuator_time_constant`` (the time constant of a first-order lag between the commanded and the
delivered force, per DOF u v r or one for all, in the file's time unit; 0: no lag), which the
linear closed-loop analysis, the stability hint and the robust design put in the loop
(docs/design_models.md). What is checked: shapes, finite values, M_hat
invertible, and for the coefficients form M_RB + M_A positive definite (a physical mass matrix
is). Every mistake is one :class:`~cosim.core.errors.ConfigError` line naming the file and field.
"""
from __future__ import annotations

import math
import numbers
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt
import tomli_w

from cosim.core.errors import ConfigError
from cosim.core.values import read_toml
from cosim.fmi.units import parse_unit, same_quantity
from cosim.vessel.model import VesselParameters

__all__ = ["DesignSource", "NominalModel", "DESIGN_KEYS", "load_design", "parse_design", "design_document", "design_text",
           "save_design", "builtin_nominal", "matrix3"]

_DOF = ("u", "v", "r")
#: power of the length unit each DOF adds to an entry (the yaw row/column carries a lever arm)
_LEVER = (0, 0, 1)
_BASE_UNITS = {"mass": "kg", "length": "m", "time": "s"}
_FRAMES = ("FRD", "FLU")
#: Table 2 coefficient -> (powers of mass, length, time) of its unit
_COEFFICIENT_UNITS: dict[str, tuple[int, int, int]] = {
    "m": (1, 0, 0), "x_g": (0, 1, 0), "I_z": (1, 2, 0),
    "X_udot": (1, 0, 0), "Y_vdot": (1, 0, 0), "Y_rdot": (1, 1, 0), "N_vdot": (1, 1, 0), "N_rdot": (1, 2, 0),
    "X_u": (1, 0, -1), "Y_v": (1, 0, -1), "Y_r": (1, 1, -1), "N_v": (1, 1, -1), "N_r": (1, 2, -1),
    "X_uu": (1, -1, 0), "Y_vv": (1, -1, 0), "Y_rr": (1, 1, 0), "N_vv": (1, 1, 0), "N_rr": (1, 2, 0),
}
_REQUIRED_COEFFICIENTS = ("m", "I_z", "X_u", "Y_v", "N_r")
_REDUCTIONS = ("full", "diagonal", "paper")
#: top-level keys of a design file (a gains file's [design] table has the same, minus options)
DESIGN_KEYS = ("description", "label", "frame", "units", "matrices", "coefficients", "options", "provenance",
               "actuator_time_constant")

Matrix3 = tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]]


class DesignSource(Protocol):
    """What gives the built-in design models (``--nominal paper|diagonal|full``) of a vessel: the
    paper's :class:`~cosim.vessel.model.VesselParameters` or a library vessel
    (:class:`cosim.vessel.library.LibraryVessel`)."""

    def nominal_model(self, option: str) -> tuple[np.ndarray, np.ndarray]:
        """(M_hat, D_hat) of a built-in option (SI, FRD); ConfigError when the vessel has no such pair."""
        ...


def matrix3(a: npt.ArrayLike) -> Matrix3:
    """A 3x3 matrix as three rows of three floats (the form NominalModel keeps)."""
    m = np.asarray(a, float)
    if m.shape != (3, 3):
        raise ValueError(f"expected a 3x3 matrix, got shape {m.shape}")
    r1, r2, r3 = ((float(r[0]), float(r[1]), float(r[2])) for r in m)
    return r1, r2, r3


@dataclass(frozen=True)
class NominalModel:
    """A nominal pair (M_hat, D_hat) in SI and FRD: what the controllers' design model is built from.

    Immutable and hashable (the matrices are stored as tuples), so it travels in
    :class:`cosim.loop.jobs.LoopSpec` to worker processes and keys their caches.

    Attributes
    ----------
    M_hat : 3x3 tuple
        Mass matrix including added mass, kg / kg m / kg m^2 (rows and columns u, v, r).
    D_hat : 3x3 tuple
        Linear damping matrix, kg/s / kg m/s / kg m^2/s.
    label : str
        How runs and reports name it (the ``nominal`` column): a built-in option name, a file
        stem, ``identified`` or ``robust``.
    source : str
        Where it came from (a file, "built-in", an identification), for messages.
    tde_order : int or None
        The TDE order this model was chosen with (the robust design), used when no TDE order is
        given explicitly.
    description : str
    actuator_time_constant : 3 floats or None
        Time constant of the first-order lag between commanded and delivered force, per DOF
        (u, v, r), s; None: not stated (the analyses assume the force is delivered as commanded).
    """

    M_hat: Matrix3
    D_hat: Matrix3
    label: str = "design"
    source: str = field(default="", compare=False)
    tde_order: int | None = None
    description: str = field(default="", compare=False)
    provenance: tuple[tuple[str, Any], ...] = field(default=(), compare=False)
    actuator_time_constant: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        where = self.source or self.label
        M = _matrix(self.M_hat, f"{where}: M_hat")
        D = _matrix(self.D_hat, f"{where}: D_hat")
        _check_invertible(M, f"{where}: M_hat")
        if self.tde_order is not None and (isinstance(self.tde_order, bool) or self.tde_order not in (0, 1, 2)):
            raise ConfigError(f"{where}: tde_order = {self.tde_order!r} is not valid; choose one of 0, 1, 2")
        if self.actuator_time_constant is not None:
            object.__setattr__(self, "actuator_time_constant",
                               _time_constants(self.actuator_time_constant, f"{where}: actuator_time_constant"))
        object.__setattr__(self, "M_hat", matrix3(M))
        object.__setattr__(self, "D_hat", matrix3(D))

    @property
    def M(self) -> np.ndarray:
        """M_hat as a (3, 3) array (a copy)."""
        return np.array(self.M_hat, dtype=float)

    @property
    def D(self) -> np.ndarray:
        """D_hat as a (3, 3) array (a copy)."""
        return np.array(self.D_hat, dtype=float)

    def relabel(self, label: str) -> NominalModel:
        """The same pair under another label."""
        return NominalModel(self.M_hat, self.D_hat, label, self.source, self.tde_order, self.description,
                            self.provenance, self.actuator_time_constant)

    def with_actuator(self, time_constant) -> NominalModel:
        """The same pair with the actuators' time constant (s, one or per DOF; None: unstated)."""
        return NominalModel(self.M_hat, self.D_hat, self.label, self.source, self.tde_order, self.description,
                            self.provenance, None if time_constant is None else _time_constants(time_constant, self.label))

    def distance(self, other: NominalModel) -> tuple[float, float]:
        """Entry-wise distances (max |M - M'| / max |M'|, max |D - D'| / max |D'|) to ``other``."""
        dM = float(np.max(np.abs(self.M - other.M)) / np.max(np.abs(other.M)))
        dD = float(np.max(np.abs(self.D - other.D)) / max(np.max(np.abs(other.D)), 1e-300))
        return dM, dD


def builtin_nominal(option: str, params: DesignSource | None = None) -> NominalModel:
    """One of a vessel's built-in pairs (``paper``, ``diagonal``, ``full``) as a NominalModel
    (default: the paper vessel's; a library vessel gives its own)."""
    M, D = (params or VesselParameters()).nominal_model(option)
    return NominalModel(matrix3(M), matrix3(D), option, "built-in")


# -- checks ------------------------------------------------------------------------------------
def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ConfigError(f"{where}: expected a number, got {value!r}")
    x = float(value)
    if not math.isfinite(x):
        raise ConfigError(f"{where}: must be finite, got {x}")
    return x


def _matrix(value: Any, where: str) -> np.ndarray:
    """A finite 3x3 matrix from nested sequences (rows u, v, r)."""
    if isinstance(value, np.ndarray):
        rows = value.tolist()
    else:
        rows = value
    if isinstance(rows, (str, bytes)) or not isinstance(rows, (list, tuple)) or len(rows) != 3:
        raise ConfigError(f"{where}: expected a 3x3 matrix (three rows u, v, r of three numbers), "
                          f"got {_short(value)}")
    out = np.empty((3, 3))
    for i, row in enumerate(rows):
        if isinstance(row, (str, bytes)) or not isinstance(row, (list, tuple)) or len(row) != 3:
            raise ConfigError(f"{where}: row {_DOF[i]} must have three numbers, got {_short(row)}")
        for j, x in enumerate(row):
            out[i, j] = _number(x, f"{where}[{_DOF[i]}][{_DOF[j]}]")
    return out


def _time_constants(value: Any, where: str, scale: float = 1.0) -> tuple[float, float, float]:
    """One time constant or three (u, v, r), s, each finite and >= 0 (times ``scale`` to SI)."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    vals = list(value) if isinstance(value, (list, tuple)) else [value] * 3
    if len(vals) != 3:
        raise ConfigError(f"{where}: give one time constant or three (u, v, r), got {_short(value)}")
    out = []
    for dof, x in zip(_DOF, vals):
        t = _number(x, f"{where} ({dof})") * scale
        if t < 0:
            raise ConfigError(f"{where} ({dof}): a time constant must be >= 0 s, got {t}")
        out.append(t)
    return (out[0], out[1], out[2])


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _check_invertible(M: np.ndarray, where: str) -> None:
    # the controllers invert K_p B = K_p T M_hat^-1; a condition number beyond 1e12 leaves fewer
    # than four significant digits in M_hat^-1 (double precision)
    cond = np.linalg.cond(M)
    if not math.isfinite(cond) or cond > 1e12:
        raise ConfigError(f"{where} is singular (condition number {cond:.3g}): the controllers need "
                          f"M_hat^-1; M_hat = {M.tolist()}")


def _positive_definite(M: np.ndarray) -> bool:
    """Leading principal minors positive (the check the plant FMUs make on M = M_RB + M_A)."""
    return bool(M[0, 0] > 0 and np.linalg.det(M[:2, :2]) > 0 and np.linalg.det(M) > 0
                and np.all(np.linalg.eigvals(0.5 * (M + M.T)).real > 0))


# -- the file ------------------------------------------------------------------------------------
def _units(table: Any, where: str) -> tuple[float, float, float]:
    """``[units]`` -> SI factors of the mass, length and time units."""
    if table is None:
        raise ConfigError(f"{where}: state the units: add [units] with mass = \"kg\", length = \"m\", "
                          "time = \"s\" (or e.g. mass = \"t\" for tonnes)")
    if not isinstance(table, dict):
        raise ConfigError(f"{where}: [units] must be a table with mass, length, time")
    for k in table:
        if k not in _BASE_UNITS:
            raise ConfigError(f"{where}: [units] unknown key {k!r}; give mass, length and time")
    factors = []
    for k, base in _BASE_UNITS.items():
        if k not in table:
            raise ConfigError(f"{where}: [units] {k} is missing; state it (e.g. {k} = \"{base}\")")
        text = table[k]
        if not isinstance(text, str):
            raise ConfigError(f"{where}: [units] {k} must be a unit string such as \"{base}\", got {text!r}")
        try:
            unit = parse_unit(text)
        except ConfigError as e:
            raise ConfigError(f"{where}: [units] {k}: {e}") from None
        if not same_quantity(unit, parse_unit(base)) or unit.offset:
            raise ConfigError(f"{where}: [units] {k} = {text!r} is not a unit of {k} (like \"{base}\")")
        factors.append(unit.factor)
    return factors[0], factors[1], factors[2]


def _scale_matrix(X: np.ndarray, mass: float, length: float, time: float, time_power: int) -> np.ndarray:
    """Entries in (mass, length, time) units -> SI: M_ij ~ kg m^(l_i + l_j), D_ij ~ that / s."""
    out = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            out[i, j] = X[i, j] * mass * length ** (_LEVER[i] + _LEVER[j]) * time ** time_power
    return out


def _flu_to_frd(X: np.ndarray) -> np.ndarray:
    """FLU (y to port, z up) -> FRD: v and r change sign, so X -> S X S with S = diag(1, -1, -1)."""
    S = np.diag([1.0, -1.0, -1.0])
    return S @ X @ S


def _from_coefficients(table: Any, where: str, factors: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray, str]:
    if not isinstance(table, dict):
        raise ConfigError(f"{where}: [coefficients] must be a table of Table 2 coefficients (m, x_g, I_z, ...)")
    reduce = table.get("reduce", "full")
    if reduce not in _REDUCTIONS:
        raise ConfigError(f"{where}: [coefficients] reduce = {reduce!r} is not valid; choose one of "
                          f"{', '.join(_REDUCTIONS)}")
    values: dict[str, float] = {}
    for k, v in table.items():
        if k == "reduce":
            continue
        if k not in _COEFFICIENT_UNITS:
            raise ConfigError(f"{where}: [coefficients] unknown coefficient {k!r}; known: "
                              f"{', '.join(_COEFFICIENT_UNITS)}")
        pm, pl, pt = _COEFFICIENT_UNITS[k]
        values[k] = _number(v, f"{where}: [coefficients] {k}") * factors[0] ** pm * factors[1] ** pl * factors[2] ** pt
    missing = [k for k in _REQUIRED_COEFFICIENTS if k not in values]
    if missing:
        raise ConfigError(f"{where}: [coefficients] missing {', '.join(missing)} (needed for M_hat and D_hat)")
    # fore-aft symmetry and low speed (the paper's Table 2): N_vdot = Y_rdot, N_v = Y_r unless given
    values.setdefault("N_vdot", values.get("Y_rdot", 0.0))
    values.setdefault("N_v", values.get("Y_r", 0.0))
    defaults = {f: 0.0 for f in _COEFFICIENT_UNITS}
    p = VesselParameters(**{**defaults, **values})
    M_full = p.M
    if not _positive_definite(M_full):
        raise ConfigError(f"{where}: [coefficients] give a mass matrix M_RB + M_A that is not positive "
                          f"definite ({np.round(M_full, 6).tolist()}); added-mass derivatives are negative "
                          "(X_udot < 0) in the SNAME convention")
    M, D = p.nominal_model(reduce)
    return M, D, reduce


def parse_design(doc: Mapping[str, Any], where: str, *, allow_options: bool = True,
                 label: str | None = None) -> NominalModel:
    """A :class:`NominalModel` from a parsed design document (a design file or a gains file's [design]).

    ``where`` names the file (and table) in messages.
    """
    if not isinstance(doc, Mapping):
        raise ConfigError(f"{where}: the design must be a table")
    allowed = DESIGN_KEYS if allow_options else tuple(k for k in DESIGN_KEYS if k != "options")
    for k in doc:
        if k not in allowed:
            raise ConfigError(f"{where}: unknown field {k!r}; valid fields: {', '.join(allowed)}")
    has_m, has_c = "matrices" in doc, "coefficients" in doc
    if has_m == has_c:
        raise ConfigError(f"{where}: give the design model either as [matrices] (M_hat, D_hat) or as "
                          "[coefficients] (Table 2 form), exactly one of them")
    frame = doc.get("frame", "FRD")
    if frame not in _FRAMES:
        raise ConfigError(f"{where}: frame = {frame!r} is not valid; choose one of {', '.join(_FRAMES)}")
    factors = _units(doc.get("units"), where)
    note = ""
    if has_m:
        table = doc["matrices"]
        if not isinstance(table, dict):
            raise ConfigError(f"{where}: [matrices] must be a table with M_hat and D_hat")
        for k in table:
            if k not in ("M_hat", "D_hat"):
                raise ConfigError(f"{where}: [matrices] unknown key {k!r}; give M_hat and D_hat")
        for k in ("M_hat", "D_hat"):
            if k not in table:
                raise ConfigError(f"{where}: [matrices] {k} is missing")
        M = _scale_matrix(_matrix(table["M_hat"], f"{where}: [matrices] M_hat"), *factors, 0)
        D = _scale_matrix(_matrix(table["D_hat"], f"{where}: [matrices] D_hat"), *factors, -1)
        _check_invertible(M, f"{where}: [matrices] M_hat")
    else:
        M, D, note = _from_coefficients(doc["coefficients"], where, factors)
    if frame == "FLU":
        M, D = _flu_to_frd(M), _flu_to_frd(D)
    tde = None
    options = doc.get("options", {}) if allow_options else {}
    if not isinstance(options, dict):
        raise ConfigError(f"{where}: [options] must be a table")
    for k in options:
        if k != "tde_order":
            raise ConfigError(f"{where}: [options] unknown option {k!r}; a design file may recommend tde_order")
    if "tde_order" in options:
        tde = options["tde_order"]
        if isinstance(tde, bool) or tde not in (0, 1, 2):
            raise ConfigError(f"{where}: [options] tde_order = {tde!r} is not valid; choose one of 0, 1, 2")
    description = doc.get("description", "")
    if not isinstance(description, str):
        raise ConfigError(f"{where}: description must be a string")
    lab = doc.get("label", label or "design")
    if not isinstance(lab, str) or not lab or len(lab) > 64 or any(c in lab for c in "\n\r,"):
        raise ConfigError(f"{where}: label must be a short one-line name without commas, got {lab!r}")
    prov = doc.get("provenance", {})
    if not isinstance(prov, dict):
        raise ConfigError(f"{where}: [provenance] must be a table")
    if note and note != "full":
        description = (description + f" (reduced to the '{note}' pair)").strip()
    tc = doc.get("actuator_time_constant")
    if tc is not None:
        tc = _time_constants(tc, f"{where}: actuator_time_constant", factors[2])
    return NominalModel(matrix3(M), matrix3(D), lab, where, tde, description, tuple(sorted(prov.items())), tc)


def load_design(path: str | os.PathLike) -> NominalModel:
    """Read a design file (see the module doc); ConfigError naming the file and the field."""
    file = Path(path)
    # the project's one reader of untrusted TOML: size limit, folder, encoding and nesting checked
    doc = read_toml(file, "design file")
    return parse_design(doc, str(file), label=file.stem)


def design_document(model: NominalModel, *, with_options: bool = True) -> dict[str, Any]:
    """The TOML document of a design (matrices form, SI, FRD) readable by :func:`parse_design`."""
    doc: dict[str, Any] = {}
    if model.description:
        doc["description"] = model.description
    doc["label"] = model.label
    doc["frame"] = "FRD"
    doc["units"] = dict(_BASE_UNITS)
    doc["matrices"] = {"M_hat": [list(r) for r in model.M_hat], "D_hat": [list(r) for r in model.D_hat]}
    if model.actuator_time_constant is not None:
        doc["actuator_time_constant"] = list(model.actuator_time_constant)
    if with_options and model.tde_order is not None:
        doc["options"] = {"tde_order": model.tde_order}
    if model.provenance:
        doc["provenance"] = {k: _toml_value(v) for k, v in model.provenance}
    return doc


def _toml_value(v: Any) -> Any:
    if isinstance(v, (str, bool, int, float)):
        return v
    if isinstance(v, (list, tuple)):
        return [_toml_value(x) for x in v]
    if isinstance(v, dict):
        return {str(k): _toml_value(x) for k, x in v.items()}
    if isinstance(v, np.generic):
        return v.item()
    return str(v)


def _matrix_toml(name: str, rows: Matrix3) -> str:
    def num(x: float) -> str:
        return repr(float(x) + 0.0)       # + 0.0 turns -0.0 into 0.0
    body = ",\n".join("    [" + ", ".join(num(x) for x in row) + "]" for row in rows)
    return f"{name} = [\n{body},\n]\n"


def design_text(model: NominalModel, comment: str | None = None) -> str:
    """The design file text of ``model``: matrices one row per line, floats with ``repr`` precision."""
    doc = design_document(model)
    matrices = doc.pop("matrices")
    tail: dict[str, Any] = {k: doc.pop(k) for k in ("options", "provenance") if k in doc}
    head = "".join(f"# {line}\n".replace("# \n", "#\n") for line in comment.splitlines()) if comment else ""
    text = head + tomli_w.dumps(doc) + "\n[matrices]  # rows and columns (u, v, r); SI, FRD\n"
    text += _matrix_toml("M_hat", matrices["M_hat"]) + _matrix_toml("D_hat", matrices["D_hat"])
    if tail:
        text += "\n" + tomli_w.dumps(tail)
    return text


def save_design(path: str | Path, model: NominalModel, comment: str | None = None) -> Path:
    """Write ``model`` as a design file (atomically); the round trip through :func:`load_design` is exact."""
    from cosim.core.io import atomic_write_text
    path = Path(path)
    atomic_write_text(design_text(model, comment), path)
    return path
