"""SSP parameter sets (``ssv:ParameterSet``, in an ``.ssv`` file or inline in an SSD).

A parameter set lists named values, each typed (``Real``/``Float64`` with an optional unit,
``Integer``/``Int32``..., ``Boolean``, ``String``, ``Enumeration``); its own ``Units`` element may
define the units it uses. :func:`read_parameter_set` returns them as
:class:`~cosim.system.description.Parameter` objects in file order.
"""
from __future__ import annotations

from lxml import etree

from cosim.fmi.units import Unit
from cosim.system.description import TYPE_FAMILIES, Parameter
from cosim.system.units import read_units, resolve_unit
from cosim.system.xmlfile import (
    Document,
    SystemFileError,
    check_attributes,
    check_children,
    elements,
    local,
    namespace,
    parse_float,
    qualified,
)

SSV = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
SSC = "http://ssp-standard.org/SSP1/SystemStructureCommon"

_TOP_ATTRS = ("version", "name", "id", "description", "author", "fileversion", "copyright", "license",
              "generationTool", "generationDateAndTime")
_VALUE_TYPES = ("Real", "Float64", "Float32", "Integer", "Int8", "UInt8", "Int16", "UInt16", "Int32",
                "UInt32", "Int64", "UInt64", "Boolean", "String", "Enumeration")


def read_parameter_set(doc: Document, el: etree._Element, units: dict[str, Unit]) -> list[Parameter]:
    """The parameters of the ``ssv:ParameterSet`` element ``el`` of ``doc``.

    ``units`` are the unit definitions in scope (the SSD's); the set's own ``Units`` add to them.
    """
    if namespace(el) != SSV or local(el) != "ParameterSet":
        raise SystemFileError(doc.where(el), f"expected an ssv:ParameterSet here, found {qualified(el)}")
    check_attributes(doc, el, _TOP_ATTRS)
    version = el.get("version")
    if version not in ("1.0", "2.0"):
        raise SystemFileError(doc.where(el, "version"), "must be 1.0 or 2.0 (SSP parameter values)")
    check_children(doc, el, {"Parameters": SSV, "Units": SSV, "Enumerations": SSV, "MetaData": SSC,
                             "Signature": SSC, "Annotations": SSV},
                   ("Parameters", "Units"), ("Enumerations", "MetaData", "Signature", "Annotations"))
    scope = dict(units)
    for u in elements(el):
        if local(u) == "Units":
            scope.update(read_units(doc, u))
    out: list[Parameter] = []
    for block in elements(el):
        if local(block) != "Parameters":
            continue
        check_children(doc, block, SSV, ("Parameter",))
        for p in elements(block):
            out.append(_parameter(doc, p, scope))
    return out


def _parameter(doc: Document, p: etree._Element, units: dict[str, Unit]) -> Parameter:
    check_attributes(doc, p, ("name", "id", "description"))
    name = p.get("name")
    if not name:
        raise SystemFileError(doc.where(p).at("name"), "the required attribute name is missing or empty")
    values = [c for c in elements(p) if local(c) != "Annotations"]
    check_children(doc, p, SSV, _VALUE_TYPES, ("Annotations",))
    if len(values) != 1:
        raise SystemFileError(doc.where(p), f"a parameter needs exactly one typed value, found {len(values)}")
    v = values[0]
    kind = local(v)
    family = TYPE_FAMILIES[kind]
    allowed = {"value", "unit"} if family == "real" else {"value", "name"} if kind == "Enumeration" else {"value"}
    check_attributes(doc, v, allowed)
    raw = v.get("value")
    if raw is None:
        raise SystemFileError(doc.where(v).at("value"), "the required attribute value is missing")
    where = doc.where(v, "value")
    value: float | int | bool | str
    if family == "real":
        f = parse_float(raw)
        if f is None:
            raise SystemFileError(where, "must be a finite number")
        value = f
    elif family in ("integer", "enumeration"):
        try:
            value = int(raw.strip(), 10)
        except ValueError:
            raise SystemFileError(where, "must be an integer") from None
    elif family == "boolean":
        if raw.strip() not in ("true", "false", "1", "0"):
            raise SystemFileError(where, "must be true or false")
        value = raw.strip() in ("true", "1")
    else:
        value = raw
    unit = resolve_unit(doc, v, v.get("unit"), units) if v.get("unit") else None
    return Parameter(name, value, kind, unit, doc.where(p, "name"))
