"""Cross-check of our master against an independent FMI master (OSP libcosim, via libcosimpy).

The closed loop of :mod:`cosim.loop.closed_loop` is rebuilt from three FMUs -- the plant FMU, the
controller exported by :func:`cosim.export.export_controller` and the scenario's reference
source exported by :func:`cosim.export.export_scenario_sources` (plus a disturbance source when
the scenario has one) -- and run four times:

``python-gs``
    our usual loop: plant FMU, Python controller, Python :class:`~cosim.core.sources.TableSource`,
    our master, Gauss-Seidel;
``fmu-gs``
    the three FMUs in our master (:class:`~cosim.fmi.cs_slave.FMUSlave`), Gauss-Seidel;
``fmu-jacobi``
    the three FMUs in our master, Jacobi;
``fmu-gs-delay``
    the three FMUs in our master, Gauss-Seidel, with a one-sample delay (:class:`UnitDelay`)
    between the controller's tau and the plant: what Jacobi does to a feedthrough output;
``fmu-jacobi-ns``
    as ``fmu-jacobi``, but every FMU is stepped with libcosim's time arithmetic
    (:class:`LibcosimClock`): libcosim keeps time in integer nanoseconds and calls
    ``doStep(t_k, t_(k+1) - t_k)`` with t_k = k T_ns / 1e9 in double, so the step size it passes
    differs from T in the last bit in most steps (0.03 - 0.02 = 0.009999999999999998), where our
    master passes T itself;
``libcosim``
    the three FMUs in libcosim's fixed-step algorithm (every slave steps from the outputs of the
    previous communication point: Jacobi order).

``python-gs`` vs ``fmu-gs`` shows that the exported FMUs reproduce the Python components;
``fmu-jacobi`` vs ``libcosim`` compares the two masters with the same step order,
``fmu-jacobi-ns`` vs ``libcosim`` the same with the same time arithmetic (then nothing is left to
differ); ``fmu-gs`` vs ``fmu-jacobi`` quantifies what the step order alone changes, and
``fmu-gs-delay`` vs ``fmu-jacobi`` shows that this change is exactly one sample of delay on tau.
``python benchmarks/check_independent_master.py`` prints the tables of ``docs/independent_master.md``.

Recording convention (both masters mapped onto ours, :class:`cosim.core.master.SimulationResult`):
row k holds the states at t_k and the feedthrough outputs computed at t_k. libcosim's observer
records the values after n steps at t_n, where a feedthrough output (the controller's tau) is
the one computed at t_(n-1); :func:`run_libcosim` shifts those columns up by one row.

libcosimpy 0.0.6's quirks (``step`` calls the wrong C function, the observer's Python wrapper
drops a sample) are worked around in :mod:`cosim.studies.systems.libcosim`, which runs libcosim here.
"""
from __future__ import annotations

import math
import tempfile
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from cosim.core.errors import ConfigError, CosimError, DivergenceError
from cosim.core.slave import Port, Slave

__all__ = ["Agreement", "IndependentMasterCheck", "LibcosimClock", "LoopFMUs", "RunSummary", "UnitDelay", "compare",
           "export_loop_fmus", "independent_master_check", "loop_connections", "run_libcosim",
           "run_our_master"]

RECORDED = ("plant.u", "plant.v", "plant.r", "plant.x", "plant.y", "plant.psi",
            "ctrl.tau_X", "ctrl.tau_Y", "ctrl.tau_N")
"""Signals compared between runs (m/s, m/s, rad/s, m, m, rad, N, N, N m)."""

_NS = 1_000_000_000          # libcosim's time unit is the nanosecond


@dataclass(frozen=True)
class LoopFMUs:
    """The FMUs of one closed loop: ``{"plant": ..., "ctrl": ..., "ref": ..., ["dist": ...]}``."""

    paths: dict[str, Path]
    step: float                 #: communication step T, s
    duration: float             #: scenario duration, s
    #: the plant's initial-state parameters from the scenario (``u0 v0 r0 x0 y0 psi0``)
    plant_start: dict[str, float] = field(default_factory=dict)


def export_loop_fmus(workdir: str | Path, scenario: Any = "paper_s1", plant: str | Path = "nonlinear",
                     controller: Any = "dsta", *, nominal: str | None = "full",
                     reference: str | None = "causal", tde_order: int | None = None) -> LoopFMUs:
    """Export the controller and the scenario's sources into ``workdir``; locate the plant FMU.

    Parameters are those of :func:`cosim.loop.closed_loop.build_loop` (fidelity name or plant FMU
    path; preset, gains file or gains object; controller options).
    """
    from cosim.export import export_controller, export_scenario_sources
    from cosim.vessel.plants import plant_fmu
    from cosim.vessel.scenario import Scenario, load_scenario
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    if sc.observer is not None and sc.observer.active:
        # the observer runs in our master around the plant; an exported loop would run without it
        raise ConfigError(f"{sc.source}: [observer]: the exported loop is the plant, controller and source FMUs, "
                          "and the observer is no FMU; give a scenario without [observer]")
    workdir = Path(workdir)
    paths = {"plant": plant_fmu(str(plant) if not isinstance(plant, Path) else plant)}
    paths["ctrl"] = export_controller(controller, workdir / "ctrl.fmu", nominal=nominal,
                                      tde_order=tde_order, reference=reference, step=sc.step)
    paths.update(export_scenario_sources(sc, workdir))
    from cosim.loop.closed_loop import INITIAL_PARAMETERS
    start = {INITIAL_PARAMETERS[k]: float(v) for k, v in sc.initial.items()}
    return LoopFMUs(paths, sc.step, sc.duration, start)


def loop_connections(slaves: Mapping[str, Sequence[str]], plant_inputs: Sequence[str]) -> list[tuple[str, str]]:
    """The closed loop's connections ``("src.port", "dst.port")``, as :class:`ClosedLoop` wires it.

    ``slaves`` maps the source slaves (``ref``, optionally ``dist``) to their output names;
    ``plant_inputs`` are the plant's inputs (a disturbance output feeds the input of its name).
    """
    conns = [(f"ref.{n}", f"ctrl.{n}") for n in slaves["ref"]]
    conns += [(f"plant.{n}", f"ctrl.{n}") for n in ("u", "v", "r")]
    conns += [(f"ctrl.{n}", f"plant.{n}") for n in ("tau_X", "tau_Y", "tau_N")]
    conns += [(f"dist.{n}", f"plant.{n}") for n in slaves.get("dist", ()) if n in plant_inputs]
    return conns


def _outputs(path: Path) -> tuple[list[str], list[str], dict[str, tuple[str, ...]]]:
    from cosim.fmi.cs_slave import feedthrough_of, read_description, real_ports
    md = read_description(path)
    in_vars, ins = real_ports(md, "input")
    out_vars, outs = real_ports(md, "output")
    return [p.name for p in ins], [p.name for p in outs], feedthrough_of(md, out_vars, in_vars)


def _connections(fmus: LoopFMUs) -> list[tuple[str, str]]:
    outs = {name: _outputs(p)[1] for name, p in fmus.paths.items() if name in ("ref", "dist")}
    return loop_connections(outs, _outputs(fmus.paths["plant"])[0])


# -- runs ------------------------------------------------------------------------------------
class UnitDelay(Slave):
    """y(k) = u(k-1), y(0) = 0, per channel (no direct feedthrough: the output is a state).

    Ports: inputs ``tau_X tau_Y tau_N`` and outputs of the same names (N, N, N m).
    """

    def __init__(self, name: str = "delay") -> None:
        self.name = name
        self.inputs = (Port("tau_X", "N"), Port("tau_Y", "N"), Port("tau_N", "N.m"))
        self.outputs = self.inputs
        self.feedthrough = {}

    def start(self, start_time: float) -> None:
        self.y[0] = self.y[1] = self.y[2] = 0.0

    def step(self, t: float, dt: float) -> None:
        # the output at t + dt is the input held over [t, t + dt)
        self.y[0], self.y[1], self.y[2] = self.u[0], self.u[1], self.u[2]


class LibcosimClock(Slave):
    """A slave stepped with libcosim's time arithmetic instead of our master's.

    Delegates everything to ``inner``; ``step(t, dt)`` from our master (t = t_0 + k T,
    dt = m T) becomes ``inner.step(t_k, t_(k+m) - t_k)`` with t_k = (k T_ns) / 1e9, T_ns the
    step in whole nanoseconds: exactly the arguments libcosim 0.0.6 passes to ``fmi2DoStep``
    (measured; see the module doc). Only for the cross-check.
    """

    def __init__(self, inner: Slave, step: float) -> None:
        self.inner = inner
        self.name = inner.name
        self.inputs, self.outputs, self.feedthrough = inner.inputs, inner.outputs, inner.feedthrough
        self.assumed_feedthrough = inner.assumed_feedthrough
        self._h = float(step)
        self._ns = int(round(step * _NS))
        self._t0 = 0.0

    def bind(self, u, y) -> None:
        self.u, self.y = u, y
        self.inner.bind(u, y)

    def start(self, start_time: float) -> None:
        self._t0 = start_time
        self.inner.start(start_time)

    def step(self, t: float, dt: float) -> None:
        k = int(round((t - self._t0) / self._h))
        m = int(round(dt / self._h))
        a, b = k * self._ns / _NS, (k + m) * self._ns / _NS
        self.inner.step(a, b - a)

    def finish(self, t: float) -> None:
        self.inner.finish(t)

    def read_outputs_late(self, late: bool) -> None:
        self.inner.read_outputs_late(late)

    def reset(self) -> None:
        self.inner.reset()

    def terminate(self) -> None:
        self.inner.terminate()


@dataclass
class RunSummary:
    """One run of a check.

    Attributes
    ----------
    label : str
    data : DataFrame
        Index ``time`` (s); columns :data:`RECORDED` (and the references), in our recording
        convention; shorter than N + 1 rows when the run stopped early.
    stopped_at : float or None
        Time of the sample where the run stopped (divergence bound, FMU refusal), s.
    message : str
        Why it stopped.
    seconds : float
        Wall-clock time of the run, s.
    """

    label: str
    data: pd.DataFrame
    stopped_at: float | None = None
    message: str = ""
    seconds: float = math.nan

    @property
    def completed(self) -> bool:
        return self.stopped_at is None

    def rmse(self) -> tuple[float, float, float] | None:
        """RMSE of e = v_d - v over the N samples (m/s, m/s, rad/s); None for a stopped run."""
        if not self.completed:
            return None
        d = self.data.iloc[:-1]
        e = np.column_stack([d[f"ref.{r}"] - d[f"plant.{v}"] for r, v in (("u_d", "u"), ("v_d", "v"), ("r_d", "r"))])
        u, v, r = (float(x) for x in np.sqrt(np.mean(e ** 2, axis=0)))
        return u, v, r


def run_our_master(fmus: LoopFMUs, method: str = "gauss-seidel", *, python_components: bool = False,
                   scenario: Any = None, controller: Any = None, options: Mapping[str, Any] | None = None,
                   stop_time: float | None = None, label: str | None = None,
                   libcosim_clock: bool = False, delay_tau: bool = False) -> RunSummary:
    """Run the loop in our :class:`~cosim.core.master.Master`.

    With ``python_components`` the controller and the sources are the Python slaves (the loop
    of :class:`~cosim.loop.closed_loop.ClosedLoop`, built from ``scenario``, ``controller`` and
    ``options``); otherwise every component is an FMU of ``fmus``, wrapped in a
    :class:`LibcosimClock` if ``libcosim_clock``; ``delay_tau`` routes tau through a
    :class:`UnitDelay`. The plant's divergence bounds are those of the closed loop
    (:data:`cosim.loop.closed_loop.NU_BOUNDS`).
    """
    from cosim.core.master import Master
    from cosim.fmi.cs_slave import FMUSlave
    from cosim.loop.closed_loop import NU_BOUNDS, ClosedLoop
    stop = fmus.duration if stop_time is None else stop_time
    short = {"gauss-seidel": "gs", "jacobi": "jacobi"}.get(method, method)
    label = label or (f"python-{short}" if python_components else f"fmu-{short}")
    if python_components:
        from controllers import make_controller
        from cosim.vessel.scenario import Scenario, load_scenario
        sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
        sc = replace(sc, duration=stop)
        ctrl = make_controller(controller, T=sc.step, name="ctrl", **dict(options or {}))
        loop = ClosedLoop(FMUSlave(fmus.paths["plant"], name="plant"), ctrl, sc, method=method)
        master = loop.master
    else:
        master = Master(fmus.step, method=method)
        for name, path in fmus.paths.items():
            slave: Slave = FMUSlave(path, name=name, parameters=fmus.plant_start if name == "plant" else None)
            master.add(LibcosimClock(slave, fmus.step) if libcosim_clock else slave)
        conns = _connections(fmus)
        if delay_tau:
            master.add(UnitDelay("delay"))
            conns = [(f"delay.{s.split('.')[1]}", d) if s.startswith("ctrl.") else (s, d) for s, d in conns]
            conns += [(f"ctrl.{n}", f"delay.{n}") for n in ("tau_X", "tau_Y", "tau_N")]
        for src, dst in conns:
            master.connect(src, dst)
    limits = {f"plant.{k}": v for k, v in NU_BOUNDS.items()}
    t = time.perf_counter()
    try:
        result = master.run(stop, limits=limits)
        out = RunSummary(label, result.data)
    except DivergenceError as err:
        if err.partial is None:          # the master attaches the record up to the divergence
            raise
        out = RunSummary(label, err.partial.data, err.time, str(err))
    finally:
        master.terminate()
    out.seconds = time.perf_counter() - t
    return out


def run_libcosim(fmus: LoopFMUs, stop_time: float | None = None, *, label: str = "libcosim",
                 log_level: str = "ERROR") -> RunSummary:
    """Run the loop of ``fmus`` in libcosim's fixed-step algorithm (step ``fmus.step``).

    libcosim loads the FMUs itself (its own FMI layer, in this process: PythonFMU's FMUs run in
    this interpreter). The time-series observer records every signal of :data:`RECORDED`; the
    result is mapped onto our recording convention (:mod:`cosim.studies.systems.libcosim`). A run the
    FMUs refuse stops there: ``stopped_at`` is the last complete sample and ``message``
    libcosim's last error.

    Raises
    ------
    CosimError
        libcosimpy missing, an FMU libcosim cannot load, or a connection it refuses.
    """
    from cosim.studies.systems.libcosim import api, observed, record, step_ns
    lc = api()
    lc.log_level(getattr(lc.LogLevel, log_level))
    stop = fmus.duration if stop_time is None else stop_time
    n = int(round(stop / fmus.step))
    if n < 1:
        raise CosimError(f"libcosim needs a positive duration (stop {stop!r} s)")
    ex = lc.Execution.from_step_size(step_ns(fmus.step))
    slaves, index, refs, feedthrough = [], {}, {}, set()
    for name, path in fmus.paths.items():
        local = lc.LocalSlave(fmu_path=str(path), instance_name=name)
        slaves.append(local)       # keep the wrapper alive while the execution runs
        i = ex.add_local_slave(local)
        if i < 0:
            raise CosimError(f"libcosim cannot load {path}: {lc.last_error()}")
        index[name] = i
        refs[name] = {v.name.decode(): v.reference for v in ex.slave_variables(i)}
        feedthrough |= {f"{name}.{o}" for o, deps in _outputs(Path(path))[2].items() if deps}
        if name == "plant":
            for k, v in fmus.plant_start.items():
                if k in refs[name] and not ex.real_initial_value(i, refs[name][k], v):
                    raise CosimError(f"libcosim refused the initial value {k} = {v} of {path}: {lc.last_error()}")
    for src, dst in _connections(fmus):
        (s, sp), (d, dp) = src.split(".", 1), dst.split(".", 1)
        if ex.connect_real_variables(index[s], refs[s][sp], index[d], refs[d][dp]) != 0:
            raise CosimError(f"libcosim refused the connection {src} -> {dst}: {lc.last_error()}")

    columns = [c for c in RECORDED + ("ref.u_d", "ref.v_d", "ref.r_d")
               if c.split(".", 1)[0] in index and c.split(".", 1)[1] in refs[c.split(".", 1)[0]]]
    rec = record(lc, ex, columns, n, fmus.step, index, refs)
    del ex, slaves                   # free the FMU instances now, not at exit
    for c, (steps, _v) in rec.samples.items():
        if list(steps) != list(range(rec.done + 1)):
            raise CosimError(f"libcosim's observer returned {len(steps)} samples of {c}, expected {rec.done + 1}")
    rows = observed(rec, fmus.step, feedthrough)
    if rec.done == n:
        keep, stopped, message = rec.done + 1, None, rec.message
    else:
        keep, stopped = rec.done, (rec.done - 1) * fmus.step         # last row with every value
        message = rec.message or f"libcosim stopped after {rec.done} steps"
    return RunSummary(label, rows.iloc[:keep], stopped, message, rec.seconds)


# -- comparison ------------------------------------------------------------------------------
@dataclass(frozen=True)
class Agreement:
    """Largest absolute differences between two runs over their common samples.

    Attributes
    ----------
    a, b : str
        Run labels.
    samples : int
        Rows compared (from t = 0).
    until : float
        Time of the last compared row, s.
    max_abs : dict[str, float]
        max_k |a - b| per signal, in the signal's unit.
    """

    a: str
    b: str
    samples: int
    until: float
    max_abs: dict[str, float] = field(default_factory=dict)

    @property
    def worst(self) -> tuple[str, float]:
        name = max(self.max_abs, key=lambda k: self.max_abs[k])
        return name, self.max_abs[name]

    def within(self, tol: float) -> bool:
        return all(v <= tol for v in self.max_abs.values())


def compare(a: RunSummary, b: RunSummary, signals: Sequence[str] = RECORDED) -> Agreement:
    """:class:`Agreement` of ``a`` and ``b`` over their common rows (a NaN counts as inf)."""
    k = min(len(a.data), len(b.data))
    diffs = {}
    for s in signals:
        if s in a.data and s in b.data:
            d = np.abs(a.data[s].to_numpy()[:k] - b.data[s].to_numpy()[:k])
            diffs[s] = float(np.max(np.where(np.isnan(d), np.inf, d))) if k else 0.0
    return Agreement(a.label, b.label, k, float(a.data.index[k - 1]) if k else 0.0, diffs)


@dataclass
class IndependentMasterCheck:
    """Result of :func:`independent_master_check`: the runs and their pairwise agreements."""

    config: dict[str, Any]
    runs: dict[str, RunSummary]
    agreements: dict[str, Agreement]

    def markdown(self) -> str:
        """The result as Markdown tables (what ``docs/independent_master.md`` shows)."""
        c = self.config
        lines = [f"**{c['controller']}**, nominal = {c['nominal']}, reference = {c['reference']}, "
                 f"TDE order {c['tde_order']}; plant `{c['plant']}`, scenario `{c['scenario']}` "
                 f"(T = {c['step']} s, {c['duration']} s)", "",
                 "| run | samples | stopped at | RMSE u, v, r | wall time |", "|---|---|---|---|---|"]
        for r in self.runs.values():
            rm = r.rmse()
            rm_s = ", ".join(f"{x:.4f}" for x in rm) if rm else "-"
            why = r.message.split(";")[0].replace("|", "\\|")     # a table cell
            stop = f"{r.stopped_at:.2f} s ({why})" if r.stopped_at is not None else "-"
            lines.append(f"| {r.label} | {len(r.data)} | {stop} | {rm_s} | {r.seconds:.2f} s |")
        lines += ["", "| comparison | samples (until) | max abs diff u, v, r (m/s, m/s, rad/s) | "
                      "x, y, psi (m, m, rad) | tau_X, tau_Y, tau_N (N, N, N m) |", "|---|---|---|---|---|"]
        for key, a in self.agreements.items():
            def f(names):
                return ", ".join(f"{a.max_abs.get(n, math.nan):.3g}" for n in names)
            lines.append(f"| {key}: {a.a} vs {a.b} | {a.samples} ({a.until:.2f} s) | "
                         f"{f(['plant.u', 'plant.v', 'plant.r'])} | {f(['plant.x', 'plant.y', 'plant.psi'])} | "
                         f"{f(['ctrl.tau_X', 'ctrl.tau_Y', 'ctrl.tau_N'])} |")
        return "\n".join(lines)


def independent_master_check(scenario: Any = "paper_s1", plant: str | Path = "nonlinear",
                             controller: Any = "dsta", *, nominal: str = "full",
                             reference: str = "causal", tde_order: int = 2,
                             duration: float | None = None,
                             workdir: str | Path | None = None) -> IndependentMasterCheck:
    """Run the four runs of the module doc and compare them.

    Parameters
    ----------
    scenario, plant, controller, nominal, reference, tde_order
        The loop (defaults: Scenario 1 on F2 with DSTA, nominal ``full``, reference ``causal``:
        the paper's nominal model diverges on F2).
    duration : float, optional
        Run only the first ``duration`` s of the scenario.
    workdir : path, optional
        Where the exported FMUs go (default: a temporary directory, removed afterwards).

    Returns
    -------
    IndependentMasterCheck
        ``agreements["exported"]`` (python-gs vs fmu-gs), ``["masters"]`` (fmu-jacobi vs
        libcosim), ``["clock"]`` (fmu-jacobi-ns vs libcosim), ``["order"]`` (fmu-gs vs
        fmu-jacobi), ``["delay"]`` (fmu-gs-delay vs fmu-jacobi).
    """
    from cosim.vessel.scenario import Scenario, load_scenario
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    if duration is not None:
        sc = replace(sc, duration=float(duration))
    options = {"nominal": nominal, "reference": reference, "tde_order": tde_order}
    with tempfile.TemporaryDirectory(prefix="vessel_cosim_verify_") as tmp:
        fmus = export_loop_fmus(workdir or tmp, sc, plant, controller, nominal=nominal, reference=reference,
                                tde_order=tde_order)
        runs = {"python-gs": run_our_master(fmus, python_components=True, scenario=sc,
                                            controller=controller, options=options)}
        runs["fmu-gs"] = run_our_master(fmus, "gauss-seidel")
        runs["fmu-jacobi"] = run_our_master(fmus, "jacobi")
        runs["fmu-gs-delay"] = run_our_master(fmus, "gauss-seidel", delay_tau=True, label="fmu-gs-delay")
        runs["fmu-jacobi-ns"] = run_our_master(fmus, "jacobi", libcosim_clock=True, label="fmu-jacobi-ns")
        jac = runs["fmu-jacobi"]
        # Run libcosim as far as our Jacobi run went, plus the step that computes the last
        # row's tau, so that both runs cover the same samples
        stop = sc.duration if jac.completed else min(sc.duration, jac.data.index[-1] + sc.step)
        runs["libcosim"] = run_libcosim(fmus, stop)
        if stop < sc.duration and runs["libcosim"].completed:
            # not a divergence of its own: it was asked to go only this far
            runs["libcosim"].stopped_at = float(runs["libcosim"].data.index[-1])
            runs["libcosim"].message = "run only as far as fmu-jacobi went"
    agreements = {"exported": compare(runs["python-gs"], runs["fmu-gs"]),
                  "masters": compare(runs["fmu-jacobi"], runs["libcosim"]),
                  "clock": compare(runs["fmu-jacobi-ns"], runs["libcosim"]),
                  "order": compare(runs["fmu-gs"], runs["fmu-jacobi"]),
                  "delay": compare(runs["fmu-gs-delay"], runs["fmu-jacobi"])}
    config = dict(scenario=sc.name, plant=str(plant), controller=str(controller), step=sc.step,
                  duration=sc.duration, **options)
    return IndependentMasterCheck(config, runs, agreements)
