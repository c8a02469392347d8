"""Test FMU: Integer and Boolean outputs (count of steps, parity) and an Integer input."""

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer


class CosimTestCounter(Fmi2Slave):
    description = "count = steps done; odd = count is odd; n_seen/b_seen = inputs at the last step"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.count = 0
        self.odd = False
        self.n = 0
        self.b = False
        self.n_seen = 0
        self.b_seen = False
        self.register_variable(
            Integer("count", causality=Fmi2Causality.output, variability=Fmi2Variability.discrete)
        )
        self.register_variable(
            Boolean("odd", causality=Fmi2Causality.output, variability=Fmi2Variability.discrete)
        )
        self.register_variable(
            Integer("n", causality=Fmi2Causality.input, variability=Fmi2Variability.discrete)
        )
        self.register_variable(
            Boolean("b", causality=Fmi2Causality.input, variability=Fmi2Variability.discrete)
        )
        self.register_variable(
            Integer("n_seen", causality=Fmi2Causality.output, variability=Fmi2Variability.discrete)
        )
        self.register_variable(
            Boolean("b_seen", causality=Fmi2Causality.output, variability=Fmi2Variability.discrete)
        )

    def do_step(self, current_time, step_size):
        self.n_seen = self.n
        self.b_seen = self.b
        self.count += 1
        self.odd = self.count % 2 == 1
        return True
