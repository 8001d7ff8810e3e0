"""Our closed loop as a standard system file, for other masters: ``vessel-cosim export-system``.

The loop of :class:`cosim.loop.closed_loop.ClosedLoop` (plant, controller, reference source and,
when the scenario has one, a disturbance source) becomes FMUs -- the plant FMU as it is, the
controller exported by :func:`cosim.export.export_controller`, the sources by
:func:`cosim.export.export_scenario_sources` -- wired as the closed loop wires them
(:func:`cosim.studies.systems.independent_master.loop_connections`), with

* a **parameter set** per component: the plant's initial state from the scenario, the
  controller's gains and design options (the same values the FMU carries as start values, so
  that a user edits the loop in one file);
* the **default experiment**: start 0, the scenario's duration, and the base step T in OSP's
  fixed-step annotation.

Formats: an ``.ssp`` archive (``SystemStructure.ssd``, ``resources/*.fmu``, ``resources/*.ssv``),
an unpacked SSP folder, or an OSP folder (``OspSystemStructure.xml``, the FMUs, and
``<modelName>_OspModelDescription.xml`` files whose variable groups ``nu``, ``tau``,
``reference``, ``reference_next`` carry the plant-controller connections as group connections).
Each runs unchanged in libcosim and in ``vessel-cosim simulate``.
"""
from __future__ import annotations

import shutil
import tempfile
import zipfile
from pathlib import Path
from typing import Any

from cosim.core.errors import ConfigError
from cosim.core.io import atomic_path
from cosim.fmi.cs_slave import real_ports
from cosim.fmi.description import read_description
from cosim.fmi.units import declared_unit
from cosim.system.description import Component, Connection, Connector, Parameter, SystemDescription
from cosim.system.ssp import DEFAULT_SSD
from cosim.system.writer import write_osp, write_osp_model_description, write_ssd, write_ssv
from cosim.system.xmlfile import Where
from cosim.vessel.names import INITIAL, NU, REFERENCES, REFERENCES_NEXT, TAU

__all__ = ["FORMATS", "export_system"]

FORMATS = ("ssp", "osp")

#: Variable groups of the OSP export: (component, group) pairs joined by one group connection each.
_GROUPS = {"plant": {"nu": NU, "tau": TAU},
           "ctrl": {"nu": NU, "tau": TAU, "reference": REFERENCES, "reference_next": REFERENCES_NEXT},
           "ref": {"reference": REFERENCES, "reference_next": REFERENCES_NEXT}}
_GROUP_LINKS = ((("plant", "nu"), ("ctrl", "nu")), (("ctrl", "tau"), ("plant", "tau")),
                (("ref", "reference"), ("ctrl", "reference")), (("ref", "reference_next"), ("ctrl", "reference_next")))


def _loop_fmus(tmp: Path, scenario, plant, controller, fmi_version: int, options: dict[str, Any]):
    from cosim.export import export_controller, export_scenario_sources
    from cosim.vessel.plants import plant_fmu
    paths = {"plant": plant_fmu(str(plant) if not isinstance(plant, Path) else plant, fmi_version=fmi_version)}
    md = read_description(paths["plant"])
    ins = {p.name for p in real_ports(md, "input")[1]}
    outs = {p.name for p in real_ports(md, "output")[1]}
    if not set(TAU) <= ins or not set(NU) <= outs:
        raise ConfigError(f"export-system: the plant {paths['plant'].name} needs inputs {' '.join(TAU)} and outputs "
                          f"{' '.join(NU)} (a thruster-driven plant needs the project's allocation, which is not an FMU)")
    paths["ctrl"] = export_controller(controller, tmp / "ctrl.fmu", step=scenario.step, **options)
    sources = export_scenario_sources(scenario, tmp)
    for name, p in sources.items():
        paths[name] = p
    return paths


def _description(scenario, paths: dict[str, Path]) -> SystemDescription:
    from cosim.studies.systems.independent_master import loop_connections
    mds = {name: read_description(p) for name, p in paths.items()}
    ports = {name: {v.name: v for v in md.modelVariables} for name, md in mds.items()}
    outs = {name: [p.name for p in real_ports(md, "output")[1]] for name, md in mds.items() if name in ("ref", "dist")}
    plant_inputs = [p.name for p in real_ports(mds["plant"], "input")[1]]
    desc = SystemDescription(name=f"{scenario.name}_loop", path=Path(f"{scenario.name}_loop"), format="SSP 1.0",
                             start_time=0.0, stop_time=float(scenario.duration), step_size=float(scenario.step))
    # what the readers would say of a file: here the place is the description this study makes
    made = Where(f"{desc.name} (made by export-system)")
    for name, p in paths.items():
        desc.components[name] = Component(name, p, where=made)
    for src, dst in loop_connections(outs, plant_inputs):
        ends = []
        for sig in (src, dst):
            comp, var = sig.split(".", 1)
            v = ports[comp][var]
            desc.components[comp].connectors[var] = Connector(var, v.causality, "Real", declared_unit(mds[comp], v), made)
            ends.append((comp, var))
        desc.connections.append(Connection(ends[0], ends[1], made))
    plant_vars = ports["plant"]
    desc.components["plant"].parameters = [
        Parameter(INITIAL[k], float(v), "Real", None, made) for k, v in scenario.initial.items()
        if INITIAL[k] in plant_vars]
    desc.components["ctrl"].parameters = [
        Parameter(v.name, _start(v), v.type, None, made) for v in mds["ctrl"].modelVariables
        if v.causality == "parameter"]
    return desc


def _start(var) -> Any:
    s = var.start
    if var.type == "Real":
        return float(s)
    if var.type in ("Integer", "Enumeration"):
        return int(s)
    if var.type == "Boolean":
        return str(s).lower() in ("true", "1")
    return str(s)


def export_system(scenario: Any, out: str | Path, *, plant: str | Path = "nonlinear", controller: Any = "ga-dsta",
                  nominal: str | None = None, tde_order: int | None = None, reference: str | None = None,
                  design: Any = None, fmi_version: int = 2, format: str | None = None,
                  tde_input: str | None = None) -> Path:
    """Write the closed loop of ``scenario`` as a system file; returns what was written.

    Parameters
    ----------
    scenario : Scenario, name or path
    out : path
        ``LOOP.ssp`` (an archive), or a folder (an unpacked SSP, or with ``format="osp"`` an OSP
        configuration). Files are written atomically; a folder may exist.
    plant : fidelity name or path of a plant FMU with inputs tau_X tau_Y tau_N
    controller : preset, gains file or gains object
    nominal, tde_order, reference, design : controller options (None: the gains file's or the
        default); ``design`` is a design model (file or object) in place of ``nominal``
    fmi_version : 2 or 3
        Version of our plant FMU when ``plant`` is a fidelity (libcosim 0.10 reads 1.0 and 2.0 only).
    format : {"ssp", "osp"}, optional
        Default: ``ssp``.
    """
    from cosim.vessel.scenario import Scenario, load_scenario
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    if sc.observer is not None and sc.observer.active:
        # the observer runs in our master around the plant; an exported loop would run without it
        raise ConfigError(f"{sc.source}: [observer]: the exported loop is the plant, controller and source FMUs, "
                          "and the observer is no FMU; give a scenario without [observer]")
    out = Path(out)
    fmt = format or "ssp"
    if fmt not in FORMATS:
        raise ConfigError(f"--format {fmt!r}: choose one of {', '.join(FORMATS)}")
    archive = out.suffix.lower() == ".ssp"
    if archive and fmt != "ssp":
        raise ConfigError(f"--out {out}: an .ssp archive holds an SSP; give a folder for --format {fmt}")
    if archive and out.is_dir():
        raise ConfigError(f"--out {out}: is a directory")
    if not archive and out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out}: exists and is not a folder (give LOOP.ssp or a folder)")
    if tde_input == "delivered":
        raise ConfigError("--tde-input delivered: an exported system connects the plant's u v r and tau only; the "
                          "delivered-force TDE needs a thruster-driven plant and its allocation, which are not FMUs")
    from cosim.vessel.library import design_source
    source = design_source(plant)
    if source is not None and design is None:
        # a library vessel's built-in design model goes into the controller FMU as a design (the
        # exported controller knows no vessel but the paper's by name)
        from cosim.vessel.nominal import builtin_nominal
        design, nominal = builtin_nominal(nominal or source.default_nominal, source), None
    options = dict(nominal=nominal, tde_order=tde_order, reference=reference, design=design, tde_input="commanded")
    with tempfile.TemporaryDirectory(prefix="vessel_cosim_export_system_") as tmp:
        paths = _loop_fmus(Path(tmp), sc, plant, controller, fmi_version, options)
        desc = _description(sc, paths)
        if fmt == "ssp":
            files = _ssp_files(desc, paths)
        else:
            files = _osp_files(desc, paths)
        if archive:
            with atomic_path(out) as part:
                with zipfile.ZipFile(part, "w", zipfile.ZIP_DEFLATED) as zf:
                    for name, data in files.items():
                        if isinstance(data, Path):
                            zf.write(data, name)
                        else:
                            zf.writestr(name, data)
        else:
            for name, data in files.items():
                target = out / name
                target.parent.mkdir(parents=True, exist_ok=True)
                with atomic_path(target) as part:
                    if isinstance(data, Path):
                        shutil.copyfile(data, part)
                    else:
                        part.write_bytes(data)
    return out


def _ssp_files(desc: SystemDescription, paths: dict[str, Path]) -> dict[str, bytes | Path]:
    sources = {name: f"resources/{name}.fmu" for name in paths}
    ssv = {name: f"resources/{name}.ssv" for name, c in desc.components.items() if c.parameters}
    files: dict[str, bytes | Path] = {DEFAULT_SSD: write_ssd(desc, sources, ssv)}
    for name, p in paths.items():
        files[sources[name]] = p
    for name, rel in ssv.items():
        files[rel] = write_ssv(f"{name}_parameters", desc.components[name].parameters)
    return files


def _osp_files(desc: SystemDescription, paths: dict[str, Path]) -> dict[str, bytes | Path]:
    from cosim.system.osp import DEFAULT_FILE
    grouped = {(c, v) for (a, b) in _GROUP_LINKS for (c, g) in (a, b) for v in _GROUPS[c][g]}
    links = list(_GROUP_LINKS)
    desc.connections = [c for c in desc.connections if c.a not in grouped and c.b not in grouped]
    files: dict[str, bytes | Path] = {}
    for name, groups in _GROUPS.items():
        model = read_description(paths[name]).modelName
        files[f"{model}_OspModelDescription.xml"] = write_osp_model_description(groups)
    sources = {name: f"{name}.fmu" for name in paths}
    files[DEFAULT_FILE] = write_osp(desc, sources, links)
    for name, p in paths.items():
        files[sources[name]] = p
    return files
