/*
 * A minimal FMI 3.0 co-simulation host in C, to check that the project's FMI 3.0 FMUs run
 * outside Python hosts: dlopen() the FMU's binary (nothing preloaded), instantiate, set Float64
 * values, initialise, call fmi3DoStep N times, read Float64 values, terminate, free.
 *
 *   fmi3_host UNZIPPED_FMU_DIR MODEL_IDENTIFIER INSTANTIATION_TOKEN STEPS STEP_SIZE [ARG ...]
 *
 * ARG is set:VR=VALUE (fmi3SetFloat64 in initialisation mode) or get:VR (fmi3GetFloat64 after
 * the last step, printed as "value VR VALUE" with %.17g). Every log message is printed as
 * "log STATUS CATEGORY: MESSAGE". The last line is "done STEPS" when every call returned
 * fmi3OK/fmi3Warning (exit status 0); "fail FUNCTION STATUS" and exit status 1 otherwise; 2 for
 * bad usage or a library that cannot be loaded. t = n * STEP_SIZE, never accumulated.
 *
 * Build: cc -std=c99 -O1 -o fmi3_host fmi3_host.c -ldl
 */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef void *Instance;
typedef int Status; /* 0 OK, 1 Warning, 2 Discard, 3 Error, 4 Fatal */
typedef void (*LogMessage)(void *, Status, const char *, const char *);
typedef Instance (*InstantiateF)(const char *, const char *, const char *, bool, bool, bool,
                                 bool, const uint32_t *, size_t, void *, LogMessage, void *);
typedef Status (*EnterInitF)(Instance, bool, double, double, bool, double);
typedef Status (*VoidF)(Instance);
typedef void (*FreeF)(Instance);
typedef Status (*GetF)(Instance, const uint32_t *, size_t, double *, size_t);
typedef Status (*SetF)(Instance, const uint32_t *, size_t, const double *, size_t);
typedef Status (*DoStepF)(Instance, double, double, bool, bool *, bool *, bool *, double *);

static void log_message(void *env, Status status, const char *category, const char *message) {
    static const char *names[] = {"ok", "warning", "discard", "error", "fatal"};
    (void)env;
    printf("log %s %s: %s\n", status >= 0 && status <= 4 ? names[status] : "?",
           category ? category : "", message ? message : "");
}

static int failed(const char *function, Status st) {
    if (st <= 1) return 0;
    printf("fail %s %d\n", function, st);
    return 1;
}

int main(int argc, char **argv) {
    if (argc < 6) {
        fprintf(stderr, "usage: fmi3_host DIR MODEL_IDENTIFIER TOKEN STEPS STEP_SIZE [ARG...]\n");
        return 2;
    }
    const char *dir = argv[1], *id = argv[2], *token = argv[3];
    long steps = strtol(argv[4], NULL, 10);
    double h = strtod(argv[5], NULL);
    char path[4096], resources[4096];
    snprintf(path, sizeof path, "%s/binaries/x86_64-linux/%s.so", dir, id);
    snprintf(resources, sizeof resources, "%s/resources/", dir);
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (lib == NULL) {
        fprintf(stderr, "cannot load %s: %s\n", path, dlerror());
        return 2;
    }
    const char *(*version)(void) = (const char *(*)(void))dlsym(lib, "fmi3GetVersion");
    InstantiateF instantiate = (InstantiateF)dlsym(lib, "fmi3InstantiateCoSimulation");
    EnterInitF enter = (EnterInitF)dlsym(lib, "fmi3EnterInitializationMode");
    VoidF exit_init = (VoidF)dlsym(lib, "fmi3ExitInitializationMode");
    VoidF terminate = (VoidF)dlsym(lib, "fmi3Terminate");
    FreeF free_instance = (FreeF)dlsym(lib, "fmi3FreeInstance");
    GetF get = (GetF)dlsym(lib, "fmi3GetFloat64");
    SetF set = (SetF)dlsym(lib, "fmi3SetFloat64");
    DoStepF do_step = (DoStepF)dlsym(lib, "fmi3DoStep");
    if (!version || !instantiate || !enter || !exit_init || !terminate || !free_instance || !get ||
        !set || !do_step) {
        fprintf(stderr, "%s: an FMI 3.0 function is missing\n", path);
        return 2;
    }
    printf("version %s\n", version());
    Instance c = instantiate("host", token, resources, false, true, false, false, NULL, 0, NULL,
                             log_message, NULL);
    if (c == NULL) {
        printf("fail fmi3InstantiateCoSimulation null\n");
        return 1;
    }
    if (failed("fmi3EnterInitializationMode", enter(c, false, 0.0, 0.0, true, steps * h)))
        return 1;
    for (int i = 6; i < argc; i++) {
        unsigned vr;
        double value;
        if (sscanf(argv[i], "set:%u=%lf", &vr, &value) == 2) {
            uint32_t r = vr;
            if (failed("fmi3SetFloat64", set(c, &r, 1, &value, 1))) return 1;
        }
    }
    if (failed("fmi3ExitInitializationMode", exit_init(c))) return 1;
    for (long n = 0; n < steps; n++) {
        bool event, terminate_now, early;
        double last;
        if (failed("fmi3DoStep", do_step(c, n * h, h, true, &event, &terminate_now, &early, &last)))
            return 1;
    }
    for (int i = 6; i < argc; i++) {
        unsigned vr;
        if (sscanf(argv[i], "get:%u", &vr) == 1) {
            uint32_t r = vr;
            double value;
            if (failed("fmi3GetFloat64", get(c, &r, 1, &value, 1))) return 1;
            printf("value %u %.17g\n", vr, value);
        }
    }
    if (failed("fmi3Terminate", terminate(c))) return 1;
    free_instance(c);
    printf("done %ld\n", steps);
    return 0;
}
