"""Figures rendered in a pool of forked processes are the files rendered here, byte for byte, and the
pool is used only on idle cores (a busy core is counted by Linux's runnable tasks)."""
from __future__ import annotations

import os
import subprocess
import sys
import time

import numpy as np
import pytest

from cosim.studies.figures import plots


def _figure(k: int):
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(4, 3))
    t = np.linspace(0.0, 10.0, 1000)
    ax.plot(t, np.sin(k * t), **plots.style("dsta"))
    ax.set_xlabel(plots.label("time", "s"))
    ax.set_title(f"figure {k}")
    return fig


def test_the_pool_writes_the_same_files_as_one_process(tmp_path):
    here = plots.render_all([(_figure, (k,), tmp_path / "here" / f"f{k}.png") for k in range(4)], workers=1)
    pool = plots.render_all([(_figure, (k,), tmp_path / "pool" / f"f{k}.png") for k in range(4)], workers=2)
    assert [p.name for p in here] == [p.name for p in pool] == [f"f{k}.png" for k in range(4)]
    for a, b in zip(here, pool):
        assert a.read_bytes() == b.read_bytes()


@pytest.mark.skipif(not os.path.exists("/proc/loadavg"), reason="counts runnable tasks from /proc/loadavg")
def test_a_busy_core_is_not_counted_idle():
    n = len(os.sched_getaffinity(0))
    spin = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        time.sleep(0.2)                      # the spinner is running, not starting
        assert plots.idle_cores() <= max(1, n - 1)
    finally:
        spin.kill()
        spin.wait()
