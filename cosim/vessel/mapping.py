"""Plant mapping files: an external vessel FMU onto the SPEC plant interface.

A mapping (TOML, documented in ``docs/plant_mapping.md``, examples in
``docs/examples/mappings/``) says which FMU variables carry u, v, r, x, y, psi and the force and
disturbance inputs, in which units and frames; which parameters and start values to set; how
tau = (X, Y, N) becomes thruster commands for a thruster-driven FMU; and how to estimate the
velocities of an FMU that outputs positions only.

Three steps, each usable on its own:

* :func:`load_mapping` reads and checks the file itself -> :class:`PlantMapping`;
* :func:`resolve_mapping` checks it against an FMU's modelDescription (variables exist with the
  right causality, declared units agree, every required signal is mapped) -> :class:`Resolution`,
  which lists every problem and note (``vessel-cosim check-fmu`` prints them);
* :class:`MappedPlant` presents the SPEC interface around an inner FMU slave: inputs ``tau_X
  tau_Y tau_N`` (and ``tau_ext_* a_ext_*`` when mapped), outputs ``u v r`` (and ``x y psi`` when
  mapped; ``saturated`` with thrusters).

Every number in a mapping is written in the FMU's own conventions (its units, its BODY and earth
frames); ``[frames]`` says what those frames are and the mapped plant converts to Fossen's
FRD/NED and SI, which the rest of the project uses.
"""
from __future__ import annotations

import ctypes
import difflib
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

from cosim.vessel.allocation import Thruster, ThrusterAllocator
from cosim.core.errors import ConfigError
from cosim.core.slave import Port, Slave
from cosim.fmi.units import conversion, declared_unit, equivalent, parse_unit, same_quantity

# -- the SPEC side ------------------------------------------------------------------------------
NU = ("u", "v", "r")
ETA = ("x", "y", "psi")
TAU = ("tau_X", "tau_Y", "tau_N")
TAU_EXT = ("tau_ext_X", "tau_ext_Y", "tau_ext_N")
A_EXT = ("a_ext_u", "a_ext_v", "a_ext_r")
INITIAL = ("u0", "v0", "r0", "x0", "y0", "psi0")

#: the unit every quantity is converted to (SPEC section 2), by SPEC name
QUANTITY_UNIT = {
    "u": "m/s", "v": "m/s", "r": "rad/s", "x": "m", "y": "m", "psi": "rad",
    "tau_X": "N", "tau_Y": "N", "tau_N": "N.m",
    "tau_ext_X": "N", "tau_ext_Y": "N", "tau_ext_N": "N.m",
    "a_ext_u": "m/s2", "a_ext_v": "m/s2", "a_ext_r": "rad/s2",
    "u0": "m/s", "v0": "m/s", "r0": "rad/s", "x0": "m", "y0": "m", "psi0": "rad",
    "force": "N", "angle": "rad", "rpm": "rpm",
}
_QUANTITY_NAME = {"m/s": "a speed", "rad/s": "a rotation rate", "m": "a length", "rad": "an angle",
                  "N": "a force", "N.m": "a moment", "m/s2": "an acceleration",
                  "rad/s2": "an angular acceleration", "rpm": "a rotation speed"}

BODY_FRAMES = ("FRD", "FLU")
EARTH_FRAMES = ("NED", "NWU", "ENU")
VELOCITY_METHODS = ("backward", "filtered")

# SPEC output <- (FMU key, sign, offset): spec = sign * fmu + offset (in SI, after the units)
_BODY_OUT = {"FRD": {"u": ("u", 1.0, 0.0), "v": ("v", 1.0, 0.0), "r": ("r", 1.0, 0.0)},
             "FLU": {"u": ("u", 1.0, 0.0), "v": ("v", -1.0, 0.0), "r": ("r", -1.0, 0.0)}}
_EARTH_OUT = {"NED": {"x": ("x", 1.0, 0.0), "y": ("y", 1.0, 0.0), "psi": ("psi", 1.0, 0.0)},
              "NWU": {"x": ("x", 1.0, 0.0), "y": ("y", -1.0, 0.0), "psi": ("psi", -1.0, 0.0)},
              # ENU: x east, y north, yaw counter-clockwise from east
              "ENU": {"x": ("y", 1.0, 0.0), "y": ("x", 1.0, 0.0), "psi": ("psi", -1.0, math.pi / 2)}}
_Z_UP = {"FRD": False, "FLU": True, "NED": False, "NWU": True, "ENU": True}


def _body_sign(body: str) -> float:
    """Sign of the lateral and yaw components (y, N, v, r, angles) in the FMU's BODY frame."""
    return -1.0 if body == "FLU" else 1.0


# -- the file -------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SignalSpec:
    """One mapped variable: ``var`` in ``unit`` (or ``value = scale * raw + offset``).

    ``where`` is the file position for messages, e.g. ``"[outputs] u"``.
    """

    where: str
    key: str
    var: str
    unit: str | None = None
    scale: float | None = None
    offset: float | None = None


@dataclass(frozen=True)
class ThrusterSpec:
    """One ``[[thrusters]]`` entry (FMU BODY frame, SI except ``direction_deg``)."""

    where: str
    name: str
    azimuth: bool
    x: float
    y: float
    direction_deg: float
    max_force: float
    min_force: float | None
    weight: float
    force: SignalSpec | None
    angle: SignalSpec | None
    rpm: SignalSpec | None
    k: float | None
    max_rpm: float


@dataclass(frozen=True)
class PlantMapping:
    """A plant mapping file, parsed and checked on its own (see the module doc).

    Attributes
    ----------
    source : str
        The file (for messages).
    kind, out_of_process, integrator, substeps, rtol, timeout
        ``[fmu]``: how to import the FMU (see :func:`cosim.fmi.importer.open_fmu_slave`).
    body, earth : str
        ``[frames]``: the FMU's BODY (FRD, FLU) and earth (NED, NWU, ENU) frames.
    outputs, inputs, initial : tuple of SignalSpec
    parameters : dict
        ``[parameters]``: FMU start values, in the FMU's units.
    velocity, time_constant
        ``[velocity]``: how to estimate u v r from x y psi (None: u v r are mapped).
    thrusters : tuple of ThrusterSpec
    """

    source: str
    kind: str = "auto"
    out_of_process: str | bool = "auto"
    integrator: str = "rk4"
    substeps: int = 4
    rtol: float = 1e-8
    timeout: float | None = None
    body: str = "FRD"
    earth: str = "NED"
    outputs: tuple[SignalSpec, ...] = ()
    inputs: tuple[SignalSpec, ...] = ()
    initial: tuple[SignalSpec, ...] = ()
    parameters: dict[str, Any] = field(default_factory=dict)
    velocity: str | None = None
    time_constant: float = 0.05
    thrusters: tuple[ThrusterSpec, ...] = ()
    description: str = ""

    def output(self, key: str) -> SignalSpec | None:
        return next((s for s in self.outputs if s.key == key), None)


_SECTIONS = {"description", "fmu", "frames", "outputs", "inputs", "initial", "parameters", "velocity",
             "thrusters"}
_FMU_KEYS = {"kind", "out_of_process", "integrator", "substeps", "rtol", "timeout"}
_THRUSTER_KEYS = {"name", "type", "x", "y", "direction_deg", "max_force", "min_force", "weight",
                  "force", "angle", "rpm", "k", "max_rpm"}


def _unknown(where: str, key: str, known) -> ConfigError:
    near = difflib.get_close_matches(key, sorted(known), n=1)
    hint = f"; did you mean {near[0]!r}?" if near else f"; known: {', '.join(sorted(known))}"
    return ConfigError(f"{where}: unknown key {key!r}{hint}")


def _number(src: str, where: str, value, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(f"{src}: {where} must be a finite number, got {value!r}")
    if positive and value <= 0:
        raise ConfigError(f"{src}: {where} must be positive, got {value!r}")
    return float(value)


def _signal(src: str, where: str, key: str, value) -> SignalSpec:
    if isinstance(value, str):
        if not value:
            raise ConfigError(f"{src}: {where}: empty variable name")
        return SignalSpec(where, key, value)
    if not isinstance(value, dict):
        raise ConfigError(f"{src}: {where} must be a variable name or a table "
                          f"{{ var = \"...\", unit = \"...\" }}, got {value!r}")
    extra = set(value) - {"var", "unit", "scale", "offset"}
    if extra:
        raise _unknown(f"{src}: {where}", sorted(extra)[0], {"var", "unit", "scale", "offset"})
    var = value.get("var")
    if not isinstance(var, str) or not var:
        raise ConfigError(f"{src}: {where}: give the FMU variable as var = \"name\"")
    unit = value.get("unit")
    if unit is not None:
        if not isinstance(unit, str):
            raise ConfigError(f"{src}: {where}: unit must be a string such as \"deg\", got {unit!r}")
        try:
            parse_unit(unit)
        except ConfigError as e:
            raise ConfigError(f"{src}: {where}: {e}") from None
    scale = value.get("scale")
    offset = value.get("offset")
    if unit is not None and (scale is not None or offset is not None):
        raise ConfigError(f"{src}: {where}: give either unit or scale/offset, not both")
    if scale is not None:
        scale = _number(src, f"{where} scale", scale)
        if scale == 0.0:
            raise ConfigError(f"{src}: {where}: scale must not be 0")
    if offset is not None:
        offset = _number(src, f"{where} offset", offset)
    return SignalSpec(where, key, var, unit, scale, offset)


def _signals(src: str, section: str, table, allowed: Sequence[str]) -> tuple[SignalSpec, ...]:
    if table is None:
        return ()
    if not isinstance(table, dict):
        raise ConfigError(f"{src}: [{section}] must be a table")
    out = []
    for key, value in table.items():
        if key not in allowed:
            raise _unknown(f"{src}: [{section}]", key, allowed)
        out.append(_signal(src, f"[{section}] {key}", key, value))
    return tuple(out)


def _thruster(src: str, i: int, t) -> ThrusterSpec:
    where = f"[[thrusters]] #{i + 1}"
    if not isinstance(t, dict):
        raise ConfigError(f"{src}: {where} must be a table")
    for k in t:
        if k not in _THRUSTER_KEYS:
            raise _unknown(f"{src}: {where}", k, _THRUSTER_KEYS)
    name = str(t.get("name", f"thruster{i + 1}"))
    where = f"[[thrusters]] {name}"
    kind = t.get("type", "fixed")
    if kind not in ("azimuth", "fixed"):
        raise ConfigError(f"{src}: {where}: type must be \"azimuth\" or \"fixed\", got {kind!r}")
    for k in ("x", "y"):
        if k not in t:
            raise ConfigError(f"{src}: {where}: give its position {k} (m, FMU BODY frame)")
    force = _signal(src, f"{where} force", "force", t["force"]) if "force" in t else None
    rpm = _signal(src, f"{where} rpm", "rpm", t["rpm"]) if "rpm" in t else None
    if (force is None) == (rpm is None):
        raise ConfigError(f"{src}: {where}: give exactly one command, force = ... or rpm = ...")
    k = None
    if rpm is not None:
        if "k" not in t:
            raise ConfigError(f"{src}: {where}: an rpm command needs the thrust coefficient k "
                              "(N/rpm2, thrust = k n|n|)")
        k = _number(src, f"{where} k", t["k"], positive=True)
    angle = _signal(src, f"{where} angle", "angle", t["angle"]) if "angle" in t else None
    if kind == "azimuth" and angle is None:
        raise ConfigError(f"{src}: {where}: an azimuth thruster needs its angle command, angle = ...")
    if kind == "fixed" and angle is not None:
        raise ConfigError(f"{src}: {where}: a fixed thruster has no angle command (give direction_deg)")
    if kind == "azimuth" and "direction_deg" in t:
        raise ConfigError(f"{src}: {where}: an azimuth thruster has no fixed direction_deg")
    min_force = t.get("min_force")
    if min_force is not None:
        if kind == "azimuth":
            raise ConfigError(f"{src}: {where}: min_force applies to fixed thrusters only")
        min_force = _number(src, f"{where} min_force", min_force)
    max_force = _number(src, f"{where} max_force", t["max_force"], positive=True) if "max_force" in t else math.inf
    max_rpm = _number(src, f"{where} max_rpm", t["max_rpm"], positive=True) if "max_rpm" in t else math.inf
    return ThrusterSpec(where, name, kind == "azimuth", _number(src, f"{where} x", t["x"]),
                        _number(src, f"{where} y", t["y"]),
                        _number(src, f"{where} direction_deg", t.get("direction_deg", 0.0)),
                        max_force, min_force, _number(src, f"{where} weight", t.get("weight", 1.0), True),
                        force, angle, rpm, k, max_rpm)


def load_mapping(path: str | Path) -> PlantMapping:
    """Read and check a plant mapping TOML file (ConfigError naming the file and the key)."""
    p = Path(path)
    src = str(p)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"{src}: no such mapping file") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{src}: not valid TOML ({e})") from None
    except OSError as e:
        raise ConfigError(f"{src}: cannot read the mapping ({e.strerror})") from None
    return parse_mapping(data, src)


def parse_mapping(data: Mapping[str, Any], source: str = "<mapping>") -> PlantMapping:
    """A :class:`PlantMapping` from a parsed TOML document (see :func:`load_mapping`)."""
    src = source
    for k in data:
        if k not in _SECTIONS:
            raise _unknown(src, k, _SECTIONS)
    fmu = data.get("fmu", {})
    for k in fmu:
        if k not in _FMU_KEYS:
            raise _unknown(f"{src}: [fmu]", k, _FMU_KEYS)
    kind = fmu.get("kind", "auto")
    if kind not in ("auto", "cs", "me"):
        raise ConfigError(f"{src}: [fmu] kind must be \"auto\", \"cs\" or \"me\", got {kind!r}")
    oop = fmu.get("out_of_process", "auto")
    if oop not in ("auto", True, False):
        raise ConfigError(f"{src}: [fmu] out_of_process must be \"auto\", true or false, got {oop!r}")
    integrator = fmu.get("integrator", "rk4")
    if integrator not in ("rk4", "cvode"):
        raise ConfigError(f"{src}: [fmu] integrator must be \"rk4\" or \"cvode\", got {integrator!r}")
    substeps = fmu.get("substeps", 4)
    if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
        raise ConfigError(f"{src}: [fmu] substeps must be a positive integer, got {substeps!r}")
    rtol = _number(src, "[fmu] rtol", fmu.get("rtol", 1e-8), positive=True)
    timeout = fmu.get("timeout")
    if timeout is not None:
        timeout = _number(src, "[fmu] timeout", timeout, positive=True)
    frames = data.get("frames", {})
    for k in frames:
        if k not in ("body", "earth"):
            raise _unknown(f"{src}: [frames]", k, ("body", "earth"))
    body = frames.get("body", "FRD")
    earth = frames.get("earth", "NED" if body == "FRD" else "NWU")
    if body not in BODY_FRAMES:
        raise ConfigError(f"{src}: [frames] body must be one of {', '.join(BODY_FRAMES)}, got {body!r}")
    if earth not in EARTH_FRAMES:
        raise ConfigError(f"{src}: [frames] earth must be one of {', '.join(EARTH_FRAMES)}, got {earth!r}")
    if _Z_UP[body] != _Z_UP[earth]:
        raise ConfigError(f"{src}: [frames] body {body} has z {'up' if _Z_UP[body] else 'down'} but earth "
                          f"{earth} has z {'up' if _Z_UP[earth] else 'down'}: a heading and a yaw rate "
                          "must turn about the same axis")
    outputs = _signals(src, "outputs", data.get("outputs"), NU + ETA)
    inputs = _signals(src, "inputs", data.get("inputs"), TAU + TAU_EXT + A_EXT)
    initial = _signals(src, "initial", data.get("initial"), INITIAL)
    params = data.get("parameters", {})
    if not isinstance(params, dict):
        raise ConfigError(f"{src}: [parameters] must be a table of FMU variable = value")
    for k, v in params.items():
        if isinstance(v, (dict, list)):
            raise ConfigError(f"{src}: [parameters] {k}: give a plain value (in the FMU's units)")
    vel = data.get("velocity")
    method, tc = None, 0.05
    if vel is not None:
        for k in vel:
            if k not in ("method", "time_constant"):
                raise _unknown(f"{src}: [velocity]", k, ("method", "time_constant"))
        method = vel.get("method", "backward")
        if method not in VELOCITY_METHODS:
            raise ConfigError(f"{src}: [velocity] method must be one of {', '.join(VELOCITY_METHODS)}, "
                              f"got {method!r}")
        tc = _number(src, "[velocity] time_constant", vel.get("time_constant", 0.05), positive=True)
    thr = data.get("thrusters", [])
    if not isinstance(thr, list):
        raise ConfigError(f"{src}: thrusters must be an array of tables, [[thrusters]]")
    thrusters = tuple(_thruster(src, i, t) for i, t in enumerate(thr))
    if len({t.name for t in thrusters}) != len(thrusters):
        raise ConfigError(f"{src}: [[thrusters]] names must be unique")
    return PlantMapping(source=src, kind=kind, out_of_process=oop, integrator=integrator, substeps=substeps,
                        rtol=rtol, timeout=timeout, body=body, earth=earth, outputs=outputs, inputs=inputs,
                        initial=initial, parameters=dict(params), velocity=method, time_constant=tc,
                        thrusters=thrusters, description=str(data.get("description", "")))


# -- against an FMU ---------------------------------------------------------------------------------
@dataclass
class ResolvedSignal:
    """A mapped variable checked against the FMU: ``value = gain * raw + bias`` in SI.

    ``unit_note`` says where the unit came from (mapping, FMU, assumed SI).
    """

    spec: SignalSpec
    var: str
    gain: float
    bias: float
    unit_note: str


@dataclass
class Resolution:
    """What a mapping resolves to on one FMU (see :func:`resolve_mapping`).

    Attributes
    ----------
    mapping : PlantMapping
    signals : dict "section key" -> ResolvedSignal
        E.g. ``"outputs u"``, ``"inputs tau_ext_X"``, ``"initial psi0"``, ``"thrusters port force"``.
    problems : list of str
        Each one makes the mapping unusable (one line each; the first is raised by
        :meth:`check`).
    notes : list of str
        Things a user may want to know (units assumed, inputs left at their start values).
    """

    mapping: PlantMapping
    signals: dict[str, ResolvedSignal] = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.problems

    def check(self) -> "Resolution":
        """Raise ConfigError with the first problem (and how many more there are)."""
        if self.problems:
            more = len(self.problems) - 1
            raise ConfigError(self.problems[0] + (f" (and {more} more problem{'s' * (more > 1)}; "
                                                  "see vessel-cosim check-fmu)" if more else ""))
        return self

    def get(self, section: str, key: str) -> ResolvedSignal | None:
        return self.signals.get(f"{section} {key}")


def _resolve_signal(res: Resolution, md, variables: dict, sig: SignalSpec, quantity: str,
                    causalities: tuple[str, ...]) -> ResolvedSignal | None:
    src = res.mapping.source
    var = variables.get(sig.var)
    if var is None:
        near = difflib.get_close_matches(sig.var, list(variables), n=1)
        res.problems.append(f"{src}: {sig.where} names {sig.var!r}, which is not a variable of the FMU"
                            + (f" (did you mean {near[0]!r}?)" if near else ""))
        return None
    causality = var.causality or "local"
    settable = causality in ("parameter", "input") or var.initial in ("exact", "approx")
    ok = causality in causalities if causalities != ("start",) else settable and var.variability != "constant"
    if not ok:
        want = {"output": "an output", "input": "an input", "start": "a parameter or start value"}[causalities[0]]
        res.problems.append(f"{src}: {sig.where}: {sig.var!r} is {causality} ({var.variability}), "
                            f"not {want} of the FMU")
        return None
    if var.type not in ("Real", "Float64", "Float32") and causalities != ("start",):
        res.problems.append(f"{src}: {sig.where}: {sig.var!r} is {var.type}; mapped signals must be reals")
        return None
    target = parse_unit(QUANTITY_UNIT[quantity])
    what = _QUANTITY_NAME.get(QUANTITY_UNIT[quantity], QUANTITY_UNIT[quantity])
    declared = declared_unit(md, var)
    declared_name = var.unit or (var.declaredType.unit if getattr(var, "declaredType", None) is not None else None)
    if sig.scale is not None or sig.offset is not None:
        gain = sig.scale if sig.scale is not None else 1.0
        bias = sig.offset if sig.offset is not None else 0.0
        note = f"scale {gain:g}, offset {bias:g} (mapping)"
        if declared is not None:
            if not same_quantity(declared, target):
                res.problems.append(f"{src}: {sig.where}: the FMU declares {sig.var!r} in {declared_name}, "
                                    f"which is not {what} ({QUANTITY_UNIT[quantity]})")
                return None
            g, b = conversion(declared, target)
            if not (math.isclose(g, gain, rel_tol=1e-9) and math.isclose(b, bias, rel_tol=1e-9, abs_tol=1e-12)):
                res.problems.append(f"{src}: {sig.where}: scale {gain:g}, offset {bias:g} contradict the unit "
                                    f"{declared_name} the FMU declares for {sig.var!r} (that would be scale "
                                    f"{g:.6g}, offset {b:.6g})")
                return None
        return ResolvedSignal(sig, sig.var, gain, bias, note)
    if sig.unit is not None:
        unit = parse_unit(sig.unit)
        note = f"{sig.unit} (mapping)"
        if declared is not None and not equivalent(unit, declared):
            res.problems.append(f"{src}: {sig.where}: the mapping says {sig.var!r} is in {sig.unit}, but the "
                                f"FMU declares {declared.describe()}")
            return None
        if declared is None and declared_name:
            res.notes.append(f"{sig.where}: the FMU's unit {declared_name!r} of {sig.var!r} is unknown here; "
                             f"the mapping's {sig.unit} is used unchecked")
    elif declared is not None:
        unit, note = declared, f"{declared_name} (declared by the FMU)"
    elif declared_name:
        res.problems.append(f"{src}: {sig.where}: the FMU declares {sig.var!r} in {declared_name!r}, a unit "
                            f"not known here; give unit = \"...\" or scale = ... in the mapping")
        return None
    else:
        unit, note = target, f"{QUANTITY_UNIT[quantity]} (assumed: neither the FMU nor the mapping gives a unit)"
    if not same_quantity(unit, target):
        res.problems.append(f"{src}: {sig.where}: unit {unit.name} of {sig.var!r} is not {what} "
                            f"({QUANTITY_UNIT[quantity]})")
        return None
    gain, bias = conversion(unit, target)
    return ResolvedSignal(sig, sig.var, gain, bias, note)


def resolve_mapping(mapping: PlantMapping, model_description) -> Resolution:
    """Check a mapping against an FMU's modelDescription (fmpy); never raises for problems.

    Collects in :attr:`Resolution.problems` every mapped variable that does not exist, has the
    wrong causality or a declared unit that contradicts the mapping, and every required signal
    that is not mapped: u v r (or x y psi with ``[velocity]``), and tau_X tau_Y tau_N or
    ``[[thrusters]]``.
    """
    res = Resolution(mapping)
    src = mapping.source
    md = model_description
    variables = {v.name: v for v in md.modelVariables}

    def put(section: str, key: str, sig: SignalSpec, quantity: str, causalities):
        r = _resolve_signal(res, md, variables, sig, quantity, causalities)
        if r is not None:
            res.signals[f"{section} {key}"] = r

    for s in mapping.outputs:
        put("outputs", s.key, s, s.key, ("output",))
    for s in mapping.inputs:
        put("inputs", s.key, s, s.key, ("input",))
    for s in mapping.initial:
        put("initial", s.key, s, s.key, ("start",))
    for t in mapping.thrusters:
        for part, quantity in (("force", "force"), ("angle", "angle"), ("rpm", "rpm")):
            sig = getattr(t, part)
            if sig is not None:
                put("thrusters", f"{t.name} {part}", sig, quantity, ("input",))
    for k in mapping.parameters:
        if k not in variables:
            near = difflib.get_close_matches(k, list(variables), n=1)
            res.problems.append(f"{src}: [parameters] {k}: not a variable of the FMU"
                                + (f" (did you mean {near[0]!r}?)" if near else ""))

    have_out = {s.key for s in mapping.outputs}
    if mapping.velocity is None:
        missing = [k for k in NU if k not in have_out]
        if missing:
            hint = (" (or estimate the velocities from x y psi with [velocity] method = \"backward\")"
                    if set(ETA) <= have_out else "")
            res.problems.append(f"{src}: [outputs] {', '.join(missing)}: not mapped; the controllers measure "
                                f"u v r, so map {'them' if len(missing) > 1 else 'it'} to FMU outputs{hint}")
    else:
        if have_out & set(NU):
            res.problems.append(f"{src}: [velocity] estimates u v r from positions, but [outputs] also maps "
                                f"{', '.join(k for k in NU if k in have_out)}; use one or the other")
        missing = [k for k in ETA if k not in have_out]
        if missing:
            res.problems.append(f"{src}: [velocity] needs x, y and psi to estimate u v r; not mapped: "
                                f"{', '.join(missing)}")
    have_in = {s.key for s in mapping.inputs}
    if mapping.thrusters:
        both = [k for k in TAU if k in have_in]
        if both:
            res.problems.append(f"{src}: [inputs] {', '.join(both)} and [[thrusters]] both take the control "
                                "force; map either the generalised force or the thrusters")
        else:
            try:
                _allocator(mapping)
            except ConfigError as e:
                res.problems.append(f"{src}: {e}")
    else:
        missing = [k for k in TAU if k not in have_in]
        if missing:
            res.problems.append(f"{src}: [inputs] {', '.join(missing)}: not mapped; the controllers command "
                                "tau_X tau_Y tau_N, so map them to FMU inputs or describe the "
                                "[[thrusters]] to allocate them to")
    used: dict[str, str] = {}
    for key, r in res.signals.items():
        if not key.startswith(("inputs", "thrusters")):
            continue
        if r.var in used:
            res.problems.append(f"{src}: {r.spec.where} and {used[r.var]} both drive the FMU input {r.var!r}")
        used[r.var] = r.spec.where
    unmapped = [v.name for v in md.modelVariables if v.causality == "input" and v.name not in used]
    if unmapped:
        res.notes.append(f"FMU inputs left at their start values: {', '.join(unmapped)}")
    if not any(k in have_out for k in ETA):
        res.notes.append("x y psi are not mapped: the run records no path")
    missing_init = [k for k in INITIAL if f"initial {k}" not in res.signals]
    if missing_init and len(missing_init) < len(INITIAL):
        res.notes.append(f"initial states not mapped (the FMU's own start values apply): {', '.join(missing_init)}")
    elif missing_init:
        res.notes.append("no [initial] mapping: scenarios start from the FMU's own initial state")
    return res


def _allocator(mapping: PlantMapping) -> ThrusterAllocator:
    """The allocation of :class:`MappedPlant`, in Fossen's FRD BODY frame."""
    s = _body_sign(mapping.body)
    return ThrusterAllocator([Thruster(t.name, t.x, s * t.y, t.azimuth, s * math.radians(t.direction_deg),
                                       t.max_force, t.min_force, t.weight) for t in mapping.thrusters])


# -- the slave --------------------------------------------------------------------------------------
class MappedPlant(Slave):
    """An external FMU slave presented with the SPEC plant interface (see the module doc).

    Per step: the mapped inputs are converted (unit gain and bias, frame sign) into the inner
    slave's input buffer, tau is allocated to the thrusters if there are any, the inner slave
    steps, and the mapped outputs are converted back (heading made continuous, velocities
    estimated from positions if asked). All conversions are precomputed floats and indices.

    Outputs depend on no input (they are plant states at t + dt), whatever the FMU declares.

    Parameters
    ----------
    inner : Slave
        The FMU slave (:func:`cosim.fmi.importer.open_fmu_slave`).
    resolution : Resolution
        :func:`resolve_mapping` of the mapping on that FMU; its first problem is raised.
    name : str

    Raises
    ------
    ConfigError
        The mapping does not fit the FMU (first problem of the resolution).
    """

    def __init__(self, inner: Slave, resolution: Resolution, name: str = "plant"):
        resolution.check()
        self.name = name
        self.inner = inner
        self.resolution = res = resolution
        m = self.mapping = res.mapping
        in_index = {p.name: i for i, p in enumerate(inner.inputs)}
        out_index = {p.name: i for i, p in enumerate(inner.outputs)}
        sb = _body_sign(m.body)

        # outputs: spec = sign * (gain * raw + bias) + offset
        frame = {**_BODY_OUT[m.body], **_EARTH_OUT[m.earth]}
        present = [k for k in NU + ETA if res.get("outputs", frame[k][0]) is not None]
        estimate = m.velocity is not None
        names = list(NU) + [k for k in ETA if k in present]
        units = {**{k: QUANTITY_UNIT[k] for k in NU + ETA}}
        self.outputs = tuple(Port(n, units[n], 0.0, self._describe_output(n, frame, estimate)) for n in names)
        self._out_plan = []
        for i, n in enumerate(names):
            key, sign, off = frame[n]
            r = res.get("outputs", key)
            if r is None:
                continue        # an estimated velocity
            self._out_plan.append((i, out_index[r.var], sign * r.gain, sign * r.bias + off))
        self._out_plan = tuple(self._out_plan)
        self._i_psi = names.index("psi") if "psi" in names else -1
        self._i_eta = tuple(names.index(k) for k in ETA) if set(ETA) <= set(names) else ()
        self._estimate = m.velocity
        self._alpha_tc = m.time_constant

        # inputs: raw = (sign * spec - bias) / gain
        # tau_X tau_Y tau_N come first (the allocation reads u[0:3] when there are thrusters)
        in_names = list(TAU) + [k for k in TAU_EXT + A_EXT if res.get("inputs", k) is not None]
        lateral = {"tau_Y", "tau_N", "tau_ext_Y", "tau_ext_N", "a_ext_v", "a_ext_r"}
        self.inputs = tuple(Port(n, QUANTITY_UNIT[n], 0.0) for n in in_names)
        plan = []
        for i, n in enumerate(in_names):
            r = res.get("inputs", n)
            if r is None:
                continue         # tau, allocated to the thrusters
            sign = sb if n in lateral else 1.0
            plan.append((in_index[r.var], i, sign / r.gain, -r.bias / r.gain))
        self._in_plan = tuple(plan)

        # thrusters: (force dst, force gain, bias, rpm k | 0, max rpm, angle dst | -1, angle gain, bias)
        self._alloc = None
        if m.thrusters:
            self._alloc = _allocator(m)
            th = []
            for t in m.thrusters:
                cmd = res.get("thrusters", f"{t.name} {'rpm' if t.rpm is not None else 'force'}")
                ang = res.get("thrusters", f"{t.name} angle")
                th.append((in_index[cmd.var], 1.0 / cmd.gain, -cmd.bias / cmd.gain, t.k or 0.0, t.max_rpm,
                           in_index[ang.var] if ang else -1, sb / ang.gain if ang else 0.0,
                           -ang.bias / ang.gain if ang else 0.0))
            self._thr_plan = tuple(th)
            self._force = [0.0] * len(th)
            self._angle = [0.0] * len(th)
            self.outputs = self.outputs + (Port("saturated", "", 0.0, "1 while a thruster is at its limit"),)
        self._i_sat = len(self.outputs) - 1 if m.thrusters else -1
        self.feedthrough = {}

        # initial states: fmu = (sign * (spec - offset) - bias) / gain, keyed by the SPEC name
        self._init_plan: dict[str, tuple[str, float, float]] = {}
        for spec_key, (fmu_key, sign, off) in frame.items():
            r = res.get("initial", f"{fmu_key}0")
            if r is not None:
                self._init_plan[f"{spec_key}0"] = (r.var, sign / r.gain, (-sign * off - r.bias) / r.gain)
        self._nu0 = [0.0, 0.0, 0.0]

        # the inner slave's buffers are ours
        self._iu = (ctypes.c_double * len(inner.inputs))()
        self._iy = (ctypes.c_double * len(inner.outputs))()
        inner.bind(self._iu, self._iy)
        if m.parameters and hasattr(inner, "set_parameters"):
            inner.set_parameters(m.parameters)

    @staticmethod
    def _describe_output(n: str, frame, estimate: bool) -> str:
        if n in NU and estimate:
            return "estimated from x y psi (see docs/plant_mapping.md)"
        return f"from the FMU's {frame[n][0]}"

    # -- construction from files ----------------------------------------------------------------
    @classmethod
    def from_files(cls, plant: str | Path, mapping: str | Path | PlantMapping, name: str = "plant",
                   parameters: Mapping[str, float] | None = None) -> "MappedPlant":
        """Open the FMU ``plant`` (path, or one of our fidelities) and wrap it with ``mapping``.

        ``parameters`` are set with :meth:`set_parameters` (SPEC initial-state names such as
        ``u0`` through the mapping, anything else as FMU variables).
        """
        from cosim.fmi.importer import open_fmu_slave
        from cosim.fmi.cs_slave import read_description
        from cosim.vessel.plants import plant_fmu
        m = mapping if isinstance(mapping, PlantMapping) else load_mapping(mapping)
        path = plant_fmu(plant)
        res = resolve_mapping(m, read_description(path))
        res.check()
        inner = open_fmu_slave(path, name=name, kind=m.kind, out_of_process=m.out_of_process,
                               integrator=m.integrator, substeps=m.substeps, rtol=m.rtol, timeout=m.timeout)
        try:
            plant_ = cls(inner, res, name=name)
            if parameters:
                plant_.set_parameters(parameters)
        except BaseException:
            inner.terminate()
            raise
        return plant_

    # -- configuration ------------------------------------------------------------------------------
    @property
    def parameters(self) -> dict[str, float]:
        return dict(getattr(self.inner, "parameters", {}) or {})

    def variable_names(self) -> list[str]:
        """The SPEC initial-state names the mapping handles, then the FMU's own variables."""
        inner = self.inner.variable_names() if hasattr(self.inner, "variable_names") else []
        return list(self._init_plan) + [n for n in inner if n not in self._init_plan]

    def set_parameters(self, values: Mapping[str, float]) -> None:
        """Start values: SPEC initial states (``u0 ... psi0``: SI, FRD/NED) through ``[initial]``,
        any other name as an FMU variable (FMU units)."""
        raw: dict[str, float] = {}
        for k, v in values.items():
            if k in self._init_plan:
                var, g, b = self._init_plan[k]
                raw[var] = g * float(v) + b
                if k in ("u0", "v0", "r0"):
                    self._nu0[("u0", "v0", "r0").index(k)] = float(v)
            elif k in INITIAL and k not in self.inner.variable_names():
                raise ConfigError(f"{self.mapping.source}: cannot set the initial state {k}: the mapping has "
                                  f"no [initial] entry for it")
            else:
                raw[k] = v
        if raw:
            self.inner.set_parameters(raw)

    # -- life cycle -----------------------------------------------------------------------------------
    def start(self, start_time: float) -> None:
        self._write_inputs()
        if self._alloc is not None:
            self._alloc.reset()
        self.inner.start(start_time)
        self._inner_step = self.inner.step      # an FMU slave rebinds its step closure on start
        self._psi_raw = None
        self._hist: list[tuple[float, float, float]] = []
        self._nu_f = list(self._nu0)
        self._read_outputs(0.0)

    def _write_inputs(self) -> None:
        u, iu = self.u, self._iu
        for dst, src, g, b in self._in_plan:
            iu[dst] = g * u[src] + b
        if self._alloc is not None:
            force, angle = self._force, self._angle
            sat = self._alloc.allocate(u[0], u[1], u[2], force, angle)
            sqrt = math.sqrt
            for i, (dst, g, b, k, n_max, adst, ag, ab) in enumerate(self._thr_plan):
                f = force[i]
                if k:
                    n = sqrt(abs(f) / k)
                    if n > n_max:
                        n, sat = n_max, True
                    f = n if f >= 0.0 else -n
                iu[dst] = g * f + b
                if adst >= 0:
                    iu[adst] = ag * angle[i] + ab
            self._sat = 1.0 if sat else 0.0

    def step(self, t: float, dt: float) -> None:
        """Inputs in, allocation, one step of the FMU, outputs back (see the class doc)."""
        self._write_inputs()
        self._inner_step(t, dt)
        self._read_outputs(dt)

    def _read_outputs(self, dt: float) -> None:
        y, iy = self.y, self._iy
        for dst, src, g, b in self._out_plan:
            y[dst] = g * iy[src] + b
        ip = self._i_psi
        if ip >= 0:
            # a continuous heading: FMUs often wrap theirs to [0, 360) or (-180, 180]
            p = y[ip]
            if self._psi_raw is None:
                self._psi_cont = p
            else:
                self._psi_cont += math.remainder(p - self._psi_raw, 2.0 * math.pi)
            self._psi_raw = p
            y[ip] = self._psi_cont
        if self._estimate is not None:
            self._estimate_velocity(dt)
        if self._i_sat >= 0:
            y[self._i_sat] = self._sat

    def _estimate_velocity(self, dt: float) -> None:
        y = self.y
        ix, iy_, ip = self._i_eta
        eta = (y[ix], y[iy_], y[ip])
        h = self._hist
        if dt <= 0.0 or not h:                 # at the start: the initial velocity
            nu = list(self._nu0)
        else:
            if len(h) == 1:                    # one sample back: first-order difference
                d = [(a - b) / dt for a, b in zip(eta, h[-1])]
            else:                              # second-order backward difference (no lag)
                d = [(3.0 * a - 4.0 * b + c) / (2.0 * dt) for a, b, c in zip(eta, h[-1], h[-2])]
            c, s = math.cos(eta[2]), math.sin(eta[2])
            nu = [c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]]     # J(psi)^T eta_dot
            if self._estimate == "filtered":
                a = dt / (self._alpha_tc + dt)
                nu = [f + a * (x - f) for f, x in zip(self._nu_f, nu)]
        self._nu_f = nu
        h.append(eta)
        del h[:-2]
        y[0], y[1], y[2] = nu

    def reset(self) -> None:
        self.inner.reset()

    def terminate(self) -> None:
        self.inner.terminate()

    # -- state ---------------------------------------------------------------------------------------
    def get_state(self):
        """(inner FMU state, the mapping's own memory: heading, velocity history, azimuth angles)."""
        mine = (list(self.y), self._psi_raw, getattr(self, "_psi_cont", 0.0), list(self._hist),
                list(self._nu_f), list(self._alloc.angles) if self._alloc else None)
        return (self.inner.get_state(), mine)

    def set_state(self, state) -> None:
        inner_state, (y, psi_raw, psi_cont, hist, nu_f, angles) = state
        self.inner.set_state(inner_state)
        for i, v in enumerate(y):
            self.y[i] = v
        self._psi_raw, self._psi_cont, self._hist, self._nu_f = psi_raw, psi_cont, list(hist), list(nu_f)
        if angles is not None:
            self._alloc.reset(angles)

    def free_state(self, state) -> None:
        if hasattr(self.inner, "free_state"):
            self.inner.free_state(state[0])

    def get_value(self, name: str) -> float:
        return self.inner.get_value(name)


def mapped_plant(plant: str | Path, mapping: str | Path, name: str = "plant",
                 parameters: Mapping[str, float] | None = None) -> MappedPlant:
    """Shorthand for :meth:`MappedPlant.from_files`."""
    return MappedPlant.from_files(plant, mapping, name=name, parameters=parameters)


__all__ = ["PlantMapping", "SignalSpec", "ThrusterSpec", "Resolution", "ResolvedSignal", "MappedPlant",
           "load_mapping", "parse_mapping", "resolve_mapping", "mapped_plant"]
