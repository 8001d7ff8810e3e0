"""Fixtures shared by the test modules."""
from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path

import pytest
from external_fmus import build_faulty, build_sea_vessel, build_speed_pilot, edit_fmu

SHORT_SCENARIO = """\
# 2 s version of scenarios/paper_s1.toml (same format) for fast tests
name = "short"
duration = 2.0
step = 0.01
[initial]
u = 0.0
v = 0.0
r = 0.0
x = 0.0
y = 0.0
psi = 0.0
[reference.u_d]
pieces = [ { from = 0, to = 1, expr = "0.1*t**2" }, { from = 1, to = 2, expr = "0.5*sin(t)" } ]
[reference.v_d]
pieces = [ { from = 0, to = 2, expr = "0.2*sin(0.5*t)" } ]
[reference.r_d]
pieces = [ { from = 0, to = 2, expr = "0.1" } ]
"""


# pytest keeps the assertion-rewritten test modules in tests/__pycache__ only where bytecode may
# be written; with PYTHONDONTWRITEBYTECODE set it rewrote all of them in every worker at every
# run, 3-4 s of each worker's start. Set here, before the test modules are imported, it lets the
# workers keep them (the variable still holds for the processes the tests start).
sys.dont_write_bytecode = False


def pytest_configure(config):
    """Byte-compile the package once, before any test worker starts.

    The suite starts a few hundred Python processes (the CLI as a process, FMU worker processes,
    executors' workers). Where ``PYTHONDONTWRITEBYTECODE`` is set, as on CI machines, none of them
    writes the ``__pycache__`` of an editable checkout, so each would compile every module it
    imports again: 0.3-0.4 s of each start (measured: a 0.5 s ``run`` of an external FMU took
    1.05-1.45 s in a fresh clone against 0.76-0.83 s with the package compiled). ``compileall``
    writes the files whatever that variable says; the pytest-xdist workers skip this (the
    controller process has done it)."""
    if hasattr(config, "workerinput"):
        return
    import compileall
    root = Path(__file__).resolve().parents[1]
    for package in ("cosim", "controllers"):
        compileall.compile_dir(root / package, quiet=1)


@pytest.fixture(scope="session")
def short_scenario(tmp_path_factory):
    """A 2 s scenario file in the format of scenarios/paper_s1.toml."""
    p = tmp_path_factory.mktemp("scenario") / "short.toml"
    p.write_text(SHORT_SCENARIO)
    return p


# -- executors shared by the modules that test through them -------------------------------------------
@pytest.fixture(scope="session")
def local2():
    """A LocalExecutor with 2 worker processes, started once per session (each test that needs a
    pool would otherwise pay its workers' start, ~1-2 s). Tests that kill its workers or set its
    ``on_event`` leave it usable: a dead worker is replaced, ``on_event`` is set back to None."""
    from cosim.parallel import LocalExecutor
    with LocalExecutor(2) as ex:
        yield ex


@pytest.fixture(scope="session")
def dask_local():
    """A DaskExecutor on a 2-worker LocalCluster, started once per session (its start is ~3-5 s).
    ``vessel-cosim compare --dask local`` (tests/test_compare.py) still starts its own, end to end."""
    pytest.importorskip("distributed")
    from cosim.parallel import DaskExecutor
    with DaskExecutor("local", n_workers=2) as ex:
        yield ex


# -- external FMUs, each built once per session (tests/external_fmus.py) ----------------------------
_CACHE: dict[str, Path] = {}


def _once(key: str, factory, build: Callable[[Path], Path]) -> Path:
    """``build(folder)``'s result, built once per test session: under pytest-xdist by the first
    worker that asks, the others waiting on a file lock and taking its result (the folder beside
    every worker's base temp, as pytest-xdist's documentation does it), so that each PythonFMU or
    C build is paid once and not once per worker. Without ``fcntl`` every worker builds its own."""
    if key in _CACHE and _CACHE[key].exists():
        return _CACHE[key]
    import os
    try:
        import fcntl
    except ImportError:
        fcntl = None
    if fcntl is None or "PYTEST_XDIST_WORKER" not in os.environ:
        _CACHE[key] = build(factory.mktemp(key))
        return _CACHE[key]
    shared = factory.getbasetemp().parent / "built-once" / key
    shared.mkdir(parents=True, exist_ok=True)
    with open(shared.with_suffix(".lock"), "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        done = shared / "built.txt"             # what build returned, relative to its folder
        if done.is_file() and (shared / done.read_text()).exists():
            path = shared / done.read_text()
        else:
            import shutil
            shutil.rmtree(shared / "out", ignore_errors=True)     # a failed build's leftovers
            (shared / "out").mkdir()
            path = build(shared / "out")
            done.write_text(str(path.relative_to(shared)))
    _CACHE[key] = path
    return path


@pytest.fixture(scope="session")
def sea_vessel_fmu(tmp_path_factory) -> Path:
    """SeaVessel.fmu (PythonFMU) with declared units."""
    return _once("sea_vessel", tmp_path_factory, build_sea_vessel)


@pytest.fixture(scope="session")
def vendor_fmus(tmp_path_factory) -> dict[str, Path]:
    """VendorVessel.fmu and its variants (tests/fmu_sources/VendorVessel.py): earth, pose, degbug."""
    from external_fmus import VENDOR_VARIANTS, build_vendor_vessel
    return {v: _once(f"vendor_{v}", tmp_path_factory, lambda d, v=v: build_vendor_vessel(d, v))
            for v in VENDOR_VARIANTS}


@pytest.fixture(scope="session")
def scaled_vessel_fmu(tmp_path_factory) -> Path:
    """ScaledVessel.fmu (tests/fmu_sources/ScaledVessel.py): the paper's hull at another displacement."""
    from external_fmus import build_scaled_vessel
    return _once("scaled_vessel", tmp_path_factory, build_scaled_vessel)


@pytest.fixture(scope="session")
def faulty_fmu(tmp_path_factory) -> Path:
    return _once("faulty", tmp_path_factory, build_faulty)


@pytest.fixture(scope="session")
def own_fmu() -> Path:
    """Our F2 FMU (FMI 2.0; the FMI 3.0 build lies beside it)."""
    from cosim.vessel.fmu_build import build_fmus
    return build_fmus(["nonlinear"], versions=(2, 3))[0]


@pytest.fixture(scope="session")
def fmi1_fmu(tmp_path_factory) -> Path:
    from cosim.vessel.fmu_build import build_fmu
    return _once("fmi1", tmp_path_factory, lambda d: build_fmu("nonlinear", 1, ("CS",), out_dir=d))


@pytest.fixture(scope="session")
def fmi3_me_fmu(tmp_path_factory) -> Path:
    from cosim.vessel.fmu_build import build_fmu
    return _once("fmi3_me", tmp_path_factory, lambda d: build_fmu("nonlinear", 3, ("ME",), out_dir=d))


@pytest.fixture(scope="session")
def conformance_fmus() -> dict:
    """The FMI conformance test FMUs (tests/conformance_fmus.py), built once and cached by content."""
    from conformance_fmus import build_all
    return build_all()


# -- system files (tests/data/systems) ---------------------------------------------------------------
SYSTEMS = Path(__file__).resolve().parent / "data" / "systems"


@pytest.fixture(scope="session")
def fleet(tmp_path_factory, own_fmu) -> Path:
    """A copy of tests/data/systems/mixed_fleet with its FMUs built into resources/."""
    import shutil

    from cosim.vessel.fmu_build import build_fmu

    def build(base: Path) -> Path:
        d = base / "mixed_fleet"
        shutil.copytree(SYSTEMS / "mixed_fleet", d)
        res = d / "resources"
        build_speed_pilot(res)
        shutil.copy2(own_fmu, res / "vessel_nonlinear.fmu")
        shutil.copy2(own_fmu.with_name("vessel_nonlinear_fmi3.fmu"), res / "vessel_nonlinear_fmi3.fmu")
        build_fmu("linear", 1, ("CS",), out_dir=res)
        me = build_fmu("nominal", 2, ("ME",), out_dir=res)
        edit_fmu(me, res / "vessel_nominal_me_once.fmu", description=lambda xml: xml.replace(
            'canBeInstantiatedOnlyOncePerProcess="false"', 'canBeInstantiatedOnlyOncePerProcess="true"'))
        return d
    return _once("fleet", tmp_path_factory, build)


def strip_direct_dependencies(xml: str) -> str:
    """An FMI 1.0 modelDescription without its DirectDependency elements, as 20-sim writes them:
    every output then depends on every input, by the standard's default."""
    import re
    return re.sub(r"\s*<DirectDependency\s*/>|\s*<DirectDependency>.*?</DirectDependency>", "", xml, flags=re.S)


@pytest.fixture(scope="session")
def dp_ring(tmp_path_factory) -> Path:
    """A copy of tests/data/systems/dp_ring with its FMUs built beside the files: the F2 vessel and
    the matrix plant as FMI 1.0 co-simulation FMUs without DirectDependency, and the matrix plant
    as FMI 2.0 (which declares its dependencies)."""
    import shutil

    from cosim.vessel.fmu_build import build_fmu

    def build(base: Path) -> Path:
        d = base / "dp_ring"
        shutil.copytree(SYSTEMS / "dp_ring", d)
        tmp = d / "build"
        ship = build_fmu("nonlinear", 1, ("CS",), out_dir=tmp)
        lag = build_fmu("matrix", 1, ("CS",), out_dir=tmp)
        edit_fmu(ship, d / "ship_fmi1.fmu", description=strip_direct_dependencies)
        edit_fmu(lag, d / "lag_fmi1.fmu", description=strip_direct_dependencies)
        shutil.copy2(build_fmu("matrix", 2, ("CS",), out_dir=tmp), d / "reference_fmi2.fmu")
        shutil.rmtree(tmp)
        return d
    return _once("dp_ring", tmp_path_factory, build)

