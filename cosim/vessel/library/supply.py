"""The offshore supply vessel of Fossen, Sagatun & Sorensen (1996): the low-speed DP model and its library vessel.

Source: T. I. Fossen, S. I. Sagatun and A. J. Sorensen (1996), Identification of dynamically
positioned ships, *Control Engineering Practice* 4(3), 369-376, as implemented in the Python Vehicle
Simulator's ``vehicles/supply.py`` (github.com/cybergalactic/PythonVehicleSimulator, commit 7a138c6;
also Fossen 2021, App. D): L = 76.2 m, m = 6.0e6 kg and the non-dimensional ("bis") matrices

    M = m T^-1 Mbis T^-1,    D = m sqrt(g / L) T^-1 Dbis T^-1,    T^-1 = diag(1, 1, L)

of the linear model M nu_dot + D nu_r = tau (no Coriolis terms: a model for dynamic positioning
and low speed, valid below about 3 m/s). M is published with its added mass included, so the model
has no separate M_A: a current enters through the relative velocity in the damping only, as in
supply.py.

Thrusters (docs/vessels.md, "supply"): supply.py's two bow tunnels (x = 30 m and 22 m, k = 2.4
N/rpm^2, 250 rpm) and two main propellers (k = 17.6 N/rpm^2, 160 rpm), all with T_n = 1 s. supply.py
writes the mains' yaw lever arms as -L/2 and +L/2 (38.1 m), i.e. propellers 38 m off the centreline
of a ship of about 18 m beam; we place them at y = -+5 m (a shaft separation of 10 m, as on
twin-screw supply vessels), which leaves them a yaw moment 7.6 times smaller. Two stern tunnels of
the bow tunnels' size are added at x = -26 m and -30 m (0.34 L and 0.39 L aft of midships, ahead of
the propellers where stern tunnels sit), so that sway force and yaw moment can be made without the
mains.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

from cosim.vessel.library.thrusters import ThrusterSpec
from cosim.vessel.library.vessel import HullModel, LibraryVessel, SeaHullValues, matrix3

if TYPE_CHECKING:
    from cosim.vessel.library.reference import PlainNuDot

__all__ = ["SUPPLY", "SupplyPublished"]

SOURCE = ("T. I. Fossen, S. I. Sagatun, A. J. Sorensen (1996), Identification of dynamically positioned ships, "
          "Control Engineering Practice 4(3):369-376; Python Vehicle Simulator vehicles/supply.py "
          "(github.com/cybergalactic/PythonVehicleSimulator, commit 7a138c6)")


@dataclass(frozen=True)
class SupplyPublished:
    """The supply vessel's published numbers and its linear 3-DOF model. SI; rpm."""

    L: float = 76.2                       #: length between perpendiculars, m
    m: float = 6.0e6                      #: mass, kg
    g: float = 9.81                       #: m/s^2
    M_bis: tuple[tuple[float, ...], ...] = ((1.1274, 0.0, 0.0), (0.0, 1.8902, -0.0744), (0.0, -0.0744, 0.1278))
    D_bis: tuple[tuple[float, ...], ...] = ((0.0358, 0.0, 0.0), (0.0, 0.1183, -0.0124), (0.0, -0.0041, 0.0308))
    k_tunnel: float = 2.4                 #: tunnel thrust coefficient, N/rpm^2
    n_tunnel: float = 250.0               #: tunnel rpm limit
    x_bow: tuple[float, float] = (30.0, 22.0)   #: bow tunnel positions, m
    k_main: float = 17.6                  #: main propeller thrust coefficient, N/rpm^2
    n_main: float = 160.0                 #: main propeller rpm limit
    T_n: float = 1.0                      #: rpm time constant of every thruster, s

    @cached_property
    def T_inv(self) -> np.ndarray:
        return np.diag([1.0, 1.0, self.L])

    @cached_property
    def M(self) -> np.ndarray:
        """M = m T^-1 Mbis T^-1, kg, kg m, kg m^2."""
        return self.m * self.T_inv @ np.array(self.M_bis) @ self.T_inv

    @cached_property
    def D(self) -> np.ndarray:
        """D = m sqrt(g / L) T^-1 Dbis T^-1, kg/s, kg m/s, kg m^2/s."""
        return self.m * math.sqrt(self.g / self.L) * self.T_inv @ np.array(self.D_bis) @ self.T_inv

    def nu_dot(self, nu: np.ndarray, force: np.ndarray, nu_c: np.ndarray) -> np.ndarray:
        """[u_dot, v_dot, r_dot] of M nu_dot + D (nu - nu_c) = force (supply.py's 3-DOF dynamics)."""
        return np.linalg.solve(self.M, np.asarray(force, float) - self.D @ (np.asarray(nu, float) - np.asarray(nu_c, float)))

    @cached_property
    def nu_dot_plain(self) -> PlainNuDot:
        """The same equations as :meth:`nu_dot` in plain floats, ``(u, v, r, X, Y, N, u_c, v_c) -> nu_dot``:
        M^-1 and D taken once as numbers (the test reference calls it some 10^4 times per run, where
        ``np.linalg.solve``'s overhead dominates). Checked against :meth:`nu_dot` in
        ``tests/test_library_vessels.py``."""
        (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = (tuple(float(x) for x in row) for row in np.linalg.inv(self.M))
        (d00, d01, d02), (d10, d11, d12), (d20, d21, d22) = (tuple(float(x) for x in row) for row in self.D)

        def nu_dot_plain(u: float, v: float, r: float, X: float, Y: float, N: float,
                         u_c: float, v_c: float) -> tuple[float, float, float]:
            ur, vr = u - u_c, v - v_c
            f0 = X - (d00 * ur + d01 * vr + d02 * r)
            f1 = Y - (d10 * ur + d11 * vr + d12 * r)
            f2 = N - (d20 * ur + d21 * vr + d22 * r)
            return (a00 * f0 + a01 * f1 + a02 * f2, a10 * f0 + a11 * f1 + a12 * f2,
                    a20 * f0 + a21 * f1 + a22 * f2)

        return nu_dot_plain


#: our placement of what supply.py does not give (module docstring)
Y_MAIN = 5.0            #: lateral position of each main propeller, m
X_MAIN = -34.0          #: longitudinal position of the main propellers (0.45 L aft), m
X_STERN = (-26.0, -30.0)   #: the added stern tunnels, m
BEAM = 18.0             #: m (not in the source: B/L = 0.24, typical of platform supply vessels)
CB = 0.70               #: block coefficient assumed for the draft


def supply_thrusters(p: SupplyPublished | None = None) -> tuple[ThrusterSpec, ...]:
    """Tunnels (bow1, bow2 from supply.py; stern1, stern2 added) and the port and starboard mains."""
    p = p or SupplyPublished()
    half = 0.5 * math.pi
    tunnel = dict(y=0.0, alpha=half, k_fwd=p.k_tunnel, k_rev=p.k_tunnel, n_min=-p.n_tunnel, n_max=p.n_tunnel,
                  T_n=p.T_n)
    main = dict(x=X_MAIN, alpha=0.0, k_fwd=p.k_main, k_rev=p.k_main, n_min=-p.n_main, n_max=p.n_main, T_n=p.T_n)
    return (
        ThrusterSpec("bow1", "bow tunnel thruster (supply.py #1)", x=p.x_bow[0], source="supply.py", **tunnel),
        ThrusterSpec("bow2", "bow tunnel thruster (supply.py #2)", x=p.x_bow[1], source="supply.py", **tunnel),
        ThrusterSpec("stern1", "stern tunnel thruster (added, the bow tunnels' size)", x=X_STERN[0],
                     source="added: x = -0.34 L", **tunnel),
        ThrusterSpec("stern2", "stern tunnel thruster (added, the bow tunnels' size)", x=X_STERN[1],
                     source="added: x = -0.39 L", **tunnel),
        ThrusterSpec("port", "port main propeller (supply.py #4, left)", y=-Y_MAIN,
                     source="supply.py k, n_max; y = -5 m ours (supply.py: lever arm L/2)", **main),
        ThrusterSpec("stbd", "starboard main propeller (supply.py #3, right)", y=Y_MAIN,
                     source="supply.py k, n_max; y = +5 m ours (supply.py: lever arm -L/2)", **main),
    )


def _supply() -> LibraryVessel:
    p = SupplyPublished()
    draft = p.m / (1025.0 * p.L * BEAM * CB)
    hull = HullModel(M=matrix3(p.M), M_A=matrix3(np.zeros((3, 3))), D=matrix3(p.D), m=p.m, x_g=0.0, I_z=None,
                     coriolis=False, munk=False)
    return LibraryVessel(
        name="supply", title="offshore supply vessel",
        summary="76.2 m, 6000 t offshore supply vessel for low-speed DP: four tunnel thrusters, two main propellers",
        sources=(SOURCE, "T. I. Fossen (2021), Handbook of Marine Craft Hydrodynamics and Motion Control, 2nd ed., "
                         "Wiley, App. D"),
        hull=hull, thrusters=supply_thrusters(p),
        sea_hull=SeaHullValues(
            L=p.L, B=BEAM, T=draft, A_F=200.0, A_L=400.0, L_oa=82.0, c_x=0.70, c_y=0.825, c_n=0.125,
            sources=(("L", "supply.py"), ("B", "ours: 18 m (B/L = 0.24, typical of platform supply vessels)"),
                     ("T", "the displacement m / rho with a block coefficient 0.70 assumed: m / (rho L B 0.70)"),
                     ("A_F, A_L", "our estimate: a freeboard of about 3 m along the hull and a forward superstructure "
                                  "about 20 m long and 8 m high"),
                     ("L_oa", "our estimate: 1.08 L"),
                     ("c_x, c_y, c_n", "the middle of the ranges in Fossen (2021), §10.1.1 "
                                       "(0.50-0.90, 0.70-0.95, 0.05-0.20)"))),
        length=p.L, beam=BEAM, draft=draft, mass=p.m, max_speed=3.0, substeps=1,
        published=SupplyPublished,
        notes=("linear low-speed DP model: no Coriolis terms, valid below about 3 m/s",
               "M includes the added mass (no separate M_A): a current acts through D (nu - nu_c) only, as in supply.py",
               "main propellers at y = -+5 m (supply.py's yaw lever arms of L/2 = 38.1 m exceed the half-beam)",
               "two stern tunnel thrusters added (x = -26 m, -30 m) of the bow tunnels' size"))


SUPPLY = _supply()
"""The offshore supply vessel of the library (plants ``supply``, ``supply:limited``, ``supply:actuated``)."""
