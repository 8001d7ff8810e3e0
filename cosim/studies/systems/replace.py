"""One of our controllers in someone else's system: a component swapped for a project slave.

A *ports file* (TOML) says which connector of the replaced component each port of the newcomer
takes over::

    component = "dp"                      # optional: checked against the component replaced
    [inputs]                              # newcomer input = connector of the component
    u = "surge_speed"                     # a connector name ...
    r = { connector = "yaw_rate", factor = 1.0, offset = 0.0 }   # ... or with a map
    u_d = "surge_ref"
    u_d_next = "surge_ref"                # one connector may feed several ports
    [outputs]                             # newcomer output = connector(s) of the component
    tau_X = "force_x"
    tau_Y = [{ connector = "force_y", factor = -1.0 }]

Every connection of the system into or out of the component is re-routed to the port that takes
its connector over, keeping the system's own linear map, and converting units: the value a
connector carried (in the connector's unit) is converted to the port's unit (and back for
outputs), then ``port = factor * value + offset`` (outputs: ``connector = factor * port + offset``).
Where the system's connection did nothing but convert units, the value goes straight from the
source's unit to the port's (no conversion there and back: a source in the port's unit arrives
bit for bit).
A connected connector that no port takes over, a port left without a connector, a connector
nothing connects, or units that do not convert are refused by name.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import tomllib

from cosim.core.errors import ConfigError
from cosim.core.slave import Slave
from cosim.fmi.units import conversion, parse_unit, same_quantity
from cosim.system.builder import SystemMaster

__all__ = ["PortMap", "load_port_map", "parse_replacements", "replace_component", "replace_with_controller"]


@dataclass(frozen=True)
class _End:
    connector: str
    factor: float = 1.0
    offset: float = 0.0


@dataclass
class PortMap:
    """A ports file: ``inputs[port] = _End``, ``outputs[port] = [_End, ...]``."""

    source: str
    component: str | None = None
    inputs: dict[str, _End] = field(default_factory=dict)
    outputs: dict[str, list[_End]] = field(default_factory=dict)


def _end(value: Any, where: str) -> _End:
    if isinstance(value, str) and value:
        return _End(value)
    if isinstance(value, dict):
        unknown = set(value) - {"connector", "factor", "offset"}
        if unknown:
            raise ConfigError(f"{where}: unknown key(s) {', '.join(sorted(unknown))} (connector, factor, offset)")
        con = value.get("connector")
        if not isinstance(con, str) or not con:
            raise ConfigError(f"{where}: 'connector' must be a connector name")
        nums = []
        for key, default in (("factor", 1.0), ("offset", 0.0)):
            v = value.get(key, default)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ConfigError(f"{where}.{key}: must be a finite number")
            nums.append(float(v))
        return _End(con, *nums)
    raise ConfigError(f"{where}: must be a connector name or {{ connector = ..., factor = ..., offset = ... }}")


def load_port_map(path: str | Path) -> PortMap:
    """Read a ports file (ConfigError naming the file and the key on any mistake)."""
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"{p}: no such ports file") from None
    except (OSError, UnicodeDecodeError) as e:
        raise ConfigError(f"{p}: cannot be read ({e})") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{p}: not valid TOML ({e})") from None
    unknown = set(data) - {"component", "inputs", "outputs"}
    if unknown:
        raise ConfigError(f"{p}: unknown key(s) {', '.join(sorted(unknown))} (component, inputs, outputs)")
    comp = data.get("component")
    if comp is not None and (not isinstance(comp, str) or not comp):
        raise ConfigError(f"{p}: component: must be a component name")
    pm = PortMap(str(p), comp)
    for section in ("inputs", "outputs"):
        table = data.get(section, {})
        if not isinstance(table, dict):
            raise ConfigError(f"{p}: [{section}] must be a table of port = connector")
        for port, value in table.items():
            where = f"{p}: {section}.{port}"
            if section == "inputs":
                pm.inputs[port] = _end(value, where)
            else:
                items = value if isinstance(value, list) else [value]
                if not items:
                    raise ConfigError(f"{where}: an empty list maps the output nowhere")
                pm.outputs[port] = [_end(v, f"{where}[{i}]") for i, v in enumerate(items)]
    return pm


def _unit_map(frm: str, to: str, where: str) -> tuple[float, float]:
    """(gain, bias) from unit ``frm`` to ``to``; identity when either is unknown or empty."""
    try:
        a, b = parse_unit(frm), parse_unit(to)
    except ConfigError:
        return 1.0, 0.0
    if not frm.strip() or not to.strip():
        return 1.0, 0.0
    if not same_quantity(a, b):
        raise ConfigError(f"{where}: {frm!r} cannot be converted to {to!r}")
    return conversion(a, b)


def _port_unit(master: SystemMaster, signal: str, outputs: bool) -> str:
    name, _, port = signal.partition(".")
    sl = master.slave(name)
    for p in (sl.outputs if outputs else sl.inputs):
        if p.name == port:
            return p.unit
    return ""


def replace_component(master: SystemMaster, component: str, slave: Slave, ports: PortMap, *,
                      multiple: int | None = None) -> Slave:
    """Swap ``component`` of ``master`` for ``slave`` (named ``component``), re-routing its connections.

    ``multiple`` is the newcomer's step multiple (default: the replaced component's).
    """
    src = ports.source
    if ports.component is not None and ports.component != component:
        raise ConfigError(f"{src}: the ports file is for component {ports.component!r}, not {component!r}")
    if slave.name != component:
        raise ConfigError(f"the replacement of {component!r} must be named {component!r}, not {slave.name!r}")
    old = master.slave(component)
    in_units = {p.name: p.unit for p in old.inputs}
    out_units = {p.name: p.unit for p in old.outputs}
    prefix = f"{component}."
    incoming = {k.dst[len(prefix):]: (k.src, *master.transforms.get(k.dst, (1.0, 0.0)))
                for k in master.connections if k.dst.startswith(prefix)}
    outgoing: dict[str, list[tuple[str, float, float]]] = {}
    for k in master.connections:
        if k.src.startswith(prefix):
            outgoing.setdefault(k.src[len(prefix):], []).append((k.dst, *master.transforms.get(k.dst, (1.0, 0.0))))

    new_in = {p.name: p.unit for p in slave.inputs}
    new_out = {p.name: p.unit for p in slave.outputs}
    for port in set(ports.inputs) - set(new_in):
        raise ConfigError(f"{src}: inputs.{port}: the replacement has no input {port!r} "
                          f"(inputs: {', '.join(new_in)})")
    for port in set(ports.outputs) - set(new_out):
        raise ConfigError(f"{src}: outputs.{port}: the replacement has no output {port!r} "
                          f"(outputs: {', '.join(new_out)})")
    missing = [p for p in new_in if p not in ports.inputs]
    if missing:
        raise ConfigError(f"{src}: [inputs] maps no connector to the replacement's input(s) {', '.join(missing)}")

    plan_in = []
    for port, end in ports.inputs.items():
        where = f"{src}: inputs.{port}"
        if end.connector not in in_units:
            raise ConfigError(f"{where}: component {component!r} has no input connector {end.connector!r} "
                              f"(inputs: {', '.join(in_units) or 'none'})")
        if end.connector not in incoming:
            raise ConfigError(f"{where}: nothing in the system connects {component}.{end.connector}")
        s, a, b = incoming[end.connector]
        src_unit = _port_unit(master, s, outputs=True)
        if (a, b) == _unit_map(src_unit, in_units[end.connector], where):
            # the system only converted units: convert straight to the port's unit (exact when
            # they are the same, instead of a conversion there and back)
            g, c = _unit_map(src_unit, new_in[port], where)
            a, b = 1.0, 0.0
        else:
            g, c = _unit_map(in_units[end.connector], new_in[port], where)
        # port = factor * (g * (a * src + b) + c) + offset
        plan_in.append((s, port, end.factor * g * a, end.factor * (g * b + c) + end.offset))
    covered_in = {e.connector for e in ports.inputs.values()}
    for con in incoming:
        if con not in covered_in:
            raise ConfigError(f"{src}: no input port takes over connector {component}.{con} "
                              f"(connected from {incoming[con][0]})")
    plan_out = []
    covered_out = set()
    for port, ends in ports.outputs.items():
        for end in ends:
            where = f"{src}: outputs.{port}"
            if end.connector not in out_units:
                raise ConfigError(f"{where}: component {component!r} has no output connector {end.connector!r} "
                                  f"(outputs: {', '.join(out_units) or 'none'})")
            covered_out.add(end.connector)
            for d, a, b in outgoing.get(end.connector, ()):
                dst_unit = _port_unit(master, d, outputs=False)
                if (a, b) == _unit_map(out_units[end.connector], dst_unit, where):
                    g, c = _unit_map(new_out[port], dst_unit, where)      # units only: straight
                    a, b = 1.0, 0.0
                else:
                    g, c = _unit_map(new_out[port], out_units[end.connector], where)
                # dst = a * (factor * (g * port + c) + offset) + b
                plan_out.append((port, d, a * end.factor * g, a * (end.factor * c + end.offset) + b))
    for con in outgoing:
        if con not in covered_out:
            raise ConfigError(f"{src}: no output port takes over connector {component}.{con} "
                              f"(connected to {', '.join(d for d, _, _ in outgoing[con])})")

    m = master.multiples[component] if multiple is None else multiple
    master.remove(component)
    master.add(slave, m)
    for s, port, a, b in plan_in:
        master.connect(s, f"{component}.{port}", factor=a, offset=b)
    for port, d, a, b in plan_out:
        master.connect(f"{component}.{port}", d, factor=a, offset=b)
    return slave


def replace_with_controller(master: SystemMaster, component: str, controller: Any, ports: str | Path | PortMap,
                            **options: Any) -> Slave:
    """Swap ``component`` for one of our controllers (preset, gains file or gains object).

    ``options`` are the design options of :func:`controllers.make_controller` (``nominal``,
    ``tde_order``, ``reference``, ``params``); the sampling time T is the replaced component's step.
    The replaced component is terminated.
    """
    from controllers import make_controller
    pm = ports if isinstance(ports, PortMap) else load_port_map(ports)
    T = master.step_size * master.multiples[master.slave(component).name]
    ctrl = make_controller(controller, T=T, name=component, **{k: v for k, v in options.items() if v is not None})
    old = master.slave(component)
    replace_component(master, component, ctrl, pm)
    old.terminate()
    return ctrl


def parse_replacements(specs: list[str], ports: list[str]) -> list[tuple[str, str, str]]:
    """``--replace COMPONENT=CONTROLLER`` and ``--ports FILE`` pairs as (component, controller, ports file)."""
    if len(specs) != len(ports):
        raise ConfigError(f"--replace: give one --ports file per replaced component ({len(specs)} --replace, "
                          f"{len(ports)} --ports)")
    out = []
    for spec, pf in zip(specs, ports):
        comp, eq, ctrl = spec.partition("=")
        if not eq or not comp or not ctrl:
            raise ConfigError(f"--replace {spec!r}: write COMPONENT=CONTROLLER (a preset or a gains file)")
        out.append((comp, ctrl, pf))
    return out
