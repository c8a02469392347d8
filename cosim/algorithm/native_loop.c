/* The fixed-step stepping loop in C (cosim/algorithm/native.py builds and drives it).
 *
 * It does, base step after base step, exactly what cosim/algorithm/execution.py's _loop does with the
 * stepper of cosim/algorithm/fixed_step.py and the recorder of cosim/observer/recorder.py:
 * read the recorded outputs the schedule asks for, write a record row, then for every due
 * instance read its inputs' sources, check the Real inputs for NaN/inf, set them and call
 * fmi2DoStep, all through the FMUs' own function pointers. Everything that needs Python (a
 * failure's message, a stop condition's call, progress, flushing streamed rows, signals) makes
 * it return with a code and where it stopped; the Python driver then does that part and calls
 * it again. The plan (tables of pointers) is built once per run by native.py and stays owned
 * by Python objects that outlive every call.
 */
#include <math.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

typedef int (*do_step_fn)(void *, double, double, int);
typedef int (*values_fn)(void *, const unsigned int *, size_t, void *);

typedef struct {      /* one fmi2Get or fmi2Set call over a preallocated buffer */
    void *fn;
    void *component;
    const unsigned int *vrs;
    size_t n;
    void *buffer;
    int instance;      /* the source (transfers), the target (sets) or the read instance */
    int real;          /* sets: a Real buffer, checked for NaN/inf first */
} Call;

typedef struct {      /* one recorded read buffer -> its columns of the row */
    const void *buffer;
    int real;          /* double buffer, else fmi2Integer/fmi2Boolean (int) */
    int n;
    const int *columns;
} Copy;

typedef struct {      /* per instance: its calls, as [begin, end) ranges of the tables */
    void *do_step;
    void *component;
    double H;
    long M;
    int all_begin, all_end;     /* transfers read when it is due, before anything steps */
    int step_begin, step_end;   /* transfers read just before it steps */
    int set_begin, set_end;     /* its input sets */
    int read_begin, read_end;   /* its recorded reads */
} Inst;

typedef struct {
    int due_begin, due_end;     /* into due_list */
    int reads_begin, reads_end; /* into reads_list */
    int record;
} Phase;

typedef struct {
    /* the run */
    long N, P;
    double t0, base;
    const Inst *insts;
    const Phase *phases;
    const int *due_list, *reads_list;
    const Call *transfers, *sets, *reads;
    int any_all, any_step;
    /* the recorder */
    const Copy *copies;
    int n_copies, n_cols;
    double *values, *times;
    long capacity;
    long rows;                  /* rows written (the driver's recorder.rows), updated here */
    const int *box_cols;
    const double *box_lo, *box_hi;
    int n_box;
    /* where a return left off */
    long n;                     /* the base step the code refers to */
    int instance, status, index;
    double h;
} Plan;

enum {
    DONE = 0,          /* every base step in [n, n_stop) done */
    PAUSED = 1,        /* at n == pause: sampled and recorded, not stepped */
    NEED_FLUSH = 2,    /* n is a record point and the row buffer is full: nothing done at n */
    ROW_NONFINITE = 3, /* row `rows` (written, not counted) holds a NaN/inf at column `index` */
    CHECK_ROW = 4,     /* row `rows` (written, not counted) is outside the stop condition's box */
    READ_FAILED = 5,   /* a recorded read of `instance` returned `status` */
    GET_FAILED = 6,    /* a transfer from `instance` returned `status` */
    NONFINITE_INPUT = 7, /* `instance`'s input set `index` holds a NaN/inf (nothing set) */
    SET_FAILED = 8,    /* a set of `instance`'s inputs returned `status` */
    STEP_FAILED = 9    /* fmi2DoStep of `instance` over `h` returned `status` */
};

#define FMI2_WARNING 1

/* t rounded to 15 significant digits, as cosim.timegrid.clean_time (float(f"{t:.15g}"):
 * both conversions are correctly rounded in Python and in glibc, so the double is the same).
 *
 * The text round trip costs about 3 k instructions, a tenth of a step's own work in the loop,
 * so it is the fallback of an exact shortcut: with t = m * 10^-k + r, m the 15-digit integer
 * and |r| well away from half a unit of the last digit, m = nearbyint(t * 10^k) is the digits
 * "%.15g" prints (the product's own rounding error, <= 0.07 here, cannot cross the .5), and
 * m / 10^k or m * 10^-k is the double strtod returns: m < 2^53 and 10^|k| (|k| <= 22) are
 * exact doubles, so the one division or product is correctly rounded (Clinger's fast path).
 * Anything else (a product within 0.25 of a .5, more than 22 digits of scale, not finite, 0)
 * takes the round trip. tests/test_native_loop.py compares it with Python's on 10^6 times. */
static const double POW10[23] = {1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10,
                                 1e11, 1e12, 1e13, 1e14, 1e15, 1e16, 1e17, 1e18, 1e19, 1e20,
                                 1e21, 1e22};

static double clean_time_text(double t) {
    char text[64];
    snprintf(text, sizeof text, "%.15g", t);
    return strtod(text, NULL);
}

double cosim_clean_time(double t) {
    double a = fabs(t);
    if (!(a > 0.0) || !isfinite(a)) return clean_time_text(t);
    int e = (int)floor(log10(a));  /* a in [10^e, 10^(e+1)), give or take one at the edges */
    int k = 14 - e;                /* scale to 15 digits before the point */
    if (k < -22 || k > 22) return clean_time_text(t);
    double scaled = k >= 0 ? a * POW10[k] : a / POW10[-k];
    if (!(scaled >= 1e14 && scaled < 1e15)) return clean_time_text(t);  /* log10's edge */
    double m = nearbyint(scaled);
    if (fabs(scaled - floor(scaled) - 0.5) < 0.25) return clean_time_text(t);
    if (m >= 1e15) return clean_time_text(t);  /* 999...9.6 rounds up to 16 digits */
    double r = k >= 0 ? m / POW10[k] : m * POW10[-k];
    return t < 0 ? -r : r;
}

#define clean_time cosim_clean_time

static int call_all(Plan *p, const Call *c, int begin, int end, int code) {
    for (int k = begin; k < end; k++) {
        int st = ((values_fn)c[k].fn)(c[k].component, c[k].vrs, c[k].n, c[k].buffer);
        if (st > FMI2_WARNING) {
            p->instance = c[k].instance;
            p->status = st;
            return code;
        }
    }
    return DONE;
}

static int sample(Plan *p, const int *list, int begin, int end) {
    for (int k = begin; k < end; k++) {
        const Inst *in = &p->insts[list[k]];
        int code = call_all(p, p->reads, in->read_begin, in->read_end, READ_FAILED);
        if (code != DONE) return code;
    }
    return DONE;
}

static int record(Plan *p, double t) {
    double *row = p->values + (size_t)p->rows * (size_t)p->n_cols;
    for (int k = 0; k < p->n_copies; k++) {
        const Copy *c = &p->copies[k];
        if (c->real) {
            const double *b = (const double *)c->buffer;
            for (int j = 0; j < c->n; j++) row[c->columns[j]] = b[j];
        } else {
            const int *b = (const int *)c->buffer;
            for (int j = 0; j < c->n; j++) row[c->columns[j]] = (double)b[j];
        }
    }
    p->times[p->rows] = clean_time(t);
    for (int k = 0; k < p->n_cols; k++) {
        if (!isfinite(row[k])) {
            p->index = k;
            return ROW_NONFINITE;
        }
    }
    for (int k = 0; k < p->n_box; k++) {
        double v = row[p->box_cols[k]];
        if (!(p->box_lo[k] <= v && v <= p->box_hi[k])) return CHECK_ROW;
    }
    p->rows++;
    return DONE;
}

static int set_inputs(Plan *p, const Inst *in, int i) {
    for (int k = in->set_begin; k < in->set_end; k++) {
        const Call *c = &p->sets[k];
        if (c->real) {
            /* the Python driver's test: the plain sum, then x - x (NaN unless finite) */
            const double *b = (const double *)c->buffer;
            double x = 0.0;
            for (size_t j = 0; j < c->n; j++) x += b[j];
            if (!(x - x == 0.0)) {
                p->instance = i;
                p->index = k - in->set_begin;
                return NONFINITE_INPUT;
            }
        }
        int st = ((values_fn)c->fn)(c->component, c->vrs, c->n, c->buffer);
        if (st > FMI2_WARNING) {
            p->instance = i;
            p->status = st;
            return SET_FAILED;
        }
    }
    return DONE;
}

static int step(Plan *p, long n, double t, const Phase *ph) {
    int code;
    if (p->any_all) {
        for (int k = ph->due_begin; k < ph->due_end; k++) {
            const Inst *in = &p->insts[p->due_list[k]];
            code = call_all(p, p->transfers, in->all_begin, in->all_end, GET_FAILED);
            if (code != DONE) return code;
        }
    }
    for (int k = ph->due_begin; k < ph->due_end; k++) {
        int i = p->due_list[k];
        const Inst *in = &p->insts[i];
        if (p->any_step) {
            code = call_all(p, p->transfers, in->step_begin, in->step_end, GET_FAILED);
            if (code != DONE) return code;
        }
        code = set_inputs(p, in, i);
        if (code != DONE) return code;
        /* the last step is cut at the stop time when it is not a multiple of H[i] */
        double h = n + in->M <= p->N ? in->H : (double)(p->N - n) * p->base;
        int st = ((do_step_fn)in->do_step)(in->component, t, h, 1);
        if (st > FMI2_WARNING) {
            p->instance = i;
            p->status = st;
            p->h = h;
            return STEP_FAILED;
        }
    }
    return DONE;
}

static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* Base steps n0 .. n_stop - 1 (n_stop <= N: the final point is the driver's). With `resume`
 * = 1 the first step's sampling and recording are already done, with 2 its pause too. Returns DONE early, `n` the next
 * step, once `budget` seconds have passed: the caller holds the GIL (and checks for signals)
 * between calls, so a slow FMU does not keep Python's other threads waiting long. */
int cosim_run(Plan *p, long n0, long n_stop, long pause, int resume, double budget) {
    double deadline = now() + budget;
    for (long n = n0; n < n_stop; n++) {
        const Phase *ph = &p->phases[n % p->P];
        double t = p->t0 + (double)n * p->base;
        int code;
        p->n = n;
        if (resume == 0) {
            if (ph->record && p->rows == p->capacity) return NEED_FLUSH;
            code = sample(p, p->reads_list, ph->reads_begin, ph->reads_end);
            if (code != DONE) return code;
            if (ph->record) {
                code = record(p, t);
                if (code != DONE) return code;
            }
        }
        if (resume < 2 && n == pause) return PAUSED;
        resume = 0;
        code = step(p, n, t, ph);
        if (code != DONE) return code;
        if (n + 1 < n_stop && now() > deadline) {
            p->n = n + 1;
            return DONE;
        }
    }
    p->n = n_stop;
    return DONE;
}
