"""The 3-DOF surface-vessel model of docs/model.md in Python (Fossen's notation, ASCII-spelled).

This is the *reference* implementation of the plant equations: the C sources in ``fmus/src``
implement the same equations for the FMUs, and the tests integrate this module with
``scipy.integrate.solve_ivp`` as the independent truth the FMUs are checked against. The
controllers take their nominal model (M_hat, D_hat) from :class:`VesselParameters` so that no
model constant is copied into a controller.

State nu = [u, v, r] (m/s, m/s, rad/s) in BODY; eta = [x, y, psi] (m, m, rad) in NED.

    eta_dot = J(psi) nu                                   (paper eq. 1-2)
    M nu_dot + C(nu) nu + D(nu) nu = tau + tau_ext        (paper eq. 3)

:class:`MatrixODE` is the matrix plant, the linear model of any vessel with M, D and a constant
force f0 given as numbers (a design file or an identified model):

    M nu_dot + D nu = tau + tau_ext + M a_ext + f0
"""
from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import cast

import numpy as np

from cosim.vessel.names import FIDELITIES, NOMINAL_OPTIONS

"""The plant fidelity ladder F0..F3 (docs/model.md), by name."""


@dataclass(frozen=True)
class VesselParameters:
    """Table 2 of the paper with its garbled labels resolved (docs/model.md).

    Hydrodynamic derivatives follow SNAME/Fossen sign conventions (added mass and damping
    derivatives are negative; ``N_vv`` > 0 is kept as published).
    """

    m: float = 125.37        #: mass, kg
    x_g: float = 0.232       #: longitudinal centre of gravity, m
    I_z: float = 1.5         #: yaw moment of inertia, kg m^2
    X_udot: float = -3.5     #: added mass in surge, kg
    Y_vdot: float = -41.55   #: added mass in sway, kg
    Y_rdot: float = -14.0    #: sway-yaw added mass, kg m
    N_vdot: float = -14.0    #: yaw-sway added mass, kg m (= Y_rdot, fore-aft symmetry)
    N_rdot: float = -28.0    #: added inertia in yaw, kg m^2
    X_u: float = -4.27       #: linear surge damping, kg/s
    Y_v: float = -25.63      #: linear sway damping, kg/s
    Y_r: float = -19.44      #: sway-yaw linear damping, kg m/s
    N_v: float = -19.44      #: yaw-sway linear damping, kg m/s (= Y_r at low speed)
    N_r: float = -32.65      #: linear yaw damping, kg m^2/s
    X_uu: float = -6.822     #: quadratic surge damping X_|u|u, kg/m
    Y_vv: float = -71.0      #: quadratic sway damping Y_|v|v, kg/m
    Y_rr: float = -35.52     #: Y_|r|r, kg m
    N_vv: float = 20.6       #: N_|v|v, kg m (positive as published)
    N_rr: float = -11.52     #: N_|r|r, kg m^2

    # -- matrices ----------------------------------------------------------------------
    @property
    def M_RB(self) -> np.ndarray:
        """Rigid-body mass matrix, kg / kg m / kg m^2 (not positive definite: I_z < m x_g^2)."""
        m, mx = self.m, self.m * self.x_g
        return np.array([[m, 0.0, 0.0], [0.0, m, mx], [0.0, mx, self.I_z]])

    @property
    def M_A(self) -> np.ndarray:
        """Added-mass matrix M_A = -[[X_udot,0,0],[0,Y_vdot,Y_rdot],[0,N_vdot,N_rdot]]."""
        return -np.array([[self.X_udot, 0.0, 0.0],
                          [0.0, self.Y_vdot, self.Y_rdot],
                          [0.0, self.N_vdot, self.N_rdot]])

    @property
    def M(self) -> np.ndarray:
        """Total mass matrix M = M_RB + M_A (positive definite)."""
        return self.M_RB + self.M_A

    @property
    def D_L(self) -> np.ndarray:
        """Linear damping matrix, kg/s / kg m/s / kg m^2/s."""
        return -np.array([[self.X_u, 0.0, 0.0],
                          [0.0, self.Y_v, self.Y_r],
                          [0.0, self.N_v, self.N_r]])

    def D_NL(self, nu: np.ndarray) -> np.ndarray:
        """Quadratic (nonlinear) damping matrix D_NL(nu)."""
        u, v, r = nu
        return -np.array([[self.X_uu * abs(u), 0.0, 0.0],
                          [0.0, self.Y_vv * abs(v), self.Y_rr * abs(r)],
                          [0.0, self.N_vv * abs(v), self.N_rr * abs(r)]])

    def C_RB(self, nu: np.ndarray) -> np.ndarray:
        """Fossen's rigid-body Coriolis-centripetal matrix (the paper's eq. 4b is incomplete)."""
        u, v, r = nu
        m, xg = self.m, self.x_g
        c = m * (xg * r + v)
        return np.array([[0.0, 0.0, -c], [0.0, 0.0, m * u], [c, -m * u, 0.0]])

    def C_A(self, nu: np.ndarray) -> np.ndarray:
        """Fossen's added-mass Coriolis-centripetal matrix."""
        u, v, r = nu
        a = self.Y_vdot * v + self.Y_rdot * r
        b = self.X_udot * u
        return np.array([[0.0, 0.0, a], [0.0, 0.0, -b], [-a, b, 0.0]])

    # -- the controllers' nominal (design) models, docs/controllers.md ----------------------------
    def nominal_model(self, option: str = "paper") -> tuple[np.ndarray, np.ndarray]:
        """Return (M_hat, D_hat) for a nominal-model option of docs/controllers.md.

        ``paper``: (diag(m, m, I_z), diag(-X_u, -Y_v, -N_r)) as Assumption 1;
        ``diagonal``: (diag of M_RB + M_A, same D_hat); ``full``: (M_RB + M_A, full D_L).
        """
        D_diag = np.diag([-self.X_u, -self.Y_v, -self.N_r])
        if option == "paper":
            return np.diag([self.m, self.m, self.I_z]), D_diag
        if option == "diagonal":
            return np.diag(np.diag(self.M)), D_diag
        if option == "full":
            return self.M.copy(), self.D_L.copy()
        from cosim.core.errors import ConfigError
        raise ConfigError(f"unknown nominal model {option!r}; choose one of {', '.join(NOMINAL_OPTIONS)}")

    def replace(self, **changes: float) -> VesselParameters:
        """A copy with some parameters changed (e.g. for Monte Carlo perturbations)."""
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict[str, float]:
        """Parameter values by their FMU names (docs/model.md FMU interface)."""
        return dataclasses.asdict(self)

    def hull_scaled(self, k: float) -> VesselParameters:
        """The same hull length with ``k`` times the displacement: beam and draft times sqrt(k).

        A plausible vessel of another weight class (docs/design_models.md, "A vessel unlike the
        paper's"): mass and yaw inertia grow with the displacement (m ~ L B T, I_z = m r_z^2 with
        r_z ~ L), and so do the added masses (strip theory: sway added mass per metre ~ T^2, Y_rdot
        and N_rdot its moments along the unchanged length; surge added mass ~ the displacement):
        M = k M_0 exactly. The linear damping follows the wetted and lateral areas, L (B + 2T) and
        L T, both ~ sqrt(k); the quadratic (cross-flow) drag in sway and yaw the lateral area,
        ~ sqrt(k); the quadratic surge drag the frontal area B T, ~ k. x_g (a fraction of L) is
        unchanged. The time constants M / D grow as sqrt(k): a heavier hull answers more slowly.
        """
        if not (math.isfinite(k) and k > 0.0):
            from cosim.core.errors import ConfigError
            raise ConfigError(f"hull scale must be a positive number, got {k!r}")
        s = math.sqrt(k)
        return self.replace(
            m=k * self.m, I_z=k * self.I_z, X_udot=k * self.X_udot, Y_vdot=k * self.Y_vdot,
            Y_rdot=k * self.Y_rdot, N_vdot=k * self.N_vdot, N_rdot=k * self.N_rdot,
            X_u=s * self.X_u, Y_v=s * self.Y_v, Y_r=s * self.Y_r, N_v=s * self.N_v, N_r=s * self.N_r,
            X_uu=k * self.X_uu, Y_vv=s * self.Y_vv, Y_rr=s * self.Y_rr, N_vv=s * self.N_vv,
            N_rr=s * self.N_rr)



PARAMETER_NAMES = tuple(f.name for f in dataclasses.fields(VesselParameters))
"""Table 2 parameters, ASCII-named as the FMU parameters are."""


@dataclass(frozen=True)
class ThrusterLayout:
    """F3 ``actuated``: port/starboard stern thrusters and a bow tunnel thruster (not in the paper).

    Values are chosen for a 2.53 m, 125 kg vessel driven along the paper's references, which ask
    for surge forces near 1 kN at 10 m/s; they are FMU parameters and documented in
    ``docs/model.md``. Thrust of thruster i is ``T_i = k_i n_i |n_i|`` (n in rpm), limited to
    ``[-T_max_i, T_max_i]``; rpm follows the command with a first-order lag ``T_motor``.

    Geometry (BODY frame, x forward, y starboard): port at (x_stern, -y_stern) and starboard at
    (x_stern, +y_stern) push along x; the bow thruster at (x_bow, 0) pushes along y. Hence
        X = T_port + T_stbd,  Y = T_bow,  N = y_stern (T_port - T_stbd) + x_bow T_bow.
    """

    x_stern: float = -1.1        #: m
    y_stern: float = 0.25        #: m
    x_bow: float = 1.0           #: m
    k_stern: float = 1.2e-4      #: N/rpm^2  (1080 N at 3000 rpm)
    k_bow: float = 4.0e-5        #: N/rpm^2  (360 N at 3000 rpm)
    n_max: float = 3000.0        #: rpm limit of every thruster
    T_max_stern: float = 1000.0  #: N
    T_max_bow: float = 300.0     #: N
    T_motor: float = 0.05        #: first-order motor time constant, s

    @property
    def B_thr(self) -> np.ndarray:
        """Thrust configuration matrix: tau = B_thr @ [T_port, T_stbd, T_bow]."""
        return np.array([[1.0, 1.0, 0.0],
                         [0.0, 0.0, 1.0],
                         [self.y_stern, -self.y_stern, self.x_bow]])

    @property
    def k(self) -> np.ndarray:
        return np.array([self.k_stern, self.k_stern, self.k_bow])

    @property
    def T_max(self) -> np.ndarray:
        return np.array([self.T_max_stern, self.T_max_stern, self.T_max_bow])


PlainNuDot = Callable[[float, float, float, float, float, float], tuple[float, float, float]]
"""``nu_dot(u, v, r, X, Y, N) -> (u_dot, v_dot, r_dot)`` in plain floats (SI, FRD)."""

PlainNuDotInCurrent = Callable[[float, float, float, float, float, float, float, float], tuple[float, float, float]]
"""``nu_dot(u, v, r, X, Y, N, u_c, v_c) -> (u_dot, v_dot, r_dot)``, the current [u_c, v_c, 0] in BODY."""


def plain_nu_dot_in_current(p: VesselParameters) -> PlainNuDotInCurrent:
    """F2's and F3's body acceleration ``nu_dot(u, v, r, X, Y, N, u_c, v_c)`` in plain floats.

    The same equations as :meth:`VesselODE.nu_dot` with fidelity ``actuated`` (Fossen 2021,
    eq. 10.138, a current nu_c = [u_c, v_c, 0] in BODY constant in NED):
    M nu_dot + C_RB(nu) nu + C_A(nu_r) nu_r + (D_L + D_NL(nu_r)) nu_r - M_A nu_c_dot = tau with
    nu_r = nu - nu_c and nu_c_dot = [r v_c, -r u_c, 0]; with u_c = v_c = 0 they are F2's
    (``nonlinear``), to the bit. Without numpy: the PythonFMU test vessels call it sixteen times per
    step and the tests' DOP853 reference ~10^5 times per run, where a numpy call's overhead dominates.
    """
    m, xg = p.m, p.x_g
    X_udot, Y_vdot, Y_rdot, N_vdot = p.X_udot, p.Y_vdot, p.Y_rdot, p.N_vdot
    X_u, Y_v, Y_r, N_v, N_r = p.X_u, p.Y_v, p.Y_r, p.N_v, p.N_r
    X_uu, Y_vv, Y_rr, N_vv, N_rr = p.X_uu, p.Y_vv, p.Y_rr, p.N_vv, p.N_rr
    mi = [[float(v) for v in row] for row in np.linalg.inv(p.M)]
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = mi

    def nu_dot(u: float, v: float, r: float, X: float, Y: float, N: float,
               u_c: float = 0.0, v_c: float = 0.0) -> tuple[float, float, float]:
        ur, vr = u - u_c, v - v_c
        c = m * (xg * r + v)
        a = Y_vdot * vr + Y_rdot * r
        b = X_udot * ur
        # C_RB(nu) nu + C_A(nu_r) nu_r + (D_L + D_NL(nu_r)) nu_r, row by row
        n0 = -c * r + a * r - (X_u + X_uu * abs(ur)) * ur
        n1 = m * u * r - b * r - (Y_v + Y_vv * abs(vr)) * vr - (Y_r + Y_rr * abs(r)) * r
        n2 = c * u - m * u * v - a * ur + b * vr - (N_v + N_vv * abs(vr)) * vr - (N_r + N_rr * abs(r)) * r
        # - M_A nu_c_dot, M_A = -[[X_udot, 0, 0], [0, Y_vdot, Y_rdot], [0, N_vdot, N_rdot]]
        n0 += X_udot * r * v_c
        n1 -= Y_vdot * r * u_c
        n2 -= N_vdot * r * u_c
        f0, f1, f2 = X - n0, Y - n1, N - n2
        return (a00 * f0 + a01 * f1 + a02 * f2, a10 * f0 + a11 * f1 + a12 * f2, a20 * f0 + a21 * f1 + a22 * f2)

    return nu_dot


def plain_nu_dot(p: VesselParameters) -> PlainNuDot:
    """F2's body acceleration ``nu_dot(u, v, r, X, Y, N)`` in plain floats, for Python plant FMUs:
    :func:`plain_nu_dot_in_current` in calm water (M nu_dot + C_RB nu + C_A nu + (D_L + D_NL) nu = tau)."""
    # the same function: its current's arguments default to 0, so no wrapper call per evaluation
    # (16 per doStep); the cast says what the alias of the 8-argument form cannot
    return cast(PlainNuDot, plain_nu_dot_in_current(p))


def plain_rk4(nu_dot: Callable[[float, float, float, float, float, float], tuple[float, float, float]],
              x: tuple[float, ...], force: tuple[float, float, float], dt: float,
              substeps: int) -> tuple[float, ...]:
    """Classical RK4 of [u, v, r, x, y, psi] (FRD/NED, SI) over ``dt`` s in ``substeps`` steps,
    the force held: the Python plant FMUs' doStep, in plain floats (see :func:`plain_nu_dot`)."""
    X, Y, N = force
    cos, sin = math.cos, math.sin
    n = max(1, int(substeps))
    h = dt / n
    h2, h6 = 0.5 * h, h / 6.0
    u, v, r, xn, ye, psi = x
    # written out, stage by stage, with the operations of the tuple form in the same order (the
    # same floats): the PythonFMU test vessels spend most of a test's time here, and generator
    # expressions over 6-tuples cost as much again as the arithmetic
    for _ in range(n):
        a1, b1, c1 = nu_dot(u, v, r, X, Y, N)
        c, s = cos(psi), sin(psi)
        d1, e1, f1 = c * u - s * v, s * u + c * v, r
        u2, v2, r2, p2 = u + h2 * a1, v + h2 * b1, r + h2 * c1, psi + h2 * f1
        a2, b2, c2 = nu_dot(u2, v2, r2, X, Y, N)
        c, s = cos(p2), sin(p2)
        d2, e2, f2 = c * u2 - s * v2, s * u2 + c * v2, r2
        u3, v3, r3, p3 = u + h2 * a2, v + h2 * b2, r + h2 * c2, psi + h2 * f2
        a3, b3, c3 = nu_dot(u3, v3, r3, X, Y, N)
        c, s = cos(p3), sin(p3)
        d3, e3, f3 = c * u3 - s * v3, s * u3 + c * v3, r3
        u4, v4, r4, p4 = u + h * a3, v + h * b3, r + h * c3, psi + h * f3
        a4, b4, c4 = nu_dot(u4, v4, r4, X, Y, N)
        c, s = cos(p4), sin(p4)
        d4, e4, f4 = c * u4 - s * v4, s * u4 + c * v4, r4
        u = u + h6 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        v = v + h6 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
        r = r + h6 * (c1 + 2.0 * c2 + 2.0 * c3 + c4)
        xn = xn + h6 * (d1 + 2.0 * d2 + 2.0 * d3 + d4)
        ye = ye + h6 * (e1 + 2.0 * e2 + 2.0 * e3 + e4)
        psi = psi + h6 * (f1 + 2.0 * f2 + 2.0 * f3 + f4)
    return (u, v, r, xn, ye, psi)


@functools.cache
def _plain_terms(fidelity: str, p: VesselParameters, th: ThrusterLayout) -> tuple[
        PlainNuDotInCurrent, np.ndarray, tuple[tuple[float, ...], tuple[float, ...], tuple[tuple[float, ...], ...], float]]:
    """What :meth:`VesselODE.held_rhs` needs of a fidelity's model, built once per (frozen) parameter
    set: its plain ``nu_dot``, the M of a_ext and F3's thruster constants (k, T_max, B_thr, T_motor)."""
    if fidelity in ("nominal", "linear"):
        M, D = (np.diag([p.m, p.m, p.I_z]), np.diag([-p.X_u, -p.Y_v, -p.N_r])) if fidelity == "nominal" \
            else (p.M, p.D_L)
        (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = (tuple(float(x) for x in row) for row in np.linalg.inv(M))
        (d00, d01, d02), (d10, d11, d12), (d20, d21, d22) = (tuple(float(x) for x in row) for row in D)

        def linear(u: float, v: float, r: float, X: float, Y: float, N: float,
                   u_c: float, v_c: float) -> tuple[float, float, float]:
            """M^-1 (tau - D nu): F0 and F1 (no current)."""
            f0 = X - (d00 * u + d01 * v + d02 * r)
            f1 = Y - (d10 * u + d11 * v + d12 * r)
            f2 = N - (d20 * u + d21 * v + d22 * r)
            return (a00 * f0 + a01 * f1 + a02 * f2, a10 * f0 + a11 * f1 + a12 * f2,
                    a20 * f0 + a21 * f1 + a22 * f2)
        nu_dot: PlainNuDotInCurrent = linear
    else:
        M, nu_dot = p.M, plain_nu_dot_in_current(p)
    rows = lambda A: tuple(tuple(float(x) for x in row) for row in A)  # noqa: E731
    return nu_dot, M, (tuple(float(x) for x in th.k), tuple(float(x) for x in th.T_max), rows(th.B_thr), th.T_motor)


def J(psi: float) -> np.ndarray:
    """Planar rotation BODY -> NED (paper eq. 2)."""
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def held_state_derivative(nu_dot: PlainNuDotInCurrent, u: float, v: float, r: float, psi: float, X: float,
                          Y: float, N: float, speed: float, beta: float, n_dot: list[float]) -> list[float]:
    """[u_dot, v_dot, r_dot, x_dot, y_dot, psi_dot, *n_dot] of a 3-DOF hull in a current of ``speed``
    m/s flowing towards ``beta`` (NED, rad; constant in NED, [u_c, v_c, 0] in BODY at heading psi),
    with the force (X, Y, N) and the shaft accelerations ``n_dot`` already summed: the plain-float
    references' common tail (:meth:`VesselODE.held_rhs`, the library's ``ReferenceODE.held_rhs``)."""
    if speed:
        u_c, v_c = speed * math.cos(beta - psi), speed * math.sin(beta - psi)
    else:
        u_c = v_c = 0.0
    ud, vd, rd = nu_dot(u, v, r, X, Y, N, u_c, v_c)
    c, s = math.cos(psi), math.sin(psi)
    return [ud, vd, rd, c * u - s * v, s * u + c * v, r, *n_dot]


@dataclass
class VesselODE:
    """Right-hand side of a fidelity's ODE, for scipy and for analytic linearisation.

    State x = [u, v, r, x, y, psi] (F0-F2) or additionally the thruster rpm [n_port, n_stbd,
    n_bow] (F3). Inputs are given as callables of time returning arrays (N, N, N m) so that
    piecewise-constant (sample-and-hold) inputs can be integrated exactly between breakpoints.
    """

    fidelity: str = "nonlinear"
    params: VesselParameters = field(default_factory=VesselParameters)
    thrusters: ThrusterLayout = field(default_factory=ThrusterLayout)
    current_speed: float = 0.0   #: m/s, F3 only
    current_dir: float = 0.0     #: rad (NED direction the current flows towards), F3 only

    def nu_dot(self, nu: np.ndarray, force: np.ndarray, psi: float = 0.0) -> np.ndarray:
        """Body acceleration for total generalised force ``force`` (tau + tau_ext + M a_ext)."""
        p = self.params
        if self.fidelity == "nominal":
            Mh = np.diag([p.m, p.m, p.I_z])
            Dh = np.diag([-p.X_u, -p.Y_v, -p.N_r])
            return np.linalg.solve(Mh, force - Dh @ nu)
        if self.fidelity == "linear":
            return np.linalg.solve(p.M, force - p.D_L @ nu)
        if self.fidelity == "nonlinear":
            n = p.C_RB(nu) @ nu + p.C_A(nu) @ nu + (p.D_L + p.D_NL(nu)) @ nu
            return np.linalg.solve(p.M, force - n)
        if self.fidelity == "actuated":
            # Fossen (2021) eq. 10.138 with a constant irrotational current in NED:
            # M_RB nu_dot + C_RB(nu) nu + M_A nu_r_dot + C_A(nu_r) nu_r + D(nu_r) nu_r = tau,
            # nu_r = nu - nu_c, nu_c = [Vc cos(beta_c - psi), Vc sin(beta_c - psi), 0] and
            # nu_c_dot = [r v_c, -r u_c, 0] because the current is constant in NED.
            uc = self.current_speed * math.cos(self.current_dir - psi)
            vc = self.current_speed * math.sin(self.current_dir - psi)
            nu_c = np.array([uc, vc, 0.0])
            nu_r = nu - nu_c
            nu_c_dot = np.array([nu[2] * vc, -nu[2] * uc, 0.0])
            n = (p.C_RB(nu) @ nu + p.C_A(nu_r) @ nu_r + (p.D_L + p.D_NL(nu_r)) @ nu_r
                 - p.M_A @ nu_c_dot)
            return np.linalg.solve(p.M, force - n)
        from cosim.core.errors import ConfigError
        raise ConfigError(f"unknown fidelity {self.fidelity!r}; choose one of {', '.join(FIDELITIES)}")

    def thrust(self, n: np.ndarray) -> np.ndarray:
        """Thrust of each thruster for rpm ``n``: k n|n|, limited to +-T_max, N."""
        th = self.thrusters
        return np.clip(th.k * n * np.abs(n), -th.T_max, th.T_max)

    def rhs(self, t: float, x: np.ndarray, tau: Callable[[float], np.ndarray],
            tau_ext: Callable[[float], np.ndarray] | None = None,
            a_ext: Callable[[float], np.ndarray] | None = None) -> np.ndarray:
        """``x_dot = rhs(t, x, ...)`` for ``scipy.integrate.solve_ivp``.

        ``tau(t)`` returns [X, Y, N] (F0-F2) or rpm commands [n_port, n_stbd, n_bow] (F3).
        ``a_ext(t)`` is a generalised acceleration applied as M a_ext with the plant's own M
        (docs/scenarios.md); for F0 that M is diag(m, m, I_z).
        """
        nu = x[0:3]
        psi = x[5]
        force = np.zeros(3)
        xdot_extra: list[np.ndarray] = []
        if self.fidelity == "actuated":
            th = self.thrusters
            n_cmd = np.clip(tau(t), -th.n_max, th.n_max)
            n = x[6:9]
            force = force + th.B_thr @ self.thrust(n)
            xdot_extra.append((n_cmd - n) / th.T_motor)
        else:
            force = force + tau(t)
        if tau_ext is not None:
            force = force + tau_ext(t)
        if a_ext is not None:
            force = force + self.mass_matrix @ a_ext(t)
        nud = self.nu_dot(nu, force, psi)
        etad = J(psi) @ nu
        return np.concatenate([nud, etad, *xdot_extra])

    def held_rhs(self, tau: np.ndarray, tau_ext: np.ndarray | None = None,
                 a_ext: np.ndarray | None = None) -> Callable[[float, np.ndarray], list[float]]:
        """``x_dot(t, x)`` of :meth:`rhs` for inputs held over an interval (``tau``: [X, Y, N] or
        F3's rpm commands; arrays, not callables), in plain floats.

        The same terms as :meth:`rhs`: what is constant while the inputs are held (tau_ext + M a_ext,
        F3's limited rpm command) is summed once, and each call evaluates the hull's equations
        (:func:`plain_nu_dot_in_current` for F2 and F3, M^-1 (tau - D nu) for F0 and F1), F3's thrust,
        the current in BODY and the kinematics. DOP853 calls it 13 times per 0.01 s interval, where
        :meth:`rhs`'s small arrays and ``np.linalg.solve`` cost 45-145 us a call (this, 2-6 us). Another model (the
        matrix plant) gets :meth:`rhs` with the inputs held. Checked against :meth:`rhs` at random
        states in ``tests/test_plant_fmus.py``.
        """
        p = self.params
        fid = self.fidelity
        if fid not in FIDELITIES or type(self).nu_dot is not VesselODE.nu_dot:
            held = (np.asarray(tau, float), tau_ext, a_ext)
            f_tau = lambda t: held[0]  # noqa: E731
            f_ext = None if tau_ext is None else (lambda t: np.asarray(held[1], float))
            f_acc = None if a_ext is None else (lambda t: np.asarray(held[2], float))
            return lambda t, x: self.rhs(t, x, f_tau, f_ext, f_acc).tolist()
        nu_dot, M, (k, T_max, B, T_motor) = _plain_terms(fid, p, self.thrusters)
        (b00, b01, b02), (b10, b11, b12), (b20, b21, b22) = B
        ext = np.zeros(3)
        if tau_ext is not None:
            ext = ext + np.asarray(tau_ext, float)
        if a_ext is not None:
            ext = ext + M @ np.asarray(a_ext, float)
        actuated = fid == "actuated"
        if not actuated:
            ext = ext + np.asarray(tau, float)
        X0, Y0, N0 = (float(f) for f in ext)
        speed = self.current_speed if actuated else 0.0
        beta = self.current_dir
        n_max = self.thrusters.n_max
        c0, c1, c2 = (min(max(float(x), -n_max), n_max) for x in tau) if actuated else (0.0, 0.0, 0.0)
        (k0, k1, k2), (T_max0, T_max1, T_max2) = k, T_max

        def x_dot(t: float, x: np.ndarray) -> list[float]:
            u, v, r, _, _, psi, *n = x.tolist()
            X, Y, N = X0, Y0, N0
            n_dot: list[float] = []
            if actuated:
                n0, n1, n2 = n
                T0 = min(max(k0 * n0 * abs(n0), -T_max0), T_max0)
                T1 = min(max(k1 * n1 * abs(n1), -T_max1), T_max1)
                T2 = min(max(k2 * n2 * abs(n2), -T_max2), T_max2)
                X += b00 * T0 + b01 * T1 + b02 * T2
                Y += b10 * T0 + b11 * T1 + b12 * T2
                N += b20 * T0 + b21 * T1 + b22 * T2
                n_dot = [(c0 - n0) / T_motor, (c1 - n1) / T_motor, (c2 - n2) / T_motor]
            return held_state_derivative(nu_dot, u, v, r, psi, X, Y, N, speed, beta, n_dot)

        return x_dot

    @property
    def mass_matrix(self) -> np.ndarray:
        """The plant's own M (used to apply a_ext as M a_ext)."""
        p = self.params
        if self.fidelity == "nominal":
            return np.diag([p.m, p.m, p.I_z])
        return p.M

    @property
    def n_states(self) -> int:
        return 9 if self.fidelity == "actuated" else 6


@dataclass
class MatrixODE(VesselODE):
    """The matrix plant (``vessel_matrix.fmu``): M nu_dot + D nu = tau + tau_ext + M a_ext + f0.

    ``M`` (kg, kg m, kg m^2) and ``D`` (kg/s, kg m/s, kg m^2/s) are full 3x3 matrices, rows and
    columns (u, v, r), FRD; ``f0`` (N, N, N m) is the constant force of an identified model (the
    force that holds its operating point, ``docs/design_models.md``). The kinematics are those of
    every fidelity. The defaults are F1's M = M_RB + M_A and D = D_L of Table 2, so the default
    matrix plant is F1.
    """

    M: np.ndarray = field(default_factory=lambda: VesselParameters().M)
    D: np.ndarray = field(default_factory=lambda: VesselParameters().D_L)
    f0: np.ndarray = field(default_factory=lambda: np.zeros(3))
    fidelity: str = "matrix"

    def nu_dot(self, nu: np.ndarray, force: np.ndarray, psi: float = 0.0) -> np.ndarray:
        return np.linalg.solve(np.asarray(self.M, float),
                               force + np.asarray(self.f0, float) - np.asarray(self.D, float) @ nu)

    @property
    def mass_matrix(self) -> np.ndarray:
        return np.asarray(self.M, float)

    @property
    def n_states(self) -> int:
        return 6
