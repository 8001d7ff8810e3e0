"""The F2 vessel as another tool would export it (built with PythonFMU by the tests).

Everything a mapping has to undo is different from our own plant FMUs:

* frames: BODY is x forward, y to port, z up (FLU); the earth frame is x north, y west, z up
  (NWU), so sway speed, yaw rate, the west position and the heading (counter-clockwise from
  north) have the opposite signs of Fossen's FRD/NED;
* names and units: surge speed in knots, yaw rate in deg/s, heading in degrees, thrust in kN;
* inputs: two stern azimuth thrusters (thrust in kN, angle in degrees, FLU) and a bow tunnel
  thruster (N, positive to port) instead of the generalised force tau.

The equations are docs/model.md's fidelity ``nonlinear`` (paper eq. 3) with the parameters of
the project's reference model (cosim.vessel.model.VesselParameters), written out in scalars here
because numpy's small-matrix calls cost ~60 us per right-hand side in an embedded interpreter
(tests/test_external_fmus.py checks :func:`nu_dot` against cosim.vessel.model.VesselODE). They are
integrated with classical RK4 over ``substeps`` sub-steps of every doStep, inputs held. ``fault`` makes
the FMU misbehave from ``fault_time`` on, for the
error-path tests: 1 doStep returns false (fmi2Error), 2 the process exits (os._exit), 3 doStep
raises an exception, 4 doStep hangs (sleeps for ever, first creating the file named by the
environment variable ``VESSEL_COSIM_TEST_HANG_MARKER`` if set, so that a test knows when). With
``VESSEL_COSIM_TEST_FAULT_ONCE`` naming a file, the fault acts only while that file exists, and
removes it: the first run faults, the next ones do not.
"""
import math
import os
import time

import numpy as np
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer

from cosim.export.pythonfmu_ports import register_real_ports
from cosim.vessel.model import VesselODE, VesselParameters, plain_nu_dot, plain_rk4

KNOT = 1852.0 / 3600.0      # m/s per knot


def _fault_now() -> bool:
    """True unless VESSEL_COSIM_TEST_FAULT_ONCE names a file that is gone (then removed: once)."""
    once = os.environ.get("VESSEL_COSIM_TEST_FAULT_ONCE")
    if not once:
        return True
    try:
        os.remove(once)
        return True
    except OSError:
        return False
DEG = math.pi / 180.0       # rad per degree
# thruster layout in this FMU's FLU body frame (m): stern azimuths, bow tunnel thruster
X_STERN, Y_STERN, X_BOW = -1.1, 0.25, 1.0


_P = VesselParameters()
#: body acceleration (m/s2, m/s2, rad/s2) of F2 for the total force (X, Y, N) in FRD
nu_dot = plain_nu_dot(_P)


class SeaVessel(Fmi2Slave):
    author = "vessel-cosim tests"
    description = "F2 vessel, FLU/NWU frames, knots/degrees, azimuth thrusters (PythonFMU)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.ode = VesselODE("nonlinear")
        self.M = self.ode.mass_matrix
        inputs = [("azi_port_thrust", "port stern azimuth thrust, kN"),
                  ("azi_port_angle", "port azimuth angle, deg (FLU: positive towards port)"),
                  ("azi_stbd_thrust", "starboard stern azimuth thrust, kN"),
                  ("azi_stbd_angle", "starboard azimuth angle, deg (FLU)"),
                  ("bow_thrust", "bow tunnel thrust, N (positive to port)"),
                  ("ext_surge_force", "external surge force, N"),
                  ("ext_sway_force", "external sway force, N (to port)"),
                  ("ext_yaw_moment", "external yaw moment, N.m (z up)"),
                  ("ext_acc_surge", "disturbance acceleration in surge, m/s2 (applied as M a)"),
                  ("ext_acc_sway", "disturbance acceleration in sway, m/s2 (to port)"),
                  ("ext_acc_yaw", "disturbance yaw acceleration, deg/s2 (z up)")]
        outputs = [("surge_speed_knots", "surge speed, knots"),
                   ("sway_speed", "sway speed, m/s (to port)"),
                   ("yaw_rate_deg", "yaw rate, deg/s (z up)"),
                   ("pos_north", "north position, m"),
                   ("pos_west", "west position, m"),
                   ("heading_deg", "heading, deg (counter-clockwise from north)")]
        params = [("init_surge_knots", "initial surge speed, knots"),
                  ("init_sway_speed", "initial sway speed, m/s (to port)"),
                  ("init_yaw_rate_deg", "initial yaw rate, deg/s (z up)"),
                  ("init_north", "initial north position, m"),
                  ("init_west", "initial west position, m"),
                  ("init_heading_deg", "initial heading, deg (counter-clockwise)"),
                  ("fault_time", "time from which the fault mode acts, s")]
        register_real_ports(self, inputs, outputs,
                            [(name, 1.0 if name == "fault_time" else 0.0, desc) for name, desc in params], substeps=4)
        self.fault = 0
        self.register_variable(Integer("fault", causality=Fmi2Causality.parameter,
                                       variability=Fmi2Variability.fixed,
                                       description="0 none, 1 doStep fails, 2 process exits, 3 exception"))
        self.x = (0.0,) * 6   # [u, v, r, x, y, psi] in FRD/NED, SI: the plant state

    def exit_initialization_mode(self):
        # parameters in this FMU's frames and units -> the plant state (FRD/NED, SI)
        self.x = (self.init_surge_knots * KNOT, -self.init_sway_speed, -self.init_yaw_rate_deg * DEG,
                  self.init_north, -self.init_west, -self.init_heading_deg * DEG)
        self._publish()

    def _force(self):
        """Generalised force in FRD (N, N, N m) from the thrusters and the disturbances."""
        fx = fy = n = 0.0
        for thrust, angle, y in ((self.azi_port_thrust, self.azi_port_angle, Y_STERN),
                                 (self.azi_stbd_thrust, self.azi_stbd_angle, -Y_STERN)):
            f = 1000.0 * thrust
            a = angle * DEG
            fxi, fyi = f * math.cos(a), f * math.sin(a)
            fx, fy, n = fx + fxi, fy + fyi, n + X_STERN * fyi - y * fxi
        fy += self.bow_thrust
        n += X_BOW * self.bow_thrust
        fx += self.ext_surge_force
        fy += self.ext_sway_force
        n += self.ext_yaw_moment
        a_ext = np.array([self.ext_acc_surge, -self.ext_acc_sway, -self.ext_acc_yaw * DEG])
        f = np.array([fx, -fy, -n]) + self.M @ a_ext     # FLU -> FRD: y and N change sign
        return float(f[0]), float(f[1]), float(f[2])

    def do_step(self, current_time, step_size):
        if self.fault and current_time >= self.fault_time - 1e-12 and _fault_now():
            if self.fault == 1:
                return False
            if self.fault == 2:
                os._exit(3)
            if self.fault == 3:
                raise RuntimeError(f"simulated failure at t = {current_time}")
            if self.fault == 4:
                marker = os.environ.get("VESSEL_COSIM_TEST_HANG_MARKER")
                if marker:
                    open(marker, "w").close()
                while True:
                    time.sleep(0.05)
        self.x = plain_rk4(nu_dot, self.x, self._force(), step_size, self.substeps)
        self._publish()
        return True

    def _publish(self):
        u, v, r, xn, ye, psi = self.x
        self.surge_speed_knots = u / KNOT
        self.sway_speed = -v
        self.yaw_rate_deg = -r / DEG
        self.pos_north = xn
        self.pos_west = -ye
        self.heading_deg = -psi / DEG
