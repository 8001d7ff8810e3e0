"""The Python API as a user meets it: a plain script without a ``__main__`` guard, standard input,
code without a file (what a notebook kernel runs), and the README's Python blocks, executed."""
from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parents[1]

# compare() with two worker processes, no `if __name__ == "__main__":` guard
COMPARE_SCRIPT = """\
from cosim.studies.compare.study import CompareSettings, compare
settings = CompareSettings(plants=["nominal"], controllers=["dsta", "dsmr"], scenarios=[{scenario!r}],
                           reference="causal")
df, summary = compare("out", settings, progress=False, figures=False)
print("RMSE", ",".join(f"{{x:.6g}}" for x in df.u_rmse))
"""


def _python(args, cwd, stdin=None, timeout=240):
    return subprocess.run([sys.executable, *args], cwd=cwd, input=stdin, capture_output=True, text=True,
                          timeout=timeout)


@pytest.fixture(scope="module")
def in_process_rmse(short_scenario) -> list[float]:
    """u RMSE of the script's matrix run in this process (workers=1), once for the three ways."""
    from cosim.parallel import LocalExecutor
    from cosim.studies.compare.study import CompareSettings, run_matrix
    with LocalExecutor(1) as one:
        ref = run_matrix(CompareSettings(plants=["nominal"], controllers=["dsta", "dsmr"],
                                         scenarios=[str(short_scenario)], reference="causal"), one, progress=False)
    return ref.u_rmse.tolist()


@pytest.mark.slow
@pytest.mark.parametrize("how", ["script file", "standard input", "-c (no file, as a notebook kernel)"])
def test_compare_from_a_script_without_main_guard(tmp_path, short_scenario, in_process_rmse, how):
    code = COMPARE_SCRIPT.format(scenario=str(short_scenario))
    if how == "script file":
        (tmp_path / "study.py").write_text(code)
        p = _python(["study.py"], tmp_path)
    elif how == "standard input":
        p = _python(["-"], tmp_path, stdin=code)
    else:
        p = _python(["-c", code], tmp_path)
    assert p.returncode == 0, p.stderr
    # the multiprocessing failure modes: children re-running the script, or a missing '<stdin>'
    assert "Traceback" not in p.stderr and "bootstrapping phase" not in p.stderr, p.stderr
    df = pd.read_csv(tmp_path / "out" / "compare.csv")
    assert list(df.controller) == ["dsta", "dsmr"]
    assert df.u_rmse.notna().all() and not df.failed.any() and not df.diverged.any()
    # the same numbers as an in-process run (workers=1): the workers really ran the loops
    assert df.u_rmse.tolist() == pytest.approx(in_process_rmse, rel=1e-12)


def readme_python_blocks() -> list[str]:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


def test_readme_has_python_blocks():
    assert len(readme_python_blocks()) >= 3


@pytest.mark.slow
def test_readme_python_blocks_run_as_written(tmp_path):
    """Every ```python block of the README, in order, as one plain script (no guard) in an empty
    folder: a reader who pastes them gets no error."""
    blocks = readme_python_blocks()
    (tmp_path / "readme.py").write_text("\n\n".join(blocks))
    p = _python(["readme.py"], tmp_path, timeout=400)
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    assert "Traceback" not in p.stderr, p.stderr
