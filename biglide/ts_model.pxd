# Cython declarations of biglide.ts_model (see dynamics.pxd): the memberships, called by the
# compiled PDC law at every evaluation, as a C call.

cpdef (double, double, double, double, bint) memberships(
    double lam1, double lam2, double lo1, double hi1, double lo2, double hi2)
