"""Fossen's Otter USV (Maritime Robotics Otter, 2 m): the published model and its library vessel.

Source: T. I. Fossen, Python Vehicle Simulator, ``src/python_vehicle_simulator/vehicles/otter.py``
(github.com/cybergalactic/PythonVehicleSimulator, commit 21cae21185ca51972e96949ae84cbdd6a2d1a11e)
with the GNC functions of ``gnc.py`` (``Smtrx``, ``Hmtrx``, ``m2c``, ``Hoerner``, ``crossFlowDrag``);
Fossen (2021), *Handbook of Marine Craft Hydrodynamics and Motion Control*, 2nd ed., Wiley.

:class:`OtterPublished` builds the 6-DOF matrices from the published constants the way
``otter.py`` does (rigid-body mass about the CG moved to the origin with H(r_g), "best practice"
added mass, linear damping from the maximum speed and the yaw time constant, the Munk moment in yaw
neglected), and evaluates the horizontal-plane equations from them: nu6 = [u, v, 0, 0, 0, r] and
the surge, sway and yaw rows. This is the independent truth the FMU is tested against; the FMU
takes the 3x3 numbers of :func:`otter_hull`. :attr:`OtterPublished.nu_dot_plain` is the same
surge, sway and yaw rows in plain floats, which the test reference integrates (checked against
:meth:`OtterPublished.nu_dot`).

Why the horizontal plane: the controllers are 3-DOF (surge, sway, yaw), and heave, roll and pitch
are stiff (undamped natural periods of otter.py's restoring and mass matrices: heave 0.84 s, roll
1.0 s, pitch 0.85 s) and stable, so that over the controllers' time scales they stay near their
equilibrium; with w = p = q = 0 the surge/sway/yaw rows of the
6-DOF model are exactly the 3-DOF model with the rows and columns (u, v, r) of M, C_RB, C_A and D.
Restoring forces g(eta) act in heave, roll and pitch only (for this hull they have no surge, sway
or yaw row), and the trim ballast moment of ``otter.py`` is in pitch: both drop out.

Differences from ``otter.py`` (docs/vessels.md): its propeller speeds are in rad/s and ours in
rpm (the coefficients and limits converted); it applies C_RB to the relative velocity, we follow
Fossen (2021) eq. 10.138 (C_RB(nu) nu, and M_A nu_c_dot for a current constant in NED), which is
the same in calm water; it limits the propeller *state* at n_min..n_max, we limit the *command* (as
the paper vessel's F3 does), so that the shaft speed stays within the limits either way.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

from cosim.vessel.library.thrusters import RPM_PER_RAD_S, ThrusterSpec
from cosim.vessel.library.vessel import HullModel, LibraryVessel, SeaHullValues, matrix3

if TYPE_CHECKING:
    from cosim.vessel.library.reference import PlainNuDot

__all__ = ["OTTER", "OtterPublished", "hoerner", "otter_hull"]

SOURCE = ("T. I. Fossen, Python Vehicle Simulator, vehicles/otter.py and gnc.py "
          "(github.com/cybergalactic/PythonVehicleSimulator, commit 21cae21)")

# -- the GNC functions of Fossen (2021), written from their definitions ------------------------------
DOF3 = (0, 1, 5)
"""Indices of surge, sway and yaw in the 6-DOF vectors [u v w p q r]."""


def skew(a: np.ndarray) -> np.ndarray:
    """S(a) with S(a) b = a x b (Fossen 2021, eq. 2.9)."""
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def transform(r: np.ndarray) -> np.ndarray:
    """H(r) = [[I, S(r)^T], [0, I]]: M_CO = H^T M_CG H for r from the origin to the CG (Fossen 2021, eq. 3.29)."""
    H = np.eye(6)
    H[0:3, 3:6] = skew(r).T
    return H


def coriolis_from_mass(M: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """C(nu) of a 6x6 mass matrix (Fossen 2021, eq. 3.63: the Kirchhoff parametrisation)."""
    M = 0.5 * (M + M.T)
    a = M[0:3, 0:3] @ nu[0:3] + M[0:3, 3:6] @ nu[3:6]
    b = M[3:6, 0:3] @ nu[0:3] + M[3:6, 3:6] @ nu[3:6]
    C = np.zeros((6, 6))
    C[0:3, 3:6] = -skew(a)
    C[3:6, 0:3] = -skew(a)
    C[3:6, 3:6] = -skew(b)
    return C


#: Hoerner's 2-D cross-flow drag coefficient against B/(2T), as digitised in gnc.Hoerner
_HOERNER_B2T = (0.0109, 0.1766, 0.3530, 0.4519, 0.4728, 0.4929, 0.4933, 0.5585, 0.6464, 0.8336,
                0.9880, 1.3081, 1.6392, 1.8600, 2.3129, 2.6000, 3.0088, 3.4508, 3.7379, 4.0031)
_HOERNER_CD = (1.9661, 1.9657, 1.8976, 1.7872, 1.5837, 1.2786, 1.2108, 1.0836, 0.9986, 0.8796,
               0.8284, 0.7599, 0.6914, 0.6571, 0.6307, 0.5962, 0.5868, 0.5859, 0.5599, 0.5593)


def hoerner(B: float, T: float) -> float:
    """Hoerner's 2-D cross-flow drag coefficient of a section of beam B and draft T (linear interpolation)."""
    return float(np.interp(B / (2.0 * T), _HOERNER_B2T, _HOERNER_CD))


# -- the published model ----------------------------------------------------------------------------
@dataclass(frozen=True)
class OtterPublished:
    """The Otter's published constants (otter.py) and the 6-DOF matrices built from them. SI; rad/s."""

    L: float = 2.0                        #: length, m
    B: float = 1.08                       #: beam, m
    m: float = 55.0                       #: hull mass, kg
    mp: float = 25.0                      #: payload, kg
    r_p: tuple[float, float, float] = (0.0, 0.0, -0.35)    #: payload position, m
    r_g_hull: tuple[float, float, float] = (0.2, 0.0, -0.2)  #: CG of the hull alone, m
    T_yaw: float = 1.0                    #: time constant in yaw, s
    U_max: float = 6 * 0.5144             #: maximum speed (6 knots), m/s
    B_pont: float = 0.25                  #: beam of one pontoon, m
    y_pont: float = 0.395                 #: pontoon centreline to waterline centroid, m
    Cb_pont: float = 0.4                  #: pontoon block coefficient
    rho: float = 1025.0                   #: water density (hull), kg/m^3
    rho_cf: float = 1026.0                #: water density in crossFlowDrag, kg/m^3
    g: float = 9.81                       #: m/s^2
    strips: int = 20                      #: crossFlowDrag's number of strips
    yaw_quadratic: float = 10.0           #: nonlinear yaw damping -yaw_quadratic D_66 |r| r
    k_pos: float = 0.02216 / 2            #: forward bollard thrust coefficient, one propeller, N/(rad/s)^2
    k_neg: float = 0.01289 / 2            #: reverse thrust coefficient, N/(rad/s)^2
    bollard_fwd: float = 24.4             #: bollard pull of both propellers forward, kgf
    bollard_rev: float = 13.6             #: bollard pull of both propellers astern, kgf
    T_n: float = 1.0                      #: propeller time constant, s

    @cached_property
    def r_g(self) -> np.ndarray:
        """CG of hull and payload, m."""
        return (self.m * np.array(self.r_g_hull) + self.mp * np.array(self.r_p)) / (self.m + self.mp)

    @cached_property
    def draft(self) -> float:
        """T = nabla / (2 Cb B_pont L), m: the displacement on two pontoons."""
        nabla = (self.m + self.mp) / self.rho
        return nabla / (2.0 * self.Cb_pont * self.B_pont * self.L)

    @cached_property
    def I_g(self) -> np.ndarray:
        """Inertia dyadic about the CG: hull radii of gyration 0.4 B, 0.25 L, 0.25 L, and the payload."""
        Ig_cg = self.m * np.diag([(0.4 * self.B) ** 2, (0.25 * self.L) ** 2, (0.25 * self.L) ** 2])
        Srg, Srp = skew(self.r_g), skew(np.array(self.r_p))
        return Ig_cg - self.m * Srg @ Srg - self.mp * Srp @ Srp

    @cached_property
    def M_RB(self) -> np.ndarray:
        """Rigid-body mass matrix about the origin, H(r_g)^T diag((m + mp) I, I_g) H(r_g)."""
        M_cg = np.zeros((6, 6))
        M_cg[0:3, 0:3] = (self.m + self.mp) * np.eye(3)
        M_cg[3:6, 3:6] = self.I_g
        H = transform(self.r_g)
        return H.T @ M_cg @ H

    @cached_property
    def M_A(self) -> np.ndarray:
        """Added mass "best practice": -diag(X_udot .. N_rdot) with X_udot = -0.1 m, Y_vdot = -1.5 m,
        Z_wdot = -m, K_pdot = -0.2 I_x, M_qdot = -0.8 I_y, N_rdot = -1.7 I_z (hull mass m, I_g)."""
        Ig = self.I_g
        return np.diag([0.1 * self.m, 1.5 * self.m, 1.0 * self.m, 0.2 * Ig[0, 0], 0.8 * Ig[1, 1], 1.7 * Ig[2, 2]])

    @cached_property
    def M(self) -> np.ndarray:
        return self.M_RB + self.M_A

    @cached_property
    def D(self) -> np.ndarray:
        """Linear damping, 6x6. The horizontal-plane entries: X_u = -24.4 g / U_max (the bollard pull
        balances the damping at the maximum speed), Y_v = 0, N_r = -M_66 / T_yaw; heave, roll and
        pitch from relative damping ratios 0.3, 0.2, 0.4 (they do not enter the 3-DOF model)."""
        D = np.zeros((6, 6))
        D[0, 0] = 24.4 * self.g / self.U_max
        D[5, 5] = self.M[5, 5] / self.T_yaw
        return D

    @cached_property
    def Cd_2D(self) -> float:
        """Hoerner's cross-flow coefficient of one pontoon (beam B_pont, draft T)."""
        return hoerner(self.B_pont, self.draft)

    @cached_property
    def H_g(self) -> np.ndarray:
        """H(r_g), the transformation from the CG to the origin."""
        return transform(self.r_g)

    def C_RB(self, nu: np.ndarray) -> np.ndarray:
        """Rigid-body Coriolis matrix about the origin: H^T diag((m + mp) S(nu_2), -S(I_g nu_2)) H."""
        C_cg = np.zeros((6, 6))
        C_cg[0:3, 0:3] = (self.m + self.mp) * skew(nu[3:6])
        C_cg[3:6, 3:6] = -skew(self.I_g @ nu[3:6])
        return self.H_g.T @ C_cg @ self.H_g

    def C_A(self, nu_r: np.ndarray) -> np.ndarray:
        """Added-mass Coriolis matrix of M_A with the Munk moment in yaw neglected (C_A[5, 0] = C_A[5, 1] = 0)."""
        C = coriolis_from_mass(self.M_A, nu_r)
        C[5, 0] = 0.0
        C[5, 1] = 0.0
        return C

    @cached_property
    def stations(self) -> np.ndarray:
        """crossFlowDrag's n + 1 stations x = -L/2 .. L/2, each dx = L/n wide, m."""
        return -0.5 * self.L + (self.L / self.strips) * np.arange(self.strips + 1)

    def cross_flow(self, nu_r: np.ndarray) -> np.ndarray:
        """Strip-theory cross-flow drag: -1/2 rho T C_d sum over the stations of |v + x r| (v + x r) dx,
        and its moment (Fossen 2021, §6.7; gnc.crossFlowDrag)."""
        k = 0.5 * self.rho_cf * self.draft * self.Cd_2D * (self.L / self.strips)
        x = self.stations
        w = nu_r[1] + x * nu_r[5]
        q = np.abs(w) * w
        tau = np.zeros(6)
        tau[1] = -k * q.sum()
        tau[5] = -k * (x @ q)
        return tau

    def damping(self, nu_r: np.ndarray) -> np.ndarray:
        """D nu_r plus the nonlinear yaw damping yaw_quadratic D_66 |r| r, minus the cross-flow drag."""
        d = self.D @ nu_r
        d[5] += self.yaw_quadratic * self.D[5, 5] * abs(nu_r[5]) * nu_r[5]
        return d - self.cross_flow(nu_r)

    # -- the horizontal-plane equations (3-DOF interface of reference.PublishedHull) --------------------
    def nu_dot(self, nu: np.ndarray, force: np.ndarray, nu_c: np.ndarray) -> np.ndarray:
        """Body acceleration [u_dot, v_dot, r_dot] for total force ``force`` (X, Y, N) and current ``nu_c``
        (BODY, [u_c, v_c, 0]): the surge, sway and yaw rows of the 6-DOF model at w = p = q = 0."""
        nu6 = np.array([nu[0], nu[1], 0.0, 0.0, 0.0, nu[2]])
        nuc6 = np.array([nu_c[0], nu_c[1], 0.0, 0.0, 0.0, 0.0])
        nur6 = nu6 - nuc6
        nucdot6 = np.array([nu[2] * nu_c[1], -nu[2] * nu_c[0], 0.0, 0.0, 0.0, 0.0])
        # C_RB(nu) nu = H^T C_CG(nu) (H nu), as matrix-vector products (the matrices of C_RB above)
        C_cg = np.zeros((6, 6))
        C_cg[0:3, 0:3] = (self.m + self.mp) * skew(nu6[3:6])
        C_cg[3:6, 3:6] = -skew(self.I_g @ nu6[3:6])
        crb = self.H_g.T @ (C_cg @ (self.H_g @ nu6))
        n6 = crb + self.C_A(nur6) @ nur6 + self.damping(nur6) - self.M_A @ nucdot6
        return self.M3_inv @ (np.asarray(force, float) - n6[list(DOF3)])

    @cached_property
    def nu_dot_plain(self) -> PlainNuDot:
        """The same surge, sway and yaw equations as :meth:`nu_dot`, written out in plain floats for
        w = p = q = 0: ``nu_dot_plain(u, v, r, X, Y, N, u_c, v_c) -> (u_dot, v_dot, r_dot)``.

        :meth:`nu_dot` multiplies 6x6 matrices (numpy's per-call overhead, ~90 us) where the test
        reference evaluates it some 10^5 times per run; here every constant is taken once from the
        6-DOF matrices and the velocity-dependent terms are the products those matrices make with
        nu6 = [u, v, 0, 0, 0, r] (Fossen 2021, §6.5 and eq. 10.138), term by term:

        * C_RB(nu) nu = H^T C_CG (H nu): the CG moves at v_g = [u - y_g r, v + x_g r, 0], so the
          force is (m + mp) omega x v_g and the yaw moment (r_g x F)_z; omega x (I_g omega) has no
          z component;
        * C_A(nu_r) nu_r of eq. 3.63 with a = M_A[0:3, :] nu_r6: [-r a_y, r a_x, 0] (its yaw row is
          the Munk moment, neglected, and omega x (M_A omega) = 0);
        * D nu_r + yaw_quadratic D_66 |r| r - the strips' cross-flow drag;
        * - M_A nu_c_dot with nu_c_dot = [r v_c, -r u_c, 0] (a current constant in NED);

        then M3^-1 (tau - n). ``tests/test_library_vessels.py`` checks it against :meth:`nu_dot`
        at random states, currents and forces (relative 1e-13).
        """
        mt = self.m + self.mp
        xg, yg = float(self.r_g[0]), float(self.r_g[1])
        MA = 0.5 * (self.M_A + self.M_A.T)
        ax_u, ax_v, ax_r = (float(MA[0, j]) for j in DOF3)
        ay_u, ay_v, ay_r = (float(MA[1, j]) for j in DOF3)
        # M_A nu_c_dot, rows u, v, r: columns u and v of M_A (nu_c_dot has no yaw component)
        (cu_u, cu_v), (cv_u, cv_v), (cr_u, cr_v) = ((float(self.M_A[i, 0]), float(self.M_A[i, 1])) for i in DOF3)
        (d00, d01, d02), (d10, d11, d12), (d20, d21, d22) = (
            tuple(float(self.D[i, j]) for j in DOF3) for i in DOF3)
        nrr = self.yaw_quadratic * float(self.D[5, 5])
        k = 0.5 * self.rho_cf * self.draft * self.Cd_2D * (self.L / self.strips)
        stations = tuple(float(x) for x in self.stations)
        (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = (tuple(float(x) for x in row) for row in self.M3_inv)

        def nu_dot_plain(u: float, v: float, r: float, X: float, Y: float, N: float,
                         u_c: float, v_c: float) -> tuple[float, float, float]:
            ur, vr = u - u_c, v - v_c
            # C_RB(nu) nu
            fx = -mt * r * (v + xg * r)
            fy = mt * r * (u - yg * r)
            n0, n1, n2 = fx, fy, xg * fy - yg * fx
            # C_A(nu_r) nu_r, Munk moment neglected
            n0 -= r * (ay_u * ur + ay_v * vr + ay_r * r)
            n1 += r * (ax_u * ur + ax_v * vr + ax_r * r)
            # D nu_r and the nonlinear yaw damping
            n0 += d00 * ur + d01 * vr + d02 * r
            n1 += d10 * ur + d11 * vr + d12 * r
            n2 += d20 * ur + d21 * vr + d22 * r + nrr * abs(r) * r
            # minus the cross-flow drag (-k sum |w| w, -k sum x |w| w over the stations)
            sy = sn = 0.0
            for x in stations:
                w = vr + x * r
                q = abs(w) * w
                sy += q
                sn += x * q
            n1 += k * sy
            n2 += k * sn
            # minus M_A nu_c_dot
            ucd, vcd = r * v_c, -r * u_c
            n0 -= cu_u * ucd + cu_v * vcd
            n1 -= cv_u * ucd + cv_v * vcd
            n2 -= cr_u * ucd + cr_v * vcd
            f0, f1, f2 = X - n0, Y - n1, N - n2
            return (a00 * f0 + a01 * f1 + a02 * f2, a10 * f0 + a11 * f1 + a12 * f2,
                    a20 * f0 + a21 * f1 + a22 * f2)

        return nu_dot_plain

    @cached_property
    def M3(self) -> np.ndarray:
        """The rows and columns (u, v, r) of M."""
        return self.M[np.ix_(list(DOF3), list(DOF3))]

    @cached_property
    def M3_inv(self) -> np.ndarray:
        return np.linalg.inv(self.M3)

    # -- propellers, converted to rpm ------------------------------------------------------------------
    @property
    def n_max_rad(self) -> float:
        """Largest forward propeller speed: k_pos n_max^2 = half the forward bollard pull, rad/s."""
        return math.sqrt(0.5 * self.bollard_fwd * self.g / self.k_pos)

    @property
    def n_min_rad(self) -> float:
        """Largest reverse propeller speed (negative), rad/s."""
        return -math.sqrt(0.5 * self.bollard_rev * self.g / self.k_neg)


def otter_hull(p: OtterPublished | None = None) -> HullModel:
    """The 3x3 numbers of the FMU's hull model: rows and columns (u, v, r) of the published matrices."""
    p = p or OtterPublished()
    idx = list(DOF3)
    sub = lambda A: matrix3(np.asarray(A)[np.ix_(idx, idx)])  # noqa: E731
    M_RB = p.M_RB
    return HullModel(
        M=sub(p.M), M_A=sub(p.M_A), D=sub(p.D), m=p.m + p.mp, x_g=float(p.r_g[0]), I_z=float(M_RB[5, 5]),
        coriolis=True, munk=False, N_rr=-p.yaw_quadratic * float(p.D[5, 5]),
        cf_L=p.L, cf_T=p.draft, cf_Cd=p.Cd_2D, cf_rho=p.rho_cf, cf_strips=p.strips)


def otter_thrusters(p: OtterPublished | None = None) -> tuple[ThrusterSpec, ...]:
    """The two stern propellers (left n1 at y = -y_pont, right n2 at y = +y_pont), in rpm.

    otter.py gives their lateral lever arms only; a thrust along x makes no moment from its x, which
    is set to the pontoons' sterns (x = -L/2) for the listing and the figures."""
    p = p or OtterPublished()
    k = 1.0 / RPM_PER_RAD_S ** 2          # N/(rad/s)^2 -> N/rpm^2
    src = "otter.py: k_pos, k_neg (bollard tests), n_max, n_min, T_n, l1 = -y_pont, l2 = y_pont"
    return tuple(ThrusterSpec(name, desc, x=-0.5 * p.L, y=y, alpha=0.0, k_fwd=p.k_pos * k, k_rev=p.k_neg * k,
                              n_min=p.n_min_rad * RPM_PER_RAD_S, n_max=p.n_max_rad * RPM_PER_RAD_S,
                              T_n=p.T_n, source=src)
                 for name, desc, y in (("port", "left propeller (otter.py n1)", -p.y_pont),
                                       ("stbd", "right propeller (otter.py n2)", p.y_pont)))


def _otter() -> LibraryVessel:
    p = OtterPublished()
    return LibraryVessel(
        name="otter", title="Otter USV",
        summary="Maritime Robotics Otter: 2 m catamaran USV, two fixed stern propellers (no sway force)",
        sources=(SOURCE, "T. I. Fossen (2021), Handbook of Marine Craft Hydrodynamics and Motion Control, 2nd ed., Wiley"),
        hull=otter_hull(p), thrusters=otter_thrusters(p),
        sea_hull=SeaHullValues(
            L=p.L, B=p.B, T=p.draft, A_F=0.38, A_L=0.70, L_oa=p.L, c_x=0.70, c_y=0.825, c_n=0.125,
            sources=(("L, B", "otter.py"), ("T", "otter.py: the draft of the displacement on two pontoons"),
                     ("A_F, A_L", "our estimate: about 0.35 m of pontoon, deck and mast above the waterline over the "
                                  "beam (1.08 m) and the length (2.0 m)"),
                     ("L_oa", "otter.py's L"),
                     ("c_x, c_y, c_n", "the middle of the ranges in Fossen (2021), §10.1.1 "
                                       "(0.50-0.90, 0.70-0.95, 0.05-0.20)"))),
        length=p.L, beam=p.B, draft=p.draft, mass=p.m + p.mp, max_speed=p.U_max, substeps=1,
        published=OtterPublished,
        notes=("horizontal-plane (3-DOF) part of the published 6-DOF model: heave, roll and pitch are stiff and "
               "stable and the controllers are 3-DOF",
               "propeller speeds in rpm (otter.py: rad/s): k and the limits converted",
               "the rpm command is limited (otter.py limits the propeller state), as the paper vessel's F3",
               "a current enters as in Fossen (2021) eq. 10.138 (otter.py applies C_RB to the relative velocity)"))


OTTER = _otter()
"""The Otter USV of the library (plants ``otter``, ``otter:limited``, ``otter:actuated``)."""
