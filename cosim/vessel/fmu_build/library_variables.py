"""The library FMUs' variable tables, generated from the vessels (:mod:`cosim.vessel.library`) and the sea.

One table per FMU (``otter``, ``otter_actuated``, ``supply``, ``supply_actuated``), built from the
vessel's :class:`~cosim.vessel.library.vessel.LibraryVessel` (hull numbers, thrusters, SeaHull
values: the parameters' start values) and from
:data:`cosim.vessel.sea.parameters.SEA_PARAMETERS` (every field of the sea's ``SeaParams`` as an
FMU parameter); no model constant is copied here. The C fields are those of
``fmus/src/library_vessel.h``.

The library FMUs are co-simulation FMUs (the sea's loads are sampled per communication step), so
their ModelStructure has Outputs and InitialUnknowns only, derived by
:func:`library_dependencies` from the library's Python model of the outputs.
"""
from __future__ import annotations

import functools
from typing import Any

import numpy as np

from cosim.vessel.fmu_build.variable import Variable
from cosim.vessel.library import VESSELS, LibraryVessel
from cosim.vessel.library.thrusters import THRUSTER_FIELDS, thrust
from cosim.vessel.library.vessel import SEA_HULL_FIELDS
from cosim.vessel.names import A_EXT, ETA, NU, TAU, TAU_DELIVERED, TAU_EXT
from cosim.vessel.sea.parameters import SEA_PARAMETERS

__all__ = ["MEASURED", "WAVE_ELEVATION", "library_dependencies", "library_fmu_vessel", "library_variables"]

#: the pose sensors' outputs (sea_step_end's measured pose) and the wave elevation at the vessel
MEASURED: tuple[str, str, str] = ("x_meas", "y_meas", "psi_meas")
WAVE_ELEVATION = "zeta"

_STATE_INFO = {"u": ("m/s", "surge velocity (BODY)"), "v": ("m/s", "sway velocity (BODY)"),
               "r": ("rad/s", "yaw rate"), "x": ("m", "north position (NED)"), "y": ("m", "east position (NED)"),
               "psi": ("rad", "heading")}
_DOF_UNITS = ("N", "N", "N.m")
_HULL_INFO = {  # name -> (unit, description); the matrices' units follow below
    "m": ("kg", "mass in the rigid-body Coriolis matrix C_RB"),
    "x_g": ("m", "longitudinal position of the centre of gravity (in C_RB)"),
    "coriolis": (None, "1: C_RB(nu) and C_A(nu_r) in the model, 0: the low-speed DP model without them"),
    "munk": (None, "1: the Munk moment (yaw row of C_A) kept, 0: neglected"),
    "N_rr": ("kg.m2", "quadratic yaw damping, tau_N = N_rr |r| r"),
    "cf_L": ("m", "cross-flow drag: length of the strips"),
    "cf_T": ("m", "cross-flow drag: draft"),
    "cf_Cd": (None, "cross-flow drag: 2-D drag coefficient (Hoerner)"),
    "cf_rho": ("kg/m3", "cross-flow drag: water density"),
    "cf_strips": (None, "cross-flow drag: number of strips (0: none)"),
}
_INTEGER_HULL = ("coriolis", "munk", "cf_strips")
#: units of the matrix entries by the number of yaw indices (0, 1, 2): each adds a metre
_MATRIX_UNITS = {"M": ("kg", "kg.m", "kg.m2"), "MA": ("kg", "kg.m", "kg.m2"), "D": ("kg/s", "kg.m/s", "kg.m2/s")}
_MATRIX_WHAT = {"M": "mass matrix M = M_RB + M_A", "MA": "added-mass matrix M_A", "D": "linear damping matrix D"}
_INT32_MIN = -2147483648
#: substeps of the library FMUs: at least one RK4 step per communication step
SUBSTEPS_MIN = 1


def library_fmu_vessel(name: str) -> tuple[LibraryVessel, bool]:
    """(vessel, thruster-driven) of a library FMU name (``supply`` or ``supply_actuated``)."""
    base, _, kind = name.partition("_")
    if base not in VESSELS or kind not in ("", "actuated"):
        raise KeyError(name)
    return VESSELS[base], kind == "actuated"


@functools.cache
def _table(name: str) -> tuple[Variable, ...]:
    vessel, driven = library_fmu_vessel(name)
    own = (name,)
    v: list[Variable] = []

    def add(*args, **kw) -> None:
        v.append(Variable(*args, **{**kw, "fidelities": own}))

    # outputs: the states (pose and velocities, then the shaft speeds), the sensors, the sea
    for i, s in enumerate(NU + ETA):
        unit, desc = _STATE_INFO[s]
        add(s, 1 + i, "output", "continuous", unit, None, desc, "state", str(i))
    thr = vessel.thrusters if driven else ()
    for i, t in enumerate(thr):
        add(f"n_{t.name}_act", 7 + i, "output", "continuous", "rpm", None, f"shaft speed of the {t.description}",
            "state", str(6 + i))
    for i, (s, unit) in enumerate(zip(MEASURED, ("m", "m", "rad"))):
        add(s, 43 + i, "output", "continuous", unit, None,
            f"measured {_STATE_INFO[s[:-5]][1]} (the sea's pose sensors)", "aux", f"meas[{i}]")
    add(WAVE_ELEVATION, 46, "output", "continuous", "m", None, "wave elevation at the vessel (its position at the step's start)",
        "aux", "zeta")
    for i, t in enumerate(thr):
        add(f"T_{t.name}", 20 + i, "output", "continuous", "N", None,
            f"thrust of the {t.description} (k n|n|)", "aux", f"T[{i}]")
    if driven:
        for i, (s, unit, dof) in enumerate(zip(TAU_DELIVERED, _DOF_UNITS, ("surge force", "sway force",
                                                                           "yaw moment"))):
            add(s, 40 + i, "output", "continuous", unit, None,
                f"delivered {dof} of the thrusters, B [T_1 .. T_r]", "aux", f"tau_del[{i}]")
    # inputs
    if driven:
        for i, t in enumerate(thr):
            add(f"n_{t.name}", 50 + i, "input", "continuous", "rpm", 0.0, f"rpm command of the {t.description}",
                "input", f"in.n[{i}]")
    else:
        for i, (s, unit, desc) in enumerate(zip(TAU, _DOF_UNITS, ("control force in surge", "control force in sway",
                                                                 "control moment in yaw"))):
            add(s, 50 + i, "input", "continuous", unit, 0.0, desc, "input", f"in.{s}")
    for i, (s, unit, desc) in enumerate(zip(TAU_EXT, _DOF_UNITS, ("external force in surge", "external force in sway",
                                                                 "external moment in yaw"))):
        add(s, 60 + i, "input", "continuous", unit, 0.0, desc, "input", f"in.{s}")
    for i, (s, unit, dof) in enumerate(zip(A_EXT, ("m/s2", "m/s2", "rad/s2"), ("surge", "sway", "yaw"))):
        add(s, 63 + i, "input", "continuous", unit, 0.0,
            f"generalised disturbance acceleration in {dof} (applied as M a_ext)", "input", f"in.{s}")
    # parameters: the hull
    hull = vessel.hull.parameters()
    vr = 100
    for sym in ("M", "MA", "D"):
        for i in range(3):
            for j in range(3):
                key = f"{sym}_{i + 1}{j + 1}"
                entry_unit = _MATRIX_UNITS[sym][(i == 2) + (j == 2)]
                add(key, vr, "parameter", "fixed", entry_unit, float(hull[key]),
                    f"{_MATRIX_WHAT[sym]}, row {'uvr'[i]}, column {'uvr'[j]}", "param", f"p.{sym}[{3 * i + j}]")
                vr += 1
    for key, (hull_unit, desc) in _HULL_INFO.items():
        integer = key in _INTEGER_HULL
        add(key, vr, "parameter", "fixed", hull_unit, int(hull[key]) if integer else float(hull[key]), desc, "param",
            f"p.{key}", type="Integer" if integer else "Real", minimum=0 if integer else None)
        vr += 1
    sea_hull = vessel.sea_hull.parameters()
    for key, (sea_unit, desc) in SEA_HULL_FIELDS.items():
        add(key, vr, "parameter", "fixed", sea_unit, sea_hull[key], f"{desc} (for the sea's loads)", "param",
            f"p.hull.{key}")
        vr += 1
    for i, s in enumerate(NU + ETA):
        unit, desc = _STATE_INFO[s]
        add(f"{s}0", 150 + i, "parameter", "fixed", unit, 0.0, f"initial {desc}", "param", f"p.{s}0")
    add("substeps", 160, "parameter", "fixed", None, int(vessel.substeps),
        "RK4 sub-steps per co-simulation communication step", "param", "p.substeps", type="Integer",
        minimum=SUBSTEPS_MIN)
    # the sea, every field of SeaParams in struct order
    for i, sp in enumerate(SEA_PARAMETERS):
        add(sp.name, 200 + i, "parameter", "fixed", sp.unit, sp.start, sp.description, "param", f"sea.{sp.name}",
            type=sp.type, minimum=_INT32_MIN if sp.type == "Integer" else None)
    # the thrusters
    for i, t in enumerate(thr):
        for j, (field, (unit, desc)) in enumerate(THRUSTER_FIELDS.items()):
            add(f"{field}_{t.name}", 300 + 10 * i + j, "parameter", "fixed", unit, float(getattr(t, field)),
                f"{t.description}: {desc}", "param", f"p.thr[{i}].{field}")
    return tuple(v)


def library_variables(name: str) -> list[Variable]:
    """The variables of library FMU ``name``, in modelDescription order."""
    return list(_table(name))


# -- ModelStructure ---------------------------------------------------------------------------------------
def _outputs(name: str, values: dict[str, float]) -> dict[str, float]:
    """The outputs from the states and parameters: what library_vessel.c's outputs are made of.

    The pose and velocities and the shaft speeds are states; the thrusts k n|n| of the shaft speeds
    and the delivered force B T (cosim.vessel.library.thrusters). The sensors' and the sea's outputs
    are the sea's (sea.c) and are taken to depend on every parameter of the sea and on the initial
    pose (a superset of what they read, which FMI allows)."""
    vessel, driven = library_fmu_vessel(name)
    out = {s: values[s] for s in NU + ETA}
    if driven:
        from dataclasses import replace
        changes: list[dict[str, Any]] = [{f: values[f"{f}_{t.name}"] for f in THRUSTER_FIELDS} for t in vessel.thrusters]
        th = tuple(replace(t, **c) for t, c in zip(vessel.thrusters, changes))
        n = [values[f"n_{t.name}_act"] for t in th]
        T = thrust(th, n)
        out.update({f"n_{t.name}_act": values[f"n_{t.name}_act"] for t in th})
        out.update({f"T_{t.name}": float(x) for t, x in zip(th, T)})
        from cosim.vessel.library.thrusters import configuration_matrix
        out.update(zip(TAU_DELIVERED, map(float, configuration_matrix(th) @ T)))
    return out


def library_dependencies(name: str) -> tuple[dict[str, list[str]], dict[str, list[str]]]:
    """(runtime, initial) dependencies of each output (FMI ModelStructure Outputs, InitialUnknowns).

    Runtime knowns of a co-simulation FMU are its inputs: no output depends on one directly (the
    outputs are states, or computed from states). Initial knowns are inputs and parameters, a state
    counting through its initial-value parameter; found by perturbing :func:`_outputs` at operating
    points with shaft speeds of either sign.
    """
    vs = library_variables(name)
    order = {v.name: i for i, v in enumerate(vs)}
    outputs = [v.name for v in vs if v.causality == "output"]
    params = [v.name for v in vs if v.kind == "param"]
    sea = [p.name for p in SEA_PARAMETERS]
    rng = np.random.default_rng(2024)
    initial: dict[str, set[str]] = {u: set() for u in outputs}
    for sign in (1.0, -1.0):
        point = {v.name: float(v.start) for v in vs if v.start is not None}
        for s in NU + ETA:
            point[s] = float(rng.uniform(0.3, 1.0))
        for v in vs:
            if v.name.endswith("_act"):
                point[v.name] = sign * float(rng.uniform(20.0, 100.0))
        base = _outputs(name, point)
        for known in params:
            pert = dict(point)
            pert[known] += 1e-3 * (1.0 + abs(pert[known]))
            new = _outputs(name, pert)
            for u in base:
                if abs(new[u] - base[u]) > 1e-12 * (1.0 + abs(base[u])):
                    initial[u].add(known)
    for s in NU + ETA:
        initial[s].add(f"{s}0")
    for s in MEASURED + (WAVE_ELEVATION,):
        initial[s] |= set(sea) | ({"x0", "y0", "psi0"} if s in MEASURED else set())
    srt = lambda d: sorted(d, key=order.__getitem__)  # noqa: E731
    return {u: [] for u in outputs}, {u: srt(d) for u, d in initial.items()}
