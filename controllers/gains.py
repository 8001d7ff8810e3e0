"""Typed controller gains, the paper's Table 3 presets, and TOML gains files.

All gains are diagonal matrices and are stored as 3-tuples of their diagonal entries in the DOF
order (u, v, r) = (surge, sway, yaw). The GA (docs/tuning.md) sees them as flat gene vectors:
``DSTAGains`` has 15 genes (K_p, K_1, K_2, Omega_1, Omega_2), ``DSMRGains`` 9 (K_p, q, epsilon).

A gains file looks like::

    law = "dsta"
    [gains]
    K_p = [0.4, 0.4, 0.4]
    K_1 = [0.5, 0.5, 0.5]
    K_2 = [0.3, 0.3, 0.3]
    Omega_1 = [0.02, 0.02, 0.02]
    Omega_2 = [0.02, 0.02, 0.01]
    [options]            # optional: defaults for make_controller
    nominal = "paper"
    tde_order = 2
    reference = "preview"
    tde_input = "delivered"   # optional; without it the closed loop chooses from the plant
    tde_filter = 10.0         # optional, s (or [u, v, r]): a low-pass filter on the TDE's estimate (0: none)

and may carry its own design model instead of ``nominal`` (the tables of a design file,
docs/design_models.md)::

    [design]
    units = { mass = "kg", length = "m", time = "s" }
    matrices = { M_hat = [[...], [...], [...]], D_hat = [[...], [...], [...]] }
"""
from __future__ import annotations

import math
import numbers
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, TypeVar

import numpy as np
import numpy.typing as npt
import tomli_w

from controllers.tde import TDE_INPUTS, TDE_ORDERS, check_filter_time, filter_option
from cosim.core.errors import ConfigError
from cosim.core.values import describe, read_toml
from cosim.vessel.names import NOMINAL_OPTIONS
from cosim.vessel.nominal import NominalModel, design_document, parse_design

__all__ = ["DOF", "DSTAGains", "DSMRGains", "Gains", "GAINS_TYPES", "PRESETS", "OPTION_CHOICES", "REFERENCE_OPTIONS",
           "load_gains", "save_gains", "check_options"]

DOF = ("u", "v", "r")
"""Degrees of freedom in the order of every gain's diagonal."""

Diag3 = tuple[float, float, float]


def _diag3(value: Any, where: str, positive: bool = False) -> Diag3:
    """Validate one diagonal gain: 3 finite, normal real numbers (> 0 if ``positive``).

    Subnormal entries (nonzero, below 2.2e-308 in magnitude) are refused: a subnormal K_p makes
    K_p B singular, and no control law means anything at that scale.
    """
    if isinstance(value, (str, bytes)) or not isinstance(value, (Sequence, np.ndarray)):
        raise ConfigError(f"{where}: expected 3 numbers (diagonal for u, v, r), got {describe(value)}")
    if len(value) != 3:
        raise ConfigError(f"{where}: expected 3 numbers (diagonal for u, v, r), got {len(value)}")
    out = []
    for dof, x in zip(DOF, value):
        if isinstance(x, bool) or not isinstance(x, numbers.Real):
            raise ConfigError(f"{where}: entry {dof} must be a number, got {describe(x)}")
        try:
            x = float(x)
        except OverflowError:
            raise ConfigError(f"{where}: entry {dof} is out of range, got {describe(x)}") from None
        if not math.isfinite(x):
            raise ConfigError(f"{where}: entry {dof} must be finite, got {x}")
        if x != 0.0 and abs(x) < sys.float_info.min:
            raise ConfigError(f"{where}: entry {dof} = {x!r} is subnormal; give 0 or a normal number")
        if positive and not x > 0.0:
            raise ConfigError(f"{where}: entry {dof} must be > 0, got {x}")
        out.append(x)
    return (out[0], out[1], out[2])


def _shown(value: Any) -> str:
    """``'pid'``, ``3``, ``True`` as written; anything else by kind (``array ['dsta']``)."""
    if isinstance(value, (str, bool, float)) or (isinstance(value, int) and abs(value) < 10**30):
        return repr(value) if not isinstance(value, str) or len(value) <= 40 else repr(value[:37] + "...")
    return describe(value)


_G = TypeVar("_G", bound="_DiagonalGains")


class _DiagonalGains:
    """Shared behaviour of the gain dataclasses (validation, gene vectors)."""

    law: ClassVar[str]
    FIELDS: ClassVar[tuple[str, ...]]
    GENE_NAMES: ClassVar[tuple[str, ...]]
    #: fields that must be strictly positive (K_p: (K_p B)^-1 must exist, eq. 12)
    POSITIVE: ClassVar[tuple[str, ...]] = ("K_p",)

    def __post_init__(self) -> None:
        for name in self.FIELDS:
            where = f"{type(self).__name__}.{name}"
            object.__setattr__(self, name, _diag3(getattr(self, name), where, name in self.POSITIVE))

    def to_vector(self) -> np.ndarray:
        """The gene vector, fields in :attr:`FIELDS` order, each as (u, v, r)."""
        return np.array([x for name in self.FIELDS for x in getattr(self, name)], dtype=float)

    @classmethod
    def from_vector(cls: type[_G], x: npt.ArrayLike) -> _G:
        """Inverse of :meth:`to_vector`; raises ConfigError on a wrong length or bad value."""
        genes = np.asarray(x, dtype=float).ravel()
        n = len(cls.GENE_NAMES)
        if genes.size != n:
            raise ConfigError(f"{cls.__name__}.from_vector: expected {n} genes "
                              f"({', '.join(cls.GENE_NAMES)}), got {genes.size}")
        return cls(**{name: tuple(genes[3 * i:3 * i + 3]) for i, name in enumerate(cls.FIELDS)})

    def as_dict(self) -> dict[str, list[float]]:
        """``{field: [u, v, r]}``, as written to a gains file."""
        return {name: list(getattr(self, name)) for name in self.FIELDS}


def _genes(fields: Sequence[str]) -> tuple[str, ...]:
    return tuple(f"{f}_{d}" for f in fields for d in DOF)


@dataclass(frozen=True)
class DSTAGains(_DiagonalGains):
    """Gains of the discrete super-twisting law (paper eqs. 8, 11-13, 17), diagonals (u, v, r).

    Attributes
    ----------
    K_p : sliding-surface gain, s = K_p e (eq. 8); > 0. s has the units of e weighted by K_p.
    K_1 : linear contraction of s per sample (eq. 11), dimensionless (0 < K_1 < 1 in the paper).
    K_2 : decay of the integral state zeta per sample (eq. 11), dimensionless.
    Omega_1 : gain of the |s|^(1/2) sgn s term, 1/s (times T in eq. 11).
    Omega_2 : gain of the sgn s term driving zeta, 1/s (times T in eq. 11).
    """

    K_p: Diag3
    K_1: Diag3
    K_2: Diag3
    Omega_1: Diag3
    Omega_2: Diag3

    law: ClassVar[str] = "dsta"
    FIELDS: ClassVar[tuple[str, ...]] = ("K_p", "K_1", "K_2", "Omega_1", "Omega_2")
    GENE_NAMES: ClassVar[tuple[str, ...]] = _genes(FIELDS)


@dataclass(frozen=True)
class DSMRGains(_DiagonalGains):
    """Gains of Gao's reaching law s(k+1) = (I - qT) s(k) - eps T sgn s(k), diagonals (u, v, r).

    Attributes
    ----------
    K_p : sliding-surface gain, s = K_p e (eq. 8); > 0.
    q : exponential reaching rate, 1/s (|1 - q T| < 1 for convergence).
    epsilon : switching gain, units of s per second.
    """

    K_p: Diag3
    q: Diag3
    epsilon: Diag3

    law: ClassVar[str] = "dsmr"
    FIELDS: ClassVar[tuple[str, ...]] = ("K_p", "q", "epsilon")
    GENE_NAMES: ClassVar[tuple[str, ...]] = _genes(FIELDS)


Gains = DSTAGains | DSMRGains

GAINS_TYPES: dict[str, type[DSTAGains] | type[DSMRGains]] = {cls.law: cls for cls in (DSTAGains, DSMRGains)}
"""Control-law name -> its gains dataclass."""

PRESETS: dict[str, Gains] = {
    # Table 3 of the paper, exactly as docs/controllers.md transcribes it.
    "ga-dsta": DSTAGains(K_p=(0.0023, 0.1006, 0.3481), K_1=(0.0081, 0.0145, 0.0037),
                         K_2=(0.8750, 0.8628, 0.3212), Omega_1=(0.0009, 0.0008, 0.0006),
                         Omega_2=(0.0009, 0.0003, 0.0008)),
    "dsta": DSTAGains(K_p=(0.4, 0.4, 0.4), K_1=(0.5, 0.5, 0.5), K_2=(0.3, 0.3, 0.3),
                      Omega_1=(0.02, 0.02, 0.02), Omega_2=(0.02, 0.02, 0.01)),
    "dsmr": DSMRGains(K_p=(0.8, 0.8, 0.8), q=(20.0, 20.0, 20.0), epsilon=(0.02, 0.02, 0.02)),
}
"""The paper's Table 3 gain sets by controller name."""

REFERENCE_OPTIONS = ("preview", "causal")
"""``v_d+`` in the control law: v_d(k+1) (eq. 17 as written) or v_d(k) (docs/controllers.md)."""

OPTION_CHOICES: dict[str, tuple] = {
    "nominal": NOMINAL_OPTIONS,
    "tde_order": TDE_ORDERS,
    "reference": REFERENCE_OPTIONS,
    "tde_input": TDE_INPUTS,
}
"""Controller options a gains file may set, with their valid values."""

def _filter_value(value: Any, where: str) -> float | list[float]:
    return filter_option(check_filter_time(value, where))


VALUE_OPTIONS: dict[str, Any] = {"tde_filter": _filter_value}
"""Controller options with a value rather than a choice, and the check of each (returns the value)."""


def check_options(options: Mapping[str, Any], where: str = "options") -> dict[str, Any]:
    """Validate controller options (keys and values of :data:`OPTION_CHOICES`); returns a copy."""
    out: dict[str, Any] = {}
    for key, value in options.items():
        if key in VALUE_OPTIONS:
            out[key] = VALUE_OPTIONS[key](value, f"{where}: {key}")
            continue
        if key not in OPTION_CHOICES:
            raise ConfigError(f"{where}: unknown option {key!r}; valid options: "
                              f"{', '.join((*OPTION_CHOICES, *VALUE_OPTIONS))}")
        choices = OPTION_CHOICES[key]
        # bool is an int in Python; `tde_order = true` must not pass as 1; a list is unhashable
        if isinstance(value, bool) or not isinstance(value, (str, int)) or value not in choices:
            raise ConfigError(f"{where}: {key} = {_shown(value)} is not valid; choose one of "
                              f"{', '.join(map(str, choices))}")
        out[key] = value
    return out


def load_gains(path: str | Path) -> tuple[str, Gains, dict[str, Any]]:
    """Read a gains TOML file -> ``(law, gains, options)``.

    ``options`` holds the validated ``[options]``, plus ``"design"`` (a
    :class:`~cosim.vessel.nominal.NominalModel`) when the file carries a ``[design]`` table.

    Every mistake (missing file, bad TOML, unknown or missing field, wrong length, non-finite or
    non-positive K_p, bad option) raises :class:`~cosim.core.errors.ConfigError` naming file and field.
    """
    path = Path(path)
    doc = read_toml(path, "gains file")

    unknown = set(doc) - {"law", "gains", "options", "design"}
    if unknown:
        raise ConfigError(f"{path}: unknown field {sorted(unknown)[0]!r}; "
                          "valid top-level fields: law, gains, options, design")
    law = doc.get("law")
    if law is None:
        raise ConfigError(f"{path}: missing field 'law'; choose one of {', '.join(GAINS_TYPES)}")
    if not isinstance(law, str) or law not in GAINS_TYPES:
        raise ConfigError(f"{path}: law = {_shown(law)} is not valid; choose one of {', '.join(GAINS_TYPES)}")
    cls = GAINS_TYPES[law]

    table = doc.get("gains")
    if table is None:
        raise ConfigError(f"{path}: missing table [gains] with {', '.join(cls.FIELDS)}")
    if not isinstance(table, dict):
        raise ConfigError(f"{path}: gains must be a table [gains] with {', '.join(cls.FIELDS)}, "
                          f"got {describe(table)}")
    for key in table:
        if key not in cls.FIELDS:
            raise ConfigError(f"{path}: [gains] unknown field {key!r} for law {law!r}; "
                              f"valid fields: {', '.join(cls.FIELDS)}")
    values = {}
    for name in cls.FIELDS:
        if name not in table:
            raise ConfigError(f"{path}: [gains] missing field {name!r} (law {law!r} needs "
                              f"{', '.join(cls.FIELDS)})")
        values[name] = _diag3(table[name], f"{path}: [gains] {name}", name in cls.POSITIVE)
    gains = cls(**values)

    options = doc.get("options", {})
    if not isinstance(options, dict):
        raise ConfigError(f"{path}: 'options' must be a table [options], got {describe(options)}")
    options = check_options(options, f"{path}: [options]")
    if "design" in doc:
        if "nominal" in options:
            raise ConfigError(f"{path}: [options] nominal and a [design] table both give the design model; "
                              "keep one of them")
        options["design"] = parse_design(doc["design"], f"{path}: [design]", allow_options=False,
                                         label=f"{path.stem}")
    return law, gains, options


def save_gains(path: str | Path, law: str, gains: Gains, options: Mapping[str, Any] | None = None,
               comment: str | None = None) -> Path:
    """Write a gains TOML file readable by :func:`load_gains`; returns the path.

    ``comment`` (possibly several lines) is written as ``#`` lines at the top, e.g. the GA run
    that produced the gains. Floats are written with ``repr`` precision, so the round trip is exact.
    """
    path = Path(path)
    if law not in GAINS_TYPES:
        raise ConfigError(f"{path}: law = {law!r} is not valid; choose one of {', '.join(GAINS_TYPES)}")
    if not isinstance(gains, GAINS_TYPES[law]):
        raise ConfigError(f"{path}: law {law!r} needs {GAINS_TYPES[law].__name__}, "
                          f"got {type(gains).__name__}")
    doc: dict[str, Any] = {"law": law, "gains": gains.as_dict()}
    options = dict(options or {})
    design = options.pop("design", None)
    if design is not None:
        if not isinstance(design, NominalModel):
            raise ConfigError(f"{path}: the design must be a NominalModel, got {type(design).__name__}")
        options.pop("nominal", None)       # the design's label is its nominal option
    if options:
        doc["options"] = check_options(options, f"{path}: [options]")
    if design is not None:
        doc["design"] = design_document(design, with_options=False)
    head = "".join(f"# {line}\n".replace("# \n", "#\n") for line in comment.splitlines()) if comment else ""
    path.write_text(head + tomli_w.dumps(doc), encoding="utf-8")
    return path

