"""A rig unlike Table 2, with a structure of its own, as a pythonfmu slave (for
test_identify_plant.py; it does not import tworotor).

Each rotor's speed follows its ESC with a first-order lag, w' = (k_w pwm - w) / tau, and its
thrust is c_T w^2 (the square law of a propeller, not eq. (1)'s linear thrust). The bar has
inertia J, viscous friction c_v, dry friction smoothed by an arctangent (not the core's tanh)
and its centre of mass a distance d below the pivot (a pendulum of m g d = 0.11 N m, 5.0 /s^2 on J). The sensors are a
12-bit encoder, a gyro with a constant bias and white noise, and an inclinometer with white
noise, all from numpy's seeded generator. Inputs are held over each communication step,
integrated by RK4 on sub-steps of at most 1 ms.

Under symmetric commands u_R - u_nom = u_nom - u_L the sum of the rotor speeds settles at
2 k_w u_nom, so T_R - T_L = 2 c_T k_w u_nom (w_R - w_L): the square law looks linear to the
bar, and the plant is eq. (4) with a motor pole 1/tau and a loop gain
4 l c_T k_w^2 u_nom / (J tau), plus its friction and pendulum.
"""

import math

import numpy as np
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real

DEG = 180.0 / math.pi


class RigPlant(Fmi2Slave):
    author = "tworotor test suite"
    description = "Two-rotor rig with square-law thrust, rotor speed lag, friction and a low centre of mass"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.tau = 0.09  # rotor speed time constant (s): motor pole 11.1 /s
        self.k_w = 20.0  # rotor speed per % PWM (rad/s)
        self.c_T = 4.47e-7  # thrust per (rad/s)^2 (N): a loop gain of 260 deg/s^3 per %
        self.l = 0.25  # m
        self.J = 0.0219  # kg m^2
        self.u_nom = 50.0
        self.c_v = 0.012  # viscous friction (N m s/rad): 0.55 /s on J
        self.f_c = 0.0025  # dry friction (N m): 6.5 deg/s^2 on J
        self.w_c = 0.3  # width of the dry friction's arctangent (deg/s)
        self.mgd = 0.11  # m g d of the centre of mass below the pivot (N m): 5.0 /s^2 on J
        self.gyro_bias = 1.2  # deg/s
        self.r_a = 3.42  # deg^2
        self.r_g = 1.22  # (deg/s)^2
        self.seed = 1
        self.u_R = 50.0
        self.u_L = 50.0
        self.theta = 0.0
        self.theta_dot = 0.0
        self.y_a = 0.0
        self.y_g = 0.0
        self.h_max = 1e-3
        for name in ("tau", "k_w", "c_T", "l", "J", "u_nom", "c_v", "f_c", "w_c", "mgd",
                     "gyro_bias", "r_a", "r_g"):
            self.register_variable(
                Real(name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
            )
        self.register_variable(
            Integer("seed", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
        )
        self.register_variable(Real("u_R", causality=Fmi2Causality.input))
        self.register_variable(Real("u_L", causality=Fmi2Causality.input))
        for name in ("theta", "theta_dot", "y_a", "y_g"):
            self.register_variable(Real(name, causality=Fmi2Causality.output))
        self._start()

    def _start(self):
        w0 = self.k_w * self.u_nom
        self.x = [0.0, 0.0, w0, w0]  # theta (rad), omega (rad/s), w_R, w_L
        self.rng = np.random.default_rng(self.seed)
        self._sense()

    def exit_initialization_mode(self):
        self._start()

    def _sense(self):
        th, om = self.x[0] * DEG, self.x[1] * DEG
        self.theta = round(th / (360.0 / 4096)) * (360.0 / 4096)
        self.theta_dot = om
        self.y_a = th + math.sqrt(self.r_a) * self.rng.standard_normal()
        self.y_g = om + self.gyro_bias + math.sqrt(self.r_g) * self.rng.standard_normal()

    def _f(self, x, uR, uL):
        th, om, wR, wL = x
        torque = self.l * self.c_T * (wR * wR - wL * wL)
        torque -= self.c_v * om
        torque -= self.f_c * (2.0 / math.pi) * math.atan(om * DEG / self.w_c)
        torque -= self.mgd * math.sin(th)
        return (
            om,
            torque / self.J,
            (self.k_w * uR - wR) / self.tau,
            (self.k_w * uL - wL) / self.tau,
        )

    def do_step(self, current_time, step_size):
        n = max(1, math.ceil(step_size / self.h_max - 1e-9))
        h = step_size / n
        uR, uL = self.u_R, self.u_L
        x = list(self.x)
        for _ in range(n):
            k1 = self._f(x, uR, uL)
            k2 = self._f([a + 0.5 * h * b for a, b in zip(x, k1)], uR, uL)
            k3 = self._f([a + 0.5 * h * b for a, b in zip(x, k2)], uR, uL)
            k4 = self._f([a + h * b for a, b in zip(x, k3)], uR, uL)
            x = [a + h / 6.0 * (p + 2.0 * q + 2.0 * r + s) for a, p, q, r, s in zip(x, k1, k2, k3, k4)]
        self.x = x
        self._sense()
        return True
