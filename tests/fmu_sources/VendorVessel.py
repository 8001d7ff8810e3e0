"""A vessel as vendor tools export it (built with PythonFMU by the tests; variants by editing its XML).

What makes it unlike our plant FMUs and the paper's vessel:

* outputs: position north/east (m), heading in degrees, **earth-frame velocities** north/east
  (m/s, NED) and the yaw rate in deg/s; no body velocities. Variants built by
  ``tests/external_fmus.py``: without the velocity outputs (``VendorVessel_pose.fmu``, a vessel that
  publishes its pose only), and one whose UnitDefinitions define ``deg`` as exactly 1 rad (no
  factor, ``VendorVessel_degbug.fmu``) while the code computes in degrees;
* inputs: two stern azimuth thrusters (thrust in kN, angle in degrees from ahead, positive to
  starboard) at x = -1.3 m, y = +-0.4 m, and a bow tunnel thruster (N, positive to starboard) at
  x = +1.4 m: another layout than SeaVessel's and F3's;
* parameters ``mass_scale`` and ``inertia_scale``: M = S M_0 S with S = diag(sqrt(mass_scale),
  sqrt(mass_scale), sqrt(inertia_scale)) (surge and sway mass times mass_scale, yaw inertia times
  inertia_scale, the sway-yaw coupling by the geometric mean), M_0 the paper's M_RB + M_A;
  damping as the paper's Table 2 (linear and quadratic), Coriolis C(nu) of the scaled M
  (Fossen's form for a 3-DOF M with m_23 = m_32).

Integrated with classical RK4 over ``substeps`` sub-steps of each doStep, inputs held.
"""
import math

from pythonfmu import Fmi2Slave

from cosim.export.pythonfmu_ports import register_real_ports
from cosim.vessel.model import VesselParameters

DEG = math.pi / 180.0
X_STERN, Y_STERN, X_BOW = -1.3, 0.4, 1.4
_P = VesselParameters()


def _mass(ms: float, mi: float):
    M = _P.M
    s = (math.sqrt(ms), math.sqrt(ms), math.sqrt(mi))
    m23 = 0.5 * (M[1][2] + M[2][1]) * s[1] * s[2]
    return (M[0][0] * ms, M[1][1] * ms, m23, M[2][2] * mi)


def nu_dot(m11, m22, m23, m33, u, v, r, X, Y, N):
    """Body acceleration for the force (X, Y, N) in FRD: M nu_dot + C(nu) nu + D(nu) nu = tau."""
    p = _P
    # Fossen's C(nu) for M = [[m11,0,0],[0,m22,m23],[0,m23,m33]]: c13 = -(m22 v + m23 r), c23 = m11 u
    c13 = -(m22 * v + m23 * r)
    c23 = m11 * u
    cx = c13 * r
    cy = c23 * r
    cn = -c13 * u - c23 * v
    dx = -(p.X_u + p.X_uu * abs(u)) * u
    dy = -(p.Y_v + p.Y_vv * abs(v)) * v - (p.Y_r + p.Y_rr * abs(r)) * r
    dn = -(p.N_v + p.N_vv * abs(v)) * v - (p.N_r + p.N_rr * abs(r)) * r
    f0, f1, f2 = X - cx - dx, Y - cy - dy, N - cn - dn
    det = m22 * m33 - m23 * m23
    return (f0 / m11, (m33 * f1 - m23 * f2) / det, (m22 * f2 - m23 * f1) / det)


class VendorVessel(Fmi2Slave):
    author = "vessel-cosim tests"
    description = "vendor-style vessel: earth-frame velocities, heading in degrees, two azimuths and a tunnel"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        inputs = [("azi_port_kN", "port stern azimuth thrust, kN"),
                  ("azi_port_deg", "port azimuth angle from ahead, deg (positive to starboard)"),
                  ("azi_stbd_kN", "starboard stern azimuth thrust, kN"),
                  ("azi_stbd_deg", "starboard azimuth angle from ahead, deg (positive to starboard)"),
                  ("tunnel_N", "bow tunnel thrust, N (positive to starboard)")]
        outputs = [("pos_north", "north position, m"), ("pos_east", "east position, m"),
                   ("heading_deg", "heading, deg (clockwise from north)"),
                   ("vel_north", "north velocity, m/s (earth frame)"),
                   ("vel_east", "east velocity, m/s (earth frame)"),
                   ("yaw_rate_deg", "yaw rate, deg/s")]
        params = [("mass_scale", 1.0, "surge and sway mass factor"), ("inertia_scale", 1.0, "yaw inertia factor"),
                  ("init_speed", 0.0, "initial surge speed, m/s")]
        register_real_ports(self, inputs, outputs, params, substeps=4)
        self.x = (0.0,) * 6

    def exit_initialization_mode(self):
        self.M = _mass(self.mass_scale, self.inertia_scale)
        self.x = (self.init_speed, 0.0, 0.0, 0.0, 0.0, 0.0)
        self._publish()

    def _force(self):
        fx = fy = n = 0.0
        for thrust, angle, y in ((self.azi_port_kN, self.azi_port_deg, -Y_STERN),
                                 (self.azi_stbd_kN, self.azi_stbd_deg, Y_STERN)):
            f = 1000.0 * thrust
            a = angle * DEG
            fxi, fyi = f * math.cos(a), f * math.sin(a)
            fx, fy, n = fx + fxi, fy + fyi, n + X_STERN * fyi - y * fxi
        fy += self.tunnel_N
        n += X_BOW * self.tunnel_N
        return fx, fy, n

    def _rhs(self, x, X, Y, N):
        u, v, r, _, _, psi = x
        c, s = math.cos(psi), math.sin(psi)
        ud, vd, rd = nu_dot(*self.M, u, v, r, X, Y, N)
        return (ud, vd, rd, c * u - s * v, s * u + c * v, r)

    def do_step(self, current_time, step_size):
        X, Y, N = self._force()
        n = max(1, int(self.substeps))
        h = step_size / n
        x = self.x
        f = self._rhs
        for _ in range(n):
            k1 = f(x, X, Y, N)
            k2 = f(tuple(a + 0.5 * h * b for a, b in zip(x, k1)), X, Y, N)
            k3 = f(tuple(a + 0.5 * h * b for a, b in zip(x, k2)), X, Y, N)
            k4 = f(tuple(a + h * b for a, b in zip(x, k3)), X, Y, N)
            x = tuple(a + (h / 6.0) * (b1 + 2.0 * b2 + 2.0 * b3 + b4) for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4))
        self.x = x
        self._publish()
        return True

    def _publish(self):
        u, v, r, xn, ye, psi = self.x
        c, s = math.cos(psi), math.sin(psi)
        self.pos_north, self.pos_east = xn, ye
        self.heading_deg = (psi / DEG) % 360.0          # wrapped, as vendors do
        self.vel_north, self.vel_east = c * u - s * v, s * u + c * v
        self.yaw_rate_deg = r / DEG
