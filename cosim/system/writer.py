"""Writing system files: SSP 1.0 (``SystemStructure.ssd``, ``.ssv``) and OSP 0.1.

The files are written for the strictest reader we run them in, libcosim 0.10 (libcosimpy
0.0.6), whose SSP reader matches element names with their prefixes: the standard prefixes
(``ssd:``, ``ssc:``, ``ssv:``, ``osp:``) are used, declared once on the root element, every
connector has a type element, and no other attributes sit on container elements. Numbers are
written with ``repr`` (17 significant digits where needed), so a value read back is the value
written, bit for bit.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence

from lxml import etree

from cosim.fmi.units import BASE, Unit
from cosim.system.description import TYPE_FAMILIES, Parameter, SystemDescription
from cosim.system.osp import NS as OSP_NS
from cosim.system.osp import NS_MD as OSP_MD_NS
from cosim.system.ssp import OSP, OSP_ANNOTATION, SSC, SSD, SSV

_NSMAP = {"ssd": SSD, "ssc": SSC, "ssv": SSV, "osp": OSP}


def _num(x: object) -> str:
    return repr(float(x))  # type: ignore[arg-type]


def _q(prefix: str, name: str) -> str:
    return f"{{{_NSMAP[prefix]}}}{name}"


def _bytes(root: etree._Element) -> bytes:
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)


def _value_element(parent: etree._Element, prefix: str, p: Parameter) -> None:
    family = TYPE_FAMILIES.get(p.type, "real")
    tag = {"real": "Real", "integer": "Integer", "boolean": "Boolean", "string": "String",
           "enumeration": "Integer"}[family]
    v = p.value
    text = _num(v) if family == "real" else ("true" if v else "false") if family == "boolean" else str(v)
    el = etree.SubElement(parent, _q(prefix, tag) if prefix else tag, value=text)
    if family == "real" and p.unit is not None and prefix == "ssv":
        el.set("unit", p.unit.name)


def parameter_set(name: str, parameters: Sequence[Parameter]) -> etree._Element:
    """An ``ssv:ParameterSet`` element (for an ``.ssv`` file or inline)."""
    ps = etree.Element(_q("ssv", "ParameterSet"), nsmap={"ssv": SSV}, version="1.0", name=name)
    params = etree.SubElement(ps, _q("ssv", "Parameters"))
    for p in parameters:
        el = etree.SubElement(params, _q("ssv", "Parameter"), name=p.name)
        _value_element(el, "ssv", p)
    return ps


def write_ssv(name: str, parameters: Sequence[Parameter]) -> bytes:
    """An ``.ssv`` file."""
    return _bytes(parameter_set(name, parameters))


def _unit_element(parent: etree._Element, unit: Unit) -> None:
    u = etree.SubElement(parent, _q("ssc", "Unit"), name=unit.name)
    attrs = {b: str(e) for b, e in zip(BASE, unit.dims) if e}
    if unit.factor != 1.0:
        attrs["factor"] = _num(unit.factor)
    if unit.offset != 0.0:
        attrs["offset"] = _num(unit.offset)
    etree.SubElement(u, _q("ssc", "BaseUnit"), **attrs)


def write_ssd(desc: SystemDescription, sources: Mapping[str, str], parameter_files: Mapping[str, str] | None = None,
              *, connector_types: Mapping[tuple[str, str], str] | None = None) -> bytes:
    """``SystemStructure.ssd`` for ``desc``.

    Parameters
    ----------
    sources : mapping component -> URI of its FMU relative to the SSD (``resources/plant.fmu``)
    parameter_files : mapping component -> URI of an ``.ssv`` holding its parameters; components
        not listed get their parameters inline.
    connector_types : mapping (component, connector) -> SSP type element name; default ``Real``.
    """
    files = dict(parameter_files or {})
    types = dict(connector_types or {})
    root = etree.Element(_q("ssd", "SystemStructureDescription"), nsmap=_NSMAP, name=desc.name, version="1.0",
                         generationTool="vessel-cosim")
    system = etree.SubElement(root, _q("ssd", "System"), name=desc.name)
    elements = etree.SubElement(system, _q("ssd", "Elements"))
    units: dict[str, Unit] = {}
    for comp in desc.components.values():
        c = etree.SubElement(elements, _q("ssd", "Component"), name=comp.name, source=sources[comp.name])
        if comp.connectors:
            cons = etree.SubElement(c, _q("ssd", "Connectors"))
            for con in comp.connectors.values():
                k = etree.SubElement(cons, _q("ssd", "Connector"), name=con.name, kind=con.kind or "input")
                t = etree.SubElement(k, _q("ssc", types.get((comp.name, con.name), con.type or "Real")))
                if con.unit is not None:
                    t.set("unit", con.unit.name)
                    units[con.unit.name] = con.unit
        if comp.parameters:
            pbs = etree.SubElement(c, _q("ssd", "ParameterBindings"))
            if comp.name in files:
                etree.SubElement(pbs, _q("ssd", "ParameterBinding"), source=files[comp.name])
            else:
                pb = etree.SubElement(pbs, _q("ssd", "ParameterBinding"))
                pv = etree.SubElement(pb, _q("ssd", "ParameterValues"))
                pv.append(parameter_set(f"{comp.name}_parameters", comp.parameters))
        if comp.step_size is not None:
            anns = etree.SubElement(c, _q("ssd", "Annotations"))
            ann = etree.SubElement(anns, _q("ssc", "Annotation"), type=OSP_ANNOTATION)
            etree.SubElement(ann, _q("osp", "StepSizeHint"), value=_num(comp.step_size))
    if desc.connections:
        conns = etree.SubElement(system, _q("ssd", "Connections"))
        for cn in desc.connections:
            el = etree.SubElement(conns, _q("ssd", "Connection"), startElement=cn.a[0], startConnector=cn.a[1],
                                  endElement=cn.b[0], endConnector=cn.b[1])
            if cn.suppress_unit_conversion:
                el.set("suppressUnitConversion", "true")
            if cn.factor != 1.0 or cn.offset != 0.0:
                etree.SubElement(el, _q("ssc", "LinearTransformation"), factor=_num(cn.factor), offset=_num(cn.offset))
    if units:
        us = etree.SubElement(root, _q("ssd", "Units"))
        for u in units.values():
            _unit_element(us, u)
    exp = etree.SubElement(root, _q("ssd", "DefaultExperiment"), startTime=_num(desc.start_time))
    if desc.stop_time is not None:
        exp.set("stopTime", _num(desc.stop_time))
    if desc.step_size is not None:
        anns = etree.SubElement(exp, _q("ssd", "Annotations"))
        ann = etree.SubElement(anns, _q("ssc", "Annotation"), type=OSP_ANNOTATION)
        alg = etree.SubElement(ann, _q("osp", "Algorithm"))
        etree.SubElement(alg, _q("osp", "FixedStepAlgorithm"), baseStepSize=_num(desc.step_size))
    return _bytes(root)


def write_osp(desc: SystemDescription, sources: Mapping[str, str],
              group_connections: Sequence[tuple[tuple[str, str], tuple[str, str]]] = ()) -> bytes:
    """``OspSystemStructure.xml`` for ``desc`` (its connections as ``VariableConnection``\\ s, plus
    ``VariableGroupConnection``\\ s between ``((component, group), (component, group))``)."""
    def q(name):
        return f"{{{OSP_NS}}}{name}"

    root = etree.Element(q("OspSystemStructure"), nsmap={None: OSP_NS}, version="0.1")
    etree.SubElement(root, q("StartTime")).text = _num(desc.start_time)
    if desc.stop_time is not None:
        etree.SubElement(root, q("EndTime")).text = _num(desc.stop_time)
    if desc.step_size is not None:
        etree.SubElement(root, q("BaseStepSize")).text = _num(desc.step_size)
    etree.SubElement(root, q("Algorithm")).text = "fixedStep"
    sims = etree.SubElement(root, q("Simulators"))
    for comp in desc.components.values():
        s = etree.SubElement(sims, q("Simulator"), name=comp.name, source=sources[comp.name])
        if comp.step_size is not None:
            s.set("stepSize", _num(comp.step_size))
        if comp.parameters:
            ivs = etree.SubElement(s, q("InitialValues"))
            for p in comp.parameters:
                iv = etree.SubElement(ivs, q("InitialValue"), variable=p.name)
                family = TYPE_FAMILIES.get(p.type, "real")
                tag = {"real": "Real", "integer": "Integer", "enumeration": "Integer", "boolean": "Boolean",
                       "string": "String"}[family]
                v = p.value
                etree.SubElement(iv, q(tag), value=_num(v) if family == "real" else
                                 ("true" if v else "false") if family == "boolean" else str(v))
    if desc.connections or group_connections:
        conns = etree.SubElement(root, q("Connections"))
        for cn in desc.connections:
            vc = etree.SubElement(conns, q("VariableConnection"))
            for sim, var in (cn.a, cn.b):
                etree.SubElement(vc, q("Variable"), simulator=sim, name=var)
        for a, b in group_connections:
            gc = etree.SubElement(conns, q("VariableGroupConnection"))
            for sim, group in (a, b):
                etree.SubElement(gc, q("VariableGroup"), simulator=sim, name=group)
    return _bytes(root)


def write_osp_model_description(groups: Mapping[str, Sequence[str]], kind: str = "Generic") -> bytes:
    """``<modelName>_OspModelDescription.xml`` declaring flat variable groups ``{name: [variables]}``."""
    root = etree.Element(f"{{{OSP_MD_NS}}}OspModelDescription", nsmap={None: OSP_MD_NS}, version="0.1")
    vg = etree.SubElement(root, f"{{{OSP_MD_NS}}}VariableGroups")
    for name, variables in groups.items():
        g = etree.SubElement(vg, f"{{{OSP_MD_NS}}}{kind}", name=name)
        for v in variables:
            etree.SubElement(g, f"{{{OSP_MD_NS}}}Variable", ref=v)
    return _bytes(root)
