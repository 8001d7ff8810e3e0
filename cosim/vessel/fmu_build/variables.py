"""The plant FMUs' variable table: one Python table from which every FMU interface is generated.

:data:`VARIABLES` defines every FMU variable (name, causality, variability, unit, start value,
description, value reference and where it lives in the C model); :func:`_dependencies` derives
the ModelStructure from the reference model :class:`cosim.vessel.model.VesselODE`, so that the
XML says what the equations do. Start values of the parameters are the defaults of
:class:`~cosim.vessel.model.VesselParameters` and :class:`~cosim.vessel.model.ThrusterLayout`:
no model constant is copied here.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from cosim.core.errors import FMUError
from cosim.vessel.fmu_build.variable import Variable
from cosim.vessel.model import PARAMETER_NAMES, MatrixODE, ThrusterLayout, VesselODE, VesselParameters
from cosim.vessel.names import FIDELITIES, MATRIX_PLANT, PLANT_MODELS, TAU_DELIVERED

FIDELITY_CODE = {name: i for i, name in enumerate(PLANT_MODELS)}
"""The value of the C preprocessor definition ``VESSEL_FIDELITY`` for each plant FMU (F0..F3, then
the matrix plant)."""

DEFAULT_SUBSTEPS = 4
"""RK4 sub-steps per communication step (``substeps``): the smallest count whose 40 s error
against a 1e-10 reference integration stays below 1e-6 in u, v, r with margin at T = 0.01 s,
for every fidelity (measured in tests/test_plant_fmus.py, documented in docs/model.md)."""

KINDS = ("ME", "CS")
"""FMI interfaces of the default FMUs: model exchange and co-simulation in one binary."""
F3 = ("actuated",)
F0_F2 = ("nominal", "linear", "nonlinear")
MATRIX = (MATRIX_PLANT,)
FORCE_DRIVEN = F0_F2 + MATRIX

# -- the variable table ----------------------------------------------------------------------
_P = VesselParameters()
_T = ThrusterLayout()

_PARAM_INFO = {  # Table 2 (docs/model.md): description, unit
    "m": ("mass", "kg"),
    "x_g": ("longitudinal position of the centre of gravity", "m"),
    "I_z": ("yaw moment of inertia", "kg.m2"),
    "X_udot": ("surge added mass X_udot", "kg"),
    "Y_vdot": ("sway added mass Y_vdot", "kg"),
    "Y_rdot": ("sway-yaw added mass Y_rdot", "kg.m"),
    "N_vdot": ("yaw-sway added mass N_vdot", "kg.m"),
    "N_rdot": ("yaw added inertia N_rdot", "kg.m2"),
    "X_u": ("linear surge damping X_u", "kg/s"),
    "Y_v": ("linear sway damping Y_v", "kg/s"),
    "Y_r": ("linear sway-yaw damping Y_r", "kg.m/s"),
    "N_v": ("linear yaw-sway damping N_v", "kg.m/s"),
    "N_r": ("linear yaw damping N_r", "kg.m2/s"),
    "X_uu": ("quadratic surge damping X_|u|u", "kg/m"),
    "Y_vv": ("quadratic sway damping Y_|v|v", "kg/m"),
    "Y_rr": ("quadratic sway damping Y_|r|r", "kg.m"),
    "N_vv": ("quadratic yaw damping N_|v|v (positive as published)", "kg.m"),
    "N_rr": ("quadratic yaw damping N_|r|r", "kg.m2"),
}
_THRUSTER_INFO = {  # F3 ThrusterLayout (docs/model.md): description, unit
    "x_stern": ("x of the stern thrusters (BODY, forward positive)", "m"),
    "y_stern": ("|y| of the port and starboard thrusters (BODY, starboard positive)", "m"),
    "x_bow": ("x of the bow tunnel thruster", "m"),
    "k_stern": ("stern thrust coefficient: T = k n|n|", "N/rpm2"),
    "k_bow": ("bow thrust coefficient: T = k n|n|", "N/rpm2"),
    "n_max": ("rpm limit of every thruster (commands are clipped)", "rpm"),
    "T_max_stern": ("thrust limit of each stern thruster", "N"),
    "T_max_bow": ("thrust limit of the bow thruster", "N"),
    "T_motor": ("first-order motor (rpm) time constant", "s"),
}
if set(_PARAM_INFO) != set(PARAMETER_NAMES) or set(_THRUSTER_INFO) != {
        f.name for f in dataclasses.fields(ThrusterLayout)}:
    raise ImportError("cosim.vessel.fmu_build: parameter tables disagree with cosim.vessel.model")

#: units of the matrix plant's entries by the number of yaw indices (0, 1, 2): each adds a metre
_MATRIX_UNITS = {"M": ("kg", "kg.m", "kg.m2"), "D": ("kg/s", "kg.m/s", "kg.m2/s")}
#: the matrix plant's parameters, in FMU name order: M_11..M_33, D_11..D_33, f0_X f0_Y f0_N
MATRIX_PARAMETERS: tuple[str, ...] = tuple(f"{s}_{i}{j}" for s in "MD" for i in (1, 2, 3) for j in (1, 2, 3)) + (
    "f0_X", "f0_Y", "f0_N")

_STATES = [  # name, unit, description, derivative unit
    ("u", "m/s", "surge velocity (BODY)", "m/s2"),
    ("v", "m/s", "sway velocity (BODY)", "m/s2"),
    ("r", "rad/s", "yaw rate", "rad/s2"),
    ("x", "m", "north position (NED)", "m/s"),
    ("y", "m", "east position (NED)", "m/s"),
    ("psi", "rad", "heading", "rad/s"),
    ("n_port_act", "rpm", "actual rpm of the port thruster", "rpm/s"),
    ("n_stbd_act", "rpm", "actual rpm of the starboard thruster", "rpm/s"),
    ("n_bow_act", "rpm", "actual rpm of the bow thruster", "rpm/s"),
]


def _build_table() -> list[Variable]:
    v: list[Variable] = []
    for i, (name, unit, desc, _) in enumerate(_STATES):
        v.append(Variable(name, 1 + i, "output", "continuous", unit, None, desc, "state", str(i),
                          PLANT_MODELS if i < 6 else F3))
    for i, name in enumerate(("T_port", "T_stbd", "T_bow")):
        v.append(Variable(name, 10 + i, "output", "continuous", "N", None,
                          f"actual thrust of the {name[2:].replace('stbd', 'starboard')} thruster "
                          "(k n|n| limited)", "aux", f"T[{i}]", F3))
    for i, (name, unit, dof) in enumerate(zip(TAU_DELIVERED, ("N", "N", "N.m"), ("surge force", "sway force",
                                                                              "yaw moment"))):
        # what a time-delay estimator needs: the force the plant received, not the one commanded
        v.append(Variable(name, 44 + i, "output", "continuous", unit, None,
                          f"delivered {dof} of the thrusters, B_thr [T_port T_stbd T_bow]", "aux",
                          f"tau_del[{i}]", F3))
    for i, (name, _, _desc, dunit) in enumerate(_STATES):
        v.append(Variable(f"der({name})", 13 + i, "local", "continuous", dunit, None,
                          f"time derivative of {name}", "aux", f"dx[{i}]",
                          PLANT_MODELS if i < 6 else F3, derivative_of=name))
    for i, (name, unit, desc) in enumerate([
            ("tau_X", "N", "control force in surge"), ("tau_Y", "N", "control force in sway"),
            ("tau_N", "N.m", "control moment in yaw")]):
        v.append(Variable(name, 30 + i, "input", "continuous", unit, 0.0, desc, "input",
                          f"in.{name}", FORCE_DRIVEN))
    for i, (name, desc) in enumerate([("n_port", "port thruster rpm command"),
                                      ("n_stbd", "starboard thruster rpm command"),
                                      ("n_bow", "bow thruster rpm command")]):
        v.append(Variable(name, 33 + i, "input", "continuous", "rpm", 0.0, desc, "input",
                          f"in.{name}", F3))
    for i, (name, unit, desc) in enumerate([
            ("tau_ext_X", "N", "external force in surge"),
            ("tau_ext_Y", "N", "external force in sway"),
            ("tau_ext_N", "N.m", "external moment in yaw"),
            ("a_ext_u", "m/s2", "generalised disturbance acceleration in surge (applied as M a_ext)"),
            ("a_ext_v", "m/s2", "generalised disturbance acceleration in sway (applied as M a_ext)"),
            ("a_ext_r", "rad/s2", "generalised disturbance acceleration in yaw (applied as M a_ext)")]):
        v.append(Variable(name, 36 + i, "input", "continuous", unit, 0.0, desc, "input",
                          f"in.{name}"))
    v.append(Variable("current_speed", 42, "input", "continuous", "m/s", 0.0,
                      "speed of the uniform ocean current", "input", "in.current_speed", F3))
    v.append(Variable("current_dir", 43, "input", "continuous", "rad", 0.0,
                      "NED direction the current flows towards", "input", "in.current_dir", F3))
    for i, name in enumerate(PARAMETER_NAMES):
        desc, unit = _PARAM_INFO[name]
        v.append(Variable(name, 100 + i, "parameter", "fixed", unit, float(getattr(_P, name)),
                          desc, "param", f"p.{name}", FIDELITIES))
    for i, (name, unit, desc, _) in enumerate(_STATES[:6]):
        v.append(Variable(f"{name}0", 120 + i, "parameter", "fixed", unit, 0.0,
                          f"initial {desc}", "param", f"p.{name}0"))
    for i, f in enumerate(dataclasses.fields(ThrusterLayout)):
        desc, unit = _THRUSTER_INFO[f.name]
        v.append(Variable(f.name, 130 + i, "parameter", "fixed", unit, float(getattr(_T, f.name)),
                          desc, "param", f"p.{f.name}", F3))
    # the matrix plant: M, D row by row and f0; start values F1's (so the default matrix plant is F1)
    for k, (sym, matrix, what) in enumerate((("M", _P.M, "mass matrix M (M_RB + M_A)"),
                                              ("D", _P.D_L, "linear damping matrix D"))):
        for i in range(3):
            for j in range(3):
                unit = _MATRIX_UNITS[sym][(i == 2) + (j == 2)]
                v.append(Variable(f"{sym}_{i + 1}{j + 1}", 160 + 10 * k + 3 * i + j, "parameter", "fixed", unit,
                                  float(matrix[i, j]) + 0.0, f"{what}, row {'uvr'[i]}, column {'uvr'[j]}",
                                  "param", f"p.{sym}mat[{3 * i + j}]", MATRIX))
    for i, (name, unit, dof) in enumerate((("f0_X", "N", "surge"), ("f0_Y", "N", "sway"), ("f0_N", "N.m", "yaw"))):
        v.append(Variable(name, 180 + i, "parameter", "fixed", unit, 0.0,
                          f"constant force in {dof} (M nu_dot + D nu = tau + f0; an identified model's force "
                          "that holds its operating point)", "param", f"p.f0[{i}]", MATRIX))
    v.append(Variable("substeps", 150, "parameter", "fixed", None, DEFAULT_SUBSTEPS,
                      "RK4 sub-steps per co-simulation communication step", "param",
                      "p.substeps", type="Integer", minimum=1))
    return v


VARIABLES: list[Variable] = _build_table()
"""Every variable of every plant FMU (filter with :func:`variables_for`)."""


def variables_for(name: str) -> list[Variable]:
    """The variables of plant FMU ``name`` (a fidelity, the matrix plant or a library FMU such as
    ``supply_actuated``), in modelDescription order."""
    if name in PLANT_MODELS:
        return [v for v in VARIABLES if name in v.fidelities]
    from cosim.vessel.fmu_build.library_variables import library_variables
    from cosim.vessel.library import LIBRARY_FMUS
    if name in LIBRARY_FMUS:
        return library_variables(name)
    raise FMUError(f"unknown plant FMU {name!r}; choose one of {', '.join(PLANT_MODELS + LIBRARY_FMUS)}")


# -- dependencies, from the reference model --------------------------------------------------
def _evaluate(name: str, values: dict[str, float]) -> dict[str, float]:
    """Outputs and derivatives of plant FMU ``name`` for the known values (reference model)."""
    ode: VesselODE
    if name == MATRIX_PLANT:
        M, D = (np.array([[values[f"{s}_{i}{j}"] for j in (1, 2, 3)] for i in (1, 2, 3)]) for s in "MD")
        ode = MatrixODE(M=M, D=D, f0=np.array([values[k] for k in ("f0_X", "f0_Y", "f0_N")]))
    else:
        p = VesselParameters(**{k: values[k] for k in PARAMETER_NAMES})
        th = ThrusterLayout(**{f.name: values.get(f.name, getattr(_T, f.name))
                               for f in dataclasses.fields(ThrusterLayout)})
        ode = VesselODE(name, p, th, values.get("current_speed", 0.0), values.get("current_dir", 0.0))
    states = [s[0] for s in _STATES[:ode.n_states]]
    x = np.array([values[s] for s in states])
    cmd = np.array([values[k] for k in (("n_port", "n_stbd", "n_bow") if name == "actuated"
                                        else ("tau_X", "tau_Y", "tau_N"))])
    tau_ext = np.array([values[k] for k in ("tau_ext_X", "tau_ext_Y", "tau_ext_N")])
    a_ext = np.array([values[k] for k in ("a_ext_u", "a_ext_v", "a_ext_r")])
    xd = ode.rhs(0.0, x, lambda t: cmd, lambda t: tau_ext, lambda t: a_ext)
    out = {f"der({s})": float(xd[i]) for i, s in enumerate(states)}
    out.update({s: float(values[s]) for s in states})
    if name == "actuated":
        thrust = ode.thrust(x[6:9])
        out.update(zip(("T_port", "T_stbd", "T_bow"), map(float, thrust)))
        out.update(zip(TAU_DELIVERED, map(float, ode.thrusters.B_thr @ thrust)))
    return out


def _operating_points(name: str) -> list[dict[str, float]]:
    """Generic points (every term active) where structural dependencies show numerically.

    One point with the thrusters below their thrust limit (k matters) and one above it
    (T_max matters); nonzero current, speeds of either sign.
    """
    rng = np.random.default_rng(12345)
    points = []
    for n_level in (2000.0, 2950.0):
        vals = {v.name: float(v.start_value()) for v in variables_for(name) if v.kind == "param"}
        if name == MATRIX_PLANT:
            # generic full matrices and a force: F1's start values have zeros that would hide
            # dependencies (surge on sway) that other values of M and D have
            for k in MATRIX_PARAMETERS:
                vals[k] += float(rng.uniform(0.5, 2.0) * rng.choice((-1, 1)))
        for s, scale in zip([s[0] for s in _STATES], (2.0, 0.7, 0.3, 10.0, 5.0, 1.0)):
            vals[s] = float(rng.uniform(0.3, 1.0) * scale * rng.choice((-1, 1)))
        for s, sign in zip(("n_port_act", "n_stbd_act", "n_bow_act"), (1, -1, 1)):
            vals[s] = sign * n_level * float(rng.uniform(0.95, 1.0))
        for v in variables_for(name):
            if v.kind == "input":
                vals[v.name] = float(rng.uniform(0.2, 1.0)) * (
                    1500.0 if v.unit == "rpm" else 1.0 if v.name.startswith("current") else 20.0)
        points.append(vals)
    return points


def _dependencies(name: str) -> tuple[dict[str, list[str]], dict[str, list[str]]]:
    """(runtime, initial) dependencies of each output and derivative on the knowns.

    Runtime knowns are states and inputs (FMI ModelStructure Outputs/Derivatives); initial
    knowns are inputs and parameters (InitialUnknowns), a state counting through its initial
    value parameter (u through u0; the thruster rpm starts at zero, from no parameter).
    """
    vs = variables_for(name)
    states = [v.name for v in vs if v.kind == "state"]
    inputs = [v.name for v in vs if v.kind == "input"]
    params = [v.name for v in vs
              if v.kind == "param" and (v.name in _PARAM_INFO or v.name in _THRUSTER_INFO
                                        or v.name in MATRIX_PARAMETERS)]
    unknowns = [v.name for v in vs if v.causality == "output" or v.derivative_of]
    runtime: dict[str, set[str]] = {u: set() for u in unknowns}
    on_params: dict[str, set[str]] = {u: set() for u in unknowns}
    for point in _operating_points(name):
        base = _evaluate(name, point)
        for known in states + inputs + params:
            pert = dict(point)
            pert[known] += 1e-3 * (1.0 + abs(pert[known]))
            new = _evaluate(name, pert)
            for u in unknowns:
                if abs(new[u] - base[u]) > 1e-12 * (1.0 + abs(base[u])):
                    (on_params if known in params else runtime)[u].add(known)
    init_param = {s: f"{s}0" for s in ("u", "v", "r", "x", "y", "psi")}
    initial: dict[str, set[str]] = {}
    for u in unknowns:
        dep = {k for k in runtime[u] if k in inputs} | on_params[u]
        dep |= {init_param[k] for k in runtime[u] if k in init_param}
        initial[u] = dep
    order = {v.name: i for i, v in enumerate(vs)}
    srt = lambda s: sorted(s, key=order.__getitem__)  # noqa: E731
    return ({u: srt(d) for u, d in runtime.items()}, {u: srt(d) for u, d in initial.items()})


