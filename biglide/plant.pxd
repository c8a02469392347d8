# Cython declarations of biglide.plant (see dynamics.pxd): the plant as an extension type whose
# attributes are C fields, its integrator's methods as C functions, and the rigid dynamics and
# the kinematics called as C functions. plant.py keeps the equations; this file the C types.

cimport cython

from .dynamics cimport holding_forces, joint_accelerations
from .dynamics cimport energy as rigid_energy
from .kinematics cimport forward_kinematics


@cython.locals(x=cython.double)
cdef bint _all_finite(tuple s)


cdef class AugmentedPlant:
    cdef public object params, body, stroke
    # the parameters the integrator reads at every evaluation, as C doubles (Parameters' names)
    cdef public double k_t, b_t, m_a, b1, b2, Gamma_fs, Gamma_fc, v_s, Gamma_max
    cdef public bint friction
    cdef public double h_max, t
    cdef public double q1, q2, dq1, dq2, qa1, qa2, dqa1, dqa2, x, y, dx, dy
    cdef public double lambda1, lambda2, Gamma1_applied, Gamma2_applied, W_in, E_diss
    cdef public object mode1, mode2
    cdef public tuple _s, _modes

    @cython.locals(t0=cython.double, n_needed=cython.double, Ga1=cython.double,
                   Ga2=cython.double, hs=cython.double, W=cython.double, E=cython.double,
                   t=cython.double, m1=cython.int, m2=cython.int, n=cython.Py_ssize_t,
                   i=cython.Py_ssize_t)
    cpdef step(self, double h, double G1, double G2)

    cpdef list outputs(self, double G1, double G2)

    @cython.locals(T=cython.double, V=cython.double, d1=cython.double, d2=cython.double,
                   Ta=cython.double)
    cdef double _stored_energy(self)

    @cython.locals(a=cython.double, c=cython.double, Gt1=cython.double, Gt2=cython.double,
                   l1=cython.double, l2=cython.double)
    cdef _set(self, double t, tuple s, int m1, int m2, double W, double E, double Ga1,
              double Ga2)

    @cython.locals(lo1=cython.double, hi1=cython.double, lo2=cython.double, hi2=cython.double,
                   d=cython.double)
    cdef _check_position(self, double t, double q1, double q2, s)

    @cython.locals(k_t=cython.double, b_t=cython.double, Gt1=cython.double, Gt2=cython.double,
                   qdd1=cython.double, qdd2=cython.double, f1=cython.double, f2=cython.double,
                   a1=cython.double, a2=cython.double, fs=cython.double, fc=cython.double,
                   vs=cython.double, w1=cython.double, w2=cython.double, P_in=cython.double,
                   P_d=cython.double)
    cdef (double, double, double, double, double, double, double, double, double, double) \
        _derivatives(self, double q1, double q2, double dq1, double dq2, double qa1,
                     double qa2, double v1, double v2, int m1, int m2, double Ga1, double Ga2)

    @cython.locals(x0=cython.double, x1=cython.double, x2=cython.double, x3=cython.double,
                   x4=cython.double, x5=cython.double, x6=cython.double, x7=cython.double,
                   a0=cython.double, a1=cython.double, a2=cython.double, a3=cython.double,
                   a4=cython.double, a5=cython.double, a6=cython.double, a7=cython.double,
                   b0=cython.double, b1=cython.double, b2=cython.double, b3=cython.double,
                   b4=cython.double, b5=cython.double, b6=cython.double, b7=cython.double,
                   c0=cython.double, c1=cython.double, c2=cython.double, c3=cython.double,
                   c4=cython.double, c5=cython.double, c6=cython.double, c7=cython.double,
                   e0=cython.double, e1=cython.double, e2=cython.double, e3=cython.double,
                   e4=cython.double, e5=cython.double, e6=cython.double, e7=cython.double,
                   p1=cython.double, p2=cython.double, p3=cython.double, p4=cython.double,
                   d1=cython.double, d2=cython.double, d3=cython.double, d4=cython.double,
                   h2=cython.double, h6=cython.double)
    cdef tuple _rk4(self, tuple s, double h, int m1, int m2, double W, double E, double Ga1,
                    double Ga2)

    cdef double _net_force(self, s, int i, double Ga)

    @cython.locals(F=cython.double)
    cdef (int, int) _modes_at(self, s, int m1, int m2, double Ga1, double Ga2)

    cdef bint _triggered(self, s, int m1, int m2, double Ga1, double Ga2)

    @cython.locals(lo=cython.double, hi=cython.double, mid=cython.double,
                   remaining=cython.double)
    cdef tuple _substep(self, double t, double h, tuple s, int m1, int m2, double W, double E,
                        double Ga1, double Ga2)
