"""Test FMU: first-order system x' = -a x + b u, discretised exactly for a held input."""

import math

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class CosimTestLag(Fmi2Slave):
    description = "x(t+h) = exp(-a h) x(t) + (1 - exp(-a h)) (b / a) u"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.a = 1.0
        self.b = 1.0
        self.x0 = 0.0
        self.x = 0.0
        self.u = 0.0
        self.register_variable(
            Real("a", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
        )
        self.register_variable(
            Real("b", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
        )
        self.register_variable(
            Real("x0", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
        )
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("x", causality=Fmi2Causality.output))

    def exit_initialization_mode(self):
        self.x = self.x0

    def enter_initialization_mode(self):
        self.x = self.x0

    def do_step(self, current_time, step_size):
        phi = math.exp(-self.a * step_size)
        self.x = phi * self.x + (1.0 - phi) * (self.b / self.a) * self.u
        return True
