"""Plant mapping files, the file itself: TOML -> :class:`PlantMapping` (checked, not yet resolved).

The format is documented in ``docs/plant_mapping.md``; resolution against an FMU is in
:mod:`cosim.vessel.mapping.resolve`, the runtime slave in :mod:`cosim.vessel.mapping.plant`.
"""
from __future__ import annotations

import difflib
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cosim.core import values
from cosim.core.errors import ConfigError
from cosim.fmi.units import parse_unit
from cosim.vessel.names import A_EXT, ETA, NU, TAU, TAU_EXT
from cosim.vessel.names import INITIAL as _INITIAL_OF
from cosim.vessel.observer.settings import NOISE_KEYS, WaveSettings, parse_noise, parse_waves

#: start-value parameters of the states, in state order
INITIAL = tuple(_INITIAL_OF.values())

#: the unit every quantity is converted to (docs/model.md), by plant name
QUANTITY_UNIT = {
    "u": "m/s", "v": "m/s", "r": "rad/s", "x": "m", "y": "m", "psi": "rad",
    "x_dot": "m/s", "y_dot": "m/s", "psi_dot": "rad/s",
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
VELOCITY_METHODS = ("backward", "filtered", "observer")
#: earth-frame velocity outputs (the FMU's earth frame), rotated into BODY with the heading
EARTH_VELOCITY = ("x_dot", "y_dot", "psi_dot")
#: [velocity] keys of the observer: its noise assumptions (cosim.vessel.observer.ObserverTuning),
#: 3 numbers each, and its wave model (cosim.vessel.observer.WaveSettings)
OBSERVER_KEYS = NOISE_KEYS + ("waves",)

# plant output <- (FMU key, sign, offset): spec = sign * fmu + offset (in SI, after the units)
_BODY_OUT = {"FRD": {"u": ("u", 1.0, 0.0), "v": ("v", 1.0, 0.0), "r": ("r", 1.0, 0.0)},
             "FLU": {"u": ("u", 1.0, 0.0), "v": ("v", -1.0, 0.0), "r": ("r", -1.0, 0.0)}}
_EARTH_OUT = {"NED": {"x": ("x", 1.0, 0.0), "y": ("y", 1.0, 0.0), "psi": ("psi", 1.0, 0.0)},
              "NWU": {"x": ("x", 1.0, 0.0), "y": ("y", -1.0, 0.0), "psi": ("psi", -1.0, 0.0)},
              # ENU: x east, y north, yaw counter-clockwise from east
              "ENU": {"x": ("y", 1.0, 0.0), "y": ("x", 1.0, 0.0), "psi": ("psi", -1.0, math.pi / 2)}}
# plant earth-frame velocity <- (FMU key, sign): the time derivatives of the positions above
_EARTH_RATE = {"NED": {"x_dot": ("x_dot", 1.0), "y_dot": ("y_dot", 1.0), "psi_dot": ("psi_dot", 1.0)},
               "NWU": {"x_dot": ("x_dot", 1.0), "y_dot": ("y_dot", -1.0), "psi_dot": ("psi_dot", -1.0)},
               "ENU": {"x_dot": ("y_dot", 1.0), "y_dot": ("x_dot", 1.0), "psi_dot": ("psi_dot", -1.0)}}
_Z_UP = {"FRD": False, "FLU": True, "NED": False, "NWU": True, "ENU": True}


def _body_sign(body: str) -> float:
    """Sign of the lateral and yaw components (y, N, v, r, angles) in the FMU's BODY frame."""
    return -1.0 if body == "FLU" else 1.0


# -- the file -------------------------------------------------------------------------------------
#: the key of a mapped variable that makes its unit (or scale/offset) win over the FMU's declaration
OVERRIDE_KEY = "override_declared_unit"
_SIGNAL_KEYS = ("var", "unit", "scale", "offset", OVERRIDE_KEY)


@dataclass(frozen=True)
class SignalSpec:
    """One mapped variable: ``var`` in ``unit`` (or ``value = scale * raw + offset``).

    ``where`` is the file position for messages, e.g. ``"[outputs] u"``.
    ``override_declared_unit``: the mapping's unit (or scale/offset) is used even where the FMU
    declares another (a user who knows the FMU better than its modelDescription).
    """

    where: str
    key: str
    var: str
    unit: str | None = None
    scale: float | None = None
    offset: float | None = None
    override_declared_unit: bool = False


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
    k_reverse: float | None = None     #: N/rpm2 in reverse (default k)
    max_rate_deg: float = math.inf     #: azimuths: angle rate limit, deg/s
    delivered_force: SignalSpec | None = None   #: FMU output: the thrust delivered (N; azimuth: its magnitude)
    delivered_rpm: SignalSpec | None = None     #: FMU output: the rpm turned (thrust k n|n|)
    delivered_angle: SignalSpec | None = None   #: FMU output: an azimuth's angle turned to

    @property
    def delivered(self) -> bool:
        """The FMU reports what this thruster delivers (delivered_force or delivered_rpm)."""
        return self.delivered_force is not None or self.delivered_rpm is not None


@dataclass(frozen=True)
class PlantMapping:
    """A plant mapping file, parsed and checked on its own (see the module doc).

    Attributes
    ----------
    source : str
        The file (for messages).
    kind, out_of_process, integrator, substeps, rtol, timeout
        ``[fmu]``: how to import the FMU (see :func:`cosim.fmi.importer.open_fmu_slave`).
    algorithm : str
        ``[fmu] algorithm``: for a plant that is a system file, the algorithm its own master steps
        it with (``"gauss-seidel"``, the default, or ``"jacobi"``; docs/systems.md).
    body, earth : str
        ``[frames]``: the FMU's BODY (FRD, FLU) and earth (NED, NWU, ENU) frames.
    outputs, inputs, initial : tuple of SignalSpec
    parameters : dict
        ``[parameters]``: FMU start values, in the FMU's units.
    velocity, time_constant, observer
        ``[velocity]``: how to estimate u v r from x y psi (None: u v r are mapped, or the earth-frame
        velocities x_dot y_dot with r or psi_dot); ``observer``: the observer's noise assumptions;
        ``waves``: its wave model (``[velocity] waves``; None: no wave filtering).
    thrusters : tuple of ThrusterSpec
    """

    source: str
    kind: str = "auto"
    out_of_process: str | bool = "auto"
    integrator: str = "rk4"
    substeps: int = 4
    rtol: float = 1e-8
    timeout: float | None = None
    algorithm: str = "gauss-seidel"
    body: str = "FRD"
    earth: str = "NED"
    outputs: tuple[SignalSpec, ...] = ()
    inputs: tuple[SignalSpec, ...] = ()
    initial: tuple[SignalSpec, ...] = ()
    parameters: dict[str, Any] = field(default_factory=dict)
    velocity: str | None = None
    time_constant: float = 0.05
    observer: tuple[tuple[str, tuple[float, float, float]], ...] = ()
    waves: WaveSettings | None = None
    thrusters: tuple[ThrusterSpec, ...] = ()
    description: str = ""

    def output(self, key: str) -> SignalSpec | None:
        return next((s for s in self.outputs if s.key == key), None)


_SECTIONS = {"description", "fmu", "frames", "outputs", "inputs", "initial", "parameters", "velocity",
             "thrusters"}
_FMU_KEYS = {"kind", "out_of_process", "integrator", "substeps", "rtol", "timeout", "algorithm"}
_THRUSTER_KEYS = {"name", "type", "x", "y", "direction_deg", "max_force", "min_force", "weight",
                  "force", "angle", "rpm", "k", "max_rpm", "k_reverse", "max_rate_deg",
                  "delivered_force", "delivered_rpm", "delivered_angle"}


def _unknown(where: str, key: str, known) -> ConfigError:
    near = difflib.get_close_matches(key, sorted(known), n=1)
    hint = f"; did you mean {near[0]!r}?" if near else f"; known: {', '.join(sorted(known))}"
    return ConfigError(f"{where}: unknown key {key!r}{hint}")


#: most sub-steps per macro step of a model-exchange integrator
MAX_SUBSTEPS = 10_000

#: most thrusters in one mapping
MAX_THRUSTERS = 64


def _number(src: str, where: str, value, positive: bool = False) -> float:
    # finite, not subnormal, in the float range (a 400-digit TOML integer is refused here)
    return values.real(value, f"{src}: {where}", positive=positive)


def _section(src: str, data: Mapping[str, Any], name: str, default):
    """``data[name]`` when it is a table (``[name]``), else a one-line ConfigError."""
    value = data.get(name, default)
    if value is not default and not isinstance(value, dict):
        raise ConfigError(f"{src}: [{name}] must be a table, got {values.describe(value)}")
    return value


def _variable(src: str, where: str, value) -> str:
    return values.text(value, f"{src}: {where}", max_length=1000, nonempty=True)


def _signal(src: str, where: str, key: str, value) -> SignalSpec:
    if isinstance(value, str):
        if not value:
            raise ConfigError(f"{src}: {where}: empty variable name")
        return SignalSpec(where, key, _variable(src, where, value))
    if not isinstance(value, dict):
        raise ConfigError(f"{src}: {where} must be a variable name or a table "
                          f"{{ var = \"...\", unit = \"...\" }}, got {value!r}")
    extra = set(value) - set(_SIGNAL_KEYS)
    if extra:
        raise _unknown(f"{src}: {where}", sorted(extra)[0], _SIGNAL_KEYS)
    var = value.get("var")
    if not isinstance(var, str) or not var:
        raise ConfigError(f"{src}: {where}: give the FMU variable as var = \"name\"")
    _variable(src, where, var)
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
    override = value.get(OVERRIDE_KEY, False)
    if not isinstance(override, bool):
        raise ConfigError(f"{src}: {where}: {OVERRIDE_KEY} must be true or false, got {values.describe(override)}")
    if override and unit is None and scale is None and offset is None:
        raise ConfigError(f"{src}: {where}: {OVERRIDE_KEY} = true needs the unit to use instead of the FMU's: "
                          "give unit = \"...\" (or scale/offset) in the same table")
    return SignalSpec(where, key, var, unit, scale, offset, override)


def _signals(src: str, section: str, table, allowed: Sequence[str]) -> tuple[SignalSpec, ...]:
    if table is None:
        return ()
    if not isinstance(table, dict):
        raise ConfigError(f"{src}: [{section}] must be a table, got {values.describe(table)}")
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
    name = values.text(t.get("name", f"thruster{i + 1}"), f"{src}: {where} name", max_length=100, nonempty=True)
    where = f"[[thrusters]] {name}"
    kind = t.get("type", "fixed")
    if not isinstance(kind, str) or kind not in ("azimuth", "fixed"):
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
    if min_force is not None and not min_force <= max_force:
        raise ConfigError(f"{src}: {where}: min_force = {min_force:g} N is above max_force = {max_force:g} N")
    max_rpm = _number(src, f"{where} max_rpm", t["max_rpm"], positive=True) if "max_rpm" in t else math.inf
    k_reverse = None
    if "k_reverse" in t:
        if rpm is None:
            raise ConfigError(f"{src}: {where}: k_reverse (N/rpm2 in reverse) applies to an rpm command")
        k_reverse = _number(src, f"{where} k_reverse", t["k_reverse"], positive=True)
    max_rate = math.inf
    if "max_rate_deg" in t:
        if kind != "azimuth":
            raise ConfigError(f"{src}: {where}: max_rate_deg (deg/s) limits an azimuth's angle; this thruster is fixed")
        max_rate = _number(src, f"{where} max_rate_deg", t["max_rate_deg"], positive=True)
    delivered = {k_: _signal(src, f"{where} {k_}", k_.removeprefix("delivered_"), t[k_])
                 for k_ in ("delivered_force", "delivered_rpm", "delivered_angle") if k_ in t}
    if "delivered_force" in delivered and "delivered_rpm" in delivered:
        raise ConfigError(f"{src}: {where}: give the delivered thrust once, delivered_force or delivered_rpm")
    if "delivered_rpm" in delivered and k is None:
        raise ConfigError(f"{src}: {where}: delivered_rpm needs the thrust coefficient k (N/rpm2)")
    if "delivered_angle" in delivered and kind != "azimuth":
        raise ConfigError(f"{src}: {where}: delivered_angle is an azimuth's; this thruster is fixed")
    if kind == "azimuth" and ("delivered_angle" in delivered) != ("delivered_force" in delivered or "delivered_rpm" in delivered):
        raise ConfigError(f"{src}: {where}: an azimuth's delivered force needs both its delivered thrust "
                          "(delivered_force or delivered_rpm) and its delivered_angle")
    return ThrusterSpec(where, name, kind == "azimuth", _number(src, f"{where} x", t["x"]),
                        _number(src, f"{where} y", t["y"]),
                        _number(src, f"{where} direction_deg", t.get("direction_deg", 0.0)),
                        max_force, min_force, _number(src, f"{where} weight", t.get("weight", 1.0), True),
                        force, angle, rpm, k, max_rpm, k_reverse, max_rate,
                        delivered.get("delivered_force"), delivered.get("delivered_rpm"),
                        delivered.get("delivered_angle"))


def load_mapping(path: str | os.PathLike) -> PlantMapping:
    """Read and check a plant mapping TOML file (ConfigError naming the file and the key)."""
    p = Path(path)
    if not p.exists():
        raise ConfigError(f"{p}: no such mapping file")
    return parse_mapping(values.read_toml(p, "mapping file"), str(p))


def parse_mapping(data: Mapping[str, Any], source: str = "<mapping>") -> PlantMapping:
    """A :class:`PlantMapping` from a parsed TOML document (see :func:`load_mapping`)."""
    src = source
    for k in data:
        if k not in _SECTIONS:
            raise _unknown(src, k, _SECTIONS)
    fmu = _section(src, data, "fmu", {})
    for k in fmu:
        if k not in _FMU_KEYS:
            raise _unknown(f"{src}: [fmu]", k, _FMU_KEYS)
    kind = fmu.get("kind", "auto")
    if not isinstance(kind, str) or kind not in ("auto", "cs", "me"):
        raise ConfigError(f"{src}: [fmu] kind must be \"auto\", \"cs\" or \"me\", got {values.describe(kind)}")
    oop = fmu.get("out_of_process", "auto")
    if not (isinstance(oop, bool) or oop == "auto"):
        raise ConfigError(f"{src}: [fmu] out_of_process must be \"auto\", true or false, got {values.describe(oop)}")
    integrator = fmu.get("integrator", "rk4")
    if not isinstance(integrator, str) or integrator not in ("rk4", "cvode"):
        raise ConfigError(f"{src}: [fmu] integrator must be \"rk4\" or \"cvode\", got {values.describe(integrator)}")
    substeps = fmu.get("substeps", 4)
    if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
        raise ConfigError(f"{src}: [fmu] substeps must be a positive integer, got {values.describe(substeps)}")
    if substeps > MAX_SUBSTEPS:
        raise ConfigError(f"{src}: [fmu] substeps must be at most {MAX_SUBSTEPS}, got {values.describe(substeps)}")
    rtol = values.real(fmu.get("rtol", 1e-8), f"{src}: [fmu] rtol", positive=True, high=0.5)
    timeout = fmu.get("timeout")
    if timeout is not None:
        timeout = values.real(timeout, f"{src}: [fmu] timeout", positive=True, high=1e6)
    algorithm = fmu.get("algorithm", "gauss-seidel")
    if not isinstance(algorithm, str) or algorithm not in ("gauss-seidel", "jacobi"):
        raise ConfigError(f"{src}: [fmu] algorithm (of a system plant) must be \"gauss-seidel\" or \"jacobi\", "
                          f"got {values.describe(algorithm)}")
    frames = _section(src, data, "frames", {})
    for k in frames:
        if k not in ("body", "earth"):
            raise _unknown(f"{src}: [frames]", k, ("body", "earth"))
    body = frames.get("body", "FRD")
    if not isinstance(body, str) or body not in BODY_FRAMES:
        raise ConfigError(f"{src}: [frames] body must be one of {', '.join(BODY_FRAMES)}, got {values.describe(body)}")
    earth = frames.get("earth", "NED" if body == "FRD" else "NWU")
    if not isinstance(earth, str) or earth not in EARTH_FRAMES:
        raise ConfigError(f"{src}: [frames] earth must be one of {', '.join(EARTH_FRAMES)}, got {values.describe(earth)}")
    if _Z_UP[body] != _Z_UP[earth]:
        raise ConfigError(f"{src}: [frames] body {body} has z {'up' if _Z_UP[body] else 'down'} but earth "
                          f"{earth} has z {'up' if _Z_UP[earth] else 'down'}: a heading and a yaw rate "
                          "must turn about the same axis")
    outputs = _signals(src, "outputs", data.get("outputs"), NU + ETA + EARTH_VELOCITY)
    inputs = _signals(src, "inputs", data.get("inputs"), TAU + TAU_EXT + A_EXT)
    initial = _signals(src, "initial", data.get("initial"), INITIAL)
    params = data.get("parameters", {})
    if not isinstance(params, dict):
        raise ConfigError(f"{src}: [parameters] must be a table of FMU variable = value")
    for k, v in params.items():
        if isinstance(v, (dict, list)):
            raise ConfigError(f"{src}: [parameters] {k}: give a plain value (in the FMU's units)")
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            # integers go to Integer variables (32 bit in FMI 2.0): within 64 bits at least
            if isinstance(v, int):
                values.integer(v, f"{src}: [parameters] {k}", low=-2**63, high=2**63 - 1)
            else:
                values.real(v, f"{src}: [parameters] {k}")
        elif isinstance(v, str):
            values.text(v, f"{src}: [parameters] {k}")
    vel = _section(src, data, "velocity", None)
    method, tc = None, 0.05
    observer: dict[str, tuple[float, float, float]] = {}
    waves = None
    if vel is not None:
        keys = ("method", "time_constant") + OBSERVER_KEYS
        for k in vel:
            if k not in keys:
                raise _unknown(f"{src}: [velocity]", k, keys)
        method = vel.get("method", "backward")
        if not isinstance(method, str) or method not in VELOCITY_METHODS:
            raise ConfigError(f"{src}: [velocity] method must be one of {', '.join(VELOCITY_METHODS)}, "
                              f"got {method!r}")
        tc = _number(src, "[velocity] time_constant", vel.get("time_constant", 0.05), positive=True)
        for k in OBSERVER_KEYS:
            if k in vel and method != "observer":
                raise ConfigError(f"{src}: [velocity] {k} tunes the observer; it needs method = \"observer\"")
        observer = parse_noise(f"{src}: [velocity]", vel)
        if "waves" in vel:
            waves = parse_waves(vel["waves"], f"{src}: [velocity] waves")
    thr = data.get("thrusters", [])
    if not isinstance(thr, list):
        raise ConfigError(f"{src}: thrusters must be an array of tables, [[thrusters]], got {values.describe(thr)}")
    if len(thr) > MAX_THRUSTERS:
        raise ConfigError(f"{src}: [[thrusters]]: {len(thr)} thrusters; at most {MAX_THRUSTERS} are allowed")
    thrusters = tuple(_thruster(src, i, t) for i, t in enumerate(thr))
    if len({t.name for t in thrusters}) != len(thrusters):
        raise ConfigError(f"{src}: [[thrusters]] names must be unique")
    reported = [t.name for t in thrusters if t.delivered]
    if reported and len(reported) < len(thrusters):
        lacking = [t.name for t in thrusters if not t.delivered]
        raise ConfigError(f"{src}: [[thrusters]] {', '.join(lacking)}: no delivered_force (or delivered_rpm); the "
                          "delivered force is the sum over every thruster, so give it for all of them or none")
    return PlantMapping(source=src, kind=kind, out_of_process=oop, integrator=integrator, substeps=substeps,
                        rtol=rtol, timeout=timeout, algorithm=algorithm, body=body, earth=earth, outputs=outputs,
                        inputs=inputs,
                        initial=initial, parameters=dict(params), velocity=method, time_constant=tc,
                        observer=tuple(sorted(observer.items())), waves=waves,
                        thrusters=thrusters,
                        description=values.text(data.get("description", ""), f"{src}: description"))


