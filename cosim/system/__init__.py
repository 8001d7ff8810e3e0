"""Systems of FMUs from standard files: SSP 1.0/2.0 and OSP's OspSystemStructure.xml.

>>> from cosim.system import load_system
>>> m = load_system("loop.ssp", algorithm="jacobi")
>>> result = m.run()            # start, stop and base step from the file
>>> m.terminate()

Layers inside the package, from the file to the master:

* :mod:`~cosim.system.xmlfile` (safe XML parsing, errors that name file, line, element, attribute),
  :mod:`~cosim.system.archive` (safe ``.ssp`` extraction, sources confined to the system's folder);
* the readers :mod:`~cosim.system.ssp` (with :mod:`~cosim.system.ssv` parameter sets and
  :mod:`~cosim.system.units`) and :mod:`~cosim.system.osp`, which produce the neutral
  :class:`~cosim.system.description.SystemDescription`;
* :mod:`~cosim.system.resolve` (the description checked against the FMUs' modelDescriptions),
  :mod:`~cosim.system.builder` (the :class:`SystemMaster`), :mod:`~cosim.system.staging`
  (linear maps and multi-rate latches on inputs), :mod:`~cosim.system.writer` (SSD, SSV and OSP
  files written for export), :mod:`~cosim.system.subsystem` (a system as one slave of another
  master: a vessel plant assembled from vendor FMUs).

The package needs only :mod:`cosim.core` and :mod:`cosim.fmi`; swapping in the project's
controllers and exporting closed loops live above it (:mod:`cosim.studies.systems.replace`,
:mod:`cosim.studies.systems.export`). See ``docs/systems.md``.
"""
from __future__ import annotations

from cosim.system.builder import SystemMaster, build_master, is_system_path, load_system, read_system, system_files
from cosim.system.description import Component, Connection, Connector, Parameter, SystemDescription
from cosim.system.xmlfile import SystemFileError, Where

__all__ = ["Component", "Connection", "Connector", "Parameter", "SystemDescription", "SystemFileError",
           "SystemMaster", "Where", "build_master", "is_system_path", "load_system", "read_system", "system_files"]
