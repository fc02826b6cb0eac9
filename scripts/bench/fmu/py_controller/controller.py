"""PyController: the tworotor controller FMU's default configuration as a pythonfmu FMU, a
benchmark peer of TwoRotorController.

    .venv-bench/bin/pythonfmu build -f scripts/bench/fmu/py_controller/controller.py -d target/bench

One control period is the arithmetic of crates/tworotor-core/src/estimator.rs (complementary filter,
g = 1 - exp(-a_c Ts)) then crates/tworotor-core/src/controller.rs (Fig. 4 PI-D with conditional integration and
per-motor limits), with TwoRotorController's parameter start values as constants and its
sampling rule: every instant t_k = t_start + k Ts inside [t, t + h) reads the held inputs.
Value references are pythonfmu's (assigned in registration order), not TwoRotorController's.
"""

import math

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real

TS, A_C, KP, KI, KD = 0.0243, 5.3, 0.38, 0.3, 0.86
U_NOM, U_MIN, U_MAX = 50.0, 0.0, 100.0


class PyController(Fmi2Slave):
    description = "Complementary filter and Fig. 4 PI-D controller of the two-rotor rig (benchmark peer)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.theta_ref = 0.0
        self.y_a = 0.0
        self.y_g = 0.0
        self.t_start = 0.0
        self._build()
        for name in ("theta_ref", "y_a", "y_g"):
            self.register_variable(Real(name, causality=Fmi2Causality.input,
                                        variability=Fmi2Variability.continuous))
        for name in ("u", "u_R", "u_L", "theta_hat"):
            self.register_variable(Real(name, causality=Fmi2Causality.output,
                                        variability=Fmi2Variability.discrete))

    def _build(self):
        self.g = 1.0 - math.exp(-A_C * TS)
        self.theta = 0.0
        self.last_g = 0.0
        self.i_term = 0.0
        self.last_ref = 0.0
        self.last_y = 0.0
        self.last_rate = 0.0
        self.hi = min(U_MAX - U_NOM, U_NOM - U_MIN)
        self.lo = -self.hi
        self.k = 0
        self.u = 0.0
        self.u_R = U_NOM
        self.u_L = U_NOM
        self.theta_hat = 0.0

    def setup_experiment(self, start_time, stop_time, tolerance):
        self.t_start = start_time

    def exit_initialization_mode(self):
        self._build()

    def _law_step(self):
        isfinite = math.isfinite
        # Fusion::update
        if isfinite(self.y_g):
            self.last_g = self.y_g
        pred = self.theta + TS * self.last_g
        self.theta = pred + self.g * (self.y_a - pred) if isfinite(self.y_a) else pred
        # Controller::step
        if isfinite(self.theta_ref):
            self.last_ref = self.theta_ref
        if isfinite(self.theta) and isfinite(self.last_g):
            self.last_y = self.theta
            self.last_rate = self.last_g
        e = self.last_ref - self.last_y
        p = KP * e
        d = -KD * self.last_rate
        lo, hi = self.lo, self.hi
        i_new = self.i_term + KI * TS * e
        unsat = p + i_new + d
        if not ((unsat > hi and e > 0.0) or (unsat < lo and e < 0.0)):
            self.i_term = lo if i_new < lo else hi if i_new > hi else i_new
        v = p + self.i_term + d
        u = lo if v < lo else hi if v > hi else v
        self.u = u
        self.u_R = U_NOM + u
        self.u_L = U_NOM - u
        self.theta_hat = self.theta

    def do_step(self, current_time, step_size):
        end = current_time + step_size
        eps = 1e-9 * TS
        while self.t_start + self.k * TS < end - eps:
            self._law_step()
            self.k += 1
        return True
