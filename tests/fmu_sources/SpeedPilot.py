"""A small autopilot as another tool would export it (built with PythonFMU by the system tests).

It works in the units a bridge display uses, not SI: speed in knots, yaw rate in deg/s, thrust in
kN and yaw moment in kN.m, so that a system connecting it to our SI plant FMUs needs unit
conversions on its connections. The law is a sampled proportional one (sample and hold, direct
feedthrough): at each doStep(t, h) it reads its inputs at t and holds

    thrust_kN      = speed_gain * (speed_set_kn - speed_kn)
    yaw_moment_kNm = -yaw_gain * yaw_rate_deg
    speed_error_kn = speed_set_kn - speed_kn

over [t, t + h). ``tests/external_fmus.py`` declares the units and the outputs' dependencies in
the modelDescription afterwards (PythonFMU writes neither).
"""
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class SpeedPilot(Fmi2Slave):
    author = "vessel-cosim tests"
    description = "speed and yaw-rate autopilot in knots, deg/s, kN (PythonFMU)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.speed_kn = 0.0
        self.yaw_rate_deg = 0.0
        self.thrust_kN = 0.0
        self.yaw_moment_kNm = 0.0
        self.speed_error_kn = 0.0
        self.speed_set_kn = 3.0
        self.speed_gain = 0.1
        self.yaw_gain = 0.01
        for name in ("speed_kn", "yaw_rate_deg"):
            self.register_variable(Real(name, causality=Fmi2Causality.input))
        for name in ("thrust_kN", "yaw_moment_kNm", "speed_error_kn"):
            self.register_variable(Real(name, causality=Fmi2Causality.output))
        for name in ("speed_set_kn", "speed_gain", "yaw_gain"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable))

    def exit_initialization_mode(self):
        self._law()

    def _law(self):
        self.speed_error_kn = self.speed_set_kn - self.speed_kn
        self.thrust_kN = self.speed_gain * self.speed_error_kn
        self.yaw_moment_kNm = -self.yaw_gain * self.yaw_rate_deg

    def do_step(self, current_time, step_size):
        self._law()
        return True
