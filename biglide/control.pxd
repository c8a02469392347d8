# Cython declarations of biglide.control (see dynamics.pxd): the compiled laws call the model
# as C functions.

from .dynamics cimport internal_forces, inverse_dynamics, holding_forces
from .ts_model cimport memberships
