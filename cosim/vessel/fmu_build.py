"""Build the plant FMUs ``fmus/build/vessel_<name>[_fmi3].fmu`` from the C sources in ``fmus/src``.

One Python table (:data:`VARIABLES`) defines every FMU variable: name, causality, variability,
unit, start value, description, value reference and where it lives in the C model. From it this
module generates, per FMU,

* ``modelDescription.xml`` for FMI 2.0 or FMI 3.0 (UnitDefinitions, ModelVariables and a
  ModelStructure whose dependencies are derived from the reference model
  :class:`cosim.vessel.model.VesselODE`, so the XML says what the equations do), and
* the C header ``vessel_vars.h`` (value references, start values and the C field of each
  variable as X-macros), so the C code and the XML cannot disagree;

then compiles the sources with fmpy's CMake project (``fmpy.build``) and zips the FMU. Start
values of the parameters are the defaults of :class:`~cosim.vessel.model.VesselParameters` and
:class:`~cosim.vessel.model.ThrusterLayout`: no model constant is copied here.

Public API: :func:`build_fmus`, :func:`fmu_path`, :data:`FMU_NAMES`, :data:`DEFAULT_SUBSTEPS`,
:func:`variables_for`, and :func:`build_fmu` for variants outside the default set (an FMI 1.0
co-simulation FMU, an FMI 3.0 model-exchange-only FMU, ...) used to test the import paths.
"""
from __future__ import annotations

import dataclasses
import hashlib
import os
import shutil
import subprocess
import tempfile
import threading
import time
import uuid
import zipfile
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Sequence
from xml.etree import ElementTree as ET

import numpy as np

from cosim.core.errors import FMUError
from cosim.fmi.units import base_unit
from cosim.vessel.model import FIDELITIES, PARAMETER_NAMES, ThrusterLayout, VesselODE, VesselParameters

FMU_NAMES = FIDELITIES
"""Plant FMUs that can be built, by fidelity name (F0..F3)."""

FIDELITY_CODE = {name: i for i, name in enumerate(FIDELITIES)}
"""The value of the C preprocessor definition ``VESSEL_FIDELITY`` for each fidelity."""

DEFAULT_SUBSTEPS = 4
"""RK4 sub-steps per communication step (``substeps``): the smallest count whose 40 s error
against a 1e-10 reference integration stays below 1e-6 in u, v, r with margin at T = 0.01 s,
for every fidelity (measured in tests/test_plant_fmus.py, documented in docs/model.md)."""

SOURCE_DIR = Path(__file__).resolve().parents[2] / "fmus"
"""``fmus/``: the C sources live in ``src/``, the FMUs are written to ``build/``."""

C_SOURCES = ("vessel_model.c", "fmu_common.c")
C_HEADERS = ("vessel_model.h", "fmu_common.h")
GLUE = {2: "fmi2_glue.c", 3: "fmi3_glue.c"}
GLUE_FMI1 = "fmi1_glue.c"
"""FMI 1.0 co-simulation glue: only :func:`build_fmu` variants use it (not a source of the
default FMUs, so adding or editing it does not rebuild them)."""
KINDS = ("ME", "CS")
"""FMI interfaces of the default FMUs: model exchange and co-simulation in one binary."""
GENERATED_HEADER = "vessel_vars.h"

ALL = FIDELITIES
F3 = ("actuated",)
F0_F2 = ("nominal", "linear", "nonlinear")

# -- units ----------------------------------------------------------------------------------
# -- the variable table ----------------------------------------------------------------------
@dataclass(frozen=True)
class Variable:
    """One FMU variable.

    ``kind`` says where it lives in the C model: ``state`` (``x[index]``), ``aux`` (computed:
    ``c`` is a field of ``VesselAux``), ``input`` / ``param`` (``c`` is a field of
    ``VesselModel``). ``fidelities`` lists the FMUs that have it.
    """

    name: str
    vr: int
    causality: str            # output | local | input | parameter
    variability: str          # continuous | fixed
    unit: str | None
    start: float | int | None
    description: str
    kind: str                 # state | aux | input | param
    c: str                    # C field (see kind); for states the state index
    fidelities: tuple[str, ...] = ALL
    type: str = "Real"        # Real (Float64) | Integer (Int32)
    derivative_of: str | None = None


_P = VesselParameters()
_T = ThrusterLayout()

_PARAM_INFO = {  # Table 2 (SPEC section 2): description, unit
    "m": ("mass", "kg"),
    "x_g": ("longitudinal position of the centre of gravity", "m"),
    "I_z": ("yaw moment of inertia", "kg.m2"),
    "X_udot": ("surge added mass X_udot", "kg"),
    "Y_vdot": ("sway added mass Y_vdot", "kg"),
    "Y_rdot": ("sway-yaw added mass Y_rdot", "kg.m"),
    "N_vdot": ("yaw-sway added mass N_vdot", "kg.m"),
    "N_rdot": ("yaw added inertia N_rdot", "kg.m2"),
    "X_u": ("linear surge damping X_u", "kg/s"),
    "Y_v": ("linear sway damping Y_v", "kg/s"),
    "Y_r": ("linear sway-yaw damping Y_r", "kg.m/s"),
    "N_v": ("linear yaw-sway damping N_v", "kg.m/s"),
    "N_r": ("linear yaw damping N_r", "kg.m2/s"),
    "X_uu": ("quadratic surge damping X_|u|u", "kg/m"),
    "Y_vv": ("quadratic sway damping Y_|v|v", "kg/m"),
    "Y_rr": ("quadratic sway damping Y_|r|r", "kg.m"),
    "N_vv": ("quadratic yaw damping N_|v|v (positive as published)", "kg.m"),
    "N_rr": ("quadratic yaw damping N_|r|r", "kg.m2"),
}
_THRUSTER_INFO = {  # F3 ThrusterLayout (docs/model.md): description, unit
    "x_stern": ("x of the stern thrusters (BODY, forward positive)", "m"),
    "y_stern": ("|y| of the port and starboard thrusters (BODY, starboard positive)", "m"),
    "x_bow": ("x of the bow tunnel thruster", "m"),
    "k_stern": ("stern thrust coefficient: T = k n|n|", "N/rpm2"),
    "k_bow": ("bow thrust coefficient: T = k n|n|", "N/rpm2"),
    "n_max": ("rpm limit of every thruster (commands are clipped)", "rpm"),
    "T_max_stern": ("thrust limit of each stern thruster", "N"),
    "T_max_bow": ("thrust limit of the bow thruster", "N"),
    "T_motor": ("first-order motor (rpm) time constant", "s"),
}
if set(_PARAM_INFO) != set(PARAMETER_NAMES) or set(_THRUSTER_INFO) != {
        f.name for f in dataclasses.fields(ThrusterLayout)}:
    raise ImportError("cosim.vessel.fmu_build: parameter tables disagree with cosim.vessel.model")

_STATES = [  # name, unit, description, derivative unit
    ("u", "m/s", "surge velocity (BODY)", "m/s2"),
    ("v", "m/s", "sway velocity (BODY)", "m/s2"),
    ("r", "rad/s", "yaw rate", "rad/s2"),
    ("x", "m", "north position (NED)", "m/s"),
    ("y", "m", "east position (NED)", "m/s"),
    ("psi", "rad", "heading", "rad/s"),
    ("n_port_act", "rpm", "actual rpm of the port thruster", "rpm/s"),
    ("n_stbd_act", "rpm", "actual rpm of the starboard thruster", "rpm/s"),
    ("n_bow_act", "rpm", "actual rpm of the bow thruster", "rpm/s"),
]


def _build_table() -> list[Variable]:
    v: list[Variable] = []
    for i, (name, unit, desc, _) in enumerate(_STATES):
        v.append(Variable(name, 1 + i, "output", "continuous", unit, None, desc, "state", str(i),
                          ALL if i < 6 else F3))
    for i, name in enumerate(("T_port", "T_stbd", "T_bow")):
        v.append(Variable(name, 10 + i, "output", "continuous", "N", None,
                          f"actual thrust of the {name[2:].replace('stbd', 'starboard')} thruster "
                          "(k n|n| limited)", "aux", f"T[{i}]", F3))
    for i, (name, _, desc, dunit) in enumerate(_STATES):
        v.append(Variable(f"der({name})", 13 + i, "local", "continuous", dunit, None,
                          f"time derivative of {name}", "aux", f"dx[{i}]",
                          ALL if i < 6 else F3, derivative_of=name))
    for i, (name, unit, desc) in enumerate([
            ("tau_X", "N", "control force in surge"), ("tau_Y", "N", "control force in sway"),
            ("tau_N", "N.m", "control moment in yaw")]):
        v.append(Variable(name, 30 + i, "input", "continuous", unit, 0.0, desc, "input",
                          f"in.{name}", F0_F2))
    for i, (name, desc) in enumerate([("n_port", "port thruster rpm command"),
                                      ("n_stbd", "starboard thruster rpm command"),
                                      ("n_bow", "bow thruster rpm command")]):
        v.append(Variable(name, 33 + i, "input", "continuous", "rpm", 0.0, desc, "input",
                          f"in.{name}", F3))
    for i, (name, unit, desc) in enumerate([
            ("tau_ext_X", "N", "external force in surge"),
            ("tau_ext_Y", "N", "external force in sway"),
            ("tau_ext_N", "N.m", "external moment in yaw"),
            ("a_ext_u", "m/s2", "generalised disturbance acceleration in surge (applied as M a_ext)"),
            ("a_ext_v", "m/s2", "generalised disturbance acceleration in sway (applied as M a_ext)"),
            ("a_ext_r", "rad/s2", "generalised disturbance acceleration in yaw (applied as M a_ext)")]):
        v.append(Variable(name, 36 + i, "input", "continuous", unit, 0.0, desc, "input",
                          f"in.{name}"))
    v.append(Variable("current_speed", 42, "input", "continuous", "m/s", 0.0,
                      "speed of the uniform ocean current", "input", "in.current_speed", F3))
    v.append(Variable("current_dir", 43, "input", "continuous", "rad", 0.0,
                      "NED direction the current flows towards", "input", "in.current_dir", F3))
    for i, name in enumerate(PARAMETER_NAMES):
        desc, unit = _PARAM_INFO[name]
        v.append(Variable(name, 100 + i, "parameter", "fixed", unit, float(getattr(_P, name)),
                          desc, "param", f"p.{name}"))
    for i, (name, unit, desc, _) in enumerate(_STATES[:6]):
        v.append(Variable(f"{name}0", 120 + i, "parameter", "fixed", unit, 0.0,
                          f"initial {desc}", "param", f"p.{name}0"))
    for i, f in enumerate(dataclasses.fields(ThrusterLayout)):
        desc, unit = _THRUSTER_INFO[f.name]
        v.append(Variable(f.name, 130 + i, "parameter", "fixed", unit, float(getattr(_T, f.name)),
                          desc, "param", f"p.{f.name}", F3))
    v.append(Variable("substeps", 150, "parameter", "fixed", None, DEFAULT_SUBSTEPS,
                      "RK4 sub-steps per co-simulation communication step", "param",
                      "p.substeps", type="Integer"))
    return v


VARIABLES: list[Variable] = _build_table()
"""Every variable of every plant FMU (filter with :func:`variables_for`)."""


def variables_for(name: str) -> list[Variable]:
    """The variables of fidelity ``name``'s FMU, in modelDescription order."""
    if name not in FMU_NAMES:
        raise FMUError(f"unknown plant FMU {name!r}; choose one of {', '.join(FMU_NAMES)}")
    return [v for v in VARIABLES if name in v.fidelities]


# -- dependencies, from the reference model --------------------------------------------------
def _evaluate(name: str, values: dict[str, float]) -> dict[str, float]:
    """Outputs and derivatives of fidelity ``name`` for the known values (reference model)."""
    p = VesselParameters(**{k: values[k] for k in PARAMETER_NAMES})
    th = ThrusterLayout(**{f.name: values.get(f.name, getattr(_T, f.name))
                           for f in dataclasses.fields(ThrusterLayout)})
    ode = VesselODE(name, p, th, values.get("current_speed", 0.0), values.get("current_dir", 0.0))
    states = [s[0] for s in _STATES[:ode.n_states]]
    x = np.array([values[s] for s in states])
    cmd = np.array([values[k] for k in (("n_port", "n_stbd", "n_bow") if name == "actuated"
                                        else ("tau_X", "tau_Y", "tau_N"))])
    tau_ext = np.array([values[k] for k in ("tau_ext_X", "tau_ext_Y", "tau_ext_N")])
    a_ext = np.array([values[k] for k in ("a_ext_u", "a_ext_v", "a_ext_r")])
    xd = ode.rhs(0.0, x, lambda t: cmd, lambda t: tau_ext, lambda t: a_ext)
    out = {f"der({s})": float(xd[i]) for i, s in enumerate(states)}
    out.update({s: float(values[s]) for s in states})
    if name == "actuated":
        out.update(zip(("T_port", "T_stbd", "T_bow"), map(float, ode.thrust(x[6:9]))))
    return out


def _operating_points(name: str) -> list[dict[str, float]]:
    """Generic points (every term active) where structural dependencies show numerically.

    One point with the thrusters below their thrust limit (k matters) and one above it
    (T_max matters); nonzero current, speeds of either sign.
    """
    rng = np.random.default_rng(12345)
    points = []
    for n_level in (2000.0, 2950.0):
        vals = {v.name: float(v.start) for v in variables_for(name) if v.kind == "param"}
        for s, scale in zip([s[0] for s in _STATES], (2.0, 0.7, 0.3, 10.0, 5.0, 1.0)):
            vals[s] = float(rng.uniform(0.3, 1.0) * scale * rng.choice((-1, 1)))
        for s, sign in zip(("n_port_act", "n_stbd_act", "n_bow_act"), (1, -1, 1)):
            vals[s] = sign * n_level * float(rng.uniform(0.95, 1.0))
        for v in variables_for(name):
            if v.kind == "input":
                vals[v.name] = float(rng.uniform(0.2, 1.0)) * (
                    1500.0 if v.unit == "rpm" else 1.0 if v.name.startswith("current") else 20.0)
        points.append(vals)
    return points


def _dependencies(name: str) -> tuple[dict[str, list[str]], dict[str, list[str]]]:
    """(runtime, initial) dependencies of each output and derivative on the knowns.

    Runtime knowns are states and inputs (FMI ModelStructure Outputs/Derivatives); initial
    knowns are inputs and parameters (InitialUnknowns), a state counting through its initial
    value parameter (u through u0; the thruster rpm starts at zero, from no parameter).
    """
    vs = variables_for(name)
    states = [v.name for v in vs if v.kind == "state"]
    inputs = [v.name for v in vs if v.kind == "input"]
    params = [v.name for v in vs
              if v.kind == "param" and (v.name in _PARAM_INFO or v.name in _THRUSTER_INFO)]
    unknowns = [v.name for v in vs if v.causality == "output" or v.derivative_of]
    runtime: dict[str, set[str]] = {u: set() for u in unknowns}
    on_params: dict[str, set[str]] = {u: set() for u in unknowns}
    for point in _operating_points(name):
        base = _evaluate(name, point)
        for known in states + inputs + params:
            pert = dict(point)
            pert[known] += 1e-3 * (1.0 + abs(pert[known]))
            new = _evaluate(name, pert)
            for u in unknowns:
                if abs(new[u] - base[u]) > 1e-12 * (1.0 + abs(base[u])):
                    (on_params if known in params else runtime)[u].add(known)
    init_param = {s: f"{s}0" for s in ("u", "v", "r", "x", "y", "psi")}
    initial: dict[str, set[str]] = {}
    for u in unknowns:
        dep = {k for k in runtime[u] if k in inputs} | on_params[u]
        dep |= {init_param[k] for k in runtime[u] if k in init_param}
        initial[u] = dep
    order = {v.name: i for i, v in enumerate(vs)}
    srt = lambda s: sorted(s, key=order.__getitem__)  # noqa: E731
    return ({u: srt(d) for u, d in runtime.items()}, {u: srt(d) for u, d in initial.items()})


# -- generated files -------------------------------------------------------------------------
def model_identifier(name: str, fmi_version: int, kinds: Sequence[str] = KINDS) -> str:
    """``vessel_<name>`` (FMI 2.0), ``vessel_<name>_fmi3`` (3.0), ``vessel_<name>_fmi1`` (1.0);
    a variant with one interface only gets ``_me`` or ``_cs`` appended."""
    base = {2: f"vessel_{name}", 3: f"vessel_{name}_fmi3", 1: f"vessel_{name}_fmi1"}[fmi_version]
    one = tuple(kinds) != KINDS and not (fmi_version == 1 and tuple(kinds) == ("CS",))
    return f"{base}_{kinds[0].lower()}" if one else base


def _token(name: str, fmi_version: int) -> str:
    """GUID / instantiation token: changes whenever the interface or the sources change."""
    h = hashlib.sha256()
    h.update(repr((name, fmi_version, variables_for(name))).encode())
    for f in _source_files():
        if f.suffix in (".c", ".h"):
            h.update(f.read_bytes())
    return "{" + str(uuid.UUID(bytes=h.digest()[:16], version=5)) + "}"


def _c_number(v: float | int) -> str:
    return repr(int(v)) if isinstance(v, int) else repr(float(v))


def generate_header(name: str, fmi_version: int, token: str, kinds: Sequence[str] = KINDS) -> str:
    """The C header ``vessel_vars.h`` of one FMU (value references and the variable tables)."""
    vs = variables_for(name)
    ident = model_identifier(name, fmi_version, kinds)
    lines = [
        f"/* Generated by cosim/vessel/fmu_build.py for {ident}: do not edit. */",
        "#ifndef VESSEL_VARS_H", "#define VESSEL_VARS_H", "",
        "#ifndef VESSEL_FIDELITY",
        f"#define VESSEL_FIDELITY {FIDELITY_CODE[name]}   /* {name} */", "#endif",
        f"#define VESSEL_FMI_VERSION {fmi_version}",
        f'#define VESSEL_MODEL_IDENTIFIER "{ident}"',
        # the bare token: FMI 1.0 prefixes every function name with the model identifier
        f"#define VESSEL_MODEL_IDENTIFIER_TOKEN {ident}",
        f'#define VESSEL_INSTANTIATION_TOKEN "{token}"', "",
    ]
    if fmi_version == 3:
        lines.append("#define VESSEL_VR_time 0")
    for v in vs:
        cname = v.name.replace("(", "_").replace(")", "")
        lines.append(f"#define VESSEL_VR_{cname} {v.vr}")
    lines.append("")

    def table(macro: str, rows: list[str]) -> None:
        lines.append(f"#define {macro}(X) \\")
        lines.extend(f"    {r} \\" for r in rows)
        lines.append("    /* end */")
        lines.append("")

    table("VESSEL_STATE_FLOAT64", [f'X({v.vr}, "{v.name}", {v.c})' for v in vs if v.kind == "state"])
    table("VESSEL_AUX_FLOAT64", [f'X({v.vr}, "{v.name}", {v.c})' for v in vs if v.kind == "aux"])
    for kind, macro in (("input", "VESSEL_INPUT_FLOAT64"), ("param", "VESSEL_PARAM_FLOAT64")):
        table(macro, [f'X({v.vr}, "{v.name}", {v.c}, {_c_number(v.start)})'
                      for v in vs if v.kind == kind and v.type == "Real"])
    table("VESSEL_PARAM_INT32", [f'X({v.vr}, "{v.name}", {v.c}, {_c_number(v.start)})'
                                 for v in vs if v.kind == "param" and v.type == "Integer"])
    lines.append("#endif")
    return "\n".join(lines) + "\n"


def _fmt(x: float | int) -> str:
    return str(x) if isinstance(x, int) else repr(float(x))


def _unit_definitions(parent: ET.Element, vs: Sequence[Variable], extra: Iterable[str] = ()) -> None:
    used = sorted({v.unit for v in vs if v.unit} | set(extra))
    ud = ET.SubElement(parent, "UnitDefinitions")
    for name in used:
        u = ET.SubElement(ud, "Unit", name=name)
        ET.SubElement(u, "BaseUnit", base_unit(name))


def _common_attributes(name: str) -> dict[str, str]:
    return {
        "modelName": f"vessel_{name}",
        "description": f"3-DOF surface vessel, fidelity {name} (vessel-cosim, SPEC section 2)",
        "generationTool": "vessel-cosim cosim/vessel/fmu_build.py",
        "variableNamingConvention": "flat",
    }


def generate_model_description(name: str, fmi_version: int, token: str,
                               kinds: Sequence[str] = KINDS) -> str:
    """``modelDescription.xml`` of one FMU with the interfaces ``kinds`` (``"ME"``, ``"CS"``)."""
    if fmi_version == 1:
        return _model_description_fmi1(name, token)
    vs = variables_for(name)
    runtime, initial = _dependencies(name)
    ident = model_identifier(name, fmi_version, kinds)
    sources = list(C_SOURCES) + [GLUE[fmi_version]]
    flags = {"canGetAndSetFMUstate": "true", "canSerializeFMUstate": "true",
             "canNotUseMemoryManagementFunctions": "true",
             "canBeInstantiatedOnlyOncePerProcess": "false"}
    if fmi_version == 2:
        root = ET.Element("fmiModelDescription", fmiVersion="2.0", guid=token,
                          numberOfEventIndicators="0", **_common_attributes(name))
        interfaces = []
        if "ME" in kinds:
            interfaces.append(ET.SubElement(root, "ModelExchange", modelIdentifier=ident,
                                            completedIntegratorStepNotNeeded="true", **flags))
        if "CS" in kinds:
            interfaces.append(ET.SubElement(root, "CoSimulation", modelIdentifier=ident,
                                            canHandleVariableCommunicationStepSize="true",
                                            canInterpolateInputs="false",
                                            maxOutputDerivativeOrder="0", **flags))
        for el in interfaces:
            sf = ET.SubElement(el, "SourceFiles")
            for f in sources:
                ET.SubElement(sf, "File", name=f)
        _unit_definitions(root, vs)
        ET.SubElement(root, "DefaultExperiment", startTime="0.0", stopTime="40.0",
                      stepSize="0.01")
        mv = ET.SubElement(root, "ModelVariables")
        index = {}
        for i, v in enumerate(vs, start=1):
            index[v.name] = i
            attrs = {"name": v.name, "valueReference": str(v.vr), "causality": v.causality,
                     "variability": v.variability, "description": v.description}
            if v.causality in ("output", "local"):
                attrs["initial"] = "calculated"
            sv = ET.SubElement(mv, "ScalarVariable", attrs)
            t = {}
            if v.unit and v.type == "Real":
                t["unit"] = v.unit
            if v.start is not None:
                t["start"] = _fmt(v.start)
            if v.derivative_of:
                t["derivative"] = None  # filled below, once every index is known
            if v.name == "substeps":
                t["min"] = "1"
            ET.SubElement(sv, v.type, {k: x for k, x in t.items() if x is not None})
        for sv, v in zip(mv, vs):
            if v.derivative_of:
                sv[0].set("derivative", str(index[v.derivative_of]))
        ms = ET.SubElement(root, "ModelStructure")
        ref = lambda names: " ".join(str(index[n]) for n in names)  # noqa: E731
        outs = ET.SubElement(ms, "Outputs")
        for v in vs:
            if v.causality == "output":
                ET.SubElement(outs, "Unknown", index=str(index[v.name]),
                              dependencies=ref(runtime[v.name]))
        ders = ET.SubElement(ms, "Derivatives")
        for v in vs:
            if v.derivative_of:
                ET.SubElement(ders, "Unknown", index=str(index[v.name]),
                              dependencies=ref(runtime[v.name]))
        ini = ET.SubElement(ms, "InitialUnknowns")
        for v in sorted((v for v in vs if v.causality == "output" or v.derivative_of),
                        key=lambda v: index[v.name]):   # FMI 2.0: ordered by index
            ET.SubElement(ini, "Unknown", index=str(index[v.name]),
                          dependencies=ref(initial[v.name]))
    else:
        root = ET.Element("fmiModelDescription", fmiVersion="3.0", instantiationToken=token,
                          **_common_attributes(name))
        f3 = {"canGetAndSetFMUState": "true", "canSerializeFMUState": "true",
              "canBeInstantiatedOnlyOncePerProcess": "false"}
        if "ME" in kinds:
            ET.SubElement(root, "ModelExchange", modelIdentifier=ident,
                          needsCompletedIntegratorStep="false", **f3)
        if "CS" in kinds:
            ET.SubElement(root, "CoSimulation", modelIdentifier=ident,
                          canHandleVariableCommunicationStepSize="true", hasEventMode="false",
                          maxOutputDerivativeOrder="0", providesIntermediateUpdate="false", **f3)
        _unit_definitions(root, vs, extra=("s",))
        ET.SubElement(root, "DefaultExperiment", startTime="0.0", stopTime="40.0",
                      stepSize="0.01")
        mv = ET.SubElement(root, "ModelVariables")
        ET.SubElement(mv, "Float64", name="time", valueReference="0", causality="independent",
                      variability="continuous", description="simulation time", unit="s")
        vr = {v.name: v.vr for v in vs}
        for v in vs:
            attrs = {"name": v.name, "valueReference": str(v.vr), "causality": v.causality,
                     "variability": v.variability, "description": v.description}
            if v.causality in ("output", "local"):
                attrs["initial"] = "calculated"
            if v.unit and v.type == "Real":
                attrs["unit"] = v.unit
            if v.start is not None:
                attrs["start"] = _fmt(v.start)
            if v.derivative_of:
                attrs["derivative"] = str(vr[v.derivative_of])
            if v.name == "substeps":
                attrs["min"] = "1"
            ET.SubElement(mv, "Float64" if v.type == "Real" else "Int32", attrs)
        ms = ET.SubElement(root, "ModelStructure")
        ref = lambda names: " ".join(str(vr[n]) for n in names)  # noqa: E731
        for v in vs:
            if v.causality == "output":
                ET.SubElement(ms, "Output", valueReference=str(v.vr),
                              dependencies=ref(runtime[v.name]))
        for v in vs:
            if v.derivative_of:
                ET.SubElement(ms, "ContinuousStateDerivative", valueReference=str(v.vr),
                              dependencies=ref(runtime[v.name]))
        for v in vs:
            if v.causality == "output" or v.derivative_of:
                ET.SubElement(ms, "InitialUnknown", valueReference=str(v.vr),
                              dependencies=ref(initial[v.name]))
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def _model_description_fmi1(name: str, token: str) -> str:
    """FMI 1.0 co-simulation (stand-alone) ``modelDescription.xml``.

    FMI 1.0 has no ModelStructure and no FMU state; parameters are ``variability="parameter"``,
    locals ``causality="internal"``, and units are bare names (``BaseUnit unit=...``).
    """
    vs = variables_for(name)
    ident = model_identifier(name, 1, ("CS",))
    n_states = sum(1 for v in vs if v.kind == "state")
    root = ET.Element("fmiModelDescription", fmiVersion="1.0", modelIdentifier=ident, guid=token,
                      numberOfContinuousStates=str(n_states), numberOfEventIndicators="0",
                      **_common_attributes(name))
    ud = ET.SubElement(root, "UnitDefinitions")
    for unit in sorted({v.unit for v in vs if v.unit}):
        ET.SubElement(ud, "BaseUnit", unit=unit)
    ET.SubElement(root, "DefaultExperiment", startTime="0.0", stopTime="40.0")
    mv = ET.SubElement(root, "ModelVariables")
    for v in vs:
        attrs = {"name": v.name, "valueReference": str(v.vr), "description": v.description}
        if v.causality == "parameter":
            attrs.update(variability="parameter", causality="internal")
        else:
            attrs.update(variability="continuous",
                         causality={"local": "internal"}.get(v.causality, v.causality))
        sv = ET.SubElement(mv, "ScalarVariable", attrs)
        t = {}
        if v.unit and v.type == "Real":
            t["unit"] = v.unit
        if v.start is not None:
            t.update(start=_fmt(v.start), fixed="true")
        ET.SubElement(sv, v.type, t)
        if v.causality == "output":
            # outputs are states: an empty DirectDependency says they depend on no input
            ET.SubElement(sv, "DirectDependency")
    impl = ET.SubElement(root, "Implementation")
    cs = ET.SubElement(impl, "CoSimulation_StandAlone")
    ET.SubElement(cs, "Capabilities", canHandleVariableCommunicationStepSize="true",
                  canHandleEvents="false", canRejectSteps="false", canInterpolateInputs="false",
                  maxOutputDerivativeOrder="0", canRunAsynchronuously="false",
                  canSignalEvents="false", canBeInstantiatedOnlyOncePerProcess="false",
                  canNotUseMemoryManagementFunctions="true")
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def generate_build_description(name: str, kinds: Sequence[str] = KINDS) -> str:
    """FMI 3.0 ``sources/buildDescription.xml`` (FMI 2.0 lists its sources in the XML)."""
    root = ET.Element("fmiBuildDescription", fmiVersion="3.0")
    bc = ET.SubElement(root, "BuildConfiguration", modelIdentifier=model_identifier(name, 3, kinds))
    sfs = ET.SubElement(bc, "SourceFileSet", language="C99")
    for f in list(C_SOURCES) + [GLUE[3]]:
        ET.SubElement(sfs, "SourceFile", name=f)
    ET.SubElement(sfs, "PreprocessorDefinition", name="VESSEL_FIDELITY",
                  value=str(FIDELITY_CODE[name]), description=f"fidelity {name}")
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


# -- building --------------------------------------------------------------------------------
def _source_files() -> list[Path]:
    """Everything an FMU is generated from (a newer file triggers a rebuild)."""
    src = SOURCE_DIR / "src"
    files = [src / f for f in C_SOURCES + C_HEADERS + tuple(GLUE.values())]
    return files + [Path(__file__).resolve(), Path(__file__).resolve().parent / "model.py"]


def _writable(d: Path) -> bool:
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError:
        return False
    return os.access(d, os.W_OK)


def build_dir() -> Path:
    """``fmus/build`` or, when that is not writable (installed package), a user cache dir."""
    d = SOURCE_DIR / "build"
    if _writable(d):
        return d
    cache = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "vessel-cosim" / "fmus"
    if not _writable(cache):
        raise FMUError(f"cannot write plant FMUs: neither {d} nor {cache} is writable")
    return cache


def _fmu_file(name: str, fmi_version: int, directory: Path | None = None) -> Path:
    d = build_dir() if directory is None else directory
    return d / (f"vessel_{name}.fmu" if fmi_version == 2 else f"vessel_{name}_fmi3.fmu")


def _up_to_date(fmu: Path) -> bool:
    if not fmu.is_file():
        return False
    t = fmu.stat().st_mtime
    return all(f.stat().st_mtime <= t for f in _source_files())


def _run(cmd: list[str], what: str) -> None:
    proc = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    if proc.returncode != 0:
        lines = [ln.strip() for ln in proc.stdout.splitlines() if ln.strip()]
        errors = [ln for ln in lines if "error" in ln.lower()] or lines[-1:] or ["(no output)"]
        raise FMUError(f"building {what} failed: {errors[0]}")


def _variant_token(name: str, fmi_version: int, kinds: Sequence[str]) -> str:
    """The token of a :func:`build_fmu` variant: the default token, the interfaces, the glue."""
    base = _token(name, 2 if fmi_version == 1 else fmi_version)
    if fmi_version != 1 and tuple(kinds) == KINDS:
        return base
    h = hashlib.sha256(repr((base, fmi_version, tuple(kinds))).encode())
    if fmi_version == 1:
        h.update((SOURCE_DIR / "src" / GLUE_FMI1).read_bytes())
    return "{" + str(uuid.UUID(bytes=h.digest()[:16], version=5)) + "}"


def _cmake_settings_fmi1(unzip: Path, cmake_dir: Path, ident: str, sources: Sequence[str]) -> None:
    """The CMakeCache that ``fmpy.build.create_cmake_settings`` writes, for FMI 1.0.

    fmpy reads the sources from the modelDescription's build configuration, which FMI 1.0 does
    not have; the CMake project (fmpy's ``c-code``) and the cache keys are the same.
    """
    import fmpy
    with open(cmake_dir / "CMakeCache.txt", "w") as cache:
        cache.write("CMAKE_BUILD_TYPE:STRING=Release\n")
        cache.write(f"FMI_MODEL_IDENTIFIER:STRING={ident}\n")
        cache.write(f"FMI_INCLUDE_DIRS:STRING={(unzip / 'sources').as_posix()}\n")
        cache.write(f"FMI_SOURCES:STRING={';'.join((unzip / 'sources' / f).as_posix() for f in sources)}\n")
        cache.write("FMI_DEFINITIONS:STRING=\n")
        cache.write(f"FMI_TARGET_DIR:STRING={(unzip / 'binaries' / fmpy.platform).as_posix()}\n")
        cache.write("FMI_ALL_WARNINGS:BOOL=OFF\n")


def _build_one(name: str, fmi_version: int, out_dir: Path, kinds: Sequence[str] = KINDS,
               target: Path | None = None) -> Path:
    """Stage, compile (fmpy's CMake project) and zip one FMU; atomic replace of the result."""
    from fmpy import build as fmpy_build

    target = _fmu_file(name, fmi_version, out_dir) if target is None else target
    ident = model_identifier(name, fmi_version, kinds)
    glue = GLUE_FMI1 if fmi_version == 1 else GLUE[fmi_version]
    with tempfile.TemporaryDirectory(prefix=f"{ident}_") as tmp:
        unzip = Path(tmp) / "fmu"
        (unzip / "sources").mkdir(parents=True)
        src = SOURCE_DIR / "src"
        for f in C_SOURCES + C_HEADERS + (glue,):
            if not (src / f).is_file():
                raise FMUError(f"building {ident} failed: source file {src / f} is missing")
            shutil.copy2(src / f, unzip / "sources" / f)
        token = _variant_token(name, fmi_version, kinds)
        (unzip / "sources" / GENERATED_HEADER).write_text(generate_header(name, fmi_version, token, kinds))
        (unzip / "modelDescription.xml").write_text(
            generate_model_description(name, fmi_version, token, kinds))
        if fmi_version == 3:
            (unzip / "sources" / "buildDescription.xml").write_text(generate_build_description(name, kinds))
        cmake_dir = Path(tmp) / "cmake"
        cmake_dir.mkdir()
        # the two commands of fmpy.build.build_platform_binary, with their output captured so
        # that parallel builds do not interleave and a failure is reported in one line
        if fmi_version == 1:
            _cmake_settings_fmi1(unzip, cmake_dir, ident, C_SOURCES + (glue,))
        else:
            fmpy_build.create_cmake_settings(unzip, cmake_dir)
        source_dir = Path(fmpy_build.__file__).parent / "c-code"
        _run(["cmake", "-S", source_dir.as_posix(), "-B", cmake_dir.as_posix()], ident)
        _run(["cmake", "--build", cmake_dir.as_posix(), "--target", "install",
              "--config", "Release"], ident)
        if not any((unzip / "binaries").rglob(f"{ident}.*")):
            raise FMUError(f"building {ident} failed: cmake produced no binary")
        part = target.with_name(f".{target.name}.{os.getpid()}.{threading.get_ident()}.part")
        with zipfile.ZipFile(part, "w", zipfile.ZIP_DEFLATED) as zf:
            for f in sorted(unzip.rglob("*")):
                if f.is_file():
                    zf.write(f, f.relative_to(unzip).as_posix())
        os.replace(part, target)
    return target


_LOCK = threading.Lock()
last_build_seconds: float = 0.0
"""Wall time of the last :func:`build_fmus` call that compiled anything, s."""


def build_fmus(names: Sequence[str] | None = None, force: bool = False,
               versions: Sequence[int] = (2, 3)) -> list[Path]:
    """Build the plant FMUs that are missing or older than their sources; return their paths.

    ``names`` are fidelities (default: all four); ``versions`` FMI major versions (2, 3).
    The FMUs are compiled in parallel (one cmake configure and build each). Raises
    :class:`~cosim.core.errors.FMUError` with a one-line reason if cmake or the compiler fails.
    """
    global last_build_seconds
    names = tuple(FMU_NAMES if names is None else ([names] if isinstance(names, str) else names))
    for n in names:
        variables_for(n)   # validates the name
    for v in versions:
        if v not in (2, 3):
            raise FMUError(f"FMI version {v!r} is not supported; use 2 or 3")
    out_dir = build_dir()
    wanted = [(n, v) for n in names for v in versions]
    with _LOCK:
        todo = [(n, v) for n, v in wanted if force or not _up_to_date(_fmu_file(n, v, out_dir))]
        if todo:
            if shutil.which("cmake") is None:
                raise FMUError("cannot build the plant FMUs: cmake was not found on PATH "
                               "(install cmake >= 3.15, e.g. `pip install cmake`)")
            t0 = time.perf_counter()
            workers = max(1, min(len(todo), os.cpu_count() or 1))
            with ThreadPoolExecutor(max_workers=workers) as pool:
                futures = [pool.submit(_build_one, n, v, out_dir) for n, v in todo]
                for (n, v), f in zip(todo, futures):
                    try:
                        f.result()
                    except FMUError:
                        raise
                    except Exception as e:   # fmpy's XML checks, OS errors: one line
                        first = (str(e).strip().splitlines() or [type(e).__name__])[0]
                        raise FMUError(f"building {model_identifier(n, v)} failed: {first}") from e
            last_build_seconds = time.perf_counter() - t0
    return [_fmu_file(n, v, out_dir) for n, v in wanted]


def build_fmu(name: str, fmi_version: int = 2, kinds: Sequence[str] = KINDS,
              out_dir: str | os.PathLike | None = None, force: bool = False) -> Path:
    """Build one plant FMU variant, e.g. FMI 3.0 model exchange only or FMI 1.0 co-simulation.

    Parameters
    ----------
    name : str
        Fidelity (``nominal linear nonlinear actuated``).
    fmi_version : {1, 2, 3}
        FMI 1.0 supports co-simulation only (``kinds=("CS",)``).
    kinds : sequence of {"ME", "CS"}
        The interfaces the modelDescription declares (the binary always has both).
    out_dir : path, optional
        Where to write the FMU (default :func:`build_dir`).
    force : bool
        Rebuild even when the FMU is newer than its sources.

    Returns
    -------
    Path
        ``vessel_<name>[_fmi1|_fmi3][_me|_cs].fmu`` in ``out_dir``. The default variants
        (FMI 2.0/3.0 with both interfaces) are the same files :func:`build_fmus` writes.
    """
    kinds = tuple(k.upper() for k in kinds)
    if not kinds or any(k not in KINDS for k in kinds) or len(set(kinds)) != len(kinds):
        raise FMUError(f"FMU interfaces must be some of ME, CS; got {', '.join(kinds) or 'none'}")
    kinds = tuple(k for k in KINDS if k in kinds)
    if fmi_version not in (1, 2, 3):
        raise FMUError(f"FMI version {fmi_version!r} is not supported; use 1, 2 or 3")
    if fmi_version == 1 and kinds != ("CS",):
        raise FMUError("FMI 1.0 plant FMUs are built for co-simulation only: use kinds=('CS',)")
    variables_for(name)
    d = build_dir() if out_dir is None else Path(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    target = d / f"{model_identifier(name, fmi_version, kinds)}.fmu"
    extra = [SOURCE_DIR / "src" / GLUE_FMI1] if fmi_version == 1 else []
    fresh = target.is_file() and all(f.stat().st_mtime <= target.stat().st_mtime
                                     for f in _source_files() + extra)
    if force or not fresh:
        if shutil.which("cmake") is None:
            raise FMUError("cannot build the plant FMUs: cmake was not found on PATH "
                           "(install cmake >= 3.15, e.g. `pip install cmake`)")
        try:
            _build_one(name, fmi_version, d, kinds, target)
        except FMUError:
            raise
        except Exception as e:   # fmpy's XML checks, OS errors: one line
            first = (str(e).strip().splitlines() or [type(e).__name__])[0]
            raise FMUError(f"building {model_identifier(name, fmi_version, kinds)} failed: {first}") from e
    return target


def fmu_path(name: str, fmi_version: int = 2, build: bool = True) -> Path:
    """Path of fidelity ``name``'s FMU for FMI ``fmi_version``, built on demand if ``build``."""
    if build:
        return build_fmus([name], versions=(fmi_version,))[0]
    variables_for(name)
    return _fmu_file(name, fmi_version)


if __name__ == "__main__":  # pragma: no cover - developer convenience
    import sys
    paths = build_fmus(force="--force" in sys.argv)
    print("\n".join(map(str, paths)), f"\n({last_build_seconds:.1f} s)")
