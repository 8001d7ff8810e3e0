"""Import of FMUs exported by any tool: pick the interface and the process, inspect the file.

:func:`open_fmu_slave` is the one entry point that turns an ``.fmu`` file into a slave:

* co-simulation (FMI 1.0, 2.0, 3.0) -> :class:`~cosim.fmi.cs_slave.FMUSlave`;
* model exchange (FMI 2.0, 3.0) -> :class:`~cosim.fmi.me_slave.MEFMUSlave` (RK4 or CVode);
* either one in a worker process (:class:`~cosim.fmi.process_slave.ProcessSlave`) when the FMU may
  be instantiated only once per process, or when asked; in-process is the default, and fast.

:func:`inspect_fmu` reads what a user needs to know before plugging an FMU in (version,
interfaces, platforms, capability flags, variables with units); ``vessel-cosim check-fmu``
prints it.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import fmpy

from cosim.core.errors import ConfigError, FMUError
from cosim.core.slave import Slave
from cosim.fmi.cs_slave import read_description, read_xml_root

KINDS = ("auto", "cs", "me")
OUT_OF_PROCESS = ("auto", True, False)

_FLAGS = ("canGetAndSetFMUstate", "canSerializeFMUstate", "canBeInstantiatedOnlyOncePerProcess",
          "canHandleVariableCommunicationStepSize", "needsExecutionTool",
          "providesDirectionalDerivative")


@dataclass
class VariableInfo:
    """One variable as the modelDescription declares it."""

    name: str
    causality: str
    variability: str
    type: str
    unit: str
    start: str | None
    description: str


@dataclass
class FMUInfo:
    """What an FMU declares (see :func:`inspect_fmu`).

    Attributes
    ----------
    path : Path
    fmi_version : str
        ``"1.0"``, ``"2.0"``, ``"3.0"``.
    model_name, generation_tool : str
    kinds : tuple of str
        ``"CS"`` and/or ``"ME"``.
    platforms : list of str
        Binary platforms inside (and ``c-code`` for sources).
    platform_here : str
        This machine's platform name in the FMU's convention.
    flags : dict kind -> {flag: bool}
        Capability flags per interface (FMI 1.0 co-simulation: from its Capabilities element).
    variables : list of VariableInfo
    n_event_indicators : int
    """

    path: Path
    fmi_version: str
    model_name: str
    generation_tool: str
    kinds: tuple[str, ...]
    platforms: list[str]
    platform_here: str
    flags: dict[str, dict[str, bool]] = field(default_factory=dict)
    variables: list[VariableInfo] = field(default_factory=list)
    n_event_indicators: int = 0

    @property
    def has_binary_here(self) -> bool:
        return self.platform_here in self.platforms

    def only_once(self, kind: str) -> bool:
        return bool(self.flags.get(kind.upper(), {}).get("canBeInstantiatedOnlyOncePerProcess"))

    def by_causality(self, causality: str) -> list[VariableInfo]:
        return [v for v in self.variables if v.causality == causality]


def _fmi1_capabilities(path: Path) -> dict[str, bool]:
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


def inspect_fmu(path: str | Path) -> FMUInfo:
    """Read an FMU's declarations without loading its binary (FMUError if it is unreadable)."""
    path = Path(path)
    md = read_description(path)
    kinds = tuple(k for k, el in (("CS", md.coSimulation), ("ME", md.modelExchange)) if el is not None)
    flags: dict[str, dict[str, bool]] = {}
    for k, el in (("CS", md.coSimulation), ("ME", md.modelExchange)):
        if el is not None:
            flags[k] = {f: bool(getattr(el, f, False)) for f in _FLAGS if hasattr(el, f)}
    if md.fmiVersion == "1.0" and "CS" in kinds:
        caps = _fmi1_capabilities(path)
        flags["CS"].update({k: v for k, v in caps.items() if k in _FLAGS})
        flags["CS"]["canGetAndSetFMUstate"] = False      # FMI 1.0 has no FMU-state functions
    here = fmpy.platform if md.fmiVersion.startswith(("1", "2")) else fmpy.platform_tuple
    try:
        platforms = list(fmpy.supported_platforms(str(path)))
    except Exception:  # noqa: BLE001 - a corrupt zip was already reported by read_description
        platforms = []
    variables = []
    for v in md.modelVariables:
        unit = v.unit or (v.declaredType.unit if getattr(v, "declaredType", None) is not None else "") or ""
        variables.append(VariableInfo(v.name, v.causality or "local", v.variability or "", v.type, unit,
                                      None if v.start in (None, "") else str(v.start), v.description or ""))
    return FMUInfo(path=path, fmi_version=md.fmiVersion, model_name=md.modelName or "",
                   generation_tool=md.generationTool or "", kinds=kinds, platforms=platforms,
                   platform_here=here, flags=flags, variables=variables,
                   n_event_indicators=int(md.numberOfEventIndicators or 0))


def choose_kind(info: FMUInfo, kind: str = "auto") -> str:
    """``"cs"`` or ``"me"`` for an FMU: co-simulation when it has it, unless asked otherwise."""
    k = str(kind).lower()
    if k not in KINDS:
        raise ConfigError(f"FMU interface {kind!r} is not one of {', '.join(KINDS)}")
    if k == "auto":
        if "CS" in info.kinds:
            return "cs"
        if "ME" in info.kinds:
            return "me"
        raise FMUError(f"{info.path}: the FMU declares neither co-simulation nor model exchange")
    if k.upper() not in info.kinds:
        other = "model exchange" if k == "cs" else "co-simulation"
        raise FMUError(f"{info.path}: the FMU has no {'co-simulation' if k == 'cs' else 'model-exchange'} "
                       f"interface ({other} only); use kind = \"{'me' if k == 'cs' else 'cs'}\" or \"auto\"")
    if k == "me" and info.fmi_version.startswith("1"):
        raise FMUError(f"{info.path}: FMI 1.0 model exchange is not supported (FMI 1.0 co-simulation is)")
    return k


def open_fmu_slave(path: str | Path, name: str = "plant", parameters: Mapping[str, float] | None = None,
                   kind: str = "auto", out_of_process: str | bool = "auto", *, integrator: str = "rk4",
                   substeps: int = 4, rtol: float = 1e-8, timeout: float | None = None) -> Slave:
    """A slave for any FMU file, with the interface and the process chosen for it.

    Parameters
    ----------
    path : path-like
        The ``.fmu`` file.
    name : str
        Slave name.
    parameters : mapping name -> value, optional
        Start values (FMU variable names, FMU units).
    kind : {"auto", "cs", "me"}
        ``auto`` takes co-simulation when the FMU has it, else model exchange.
    out_of_process : {"auto", True, False}
        ``auto`` runs the FMU in a worker process only when it declares
        ``canBeInstantiatedOnlyOncePerProcess``; True always (an FMU that may crash); False never.
    integrator, substeps, rtol
        Model exchange only: see :class:`~cosim.fmi.me_slave.MEFMUSlave`.
    timeout : float, optional
        Out of process only: seconds a step may take before the worker is declared hung.

    Raises
    ------
    FMUError, ConfigError
        One line naming the file: unreadable FMU, missing interface, no binary for this
        platform, unknown parameter, bad option.
    """
    if out_of_process not in OUT_OF_PROCESS:
        raise ConfigError(f"out_of_process must be \"auto\", true or false, got {out_of_process!r}")
    info = inspect_fmu(path)
    k = choose_kind(info, kind)
    if not info.has_binary_here:
        from cosim.fmi.cs_slave import check_platform
        check_platform(info.path, read_description(info.path))
    isolated = info.only_once(k) if out_of_process == "auto" else bool(out_of_process)
    kwargs = dict(path=str(path), name=name, parameters=dict(parameters or {}), kind=k,
                  out_of_process=False, integrator=integrator, substeps=substeps, rtol=rtol)
    if isolated:
        from cosim.fmi.process_slave import ProcessSlave
        return ProcessSlave(open_fmu_slave, kwargs, name=name, label=str(path), timeout=timeout)
    if k == "cs":
        from cosim.fmi.cs_slave import FMUSlave
        return FMUSlave(path, name=name, parameters=parameters)
    from cosim.fmi.me_slave import MEFMUSlave
    return MEFMUSlave(path, name=name, parameters=parameters, integrator=integrator, substeps=substeps, rtol=rtol)
