# Cython declarations of biglide.trajectory (see dynamics.pxd): the rest-to-rest law as a C
# call from the compiled trajectory.

cpdef (double, double, double) profile_law(int profile, double tau)
