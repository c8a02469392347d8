/* The text of doubles as Python's repr(float) writes it, without Python: the shortest digit
 * string that reads back to the same double (the closest one to the double when several are
 * that short, ties to an even last digit), laid out as CPython's float_repr does
 * (Python/pystrtod.c, format_float_short with 'r': positional for decimal exponents
 * -4 <= e < 16, else d.ddde+XX with at least two exponent digits; ".0" after an integer;
 * "nan", "inf", "-inf", "-0.0").
 *
 * The digits come from Ryu's shortest algorithm (Ulf Adams, "Ryu: fast float-to-string
 * conversion", PLDI 2018): the interval of decimals that round to the double, scaled by a
 * 125-bit power of five, then digits removed while the interval still holds a shorter one.
 * Python's repr uses David Gay's dtoa (mode 0), which gives the same digits for every double
 * (tests/test_float_text.py compares both on millions of doubles and on the edge cases) at
 * about a tenth of the cost here; the whole cost of a CSV of results was that text.
 *
 * The power-of-five tables are computed by the caller with exact integers
 * (cosim/observer/float_text.py) and handed over once by cosim_float_text_init.
 */
#include <stddef.h>
#include <stdint.h>
#include <string.h>


#define MANTISSA_BITS 52
#define EXPONENT_BIAS 1023
#define POW5_BITS 125
#define POW5_COUNT 326
#define POW5_INV_COUNT 342

/* 5^i and 2^k / 5^i (rounded up) scaled to 125 bits, as [low 64 bits, high 64 bits] */
static uint64_t POW5[POW5_COUNT][2];
static uint64_t POW5_INV[POW5_INV_COUNT][2];

int cosim_float_text_init(const uint64_t *pow5, size_t n_pow5, const uint64_t *pow5_inv,
                          size_t n_pow5_inv) {
    if (n_pow5 != 2 * POW5_COUNT || n_pow5_inv != 2 * POW5_INV_COUNT)
        return -1;
    memcpy(POW5, pow5, sizeof POW5);
    memcpy(POW5_INV, pow5_inv, sizeof POW5_INV);
    return 0;
}

/* ceil(log2(5^e)) for 1 <= e <= 3528 (1 for e = 0) */
static inline int32_t pow5_bits(int32_t e) { return (int32_t)(((uint32_t)e * 1217359u) >> 19) + 1; }
/* floor(log10(2^e)) for 0 <= e <= 1650 */
static inline uint32_t log10_pow2(int32_t e) { return ((uint32_t)e * 78913u) >> 18; }
/* floor(log10(5^e)) for 0 <= e <= 2620 */
static inline uint32_t log10_pow5(int32_t e) { return ((uint32_t)e * 732923u) >> 20; }

static inline uint32_t pow5_factor(uint64_t v) { /* v > 0 */
    uint32_t n = 0;
    while (v % 5 == 0) {
        v /= 5;
        n++;
    }
    return n;
}

/* floor(m * mul / 2^j): m < 2^55, mul a 125-bit number, 64 < j < 128 */
#if defined(__SIZEOF_INT128__) && !defined(FLOAT_TEXT_PORTABLE)
typedef unsigned __int128 u128;

static inline uint64_t mul_shift(uint64_t m, const uint64_t *mul, int32_t j) {
    u128 lo = (u128)m * mul[0];
    u128 hi = (u128)m * mul[1];
    return (uint64_t)(((lo >> 64) + hi) >> (j - 64));
}
#else /* no 128-bit integers (32-bit targets): the same with 64-bit halves */
static inline uint64_t umul128(uint64_t a, uint64_t b, uint64_t *hi) {
    const uint64_t a_lo = (uint32_t)a, a_hi = a >> 32, b_lo = (uint32_t)b, b_hi = b >> 32;
    const uint64_t b00 = a_lo * b_lo, b01 = a_lo * b_hi, b10 = a_hi * b_lo, b11 = a_hi * b_hi;
    const uint64_t mid1 = b10 + (b00 >> 32);
    const uint64_t mid2 = b01 + (uint32_t)mid1;
    *hi = b11 + (mid1 >> 32) + (mid2 >> 32);
    return (mid2 << 32) | (uint32_t)b00;
}

static inline uint64_t mul_shift(uint64_t m, const uint64_t *mul, int32_t j) {
    uint64_t hi0, hi1;
    (void)umul128(m, mul[0], &hi0);
    const uint64_t lo1 = umul128(m, mul[1], &hi1);
    const uint64_t sum = lo1 + hi0;
    const uint64_t carry = hi1 + (sum < hi0);
    const int s = j - 64;
    return (sum >> s) | (carry << (64 - s));
}
#endif

/* One decimal digit off vr, vp and vm; ``last`` becomes the digit taken from vr, and
 * ``vr_zeros`` says whether every digit taken from vr before it was a zero. */
static inline void drop_digit(uint64_t *vr, uint64_t *vp, uint64_t *vm, uint32_t *last,
                              int *vr_zeros) {
    *vr_zeros &= *last == 0;
    *last = (uint32_t)(*vr % 10);
    *vr /= 10;
    *vp /= 10;
    *vm /= 10;
}

/* The shortest decimal output * 10^exp10 that reads back to the finite, non-zero double of
 * IEEE fields (mantissa, exponent). */
static void shortest(uint64_t mantissa, uint32_t exponent, uint64_t *output, int32_t *exp10) {
    int32_t e2;
    uint64_t m2;
    if (exponent == 0) {
        e2 = 1 - EXPONENT_BIAS - MANTISSA_BITS - 2;
        m2 = mantissa;
    } else {
        e2 = (int32_t)exponent - EXPONENT_BIAS - MANTISSA_BITS - 2;
        m2 = (1ull << MANTISSA_BITS) | mantissa;
    }
    /* an even mantissa: the interval's bounds read back to it too (round half to even) */
    const int even = (m2 & 1) == 0;
    /* the lower neighbour is half as far at a power of two (except the smallest normals) */
    const uint32_t mm_shift = mantissa != 0 || exponent <= 1;
    const uint64_t mv = 4 * m2, mp = 4 * m2 + 2, mm = 4 * m2 - 1 - mm_shift;

    uint64_t vr, vp, vm;
    int32_t e10;
    int vm_zeros = 0, vr_zeros = 0; /* whether what is cut off below vm, vr is all zeros */
    if (e2 >= 0) {
        const uint32_t q = log10_pow2(e2) - (e2 > 3);
        const int32_t j = -e2 + (int32_t)q + POW5_BITS + pow5_bits((int32_t)q) - 1;
        e10 = (int32_t)q;
        vr = mul_shift(mv, POW5_INV[q], j);
        vp = mul_shift(mp, POW5_INV[q], j);
        vm = mul_shift(mm, POW5_INV[q], j);
        if (q <= 21) { /* only then can 5^q divide one of them */
            if (mv % 5 == 0)
                vr_zeros = pow5_factor(mv) >= q;
            else if (even)
                vm_zeros = pow5_factor(mm) >= q;
            else
                vp -= pow5_factor(mp) >= q;
        }
    } else {
        const uint32_t q = log10_pow5(-e2) - (-e2 > 1);
        const int32_t i = -e2 - (int32_t)q;
        const int32_t j = (int32_t)q - (pow5_bits(i) - POW5_BITS);
        e10 = (int32_t)q + e2;
        vr = mul_shift(mv, POW5[i], j);
        vp = mul_shift(mp, POW5[i], j);
        vm = mul_shift(mm, POW5[i], j);
        if (q <= 1) {
            vr_zeros = 1; /* mv has at least 2 factors of two */
            if (even)
                vm_zeros = mm_shift == 1;
            else
                --vp;
        } else if (q < 63) {
            /* exact when 2^q divides mv */
            vr_zeros = (mv & ((1ull << q) - 1)) == 0;
        }
    }

    int32_t removed = 0;
    uint32_t last = 0; /* the last digit removed from vr */
    uint64_t out;
    if (vm_zeros || vr_zeros) {
        while (vp / 10 > vm / 10) {
            vm_zeros &= vm % 10 == 0;
            drop_digit(&vr, &vp, &vm, &last, &vr_zeros);
            removed++;
        }
        if (vm_zeros) {
            while (vm % 10 == 0) {
                drop_digit(&vr, &vp, &vm, &last, &vr_zeros);
                removed++;
            }
        }
        if (vr_zeros && last == 5 && vr % 2 == 0)
            last = 4; /* exactly half way: to even */
        out = vr + ((vr == vm && (!even || !vm_zeros)) || last >= 5);
    } else {
        int round_up = 0;
        if (vp / 100 > vm / 100) { /* two digits at once, the common case */
            round_up = vr % 100 >= 50;
            vr /= 100;
            vp /= 100;
            vm /= 100;
            removed += 2;
        }
        while (vp / 10 > vm / 10) {
            round_up = vr % 10 >= 5;
            vr /= 10;
            vp /= 10;
            vm /= 10;
            removed++;
        }
        out = vr + (vr == vm || round_up);
    }
    *output = out;
    *exp10 = e10 + removed;
}

/* repr(d) at p; returns the end (at most 24 bytes written) */
static char *format_double(double d, char *p) {
    uint64_t bits;
    memcpy(&bits, &d, sizeof bits);
    const uint64_t mantissa = bits & ((1ull << MANTISSA_BITS) - 1);
    const uint32_t exponent = (uint32_t)(bits >> MANTISSA_BITS) & 0x7ff;
    if (exponent == 0x7ff) {
        if (mantissa != 0) {
            memcpy(p, "nan", 3);
            return p + 3;
        }
        if (bits >> 63)
            *p++ = '-';
        memcpy(p, "inf", 3);
        return p + 3;
    }
    if (bits >> 63)
        *p++ = '-';
    if (exponent == 0 && mantissa == 0) {
        memcpy(p, "0.0", 3);
        return p + 3;
    }
    uint64_t out;
    int32_t e10;
    shortest(mantissa, exponent, &out, &e10);
    while (out % 10 == 0) { /* the digit string has no trailing zeros, as dtoa's */
        out /= 10;
        e10++;
    }
    char digits[20];
    int n = 20;
    while (out) {
        digits[--n] = (char)('0' + out % 10);
        out /= 10;
    }
    const char *dg = digits + n;
    n = 20 - n;
    const int decpt = e10 + n; /* the value is 0.<digits> * 10^decpt */
    if (decpt <= -4 || decpt > 16) {
        int x = decpt - 1;
        *p++ = dg[0];
        if (n > 1) {
            *p++ = '.';
            memcpy(p, dg + 1, (size_t)(n - 1));
            p += n - 1;
        }
        *p++ = 'e';
        *p++ = x < 0 ? '-' : '+';
        if (x < 0)
            x = -x;
        if (x >= 100) {
            *p++ = (char)('0' + x / 100);
            x %= 100;
        }
        *p++ = (char)('0' + x / 10);
        *p++ = (char)('0' + x % 10);
    } else if (decpt <= 0) {
        *p++ = '0';
        *p++ = '.';
        for (int k = 0; k < -decpt; k++)
            *p++ = '0';
        memcpy(p, dg, (size_t)n);
        p += n;
    } else if (decpt < n) {
        memcpy(p, dg, (size_t)decpt);
        p += decpt;
        *p++ = '.';
        memcpy(p, dg + decpt, (size_t)(n - decpt));
        p += n - decpt;
    } else {
        memcpy(p, dg, (size_t)n);
        p += n;
        for (int k = n; k < decpt; k++)
            *p++ = '0';
        *p++ = '.';
        *p++ = '0';
    }
    return p;
}

/* Rows of ncols doubles (row-major) as CSV lines: values separated by ',', each row ended by
 * '\n'. out holds at least nrows * ncols * COSIM_FLOAT_TEXT_MAX bytes; returns the length. */
#define COSIM_FLOAT_TEXT_MAX 25
size_t cosim_format_rows(const double *x, size_t nrows, size_t ncols, char *out) {
    char *p = out;
    for (size_t r = 0; r < nrows; r++) {
        for (size_t c = 0; c < ncols; c++) {
            p = format_double(*x++, p);
            *p++ = ',';
        }
        if (ncols)
            p[-1] = '\n';
        else
            *p++ = '\n';
    }
    return (size_t)(p - out);
}

size_t cosim_float_text_max(void) { return COSIM_FLOAT_TEXT_MAX; }
