"""From a system file to a running master: :func:`load_system`, :class:`SystemMaster`.

>>> from cosim.system import load_system
>>> m = load_system("loop.ssp", algorithm="jacobi")      # a Master, FMUs loaded
>>> m.remove("ctrl"); m.add(my_controller)                # swap a component for a Python slave
>>> m.connect("plant.u", "ctrl.u"); m.connect("ctrl.tau_X", "plant.tau_X", factor=1000.0)
>>> result = m.run()                                       # stop time from the file
>>> m.terminate()

Every component becomes a slave through :func:`cosim.fmi.importer.open_fmu_slave`, so every FMI
version and interface the project imports works in a system, and an FMU that may be
instantiated only once per process gets a worker process of its own. A component's step size is
a whole multiple of the base step. Connections carry their composed linear map (SSP's
``LinearTransformation`` after the unit conversion); :mod:`cosim.system.staging` applies it.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

from cosim.core.errors import AlgebraicLoopError, ConfigError, ConnectionError_, CosimError, FMUError
from cosim.core.master import Master, S, SimulationResult
from cosim.core.slave import Slave
from cosim.core.values import MAX_STEP_COUNT
from cosim.system.description import Component, SystemDescription
from cosim.system.resolve import Link, Resolved, resolve
from cosim.system.staging import InputStage
from cosim.system.xmlfile import SystemFileError

__all__ = ["SystemMaster", "build_master", "load_system", "read_system", "is_system_path", "system_files"]


class SystemMaster(Master):
    """A :class:`~cosim.core.master.Master` with what a system file adds.

    * ``connect(src, dst, factor=, offset=)``: a connection with a linear map, ``dst = factor * src + offset``;
    * :meth:`disconnect`, :meth:`remove`: reconnect a loaded system from a script;
    * :meth:`run` defaults to the file's start and stop times;
    * :meth:`terminate` also removes the extracted archive.

    Attributes
    ----------
    description : SystemDescription or None
        What the system was built from.
    start_time, stop_time : float, float or None
        Defaults for :meth:`run` (s).
    """

    def __init__(self, step_size: float, method: str = "gauss-seidel", *, description: SystemDescription | None = None,
                 start_time: float = 0.0, stop_time: float | None = None) -> None:
        super().__init__(step_size, method)
        self.description = description
        self.start_time = float(start_time)
        self.stop_time = stop_time
        self.transforms: dict[str, tuple[float, float]] = {}
        #: what the user should know about the file (unconverted units, skipped elements)
        self.notes: list[str] = []

    # -- wiring -----------------------------------------------------------------------------------
    def connect(self, src: str, dst: str, *, factor: float = 1.0, offset: float = 0.0) -> None:
        """Connect output ``src`` to input ``dst`` (``"slave.port"``), delivering ``factor * src + offset``."""
        if not (math.isfinite(factor) and math.isfinite(offset)):
            raise ConnectionError_(f"connection {src} -> {dst}: factor and offset must be finite")
        super().connect(src, dst)
        if factor != 1.0 or offset != 0.0:
            self.transforms[dst] = (float(factor), float(offset))
        else:
            self.transforms.pop(dst, None)

    def disconnect(self, dst: str) -> str:
        """Remove the connection into input ``dst``; returns its source ``"slave.port"``."""
        for i, c in enumerate(self.connections):
            if c.dst == dst:
                del self.connections[i]
                self.transforms.pop(dst, None)
                self._plan = None
                return c.src
        raise ConnectionError_(f"no connection into {dst}")

    def remove(self, name: str) -> Slave:
        """Take slave ``name`` out with all its connections (it is returned, not terminated)."""
        slave = self.slave(name)
        prefix = f"{name}."
        self.connections = [c for c in self.connections
                            if not (c.src.startswith(prefix) or c.dst.startswith(prefix))]
        self.transforms = {d: t for d, t in self.transforms.items() if not d.startswith(prefix)}
        del self.slaves[name]
        del self.multiples[name]
        self._plan = None
        return slave

    def replace(self, slave: S) -> S:
        out = super().replace(slave)
        self._plan = None          # the stages wrap the old slave: rebuild them
        return out

    # -- compilation ------------------------------------------------------------------------------
    def _compile(self):
        if self._plan is not None:
            return self._plan
        ops: dict[str, tuple[list, list]] = {}
        for c in self.connections:
            s, _sp = self._split(c.src)
            d, ins = self._resolve(c.dst, "input")
            aff, lat = ops.setdefault(d.name, ([], []))
            period = math.lcm(self.multiples[s.name], self.multiples[d.name])
            for i in ins:
                if c.dst in self.transforms:
                    a, b = self.transforms[c.dst]
                    aff.append((i, a, b))
                if period > self.multiples[d.name]:
                    lat.append((i, period))
        raw = self.slaves
        self.slaves = {n: (InputStage(sl, *ops[n], multiple=self.multiples[n]) if any(ops.get(n, ())) else sl)
                       for n, sl in raw.items()}
        try:
            plan = super()._compile()
        finally:
            self.slaves = raw
        if self.method == "jacobi":
            # Under Jacobi the stepping order changes nothing, but the master starts the slaves
            # in it, each from the connected values of its inputs: start the sources of the
            # inputs a slave's outputs depend on before it, as libcosim's initialisation does
            plan.steps[:] = _start_order(plan.steps, self.connections, self._split, self.feedthrough)
            plan.order[:] = [st for st, *_ in plan.steps]
        return plan

    # -- running ----------------------------------------------------------------------------------
    def run(self, stop_time: float | None = None, start_time: float | None = None,
            record: Sequence[str] | None = None, limits: Mapping[str, float] | None = None,
            check_every: int = 50, progress: Callable[[float], None] | None = None) -> SimulationResult:
        """Run from ``start_time`` (default: the file's) to ``stop_time`` (default: the file's), s;
        the other parameters are :meth:`cosim.core.master.Master.run`'s."""
        start = self.start_time if start_time is None else float(start_time)
        stop = self.stop_time if stop_time is None else float(stop_time)
        if stop is None:
            where = self.description.path if self.description is not None else "the system"
            raise CosimError(f"{where}: no stop time (the file gives none); pass --stop or stop_time=")
        try:
            return super().run(stop, start_time=start, record=record, limits=limits, check_every=check_every,
                               progress=progress)
        except FMUError as e:
            # a component that refused a step: say which one (its FMU file may serve several)
            if e.slave is not None and e.slave in self.slaves and not str(e).startswith("component "):
                e.args = (f"component {e.slave}: {e}",)
            raise

    def terminate(self) -> None:
        try:
            super().terminate()
        finally:
            if self.description is not None:
                self.description.close()


# -- building -------------------------------------------------------------------------------------
#: file suffixes of system files (an OSP configuration is any ``.xml``, usually OspSystemStructure.xml)
SYSTEM_SUFFIXES = (".ssp", ".ssd", ".xml")


def is_system_path(path: object) -> bool:
    """Whether ``path`` names a system (an ``.ssp``, ``.ssd`` or OSP ``.xml`` file, or a folder
    holding SystemStructure.ssd or OspSystemStructure.xml); the file is not read."""
    from cosim.system.osp import DEFAULT_FILE
    from cosim.system.ssp import DEFAULT_SSD
    if not isinstance(path, (str, Path)):
        return False
    p = Path(path).expanduser()
    if p.suffix.lower() in SYSTEM_SUFFIXES:
        return True
    return p.is_dir() and ((p / DEFAULT_SSD).is_file() or (p / DEFAULT_FILE).is_file())


def system_files(path: str | Path) -> list[Path]:
    """The files whose bytes make the system what it is (to key caches by content): an ``.ssp``
    archive; else the system file, its FMUs, and the parameter files and OSP model descriptions
    in its folder."""
    from cosim.system.osp import DEFAULT_FILE
    from cosim.system.ssp import DEFAULT_SSD
    p = Path(path)
    if p.suffix.lower() == ".ssp":
        return [p.resolve()]
    desc = read_system(p)
    try:
        file = p if p.is_file() else (p / DEFAULT_SSD if (p / DEFAULT_SSD).is_file() else p / DEFAULT_FILE)
        root = file.parent
        files = [file, *(c.source for c in desc.components.values()), *sorted(root.rglob("*.ssv")),
                 *sorted(root.rglob("*_OspModelDescription.xml"))]
        return list(dict.fromkeys(f.resolve() for f in files))
    finally:
        desc.close()


def read_system(path: str | Path) -> SystemDescription:
    """Read a system file: ``.ssp``, ``.ssd``, ``OspSystemStructure.xml`` or a folder with one."""
    from cosim.system.osp import DEFAULT_FILE, read_osp
    from cosim.system.ssp import DEFAULT_SSD, read_ssp
    p = Path(path)
    if not p.exists():
        raise ConfigError(f"{p}: no such system file or folder")
    if p.is_dir():
        ssd, osp = (p / DEFAULT_SSD).is_file(), (p / DEFAULT_FILE).is_file()
        if ssd and osp:
            raise ConfigError(f"{p}: holds both {DEFAULT_SSD} and {DEFAULT_FILE}; give the file to run")
        if not (ssd or osp):
            raise ConfigError(f"{p}: a system folder needs {DEFAULT_SSD} (SSP) or {DEFAULT_FILE} (OSP)")
        return read_ssp(p) if ssd else read_osp(p)
    suffix = p.suffix.lower()
    if suffix in (".ssp", ".ssd"):
        return read_ssp(p)
    if suffix == ".xml":
        return read_osp(p)
    raise ConfigError(f"{p}: not a system file (give an .ssp, an .ssd, an OspSystemStructure.xml or a folder)")


def _multiple(comp: Component, h: float) -> int:
    if comp.step_size is None:
        return 1
    r = comp.step_size / h
    if not r <= MAX_STEP_COUNT:         # inf (a huge step over a tiny one) has no multiple
        raise SystemFileError(comp.step_where or comp.where, f"component {comp.name!r}: its step {comp.step_size:g} s "
                                                             f"is {r:.3g} base steps of {h:g} s, more than can be counted")
    m = round(r)
    if m < 1 or abs(r - m) > 1e-9 * max(1.0, r):
        raise SystemFileError(comp.step_where or comp.where, f"component {comp.name!r}: its step {comp.step_size:g} s "
                                                             f"is not a whole multiple of the base step {h:g} s")
    return int(m)


def build_master(desc: SystemDescription, *, step: float | None = None, algorithm: str = "gauss-seidel",
                 overrides: Mapping[str, str] | None = None, out_of_process: str | bool = "auto") -> SystemMaster:
    """A :class:`SystemMaster` for ``desc`` with every component loaded and connected.

    Parameters
    ----------
    step : float, optional
        Base step (s); overrides the file's. Required when the file gives none.
    algorithm : {"gauss-seidel", "jacobi"}
        Jacobi is libcosim's fixed-step algorithm (every connection from the previous
        communication point).
    overrides : mapping "Component.variable" -> text, optional
        Start values that win over the file's (``--set``).
    out_of_process : {"auto", True, False}
        Worker processes for FMUs: ``auto`` only for FMUs that may be instantiated once per process.
    """
    from cosim.core.errors import FMUError
    from cosim.fmi.importer import open_fmu_slave
    h = step if step is not None else desc.step_size
    if h is None:
        raise ConfigError(f"{desc.path}: the file gives no base step size; pass --step (s)")
    if not (isinstance(h, (int, float)) and math.isfinite(h) and h > 0):
        raise ConfigError(f"--step: the base step must be a positive number of seconds, got {h!r}")
    resolved = resolve(desc, overrides)
    m = SystemMaster(float(h), algorithm, description=desc, start_time=desc.start_time, stop_time=desc.stop_time)
    m.notes = [f"ignored {x} (no effect on the simulation)" for x in desc.ignored] + resolved.notes
    try:
        for comp in desc.components.values():
            multiple = _multiple(comp, float(h))
            try:
                slave = open_fmu_slave(comp.source, name=comp.name, parameters=resolved.parameters[comp.name],
                                       kind=comp.implementation, out_of_process=out_of_process)
            except (FMUError, ConfigError) as e:
                raise SystemFileError(comp.where, str(e)) from None
            m.add(slave, multiple)
        for link in resolved.links:
            src, dst = f"{link.src[0]}.{link.src[1]}", f"{link.dst[0]}.{link.dst[1]}"
            try:
                m.slave(link.src[0]).output_index(link.src[1])
                m.slave(link.dst[0]).input_index(link.dst[1])
            except ConnectionError_ as e:
                raise SystemFileError(link.where, str(e)) from None
            if any(c.dst == dst for c in m.connections):
                raise SystemFileError(link.where, f"input {dst} is connected twice")
            m.connect(src, dst, factor=link.a, offset=link.b)
        _check_order(m, resolved)
    except BaseException:
        m.terminate()
        raise
    return m


def load_system(path: str | Path, **kwargs) -> SystemMaster:
    """Read a system file and build its master (keywords: those of :func:`build_master`)."""
    desc = read_system(path)
    try:
        return build_master(desc, **kwargs)
    except BaseException:
        desc.close()
        raise


def _start_order(steps: list, connections, split, ft) -> list:
    """The master's ``steps`` reordered so that a slave starts after the sources of the inputs
    its outputs depend on directly (feedthrough ``ft``, the master's; stable; a cycle keeps the
    rest in their given order)."""
    names = [st.name for st, *_ in steps]
    needs: dict[str, set[str]] = {n: set() for n in names}
    for c in connections:
        s, _ = split(c.src)
        d, dp = split(c.dst)
        if s.name != d.name and any(dp in ins for ins in ft[d.name].values()):
            needs[d.name].add(s.name)
    done: list[str] = []
    todo = list(names)
    while todo:
        ready = next((n for n in todo if needs[n] <= set(done)), None)
        if ready is None:          # a cycle of direct dependencies: libcosim would iterate
            done.extend(todo)
            break
        done.append(ready)
        todo.remove(ready)
    by_name = {st.name: entry for entry in steps for st in entry[:1]}
    return [by_name[n] for n in done]


def _check_order(m: SystemMaster, resolved: Resolved) -> None:
    """Let the master order the slaves; if it cannot, name the file's connections that form the cycle."""
    from cosim.core.schedule import effective_feedthrough
    try:
        m.order()
    except AlgebraicLoopError as err:
        links = resolved.links
        ft = effective_feedthrough(m.slaves, m._connections())[0]
        loop = _port_cycle(m, links, ft)
        kind = "an algebraic loop (outputs that depend directly on their own inputs, as the FMUs declare)"
        if loop is None:
            loop = _slave_cycle(m, links, ft)
            kind = "a cycle of direct feedthrough that Gauss-Seidel cannot order (use --algorithm jacobi)"
        if loop is None:
            raise
        chain = ", ".join(f"{a}.{b} -> {c}.{d} (line {lk.where.line})"
                          for lk in loop for (a, b), (c, d) in [(lk.src, lk.dst)])
        raise SystemFileError(loop[0].where, f"these connections form {kind}: {chain}"
                              + ("; --algorithm jacobi runs it (every connection one step late)"
                                 if "algebraic" in kind else "")) from err
    if m.decoupled:
        m.notes.append(decoupled_note(m.decoupled))


def decoupled_note(decoupled: Mapping[str, Sequence[str]]) -> str:
    """The line that says which components' outputs were taken as delayed, and why."""
    parts = "; ".join(f"{name} ({', '.join(outs)})" for name, outs in decoupled.items())
    return (f"outputs that declare no dependencies and lie on a cycle of connections are taken as not "
            f"depending on their inputs within a step (as libcosim takes every output): {parts}")


def _find_cycle(succ: dict) -> list | None:
    """A cycle in a graph ``{node: [(next node, edge label)]}`` as its edge labels, or None."""
    colour: dict = {}
    path: list = []            # (node, label of the edge that led there)

    def visit(node):
        colour[node] = 1
        for nxt, label in succ.get(node, ()):
            if colour.get(nxt, 0) == 1:
                nodes = [n for n, _ in path] + [node]
                start = nodes.index(nxt)
                return [lb for _, lb in path[start:]] + [label]
            if colour.get(nxt, 0) == 0:
                path.append((node, label))
                found = visit(nxt)
                if found is not None:
                    return found
                path.pop()
        colour[node] = 2
        return None

    for n in list(succ):
        if colour.get(n, 0) == 0:
            found = visit(n)
            if found is not None:
                return [lb for lb in found if lb is not None]
    return None


def _port_cycle(m: SystemMaster, links: list[Link], ft) -> list[Link] | None:
    succ: dict = {}
    for lk in links:
        succ.setdefault(("o",) + lk.src, []).append((("i",) + lk.dst, lk))
    for name in m.slaves:
        for out, ins in ft[name].items():
            for i in ins:
                succ.setdefault(("i", name, i), []).append((("o", name, out), None))
    return _find_cycle(succ)


def _slave_cycle(m: SystemMaster, links: list[Link], ft) -> list[Link] | None:
    succ: dict = {}
    for lk in links:
        if lk.src[0] in ft and ft[lk.src[0]].get(lk.src[1]) and lk.src[0] != lk.dst[0]:
            succ.setdefault(lk.src[0], []).append((lk.dst[0], lk))
    return _find_cycle(succ)
