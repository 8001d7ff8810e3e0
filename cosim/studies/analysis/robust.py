"""The robust design model: one (M_hat, D_hat) and TDE order for a set of plants (``--nominal robust``).

The TDE loop is nearly deadbeat, so a design model that fits one plant can make the loop unstable
on another (the paper's ``paper`` model on F1-F3, ``full`` with TDE order 2 on F0). This search
chooses the one design model, and the TDE order, that minimises the **worst closed-loop spectral
radius** over a set of plants and the controllers to be run, with the python-control analysis of
:mod:`cosim.studies.analysis.closed_loop` (its fast :func:`~.closed_loop.loop_radius`, which gives
the same radius).

The set of plants is given as their discrete linear models at rest (inputs ``u_p[i]``, outputs
``v[i]``): our fidelities linearised (F3 with its motor lag), the samples of a Monte Carlo
perturbation file, or identified models of external FMUs (:func:`plant_set`).

Search space: M_hat symmetric positive definite with the structure of a surface vessel (surge
decoupled; m11, m22, m33 > 0, the sway-yaw coupling m23 with |m23| < sqrt(m22 m33)), D_hat the same
structure (d11, d22, d33 > 0, d23 = d32 with |d23| < sqrt(d22 d33)): 8 parameters, in logarithms
(and tanh for the couplings). Nelder-Mead (``scipy.optimize``) from every plant's own model and the
built-in ones, for each TDE order 0, 1, 2. The worst radius is a maximum of spectral radii, a
non-smooth function: Nelder-Mead needs no gradient; several starts guard against its local minima.
Where no design model brings the worst radius below 1, none exists within this structure: the
result says so, with the minimal worst radius and the plant that limits it.
"""
from __future__ import annotations

import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cosim.studies.analysis.closed_loop import (
    LoopPlant,
    actuated_loop_matrix,
    actuated_radius,
    controller_matrices,
    loop_matrix,
    loop_radius,
)
from cosim.vessel.nominal import NominalModel, matrix3

__all__ = ["RobustResult", "robust_design", "plant_set", "worst_radius"]

TDE_ORDERS = (0, 1, 2)


def _pair_from(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    m11, m22, m33, d11, d22, d33 = np.exp(np.clip(theta[[0, 1, 2, 4, 5, 6]], -30, 30))
    m23 = math.tanh(theta[3]) * math.sqrt(m22 * m33)
    d23 = math.tanh(theta[7]) * math.sqrt(d22 * d33)
    M = np.array([[m11, 0, 0], [0, m22, m23], [0, m23, m33]])
    D = np.array([[d11, 0, 0], [0, d22, d23], [0, d23, d33]])
    return M, D


def _theta_from(M: np.ndarray, D: np.ndarray) -> np.ndarray:
    M = 0.5 * (M + M.T)
    D = 0.5 * (D + D.T)
    m = [max(M[i, i], 1e-9) for i in range(3)]
    d = [max(D[i, i], 1e-9) for i in range(3)]
    c_m = float(np.clip(M[1, 2] / math.sqrt(m[1] * m[2]), -0.999, 0.999))
    c_d = float(np.clip(D[1, 2] / math.sqrt(d[1] * d[2]), -0.999, 0.999))
    return np.array([math.log(m[0]), math.log(m[1]), math.log(m[2]), math.atanh(c_m),
                     math.log(d[0]), math.log(d[1]), math.log(d[2]), math.atanh(c_d)])


def _discrete(M: np.ndarray, D: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 7's (A, B) of a pair."""
    Minv = np.linalg.inv(M)
    return np.eye(3) - T * Minv @ D, T * Minv


def worst_radius(M: np.ndarray, D: np.ndarray, tde: int, plants: Mapping[str, Any], gains: Sequence[Any],
                 T: float, tde_input: str | None = None) -> tuple[float, str]:
    """(worst spectral radius over plants x gains, the plant where it is) for one design model.

    A plant is a discrete system (``u_p[i]`` -> ``v[i]``) or a :class:`LoopPlant` (its own actuator
    lag and delivered force: the TDE takes what ``tde_input`` says, default the plant's).

    Why batched: the search evaluates thousands of design models, each a dozen small loops, and
    numpy's per-call overhead of ``eigvals`` is a third of an 18 x 18 matrix's cost. The loop
    matrices are made as :func:`loop_radius` and :func:`actuated_radius` make them and their
    eigenvalues computed in one stacked call per shape (LAPACK on each matrix alone: the same
    radii to the bit); anything unusual (a matrix that is not finite, an error) goes the one-by-one
    way, which raises what it raises."""
    A, B = _discrete(M, D, T)
    try:
        mats: list[np.ndarray] = []
        labels: list[str] = []
        for label, actuated, system, ctrl, delivered in _loops(A, B, tde, plants, gains, T, tde_input):
            if actuated:
                mats.append(actuated_loop_matrix(system, ctrl, delivered))
            else:
                with np.errstate(over="ignore", invalid="ignore"):
                    mats.append(loop_matrix(system, ctrl))
            labels.append(label)
        radii = [0.0] * len(mats)
        for shape in {m.shape for m in mats}:
            idx = [i for i, m in enumerate(mats) if m.shape == shape]
            stack = np.stack([mats[i] for i in idx])
            if not np.all(np.isfinite(stack)):
                raise FloatingPointError
            for i, r in zip(idx, np.max(np.abs(np.linalg.eigvals(stack)), axis=1).tolist()):
                radii[i] = r
    except Exception:        # noqa: BLE001 - the one-by-one evaluation raises (or answers) as it always did
        labels, radii = [], []
        for label, actuated, system, ctrl, delivered in _loops(A, B, tde, plants, gains, T, tde_input):
            labels.append(label)
            radii.append(actuated_radius(system, ctrl, delivered) if actuated else loop_radius(system, ctrl))
    worst, where = -1.0, ""
    for r, label in zip(radii, labels):
        if r > worst:
            worst, where = r, label
    return worst, where


def _loops(A: np.ndarray, B: np.ndarray, tde: int, plants: Mapping[str, Any], gains: Sequence[Any], T: float,
           tde_input: str | None) -> Iterator[tuple[str, bool, Any, Any, bool]]:
    """The loops of :func:`worst_radius`, gains by plants: (plant label, whether the plant's actuator
    or delivered force is in the loop, the plant's system, the controller's matrices, whether the TDE
    takes the delivered force) for :func:`loop_matrix` / :func:`loop_radius` or
    :func:`actuated_loop_matrix` / :func:`actuated_radius`."""
    for g in gains:
        ctrl = controller_matrices(g, A, B, T, tde)
        for label, P in plants.items():
            if not isinstance(P, LoopPlant):
                yield label, False, P, ctrl, False
                continue
            ti = P.tde_input(tde_input)
            if ti == "commanded" and P.actuator is None:
                yield label, False, P.system, ctrl, False
            else:
                yield (label, True, P.actuated(P.actuator),
                       controller_matrices(g, A, B, T, tde, ti, P.delivered == "mean"), ti == "delivered")


@dataclass
class RobustResult:
    """The robust design: the model, its worst radius, and what limits it.

    Attributes
    ----------
    design : NominalModel
        Label ``robust``, with its TDE order (``tde_order``).
    worst : float
        Worst closed-loop spectral radius over the plants and controllers (< 1: every loop converges).
    limiting : str
        The plant where the worst radius is.
    per_plant : dict
        Worst radius per plant (over the controllers) with the design.
    per_order : dict
        TDE order -> (the best worst radius with it, its limiting plant).
    plants, controllers : the set searched over.
    """

    design: NominalModel
    worst: float
    limiting: str
    per_plant: dict[str, float]
    per_order: dict[int, tuple[float, str]]
    plants: list[str]
    controllers: list[str]
    evaluations: int = 0
    notes: list[str] = field(default_factory=list)

    @property
    def converges(self) -> bool:
        return self.worst < 1.0

    def summary(self) -> str:
        """One sentence: does one robust design converge on every plant, and what limits it."""
        where = ", ".join(self.plants)
        if self.converges:
            return (f"one design model converges on all of {where} with TDE order {self.design.tde_order}: "
                    f"worst spectral radius {self.worst:.4g} (on {self.limiting})")
        return (f"no design model of the searched structure makes every loop converge on all of {where}: the "
                f"minimal worst spectral radius is {self.worst:.4g} (TDE order {self.design.tde_order}), limited by "
                f"{self.limiting}")


Pair = tuple[np.ndarray, np.ndarray]


def robust_design(plants: Mapping[str, Any], gains: Sequence[Any], T: float, *, starts: Sequence[Pair] = (),
                  controllers: Sequence[str] = (), orders: Sequence[int] = TDE_ORDERS, maxfev: int = 600,
                  tde_input: str | None = None) -> RobustResult:
    """Search the design model and TDE order of the module doc.

    Parameters
    ----------
    plants : label -> discrete plant (``u_p[i]`` -> ``v[i]``, dt = T) or LoopPlant (with its actuators)
    gains : the controllers' gains (presets' or a gains file's)
    tde_input : the TDE's input on every plant (None: each plant's, docs/controllers.md)
    starts : (M, D) pairs to start from (each plant's own model, the built-in ones)
    controllers : their labels, for the result
    """
    from scipy.optimize import minimize
    if not plants:
        raise ValueError("robust design: no plant to design for")
    starts = list(starts) or [(np.eye(3), np.eye(3))]
    evaluations = 0
    best: dict[int, tuple[float, np.ndarray, str]] = {}

    for tde in orders:
        def cost(theta: np.ndarray, tde: int = tde) -> float:
            nonlocal evaluations
            evaluations += 1
            M, D = _pair_from(theta)
            return worst_radius(M, D, tde, plants, gains, T, tde_input)[0]

        ranked = sorted(((cost(_theta_from(M0, D0)), _theta_from(M0, D0)) for M0, D0 in starts), key=lambda t: t[0])
        found = ranked[0]
        # refine the best few starts (the others rarely win and cost as much)
        for _f0, x0 in ranked[:3]:
            res = minimize(cost, x0, method="Nelder-Mead",
                           options={"maxfev": maxfev, "xatol": 1e-4, "fatol": 1e-7, "initial_simplex": None})
            if res.fun < found[0]:
                found = (float(res.fun), res.x)
        M, D = _pair_from(found[1])
        w, where = worst_radius(M, D, tde, plants, gains, T, tde_input)
        best[tde] = (w, found[1], where)
    tde = min(best, key=lambda k: best[k][0])
    w, theta, where = best[tde]
    M, D = _pair_from(theta)
    per_plant = {lab: worst_radius(M, D, tde, {lab: P}, gains, T, tde_input)[0] for lab, P in plants.items()}
    prov = (("tool", "robust design"), ("plants", list(plants)), ("controllers", list(controllers)),
            ("worst_radius", float(w)), ("limiting", where))
    design = NominalModel(matrix3(M), matrix3(D), "robust", "robust design", int(tde),
                          f"robust design over {', '.join(plants)}", prov)
    return RobustResult(design, float(w), where, per_plant, {k: (v[0], v[2]) for k, v in best.items()},
                        list(plants), list(controllers), evaluations)


def plant_set(plants: Sequence[str], *, T: float = 0.01, fmi_version: int = 2, mapping=None,
              out: str | None = None, perturbation=None, samples: int = 0,
              labels: Sequence[str] | None = None) -> tuple[dict[str, Any], list[Pair]]:
    """The plants' linear models at rest and the (M, D) starts for :func:`robust_design`.

    Fidelity names (and ``linear:`` plants) are linearised; a mapped external FMU is represented by
    its identified model; with a Monte Carlo ``perturbation``, ``samples`` perturbed copies of each
    fidelity are added. ``mapping``: one file for every FMU plant or one entry per plant.
    """
    from cosim.loop.closed_loop import plant_label
    from cosim.studies.analysis.hint import plant_model
    from cosim.vessel.model import VesselParameters
    from cosim.vessel.names import FIDELITIES, NOMINAL_OPTIONS
    out_plants: dict[str, Any] = {}
    starts = [VesselParameters().nominal_model(o) for o in NOMINAL_OPTIONS]
    from cosim.studies.designs.identified import plant_mappings
    mappings = plant_mappings(plants, mapping)
    for i, (pl, m) in enumerate(zip(plants, mappings)):
        label = labels[i] if labels is not None else plant_label(pl)
        ext = m is not None
        P, _source = plant_model(pl, mapping=m, T=T, fmi_version=fmi_version, out=out)
        if P.estimator is not None:
            # the robust search runs the loop on the plant's velocities, without the pose estimate
            P = LoopPlant(P.system, P.actuator, P.delivered)
        out_plants[label] = P
        if ext:
            from cosim.studies.designs.identified import identified_design
            d = identified_design(pl, out or ".", mapping=m, fmi_version=fmi_version, T=T)
            starts.append((d.M, d.D))
        if perturbation is not None and samples and pl in FIDELITIES:
            from cosim.studies.analysis.linearize import linearize_plant
            for i in range(1, samples + 1):
                params, _seed = perturbation.sample(i)
                lin = linearize_plant(pl, (0.0, 0.0, 0.0), T=T, fmi_version=fmi_version, parameters=params)
                out_plants[f"{label}#{i}"] = LoopPlant(lin.lag_free_system(), lin.actuator_time_constants,
                                                       "mean" if lin.T_motor is not None else None)
    return out_plants, starts

