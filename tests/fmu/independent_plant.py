"""An independent model of the two-rotor rig, eq. (4) of Suh et al. (2005), as a pythonfmu slave.

Written for the test suite only; it does not import tworotor. Per motor the thrust obeys
T' = -(a/J) T + b u_pwm and the bar theta'' = (l/J) (T_R - T_L), theta in degrees, so that
G(s) = 2 l b / (J s^3 + a s^2) from u = (u_R - u_L)/2 to theta. Inputs are held over each
communication step, which is integrated by classical RK4 on sub-steps no longer than 0.5 ms.
"""

import math

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class IndependentPlant(Fmi2Slave):
    author = "tworotor test suite"
    description = "Two-rotor 1-DOF rig, eq. (4), RK4 on fine sub-steps"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.a = 0.3129
        self.b = 10.0
        self.l = 0.25
        self.J = 0.0219
        self.u_nom = 50.0
        self.u_R = 50.0
        self.u_L = 50.0
        self.theta = 0.0
        self.theta_dot = 0.0
        self.h_max = 5e-4
        m = self.a / self.J
        t_ss = self.b * self.u_nom / m
        self.x = [0.0, 0.0, t_ss, t_ss]
        for name in ("a", "b", "l", "J", "u_nom"):
            self.register_variable(
                Real(name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
            )
        self.register_variable(Real("u_R", causality=Fmi2Causality.input))
        self.register_variable(Real("u_L", causality=Fmi2Causality.input))
        self.register_variable(Real("theta", causality=Fmi2Causality.output))
        self.register_variable(Real("theta_dot", causality=Fmi2Causality.output))

    def exit_initialization_mode(self):
        # Both thrusts in steady state at u_nom, bar at rest at 0.
        m = self.a / self.J
        t_ss = self.b * self.u_nom / m
        self.x = [0.0, 0.0, t_ss, t_ss]
        self.theta, self.theta_dot = 0.0, 0.0

    def _f(self, x, uR, uL):
        m = self.a / self.J
        k = self.l / self.J
        return (
            x[1],
            k * (x[2] - x[3]),
            -m * x[2] + self.b * uR,
            -m * x[3] + self.b * uL,
        )

    def do_step(self, current_time, step_size):
        n = max(1, math.ceil(step_size / self.h_max))
        h = step_size / n
        uR, uL = self.u_R, self.u_L
        x = list(self.x)
        for _ in range(n):
            k1 = self._f(x, uR, uL)
            x2 = [xi + 0.5 * h * ki for xi, ki in zip(x, k1)]
            k2 = self._f(x2, uR, uL)
            x3 = [xi + 0.5 * h * ki for xi, ki in zip(x, k2)]
            k3 = self._f(x3, uR, uL)
            x4 = [xi + h * ki for xi, ki in zip(x, k3)]
            k4 = self._f(x4, uR, uL)
            x = [
                xi + h / 6.0 * (a + 2.0 * b + 2.0 * c + d)
                for xi, a, b, c, d in zip(x, k1, k2, k3, k4)
            ]
        self.x = x
        self.theta, self.theta_dot = x[0], x[1]
        return True
