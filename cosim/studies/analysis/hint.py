"""A hint before a doomed run: is the linear TDE loop stable on this plant with this design model?

Before ``run``, ``tune`` and ``compare`` start, :func:`stability_hint` computes the spectral
radius of the linear closed loop (:mod:`cosim.studies.analysis.closed_loop`) of each controller
with the chosen design model and TDE order on the plant at rest; when it is >= 1 the run will
diverge, and the hint says so, with the radius and the options that are stable there.

The plant's linear model: our FMUs (and any FMU with the plant interface) are linearised
(:func:`~cosim.studies.analysis.linearize.linearize_plant`: the CS one-step map, F3 with its
motor lag); a mapped external FMU is represented by its identified model (the ZOH of the
identified M_hat nu_dot + D_hat nu = tau, from ``OUT/identified/``) when it has been identified
(``--nominal identified``, ``identify``): the hint never runs an external FMU itself, since a
vendor's FMU may fail or end its process, and the run must meet it first. A mapping whose
velocities are estimated from the pose brings its estimator into the loop (the observer on the
controllers' design model, or the difference of the pose), so the hint covers it too.
"""
from __future__ import annotations

import logging
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal, overload

import numpy as np

from cosim.studies.analysis.overflow import gains_of
from cosim.vessel.names import NOMINAL_OPTIONS, NU

if TYPE_CHECKING:
    import control as ct

    from cosim.studies.analysis.closed_loop import LoopPlant

# python-control (and the analyses built on it) is imported where a loop is analysed: a run of an
# external FMU that has not been identified yet gets no hint, and should not wait ~1.5 s for it

__all__ = ["Hint", "hint_before_running", "pair_system", "plant_model", "stability_hint", "warn"]

LOG = logging.getLogger("cosim.studies.hint")
TDE_ORDERS = (0, 1, 2)


@dataclass
class Hint:
    """What :func:`stability_hint` found (radii of the linear loop at rest)."""

    plant: str
    chosen: str                                   #: the chosen design model and TDE order, in words
    radii: dict[str, float]                       #: controller -> spectral radius
    source: str                                   #: where the plant's linear model came from
    alternatives: list[tuple[str, float]] = field(default_factory=list)   #: stable options, best first

    @property
    def unstable(self) -> dict[str, float]:
        return {c: r for c, r in self.radii.items() if r >= 1.0}

    def text(self) -> str:
        bad = ", ".join(f"{c} (spectral radius {r:.3g})" for c, r in self.unstable.items())
        head = (f"{self.plant}: the linear loop at rest ({self.source}) is unstable with {self.chosen} for {bad}: "
                "expect these runs to diverge")
        if self.alternatives:
            alts = "; ".join(f"{o} (worst radius {r:.3g})" for o, r in self.alternatives[:4])
            return f"{head}. Stable here: {alts}"
        return f"{head}. No built-in option is stable here; try --nominal identified or --nominal robust"


def _estimator(mapping, observer=None, sea=None) -> Callable[[Any], ct.StateSpace] | None:
    """The velocity estimate the controllers read as a factory ``model -> StateSpace``, or None: the
    closed loop's ``observer`` (an ObserverSettings) if active, else the mapping's. A wave model
    whose peak period comes from the scenario's sea (``sea``) is included only when it is known. The
    aided INS is not (its input is the vessel's acceleration, not the force: the loop is analysed with
    the velocities it estimates taken as measured)."""
    from cosim.vessel.observer import PoseObserver, backward_difference_lti, filtered_difference_lti
    from cosim.vessel.observer.settings import observer_tuning
    if observer is not None and observer.kind == "ins":
        return None
    if observer is not None and observer.active:
        return lambda model: PoseObserver(model.M_hat, model.D_hat, model.T, observer.tuning(sea),
                                          observer.wave_model(sea, model.T)).lti()
    if mapping is None:
        return None
    from cosim.vessel.mapping import PlantMapping, load_mapping
    m = mapping if isinstance(mapping, PlantMapping) else load_mapping(mapping)
    if m.velocity == "observer":
        tuning = observer_tuning(dict(m.observer), sea)
        w = m.waves if m.waves is not None and (m.waves.Tp is not None or sea is not None) else None
        return lambda model: PoseObserver(model.M_hat, model.D_hat, model.T, tuning,
                                          None if w is None else w.model(sea, model.T)).lti()
    if m.velocity == "backward":
        return lambda model: backward_difference_lti(model.T)
    if m.velocity == "filtered":
        return lambda model: filtered_difference_lti(model.T, m.time_constant)
    return None


@overload
def plant_model(plant: str | os.PathLike, *, mapping=None, T: float = 0.01, fmi_version: int = 2,
                out: str | os.PathLike | None = None, identify: Literal[True] = True, observer=None,
                sea=None) -> tuple[LoopPlant, str]: ...
@overload
def plant_model(plant: str | os.PathLike, *, mapping=None, T: float = 0.01, fmi_version: int = 2,
                out: str | os.PathLike | None = None, identify: bool, observer=None,
                sea=None) -> tuple[LoopPlant, str] | None: ...
def plant_model(plant: str | os.PathLike, *, mapping=None, T: float = 0.01, fmi_version: int = 2,
                out: str | os.PathLike | None = None, identify: bool = True, observer=None,
                sea=None) -> tuple[LoopPlant, str] | None:
    """(the plant at rest as a :class:`~cosim.studies.analysis.closed_loop.LoopPlant`, where its
    model came from).

    A mapped plant is its identified model (identified now if ``identify``, else only if cached;
    None when not), with the identification's actuator lag; it offers the TDE the force its
    thrusters deliver (mapped ``delivered_*`` outputs: a plant output) or its allocation's (held)."""
    if mapping is None:
        from cosim.studies.analysis.closed_loop import LoopPlant
        from cosim.studies.analysis.linearize import linearize_plant
        lin = linearize_plant(plant, (0.0, 0.0, 0.0), T=T, fmi_version=fmi_version)
        thrusters = lin.T_motor is not None
        return LoopPlant(lin.lag_free_system(), lin.actuator_time_constants, "mean" if thrusters else None,
                         _estimator(None, observer, sea)), "linearised"
    from cosim.studies.designs.identified import identified_design
    d = identified_design(plant, out if out is not None else ".", mapping=mapping, fmi_version=fmi_version, T=T,
                          cached_only=not identify)
    if d is None:
        return None
    from cosim.studies.analysis.closed_loop import LoopPlant
    from cosim.vessel.mapping import PlantMapping, load_mapping
    m = mapping if isinstance(mapping, PlantMapping) else load_mapping(mapping)
    delivered = None
    if m.thrusters:
        delivered = "mean" if all(t.delivered for t in m.thrusters) else "held"
    est = _estimator(m, observer, sea)
    P = pair_system(d.M, d.D, T)
    return LoopPlant(P, d.actuator_time_constant, delivered, est), "its identified model"


def pair_system(M, D, T: float) -> ct.StateSpace:
    """M nu_dot + D nu = tau (SI, FRD) sampled with a held tau (ZOH, ``T`` s) as the analyses'
    plant: inputs ``u_p[i]``, outputs ``v[i]``."""
    import control as ct

    from cosim.studies.analysis.linearize import signal_names
    M, D = np.asarray(M, float), np.asarray(D, float)
    dz = ct.c2d(ct.ss(-np.linalg.solve(M, D), np.linalg.inv(M), np.eye(3), 0), T, "zoh")
    return ct.ss(dz.A, dz.B, dz.C, dz.D, dt=T, inputs=signal_names("u_p"), outputs=signal_names("v"),
                 states=list(NU), name="plant")


def _worst(P: LoopPlant, gains_list: Sequence[Any], model, tde: int, tde_input: str | None, actuator,
           filters: Sequence[Any] | None = None) -> float | None:
    fs = filters or [None] * len(gains_list)
    radii = [P.radius(g, model, tde, tde_input, actuator, f) for g, f in zip(gains_list, fs)]
    known = [r for r in radii if r is not None]
    return max(known) if len(known) == len(radii) else None


def stability_hint(plant: str | os.PathLike, controllers: Sequence[Any], *, nominal: str | None = None,
                   design=None, tde_order: int | None = None, tde_input: str | None = None, mapping=None,
                   T: float = 0.01, fmi_version: int = 2, out: str | os.PathLike | None = None,
                   label: str | None = None, observer=None, sea=None) -> Hint | None:
    """The hint of the module doc for ``controllers`` (presets, gains files, gains objects), or None
    when every loop is stable (or the case is not modelled: a pose estimator with thrusters).

    The loop is the one the run will have: the TDE fed what ``tde_input`` (default: the plant's,
    docs/controllers.md) says, the plant's own actuator lag, else the design model's
    ``actuator_time_constant``. ``observer`` (ObserverSettings) is the closed loop's observer option
    and ``sea`` (SeaState) the scenario's waves (docs/observer.md)."""
    from controllers import DesignModel, make_controller
    from cosim.core.errors import ConfigError
    from cosim.vessel.library import design_source
    designs_of = design_source(plant)    # a library vessel's built-in design models are its own
    if nominal == "identified":
        from cosim.studies.designs.identified import identified_design
        nominal, design = None, identified_design(plant, out if out is not None else ".", mapping=mapping,
                                                  fmi_version=fmi_version, T=T)
    ctrls = [make_controller(c, T=T, nominal=nominal, design=design, tde_order=tde_order, tde_input=tde_input,
                             params=designs_of)
             for c in controllers]
    names = [c if isinstance(c, str) else getattr(c, "law", "controller") for c in controllers]
    model_of = plant_model(plant, mapping=mapping, T=T, fmi_version=fmi_version, out=out, identify=False,
                           observer=observer, sea=sea)
    if model_of is None:
        LOG.debug(f"no stability hint for {plant}: not identified yet (--nominal identified or identify would)")
        return None
    P, source = model_of
    radii = {}
    for n, c in zip(names, ctrls):
        act = c.design.actuator_time_constant if c.design is not None else None
        with gains_of(n):
            r = P.radius(c.gains, c.model, c.tde_order, c.tde_input_option, act, c.tde_filter)
        if r is None:
            LOG.debug(f"no stability hint for {plant}: its velocities come from the pose and its TDE takes the "
                      "delivered force, a loop the linear analysis does not model")
            return None
        radii[n] = r
    from cosim.loop.closed_loop import plant_label
    lab = label or (os.path.basename(str(plant)) if str(plant).endswith(".fmu") else plant_label(plant))
    first = ctrls[0]
    chosen = (f"design model '{first.nominal}', TDE order {first.tde_order} and the "
              f"{P.tde_input(first.tde_input_option)} force in the TDE")
    hint = Hint(lab, chosen, radii, source)
    if not hint.unstable:
        return None
    gains = [c.gains for c in ctrls]
    filters = [c.tde_filter for c in ctrls]
    options: list[tuple[str, Any]] = []
    for o in NOMINAL_OPTIONS:
        try:
            options.append((f"--nominal {o}", DesignModel.from_vessel(designs_of, T, o)))
        except ConfigError:               # a library vessel without this pair
            pass
    if mapping is not None:
        from cosim.studies.designs.identified import identified_design
        d = identified_design(plant, out if out is not None else ".", mapping=mapping, fmi_version=fmi_version, T=T,
                              cached_only=True)
        if d is not None:
            options.append(("--nominal identified", DesignModel.from_nominal(d, T)))
    inputs = ["commanded", "delivered"] if P.delivered else ["commanded"]
    alts = []
    for text, model in options:
        for tde in TDE_ORDERS:
            radii_of = {ti: _worst(P, gains, model, tde, ti, None, filters) for ti in inputs}
            same = len({None if r is None else round(r, 9) for r in radii_of.values()}) == 1
            for ti, r in radii_of.items():
                if r is not None and r < 1.0:
                    # the TDE's input named only where it changes the loop (an actuator lag)
                    alts.append((f"{text} --tde {tde}" + ("" if same else f" --tde-input {ti}"), r))
                if same:
                    break
    hint.alternatives = sorted(alts, key=lambda a: a[1])
    return hint


def warn(hint: Hint | None) -> Hint | None:
    """Log the hint as a warning (one line on stderr from the command line)."""
    if hint is not None:
        LOG.warning(hint.text())
    return hint


def hint_before_running(plant, controllers, **kw) -> Hint | None:
    """:func:`stability_hint` logged with :func:`warn`; a plant that cannot be linearised or
    identified gives no hint (the run itself will say what is wrong), only a debug message."""
    from cosim.core.errors import CosimError
    from cosim.studies.analysis.overflow import GainsTooLarge
    try:
        return warn(stability_hint(plant, controllers, **kw))
    except GainsTooLarge:
        raise           # the run's own arithmetic would overflow too: say so before it runs
    except CosimError as e:
        LOG.debug(f"no stability hint for {plant}: {e}")
        return None
