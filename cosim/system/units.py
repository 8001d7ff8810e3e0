"""Unit definitions in system files (SSP's ``Units``/``ssc:Unit``) as :class:`cosim.fmi.units.Unit`.

An SSP unit is defined as in FMI: SI base-unit exponents (kg m s A K mol cd rad), a factor and an
offset. A connector or parameter refers to a unit by name; a name that the file does not define
is parsed as a unit string (:func:`cosim.fmi.units.parse_unit`: ``m/s``, ``kn``, ``deg``), and one
that is neither is refused by name.
"""
from __future__ import annotations

from lxml import etree

from cosim.core.errors import ConfigError
from cosim.fmi.units import BASE, Unit, parse_unit
from cosim.system.xmlfile import (
    Document,
    SystemFileError,
    check_attributes,
    check_children,
    elements,
    float_attr,
    local,
)

SSC = "http://ssp-standard.org/SSP1/SystemStructureCommon"


def read_units(doc: Document, el: etree._Element) -> dict[str, Unit]:
    """``{name: Unit}`` of a ``Units`` element (``ssc:Unit`` children, in SSD and SSV files)."""
    out: dict[str, Unit] = {}
    check_children(doc, el, SSC, ("Unit",))
    for u in elements(el):
        check_attributes(doc, u, ("name", "id", "description"))
        name = u.get("name")
        if not name:
            raise SystemFileError(doc.where(u).at("name"), "the required attribute name is missing or empty")
        check_children(doc, u, SSC, ("BaseUnit",), ("Annotations",))
        base = [b for b in elements(u) if local(b) == "BaseUnit"]
        if len(base) != 1:
            raise SystemFileError(doc.where(u), "a unit needs exactly one BaseUnit")
        b = base[0]
        check_attributes(doc, b, BASE + ("factor", "offset"))
        dims = []
        for k in BASE:
            raw = b.get(k, "0")
            try:
                e = int(raw)
            except ValueError:
                raise SystemFileError(doc.where(b, k), "must be an integer exponent") from None
            if abs(e) > 16:
                raise SystemFileError(doc.where(b, k), "an exponent beyond +-16 is refused")
            dims.append(e)
        factor = float_attr(doc, b, "factor", 1.0)
        if factor == 0.0:
            raise SystemFileError(doc.where(b, "factor"), "must not be zero")
        out[name] = Unit(name, tuple(dims), factor, float_attr(doc, b, "offset", 0.0))
    return out


def resolve_unit(doc: Document, el: etree._Element, name: str, units: dict[str, Unit]) -> Unit:
    """The unit called ``name`` (attribute ``unit`` of ``el``): defined in the file, or a known
    unit string."""
    if name in units:
        return units[name]
    try:
        return parse_unit(name)
    except ConfigError:
        raise SystemFileError(doc.where(el, "unit"), "is neither defined in the file's Units nor a known unit") from None
