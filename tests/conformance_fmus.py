"""The project's own FMI conformance test FMUs: models, modelDescriptions, the build.

Six small models, each written once in C over a shared core (``tests/fmu_sources/conformance``):

* ``bouncing_ball``: states h, v; a state event where h reaches 0 (v = -e v; on the ground once
  the rebound is below v_min); outputs h, v and the discrete outputs ``bounces`` (Int32) and
  ``on_ground`` (Boolean).
* ``stair``: no state; a time event every second raises the discrete output ``counter`` (Int32)
  by one, and ``level`` (Float64, discrete) with it.
* ``feedthrough``: every type an FMI version has, each input copied to its output (FMI 3.0:
  Float32, Int8 .. UInt64, Boolean, String, Binary, an enumeration; FMI 1.0/2.0: Real
  continuous and discrete, Integer, Boolean, String, an enumeration).
* ``arrays`` (FMI 3.0): a Float32 gain k, an input array u (Float64[n], n a structural
  parameter), states x[n] with x_dot = u - k x, a Float32 output array y = x, a 2x2 output m.
* ``terminate``: output t_out = time; a time event at ``t_stop`` where the model asks to end
  the simulation.
* ``van_der_pol``: the smooth oscillator x0'' = mu (1 - x0^2) x0' - x0, for integrator accuracy.

:func:`build_all` builds every (model, FMI version, interface) variant the tests use with
fmpy's CMake project (the machinery of our plant FMUs): FMI 2.0 and 3.0 FMUs carry both
interfaces in one binary, FMI 1.0 has one FMU per interface. Results are cached under
``fmus/build/conformance/<hash of the sources>`` (git-ignored), so a session builds them once
and later sessions reuse them. ``python tests/conformance_fmus.py`` builds them and prints the
paths.
"""
from __future__ import annotations

import hashlib
import math
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import uuid
import zipfile
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from xml.sax.saxutils import quoteattr

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SOURCES = Path(__file__).resolve().parent / "fmu_sources" / "conformance"
CACHE = ROOT / "fmus" / "build" / "conformance"

_FMI2_TYPE = {"Float64": "Real", "Int32": "Integer", "Boolean": "Boolean", "String": "String",
              "Enumeration": "Enumeration"}
_VT = {"Float64": "VT_FLOAT64", "Float32": "VT_FLOAT32", "Int8": "VT_INT8", "UInt8": "VT_UINT8",
       "Int16": "VT_INT16", "UInt16": "VT_UINT16", "Int32": "VT_INT32", "UInt32": "VT_UINT32",
       "Int64": "VT_INT64", "UInt64": "VT_UINT64", "Boolean": "VT_BOOL", "String": "VT_STRING",
       "Binary": "VT_BINARY"}
_CTYPE = {"Float64": "double", "Float32": "float", "Int8": "int8_t", "UInt8": "uint8_t", "Int16": "int16_t",
          "UInt16": "uint16_t", "Int32": "int32_t", "UInt32": "uint32_t", "Int64": "int64_t",
          "UInt64": "uint64_t", "String": "char *", "Binary": "Bin"}
ENUM_ITEMS = (("low", 1), ("mid", 2), ("high", 3))


@dataclass(frozen=True)
class Var:
    """One variable of a test model (FMI 3.0 type names; see the module doc)."""

    name: str
    type: str
    causality: str                 # parameter, structuralParameter, input, output, local
    variability: str               # constant, fixed, tunable, discrete, continuous
    start: Any = None
    dims: tuple[Any, ...] = ()     # ints or the name of a structural parameter
    unit: str = ""
    derivative_of: str | None = None
    depends: tuple[str, ...] | None = None      # outputs: the inputs they depend on (None: all)
    versions: tuple[int, ...] = (1, 2, 3)
    initial: str | None = None

    @property
    def field(self) -> str:
        return self.name


@dataclass(frozen=True)
class Model:
    name: str
    source: str
    vars: tuple[Var, ...]
    n_indicators: int = 0
    variants: tuple[tuple[int, str], ...] = ((1, "me"), (1, "cs"), (2, "both"), (3, "both"))
    needs_completed: bool = False
    stop_time: float = 1.0
    step: float = 0.01
    description: str = ""
    extra_fields: tuple[str, ...] = field(default=())

    def vars_for(self, v: int) -> list[Var]:
        return [x for x in self.vars if v in x.versions]


def _bouncing_ball() -> Model:
    return Model("bouncing_ball", "bouncing_ball.c", (
        Var("h", "Float64", "output", "continuous", 1.0, unit="m", initial="exact", depends=()),
        Var("der_h", "Float64", "local", "continuous", derivative_of="h", unit="m/s"),
        Var("v", "Float64", "output", "continuous", 0.0, unit="m/s", initial="exact", depends=()),
        Var("der_v", "Float64", "local", "continuous", derivative_of="v", unit="m/s2"),
        Var("g", "Float64", "parameter", "fixed", 9.81, unit="m/s2"),
        Var("e", "Float64", "parameter", "tunable", 0.7),
        Var("v_min", "Float64", "parameter", "fixed", 0.1, unit="m/s"),
        Var("bounces", "Int32", "output", "discrete", 0, initial="exact", depends=()),
        Var("on_ground", "Boolean", "output", "discrete", False, initial="exact", depends=()),
        Var("z_h", "Float64", "local", "continuous", versions=(3,)),     # FMI 3.0 names its indicator
    ), n_indicators=1, needs_completed=True, stop_time=3.0, step=0.01,
        description="a ball falling from h = 1 m and bouncing with restitution e: state events")


def _stair() -> Model:
    return Model("stair", "stair.c", (
        Var("counter", "Int32", "output", "discrete", 1, initial="exact", depends=()),
        Var("level", "Float64", "output", "discrete", 0.5, initial="exact", depends=()),
    ), stop_time=10.0, step=0.1, description="a counter raised by one at every whole second: time events")


def _feedthrough() -> Model:
    v12, v3 = (1, 2), (3,)
    pairs: list[tuple[str, str, Any, tuple[int, ...]]] = [
        ("real_c", "Float64", 0.0, (1, 2, 3)),
        ("real_d", "Float64", 0.0, (1, 2, 3)),
        ("int32", "Int32", 0, (1, 2, 3)),
        ("boolean", "Boolean", False, (1, 2, 3)),
        ("string", "String", "abc", (1, 2, 3)),
        ("option", "Enumeration", 1, (1, 2, 3)),
        ("float32", "Float32", 0.0, v3), ("int8", "Int8", 0, v3), ("uint8", "UInt8", 0, v3),
        ("int16", "Int16", 0, v3), ("uint16", "UInt16", 0, v3), ("uint32", "UInt32", 0, v3),
        ("int64", "Int64", 0, v3), ("uint64", "UInt64", 0, v3), ("binary", "Binary", b"\x01\x02", v3),
    ]
    vs: list[Var] = []
    for name, t, start, versions in pairs:
        var = "continuous" if name == "real_c" else "discrete"
        vs.append(Var(f"{name}_in", t, "input", var, start, versions=versions))
        vs.append(Var(f"{name}_out", t, "output", var, depends=(f"{name}_in",), versions=versions))
    del v12
    return Model("feedthrough", "feedthrough.c", tuple(vs), stop_time=1.0, step=0.1,
                 description="every type of its FMI version: each output is its input")


def _arrays() -> Model:
    return Model("arrays", "arrays.c", (
        Var("n", "UInt64", "structuralParameter", "fixed", 3, versions=(3,)),
        Var("k", "Float32", "parameter", "fixed", 2.0, versions=(3,)),
        Var("u", "Float64", "input", "continuous", [1.0, 2.0, 3.0], dims=("n",), versions=(3,)),
        Var("x", "Float64", "local", "continuous", [0.0, 0.0, 0.0], dims=("n",), initial="exact", versions=(3,)),
        Var("der_x", "Float64", "local", "continuous", dims=("n",), derivative_of="x", versions=(3,)),
        Var("y", "Float32", "output", "continuous", dims=("n",), depends=(), versions=(3,)),
        Var("m", "Float64", "output", "discrete", dims=(2, 2), depends=(), versions=(3,)),
    ), variants=((3, "both"),), stop_time=2.0, step=0.1,
        description="Float32 and arrays: x_dot = u - k x, y = x, m = k [[1, 2], [3, 4]]")


def _terminate() -> Model:
    return Model("terminate", "terminate.c", (
        Var("t_stop", "Float64", "parameter", "fixed", 0.5, unit="s"),
        Var("t_out", "Float64", "output", "continuous", depends=(), unit="s"),
    ), variants=((1, "me"), (2, "both"), (3, "both")), stop_time=1.0, step=0.1,
        description="asks to end the simulation at t_stop")


def _van_der_pol() -> Model:
    return Model("van_der_pol", "van_der_pol.c", (
        Var("x0", "Float64", "output", "continuous", 2.0, initial="exact", depends=()),
        Var("der_x0", "Float64", "local", "continuous", derivative_of="x0"),
        Var("x1", "Float64", "output", "continuous", 0.0, initial="exact", depends=()),
        Var("der_x1", "Float64", "local", "continuous", derivative_of="x1"),
        Var("mu", "Float64", "parameter", "fixed", 1.0),
    ), variants=((2, "both"), (3, "both")), stop_time=20.0, step=0.1, description="the Van der Pol oscillator")


MODELS = {m.name: m for m in (_bouncing_ball(), _stair(), _feedthrough(), _arrays(), _terminate(), _van_der_pol())}


# -- generation ------------------------------------------------------------------------------------
def identifier(model: Model, v: int, kind: str) -> str:
    return f"{model.name}_fmi{v}" + (f"_{kind}" if v == 1 else "")


def _token(model: Model, v: int, kind: str, digest: str) -> str:
    h = hashlib.sha256(f"{digest}:{model.name}:{v}:{kind}".encode()).digest()
    return "{" + str(uuid.UUID(bytes=h[:16], version=5)) + "}"


def _ctype(var: Var, v: int) -> str:
    if var.type == "Boolean":
        return {1: "char", 2: "int", 3: "bool"}[v]
    if var.type == "Enumeration":
        return "int" if v < 3 else "int64_t"
    if var.type == "Int32" and v < 3:
        return "int"
    return _CTYPE[var.type]


def _vt(var: Var, v: int) -> str:
    if var.type == "Enumeration":
        return "VT_INT32" if v < 3 else "VT_INT64"
    return _VT[var.type]


def _count(model: Model, var: Var) -> int:
    n = 1
    for d in var.dims:
        n *= d if isinstance(d, int) else int(next(x.start for x in model.vars if x.name == d))
    return n


def _c_value(var: Var, value: Any) -> str:
    if var.type == "Boolean":
        return "1" if value else "0"
    if var.type in ("Float64",):
        return repr(float(value))
    if var.type == "Float32":
        return repr(float(value)) + "f"
    if var.type in ("UInt64",):
        return f"{int(value)}ULL"
    if var.type in ("Int64",):
        return f"{int(value)}LL"
    return str(int(value))


def generate_header(model: Model, v: int, kind: str, token: str) -> str:
    """``model_vars.h``: ModelData, the variable table, start values (see fmu_core.h)."""
    vs = model.vars_for(v) + ([Var("time", "Float64", "independent", "continuous")] if v == 3 else [])
    out = [f"/* generated by tests/conformance_fmus.py for {model.name}, FMI {v}.0 {kind} */",
           "#ifndef MODEL_VARS_H", "#define MODEL_VARS_H", "#include <stdlib.h>", "#include <string.h>",
           f"#define MODEL_IDENTIFIER {identifier(model, v, kind)}",
           f'#define MODEL_TOKEN "{token}"',
           f"#define N_STATES {sum(_count(model, x) for x in vs if x.derivative_of)}",
           f"#define N_INDICATORS {model.n_indicators}",
           f"#define FMI_MAJOR {v}",
           "typedef struct {"]
    for x in vs:
        n = _count(model, x)
        out.append(f"    {_ctype(x, v)} {x.field}" + (f"[{n}]" if x.dims else "") + ";")
    for f in model.extra_fields:
        out.append(f"    {f};")
    out.append("} ModelData;")
    out.append(f"#define N_VARS {len(vs)}")
    out.append("static const VarInfo VARS[N_VARS] = {")
    for i, x in enumerate(vs):
        settable = int(x.causality in ("input", "parameter", "structuralParameter"))
        discrete = int(x.variability != "continuous")
        fixed = int(x.variability in ("fixed", "constant"))
        out.append(f'    {{{i}, {_vt(x, v)}, offsetof(ModelData, {x.field}), {_count(model, x)}, '
                   f'sizeof({_ctype(x, v).strip()}), {settable}, {discrete}, {fixed}, "{x.name}"}},')
    out.append("};")
    out.append("static char *dup_str(const char *s) { char *d = (char *)malloc(strlen(s) + 1); "
               "if (d) strcpy(d, s); return d; }")
    out.append("static void model_defaults(ModelData *d) {")
    for x in vs:
        if x.start is None and x.type not in ("String", "Binary"):
            continue
        if x.type == "String":
            out.append(f"    d->{x.field} = dup_str({_cstr(x.start or '')});")
        elif x.type == "Binary":
            data = bytes(x.start or b"")
            out.append(f"    d->{x.field}.size = {len(data)}; d->{x.field}.data = (uint8_t *)malloc({max(len(data), 1)});")
            for k, b in enumerate(data):
                out.append(f"    d->{x.field}.data[{k}] = {b};")
        elif x.dims:
            for k, val in enumerate(x.start):
                out.append(f"    d->{x.field}[{k}] = {_c_value(x, val)};")
        else:
            out.append(f"    d->{x.field} = {_c_value(x, x.start)};")
    out.append("}")
    out += ["#endif", ""]
    return "\n".join(out)


def _cstr(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _xml_start(var: Var, v: int) -> str:
    s = var.start
    if s is None:
        return ""
    if var.type == "Boolean":
        return ("true" if s else "false") if v > 1 else ("true" if s else "false")
    if var.type == "Binary":
        return bytes(s).hex()
    if var.dims:
        return " ".join(repr(float(x)) if var.type.startswith("Float") else str(x) for x in s)
    if var.type.startswith("Float"):
        return repr(float(s))
    return str(s)


def _enum_types(v: int) -> str:
    if v == 1:
        items = "".join(f'<Item name="{n}"/>' for n, _ in ENUM_ITEMS)
        return f'  <TypeDefinitions><Type name="Option"><EnumerationType>{items}</EnumerationType></Type></TypeDefinitions>\n'
    items = "".join(f'<Item name="{n}" value="{k}"/>' for n, k in ENUM_ITEMS)
    if v == 2:
        return f'  <TypeDefinitions><SimpleType name="Option"><Enumeration>{items}</Enumeration></SimpleType></TypeDefinitions>\n'
    return f'  <TypeDefinitions><EnumerationType name="Option">{items}</EnumerationType></TypeDefinitions>\n'


def generate_model_description(model: Model, v: int, kind: str, token: str) -> str:
    vs = model.vars_for(v)
    ident = identifier(model, v, kind)
    has_enum = any(x.type == "Enumeration" for x in vs)
    n_states = sum(_count(model, x) for x in vs if x.derivative_of)
    if v == 1:
        return _md1(model, vs, ident, kind, token, has_enum, n_states)
    if v == 2:
        return _md2(model, vs, ident, token, has_enum)
    return _md3(model, vs, ident, token, has_enum)


_BASE_UNITS = {"m": 'm="1"', "m/s": 'm="1" s="-1"', "m/s2": 'm="1" s="-2"', "s": 's="1"'}


def _units(vs: list[Var], v: int) -> str:
    used = sorted({x.unit for x in vs if x.unit})
    if not used:
        return ""
    units = "".join(f'<Unit name="{u}"><BaseUnit {_BASE_UNITS[u]}/></Unit>' for u in used)
    return f"  <UnitDefinitions>{units}</UnitDefinitions>"


def _md1(model: Model, vs: list[Var], ident: str, kind: str, token: str, has_enum: bool, n_states: int) -> str:
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             f'<fmiModelDescription fmiVersion="1.0" modelName="{model.name}" modelIdentifier="{ident}" '
             f'guid="{token}" description={quoteattr(model.description)} generationTool="vessel-cosim tests" '
             f'numberOfContinuousStates="{n_states}" numberOfEventIndicators="{model.n_indicators}">']
    if has_enum:
        lines.append(_enum_types(1).rstrip("\n"))
    lines.append(f'  <DefaultExperiment startTime="0" stopTime="{model.stop_time}"/>')
    lines.append("  <ModelVariables>")
    for i, x in enumerate(vs):
        caus = {"input": "input", "output": "output"}.get(x.causality, "internal")
        var = "parameter" if x.causality == "parameter" else ("discrete" if x.variability in ("discrete", "tunable")
                                                                and x.causality != "parameter" else x.variability)
        if var == "fixed":
            var = "parameter"
        t = _FMI2_TYPE[x.type]
        attrs = ""
        st = _xml_start(x, 1)
        if st:
            attrs += f' start="{st}"'
            if x.causality not in ("input",):
                attrs += ' fixed="true"'
        if x.type == "Enumeration":
            attrs += ' declaredType="Option"'
        dd = ""
        if x.causality == "output" and x.depends is not None:
            dd = "<DirectDependency>" + "".join(f"<Name>{n}</Name>" for n in x.depends) + "</DirectDependency>"
        lines.append(f'    <ScalarVariable name="{x.name}" valueReference="{i}" causality="{caus}" '
                     f'variability="{var}"><{t}{attrs}/>{dd}</ScalarVariable>')
    lines.append("  </ModelVariables>")
    if kind == "cs":
        lines.append('  <Implementation><CoSimulation_StandAlone><Capabilities canHandleVariableCommunicationStepSize="true" '
                     'canHandleEvents="true" canRejectSteps="false" canInterpolateInputs="false" '
                     'maxOutputDerivativeOrder="0" canRunAsynchronuously="false" canSignalEvents="false" '
                     'canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="true"/>'
                     '</CoSimulation_StandAlone></Implementation>')
    lines.append("</fmiModelDescription>")
    return "\n".join(lines) + "\n"


def _md2(model: Model, vs: list[Var], ident: str, token: str, has_enum: bool) -> str:
    src = "".join(f'<File name="{f}"/>' for f in _source_list(model, 2, "both"))
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             f'<fmiModelDescription fmiVersion="2.0" modelName="{model.name}" guid="{token}" '
             f'description={quoteattr(model.description)} generationTool="vessel-cosim tests" '
             f'variableNamingConvention="structured" numberOfEventIndicators="{model.n_indicators}">',
             f'  <ModelExchange modelIdentifier="{ident}" completedIntegratorStepNotNeeded='
             f'"{str(not model.needs_completed).lower()}" canNotUseMemoryManagementFunctions="true"><SourceFiles>{src}'
             '</SourceFiles></ModelExchange>',
             f'  <CoSimulation modelIdentifier="{ident}" canHandleVariableCommunicationStepSize="true" '
             f'canNotUseMemoryManagementFunctions="true"><SourceFiles>{src}</SourceFiles></CoSimulation>']
    lines += [u for u in [_units(vs, 2)] if u]
    if has_enum:
        lines.append(_enum_types(2).rstrip("\n"))
    lines.append(f'  <DefaultExperiment startTime="0" stopTime="{model.stop_time}" stepSize="{model.step}"/>')
    lines.append("  <ModelVariables>")
    index = {x.name: i + 1 for i, x in enumerate(vs)}
    for i, x in enumerate(vs):
        t = _FMI2_TYPE[x.type]
        attrs = f'name="{x.name}" valueReference="{i}" causality="{x.causality}" variability="{x.variability}"'
        if x.initial:
            attrs += f' initial="{x.initial}"'
        elif x.causality == "local" and x.start is not None:
            attrs += ' initial="exact"'
        inner = ""
        st = _xml_start(x, 2)
        if st and (x.causality in ("input", "parameter") or x.initial == "exact" or x.causality == "local"):
            inner += f' start="{st}"'
        if x.type == "Enumeration":
            inner += ' declaredType="Option"'
        if x.unit and t == "Real":
            inner += f' unit="{x.unit}"'
        if x.derivative_of:
            inner += f' derivative="{index[x.derivative_of]}"'
        lines.append(f"    <ScalarVariable {attrs}><{t}{inner}/></ScalarVariable>")
    lines.append("  </ModelVariables>")
    lines.append("  <ModelStructure>")
    outs = [x for x in vs if x.causality == "output"]
    if outs:
        lines.append("    <Outputs>")
        for x in outs:
            dep = "" if x.depends is None else f' dependencies="{" ".join(str(index[d]) for d in x.depends)}"'
            lines.append(f'      <Unknown index="{index[x.name]}"{dep}/>')
        lines.append("    </Outputs>")
    ders = [x for x in vs if x.derivative_of]
    if ders:
        lines.append("    <Derivatives>")
        lines += [f'      <Unknown index="{index[x.name]}"/>' for x in ders]
        lines.append("    </Derivatives>")
    init = [x for x in outs if x.initial != "exact"] + ders
    if init:
        lines.append("    <InitialUnknowns>")
        lines += [f'      <Unknown index="{index[x.name]}"/>' for x in sorted(init, key=lambda x: index[x.name])]
        lines.append("    </InitialUnknowns>")
    lines.append("  </ModelStructure>")
    lines.append("</fmiModelDescription>")
    return "\n".join(lines) + "\n"


def _md3(model: Model, vs: list[Var], ident: str, token: str, has_enum: bool) -> str:
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             f'<fmiModelDescription fmiVersion="3.0" modelName="{model.name}" instantiationToken="{token}" '
             f'description={quoteattr(model.description)} generationTool="vessel-cosim tests" '
             'variableNamingConvention="structured">',
             f'  <ModelExchange modelIdentifier="{ident}" needsCompletedIntegratorStep='
             f'"{str(model.needs_completed).lower()}"/>',
             f'  <CoSimulation modelIdentifier="{ident}" canHandleVariableCommunicationStepSize="true"/>']
    lines += [u for u in [_units(vs, 3)] if u]
    if has_enum:
        lines.append(_enum_types(3).rstrip("\n"))
    lines.append(f'  <DefaultExperiment startTime="0" stopTime="{model.stop_time}" stepSize="{model.step}"/>')
    lines.append("  <ModelVariables>")
    allv = vs + [Var("time", "Float64", "independent", "continuous")]
    vr = {x.name: i for i, x in enumerate(allv)}
    for x in allv:
        attrs = f'name="{x.name}" valueReference="{vr[x.name]}" causality="{x.causality}" variability="{x.variability}"'
        if x.initial:
            attrs += f' initial="{x.initial}"'
        st = _xml_start(x, 3)
        child = ""
        if st and x.causality != "independent" and (x.causality in ("input", "parameter", "structuralParameter")
                                                    or x.initial == "exact"):
            if x.type in ("String", "Binary"):
                child += f'<Start value="{st}"/>'
            else:
                attrs += f' start="{st}"'
        if x.type == "Enumeration":
            attrs += ' declaredType="Option"'
        if x.unit and x.type.startswith("Float"):
            attrs += f' unit="{x.unit}"'
        if x.derivative_of:
            attrs += f' derivative="{vr[x.derivative_of]}"'
        for d in x.dims:
            child += f'<Dimension start="{d}"/>' if isinstance(d, int) else f'<Dimension valueReference="{vr[d]}"/>'
        lines.append(f"    <{x.type} {attrs}>{child}</{x.type}>" if child else f"    <{x.type} {attrs}/>")
    lines.append("  </ModelVariables>")
    lines.append("  <ModelStructure>")
    outs = [x for x in vs if x.causality == "output"]
    for x in outs:
        dep = "" if x.depends is None else f' dependencies="{" ".join(str(vr[d]) for d in x.depends)}"'
        lines.append(f'    <Output valueReference="{vr[x.name]}"{dep}/>')
    ders = [x for x in vs if x.derivative_of]
    lines += [f'    <ContinuousStateDerivative valueReference="{vr[x.name]}"/>' for x in ders]
    init = [x for x in outs if x.initial != "exact"] + ders
    lines += [f'    <InitialUnknown valueReference="{vr[x.name]}"/>' for x in sorted(init, key=lambda x: vr[x.name])]
    lines += [f'    <EventIndicator valueReference="{vr[x.name]}"/>' for x in vs if x.name.startswith("z_")]
    lines.append("  </ModelStructure>")
    lines.append("</fmiModelDescription>")
    return "\n".join(lines) + "\n"


def _source_list(model: Model, v: int, kind: str) -> list[str]:
    glue = {1: "fmi1_glue.c", 2: "fmi2_glue.c", 3: "fmi3_glue.c"}[v]
    return ["fmu_core.c", glue, model.source]


def _digest() -> str:
    """What the FMUs are made of: the C sources and every generated file (not this module's
    other code, whose edits need no rebuild)."""
    h = hashlib.sha256()
    for f in sorted(SOURCES.iterdir()):
        h.update(f.name.encode())
        h.update(f.read_bytes())
    for m in MODELS.values():
        for v, k in m.variants:
            h.update(generate_header(m, v, k, "TOKEN").encode())
            h.update(generate_model_description(m, v, k, "TOKEN").encode())
    return h.hexdigest()[:16]


# -- build ----------------------------------------------------------------------------------------------
_LOCAL = threading.local()


def _cmake_options(unzip: Path, ident: str, sources: Sequence[str], target: Path, definitions: str) -> list[str]:
    """The CMake cache entries of ``fmpy.build.create_cmake_settings``, as ``-D`` options (for
    any FMI version: fmpy takes the sources from a build configuration FMI 1.0 has no place for;
    and a tree configured once keeps its compiler checks when it is reconfigured this way)."""
    return ["-DCMAKE_BUILD_TYPE:STRING=Release",
            f"-DFMI_MODEL_IDENTIFIER:STRING={ident}",
            f"-DFMI_INCLUDE_DIRS:STRING={(unzip / 'sources').as_posix()}",
            f"-DFMI_SOURCES:STRING={';'.join((unzip / 'sources' / f).as_posix() for f in sources)}",
            f"-DFMI_DEFINITIONS:STRING={definitions}",
            f"-DFMI_TARGET_DIR:STRING={target.as_posix()}",
            "-DFMI_ALL_WARNINGS:BOOL=OFF"]


def _run(cmd: list[str], what: str) -> None:
    proc = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"building {what} failed: {proc.stdout[-3000:]}")


def build_variant(model: Model, v: int, kind: str, out_dir: Path, digest: str) -> Path:
    """Stage, compile with fmpy's CMake project and zip one FMU."""
    import fmpy
    from fmpy import build as fmpy_build
    ident = identifier(model, v, kind)
    target = out_dir / f"{ident}.fmu"
    token = _token(model, v, kind, digest)
    with tempfile.TemporaryDirectory(prefix=f"{ident}_") as tmp:
        unzip = Path(tmp) / "fmu"
        (unzip / "sources").mkdir(parents=True)
        for f in _source_list(model, v, kind) + ["fmu_core.h"]:
            shutil.copy2(SOURCES / f, unzip / "sources" / f)
        (unzip / "sources" / "model_vars.h").write_text(generate_header(model, v, kind, token))
        (unzip / "modelDescription.xml").write_text(generate_model_description(model, v, kind, token))
        plat = fmpy.platform if v < 3 else fmpy.platform_tuple
        # one CMake build tree per thread, reconfigured for each FMU: the compiler checks of a
        # fresh tree cost most of a build
        cmake_dir = getattr(_LOCAL, "cmake", None)
        if cmake_dir is None:
            cmake_dir = _LOCAL.cmake = Path(tempfile.mkdtemp(prefix="conformance_cmake_"))
        opts = _cmake_options(unzip, ident, _source_list(model, v, kind), unzip / "binaries" / plat,
                              "FMI1_CS" if (v == 1 and kind == "cs") else "")
        src = Path(fmpy_build.__file__).parent / "c-code"
        _run(["cmake", "-S", src.as_posix(), "-B", cmake_dir.as_posix(), *opts], ident)
        _run(["cmake", "--build", cmake_dir.as_posix(), "--target", "install", "--config", "Release"], ident)
        if not (unzip / "binaries" / plat).is_dir():
            raise RuntimeError(f"building {ident} produced no binary")
        part = target.with_name(f".{target.name}.{os.getpid()}.{threading.get_ident()}.part")
        with zipfile.ZipFile(part, "w", zipfile.ZIP_DEFLATED) as zf:
            for f in sorted(unzip.rglob("*")):
                if f.is_file():
                    zf.write(f, f.relative_to(unzip).as_posix())
        os.replace(part, target)
    return target


def build_all(cache: Path = CACHE, workers: int = 2) -> dict[tuple[str, int, str], Path]:
    """Every variant, ``{(model, FMI version, "me" | "cs" | "both"): path}`` (cached by content)."""
    digest = _digest()
    out_dir = cache / digest
    out_dir.mkdir(parents=True, exist_ok=True)
    for old in cache.iterdir():            # builds of earlier sources
        if old.is_dir() and old.name != digest:
            shutil.rmtree(old, ignore_errors=True)
    todo = [(m, v, k) for m in MODELS.values() for v, k in m.variants]
    paths = {(m.name, v, k): out_dir / f"{identifier(m, v, k)}.fmu" for m, v, k in todo}
    if all(p.is_file() for p in paths.values()):
        return paths
    from cosim.core.cache import build_lock
    with build_lock(out_dir):          # the other test worker may be building them: once, not twice
        missing = [(m, v, k) for m, v, k in todo if not paths[(m.name, v, k)].is_file()]
        if missing:
            with ThreadPoolExecutor(max_workers=workers) as pool:
                list(pool.map(lambda a: build_variant(*a, out_dir, digest), missing))
    return paths


# -- running a variant through our master and through fmpy ---------------------------------------------
G, E, V_MIN = 9.81, 0.7, 0.1          # the bouncing ball's start values


def ours(path, kind, stop, dt, parameters=None, integrator="rk4", rtol=1e-8, substeps=10, source=None,
         connect=()):
    from cosim.core.master import Master
    from cosim.fmi.importer import open_fmu_slave
    m = Master(dt)
    m.add(open_fmu_slave(path, "f", parameters=parameters, kind=kind, integrator=integrator, rtol=rtol,
                         substeps=substeps))
    if source is not None:
        m.add(source)
        for s, d in connect:
            m.connect(s, d)
    try:
        return m.run(stop)
    finally:
        m.terminate()


def reference(path, kind, stop, dt, start_values=None, rtol=1e-8, input=None):
    import fmpy
    return fmpy.simulate_fmu(str(path), fmi_type="CoSimulation" if kind == "cs" else "ModelExchange",
                             stop_time=stop, output_interval=dt, start_values=start_values or {},
                             record_events=False, relative_tolerance=rtol, input=input, validate=False)


def column(res, name: str, n: int | None = None) -> np.ndarray:
    """Our column(s) for an FMU variable (an array's elements side by side)."""
    cols = [c for c in res.data.columns if c == f"f.{name}" or c.startswith(f"f.{name}[")]
    out = res.data[cols].to_numpy()
    return out[:n] if n is not None else out


def ref_column(ref, name: str, n: int | None = None) -> np.ndarray:
    a = np.asarray(ref[name])
    a = a.reshape(len(a), -1)
    return a[:n] if n is not None else a


def bouncing_ball_exact(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """h, v and the number of bounces of the ball (h0 = 1 m, v0 = 0) at times t."""
    impacts, speeds = [], []
    ti = math.sqrt(2.0 / G)
    speed = G * ti
    while True:
        impacts.append(ti)
        speed *= E
        if speed < V_MIN:
            speeds.append(0.0)
            break
        speeds.append(speed)
        ti += 2.0 * speed / G
    h = 1.0 - 0.5 * G * t ** 2
    v = -G * t
    n = np.zeros(len(t), dtype=int)
    for i, (ti, s) in enumerate(zip(impacts, speeds)):
        after = t >= ti
        dt = t[after] - ti
        h[after] = s * dt - 0.5 * G * dt ** 2 if s else 0.0
        v[after] = s - G * dt if s else 0.0
        n[after] = i + 1
    return h, v, n


if __name__ == "__main__":  # pragma: no cover - developer convenience
    for key, path in build_all().items():
        print(*key, path, file=sys.stdout)
