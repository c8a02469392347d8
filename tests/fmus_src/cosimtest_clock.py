"""Test FMU: outputs its own time (t after each step) and its step count."""

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real


class CosimTestClock(Fmi2Slave):
    description = "outputs t (its current time) and k (number of steps done)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.t = 0.0
        self.k = 0
        self.register_variable(Real("t", causality=Fmi2Causality.output))
        self.register_variable(
            Integer("k", causality=Fmi2Causality.output, variability=Fmi2Variability.discrete)
        )

    def setup_experiment(self, start_time, stop_time, tolerance):
        self.t = start_time

    def do_step(self, current_time, step_size):
        self.t = current_time + step_size
        self.k += 1
        return True
