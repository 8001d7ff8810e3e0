"""A closed loop: plant FMU + discrete controller + reference and disturbance sources.

This is the unit every command runs (``run``, ``reproduce``, ``tune``, ``compare``): the master
steps

    ref (TableSource) --u_d.. u_d_next..--> ctrl (SlidingModeController) --tau--> [alloc] --> plant
    plant --u v r--> ctrl;  dist (TableSource) --a_ext_* or tau_ext_*--> plant

at the scenario's step T. A :class:`ClosedLoop` is built once and run many times (a tuning worker
keeps its FMU loaded and swaps controllers); a run that diverges is a :class:`RunResult` with
``diverged = True`` and the time, never a crash or a row of NaN.
"""
from __future__ import annotations

import functools
import math
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from cosim.core import interrupt
from cosim.core.errors import ConfigError, DivergenceError, FMUError
from cosim.core.master import Master
from cosim.core.slave import Slave
from cosim.core.sources import TableSource
from cosim.vessel.allocation import ThrustAllocation
from cosim.vessel.metrics import Metrics, compute_metrics
from cosim.vessel.model import VesselParameters
from cosim.vessel.names import (
    ETA,
    ETA_LF,
    ETA_MEASURED,
    NU,
    NU_HAT,
    TAU,
    TAU_ALLOCATED,
    TAU_DELIVERED,
    THRUST_DEMAND,
    THRUSTER_INPUTS,
)
from cosim.vessel.names import INITIAL as INITIAL_PARAMETERS
from cosim.vessel.observer import ObservedPlant, ObserverSettings, observer_option, sea_state
from cosim.vessel.plants import layout_from
from cosim.vessel.scenario import CHANNEL_INPUTS, REFERENCE_NAMES, Scenario, load_scenario

if TYPE_CHECKING:
    from controllers.base import SlidingModeController

#: Divergence bounds on the plant's body velocities (documented in docs/closed_loop.md): a run
#: whose |u|, |v| or |r| exceeds them is stopped and reported as diverged. They are ~7-20x the
#: paper's stated maxima (15 m/s, 2 m/s, 1 rad/s), far outside anything a converging run reaches.
NU_BOUNDS = {"u": 100.0, "v": 40.0, "r": 20.0}



@dataclass
class RunResult:
    """One closed-loop run.

    Attributes
    ----------
    series : DataFrame
        Index ``time`` (s); columns ``u_d v_d r_d u v r x y psi tau_X tau_Y tau_N e_u e_v e_r``
        (a plant with pose sensors also ``x_meas y_meas psi_meas``, the measured pose)
        (thruster-driven plants also: the rpm commands, ``saturated``, ``thrust_demand`` = the
        largest commanded thrust over its limit, and, when the plant outputs its thrusts, ``T_port
        T_stbd T_bow`` and the delivered force ``tau_X_delivered tau_Y_delivered tau_N_delivered``).
    metrics : Metrics or None
        docs/closed_loop.md metrics over the N samples k = 0..N-1; None when the run diverged.
    diverged, diverged_at, message
        Divergence flag, time (s) and the reason.
    """

    scenario: str
    plant: str
    controller: str
    reference: str
    nominal: str
    tde_order: int
    series: pd.DataFrame
    metrics: Metrics | None
    diverged: bool = False
    diverged_at: float | None = None
    message: str = ""
    failed: bool = False          #: a slave refused a step for another reason (message says why)
    labels: dict[str, Any] = field(default_factory=dict)
    tde_input: str = ""           #: what the TDE was fed: commanded or delivered (docs/controllers.md)
    free_dofs: str = ""           #: DOFs left free (the thrusters cannot produce them), e.g. "v"; "" none

    def row(self) -> dict[str, Any]:
        """The metrics.csv row: identification, docs/closed_loop.md metrics, divergence flags."""
        base = {"scenario": self.scenario, "plant": self.plant, "controller": self.controller,
                "reference": self.reference, "nominal": self.nominal, "tde_order": self.tde_order,
                "tde_input": self.tde_input, "free_dofs": self.free_dofs, **self.labels}
        if self.metrics is not None:
            base.update(self.metrics.as_dict())
        else:
            from cosim.vessel.metrics import METRIC_COLUMNS
            base.update({c: math.nan for c in METRIC_COLUMNS})
        base.update(diverged=self.diverged,
                    diverged_at=self.diverged_at if self.diverged_at is not None else math.nan,
                    failed=self.failed, saturated=self.saturated)
        return base

    @property
    def saturated(self) -> bool:
        """An actuator was at its limit in at least one sample (never for plants without limits)."""
        return self.metrics is not None and self.metrics.saturated


@dataclass(frozen=True)
class Feedback:
    """What a loop's plant offers its controller besides u v r (:func:`loop_feedback`).

    Attributes
    ----------
    delivered : str or None
        The slave whose outputs ``delivered_ports`` are the force delivered (the plant's
        ``tau_*_delivered``, else the allocation's ``tau_*_allocated``); None: no such force.
    delivered_ports : tuple of str
    delivered_mean : bool
        The delivered force changes within a sample (a plant's output): the TDE takes the mean of
        the samples at t_k-1 and t_k; False for the allocation's held force.
    allocated : str or None
        The slave with ``tau_*_allocated`` outputs (an allocation), for the anti-windup.
    free_dofs : tuple of str
        DOFs (among u v r) the plant's thrusters or inputs cannot produce.
    """

    delivered: str | None = None
    delivered_ports: tuple[str, ...] = ()
    delivered_mean: bool = False
    allocated: str | None = None
    free_dofs: tuple[str, ...] = ()


def loop_feedback(plant: Slave, allocation: Slave | None = None) -> Feedback:
    """The :class:`Feedback` of a plant (and the allocation slave the loop put before it)."""
    outs = {p.name for p in plant.outputs}
    ins = {p.name for p in plant.inputs}
    allocated = None
    if allocation is not None:
        allocated = allocation.name
    elif set(TAU_ALLOCATED) <= outs:
        allocated = plant.name         # a mapped plant that allocates to its thrusters itself
    free: set[str] = set(getattr(allocation, "free_dofs", ()) or getattr(plant, "free_dofs", ()) or ())
    if allocation is None and not set(THRUSTER_INPUTS) <= ins:
        free |= {dof for dof, n in zip(NU, TAU) if n not in ins}
    free_dofs = tuple(d for d in NU if d in free)
    if set(TAU_DELIVERED) <= outs:
        return Feedback(plant.name, TAU_DELIVERED, True, allocated, free_dofs)
    if allocated is not None:
        return Feedback(allocated, TAU_ALLOCATED, False, allocated, free_dofs)
    return Feedback(free_dofs=free_dofs)


def make_plant(plant: str | os.PathLike, *, fmi_version: int = 2, parameters: Mapping[str, float] | None = None,
               mapping: str | os.PathLike | None = None, name: str = "plant", isolated: bool = False) -> Slave:
    """A plant slave: a fidelity name (our FMU, built on demand) or a path to an FMU.

    With ``mapping`` (a plant mapping TOML, see docs/plant_mapping.md) an external FMU is wrapped
    so that it shows the project's plant interface (tau_* in, u v r x y psi out).
    (:func:`cosim.vessel.plants.open_plant`.)
    """
    from cosim.vessel.plants import open_plant
    return open_plant(plant, fmi_version=fmi_version, parameters=parameters, mapping=mapping, name=name,
                      isolated=isolated)


def plant_label(plant: str | os.PathLike) -> str:
    """How results name a plant: a fidelity name, an FMU's (or system file's) stem, or a design model's plant label
    (``identified:<plant>`` or ``linear:<design label>``, :class:`cosim.vessel.linear_plant.LinearPlantModel`)."""
    p = str(plant)
    from cosim.vessel.linear_plant import is_linear_plant, load_linear_plant
    if is_linear_plant(p):
        try:
            return load_linear_plant(p).label
        except ConfigError:
            return p                      # the run that reads the file says what is wrong with it
    from cosim.vessel.plants import is_system_plant
    if p.endswith(".fmu") or (is_system_plant(p) and Path(p).suffix):
        return Path(p).stem
    return Path(p).name if is_system_plant(p) else p       # a system folder: its name


class ClosedLoop:
    """Assemble and run plant + controller + sources for one scenario.

    Parameters
    ----------
    plant : Slave
        The plant (an FMU slave or a mapped external FMU); its inputs must include ``tau_X tau_Y
        tau_N`` or the thruster commands ``n_port n_stbd n_bow`` (then a
        :class:`~cosim.vessel.allocation.ThrustAllocation` is inserted), or ``allocation`` must be
        given, and its outputs ``u v r``.
    controller : Slave
        A controller slave (see :mod:`controllers`) named ``ctrl``.
    scenario : Scenario
    method : master method ("gauss-seidel" default).
    plant_parameters : FMU start values applied at every run (besides the scenario's initial state
        and environment; they win over both).
    disturbance_source : bool, optional
        Force (True) or suppress (False) the disturbance source; default: when the scenario has one.
    observer : ObserverSettings, optional
        The controllers read an observer's estimates from the plant's pose instead of its velocities
        (:class:`~cosim.vessel.observer.ObservedPlant`, docs/observer.md); default: the scenario's
        ``[observer]``, else none.
    allocation : ThrustAllocation, optional
        The allocation from tau to the plant's thruster commands (a library vessel's,
        :meth:`cosim.vessel.library.LibraryVessel.allocation`); its outputs name plant inputs.
    plant_label : str, optional
        How errors name the plant (default: the slave's name).

    The scenario's environment (current, wind, waves, pose sensors; docs/sea.md) reaches the plant
    as start values (:func:`cosim.vessel.sea.plants.environment_start_values`): all of it for a
    library vessel, the current for the paper's F3, and an error naming the plant and the key for
    a plant that cannot take it.
    """

    def __init__(self, plant: Slave, controller: Slave, scenario: Scenario, *, method: str = "gauss-seidel",
                 plant_parameters: Mapping[str, float] | None = None, disturbance_source: bool | None = None,
                 allocation: ThrustAllocation | None = None, plant_label: str | None = None,
                 observer: ObserverSettings | None = None):
        observer = observer if observer is not None else getattr(scenario, "observer", None)
        if observer is not None and observer.active:
            plant = ObservedPlant(plant, observer)
        if hasattr(plant, "use_sea"):
            plant.use_sea(sea_state(scenario))
        self.plant = plant
        self.controller = controller
        #: how results name the plant (build_loop: :func:`plant_label` of its spec)
        self.plant_label = plant_label or plant.name
        self.scenario = scenario
        self.master = m = Master(scenario.step, method=method)
        in_names = {p.name for p in plant.inputs}
        out_names = {p.name for p in plant.outputs}
        missing = [n for n in NU if n not in out_names]
        if missing:
            raise ConfigError(f"plant {plant.name!r}: no output {', '.join(missing)} "
                              f"(outputs: {', '.join(sorted(out_names)) or 'none'}); map it with --mapping")
        from cosim.vessel.sea.plants import environment_start_values
        variables = getattr(plant, "variable_names", lambda: ())() if hasattr(plant, "set_parameters") else ()
        env = environment_start_values(variables, scenario.environment, plant_label or plant.name)
        if hasattr(plant, "set_parameters"):
            init = {INITIAL_PARAMETERS[k]: v for k, v in scenario.initial.items()
                    if INITIAL_PARAMETERS[k] in variables}
            plant.set_parameters({**init, **env, **(plant_parameters or {})})
        m.add(plant)
        self.allocation: ThrustAllocation | None = None
        commands: list[str] = []
        if allocation is not None:
            # a library vessel's allocation: its command outputs name the plant's inputs
            commands = list(allocation.commands)
            lacking = [n for n in commands if n not in in_names]
            if lacking:
                raise ConfigError(f"plant {plant.name!r}: the allocation commands {', '.join(lacking)}, which the plant "
                                  f"lacks (inputs: {', '.join(sorted(in_names)) or 'none'})")
            self.allocation = m.add(allocation)
        elif set(TAU) & in_names and not set(THRUSTER_INPUTS) <= in_names:
            force_inputs = [n for n in TAU if n in in_names]
        elif set(THRUSTER_INPUTS) <= in_names:
            params = getattr(plant, "parameters", {}) or {}
            self.allocation = m.add(ThrustAllocation.for_layout(layout_from(params), T=scenario.step))
            commands = list(THRUSTER_INPUTS)
        else:
            raise ConfigError(f"plant {plant.name!r}: needs inputs tau_X tau_Y tau_N or n_port n_stbd n_bow "
                              f"(inputs: {', '.join(sorted(in_names)) or 'none'}); map it with --mapping")
        self.feedback = loop_feedback(plant, self.allocation)
        self.configure_controller(controller)
        m.add(controller)
        self._give_model(controller)
        m.add(self._reference_source(scenario))
        m.connect_all("ref", controller.name, [p.name for p in m.slave("ref").outputs])
        # an observed plant's controllers read the observer's estimates (docs/observer.md)
        m.connect_all(plant.name, controller.name, dict(zip(NU_HAT, NU)) if isinstance(plant, ObservedPlant) else NU)
        if self.allocation is not None:
            m.connect_all(controller.name, self.allocation.name, TAU)
            m.connect_all(self.allocation.name, plant.name, commands)
        else:
            m.connect_all(controller.name, plant.name, force_inputs)
        self._connect_feedback(controller)
        self.disturbance = None
        # a disturbance source only where there is a disturbance (it costs a copy per step), unless
        # asked for one (Monte Carlo adds random disturbances to scenarios that have none)
        if scenario.has_disturbance if disturbance_source is None else disturbance_source:
            names = CHANNEL_INPUTS[scenario.disturbance_channel]
            lacking = [n for n in names if n not in in_names]
            if lacking:
                raise ConfigError(f"{scenario.source}: disturbance channel {scenario.disturbance_channel!r} "
                                  f"needs plant inputs {', '.join(lacking)}, which plant {plant.name!r} lacks")
            self.disturbance = m.add(TableSource("dist", scenario.disturbance_samples(), scenario.step))
            m.connect_all("dist", plant.name, names)
        self._limits = {f"{plant.name}.{k}": v for k, v in NU_BOUNDS.items()}

    @staticmethod
    def _reference_source(scenario: Scenario) -> TableSource:
        samples = scenario.reference_samples()          # length N + 2: k = 0..N+1
        signals: dict[str, np.ndarray] = {}
        for n in REFERENCE_NAMES:
            signals[n] = samples[n][:-1]
        for n in REFERENCE_NAMES:
            signals[f"{n}_next"] = samples[n][1:]
        units = {"u_d": "m/s", "v_d": "m/s", "r_d": "rad/s"}
        units.update({f"{k}_next": v for k, v in units.items()})
        return TableSource("ref", signals, scenario.step, units)

    def set_controller(self, controller: Slave) -> None:
        """Swap the controller (same name and ports), keeping the loaded plant."""
        self.configure_controller(controller)
        self.controller = self.master.replace(controller)
        self._give_model(controller)

    def configure_controller(self, controller: Slave) -> None:
        """Give a sliding-mode controller what this plant offers: the TDE's input, the anti-windup,
        the free DOFs (docs/controllers.md); other slaves are left as they are."""
        configure = getattr(controller, "configure", None)
        if configure is None:
            return
        fb = self.feedback
        choice = getattr(controller, "tde_input_option", None)
        if choice == "delivered" and fb.delivered is None:
            raise ConfigError(f"--tde-input delivered: plant {self.plant.name!r} reports no delivered force "
                              f"({' '.join(TAU_DELIVERED)}) and has no thrust allocation; use --tde-input commanded")
        tde_input = choice or ("delivered" if fb.delivered is not None else "commanded")
        delivered = tde_input == "delivered"
        configure(tde_input, delivered_mean=delivered and fb.delivered_mean,
                  anti_windup=delivered and fb.allocated is not None, free_dofs=fb.free_dofs)

    def _connect_feedback(self, controller: Slave) -> None:
        fb, m = self.feedback, self.master
        if getattr(controller, "tde_input", "commanded") == "delivered":
            if fb.delivered is None:       # _configure refuses the option on such a plant
                raise ConfigError(f"controller {controller.name!r} takes the delivered force, which plant "
                                  f"{self.plant.name!r} does not report")
            m.connect_all(fb.delivered, controller.name, dict(zip(fb.delivered_ports, TAU_DELIVERED)))
        if getattr(controller, "anti_windup", False):
            if fb.allocated is None:
                raise ConfigError(f"controller {controller.name!r} has the anti-windup, which needs an allocation "
                                  f"before plant {self.plant.name!r}")
            m.connect_all(fb.allocated, controller.name, TAU_ALLOCATED)

    def _give_model(self, controller: Slave) -> None:
        """A plant whose velocities come from an observer runs it on the controller's design model."""
        model = getattr(controller, "model", None)
        if model is not None and hasattr(self.plant, "use_design_model"):
            self.plant.use_design_model(model.M_hat, model.D_hat, model.T)

    def simulate(self):
        """Run the master; returns the SimulationResult (raises DivergenceError)."""
        return self.master.run(self.scenario.duration, limits=self._limits)

    def run(self, **labels) -> RunResult:
        """Run once and compute the metrics (a diverged run is reported, not raised)."""
        meta = self.result_meta(self.controller, labels)
        try:
            sim = self.simulate()
        except DivergenceError as err:
            series = self._series(err.partial)
            return RunResult(series=series, metrics=None, diverged=True, diverged_at=err.time,
                             message=str(err), **meta)
        except FMUError as err:
            if interrupt.requested():
                # an FMU written in Python received the Ctrl-C inside its own code and returned
                # Fatal: the user asked to stop, not for the next run
                self.plant.terminate()
                raise KeyboardInterrupt from None
            return self.failed_result(err, meta)
        series = self._series(sim)
        if sim.terminated is not None:
            # the plant FMU ended the simulation before the scenario's end: the series stops
            # there, and metrics over the scenario's N samples do not exist
            return RunResult(series=series, metrics=None, failed=True, message=sim.message,
                             diverged_at=sim.terminated.time, **meta)
        return RunResult(series=series, metrics=self._metrics(series), **meta)

    def result_meta(self, controller: Slave, labels: Mapping[str, Any]) -> dict[str, Any]:
        """What a :class:`RunResult` of ``controller`` says besides its results: scenario, plant and
        controller labels (``labels`` may name them: ``plant=``, ``controller=``), options, labels."""
        labels = dict(labels)
        opts = getattr(controller, "options", {}) or {}
        return dict(scenario=self.scenario.name, plant=labels.pop("plant", self.plant.name),
                    controller=labels.pop("controller", getattr(controller, "label", controller.name)),
                    reference=opts.get("reference", ""), nominal=opts.get("nominal", ""),
                    tde_order=opts.get("tde_order", 0), labels=labels, tde_input=opts.get("tde_input", ""),
                    free_dofs=" ".join(getattr(controller, "free_dofs", ())))

    def failed_result(self, err: FMUError, meta: Mapping[str, Any]) -> RunResult:
        """The result of a run whose plant refused a step (``err``) without a visible divergence
        first (e.g. an external FMU's own error), with the FMU's message. The instance may be
        unusable now: it is freed, so that the next run instantiates a fresh one (after Fatal, in
        a worker process)."""
        self.plant.terminate()
        message = str(err)
        if err.fatal and not getattr(self.plant, "isolated", False):
            message += self._isolate_plant()
        return RunResult(series=pd.DataFrame(), metrics=None, failed=True, message=message,
                         diverged_at=err.time, **meta)

    #: builds the same plant in a worker process (set by :func:`build_loop`), for after a Fatal
    reopen_isolated: Callable[[], Slave] | None = None

    def _isolate_plant(self) -> str:
        """After Fatal from an in-process FMU: the next runs get a fresh copy in a worker process.

        Returns what to add to the failed run's message. The FMI standard allows no further call
        on an FMU that returned Fatal (in this process: see cosim.fmi.instance.FATAL_FMUS), but a
        worker process loads a new one.
        """
        if self.reopen_isolated is None:
            return "; it is not used again in this process (run it with out_of_process = true)"
        old = self.plant
        new = self.reopen_isolated()
        if isinstance(old, ObservedPlant):
            new = old.rewrap(new)
        try:
            params = dict(getattr(old, "parameters", {}) or {})
            if params and hasattr(new, "set_parameters"):
                new.set_parameters(params)
            self.plant = self.master.replace(new)
        except BaseException:
            new.terminate()
            raise
        return "; the next runs use a fresh copy of the FMU in a worker process"

    def _series(self, sim) -> pd.DataFrame:
        return loop_series(sim.data, self.plant.name, self.controller.name, self.allocation)

    def _metrics(self, series: pd.DataFrame) -> Metrics:
        return series_metrics(series, self.scenario.n_steps, self.scenario.step)

    def close(self) -> None:
        self.master.terminate()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def loop_series(d: pd.DataFrame, p: str, c: str, allocation: ThrustAllocation | None) -> pd.DataFrame:
    """A run's series (:class:`RunResult`) from its master record ``d`` (columns ``slave.port``,
    feedthrough outputs shifted), the plant slave ``p``, the controller ``c`` and the allocation."""
    cols: dict[str, np.ndarray] = {}
    for n in REFERENCE_NAMES:
        cols[n] = d[f"ref.{n}"].to_numpy()
    for n in NU + ETA + ETA_MEASURED + NU_HAT + ETA_LF:   # measured pose beside the truth; estimates
        key = f"{p}.{n}"
        if key in d:
            cols[n] = d[key].to_numpy()
    for n in TAU:
        cols[n] = d[f"{c}.{n}"].to_numpy()
    for dof, ref in zip(NU, REFERENCE_NAMES):
        cols[f"e_{dof}"] = cols[ref] - cols[dof]
    if allocation is not None:
        a = allocation
        for port in a.outputs:
            cols[port.name] = d[f"{a.name}.{port.name}"].to_numpy()
        # what the law asked of each thruster before the limits, over its limit
        tau = np.column_stack([cols[n] for n in TAU])
        cols[THRUST_DEMAND] = a.demand(tau)
        # the thrust of command n_<name> is the plant's output T_<name> (F3: T_port T_stbd T_bow)
        thrusts = [f"T_{name[2:]}" for name in a.commands if name.startswith("n_")]
        if thrusts and all(f"{p}.{n}" in d for n in thrusts):
            T = np.column_stack([d[f"{p}.{n}"].to_numpy() for n in thrusts])
            for n in thrusts:
                cols[n] = d[f"{p}.{n}"].to_numpy()
            if all(f"{p}.{n}" in d for n in TAU_DELIVERED):
                for n in TAU_DELIVERED:       # the plant's own B_thr T
                    cols[n] = d[f"{p}.{n}"].to_numpy()
            else:
                for n, col in zip(TAU_DELIVERED, (T @ a.B.T).T):
                    cols[n] = col
    elif f"{p}.saturated" in d:
        # a mapped plant with [[thrusters]] allocates itself and says when a thruster is at its limit
        cols["saturated"] = d[f"{p}.saturated"].to_numpy()
    return pd.DataFrame(cols, index=d.index)


def series_metrics(series: pd.DataFrame, n_steps: int, step: float) -> Metrics:
    """The run metrics of a :class:`RunResult`-style series (columns ``e_u e_v e_r tau_X tau_Y
    tau_N``, optionally ``saturated`` and the thrust demand) over its first ``n_steps`` samples of
    ``step`` s."""
    e = series[["e_u", "e_v", "e_r"]].to_numpy()[:n_steps]
    tau = series[list(TAU)].to_numpy()[:n_steps]
    sat = series["saturated"].to_numpy()[:n_steps] > 0.5 if "saturated" in series else None
    demand = series[THRUST_DEMAND].to_numpy()[:n_steps] if THRUST_DEMAND in series else None
    return compute_metrics(e, tau, step, saturated=sat, thrust_demand=demand)


def build_loop(scenario: str | Path | Scenario, plant: str | Path = "nonlinear", controller: Any = "ga-dsta", *,
               reference: str | None = None, nominal: str | None = None, tde_order: int | None = None,
               tde_input: str | None = None, fmi_version: int = 2, mapping: str | Path | None = None,
               plant_parameters: Mapping[str, float] | None = None, method: str = "gauss-seidel",
               design_parameters: VesselParameters | None = None, design: Any = None,
               disturbance_source: bool | None = None, observer: str | ObserverSettings | None = None,
               wave_period: float | None = None) -> ClosedLoop:
    """Build a :class:`ClosedLoop` from names: the Python API's one-liner.

    ``design`` is a design file or a :class:`~cosim.vessel.nominal.NominalModel` (the
    controllers' M_hat, D_hat, docs/design_models.md), instead of a built-in ``nominal``.
    ``observer`` (``"none"``, ``"pose"``, ``"waves"`` or an ObserverSettings) and ``wave_period``
    (Tp, s) override the scenario's ``[observer]`` (docs/observer.md). On a
    library vessel (``plant="supply:actuated"``) the built-in ``nominal`` options are that
    vessel's (default ``full``: its M and D, docs/vessels.md) and a thruster-driven plant gets the
    vessel's allocation.

    >>> from cosim import build_loop
    >>> result = build_loop("paper_s1", "nonlinear", "ga-dsta").run()
    >>> result.metrics.u_rmse
    """
    from cosim.vessel.library import library_plant
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    lib = library_plant(plant)
    # a library vessel's built-in design models (--nominal full ...) are its own M and D
    source = lib.vessel if lib is not None and design_parameters is None else design_parameters
    ctrl = make_labelled_controller(controller, sc.step, params=source, nominal=nominal,
                                    tde_order=tde_order, reference=reference, design=design, tde_input=tde_input)
    pl = make_plant(plant, fmi_version=fmi_version, mapping=mapping)
    if not getattr(pl, "isolated", False):
        loop_reopen: Callable[[], Slave] | None = functools.partial(
            make_plant, plant, fmi_version=fmi_version, mapping=mapping, isolated=True)
    else:
        loop_reopen = None
    loop = ClosedLoop(pl, ctrl, sc, method=method, plant_parameters=plant_parameters,
                      disturbance_source=disturbance_source, plant_label=plant_label(plant),
                      allocation=lib.vessel.allocation() if lib is not None and lib.thruster_driven else None,
                      observer=observer_option(observer, sc.observer, wave_period))
    loop.plant_label = plant_label(plant)
    loop.reopen_isolated = loop_reopen
    return loop


def make_labelled_controller(spec, T: float, **options) -> SlidingModeController:
    """``controllers.make_controller(spec, T=T, name="ctrl", ...)`` labelled for the metrics rows."""
    from controllers import make_controller
    ctrl = make_controller(spec, T=T, name="ctrl", **options)
    ctrl.label = controller_label(spec)
    return ctrl


def run_closed_loop(scenario, plant="nonlinear", controller="ga-dsta", **kw) -> RunResult:
    """Build, run once and close: ``run_closed_loop("paper_s1", "nonlinear", "dsta")``."""
    loop = build_loop(scenario, plant, controller, **kw)
    try:
        return loop.run(plant=plant_label(plant))
    finally:
        loop.close()


def run_controllers(scenario, plant="nonlinear", controllers=("ga-dsta", "dsta", "dsmr"), *,
                    reference: str | None = None, nominal: str | None = None, tde_order: int | None = None,
                    tde_input: str | None = None, fmi_version: int = 2, mapping=None, plant_parameters=None,
                    method: str = "gauss-seidel", design: Any = None,
                    labels: list[str] | None = None, observer: str | ObserverSettings | None = None,
                    wave_period: float | None = None) -> list[RunResult]:
    """Run several controllers on one plant and scenario, loading the FMU once.

    ``controllers`` are preset names, gains-file paths or gains objects; ``design`` a design
    file or NominalModel for all of them (see :func:`build_loop`); ``labels`` (one per
    controller) name them in the results instead of :func:`controller_label`; ``observer`` and
    ``wave_period`` as in :func:`build_loop`.
    """
    specs = list(controllers)
    if not specs:
        raise ConfigError("no controller given")
    if labels is not None and len(labels) != len(specs):
        raise ConfigError(f"{len(labels)} labels for {len(specs)} controllers")
    if isinstance(design, (str, Path)):
        from cosim.vessel.nominal import load_design
        design = load_design(design)
    options = dict(nominal=nominal, tde_order=tde_order, reference=reference, design=design, tde_input=tde_input)
    loop = build_loop(scenario, plant, specs[0], fmi_version=fmi_version, mapping=mapping,
                      plant_parameters=plant_parameters, method=method, observer=observer,
                      wave_period=wave_period, **options)
    from cosim.vessel.library import design_source
    options["params"] = design_source(plant)      # a library vessel's built-in design models
    results = []
    try:
        for i, spec in enumerate(specs):
            if i:
                loop.set_controller(make_labelled_controller(spec, loop.scenario.step, **options))
            named = {"controller": labels[i]} if labels is not None else {}
            results.append(loop.run(plant=loop.plant_label, **named))
    finally:
        loop.close()
    return results


def controller_label(spec) -> str:
    """A short name for a controller spec: preset name, gains-file stem, or the law name."""
    if isinstance(spec, (str, Path)):
        s = str(spec)
        return Path(s).stem if s.endswith(".toml") else s
    return type(spec).__name__.replace("Gains", "").lower()
