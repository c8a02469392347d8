# Cython declarations of biglide.dynamics, used only when the FMU build compiles the model
# (cosim/fmucompile.py): the functions other compiled modules call at every step become C calls
# (cpdef: still Python functions too) that take and return C doubles, so a call boxes nothing.
# Plain Python never reads this file.

cpdef (double, double) _geometry(double a, double q1, double q2)
cpdef (double, double, double, double) joint_accelerations(
    object body, double q1, double q2, double dq1, double dq2, double G1, double G2)
cpdef (double, double) inverse_dynamics(
    object body, double q1, double q2, double dq1, double dq2, double ddq1, double ddq2)
cpdef (double, double) holding_forces(object body, double q1, double q2)
cpdef (double, double) energy(object body, double q1, double q2, double dq1, double dq2)
cpdef (double, double) internal_forces(
    object body, double q1, double q2, double dq1, double dq2, double G1, double G2)
