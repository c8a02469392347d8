/*
 * A minimal FMI 2.0 co-simulation host in C, to check that the project's FMUs run outside
 * Python hosts: dlopen() the FMU's binary, resolve the FMI 2 functions, instantiate, set
 * values, initialise, call fmi2DoStep N times, read values, terminate, free.
 *
 *   fmi2_host UNZIPPED_FMU_DIR MODEL_IDENTIFIER GUID STEPS STEP_SIZE [ARG ...]
 *
 * ARG is one of
 *   set:VR=VALUE      fmi2SetReal before initialisation (parameters, inputs)
 *   get:VR            fmi2GetReal after the last step, printed as "value VR VALUE" (%.17g)
 *   trace:VR          fmi2GetReal after every step, printed as "trace STEP VR VALUE"
 *
 * Every FMU log message is printed as "log STATUS CATEGORY: MESSAGE". The last line is
 * "done STEPS" when every call returned fmi2OK/fmi2Warning; the exit status is 0 then,
 * 1 when an FMI call failed (the line "fail FUNCTION STATUS" says which), 2 for bad usage or
 * a library that cannot be loaded.
 *
 * pythonfmu binaries do not link libpython: the host must make its symbols global before
 * loading the FMU, e.g. LD_PRELOAD=/path/to/libpython3.X.so (see docs/using-the-fmus.md).
 * Communication points are t = n * STEP_SIZE (not accumulated), as in the cosim master.
 *
 * Build: cc -std=c99 -O1 -o fmi2_host fmi2_host.c -ldl
 */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* --- the FMI 2.0 types and signatures we need (from fmi2FunctionTypes.h) --------------- */
typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef const char *fmi2String;
typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;

typedef void (*fmi2CallbackLogger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String,
                                   fmi2String, ...);
typedef void *(*fmi2CallbackAllocateMemory)(size_t, size_t);
typedef void (*fmi2CallbackFreeMemory)(void *);
typedef void (*fmi2StepFinished)(fmi2ComponentEnvironment, fmi2Status);

typedef struct {
    fmi2CallbackLogger logger;
    fmi2CallbackAllocateMemory allocateMemory;
    fmi2CallbackFreeMemory freeMemory;
    fmi2StepFinished stepFinished;
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

typedef const char *(*fmi2GetVersionTYPE)(void);
typedef fmi2Component (*fmi2InstantiateTYPE)(fmi2String, fmi2Type, fmi2String, fmi2String,
                                             const fmi2CallbackFunctions *, fmi2Boolean,
                                             fmi2Boolean);
typedef void (*fmi2FreeInstanceTYPE)(fmi2Component);
typedef fmi2Status (*fmi2SetupExperimentTYPE)(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real,
                                              fmi2Boolean, fmi2Real);
typedef fmi2Status (*fmi2ComponentTYPE)(fmi2Component);
typedef fmi2Status (*fmi2SetRealTYPE)(fmi2Component, const fmi2ValueReference[], size_t,
                                      const fmi2Real[]);
typedef fmi2Status (*fmi2GetRealTYPE)(fmi2Component, const fmi2ValueReference[], size_t,
                                      fmi2Real[]);
typedef fmi2Status (*fmi2DoStepTYPE)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean);

static const char *status_name(int s) {
    static const char *names[] = {"ok", "warning", "discard", "error", "fatal", "pending"};
    return (s >= 0 && s <= 5) ? names[s] : "unknown";
}

static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    (void)env;
    (void)instance;
    va_list args;
    va_start(args, message);
    printf("log %s %s: ", status_name(status), category ? category : "");
    vprintf(message ? message : "", args);
    printf("\n");
    va_end(args);
    fflush(stdout);
}

static void *sym(void *lib, const char *name) {
    void *f = dlsym(lib, name);
    if (f == NULL) {
        fprintf(stderr, "fmi2_host: %s not found: %s\n", name, dlerror());
        exit(2);
    }
    return f;
}

#define CHECK(call, name)                                                \
    do {                                                                 \
        fmi2Status st_ = (call);                                         \
        if (st_ > fmi2Warning) {                                         \
            printf("fail %s %s\n", name, status_name(st_));              \
            failed = 1;                                                  \
            goto cleanup;                                                \
        }                                                                \
    } while (0)

#define MAX_ARGS 256

int main(int argc, char **argv) {
    if (argc < 6) {
        fprintf(stderr, "usage: %s UNZIPPED_FMU_DIR MODEL_IDENTIFIER GUID STEPS STEP_SIZE "
                        "[set:VR=VALUE|get:VR|trace:VR ...]\n", argv[0]);
        return 2;
    }
    const char *dir = argv[1], *ident = argv[2], *guid = argv[3];
    long steps = strtol(argv[4], NULL, 10);
    double h = strtod(argv[5], NULL);

    fmi2ValueReference set_vr[MAX_ARGS], get_vr[MAX_ARGS], trace_vr[MAX_ARGS];
    double set_val[MAX_ARGS];
    size_t n_set = 0, n_get = 0, n_trace = 0;
    for (int i = 6; i < argc && i - 6 < MAX_ARGS; i++) {
        if (strncmp(argv[i], "set:", 4) == 0) {
            char *eq = strchr(argv[i] + 4, '=');
            if (eq == NULL) { fprintf(stderr, "bad argument %s\n", argv[i]); return 2; }
            set_vr[n_set] = (fmi2ValueReference)strtoul(argv[i] + 4, NULL, 10);
            set_val[n_set++] = strtod(eq + 1, NULL);
        } else if (strncmp(argv[i], "get:", 4) == 0) {
            get_vr[n_get++] = (fmi2ValueReference)strtoul(argv[i] + 4, NULL, 10);
        } else if (strncmp(argv[i], "trace:", 6) == 0) {
            trace_vr[n_trace++] = (fmi2ValueReference)strtoul(argv[i] + 6, NULL, 10);
        } else {
            fprintf(stderr, "bad argument %s\n", argv[i]);
            return 2;
        }
    }

    char lib_path[4096], resources[4096];
    snprintf(lib_path, sizeof lib_path, "%s/binaries/linux64/%s.so", dir, ident);
    snprintf(resources, sizeof resources, "file://%s/resources", dir);

    void *lib = dlopen(lib_path, RTLD_NOW | RTLD_LOCAL);
    if (lib == NULL) {
        fprintf(stderr, "fmi2_host: cannot load %s: %s\n", lib_path, dlerror());
        return 2;
    }
    fmi2GetVersionTYPE getVersion = (fmi2GetVersionTYPE)sym(lib, "fmi2GetVersion");
    fmi2InstantiateTYPE instantiate = (fmi2InstantiateTYPE)sym(lib, "fmi2Instantiate");
    fmi2FreeInstanceTYPE freeInstance = (fmi2FreeInstanceTYPE)sym(lib, "fmi2FreeInstance");
    fmi2SetupExperimentTYPE setupExperiment =
        (fmi2SetupExperimentTYPE)sym(lib, "fmi2SetupExperiment");
    fmi2ComponentTYPE enterInit = (fmi2ComponentTYPE)sym(lib, "fmi2EnterInitializationMode");
    fmi2ComponentTYPE exitInit = (fmi2ComponentTYPE)sym(lib, "fmi2ExitInitializationMode");
    fmi2ComponentTYPE terminate = (fmi2ComponentTYPE)sym(lib, "fmi2Terminate");
    fmi2SetRealTYPE setReal = (fmi2SetRealTYPE)sym(lib, "fmi2SetReal");
    fmi2GetRealTYPE getReal = (fmi2GetRealTYPE)sym(lib, "fmi2GetReal");
    fmi2DoStepTYPE doStep = (fmi2DoStepTYPE)sym(lib, "fmi2DoStep");

    printf("version %s\n", getVersion());
    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    fmi2Component c = instantiate("host", fmi2CoSimulation, guid, resources, &callbacks, 0, 1);
    if (c == NULL) {
        printf("fail fmi2Instantiate null\n");
        return 1;
    }
    int failed = 0, initialized = 0;
    long n = 0;
    double value[MAX_ARGS];
    if (n_set) CHECK(setReal(c, set_vr, n_set, set_val), "fmi2SetReal");
    CHECK(setupExperiment(c, 0, 0.0, 0.0, 1, steps * h), "fmi2SetupExperiment");
    CHECK(enterInit(c), "fmi2EnterInitializationMode");
    CHECK(exitInit(c), "fmi2ExitInitializationMode");
    initialized = 1;
    for (n = 0; n < steps; n++) {
        CHECK(doStep(c, n * h, h, 1), "fmi2DoStep");
        if (n_trace) {
            CHECK(getReal(c, trace_vr, n_trace, value), "fmi2GetReal");
            for (size_t k = 0; k < n_trace; k++)
                printf("trace %ld %u %.17g\n", n + 1, trace_vr[k], value[k]);
        }
    }
    if (n_get) {
        CHECK(getReal(c, get_vr, n_get, value), "fmi2GetReal");
        for (size_t k = 0; k < n_get; k++) printf("value %u %.17g\n", get_vr[k], value[k]);
    }
cleanup:
    if (initialized && !failed) {
        fmi2Status st = terminate(c);
        if (st > fmi2Warning) { printf("fail fmi2Terminate %s\n", status_name(st)); failed = 1; }
    }
    freeInstance(c);
    if (!failed) printf("done %ld\n", n);
    fflush(stdout);
    dlclose(lib);
    return failed ? 1 : 0;
}
