"""A library vessel described once: hull, thrusters, the sea's view of the hull, size and sources.

Everything the project derives for a library vessel comes from its :class:`LibraryVessel`: the FMU
parameters and variable table (:mod:`cosim.vessel.fmu_build`), the thrust allocation of the
closed loop, the ``vessels`` listing, the built-in design models (``--nominal``) and the
documentation (docs/vessels.md).

The FMU's hull model (``fmus/src/library_vessel.c``) is the 3-DOF model (FRD/NED, SI)

    M nu_dot + C_RB(nu) nu + C_A(nu_r) nu_r + D nu_r + d(nu_r) - M_A nu_c_dot = tau + tau_env + tau_ext + M a_ext

with nu_r = nu - nu_c the velocity relative to the current and nu_c_dot = [r v_c, -r u_c, 0] (the
current is constant in NED; Fossen 2021, eq. 10.138 with M = M_RB + M_A), the planar rigid-body
and added-mass Coriolis-centripetal matrices (Fossen 2021, eq. 6.43 and 6.51 with y_g = 0)

    C_RB(nu) nu = [-m r (v + x_g r),  m u r,  m x_g u r]
    C_A(nu_r)   = [[0, 0, -(a22 v + a23 r)], [0, 0, a11 u], [munk (a22 v + a23 r), -munk a11 u, 0]]

(a_ij the entries of the symmetric part of M_A), a linear damping D, a quadratic yaw damping
-N_rr |r| r and the strip-theory cross-flow drag

    Y_h = -1/2 rho T C_d sum_i |v + x_i r| (v + x_i r) dx,   N_h = -1/2 rho T C_d sum_i x_i |..|(..) dx

over the stations x_i = -L/2 + i dx, i = 0..n, dx = L/n (Fossen 2021, §6.7; the summation of the
Python Vehicle Simulator's ``crossFlowDrag``). Each vessel sets the terms it has.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cosim.core.errors import ConfigError
from cosim.vessel.library.thrusters import ThrusterSpec, configuration_matrix
from cosim.vessel.names import NOMINAL_OPTIONS

__all__ = ["HullModel", "LibraryVessel", "SeaHullValues"]

Matrix3 = tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]]


def matrix3(a: Any) -> Matrix3:
    """A 3x3 array as nested tuples of floats (for frozen, hashable dataclasses)."""
    r1, r2, r3 = ((float(r[0]) + 0.0, float(r[1]) + 0.0, float(r[2]) + 0.0) for r in np.asarray(a, float))
    return r1, r2, r3


@dataclass(frozen=True)
class HullModel:
    """The numbers of the library hull model (module docstring), SI, FRD, rows and columns (u, v, r).

    Attributes
    ----------
    M : 3x3
        Mass matrix M = M_RB + M_A, kg, kg m, kg m^2.
    M_A : 3x3
        Added-mass matrix (positive definite convention, M_A = -[[X_udot, ..]]), for C_A and the
        current's M_A nu_c_dot term.
    D : 3x3
        Linear damping, kg/s, kg m/s, kg m^2/s.
    m, x_g : float
        Mass (kg) and longitudinal centre of gravity (m) in C_RB.
    I_z : float or None
        Rigid-body yaw inertia about the origin (kg m^2) for the ``paper`` design model; None when
        the source gives M only with its added mass.
    coriolis : bool
        Whether C_RB and C_A are in the model (False: the low-speed DP model M nu_dot + D nu_r = tau).
    munk : bool
        Whether the yaw row of C_A (the Munk moment) is kept.
    N_rr : float
        Quadratic yaw damping, tau_N = N_rr |r| r (SNAME sign: negative), kg m^2.
    cf_L, cf_T, cf_Cd, cf_rho : float
        Cross-flow drag: strip length (m), draft (m), 2-D drag coefficient, water density (kg/m^3).
    cf_strips : int
        Number of strips n (0: no cross-flow drag).
    """

    M: Matrix3
    M_A: Matrix3
    D: Matrix3
    m: float
    x_g: float
    I_z: float | None
    coriolis: bool
    munk: bool
    N_rr: float = 0.0
    cf_L: float = 0.0
    cf_T: float = 0.0
    cf_Cd: float = 0.0
    cf_rho: float = 1025.0
    cf_strips: int = 0

    def parameters(self) -> dict[str, float | int]:
        """The hull's FMU parameters by name (``M_11`` .. ``cf_strips``)."""
        out: dict[str, float | int] = {}
        for sym, mat in (("M", self.M), ("MA", self.M_A), ("D", self.D)):
            for i in range(3):
                for j in range(3):
                    out[f"{sym}_{i + 1}{j + 1}"] = mat[i][j]
        out.update(m=self.m, x_g=self.x_g, coriolis=int(self.coriolis), munk=int(self.munk), N_rr=self.N_rr,
                   cf_L=self.cf_L, cf_T=self.cf_T, cf_Cd=self.cf_Cd, cf_rho=self.cf_rho, cf_strips=int(self.cf_strips))
        return out


@dataclass(frozen=True)
class SeaHullValues:
    """What the sea needs to know of a hull (``SeaHull`` of fmus/src/sea.h), with where each comes from.

    L, B, T (m): length between perpendiculars, beam, draft; A_F, A_L (m^2): frontal and lateral
    projected wind areas; L_oa (m): length overall; c_x, c_y, c_n: wind-load coefficients (-).
    """

    L: float
    B: float
    T: float
    A_F: float
    A_L: float
    L_oa: float
    c_x: float
    c_y: float
    c_n: float
    sources: tuple[tuple[str, str], ...] = ()

    def parameters(self) -> dict[str, float]:
        return {k: float(getattr(self, k)) for k in SEA_HULL_FIELDS}


#: the fields of SeaHull (fmus/src/sea.h), in struct order: name -> (unit, description)
SEA_HULL_FIELDS: dict[str, tuple[str | None, str]] = {
    "L": ("m", "length between perpendiculars"),
    "B": ("m", "beam"),
    "T": ("m", "draft"),
    "A_F": ("m2", "frontal projected wind area"),
    "A_L": ("m2", "lateral projected wind area"),
    "L_oa": ("m", "length overall"),
    "c_x": (None, "wind-load coefficient in surge"),
    "c_y": (None, "wind-load coefficient in sway"),
    "c_n": (None, "wind-load coefficient in yaw"),
}


@dataclass(frozen=True)
class LibraryVessel:
    """One vessel of the library (docs/vessels.md).

    Attributes
    ----------
    name : str
        The plant name (``otter``); ``NAME:limited`` and ``NAME:actuated`` are its thruster-driven
        plants (:mod:`cosim.vessel.library`).
    title, summary : str
        One line each for the listing.
    sources : tuple of str
        The publications and files its equations and numbers come from.
    hull : HullModel
    thrusters : tuple of ThrusterSpec
    sea_hull : SeaHullValues
    length, beam, draft, mass : float
        Main dimensions (m) and mass including payload (kg), for the listing.
    max_speed : float
        Speed (m/s) below which the model is meant to be used.
    substeps : int
        RK4 sub-steps per 0.01 s communication step (the FMU parameter's default).
    published : callable
        Builds the vessel's published model (an independent Python implementation of the source's
        equations, :mod:`cosim.vessel.library.reference`), the truth the FMU is tested against.
    notes : tuple of str
        What differs from the source, and why.
    """

    name: str
    title: str
    summary: str
    sources: tuple[str, ...]
    hull: HullModel
    thrusters: tuple[ThrusterSpec, ...]
    sea_hull: SeaHullValues
    length: float
    beam: float
    draft: float
    mass: float
    max_speed: float
    substeps: int
    published: Callable[[], Any] = field(compare=False, repr=False)
    notes: tuple[str, ...] = ()

    # -- thrusters ------------------------------------------------------------------------------
    @property
    def B(self) -> np.ndarray:
        """Thrust configuration matrix (3 x r): tau = B T."""
        return configuration_matrix(self.thrusters)

    def allocation(self, name: str = "alloc"):
        """The closed loop's thrust allocation tau -> rpm commands ``n_<thruster>``
        (:class:`cosim.vessel.allocation.ThrustAllocation`: weighted least squares, thrust and rpm
        limits, forward and reverse coefficients). Components of tau that the thrusters cannot
        make (:attr:`producible`) are ignored: the Otter's allocation maps (X, N) only."""
        from cosim.vessel.allocation import ThrustAllocation
        th = self.thrusters
        return ThrustAllocation(self.B, [t.T_max for t in th], [f"n_{t.name}" for t in th],
                                k=[t.k_fwd for t in th], n_max=[t.n_max for t in th], name=name,
                                k_reverse=[t.k_rev for t in th], T_min=[t.T_min for t in th],
                                n_min=[t.n_min for t in th])

    @property
    def producible(self) -> tuple[str, ...]:
        """The components of tau the thrusters can make (a row of B that is zero cannot)."""
        B = self.B
        return tuple(n for n, row in zip(("tau_X", "tau_Y", "tau_N"), B) if np.any(np.abs(row) > 0.0))

    # -- design models ----------------------------------------------------------------------------
    def nominal_model(self, option: str = "full") -> tuple[np.ndarray, np.ndarray]:
        """(M_hat, D_hat) of a built-in design-model option for this vessel (docs/vessels.md).

        ``full``: (M, D) of the hull; ``diagonal``: their diagonals; ``paper``: the paper's
        Assumption 1 for this vessel, (diag(m, m, I_z), diag(D)), where the source gives the
        rigid-body inertia. ConfigError (one line, saying what to use instead) otherwise.
        """
        M, D = np.array(self.hull.M, float), np.array(self.hull.D, float)
        if option == "full":
            return M, D
        if option == "diagonal":
            return np.diag(np.diag(M)), np.diag(np.diag(D))
        if option == "paper":
            if self.hull.I_z is None:
                raise ConfigError(
                    f"plant {self.name}: --nominal paper (Assumption 1, M_hat = diag(m, m, I_z)) needs the rigid-body "
                    f"yaw inertia, which the {self.title}'s published model does not give apart from its added mass; "
                    "use --nominal full or diagonal, --design FILE or --nominal identified")
            return np.diag([self.hull.m, self.hull.m, self.hull.I_z]), np.diag(np.diag(D))
        raise ConfigError(f"unknown nominal model {option!r}; choose one of {', '.join(NOMINAL_OPTIONS)}")

    #: the design model a controller gets on this vessel when no --nominal is given
    default_nominal: str = "full"

    # -- FMU parameters ---------------------------------------------------------------------------
    def hull_parameters(self) -> dict[str, float | int]:
        """The FMU parameters of the bare (generalised-force) plant: hull and SeaHull values."""
        return {**self.hull.parameters(), **self.sea_hull.parameters()}

    def thruster_parameters(self) -> dict[str, float]:
        out: dict[str, float] = {}
        for t in self.thrusters:
            out.update(t.parameters())
        return out

    def time_constants(self) -> dict[str, float]:
        """``T_n_<thruster>`` -> 0.0 for every thruster: the ``limited`` rung's parameters."""
        return {f"T_n_{t.name}": 0.0 for t in self.thrusters}

    def check(self) -> None:
        """Physical sanity of the numbers (raises ValueError naming the vessel): M positive definite."""
        M = np.array(self.hull.M, float)
        if not np.all(np.linalg.eigvalsh(0.5 * (M + M.T)) > 0.0):
            raise ValueError(f"library vessel {self.name}: M is not positive definite")
        for t in self.thrusters:
            if not (t.n_min <= 0.0 <= t.n_max and t.k_fwd >= 0.0 and t.k_rev >= 0.0 and t.T_n >= 0.0):
                raise ValueError(f"library vessel {self.name}: thruster {t.name} has inconsistent limits")
        if not math.isfinite(self.max_speed):
            raise ValueError(f"library vessel {self.name}: max_speed must be finite")
