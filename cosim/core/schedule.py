"""The master's stepping order, from port-level feedthrough.

The port graph has an edge from an output to every input it is connected to, and from an input
to every output of the same slave that depends on it directly (the slave's declared
``feedthrough``: an FMU's ModelStructure, a Python slave's declaration). A cycle in that graph is
an algebraic loop, whatever the stepping method, and is refused naming its ports in order.

Under Gauss-Seidel a slave whose input is fed by a feedthrough output must step after the
slave that computes it. Between slaves this can form a cycle without any algebraic loop: ``a.y1
-> b.u1`` and ``b.y2 -> a.u2`` where ``a.y1`` depends on ``a.u1`` only and ``b.y2`` on ``b.u2`` only.
Such a strongly connected group of slaves is stepped as one :class:`Group`: first its feedthrough
outputs are evaluated at t in the order of the port graph (:meth:`Slave.evaluate`: inputs in,
outputs out, no time advance; an FMU does it with its set and get functions), then every member
steps. Only slaves that can evaluate may be in such a group; a group of others is refused.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from cosim.core.errors import AlgebraicLoopError
from cosim.core.slave import Slave

#: a resolved connection: (source slave, output index, destination slave, input index)
Conn = tuple[Slave, int, Slave, int]
Node = tuple[str, str, str]            # ("o" | "i", slave name, port name)


def is_ft_output(slave: Slave, port: str) -> bool:
    return bool(slave.feedthrough.get(port))


def port_graph(slaves: Mapping[str, Slave], conns: Sequence[Conn]) -> dict[Node, list[Node]]:
    """Successors of every port node (see the module doc)."""
    succ: dict[Node, list[Node]] = {}
    for s, oi, d, ii in conns:
        succ.setdefault(("o", s.name, s.outputs[oi].name), []).append(("i", d.name, d.inputs[ii].name))
    for sl in slaves.values():
        for out, ins in sl.feedthrough.items():
            for i in ins:
                succ.setdefault(("i", sl.name, i), []).append(("o", sl.name, out))
    return succ


def check_algebraic_loops(succ: Mapping[Node, list[Node]]) -> None:
    """AlgebraicLoopError naming the ports of the first cycle of the port graph."""
    colour: dict[Node, int] = {}
    stack: list[Node] = []

    def visit(node: Node) -> None:
        colour[node] = 1
        stack.append(node)
        for nxt in succ.get(node, ()):
            c = colour.get(nxt, 0)
            if c == 1:
                cyc = stack[stack.index(nxt):] + [nxt]
                raise AlgebraicLoopError("algebraic loop: " + " -> ".join(f"{n[1]}.{n[2]}" for n in cyc))
            if c == 0:
                visit(nxt)
        stack.pop()
        colour[node] = 2

    for node in list(succ):
        if colour.get(node, 0) == 0:
            visit(node)


@dataclass(frozen=True)
class Group:
    """Slaves in a feedthrough cycle without an algebraic loop, stepped together.

    ``sequence`` is the evaluation phase in port order: ``("copy", conn)`` moves a member's
    feedthrough output into another member's input, ``("eval", slave)`` evaluates a member.
    """

    members: tuple[Slave, ...]
    sequence: tuple[tuple[str, object], ...]


def _sccs(names: list[str], edges: set[tuple[str, str]]) -> list[list[str]]:
    """Strongly connected components (Tarjan), each in insertion order."""
    succ: dict[str, list[str]] = {n: [] for n in names}
    for a, b in edges:
        succ[a].append(b)
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on: set[str] = set()
    stack: list[str] = []
    out: list[list[str]] = []

    def strong(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in succ[v]:
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            out.append(sorted(comp, key=names.index))

    for n in names:
        if n not in index:
            strong(n)
    return out


def _group_sequence(members: list[Slave], conns: Sequence[Conn], succ: Mapping[Node, list[Node]]
                    ) -> tuple[tuple[str, object], ...]:
    inside = {s.name for s in members}
    by_name = {s.name: s for s in members}
    feeding: dict[Node, Conn] = {}
    for c in conns:
        s, oi, d, ii = c
        if s.name in inside and d.name in inside and is_ft_output(s, s.outputs[oi].name):
            feeding[("i", d.name, d.inputs[ii].name)] = c
    nodes = [n for n in succ if n[1] in inside] + [n for v in succ.values() for n in v if n[1] in inside]
    nodes = list(dict.fromkeys(nodes))
    indeg = {n: 0 for n in nodes}
    for n in nodes:
        for m in succ.get(n, ()):
            if m in indeg:
                indeg[m] += 1
    ready = [n for n in nodes if indeg[n] == 0]
    order: list[Node] = []
    while ready:
        n = ready.pop(0)
        order.append(n)
        for m in succ.get(n, ()):
            if m in indeg:
                indeg[m] -= 1
                if indeg[m] == 0:
                    ready.append(m)
    dirty = dict.fromkeys(inside, True)
    seq: list[tuple[str, object]] = []
    for kind, sname, port in order:
        if kind == "i" and (kind, sname, port) in feeding:
            seq.append(("copy", feeding[(kind, sname, port)]))
            dirty[sname] = True
        elif kind == "o" and is_ft_output(by_name[sname], port) and dirty[sname]:
            seq.append(("eval", by_name[sname]))
            dirty[sname] = False
    return tuple(seq)


def stepping_order(slaves: Mapping[str, Slave], conns: Sequence[Conn], gauss_seidel: bool,
                   multiples: Mapping[str, int]) -> list[Slave | Group]:
    """Slaves (and groups) in the order the master steps them (see the module doc).

    Raises AlgebraicLoopError for a port-level cycle, and for a slave-level cycle whose members
    cannot all evaluate their outputs or do not share one step multiple.
    """
    succ = port_graph(slaves, conns)
    check_algebraic_loops(succ)
    names = list(slaves)
    edges: set[tuple[str, str]] = set()
    if gauss_seidel:
        edges = {(s.name, d.name) for s, oi, d, ii in conns
                 if is_ft_output(s, s.outputs[oi].name) and s is not d}
    comps = _sccs(names, edges)
    comp_of = {n: i for i, comp in enumerate(comps) for n in comp}
    first = [names.index(comp[0]) for comp in comps]
    cedges = {(comp_of[a], comp_of[b]) for a, b in edges if comp_of[a] != comp_of[b]}
    indeg = [0] * len(comps)
    for _a, b in cedges:
        indeg[b] += 1
    ready = sorted((i for i in range(len(comps)) if indeg[i] == 0), key=first.__getitem__)
    done: list[int] = []
    while ready:
        c = ready.pop(0)
        done.append(c)
        for a, b in sorted(cedges, key=lambda e: first[e[1]]):
            if a == c:
                indeg[b] -= 1
                if indeg[b] == 0:
                    ready.append(b)
    out: list[Slave | Group] = []
    for c in done:
        comp = comps[c]
        if len(comp) == 1:
            out.append(slaves[comp[0]])
            continue
        members = [slaves[n] for n in comp]
        unable = [s.name for s in members if not s.can_evaluate]
        if unable:
            raise AlgebraicLoopError(
                "feedthrough between co-simulation slaves forms a cycle that a fixed-step master "
                f"cannot order: {', '.join(comp)} (no algebraic loop between their ports, but "
                f"{', '.join(unable)} cannot evaluate outputs without a step; split a slave or use "
                "method='jacobi')")
        if len({multiples[n] for n in comp}) > 1:
            raise AlgebraicLoopError(f"slaves {', '.join(comp)} form a feedthrough cycle and must step "
                                     "at the same multiple of the master step")
        out.append(Group(tuple(members), _group_sequence(members, conns, succ)))
    return out
