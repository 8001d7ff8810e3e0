"""Identification of a plant's design model (M_hat, D_hat) through the plant interface the controllers see.

>>> from cosim.vessel.identification import identify_plant
>>> result = identify_plant("vessel.fmu", mapping="vessel.toml", points=[(0, 0, 0), (2, 0, 0)])
>>> result.points[0].nominal.M          # M_hat at rest, kg / kg m / kg m^2

The plant is opened as every command opens it (:func:`cosim.vessel.plants.open_plant`: our FMUs,
or an external FMU through its mapping), stepped through :class:`~.rig.PlantRig` with a
generalised force, excited by the experiment of :mod:`~.experiment` at each operating point, and
fitted by :mod:`~.fit`. Nothing needs the FMU's state to be saved or restored. The study that
writes ``design.toml``, the report and the figure is :mod:`cosim.studies.designs.identify`.
"""
from __future__ import annotations

import math
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cosim.core.errors import ConfigError
from cosim.vessel.identification.excitation import MultisineDesign
from cosim.vessel.identification.experiment import (
    DOF_NAMES,
    EXPERIMENTS,
    IdentificationError,
    IdentificationSettings,
    PointExperiment,
    run_point,
)
from cosim.vessel.identification.long import LongSettings
from cosim.vessel.identification.rig import PlantRig
from cosim.vessel.nominal import NominalModel
from cosim.vessel.sea.environment import Environment

__all__ = ["DOF_NAMES", "EXPERIMENTS", "IdentificationError", "IdentificationSettings", "IdentifiedPoint",
           "Identification", "LongSettings", "MultisineDesign", "identify_plant"]


@dataclass
class IdentifiedPoint:
    """The model at one operating point, with its fit quality on held-out data."""

    experiment: PointExperiment
    quality: dict[str, Any]
    nominal: NominalModel

    @property
    def nu0(self) -> np.ndarray:
        return self.experiment.nu0


@dataclass
class Identification:
    """What :func:`identify_plant` found: one :class:`IdentifiedPoint` per operating point."""

    plant: str
    mapping: str | None
    T: float
    points: list[IdentifiedPoint]
    settings: IdentificationSettings
    seconds: float
    pose_only: bool
    steps: int = 0                   #: plant steps taken by the experiments (all points)
    notes: list[str] = field(default_factory=list)

    @property
    def nominal(self) -> NominalModel:
        """The design model of the first operating point (``design.toml``)."""
        return self.points[0].nominal


def _check_points(points: Sequence[Sequence[float]]) -> list[tuple[float, float, float]]:
    out = []
    for p in points:
        p = tuple(float(x) for x in p)
        if len(p) != 3 or not all(math.isfinite(x) for x in p):
            raise ConfigError(f"operating point {p!r}: expected three finite numbers u0, v0, r0 (m/s, m/s, rad/s)")
        out.append(p)
    if not out:
        raise ConfigError("identify: give at least one operating point")
    return out


def identify_plant(plant: str | os.PathLike, *, mapping: str | os.PathLike | None = None,
                   points: Sequence[Sequence[float]] = ((0.0, 0.0, 0.0),), fmi_version: int = 2,
                   settings: IdentificationSettings | None = None, label: str = "identified",
                   environment: Environment | None = None, pose_only: bool = False) -> Identification:
    """Identify (M_hat, D_hat) of ``plant`` at each operating point (see the module doc).

    Parameters
    ----------
    plant : fidelity name or FMU path
    mapping : plant mapping TOML, optional (an external FMU)
    points : operating points (u0 m/s, v0 m/s, r0 rad/s); the first one gives :attr:`Identification.nominal`
    settings : IdentificationSettings, optional
    label : the label of the identified design models (the ``nominal`` column of results)
    environment : Environment, optional
        The sea the experiments run in (docs/sea.md; default calm): a library vessel takes all of
        it, the paper's F3 the current, other plants none (a ConfigError unless calm).
    pose_only : bool
        Fit from the pose alone, never the plant's velocity outputs: a library vessel's measured
        pose ``x_meas y_meas psi_meas`` (its sensors' noise, bias and drift), else ``x y psi``
        (a mapping with ``[velocity]`` is pose-only anyway).

    Raises
    ------
    IdentificationError
        A DOF that does not respond, an experiment that diverges (one line: DOF, amplitude, time).
    ConfigError, FMUError
        A bad plant, mapping or operating point; an FMU that fails.
    """
    from threadpoolctl import threadpool_limits

    from cosim.vessel.plants import open_plant
    settings = settings or IdentificationSettings()
    pts = _check_points(points)
    t0 = time.perf_counter()
    name = Path(str(plant)).name if str(plant).endswith(".fmu") else str(plant)
    from cosim.vessel.library import library_plant
    slave = open_plant(plant, fmi_version=fmi_version, mapping=mapping)
    if environment is not None:
        from cosim.vessel.sea.plants import environment_start_values
        try:
            variables = slave.variable_names() if hasattr(slave, "set_parameters") else ()
            values = environment_start_values(variables, environment, name)
            if values:
                slave.set_parameters(values)
        except BaseException:
            slave.terminate()
            raise
    lib = library_plant(plant)
    # a library vessel driven through its thrusters: the allocation the closed loop inserts
    alloc = lib.vessel.allocation() if lib is not None and lib.thruster_driven else None
    # every matrix here is tiny (3x3 to 1000x30): BLAS threads would only contend (see pyproject)
    with threadpool_limits(limits=1, user_api="blas"):
        return _identify(slave, name, mapping, pts, settings, label, t0, alloc, pose_only)


def _identify(slave, name, mapping, pts, settings, label, t0, alloc=None, pose_only=False) -> Identification:
    results: list[IdentifiedPoint] = []
    steps = 0
    try:
        rig = PlantRig(slave, settings.T, name, allocation=alloc, pose_only=pose_only)
        if rig.pose_only and not rig.has_pose:
            raise ConfigError(f"plant {name!r}: its velocities are estimated, but it has no pose x y psi to fit from")
        for nu0 in pts:
            rig.start()
            where = f"identify {name} at nu0 = ({nu0[0]:g}, {nu0[1]:g}, {nu0[2]:g})"
            exp = run_point(rig, nu0, settings, where)
            steps += rig.k
            quality = dict(exp.quality)
            quality["cond"] = exp.fit.cond
            quality["actuator_tc"] = exp.fit.actuator_tc
            quality["linearity"] = exp.linearity
            prov = _provenance(name, mapping, nu0, exp, quality, settings)
            desc = f"identified from {name}" + (f" through {Path(str(mapping)).name}" if mapping else "") + \
                   f" at nu0 = ({nu0[0]:g} m/s, {nu0[1]:g} m/s, {nu0[2]:g} rad/s)"
            # the actuator lag the fit chose (0: none found) goes with the pair: the analyses use it
            tc = float(exp.fit.actuator_tc)
            nominal = NominalModel(_t(exp.M), _t(exp.D), label, where, None, desc, tuple(sorted(prov.items())),
                                   (tc, tc, tc) if tc > 0 else None)
            results.append(IdentifiedPoint(exp, quality, nominal))
    finally:
        slave.terminate()
    return Identification(name, str(mapping) if mapping else None, settings.T, results, settings,
                          time.perf_counter() - t0, rig.pose_only, steps)


def _t(a: np.ndarray):
    return tuple(tuple(float(x) for x in row) for row in a)


def _provenance(name, mapping, nu0, exp: PointExperiment, q, settings) -> dict[str, Any]:
    r = lambda x: [float(f"{v:.6g}") for v in np.asarray(x).ravel()]  # noqa: E731
    return {
        "tool": "vessel-cosim identify", "plant": name, "mapping": str(mapping) if mapping else "",
        "nu0": list(nu0), "T": settings.T, "f0": r(exp.f0),
        "excitation_rms": r(exp.force_rms), "response_rms": r(exp.velocity_rms),
        "one_step_rel": r(q["one_step_rel"]), "free_run_rel": r(q["free_run_rel"]),
        "free_run_window": float(q["window"]), "cond": float(exp.fit.cond), "linearity": float(exp.linearity),
        "actuator_tc": float(exp.fit.actuator_tc), "experiment": exp.design,
        **({"explained": r(q["explained"]), "cutoff": float(exp.long.design["cutoff"]),
            "period": float(exp.long.design["period"])} if exp.long is not None else {}),
    }
