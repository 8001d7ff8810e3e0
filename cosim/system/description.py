"""The neutral description of a system of FMUs, whatever file it was read from.

The SSP reader (:mod:`cosim.system.ssp`) and the OSP reader (:mod:`cosim.system.osp`) both produce
a :class:`SystemDescription`; the builder (:mod:`cosim.system.builder`) turns one into a master.
Nothing here knows XML: every object keeps the :class:`~cosim.system.xmlfile.Where` it came from,
so that the builder's checks against the FMUs (missing variable, wrong kind, unit mismatch) name the
file, the element and the attribute at fault.

Connections are written the way the formats write them: two ends, not yet oriented. SSP's
``startElement``/``endElement`` and OSP's first/second ``Variable`` do not say which end is the
output; the builder decides from the variables' causalities, as both standards say.
"""
from __future__ import annotations

import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from cosim.fmi.units import Unit
from cosim.system.xmlfile import Where

#: Variable type families. SSP 1.0 and FMI 1.0/2.0 say ``Real`` and ``Integer``, SSP 2.0 and FMI 3.0
#: name the width (``Float64``, ``Int32``); a connection joins two members of one family.
TYPE_FAMILIES: dict[str, str] = {
    "Real": "real", "Float64": "real", "Float32": "real",
    "Integer": "integer", "Int8": "integer", "UInt8": "integer", "Int16": "integer", "UInt16": "integer",
    "Int32": "integer", "UInt32": "integer", "Int64": "integer", "UInt64": "integer",
    "Boolean": "boolean", "String": "string", "Enumeration": "enumeration", "Binary": "binary",
    "Clock": "clock",
}

#: Connector kinds of SSP (OSP endpoints have none: ``None``).
KINDS = ("input", "output", "parameter", "calculatedParameter", "structuralParameter", "constant",
         "local", "inout", "unspecified")

#: SSP's ``implementation`` attribute -> the importer's ``kind`` (see cosim.fmi.importer).
IMPLEMENTATIONS = {"any": "auto", "CoSimulation": "cs", "ModelExchange": "me"}


@dataclass(frozen=True)
class Connector:
    """A connector of a component: one variable of its FMU, as the system file declares it.

    Attributes
    ----------
    name : str
        The FMU variable's name.
    kind : str or None
        SSP kind (:data:`KINDS`); None when the file does not say (OSP).
    type : str or None
        ``Real``, ``Float64``, ``Integer``, ... (:data:`TYPE_FAMILIES`); None when not given.
    unit : Unit or None
        The connector's unit when the file declares one.
    where : Where
    """

    name: str
    kind: str | None
    type: str | None
    unit: Unit | None
    where: Where


@dataclass(frozen=True)
class Parameter:
    """A start value for one FMU variable (an SSV parameter or an OSP initial value).

    ``value`` has the Python type of ``type``'s family (float, int, bool, str); ``unit`` is the
    unit the value is given in (converted to the FMU variable's unit when they differ).
    """

    name: str
    value: float | int | bool | str
    type: str
    unit: Unit | None
    where: Where


@dataclass
class Component:
    """One FMU instance of the system.

    Attributes
    ----------
    name : str
        Instance name (the ``Component`` of ``Component.variable``).
    source : Path
        The FMU file (checked to lie inside the system's folder).
    where : Where
        The component's element, its ``source`` attribute for file errors.
    implementation : str
        Importer kind: ``auto``, ``cs`` or ``me``.
    connectors : dict name -> Connector
        The declared connectors (SSP) or the variables referenced by connections (OSP).
    parameters : list of Parameter
        Start values in the order they apply (a later value for the same name wins).
    step_size : float or None
        The component's own communication step (s), when the file gives one.
    """

    name: str
    source: Path
    where: Where
    implementation: str = "auto"
    connectors: dict[str, Connector] = field(default_factory=dict)
    parameters: list[Parameter] = field(default_factory=list)
    step_size: float | None = None
    step_where: Where | None = None


@dataclass(frozen=True)
class Connection:
    """Two connectors joined, with the transformation a connection may carry.

    The value delivered is ``factor * convert(value) + offset``, where ``convert`` is the unit
    conversion between the two connectors (skipped when ``suppress_unit_conversion``), as SSP
    defines it (the conversion is applied first).
    """

    a: tuple[str, str]          #: (component, connector) of SSP's start / OSP's first variable
    b: tuple[str, str]          #: (component, connector) of SSP's end / OSP's second variable
    where: Where
    factor: float = 1.0
    offset: float = 0.0
    suppress_unit_conversion: bool = False


@dataclass
class SystemDescription:
    """A system read from a file.

    Attributes
    ----------
    name : str
    path : Path
        The file given by the user (``.ssp``, ``.ssd``, ``OspSystemStructure.xml`` or a folder).
    format : str
        ``"SSP 1.0"``, ``"SSP 2.0"`` or ``"OSP 0.1"``.
    components : dict name -> Component
    connections : list of Connection
    start_time : float
        s.
    stop_time : float or None
        s; None when the file gives none.
    step_size : float or None
        The base (master) step, s; None when the file gives none.
    step_where : Where or None
        Where the base step was read (for messages).
    ignored : list of str
        Elements skipped on purpose because they carry no meaning for a simulation (geometry,
        graphics, meta data, other tools' annotations); reported by ``simulate``.
    workdir : TemporaryDirectory or None
        The extracted archive, removed by :meth:`close`.
    """

    name: str
    path: Path
    format: str
    components: dict[str, Component] = field(default_factory=dict)
    connections: list[Connection] = field(default_factory=list)
    start_time: float = 0.0
    stop_time: float | None = None
    step_size: float | None = None
    step_where: Where | None = None
    ignored: list[str] = field(default_factory=list)
    workdir: tempfile.TemporaryDirectory | None = None

    def close(self) -> None:
        """Remove the extracted archive (if any). Idempotent."""
        if self.workdir is not None:
            self.workdir.cleanup()
            self.workdir = None
