"""The Biglide model: parameters, kinematics, nominal dynamics, augmented plant, trajectory,
controllers; shared by the FMUs (bundled in their resources) and the master.

The run-time modules are imported here, eagerly, on purpose: a host that loads several of our
FMUs runs them in one Python interpreter, where ``biglide`` is imported once, from the first
FMU's unzipped resources. Hosts may delete that folder (libcosim does when an execution ends);
a submodule imported lazily afterwards would then not be found. Loading the whole run-time
package at the first import makes every later FMU independent of that folder. (Data files are
read by each FMU from its own resources.) Only standard-library modules are imported here.
"""

from . import (  # noqa: F401  (imported for their side effect, see above)
    control,
    dynamics,
    kinematics,
    metrics,
    parameters,
    pdc_design,
    plant,
    trajectory,
    ts_model,
)
