"""``vessel-cosim simulate``: run a system file and write its results.

:func:`simulate_system` loads the system (:func:`cosim.system.load_system`), applies ``--set``
start values and ``--replace`` swaps (:mod:`cosim.studies.systems.replace`), runs it with a
progress bar on long runs, and writes into the output folder

* ``results.csv``: a ``time`` column (s) and one column per recorded ``Component.variable``
  (every output by default), row k = values valid at t_k (feedthrough outputs computed at t_k);
* ``results.json``: the units of every column, and what was run (file, algorithm, steps, times,
  and the components whose undeclared dependencies were taken as delayed because they lie on a
  cycle, ``decoupled``: :mod:`cosim.core.schedule`).

The output folder is checked before anything runs; both files are written atomically.
"""
from __future__ import annotations

import json
import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cosim.core.errors import ConfigError
from cosim.core.io import atomic_write_text
from cosim.core.master import SimulationResult
from cosim.core.outdir import check_output_folder
from cosim.core.values import step_count

__all__ = ["SystemRun", "simulate_system"]

log = logging.getLogger(__name__)

RESULTS = "results.csv"
META = "results.json"


class _Progress:
    """A tqdm bar moved by the master's ``progress`` hook (called every few dozen steps).

    Not a slave: a Python slave in the run would keep the master off its compiled loop
    (:mod:`cosim.core.steploop`)."""

    def __init__(self, total: float, start_time: float) -> None:
        from tqdm import tqdm
        self.total, self.t0 = total, start_time
        # shown only when the run lasts more than a second, and only on a terminal (disable=None)
        self.bar = tqdm(total=round(self.total, 9), unit="s", unit_scale=False, delay=1.0, disable=None,
                        leave=False, bar_format="{l_bar}{bar}| {n:.2f}/{total:.2f} s simulated [{elapsed}<{remaining}]")

    def __call__(self, t: float) -> None:
        self.bar.update(min(self.total, t - self.t0) - self.bar.n)

    def close(self) -> None:
        self.bar.close()


@dataclass
class SystemRun:
    """One ``simulate``: the result, the files written and the timing.

    ``simulated`` is the simulated time span (s), ``wall`` the wall time of the run itself (s),
    ``real_time_factor`` = simulated / wall.
    """

    result: SimulationResult
    files: list[Path]
    simulated: float
    wall: float
    steps: int
    notes: list[str] = field(default_factory=list)

    @property
    def real_time_factor(self) -> float:
        return self.simulated / self.wall if self.wall > 0 else float("inf")

    def summary(self) -> str:
        return (f"simulated {self.simulated:g} s in {self.wall:.3f} s wall time ({self.steps} steps): "
                f"real-time factor {self.real_time_factor:.1f}")


def simulate_system(system: str | Path, out: str | Path, *, stop: float | None = None, step: float | None = None,
                    algorithm: str = "gauss-seidel", record: Sequence[str] | None = None,
                    overrides: dict[str, str] | None = None, replace: Sequence[tuple[str, str, str]] = (),
                    controller_options: dict[str, Any] | None = None, out_of_process: str | bool = "auto",
                    progress: bool = True) -> SystemRun:
    """Run ``system`` and write ``results.csv`` and ``results.json`` into ``out``.

    Parameters
    ----------
    system : path
        ``.ssp``, ``.ssd``, ``OspSystemStructure.xml`` or a folder with one.
    stop, step : float, optional
        Stop time and base step (s); default: the file's.
    algorithm : {"gauss-seidel", "jacobi"}
    record : sequence of "Component.variable", optional
        Default: every output.
    overrides : {"Component.variable": "value"}, optional
        Start values that win over the file's.
    replace : sequence of (component, controller, ports file)
        Components swapped for our controllers (:func:`cosim.studies.systems.replace.replace_with_controller`),
        with ``controller_options`` (nominal, tde_order, reference).
    """
    from cosim.studies.systems.replace import replace_with_controller
    from cosim.system import load_system
    out = check_output_folder(out)          # before anything runs (the CLI has locked it too)
    t_load = time.perf_counter()
    master = load_system(system, step=step, algorithm=algorithm, overrides=overrides, out_of_process=out_of_process)
    try:
        for comp, ctrl, ports in replace:
            replace_with_controller(master, comp, ctrl, ports, **(controller_options or {}))
        start = master.start_time
        end = master.stop_time if stop is None else float(stop)
        if end is None:
            raise ConfigError(f"{system}: the file gives no stop time; pass --stop (s)")
        if end <= start:
            raise ConfigError(f"--stop {end:g}: must be after the start time {start:g} s")
        given = [o for o, v in (("--stop", stop), ("--step", step)) if v is not None]
        n = step_count(end - start, master.step_size, " and ".join(given) if given else str(system))
        bar = _Progress(end - start, start) if progress and n >= 100 else None
        load_seconds = time.perf_counter() - t_load
        t = time.perf_counter()
        try:
            result = master.run(end, record=list(record) if record else None, progress=bar)
        finally:
            wall = time.perf_counter() - t
            if bar is not None:
                bar.close()
        notes = list(master.notes)
        if master.decoupled:
            from cosim.system.builder import decoupled_note
            log.info("%s: %s", system, decoupled_note(master.decoupled))
        reached = end
        if result.terminated is not None:
            # a component asked to end the run (a refusal to step raised instead): the record
            # stops where it did, and the summary and results.json say so
            reached = float(result.time[-1]) if len(result.data) else start
            notes.append(f"component {result.terminated.slave} ended the simulation at t = {reached:g} s of "
                         f"{end:g} s: {result.message}")
            n = len(result.data) - 1
        files = _write(result, out, system=str(system), algorithm=algorithm, step=master.step_size,
                       start=start, stop=end, wall=wall, load=load_seconds, replaced=[r[:2] for r in replace],
                       reached=reached, ended_by=None if result.terminated is None else result.terminated.slave,
                       decoupled=dict(master.decoupled))
    finally:
        master.terminate()
    return SystemRun(result, files, reached - start, wall, n, notes)


def _write(result: SimulationResult, out: Path, **meta) -> list[Path]:
    csv, js = out / RESULTS, out / META
    result.to_csv(csv)
    units = {"time": "s", **{c: result.units.get(c, "") for c in result.data.columns}}
    doc = {"units": units, "columns": list(result.data.columns),
           "system": meta["system"], "algorithm": meta["algorithm"], "step_size": meta["step"],
           "start_time": meta["start"], "stop_time": meta["stop"], "reached_time": meta["reached"],
           "ended_by": meta["ended_by"], "samples": len(result.data),
           "wall_time_s": meta["wall"], "load_time_s": meta["load"],
           "real_time_factor": (meta["reached"] - meta["start"]) / meta["wall"] if meta["wall"] > 0 else None,
           "replaced": [{"component": c, "controller": k} for c, k in meta["replaced"]],
           "decoupled": [{"component": c, "outputs": list(outs),
                          "reason": "declares no output dependencies and lies on a cycle of connections: its "
                                    "outputs are taken as not depending on its inputs within a step, as libcosim "
                                    "takes every output"}
                         for c, outs in meta["decoupled"].items()]}
    atomic_write_text(json.dumps(doc, indent=1) + "\n", js)
    return [csv, js]
