"""Test FMU: measures the delay of its input, fed by a clock (u = source time)."""

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real


class CosimTestProbe(Fmi2Slave):
    description = "lag = (t + h) - u for the last step [t, t + h]; u_seen = that u"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self.u_seen = 0.0
        self.t_end = 0.0
        self.lag = 0.0
        self.steps = 0
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("u_seen", causality=Fmi2Causality.output))
        self.register_variable(Real("t_end", causality=Fmi2Causality.output))
        self.register_variable(Real("lag", causality=Fmi2Causality.output))
        self.register_variable(
            Integer("steps", causality=Fmi2Causality.output, variability=Fmi2Variability.discrete)
        )

    def do_step(self, current_time, step_size):
        self.u_seen = self.u
        self.t_end = current_time + step_size
        self.lag = self.t_end - self.u
        self.steps += 1
        return True
