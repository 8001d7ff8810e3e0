"""Reading what an FMU declares: its modelDescription, its binaries, its feedthrough.

fmpy parses the modelDescription (:func:`read_description` only turns its exceptions into one
line). What fmpy does not answer the way the importer needs is here: which platforms an FMU
really has a binary for (fmpy lists FMI 3.0's ``x86_64-linux`` as ``linux64``, which made every
FMI 3.0 FMU look binary-less to a check that compared the FMI 3.0 name), FMI 1.0's
DirectDependency and capability flags (fmpy skips them), and the direct feedthrough of outputs.
"""
from __future__ import annotations

import zipfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any
from xml.etree import ElementTree as ET

import fmpy
from fmpy import read_model_description
from fmpy.model_description import ModelDescription

from cosim.core.errors import FMUError
from cosim.fmi.archive import check_archive

__all__ = ["read_description", "read_xml_root", "binary_platforms", "platform_here", "has_binary_here",
           "check_platform", "model_identifier", "feedthrough_of", "undeclared_dependencies", "interface"]

KIND_ELEMENT = {"cs": "coSimulation", "me": "modelExchange", "se": "scheduledExecution"}


_READ: dict[tuple[str, int, int, int, int, int], ModelDescription] = {}
"""The descriptions read from FMU files, by the file's identity (see :func:`read_description`)."""
_READ_MAX = 64


def read_description(path: str | Path) -> ModelDescription:
    """Read and check an FMU's modelDescription; one-line FMUError on any problem.

    An FMU file is read and checked once per process while it stays the same file: the result
    is kept by the file's device, inode, size and modification and change times (ns), much as
    Python's import cache judges a source file. Opening an FMU reads its description several times
    (inspection, each instance, the mapping), and an ensemble instantiates the same FMU hundreds
    of times; fmpy's parse takes 1.5-2 ms each time. The object returned is shared: read only.
    An unzipped FMU (a directory) is read every time: its files can change without its XML."""
    path = Path(path)
    if not path.exists():
        raise FMUError(f"{path}: no such FMU file", path=str(path))
    if path.is_dir() and not (path / "modelDescription.xml").exists():
        raise FMUError(f"{path}: a directory without modelDescription.xml is not an FMU", path=str(path))
    key = None
    if path.is_file():
        st = path.stat()
        key = (str(path.resolve()), st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns)
        md = _READ.get(key)
        if md is not None:
            return md
    check_archive(path)          # members, sizes, names: before anything is read from it
    try:
        md = read_model_description(str(path), validate=False)
    except Exception as e:  # fmpy raises zipfile/lxml/plain exceptions for corrupt files
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise FMUError(f"{path}: not a readable FMU ({first})", path=str(path)) from None
    if key is not None:
        if len(_READ) >= _READ_MAX:
            _READ.pop(next(iter(_READ)))       # the oldest
        _READ[key] = md
    return md


def read_xml_root(path: Path) -> ET.Element | None:
    """The root element of an FMU's modelDescription.xml (file or unzipped directory), or None.

    For what fmpy does not parse (FMI 1.0 capability flags and DirectDependency)."""
    try:
        if path.is_dir():
            return ET.parse(path / "modelDescription.xml").getroot()
        with zipfile.ZipFile(path) as z:
            return ET.fromstring(z.read("modelDescription.xml"))
    except (OSError, KeyError, zipfile.BadZipFile, ET.ParseError):
        return None


def interface(md: ModelDescription, kind: str) -> Any:
    """The modelDescription element of an interface (``"cs"``, ``"me"``, ``"se"``), or None."""
    return getattr(md, KIND_ELEMENT[kind], None)


def model_identifier(md: ModelDescription, kind: str) -> str:
    el = interface(md, kind)
    if el is None:
        raise FMUError(f"{md.modelName}: no {kind} interface")
    return el.modelIdentifier


def _names(path: Path) -> list[str]:
    if path.is_dir():
        return [p.relative_to(path).as_posix() for p in path.rglob("*") if p.is_file()]
    try:
        with zipfile.ZipFile(path) as z:
            return z.namelist()
    except (OSError, zipfile.BadZipFile):
        return []


def binary_platforms(path: str | Path) -> list[str]:
    """The ``binaries/<platform>`` folders that hold a shared library, as the FMU names them,
    and ``c-code`` when it carries C sources."""
    names = _names(Path(path))
    plats: set[str] = set()
    for n in names:
        parts = n.split("/")
        if len(parts) == 3 and parts[0] == "binaries" and parts[2].endswith((".so", ".dll", ".dylib")):
            plats.add(parts[1])
    sources = any(n.startswith("sources/") and n.endswith(".c") for n in names)
    return (["c-code"] if sources else []) + sorted(plats)


def platform_here(fmi_version: str) -> str:
    """This machine's platform in the FMU's convention: ``linux64`` (FMI 1.0/2.0), ``x86_64-linux`` (3.0)."""
    return fmpy.platform if fmi_version.startswith(("1", "2")) else fmpy.platform_tuple


def has_binary_here(path: str | Path, md: ModelDescription, kinds: Sequence[str] = ("cs", "me")) -> bool:
    """Whether the FMU has this platform's library for one of ``kinds`` (the one fmpy loads)."""
    names = set(_names(Path(path)))
    here = platform_here(md.fmiVersion)
    for k in kinds:
        el = interface(md, k)
        if el is not None and f"binaries/{here}/{el.modelIdentifier}{fmpy.sharedLibraryExtension}" in names:
            return True
    return False


def check_platform(path: Path, md: ModelDescription, kind: str | None = None) -> None:
    """FMUError unless the FMU carries a binary for this platform (for ``kind``, or any)."""
    kinds = ("cs", "me", "se") if kind is None else (kind,)
    if has_binary_here(path, md, kinds):
        return
    plats = binary_platforms(path)
    raise FMUError(f"{path}: no binary for this platform ({platform_here(md.fmiVersion)}); the FMU has "
                   f"{', '.join(p for p in plats if p != 'c-code') or 'no binaries'}"
                   + (" and C sources (compile them with fmpy.util.compile_platform_binary)"
                      if "c-code" in plats else ""), path=str(path))


def feedthrough_of(md: ModelDescription, outputs: Sequence[Any], inputs: Sequence[Any],
                   path: str | Path | None = None) -> dict[str, tuple[str, ...]]:
    """Direct feedthrough from the ModelStructure: ``{output variable: (input variables)}``.

    A missing dependency list means 'all inputs'. FMI 1.0 has no ModelStructure: there an
    output's ``DirectDependency`` element (read from the file at ``path``; fmpy does not parse
    it) lists the inputs, and its absence means all inputs. Names are variable names (an array's
    name stands for all its elements).
    """
    input_names = tuple(v.name for v in inputs)
    deps: dict[str, tuple[str, ...]] = {}
    if md.fmiVersion == "1.0":
        direct = _fmi1_direct_dependencies(Path(path)) if path is not None else {}
        for v in outputs:
            d = direct.get(v.name)
            deps[v.name] = input_names if d is None else tuple(n for n in d if n in input_names)
        return deps
    unknowns = {u.variable.name: u for u in md.outputs}
    for v in outputs:
        u = unknowns.get(v.name)
        if u is None or u.dependencies is None:
            deps[v.name] = input_names
        else:
            deps[v.name] = tuple(d.name for d in u.dependencies if d.name in input_names)
    return deps


def undeclared_dependencies(md: ModelDescription, outputs: Sequence[Any], path: str | Path | None = None) -> set[str]:
    """The outputs (variable names) whose dependencies :func:`feedthrough_of` assumed: FMI 1.0
    outputs without a ``DirectDependency``, FMI 2.0/3.0 outputs missing from the ModelStructure
    or listed there without ``dependencies``. Their 'all inputs' is the standard's default, not
    something the FMU said."""
    if md.fmiVersion == "1.0":
        direct = _fmi1_direct_dependencies(Path(path)) if path is not None else {}
        return {v.name for v in outputs if v.name not in direct}
    unknowns = {u.variable.name: u for u in md.outputs}
    return {v.name for v in outputs if v.name not in unknowns or unknowns[v.name].dependencies is None}


def _fmi1_direct_dependencies(path: Path) -> dict[str, tuple[str, ...]]:
    """``{output: (input names)}`` for the FMI 1.0 outputs that declare a DirectDependency."""
    root = read_xml_root(path)
    if root is None:
        return {}
    out = {}
    for sv in root.iter("ScalarVariable"):
        dd = sv.find("DirectDependency")
        if dd is not None and sv.get("causality") == "output":
            out[str(sv.get("name"))] = tuple((n.text or "").strip() for n in dd.findall("Name"))
    return out


def fmi1_capabilities(path: Path) -> dict[str, bool]:
    """FMI 1.0 co-simulation capability flags (fmpy does not read them)."""
    root = read_xml_root(path)
    if root is None:
        return {}
    caps = root.find("Implementation/CoSimulation_StandAlone/Capabilities")
    if caps is None:
        caps = root.find("Implementation/CoSimulation_Tool/Capabilities")
    if caps is None:
        return {}
    return {k: caps.get(k) in ("true", "1") for k in caps.keys()}
