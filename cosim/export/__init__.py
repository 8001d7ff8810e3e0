"""Export slaves as FMI 2.0 co-simulation FMUs with PythonFMU.

>>> from cosim.export import export_controller
>>> export_controller("dsta", "dsta.fmu", nominal="full", reference="causal")

* :func:`export_controller`: a configured controller (gains, nominal model, TDE order, reference
  option, sampling time) as an FMU whose ``doStep`` runs the ``controllers`` package's own code
  (FMU-side script :mod:`cosim.export.controller_fmu`).
* :func:`export_table_source`: a :class:`cosim.core.sources.TableSource` (references, disturbances)
  as an FMU (script :mod:`cosim.export.table_source_fmu`), to feed an independent master.
* :func:`export_scenario_sources`: both sources of a scenario, as the closed loop builds them.

What goes into the FMU (``resources/``): the script, the configuration files, and the Python
modules the script imports from ``cosim`` and ``controllers`` -- found by following their
module-level imports (:func:`bundled_modules`), so a controller that starts importing another
``cosim`` module is bundled with it. PythonFMU adds itself and its ``binaries/`` loader, which
runs the script in the Python interpreter of the process that loads the FMU (the host's own
interpreter when one is running, e.g. fmpy or libcosimpy in Python). That interpreter needs
``numpy`` and ``tomli_w`` (imported by the bundled modules). See ``docs/independent_master.md``
for the step semantics and the in-process caveats.

This module imports only the standard library at import time (it is bundled into the FMUs too,
as the parent package of :mod:`cosim.export.slave_fmu`).
"""
from __future__ import annotations

import ast
import json
import math
import shutil
import sys
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cosim.core.errors import ConfigError, FMUError

if TYPE_CHECKING:
    from cosim.core.sources import TableSource
    from cosim.vessel.scenario import Scenario

__all__ = ["bundled_modules", "export_controller", "export_scenario_sources", "export_table_source"]

_HERE = Path(__file__).resolve().parent
_ROOT = _HERE.parent.parent           # the directory that holds the packages cosim/ and controllers/
_PACKAGES = ("cosim", "controllers")
CONTROLLER_SCRIPT = _HERE / "controller_fmu.py"
TABLE_SCRIPT = _HERE / "table_source_fmu.py"

#: units of the disturbance sources' outputs, by the plant inputs they feed (docs/scenarios.md)
_DISTURBANCE_UNITS = {"a_ext_u": "m/s2", "a_ext_v": "m/s2", "a_ext_r": "rad/s2",
                      "tau_ext_X": "N", "tau_ext_Y": "N", "tau_ext_N": "N.m"}


# -- what to bundle ----------------------------------------------------------------------------
def _module_path(name: str) -> Path | None:
    base = _ROOT.joinpath(*name.split("."))
    for p in (base.with_suffix(".py"), base / "__init__.py"):
        if p.is_file():
            return p
    return None


def _module_file(name: str) -> Path:
    """:func:`_module_path` of a module that has one: every name :func:`_module_level_imports`
    returns, and their packages."""
    path = _module_path(name)
    if path is None:
        raise FileNotFoundError(f"module {name} has no file below {_ROOT}")
    return path


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or \
        (isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _module_level_imports(tree: ast.Module, module: str, is_package: bool) -> set[str]:
    """Names of the project modules imported when ``module`` is imported.

    Follows import statements at module level, including inside ``if``/``try``/``with`` blocks
    (but not ``if TYPE_CHECKING:``), and not inside functions or classes: those run later, if at
    all, and following them would pull in most of ``cosim``.
    """
    package = module if is_package else module.rpartition(".")[0]
    found: set[str] = set()

    def visit(stmts):
        for node in stmts:
            if isinstance(node, ast.Import):
                found.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    parts = package.split(".")
                    base = ".".join(parts[: len(parts) - node.level + 1])
                    base = f"{base}.{node.module}" if node.module else base
                else:
                    base = node.module or ""
                found.add(base)
                # `from pkg import name` may import the submodule pkg.name
                found.update(f"{base}.{a.name}" for a in node.names)
            elif isinstance(node, ast.If) and _is_type_checking(node.test):
                visit(node.orelse)          # typing-only imports are never executed
            elif isinstance(node, (ast.If, ast.Try, ast.With)):
                for field in ("body", "orelse", "finalbody", "handlers"):
                    for child in getattr(node, field, ()) or ():
                        visit(child.body if isinstance(child, ast.ExceptHandler) else [child])
    visit(tree.body)
    return {n for n in found if n.split(".")[0] in _PACKAGES and _module_path(n) is not None}


def bundled_modules(script: str | Path) -> list[Path]:
    """The project modules an FMU script needs: the closure of its module-level imports.

    Parent packages' ``__init__.py`` are included (importing ``cosim.core.errors`` runs
    ``cosim/__init__.py``). Returns paths below the repository root, sorted.
    """
    script = Path(script)
    todo = list(_module_level_imports(ast.parse(script.read_text(encoding="utf-8")), "__main__", False))
    seen: set[str] = set()
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        parts = name.split(".")
        todo.extend(".".join(parts[:i]) for i in range(1, len(parts)))     # parent packages
        todo.extend(_imports_of(name, _module_file(name)))
    return sorted({_module_file(n) for n in seen})


_IMPORTS: dict[tuple[str, Path, int, int], frozenset[str]] = {}


def _imports_of(name: str, path: Path) -> frozenset[str]:
    """:func:`_module_level_imports` of the project module ``name`` (file ``path``), parsed once
    per process while the file stays the same (size, modification time): every export walks the
    same few dozen modules, and parsing them was most of an export's time before PythonFMU."""
    st = path.stat()
    key = (name, path, st.st_size, st.st_mtime_ns)
    found = _IMPORTS.get(key)
    if found is None:
        tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
        found = _IMPORTS[key] = frozenset(_module_level_imports(tree, name, path.name == "__init__.py"))
    return found


# -- building -----------------------------------------------------------------------------------
def _check_out(out: str | Path) -> Path:
    out = Path(out)
    if out.suffix.lower() != ".fmu":
        raise ConfigError(f"--out {out}: the FMU file name must end in .fmu")
    if out.is_dir():
        raise ConfigError(f"--out {out}: is a directory; give a file name ending in .fmu")
    return out


def _require_pythonfmu() -> None:
    """A one-line error naming the ``export`` extra when PythonFMU is not installed."""
    from cosim.core.extras import require  # not at module level: this module is bundled into FMUs
    require("pythonfmu", "exporting an FMU")


def _fmu_builder():
    """PythonFMU's ``FmuBuilder`` from the installed package (with its FMU binaries).

    Why the detour: an exported FMU loaded in this process (fmpy, libcosimpy) puts its
    ``resources/`` first on ``sys.path`` and imports its bundled copy of PythonFMU, which has no
    binaries; if that copy is the ``pythonfmu`` in ``sys.modules``, the builder would find no
    binary. Then the copy (and our FMU-side modules built on it) is dropped from
    ``sys.modules`` (running FMUs keep their references) and PythonFMU is imported again
    without the FMUs' resource directories on the path.
    """
    def load():
        from pythonfmu.builder import FmuBuilder
        return FmuBuilder

    try:
        builder = load()
        if not builder.has_binary():
            saved = list(sys.path)
            # ... and the FMU-side modules whose classes derive from the copy's Fmi2Slave
            stale = {f"{__name__}.{m}" for m in ("slave_fmu", CONTROLLER_SCRIPT.stem, TABLE_SCRIPT.stem)}
            for name in [n for n in sys.modules
                         if n == "pythonfmu" or n.startswith("pythonfmu.") or n in stale]:
                del sys.modules[name]
            sys.path[:] = [p for p in sys.path if not (Path(p or ".") / "slavemodule.txt").is_file()]
            try:
                builder = load()
            finally:
                sys.path[:] = saved
    except ImportError as e:
        raise FMUError(f"exporting an FMU needs a working PythonFMU (pip install 'vessel-cosim[export]'): {e}") from None
    if not builder.has_binary():
        raise FMUError("PythonFMU has no FMU binary for this platform; cannot export")
    return builder


def _build(script: Path, out: Path, resources: Mapping[str, bytes]) -> Path:
    """Stage ``script``, its modules and ``resources`` (file name -> content), build ``out``."""
    FmuBuilder = _fmu_builder()
    out.parent.mkdir(parents=True, exist_ok=True)
    saved_path = list(sys.path)
    module = script.stem
    with tempfile.TemporaryDirectory(prefix="vessel_cosim_export_") as tmp:
        stage = Path(tmp) / "stage"
        stage.mkdir()
        shutil.copy2(script, stage / script.name)
        tops: set[Path] = set()
        for src in bundled_modules(script):
            rel = src.relative_to(_ROOT)
            dst = stage / rel
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dst)
            tops.add(stage / rel.parts[0])
        for name, data in resources.items():
            (stage / name).write_bytes(data)
            tops.add(stage / name)
        # An FMU loaded in this process may have imported its own copy of the script under
        # the same top-level name: build_FMU must import the staged one
        sys.modules.pop(module, None)
        try:
            # PythonFMU writes the FMU's resources/ from these (directories are copied whole)
            path = FmuBuilder.build_FMU(stage / script.name, dest=out, project_files=sorted(tops),
                                        needsExecutionTool="true")
        except Exception as e:
            first = (str(e).strip().splitlines() or [type(e).__name__])[-1]
            raise FMUError(f"{out}: PythonFMU could not build the FMU ({type(e).__name__}: {first})") from None
        finally:
            # build_FMU puts the staging directory on sys.path and imports the script as a
            # top-level module: undo both, so that loading the FMU later in this process
            # imports the FMU's own copy of the script
            sys.path[:] = saved_path
            sys.modules.pop(module, None)
    return Path(path)


def export_controller(spec: Any, out: str | Path, *, nominal: str | None = None,
                      tde_order: int | None = None, reference: str | None = None,
                      step: float = 0.01, label: str | None = None, design: Any = None,
                      tde_input: str | None = None) -> Path:
    """Export a configured controller as an FMI 2.0 co-simulation FMU (PythonFMU).

    Parameters
    ----------
    spec : str | Path | DSTAGains | DSMRGains
        ``"ga-dsta"``, ``"dsta"``, ``"dsmr"`` (Table 3), a gains TOML file (its ``[options]``
        apply), or a gains object, as for :func:`controllers.make_controller`.
    out : path-like
        The ``.fmu`` file to write (parent directories are created).
    nominal, tde_order, reference : optional
        Controller options (``paper|diagonal|full``, ``0|1|2``, ``preview|causal``); None keeps
        the gains file's value or the default (docs/controllers.md).
    tde_input : optional
        ``commanded`` (default: an FMU knows no plant) or ``delivered`` (three more inputs, the
        plant's delivered force).
    design : NominalModel or path, optional
        The design model (M_hat, D_hat) instead of ``nominal`` (docs/design_models.md); it travels
        inside the FMU with the gains.
    step : float
        Sampling time T, s: the controller's design step and the only communication step the
        FMU accepts.
    label : str, optional
        Provenance text for the FMU's description (default: the spec).

    Returns
    -------
    Path
        The FMU. Its variables: inputs ``u_d v_d r_d u_d_next v_d_next r_d_next u v r``,
        outputs ``tau_X tau_Y tau_N`` (direct feedthrough from all inputs), fixed parameters for
        the gains (15 reals for DSTA, 9 for DSMR), ``T``, ``nominal``, ``tde_order``,
        ``reference`` (see :mod:`cosim.export.controller_fmu`).

    Raises
    ------
    ConfigError
        Unknown preset, bad gains file or option, a non-positive step, an out name without
        ``.fmu``.
    MissingExtraError
        PythonFMU is not installed (the ``export`` extra).
    FMUError
        PythonFMU failing to build.
    """
    from controllers import make_controller, save_gains
    _require_pythonfmu()
    out = _check_out(out)
    if isinstance(step, bool) or not isinstance(step, (int, float)) or not (math.isfinite(step) and step > 0):
        raise ConfigError(f"--step: the sampling time must be a positive number of seconds, got {step!r}")
    # make_controller validates spec and options exactly as a run would
    ctrl = make_controller(spec, T=float(step), nominal=nominal, tde_order=tde_order, reference=reference,
                           design=design, tde_input=tde_input)
    label = label or (Path(spec).stem if isinstance(spec, (str, Path)) else ctrl.law)
    options = dict(ctrl.options)
    if ctrl.design is not None:
        options["design"] = ctrl.design
    with tempfile.TemporaryDirectory(prefix="vessel_cosim_gains_") as tmp:
        gains_file = save_gains(Path(tmp) / "gains.toml", ctrl.law, ctrl.gains, options,
                                comment=f"exported by vessel-cosim export-controller: {label}")
        gains_text = gains_file.read_bytes()
    from cosim.export.controller_fmu import EXPORT_FILE, GAINS_FILE
    config = {"step": float(step), "label": str(label)}
    return _build(CONTROLLER_SCRIPT, out, {GAINS_FILE: gains_text,
                                           EXPORT_FILE: json.dumps(config, indent=1).encode()})


def export_table_source(source: TableSource, out: str | Path, *, description: str = "") -> Path:
    """Export a :class:`cosim.core.sources.TableSource` (its samples, names, units) as an FMU.

    The FMU's outputs are the source's outputs; after ``doStep(t, h)`` they hold the sample at
    t + h, as the source does in our master (see :mod:`cosim.export.table_source_fmu`).
    """
    import io

    import numpy as np

    _require_pythonfmu()
    from cosim.export.table_source_fmu import DATA_FILE, META_FILE
    out = _check_out(out)
    meta = {"names": [p.name for p in source.outputs], "units": {p.name: p.unit for p in source.outputs},
            "sample_time": source.sample_time, "description": description}
    buf = io.BytesIO()
    # TableSource keeps its samples as one contiguous (n_samples, n_outputs) array
    np.save(buf, np.ascontiguousarray(source._table, dtype=np.float64))
    return _build(TABLE_SCRIPT, out, {DATA_FILE: buf.getvalue(),
                                      META_FILE: json.dumps(meta, indent=1).encode()})


def export_scenario_sources(scenario: Scenario | str | Path, out_dir: str | Path) -> dict[str, Path]:
    """The closed loop's sources of a scenario as FMUs: ``{"ref": ..., "dist": ...}``.

    ``ref`` has the outputs ``u_d v_d r_d u_d_next v_d_next r_d_next`` built exactly as
    :class:`cosim.loop.closed_loop.ClosedLoop` builds its reference source; ``dist`` (only when the
    scenario has disturbances) the plant inputs of its channel.
    """
    from cosim.core.sources import TableSource
    from cosim.loop.closed_loop import ClosedLoop
    from cosim.vessel.scenario import Scenario, load_scenario
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    out_dir = Path(out_dir)
    paths = {"ref": export_table_source(ClosedLoop._reference_source(sc), out_dir / f"{sc.name}_ref.fmu",
                                        description=f"references of scenario {sc.name}")}
    if sc.has_disturbance:
        samples = sc.disturbance_samples()
        dist = TableSource("dist", samples, sc.step, {n: _DISTURBANCE_UNITS.get(n, "") for n in samples})
        paths["dist"] = export_table_source(dist, out_dir / f"{sc.name}_dist.fmu",
                                            description=f"disturbances of scenario {sc.name}")
    return paths
