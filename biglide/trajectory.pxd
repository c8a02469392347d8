# Cython declarations of biglide.trajectory (see dynamics.pxd): the rest-to-rest law as a C
# call from the compiled trajectory.

cpdef (double, double, double) profile_law(int profile, double tau)


cdef class TrajectoryClock:
    cdef public object trajectory
    cdef public double t
    cdef double _cache_t
    cdef bint _cached
    cdef object _cache

    cpdef point(self)
    cpdef list row(self)
