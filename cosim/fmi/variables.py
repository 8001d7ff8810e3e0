"""Which FMU variables become ports, of which type, and why the others do not.

Every input and output of a supported type is a port; the type is FMI 3.0's name (FMI 1.0/2.0
``Real`` is Float64, ``Integer`` Int32, ``Enumeration`` Enumeration). An FMI 3.0 array becomes
one port per element, named ``x[1]``, ``A[1,2]`` (1-based, row-major; the order of the values in
the FMI array functions), with its dimensions from the modelDescription (a dimension held by a
structural parameter takes that parameter's start value).

Ports are ordered by type group -- Float64 first, in modelDescription order, then each other
type -- so that a co-simulation step reads and writes each group with one call of its own FMI
function, and the all-Float64 case is exactly one call each way.

Not ports, with the reason :func:`port_table` returns for each: clocks and clocked variables
(scheduled execution and clocked co-simulation are not supported), and FMI 3.0 arrays whose
dimensions are unknown.
"""
from __future__ import annotations

import itertools
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from fmpy.model_description import ModelDescription, ModelVariable

from cosim.core.errors import FMUError
from cosim.core.slave import OBJECT_TYPES, PORT_TYPES, Port

__all__ = ["PortVar", "PortTable", "port_table", "port_type", "parse_start", "convert_value",
           "GROUP_ORDER", "is_discrete"]

#: FMI 1.0/2.0 type names -> port type
_FMI2_TYPES = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "String": "String",
               "Enumeration": "Enumeration"}

#: the order of the type groups of a slave's ports
GROUP_ORDER = ("Float64", "Float32", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32",
               "Enumeration", "Boolean", "Int64", "UInt64", "String", "Binary")


def port_type(var: ModelVariable, fmi_version: str) -> str | None:
    """The port type of a variable, or None when it has none (a Clock)."""
    if fmi_version.startswith(("1", "2")):
        return _FMI2_TYPES.get(var.type)
    return var.type if var.type in PORT_TYPES else None


def is_discrete(var: ModelVariable) -> bool:
    """Whether the variable may change only at events (FMI's discrete-time variables)."""
    return var.variability in ("discrete", "fixed", "tunable", "constant", "parameter") \
        or var.type not in ("Real", "Float64", "Float32")


def _to_int(v: Any) -> int:
    if isinstance(v, (float, np.floating)) and not float(v).is_integer():
        raise ValueError(f"{v} is not an integer")
    if isinstance(v, str):
        return int(v.strip())
    return int(v)


def _to_bool(v: Any) -> bool:
    if isinstance(v, str):
        s = v.strip().lower()
        if s in ("true", "1"):
            return True
        if s in ("false", "0"):
            return False
        raise ValueError(f"{v!r} is not a Boolean")
    return bool(v)


def _to_bytes(v: Any) -> bytes:
    if isinstance(v, (bytes, bytearray)):
        return bytes(v)
    if isinstance(v, str):
        return bytes.fromhex(v.strip())         # FMI 3.0 Binary start values are hex
    raise ValueError(f"{v!r} is not binary data (bytes or a hex string)")


_CONVERT: dict[str, Callable[[Any], Any]] = {
    "Float64": float, "Float32": float, "Boolean": _to_bool, "String": str, "Binary": _to_bytes,
    **{t: _to_int for t in ("Int8", "Int16", "Int32", "Int64", "UInt8", "UInt16", "UInt32", "UInt64",
                            "Enumeration")},
}

_LIMITS = {t: (np.iinfo(PORT_TYPES[t]).min, np.iinfo(PORT_TYPES[t]).max)
           for t in ("Int8", "Int16", "Int32", "Int64", "UInt8", "UInt16", "UInt32", "UInt64")}


def convert_value(value: Any, ptype: str) -> Any:
    """A user's value as the Python value of a port type (ValueError saying why not)."""
    v = _CONVERT[ptype](value)
    lim = _LIMITS.get(ptype)
    if lim is not None and not lim[0] <= v <= lim[1]:
        raise ValueError(f"{v} is outside the range of {ptype} ({lim[0]} .. {lim[1]})")
    return v


def parse_start(var: ModelVariable, ptype: str, count: int) -> list[Any]:
    """The modelDescription start value(s) of a variable (zeros when it declares none)."""
    raw = var.start
    default: Any = {"String": "", "Binary": b"", "Boolean": False}.get(ptype, 0)
    if raw in (None, ""):
        return [default] * count
    if count == 1 or ptype in ("String",):
        parts = [raw] if count == 1 else [raw] * count
    else:
        parts = str(raw).split()
        if len(parts) == 1:
            parts = parts * count
    try:
        return [convert_value(p, ptype) for p in parts[:count]] + [default] * max(0, count - len(parts))
    except ValueError:
        return [default] * count


@dataclass(frozen=True)
class PortVar:
    """The FMU variable behind a port (an array variable is behind several)."""

    var: ModelVariable
    type: str                # port type
    count: int               # number of elements (1 for a scalar)
    element: int             # index of this port's element, 0 for a scalar
    discrete: bool


@dataclass
class PortTable:
    """The ports of one causality and the variables behind them (see the module doc).

    ``groups`` lists ``(type, first port index, number of ports, variables, discrete)`` in port
    order; each variable's elements are consecutive ports.
    """

    ports: tuple[Port, ...]
    vars: tuple[PortVar, ...]
    groups: list[tuple[str, int, int, list[ModelVariable], bool]]
    unsupported: list[tuple[str, str]] = field(default_factory=list)

    def index(self, name: str) -> int:
        for i, p in enumerate(self.ports):
            if p.name == name:
                return i
        raise KeyError(name)


def _shape(var: ModelVariable, md_vars: Mapping[int, ModelVariable]) -> tuple[int, ...] | None:
    if not var.dimensions:
        return ()
    shape = []
    for d in var.dimensions:
        if d.start is not None:
            shape.append(int(d.start))
        else:
            ref = md_vars.get(d.valueReference)
            if ref is None or ref.start in (None, ""):
                return None
            shape.append(int(ref.start))
    return tuple(shape)


def _unit(var: ModelVariable) -> str:
    return var.unit or (var.declaredType.unit if var.declaredType is not None else "") or ""


def port_table(md: ModelDescription, causality: str, split_discrete: bool = False) -> PortTable:
    """Ports for the variables of one causality (``"input"`` or ``"output"``).

    ``split_discrete`` puts the discrete-time variables of a type in a group of their own, after
    the continuous-time ones (model exchange sets the former only in event mode).
    """
    by_vr = {v.valueReference: v for v in md.modelVariables}
    rows: dict[tuple[str, bool], list[tuple[ModelVariable, tuple[int, ...]]]] = {}
    unsupported: list[tuple[str, str]] = []
    for v in md.modelVariables:
        if v.causality != causality:
            continue
        t = port_type(v, md.fmiVersion)
        if t is None:
            unsupported.append((v.name, f"{v.type} variables are not supported (clocks: scheduled "
                                        "execution and clocked co-simulation are not)"))
            continue
        if getattr(v, "clocks", None):
            unsupported.append((v.name, "a clocked variable (clocked co-simulation is not supported)"))
            continue
        shape = _shape(v, by_vr)
        if shape is None:
            unsupported.append((v.name, "an array whose dimensions have no start value"))
            continue
        rows.setdefault((t, split_discrete and is_discrete(v)), []).append((v, shape))
    ports: list[Port] = []
    pvars: list[PortVar] = []
    groups: list[tuple[str, int, int, list[ModelVariable], bool]] = []
    for t in GROUP_ORDER:
        for discrete in (False, True):
            members = rows.get((t, discrete))
            if not members:
                continue
            first = len(ports)
            for v, shape in members:
                count = int(np.prod(shape)) if shape else 1
                starts = parse_start(v, t, count)
                names = [v.name] if not shape else \
                    [f"{v.name}[{','.join(str(i + 1) for i in idx)}]" for idx in itertools.product(*map(range, shape))]
                for e, (n, s) in enumerate(zip(names, starts)):
                    ports.append(Port(n, _unit(v), s, v.description or "", t))
                    pvars.append(PortVar(v, t, count, e, is_discrete(v)))
            groups.append((t, first, len(ports) - first, [v for v, _ in members], discrete))
    return PortTable(tuple(ports), tuple(pvars), groups, unsupported)


def check_settable(path: object, var: ModelVariable) -> None:
    """FMUError unless a start value may be given to ``var`` (parameter, input, initial state)."""
    if var.causality in ("output", "calculatedParameter", "independent") or var.variability == "constant":
        what = var.causality if var.causality != "local" else var.variability
        raise FMUError(f"{path}: variable {var.name!r} is {what} and cannot be set", path=str(path))
    if var.causality == "structuralParameter":
        raise FMUError(f"{path}: variable {var.name!r} is a structural parameter; changing one (FMI 3.0 "
                       "configuration mode) is not supported", path=str(path))
    if var.causality == "local" and var.initial not in ("exact", "approx", None):
        raise FMUError(f"{path}: variable {var.name!r} (local, initial={var.initial}) cannot be set",
                       path=str(path))


def element_values(value: Any, count: int) -> list[Any]:
    """A user's value for a variable of ``count`` elements as a list of that length."""
    if count == 1:
        return [value]
    vals = list(np.asarray(value, dtype=object).ravel()) if not isinstance(value, (str, bytes)) else [value]
    if len(vals) == 1:
        vals = vals * count
    if len(vals) != count:
        raise ValueError(f"expected {count} values, got {len(vals)}")
    return vals


def names_in(table: PortTable) -> Sequence[str]:
    return [p.name for p in table.ports]


__all__ += ["check_settable", "element_values", "names_in", "OBJECT_TYPES"]
