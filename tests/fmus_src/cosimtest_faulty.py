"""Test FMU: fails at a given time. mode 0: do_step returns False (fmi2Discard);
mode 1: the output becomes NaN; mode 2: an exception escapes (fmi2Fatal)."""

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Status


class CosimTestFaulty(Fmi2Slave):
    description = "y = t until fail_at, then fails as chosen by mode"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.fail_at = 0.5
        self.mode = 0
        self.y = 0.0
        self.register_variable(
            Real("fail_at", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
        )
        self.register_variable(
            Integer("mode", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
        )
        self.register_variable(Real("y", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        try:
            if current_time >= self.fail_at - 1e-12:
                if self.mode == 0:
                    self.log(
                        f"cannot step from t={current_time:.6g}: deliberate failure",
                        Fmi2Status.error,
                    )
                    return False
                if self.mode == 1:
                    self.y = float("nan")
                    return True
                if self.mode == 2:
                    raise RuntimeError("deliberate exception")
            self.y = current_time + step_size
            return True
        except RuntimeError:
            if self.mode == 2:
                raise
            return False
