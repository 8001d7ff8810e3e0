"""Import of FMUs exported by any tool: pick the interface and the process, inspect the file.

:func:`open_fmu_slave` is the one entry point that turns an ``.fmu`` file into a slave:

* co-simulation (FMI 1.0, 2.0, 3.0) -> :class:`~cosim.fmi.cs_slave.FMUSlave`;
* model exchange (FMI 1.0, 2.0, 3.0) -> :class:`~cosim.fmi.me_slave.MEFMUSlave` (RK4 or CVode,
  with events);
* either one in a worker process (:class:`~cosim.fmi.process_slave.ProcessSlave`) when the FMU may
  be instantiated only once per process, or when asked; in-process is the default, and fast.

Scheduled execution (FMI 3.0) is not supported: an FMU that offers only that is refused with the
reason. :func:`inspect_fmu` reads what a user needs to know before plugging an FMU in (version,
interfaces, platforms, capability flags, the variables that become ports and those that do not,
with why); ``vessel-cosim check-fmu`` prints it.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cosim.core.errors import ConfigError, FMUError
from cosim.core.slave import Port, VariableSlave
from cosim.fmi.description import (
    binary_platforms,
    fmi1_capabilities,
    has_binary_here,
    interface,
    platform_here,
    read_description,
)
from cosim.fmi.instance import FMILogging
from cosim.fmi.variables import port_table

KINDS = ("auto", "cs", "me")
OUT_OF_PROCESS = ("auto", True, False)

_FLAGS = ("canGetAndSetFMUstate", "canSerializeFMUstate", "canBeInstantiatedOnlyOncePerProcess",
          "canHandleVariableCommunicationStepSize", "needsExecutionTool",
          "providesDirectionalDerivative", "needsCompletedIntegratorStep")
_KIND_NAME = {"CS": "co-simulation", "ME": "model exchange", "SE": "scheduled execution"}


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
    shape: tuple[int, ...] = ()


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
        ``"CS"``, ``"ME"`` and/or ``"SE"`` (scheduled execution, which this importer does not use).
    platforms : list of str
        ``binaries/<platform>`` folders with a library, as the FMU names them (and ``c-code``).
    platform_here : str
        This machine's platform name in the FMU's convention.
    has_binary_here : bool
        Whether the library fmpy would load on this machine is inside.
    flags : dict kind -> {flag: bool}
        Capability flags per interface (FMI 1.0 co-simulation: from its Capabilities element).
    variables : list of VariableInfo
    n_event_indicators : int
    inputs, outputs : tuple of Port
        The ports a slave of this FMU has (every supported type; arrays as elements).
    unsupported : list of (name, reason)
        Inputs and outputs that do not become ports, and why.
    """

    path: Path
    fmi_version: str
    model_name: str
    generation_tool: str
    kinds: tuple[str, ...]
    platforms: list[str]
    platform_here: str
    has_binary_here: bool = False
    flags: dict[str, dict[str, bool]] = field(default_factory=dict)
    variables: list[VariableInfo] = field(default_factory=list)
    n_event_indicators: int = 0
    inputs: tuple[Port, ...] = ()
    outputs: tuple[Port, ...] = ()
    unsupported: list[tuple[str, str]] = field(default_factory=list)

    def only_once(self, kind: str) -> bool:
        return bool(self.flags.get(kind.upper(), {}).get("canBeInstantiatedOnlyOncePerProcess"))

    def by_causality(self, causality: str) -> list[VariableInfo]:
        return [v for v in self.variables if v.causality == causality]

    @property
    def usable_kinds(self) -> tuple[str, ...]:
        return tuple(k for k in self.kinds if k in ("CS", "ME"))


def inspect_fmu(path: str | Path) -> FMUInfo:
    """Read an FMU's declarations without loading its binary (FMUError if it is unreadable)."""
    path = Path(path)
    md = read_description(path)
    kinds = tuple(k for k in ("CS", "ME", "SE") if interface(md, k.lower()) is not None)
    flags: dict[str, dict[str, bool]] = {}
    for k in kinds:
        el = interface(md, k.lower())
        flags[k] = {f: bool(getattr(el, f, False)) for f in _FLAGS if hasattr(el, f)}
    if md.fmiVersion == "1.0" and "CS" in kinds:
        caps = fmi1_capabilities(path)
        flags["CS"].update({k: v for k, v in caps.items() if k in _FLAGS})
        flags["CS"]["canGetAndSetFMUstate"] = False      # FMI 1.0 has no FMU-state functions
    if md.fmiVersion == "1.0" and "ME" in kinds:
        flags["ME"]["canGetAndSetFMUstate"] = False
    variables = []
    for v in md.modelVariables:
        unit = v.unit or (v.declaredType.unit if getattr(v, "declaredType", None) is not None else "") or ""
        variables.append(VariableInfo(v.name, v.causality or "local", v.variability or "", v.type, unit,
                                      None if v.start in (None, "") else str(v.start), v.description or "",
                                      tuple(v.shape or ())))
    ins, outs = port_table(md, "input"), port_table(md, "output")
    return FMUInfo(path=path, fmi_version=md.fmiVersion, model_name=md.modelName or "",
                   generation_tool=md.generationTool or "", kinds=kinds, platforms=binary_platforms(path),
                   platform_here=platform_here(md.fmiVersion),
                   has_binary_here=has_binary_here(path, md, ("cs", "me", "se")), flags=flags, variables=variables,
                   n_event_indicators=int(md.numberOfEventIndicators or 0), inputs=ins.ports, outputs=outs.ports,
                   unsupported=ins.unsupported + outs.unsupported)


def choose_kind(info: FMUInfo, kind: str = "auto") -> str:
    """``"cs"`` or ``"me"`` for an FMU: co-simulation when it has it, unless asked otherwise."""
    k = str(kind).lower()
    if k not in KINDS:
        raise ConfigError(f"FMU interface {kind!r} is not one of {', '.join(KINDS)}")
    usable = info.usable_kinds
    if k == "auto":
        if "CS" in usable:
            return "cs"
        if "ME" in usable:
            return "me"
        if "SE" in info.kinds:
            raise FMUError(f"{info.path}: the FMU offers only scheduled execution (FMI 3.0), which is not "
                           "supported; it needs co-simulation or model exchange", path=str(info.path))
        raise FMUError(f"{info.path}: the FMU declares neither co-simulation nor model exchange",
                       path=str(info.path))
    if k.upper() not in usable:
        have = " and ".join(_KIND_NAME[x] for x in info.kinds) or "no interface"
        other = "me" if k == "cs" else "cs"
        hint = f"; use kind = \"{other}\" or \"auto\"" if other.upper() in usable else ""
        raise FMUError(f"{info.path}: the FMU has no {_KIND_NAME[k.upper()]} interface ({have} only){hint}",
                       path=str(info.path))
    return k


def open_fmu_slave(path: str | Path, name: str = "plant", parameters: Mapping[str, Any] | None = None,
                   kind: str = "auto", out_of_process: str | bool = "auto", *, integrator: str = "rk4",
                   substeps: int = 4, rtol: float = 1e-8, timeout: float | None = None,
                   logging: FMILogging | None = None) -> VariableSlave:
    """A slave for any FMU file, with the interface and the process chosen for it.

    Parameters
    ----------
    path : path-like
        The ``.fmu`` file.
    name : str
        Slave name.
    parameters : mapping name -> value, optional
        Start values (FMU variable names, FMU units, any FMI type).
    kind : {"auto", "cs", "me"}
        ``auto`` takes co-simulation when the FMU has it, else model exchange.
    out_of_process : {"auto", True, False}
        ``auto`` runs the FMU in a worker process only when it declares
        ``canBeInstantiatedOnlyOncePerProcess``; True always (an FMU that may crash); False never.
    integrator, substeps, rtol
        Model exchange only: see :class:`~cosim.fmi.me_slave.MEFMUSlave`.
    timeout : float, optional
        Out of process only: seconds a step may take before the worker is declared hung.
    logging : FMILogging, optional
        How the FMU's own log messages are passed through (default: the process default,
        :func:`cosim.fmi.instance.set_fmi_logging`).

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
        from cosim.fmi.description import check_platform
        check_platform(info.path, read_description(info.path), k)
    isolated = info.only_once(k) if out_of_process == "auto" else bool(out_of_process)
    if isolated:
        from cosim.fmi.process_slave import ProcessSlave
        kwargs = dict(path=str(path), name=name, parameters=dict(parameters or {}), kind=k,
                      out_of_process=False, integrator=integrator, substeps=substeps, rtol=rtol, logging=logging)
        return ProcessSlave(open_fmu_slave, kwargs, name=name, label=str(path), timeout=timeout)
    if k == "cs":
        from cosim.fmi.cs_slave import FMUSlave
        return FMUSlave(path, name=name, parameters=parameters, logging=logging)
    from cosim.fmi.me_slave import MEFMUSlave
    return MEFMUSlave(path, name=name, parameters=parameters, integrator=integrator, substeps=substeps, rtol=rtol,
                      logging=logging)
