"""A system description checked against its FMUs: variables, kinds, types, units, directions.

:func:`resolve` reads every component's modelDescription (no binary is loaded) and turns the
description into what the builder needs: oriented :class:`Link`\\ s with their composed linear
map, and typed start values per component. Each check names the file, element and attribute:

* every connector is a variable of the FMU, of the kind (causality) and type the file says, in a
  unit compatible with the FMU's own;
* every connection joins one output to one input of the same type, real-valued ones in units
  that convert into each other (unless the connection suppresses conversion);
* every parameter names a variable that may be set before initialisation, with a value of its
  type (a value with a unit is converted to the variable's unit).
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from cosim.core.errors import ConfigError, FMUError
from cosim.fmi.description import read_description
from cosim.fmi.units import Unit, conversion, declared_unit, equivalent, same_quantity
from cosim.fmi.variables import convert_value, port_type
from cosim.system.description import TYPE_FAMILIES, Component, Connection, SystemDescription
from cosim.system.xmlfile import SystemFileError, Where


@dataclass(frozen=True)
class Link:
    """A connection oriented from an output to an input: ``dst = a * src + b``."""

    src: tuple[str, str]
    dst: tuple[str, str]
    a: float
    b: float
    where: Where


@dataclass
class Resolved:
    """The checked system: per component its start values, and the oriented links."""

    description: SystemDescription
    parameters: dict[str, dict[str, Any]] = field(default_factory=dict)
    links: list[Link] = field(default_factory=list)
    variables: dict[str, dict[str, Any]] = field(default_factory=dict)   # component -> {name: fmpy variable}
    versions: dict[str, str] = field(default_factory=dict)               # component -> FMI version
    notes: list[str] = field(default_factory=list)                       # said to the user, not errors


def _family(fmi_type: str) -> str:
    return TYPE_FAMILIES.get(fmi_type, fmi_type.lower())


def _causality(var, version: str) -> str:
    """SSP's connector kind for an FMU variable (FMI 1.0 spells parameters with variability)."""
    c = var.causality or "local"
    if version.startswith("1"):
        if var.variability == "parameter" and c in ("input", "internal", "none", "local"):
            return "parameter"
        if var.variability == "parameter" and c == "output":
            return "calculatedParameter"
        if var.variability == "constant" and c == "output":
            return "constant"
        return {"internal": "local", "none": "local"}.get(c, c)
    return c


def _unit_of(md, var) -> Unit | None:
    return declared_unit(md, var)


def resolve(desc: SystemDescription, overrides: Mapping[str, str] | None = None) -> Resolved:
    """Check ``desc`` against its FMUs; ``overrides`` are ``{"Component.variable": "text"}`` start
    values from the command line (converted to the variable's type)."""
    out = Resolved(desc)
    mds = {}
    for comp in desc.components.values():
        try:
            md = read_description(comp.source)
        except FMUError as e:
            raise SystemFileError(comp.where, str(e)) from None
        mds[comp.name] = md
        out.versions[comp.name] = md.fmiVersion
        out.variables[comp.name] = {v.name: v for v in md.modelVariables}
        _check_connectors(comp, md, out.variables[comp.name])
        out.parameters[comp.name] = _parameters(comp, md, out.variables[comp.name])
    for c in desc.connections:
        out.links.append(_link(c, desc, mds, out.variables, out.notes))
    for key, text in (overrides or {}).items():
        comp_name, dot, var_name = key.partition(".")
        if not dot or comp_name not in desc.components:
            raise ConfigError(f"--set {key}: no component {comp_name!r} (components: {', '.join(desc.components)})")
        var = out.variables[comp_name].get(var_name)
        if var is None:
            raise ConfigError(f"--set {key}: {desc.components[comp_name].source.name} has no variable {var_name!r}")
        _check_settable(var, out.versions[comp_name], lambda msg: ConfigError(f"--set {key}: {msg}"))
        out.parameters[comp_name][var_name] = _typed(text, var, out.versions[comp_name],
                                                      lambda msg: ConfigError(f"--set {key}: {msg}"))
    return out


def _check_connectors(comp: Component, md, variables: dict) -> None:
    for con in comp.connectors.values():
        var = variables.get(con.name)
        if var is None:
            raise SystemFileError(con.where, f"the FMU {comp.source.name} of component {comp.name!r} has no "
                                             f"variable {con.name!r}")
        kind = _causality(var, md.fmiVersion)
        if con.kind is not None and con.kind != kind:
            raise SystemFileError(con.where.at("kind", con.kind),
                                  f"connector {con.name!r} is kind {con.kind} but the FMU's variable is {kind}")
        if con.type is not None and _family(con.type) != _family(var.type):
            raise SystemFileError(con.where, f"type mismatch: connector {con.name!r} is declared {con.type} but "
                                             f"the FMU's variable is {var.type}")
        fmu_unit = _unit_of(md, var)
        if con.unit is not None and fmu_unit is not None and not equivalent(con.unit, fmu_unit):
            raise SystemFileError(con.where, f"connector {con.name!r} is declared in {con.unit.name!r} but the FMU "
                                             f"gives it in {fmu_unit.name!r}")


def _check_settable(var, version: str, error) -> None:
    c = var.causality or "local"
    if var.variability == "constant":
        raise error(f"variable {var.name!r} is a constant and cannot be set")
    if version.startswith("1"):
        if not (c == "input" or var.variability == "parameter" or var.start not in (None, "")):
            raise error(f"variable {var.name!r} ({c}) has no start value to set")
        return
    if c in ("parameter", "input") or (c not in ("output", "independent") and var.initial in ("exact", "approx")):
        return
    raise error(f"variable {var.name!r} ({c}) cannot be set before initialisation")


def _typed(value: Any, var, version: str, error) -> Any:
    """``value`` (a parsed file value or command-line text) as the Python value of ``var``'s type."""
    ptype = port_type(var, version)
    if ptype is None:
        raise error(f"variables of type {var.type} cannot be set here")
    if isinstance(value, str) and ptype not in ("String", "Binary"):
        value = value.strip()
    if isinstance(value, bool) and ptype in ("Float64", "Float32"):
        raise error(f"needs a number for a {var.type} variable, got {value!r}")
    try:
        v = convert_value(value, ptype)
    except (ValueError, TypeError) as e:
        kind = "a number" if ptype in ("Float64", "Float32") else "true or false" if ptype == "Boolean" \
            else "an integer" if ptype not in ("String", "Binary") else "a value"
        raise error(f"needs {kind} for a {var.type} variable, got {value!r} ({e})") from None
    if isinstance(v, float) and not math.isfinite(v):
        raise error("needs a finite number")
    return v


def _parameters(comp: Component, md, variables: dict) -> dict[str, Any]:
    values: dict[str, Any] = {}
    for p in comp.parameters:
        var = variables.get(p.name)
        if var is None:
            raise SystemFileError(p.where, f"the FMU {comp.source.name} of component {comp.name!r} has no "
                                           f"variable {p.name!r}")

        def error(msg, where=p.where):
            return SystemFileError(where, msg)
        _check_settable(var, md.fmiVersion, error)
        if _family(p.type) != _family(var.type):
            raise SystemFileError(p.where, f"type mismatch: the value is {p.type} but the FMU's variable "
                                           f"{p.name!r} is {var.type}")
        value = _typed(p.value, var, md.fmiVersion, error)
        fmu_unit = _unit_of(md, var)
        if p.unit is not None and fmu_unit is not None and not equivalent(p.unit, fmu_unit):
            try:
                gain, bias = conversion(p.unit, fmu_unit)
            except ConfigError as e:
                raise SystemFileError(p.where, str(e)) from None
            value = gain * value + bias
        values[p.name] = value
    return values


def _link(c: Connection, desc: SystemDescription, mds: dict, variables: dict, notes: list[str]) -> Link:
    ends = []
    for comp_name, con_name in (c.a, c.b):
        comp = desc.components[comp_name]
        var = variables[comp_name].get(con_name)
        if var is None:
            raise SystemFileError(c.where, f"the FMU {comp.source.name} of component {comp_name!r} has no "
                                           f"variable {con_name!r}")
        ends.append((comp_name, con_name, var, comp.connectors.get(con_name)))
    kinds = [_causality(e[2], mds[e[0]].fmiVersion) for e in ends]
    if kinds[0] in ("output", "local") and kinds[1] == "input":
        src, dst = ends
    elif kinds[1] in ("output", "local") and kinds[0] == "input":
        dst, src = ends
    else:
        raise SystemFileError(c.where, f"a connection joins an output to an input; {ends[0][0]}.{ends[0][1]} is "
                                       f"{kinds[0]} and {ends[1][0]}.{ends[1][1]} is {kinds[1]}")
    if kinds[0] == "local" or kinds[1] == "local":
        raise SystemFileError(c.where, "connecting a local variable is not supported (only FMU outputs are "
                                       "read at communication points)")
    ts, td = port_type(src[2], mds[src[0]].fmiVersion), port_type(dst[2], mds[dst[0]].fmiVersion)
    if ts is None or td is None:
        raise SystemFileError(c.where, f"{src[2].type if ts is None else dst[2].type} variables cannot be connected")
    if ts != td:
        raise SystemFileError(c.where, f"type mismatch: {src[0]}.{src[1]} is {src[2].type} and "
                                       f"{dst[0]}.{dst[1]} is {dst[2].type}")
    if ts not in ("Float64", "Float32"):
        if (c.factor, c.offset) != (1.0, 0.0):
            raise SystemFileError(c.where, f"a LinearTransformation applies to real-valued connections, "
                                           f"not to {src[2].type}")
        return Link((src[0], src[1]), (dst[0], dst[1]), 1.0, 0.0, c.where)
    gain, bias = 1.0, 0.0
    us = (src[3].unit if src[3] is not None else None) or _unit_of(mds[src[0]], src[2])
    ud = (dst[3].unit if dst[3] is not None else None) or _unit_of(mds[dst[0]], dst[2])
    if c.suppress_unit_conversion:
        if us is not None and ud is not None and not equivalent(us, ud) and (c.factor, c.offset) == (1.0, 0.0):
            notes.append(f"{c.where}: {src[0]}.{src[1]} is in {us.name!r} and {dst[0]}.{dst[1]} in {ud.name!r}; "
                         "the value passes unconverted")
    else:
        if us is not None and ud is not None and not equivalent(us, ud):
            if same_quantity(us, ud):
                gain, bias = conversion(us, ud)
            elif c.factor != 1.0 or c.offset != 0.0:
                # a gain between two quantities (N per m/s): the transformation carries the unit
                notes.append(f"{c.where}: {us.name!r} -> {ud.name!r} do not convert into each other; "
                             f"the LinearTransformation alone maps them")
            else:
                raise SystemFileError(c.where, f"unit mismatch: {src[0]}.{src[1]} is in {us.name!r} and "
                                               f"{dst[0]}.{dst[1]} in {ud.name!r}, which do not convert into "
                                               "each other (add a LinearTransformation or set suppressUnitConversion)")
    # SSP: the unit conversion first, then target = factor * value + offset
    return Link((src[0], src[1]), (dst[0], dst[1]), c.factor * gain, c.factor * bias + c.offset, c.where)
