# Cython declarations of biglide.plant (see dynamics.pxd): the compiled plant calls the rigid
# dynamics and the kinematics as C functions.

from .dynamics cimport holding_forces, joint_accelerations
from .dynamics cimport energy as rigid_energy
from .kinematics cimport forward_kinematics
