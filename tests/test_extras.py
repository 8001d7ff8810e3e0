"""Optional dependencies: a missing extra is one line that names the extra to install."""
from __future__ import annotations

import sys

import pytest

from cosim.core.errors import CosimError
from cosim.core.extras import EXTRAS, MissingExtraError, require


def test_present_module_is_returned():
    import pygad  # installed by the test extra
    assert require("pygad", "tuning") is pygad


@pytest.mark.parametrize("module,extra", sorted((m, e) for m, (_, e) in EXTRAS.items()))
def test_missing_module_names_its_extra(monkeypatch, module, extra):
    monkeypatch.setitem(sys.modules, module, None)     # `import module` now fails as if not installed
    with pytest.raises(MissingExtraError) as e:
        require(module, "this job")
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith("this job needs ")
    assert msg.endswith(f"is not installed: pip install 'vessel-cosim[{extra}]'")
    assert isinstance(e.value, CosimError) and isinstance(e.value, ImportError)


def test_extras_match_pyproject():
    """Every extra named in a message exists in pyproject.toml, with the distribution named."""
    from pathlib import Path

    import tomllib
    project = tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml").read_text())["project"]
    extras = project["optional-dependencies"]
    for module, (dist, extra) in EXTRAS.items():
        assert any(req.startswith(dist) for req in extras[extra]), (module, dist, extra)
    # the test extra pulls every other one (the README's test command installs what it runs)
    assert "vessel-cosim[all]" in extras["test"]
    named = {e for e in extras if e not in ("all", "test")}
    assert extras["all"] == [f"vessel-cosim[{','.join(sorted(named, key=list(extras).index))}]"]


def test_unknown_module_and_broken_install():
    with pytest.raises(KeyError):
        require("numpy", "x")                          # not an optional dependency
    with pytest.raises(ModuleNotFoundError):           # a missing submodule is not a missing extra
        require("pygad.no_such_submodule", "x")


def test_callers_name_their_extra(monkeypatch):
    from cosim.studies.analysis.lmi import require_cvxpy
    from cosim.studies.tuning.run import require_optimizer
    for module in ("pygad", "cma", "cvxpy", "pythonfmu", "distributed"):
        monkeypatch.setitem(sys.modules, module, None)
    with pytest.raises(MissingExtraError, match=r"\[tune\]"):
        require_optimizer("ga")
    with pytest.raises(MissingExtraError, match=r"\[tune\]"):
        require_optimizer("cma")
    require_optimizer("de")                            # scipy's: in the core
    with pytest.raises(MissingExtraError, match=r"\[lmi\]"):
        require_cvxpy()
    from cosim.export import export_controller
    with pytest.raises(MissingExtraError, match=r"exporting an FMU needs pythonfmu.*\[export\]"):
        export_controller("dsta", "ctrl.fmu")
    from cosim.parallel.dask_cluster import DaskExecutor
    with pytest.raises(MissingExtraError, match=r"--dask needs dask\[distributed\].*\[dask\]"):
        DaskExecutor("local")
