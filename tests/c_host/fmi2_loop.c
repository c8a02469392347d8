/*
 * A minimal FMI 2.0 co-simulation master in C, with no Python anywhere in it: it loads several
 * FMUs with dlopen (nothing preloaded), connects Real outputs to Real inputs and steps them with
 * Gauss-Seidel in the order given, like the project's master (docs/master.md):
 *
 *   fmi2_loop STEPS STEP_SIZE FMU... -- ARG...
 *
 * FMU is UNZIPPED_DIR:MODEL_IDENTIFIER:GUID (its index, from 0, is its place in the order);
 * ARG is one of
 *   conn:SI:SVR:TI:TVR   output SVR of FMU SI feeds input TVR of FMU TI
 *   set:I:VR=VALUE       fmi2SetReal on FMU I before initialisation (parameters, inputs)
 *   seti:I:VR=VALUE      fmi2SetInteger likewise
 *   rec:I:VR             recorded: one line "row N T V..." at every communication point
 *
 * Initialisation as the project's master does it: instantiate (loggingOn), set, set up the
 * experiment [0, STEPS * STEP_SIZE], enter initialisation mode, propagate the connections in
 * the order given until nothing changes (at most number of FMUs + 2 sweeps), exit
 * initialisation mode. At every step n (t = n * STEP_SIZE, never accumulated) the recorded
 * values are read, then each FMU in order gets its inputs from its sources' current outputs
 * and steps. FMU log messages are printed as "log STATUS INSTANCE: MESSAGE". The last line is
 * "done STEPS"; the exit status is 0 then, 1 when an FMI call failed ("fail FUNCTION STATUS"),
 * 2 for bad usage or an FMU that cannot be loaded or instantiated.
 *
 * Build: cc -std=c99 -O1 -o fmi2_loop fmi2_loop.c -ldl
 */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef void *fmi2Component;
typedef unsigned int fmi2ValueReference;
typedef int fmi2Status; /* 0 OK, 1 Warning, 2 Discard, 3 Error, 4 Fatal, 5 Pending */
typedef void (*Logger)(void *, const char *, int, const char *, const char *, ...);
typedef struct {
    Logger logger;
    void *(*allocate)(size_t, size_t);
    void (*free)(void *);
    void (*step_finished)(void *, int);
    void *env;
} Callbacks;

typedef fmi2Component (*InstantiateF)(const char *, int, const char *, const char *,
                                      const Callbacks *, int, int);
typedef fmi2Status (*SetupF)(fmi2Component, int, double, double, int, double);
typedef fmi2Status (*VoidF)(fmi2Component);
typedef void (*FreeF)(fmi2Component);
typedef fmi2Status (*RealF)(fmi2Component, const fmi2ValueReference *, size_t, double *);
typedef fmi2Status (*SetRealF)(fmi2Component, const fmi2ValueReference *, size_t, const double *);
typedef fmi2Status (*DoStepF)(fmi2Component, double, double, int);
typedef fmi2Status (*SetIntF)(fmi2Component, const fmi2ValueReference *, size_t, const int *);

typedef struct {
    char *dir, *id, *guid;
    void *lib;
    fmi2Component c;
    InstantiateF instantiate;
    SetupF setup;
    VoidF enter, exit_, terminate;
    FreeF free_;
    RealF get;
    SetRealF set;
    SetIntF seti;
    DoStepF step;
} Fmu;

typedef struct {
    int si, ti;
    fmi2ValueReference svr, tvr;
    double last;
    int has_last;
} Conn;

static void logger(void *env, const char *name, int status, const char *category,
                   const char *fmt, ...) {
    static const char *names[] = {"ok", "warning", "discard", "error", "fatal", "pending"};
    char text[4096];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    (void)env;
    (void)category;
    printf("log %s %s: %s\n", status >= 0 && status <= 5 ? names[status] : "?", name, text);
}

static int failed(const char *function, int i, fmi2Status st) {
    if (st <= 1) return 0;
    printf("fail %s(FMU %d) %d\n", function, i, st);
    return 1;
}

static void *sym(Fmu *f, const char *name) {
    void *p = dlsym(f->lib, name);
    if (p == NULL) fprintf(stderr, "%s: no symbol %s\n", f->id, name);
    return p;
}

/* Set every input of FMU i from its sources; returns 1 if a value changed, -1 on failure. */
static int feed(Fmu *fmus, Conn *conns, int nconn, int i) {
    int changed = 0;
    for (int k = 0; k < nconn; k++) {
        Conn *cn = &conns[k];
        if (cn->ti != i) continue;
        double v;
        if (failed("fmi2GetReal", cn->si, fmus[cn->si].get(fmus[cn->si].c, &cn->svr, 1, &v)))
            return -1;
        if (!cn->has_last || memcmp(&v, &cn->last, sizeof v) != 0) changed = 1;
        cn->last = v;
        cn->has_last = 1;
        if (failed("fmi2SetReal", i, fmus[i].set(fmus[i].c, &cn->tvr, 1, &v))) return -1;
    }
    return changed;
}

int main(int argc, char **argv) {
    if (argc < 5) {
        fprintf(stderr, "usage: fmi2_loop STEPS STEP_SIZE DIR:ID:GUID... -- ARG...\n");
        return 2;
    }
    long steps = strtol(argv[1], NULL, 10);
    double h = strtod(argv[2], NULL);
    Fmu fmus[16];
    int n = 0, a = 3;
    for (; a < argc && strcmp(argv[a], "--") != 0 && n < 16; a++, n++) {
        memset(&fmus[n], 0, sizeof fmus[n]);
        fmus[n].dir = strtok(argv[a], ":");
        fmus[n].id = strtok(NULL, ":");
        fmus[n].guid = strtok(NULL, ":");
        if (!fmus[n].dir || !fmus[n].id || !fmus[n].guid) {
            fprintf(stderr, "bad FMU argument\n");
            return 2;
        }
    }
    Conn conns[256];
    int nconn = 0, nrec = 0, recfmu[256];
    fmi2ValueReference recvr[256];
    for (a++; a < argc; a++) {
        int i, j;
        unsigned vr, vr2;
        double value;
        if (sscanf(argv[a], "conn:%d:%u:%d:%u", &i, &vr, &j, &vr2) == 4 && nconn < 256) {
            conns[nconn++] = (Conn){i, j, vr, vr2, 0.0, 0};
        } else if (sscanf(argv[a], "rec:%d:%u", &i, &vr) == 2 && nrec < 256) {
            recfmu[nrec] = i;
            recvr[nrec++] = vr;
        } else if (sscanf(argv[a], "set:%d:%u=%lf", &i, &vr, &value) == 3 ||
                   sscanf(argv[a], "seti:%d:%u=%lf", &i, &vr, &value) == 3) {
            /* applied after instantiation, below */
        } else {
            fprintf(stderr, "bad argument %s\n", argv[a]);
            return 2;
        }
    }
    Callbacks cb = {logger, calloc, free, NULL, NULL};
    for (int i = 0; i < n; i++) {
        Fmu *f = &fmus[i];
        char path[4096], uri[4096], name[64];
        snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", f->dir, f->id);
        f->lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
        if (f->lib == NULL) {
            fprintf(stderr, "cannot load %s: %s\n", path, dlerror());
            return 2;
        }
        if (!(f->instantiate = (InstantiateF)sym(f, "fmi2Instantiate")) ||
            !(f->setup = (SetupF)sym(f, "fmi2SetupExperiment")) ||
            !(f->enter = (VoidF)sym(f, "fmi2EnterInitializationMode")) ||
            !(f->exit_ = (VoidF)sym(f, "fmi2ExitInitializationMode")) ||
            !(f->terminate = (VoidF)sym(f, "fmi2Terminate")) ||
            !(f->free_ = (FreeF)sym(f, "fmi2FreeInstance")) ||
            !(f->get = (RealF)sym(f, "fmi2GetReal")) ||
            !(f->set = (SetRealF)sym(f, "fmi2SetReal")) ||
            !(f->seti = (SetIntF)sym(f, "fmi2SetInteger")) ||
            !(f->step = (DoStepF)sym(f, "fmi2DoStep")))
            return 2;
        snprintf(uri, sizeof uri, "file://%s/resources", f->dir);
        snprintf(name, sizeof name, "fmu%d", i);
        f->c = f->instantiate(name, 1, f->guid, uri, &cb, 0, 1);
        if (f->c == NULL) {
            printf("fail fmi2Instantiate(FMU %d)\n", i);
            return 2;
        }
    }
    for (a = 1; a < argc; a++) { /* the set: arguments, now */
        int i;
        unsigned vr;
        double value;
        int iv;
        if (sscanf(argv[a], "set:%d:%u=%lf", &i, &vr, &value) == 3 &&
            failed("fmi2SetReal", i, fmus[i].set(fmus[i].c, &vr, 1, &value)))
            return 1;
        if (sscanf(argv[a], "seti:%d:%u=%d", &i, &vr, &iv) == 3 &&
            failed("fmi2SetInteger", i, fmus[i].seti(fmus[i].c, &vr, 1, &iv)))
            return 1;
    }
    double stop = steps * h;
    for (int i = 0; i < n; i++)
        if (failed("fmi2SetupExperiment", i, fmus[i].setup(fmus[i].c, 0, 0.0, 0.0, 1, stop)) ||
            failed("fmi2EnterInitializationMode", i, fmus[i].enter(fmus[i].c)))
            return 1;
    for (int sweep = 0; sweep < n + 2; sweep++) {
        int changed = 0;
        for (int i = 0; i < n; i++) {
            int c = feed(fmus, conns, nconn, i);
            if (c < 0) return 1;
            changed |= c;
        }
        if (!changed) break;
    }
    for (int i = 0; i < n; i++)
        if (failed("fmi2ExitInitializationMode", i, fmus[i].exit_(fmus[i].c))) return 1;
    for (long s = 0; s <= steps; s++) {
        double t = s * h;
        printf("row %ld %.17g", s, t);
        for (int r = 0; r < nrec; r++) {
            double v;
            if (failed("fmi2GetReal", recfmu[r], fmus[recfmu[r]].get(fmus[recfmu[r]].c, &recvr[r],
                                                                      1, &v)))
                return 1;
            printf(" %.17g", v);
        }
        printf("\n");
        if (s == steps) break;
        for (int i = 0; i < n; i++) {
            if (feed(fmus, conns, nconn, i) < 0) return 1;
            if (failed("fmi2DoStep", i, fmus[i].step(fmus[i].c, t, h, 1))) return 1;
        }
    }
    for (int i = 0; i < n; i++) {
        if (failed("fmi2Terminate", i, fmus[i].terminate(fmus[i].c))) return 1;
        fmus[i].free_(fmus[i].c);
    }
    printf("done %ld\n", steps);
    return 0;
}
