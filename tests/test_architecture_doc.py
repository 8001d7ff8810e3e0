"""docs/architecture.md gives the job of every module: a new module without its line fails here."""
from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOC = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")


def _only_imports(path: Path) -> bool:
    """A package ``__init__`` that holds nothing but its docstring, imports and ``__all__``."""
    body = ast.parse(path.read_text(encoding="utf-8")).body
    for node in body:
        if isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant):
            continue
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            continue
        if isinstance(node, ast.Assign) and [getattr(t, "id", None) for t in node.targets] == ["__all__"]:
            continue
        return False
    return True


def _documented_name(path: Path) -> str:
    rel = path.relative_to(ROOT).as_posix()
    if rel.startswith("cosim/") and rel.count("/") > 1:
        return rel.removeprefix("cosim/")      # listed under its layer: core/master.py
    return rel


MODULES = sorted(p for pkg in ("cosim", "controllers") for p in (ROOT / pkg).rglob("*.py")
                 if not (p.name == "__init__.py" and _only_imports(p)))


@pytest.mark.parametrize("path", MODULES, ids=[_documented_name(p) for p in MODULES])
def test_every_module_has_its_line(path):
    name = _documented_name(path)
    assert re.search(rf"^\s*{re.escape(name)}\s+\S", DOC, re.MULTILINE), \
        f"docs/architecture.md: add a line '{name}  <its job>' under its layer"
