"""No import cycle between files of ``cosim`` and ``controllers`` (docs/architecture.md, Layers).

The graph is grimp's (the one import-linter checks the layers on): every import statement of
every module, those inside functions and under ``if TYPE_CHECKING:`` too, and a package's
``__init__`` as a module of its own. A module lies on a cycle when a module it imports directly
imports it back through some chain; the failure names each cycle, import by import, with the
line that makes it.
"""
from __future__ import annotations

import copy

import grimp
import pytest

PACKAGES = ("cosim", "controllers")


@pytest.fixture(scope="module")
def graph() -> grimp.ImportGraph:
    # no cache folder: the test reads the files as they are now
    return grimp.build_graph(*PACKAGES, exclude_type_checking_imports=False, cache_dir=None)


def components(graph: grimp.ImportGraph) -> list[tuple[list[str], set[str]]]:
    """The strongly connected components of more than one module, each as (one shortest cycle
    through its first module (sorted), ``[a, b, ..., a]``; all its modules); [] when acyclic."""
    on_cycle = {m for m in graph.modules for n in graph.find_modules_directly_imported_by(m)
                if graph.chain_exists(importer=n, imported=m)}
    found, seen = [], set()
    for m in sorted(on_cycle):
        if m in seen:
            continue
        component = {m} | {n for n in on_cycle if n != m and graph.chain_exists(importer=m, imported=n)
                           and graph.chain_exists(importer=n, imported=m)}
        seen |= component
        first = min(sorted(graph.find_modules_directly_imported_by(m) & component),
                    key=lambda n: len(graph.find_shortest_chain(importer=n, imported=m) or ()))
        found.append(([m, *graph.find_shortest_chain(importer=first, imported=m)], component))
    return found


def cycles(graph: grimp.ImportGraph) -> list[list[str]]:
    return [c for c, _ in components(graph)]


def describe(graph: grimp.ImportGraph, cycle: list[str], component: set[str] = frozenset()) -> str:
    lines = [" -> ".join(cycle)]
    if set(component) - set(cycle):
        lines.append(f"  (a component of {len(component)} modules, also: {', '.join(sorted(set(component) - set(cycle)))})")
    for a, b in zip(cycle, cycle[1:]):
        for d in graph.get_import_details(importer=a, imported=b):
            lines.append(f"    {a} line {d['line_number']}: {d['line_contents']}")
    return "\n".join(lines)


def test_no_import_cycle_between_files(graph):
    found = components(graph)
    assert not found, "import cycles (move the shared name down to a module both sides import):\n" + \
        "\n".join(describe(graph, c, comp) for c, comp in found)


def test_the_graph_holds_imports_inside_functions(graph):
    # open_plant imports the mapping package in its body: a lazy import is an import
    assert graph.direct_import_exists(importer="cosim.vessel.plants", imported="cosim.vessel.mapping")


def test_a_cycle_is_found_and_named(graph):
    g = copy.deepcopy(graph)
    # the typing-only import the errors once had of the master's result type
    g.add_import(importer="cosim.core.errors", imported="cosim.core.master", line_number=17,
                 line_contents="from cosim.core.master import SimulationResult")
    found = cycles(g)
    assert len(found) == 1
    assert found[0][0] == found[0][-1] == "cosim.core.errors" and "cosim.core.master" in found[0]
    assert "cosim.core.errors line 17: from cosim.core.master import SimulationResult" in describe(g, found[0])


def test_a_submodule_importing_its_own_package_is_a_cycle(graph):
    g = copy.deepcopy(graph)
    # the package's __init__ re-exports MappedPlant from mapping.plant
    g.add_import(importer="cosim.vessel.mapping.plant", imported="cosim.vessel.mapping")
    assert [sorted(c[:-1]) for c in cycles(g)] == [["cosim.vessel.mapping", "cosim.vessel.mapping.plant"]]
