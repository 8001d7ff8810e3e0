"""A vessel unlike the paper's, for the design-model studies (PythonFMU, FMI 2.0 co-simulation).

Built by ``tests/external_fmus.py`` (``build_scaled_vessel``) and by
``python benchmarks/scaled_vessel.py``; mapped by ``docs/examples/mappings/scaled_vessel_10.toml``
and ``scaled_vessel_0.1.toml``.

* **Hull**: the paper's 2.53 m hull at the same length with ``scale`` = k times its displacement,
  beam and draft times sqrt(k) (``VesselParameters.hull_scaled``): M = k (M_RB + M_A), the linear
  damping and the sway and yaw quadratic drag times sqrt(k), the surge quadratic drag times k.
  Equations of F2 (docs/model.md) with these coefficients, classical RK4 over ``substeps``
  sub-steps of each doStep, inputs held.
* **Thrusters** (not the paper's generalised force, not F3's fixed thrusters): two stern azimuth
  thrusters at x = -1.2 m, y = -+0.3 sqrt(k) m (the beam grows with sqrt(k)), commanded in newtons
  and degrees from ahead (positive to starboard), and a bow tunnel thruster at x = +1.1 m (N,
  positive to starboard). Each azimuth delivers at most ``400 k`` N, the tunnel ``150 k`` N: the
  FMU clips the commands there, as real thrusters do.
* **Outputs**: body velocities u, v (m/s, FRD), the yaw rate in deg/s, the position north/east (m)
  and the heading in degrees (clockwise from north, continuous).
"""
import math

from pythonfmu import Fmi2Slave

from cosim.export.pythonfmu_ports import register_real_ports
from cosim.vessel.model import VesselParameters, plain_nu_dot, plain_rk4

DEG = math.pi / 180.0
#: thruster layout at scale 1 (m, FRD): stern azimuths at (X_AZI, -+Y_AZI sqrt(k)), tunnel at X_BOW
X_AZI, Y_AZI, X_BOW = -1.2, 0.3, 1.1
#: thrust limits at scale 1 (N), times k
MAX_AZI, MAX_BOW = 400.0, 150.0


def _clip(f, limit):
    return max(-limit, min(limit, f))


class ScaledVessel(Fmi2Slave):
    author = "vessel-cosim tests"
    description = "the paper's hull at k times its displacement: two stern azimuths and a bow tunnel (PythonFMU)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        inputs = [("azi_port_thrust", "port stern azimuth thrust, N"),
                  ("azi_port_angle", "port azimuth angle from ahead, deg (positive to starboard)"),
                  ("azi_stbd_thrust", "starboard stern azimuth thrust, N"),
                  ("azi_stbd_angle", "starboard azimuth angle from ahead, deg (positive to starboard)"),
                  ("tunnel_thrust", "bow tunnel thrust, N (positive to starboard)")]
        outputs = [("surge_speed", "surge speed, m/s"), ("sway_speed", "sway speed, m/s (to starboard)"),
                   ("yaw_rate_deg", "yaw rate, deg/s"), ("pos_north", "north position, m"),
                   ("pos_east", "east position, m"), ("heading_deg", "heading, deg (clockwise from north)")]
        params = [("scale", 1.0, "displacement factor k: M times k, beam and draft times sqrt(k)"),
                  ("init_surge", 0.0, "initial surge speed, m/s"), ("init_sway", 0.0, "initial sway speed, m/s"),
                  ("init_yaw_rate_deg", 0.0, "initial yaw rate, deg/s")]
        register_real_ports(self, inputs, outputs, params, substeps=4)
        self.x = (0.0,) * 6

    def exit_initialization_mode(self):
        k = float(self.scale)
        self.nu_dot = plain_nu_dot(VesselParameters().hull_scaled(k))
        self.y_azi = Y_AZI * math.sqrt(k)
        self.max_azi, self.max_bow = MAX_AZI * k, MAX_BOW * k
        self.x = (self.init_surge, self.init_sway, self.init_yaw_rate_deg * DEG, 0.0, 0.0, 0.0)
        self._publish()

    def _force(self):
        """Generalised force in FRD (N, N, N m) from the thrusters, each within its limit."""
        fx = fy = n = 0.0
        for thrust, angle, y in ((self.azi_port_thrust, self.azi_port_angle, -self.y_azi),
                                 (self.azi_stbd_thrust, self.azi_stbd_angle, self.y_azi)):
            f = _clip(thrust, self.max_azi)
            a = angle * DEG
            fxi, fyi = f * math.cos(a), f * math.sin(a)
            fx, fy, n = fx + fxi, fy + fyi, n + X_AZI * fyi - y * fxi
        bow = _clip(self.tunnel_thrust, self.max_bow)
        return fx, fy + bow, n + X_BOW * bow

    def do_step(self, current_time, step_size):
        self.x = plain_rk4(self.nu_dot, self.x, self._force(), step_size, self.substeps)
        self._publish()
        return True

    def _publish(self):
        u, v, r, xn, ye, psi = self.x
        self.surge_speed, self.sway_speed, self.yaw_rate_deg = u, v, r / DEG
        self.pos_north, self.pos_east, self.heading_deg = xn, ye, psi / DEG
