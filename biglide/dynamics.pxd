# Cython declarations of biglide.dynamics, used only when the FMU build compiles the model
# (cosim/fmucompile.py): the functions other compiled modules call at every step become C calls
# (cpdef: still Python functions too) that take and return C doubles, so a call boxes nothing.
# Plain Python never reads this file: dynamics.py keeps the equations, this file the C types.

cimport cython

@cython.locals(c=cython.double, y2=cython.double)
cpdef (double, double) _geometry(double a, double q1, double q2)

@cython.locals(e1=cython.double, e2=cython.double, quarter=cython.double, rrD=cython.double)
cdef inline (double, double, double) _mass(double a, double m1, double m2, double ms1,
                                           double ms2, double mX, double r, double D2)

@cython.locals(a=cython.double, m1=cython.double, m2=cython.double, ms1=cython.double,
               ms2=cython.double, J1=cython.double, J2=cython.double, mX=cython.double,
               b1=cython.double, b2=cython.double, g=cython.double, c=cython.double,
               y=cython.double)
cpdef (double, double, double, double) joint_accelerations(
    object body, double q1, double q2, double dq1, double dq2, double G1, double G2)

@cython.locals(a=cython.double, m1=cython.double, m2=cython.double, ms1=cython.double,
               ms2=cython.double, J1=cython.double, J2=cython.double, mX=cython.double,
               b1=cython.double, b2=cython.double, g=cython.double, c=cython.double,
               y=cython.double)
cpdef (double, double) inverse_dynamics(
    object body, double q1, double q2, double dq1, double dq2, double ddq1, double ddq2)

cpdef (double, double) holding_forces(object body, double q1, double q2)

@cython.locals(a=cython.double, m1=cython.double, m2=cython.double, ms1=cython.double,
               ms2=cython.double, J1=cython.double, J2=cython.double, mX=cython.double,
               g=cython.double, c=cython.double, y=cython.double)
cpdef (double, double) energy(object body, double q1, double q2, double dq1, double dq2)

cpdef (double, double) internal_forces(
    object body, double q1, double q2, double dq1, double dq2, double G1, double G2)
