# Cython declarations of biglide.control (see dynamics.pxd): the controllers as extension types
# whose attributes are C fields, their laws as C functions, and the model called as C
# functions. control.py keeps the equations; this file the C types.

cimport cython

from .dynamics cimport internal_forces, inverse_dynamics, holding_forces
from .ts_model cimport memberships


@cython.locals(x=cython.double)
cpdef _check_inputs(values, names)

cpdef double _sat(double v, double vmax)


cdef class PdcController:
    cdef public object gains, mode, params, body
    cdef public double a, Gamma_max
    # the four Fbar_i flat as C doubles (a typed memoryview of an array('d'))
    cdef double[:] _F
    cdef public double xi1, xi2, t
    cdef public bint started
    cdef public Py_ssize_t violations

    @cython.locals(l1=cython.double, l2=cython.double, h1=cython.double, h2=cython.double,
                   h3=cython.double, h4=cython.double, x0=cython.double, x1=cython.double,
                   x2=cython.double, x3=cython.double, ff1=cython.double, ff2=cython.double,
                   xi1=cython.double, xi2=cython.double, r1=cython.double, r2=cython.double,
                   L11=cython.double, L12=cython.double, L21=cython.double, L22=cython.double,
                   det=cython.double, u1=cython.double, u2=cython.double, e1=cython.double,
                   e2=cython.double, Gm=cython.double, G1=cython.double, G2=cython.double,
                   a=cython.double, f10=cython.double, f20=cython.double, f11=cython.double,
                   f21=cython.double, f12=cython.double, f22=cython.double, f13=cython.double,
                   f23=cython.double, f14=cython.double, f24=cython.double, f15=cython.double,
                   f25=cython.double, F=cython.double[:], viol=cython.bint,
                   G01=cython.double, G02=cython.double)
    cdef object _law(self, double q1, double q2, double dq1, double dq2, double q1_ref,
                     double q2_ref, double dq1_ref, double dq2_ref, double ddq1_ref,
                     double ddq2_ref, double Gamma1_prev, double Gamma2_prev)


cdef class CtcController:
    cdef public double omega, Kp, Kd, Ki, Kp2, Kd2, Ki2
    cdef public object params, body
    cdef public double Gamma_max, z1, z2, t

    @cython.locals(Kp=cython.double, Kd=cython.double, Ki=cython.double, Kp2=cython.double,
                   Kd2=cython.double, Ki2=cython.double, e1=cython.double,
                   e2=cython.double, v1=cython.double, v2=cython.double, u1=cython.double,
                   u2=cython.double, m1=cython.double, m2=cython.double, Gm=cython.double,
                   G1=cython.double, G2=cython.double)
    cdef object _law(self, double q1, double q2, double dq1, double dq2, double q1_ref,
                     double q2_ref, double dq1_ref, double dq2_ref, double ddq1_ref,
                     double ddq2_ref)
