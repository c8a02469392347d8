# Cython declarations of biglide.kinematics (see dynamics.pxd).

cpdef (double, double) forward_kinematics(double a, double q1, double q2)
