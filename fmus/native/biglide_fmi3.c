/*
 * biglide_fmi3.c - the FMI 3.0 front: the FMI 3.0 co-simulation functions of the project's
 * FMUs, compiled with what the fronts share (biglide_front.c) and the loader
 * (biglide_loader.c) into ``binaries/x86_64-linux/<modelIdentifier>.so``. Written for this
 * project (biglide-cosim); docs/fmus.md names the parts ("The native binary").
 *
 * The same Python runtime (biglide_pyrt.c) and the same pythonfmu adapters as the FMI 2.0
 * FMUs run behind it: this file maps the FMI 3.0 API onto the runtime's calls.
 *
 *  - Types: the FMU's Float64 variables are the adapters' Reals, Int32 and UInt32 their
 *    Integers, Boolean their Booleans; the independent variable ``time`` is answered here.
 *    Scalars only: nValues must equal nValueReferences. Other types have no variables.
 *  - Finding Python: as for FMI 2.0 (the loader); resourcePath may be a path or a
 *    file:// URI.
 *  - The co-simulation state machine of FMI 3.0 (docs/fmus.md): instantiated ->
 *    initializationMode -> stepMode (or eventMode when the importer asks for event mode; this
 *    FMU has no events, so fmi3UpdateDiscreteStates reports none) -> terminated; a call in a
 *    state that does not permit it, a communication point that is not the previous one plus
 *    the previous step (except after fmi3SetFMUState), a step <= 0 or past the stop time
 *    returns fmi3Error with a logged message, and any fmi3Error puts the instance into an
 *    error state that only fmi3SetFMUState and fmi3Reset leave. fmi3Discard from a step (a
 *    rejected step) leaves it in a failed-step state: retry after fmi3SetFMUState.
 *  - fmi3DoStep: no events, no early return, never asks to terminate; lastSuccessfulTime is
 *    the end of the step, or its start when the step failed.
 *
 * Build (done by cosim/fmubuild.py):
 *     cc -shared -fPIC -O2 -fvisibility=hidden -DNDEBUG -pthread -Wl,-z,nodelete \
 *        -DBIGLIDE_MODEL_IDENTIFIER='"Model"' -o Model.so biglide_fmi3.c biglide_front.c \
 *        biglide_loader.c -ldl
 */
#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "biglide_fmi3.h"
#include "biglide_front.h"
#include "biglide_loader.h"

#define EXPORT __attribute__((visibility("default")))
#define INSTANCE_MAGIC 0x42474c33u /* "BGL3" */
#define SERIAL_MAGIC "BGL3"        /* header of a serialised state: magic, state, time */
/* Added to the runtime's `visible` (0 or 1): the FMI major version of this front, above bit 0
 * (biglide_pyrt.c, rt_Instantiate). The runtime sets it on the Python instance (_fmi_version),
 * whose messages then name the FMI 3.0 functions and statuses. */
#define RT_FMI_VERSION (3 << 1)

#ifndef BIGLIDE_MODEL_IDENTIFIER
#error "compile with -DBIGLIDE_MODEL_IDENTIFIER=\"<modelIdentifier>\""
#endif

/* ---------------------------------------------------------------------------------------- */
/* the state machine                                                                          */

/* The states of FMI 3.0's co-simulation (FrontState, biglide_front.h); StepDiscarded is Step
 * Mode after fmi3DoStep returned fmi3Discard, where only getters, fmi3Terminate,
 * fmi3SetFMUState and fmi3Reset are permitted. */
#define ANY_STATE (Instantiated | InitializationMode | EventMode | StepMode | StepDiscarded | \
                   Terminated | Error)

/* Where each function is permitted: FMI 3.0, sections 2.3.5 and 4.2 (co-simulation;
 * docs/fmus.md), one mask per function; fmi3GetVersion, the fmi3Instantiate* functions and
 * fmi3FreeInstance have no instance, so no state to check. */
#define MASK_fmi3SetDebugLogging ANY_STATE
#define MASK_fmi3EnterInitializationMode Instantiated
#define MASK_fmi3ExitInitializationMode InitializationMode
#define MASK_fmi3EnterEventMode StepMode
#define MASK_fmi3UpdateDiscreteStates EventMode
#define MASK_fmi3EnterStepMode EventMode
#define MASK_fmi3Terminate (EventMode | StepMode | StepDiscarded)
#define MASK_fmi3Reset ANY_STATE
#define MASK_fmi3DoStep StepMode
#define MASK_fmi3GetFloat32 (InitializationMode | EventMode | StepMode | StepDiscarded | \
                             Terminated | Error)
#define MASK_fmi3GetFloat64 MASK_fmi3GetFloat32
#define MASK_fmi3GetInt8 MASK_fmi3GetFloat32
#define MASK_fmi3GetUInt8 MASK_fmi3GetFloat32
#define MASK_fmi3GetInt16 MASK_fmi3GetFloat32
#define MASK_fmi3GetUInt16 MASK_fmi3GetFloat32
#define MASK_fmi3GetInt32 MASK_fmi3GetFloat32
#define MASK_fmi3GetUInt32 MASK_fmi3GetFloat32
#define MASK_fmi3GetInt64 MASK_fmi3GetFloat32
#define MASK_fmi3GetUInt64 MASK_fmi3GetFloat32
#define MASK_fmi3GetBoolean MASK_fmi3GetFloat32
#define MASK_fmi3GetString MASK_fmi3GetFloat32
#define MASK_fmi3GetBinary MASK_fmi3GetFloat32
#define MASK_fmi3GetClock MASK_fmi3GetFloat32
#define MASK_fmi3SetFloat32 (Instantiated | InitializationMode | EventMode | StepMode)
#define MASK_fmi3SetFloat64 MASK_fmi3SetFloat32
#define MASK_fmi3SetInt8 MASK_fmi3SetFloat32
#define MASK_fmi3SetUInt8 MASK_fmi3SetFloat32
#define MASK_fmi3SetInt16 MASK_fmi3SetFloat32
#define MASK_fmi3SetUInt16 MASK_fmi3SetFloat32
#define MASK_fmi3SetInt32 MASK_fmi3SetFloat32
#define MASK_fmi3SetUInt32 MASK_fmi3SetFloat32
#define MASK_fmi3SetInt64 MASK_fmi3SetFloat32
#define MASK_fmi3SetUInt64 MASK_fmi3SetFloat32
#define MASK_fmi3SetBoolean MASK_fmi3SetFloat32
#define MASK_fmi3SetString MASK_fmi3SetFloat32
#define MASK_fmi3SetBinary MASK_fmi3SetFloat32
#define MASK_fmi3SetClock MASK_fmi3SetFloat32
#define MASK_fmi3GetFMUState ANY_STATE
#define MASK_fmi3SetFMUState ANY_STATE
#define MASK_fmi3FreeFMUState ANY_STATE
#define MASK_fmi3SerializedFMUStateSize ANY_STATE
#define MASK_fmi3SerializeFMUState ANY_STATE
#define MASK_fmi3DeserializeFMUState ANY_STATE
/* Not supported: refused as such in every state (the message says why), not by the state
 * machine. */
#define MASK_fmi3GetNumberOfVariableDependencies ANY_STATE
#define MASK_fmi3GetVariableDependencies ANY_STATE
#define MASK_fmi3GetDirectionalDerivative ANY_STATE
#define MASK_fmi3GetAdjointDerivative ANY_STATE
#define MASK_fmi3EnterConfigurationMode ANY_STATE
#define MASK_fmi3ExitConfigurationMode ANY_STATE
#define MASK_fmi3GetIntervalDecimal ANY_STATE
#define MASK_fmi3GetIntervalFraction ANY_STATE
#define MASK_fmi3GetShiftDecimal ANY_STATE
#define MASK_fmi3GetShiftFraction ANY_STATE
#define MASK_fmi3SetIntervalDecimal ANY_STATE
#define MASK_fmi3SetIntervalFraction ANY_STATE
#define MASK_fmi3SetShiftDecimal ANY_STATE
#define MASK_fmi3SetShiftFraction ANY_STATE
#define MASK_fmi3EvaluateDiscreteStates ANY_STATE
#define MASK_fmi3EnterContinuousTimeMode ANY_STATE
#define MASK_fmi3CompletedIntegratorStep ANY_STATE
#define MASK_fmi3SetTime ANY_STATE
#define MASK_fmi3SetContinuousStates ANY_STATE
#define MASK_fmi3GetContinuousStateDerivatives ANY_STATE
#define MASK_fmi3GetEventIndicators ANY_STATE
#define MASK_fmi3GetContinuousStates ANY_STATE
#define MASK_fmi3GetNominalsOfContinuousStates ANY_STATE
#define MASK_fmi3GetNumberOfEventIndicators ANY_STATE
#define MASK_fmi3GetNumberOfContinuousStates ANY_STATE
#define MASK_fmi3GetOutputDerivatives ANY_STATE
#define MASK_fmi3ActivateModelPartition ANY_STATE

/* The state as FMI 3.0 writes it, for messages. */
static const char *state_name(int s) {
    switch (s) {
    case Instantiated: return "Instantiated";
    case InitializationMode: return "Initialization Mode";
    case EventMode: return "Event Mode";
    case StepMode: return "Step Mode";
    case StepDiscarded: return "Step Mode after a discarded step";
    case Terminated: return "Terminated";
    case Error: return "error";
    default: return "unknown";
    }
}

static double dmax(double a, double b) { return a > b ? a : b; }

/* ---------------------------------------------------------------------------------------- */
/* instances                                                                                  */

typedef struct {
    Front f; /* first: the shared part (biglide_front.h) */
    fmi3LogMessageCallback log_message;
    fmi3InstanceEnvironment env;
    int event_mode_used;
    fmi2CallbackFunctions rt_callbacks; /* the runtime logs through them (bridge_logger) */
    /* start and stop time: in the Front (saved with a state) */
    void *buffer; /* conversions (Int32/UInt32/Boolean), grown as needed */
    size_t buffer_size;
} Instance;

static void log_to_host(Front *f, int status, const char *category, const char *text) {
    Instance *c = (Instance *)f;
    if (c->log_message != NULL) c->log_message(c->env, (fmi3Status)status, category, text);
}

/* The runtime's logger (FMI 2.0's variadic signature): formats, then FMI 3.0's callback. */
static void bridge_logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                          fmi2String category, fmi2String fmt, ...) {
    Instance *c = (Instance *)env;
    (void)name;
    if (c == NULL || c->f.magic != INSTANCE_MAGIC || c->log_message == NULL) return;
    char small[1024];
    va_list ap, ap2;
    va_start(ap, fmt);
    va_copy(ap2, ap);
    int n = vsnprintf(small, sizeof small, fmt, ap);
    va_end(ap);
    const char *text = small;
    char *big = NULL;
    if (n >= 0 && (size_t)n >= sizeof small && (big = malloc((size_t)n + 1)) != NULL) {
        vsnprintf(big, (size_t)n + 1, fmt, ap2);
        text = big;
    }
    va_end(ap2);
    if (n >= 0) c->log_message(c->env, (fmi3Status)status, category, text);
    free(big);
}

static Instance *as_instance(fmi3Instance i) {
    Instance *c = (Instance *)i;
    return (c != NULL && c->f.magic == INSTANCE_MAGIC) ? c : NULL;
}

/* The start of every function with an instance: the instance, and the function's mask
 * checked; messages name the function by its __func__. */
#define BEGIN(instance, mask)                                                 \
    Instance *c = as_instance(instance);                                      \
    if (c == NULL) return fmi3Error;                                          \
    if (!front_allowed(&c->f, (mask), __func__)) return fmi3Error
/* Refuse the call: "<function>: <message>", fmi3Error and the Error state. */
#define REFUSE(...) ((fmi3Status)front_refuse(&c->f, __func__, __VA_ARGS__))
/* The same in a helper of the FMI function `function` (that function's __func__). */
#define REFUSE_IN(function, ...) ((fmi3Status)front_refuse(&c->f, (function), __VA_ARGS__))
#define AFTER(status) ((fmi3Status)front_after(&c->f, (status)))

static void *scratch(Instance *c, size_t size) {
    if (size > c->buffer_size) {
        void *p = realloc(c->buffer, size);
        if (p == NULL) return NULL;
        c->buffer = p;
        c->buffer_size = size;
    }
    return c->buffer;
}

/* Scalars only; then the shared checks by declared type. */
static int check_vrs(Instance *c, const fmi3ValueReference vr[], size_t nvr, size_t nvalues,
                     int declared, int set, const char *function) {
    if (nvalues != nvr) {
        front_refuse(&c->f, function, "nValues = %zu for %zu value references: this FMU has no "
                     "array variables", nvalues, nvr);
        return 0;
    }
    return front_check_vrs(&c->f, vr, nvr, declared, 1, set, function);
}

static int is_time(const Instance *c, fmi3ValueReference r) {
    return r < c->f.vars.n && c->f.vars.v[r].causality == C_INDEPENDENT;
}

/* ---------------------------------------------------------------------------------------- */
/* FMI 3.0 functions                                                                          */

EXPORT const char *fmi3GetVersion(void) { return "3.0"; }

static void free_instance_memory(Instance *c) {
    free(c->buffer);
    front_free(&c->f);
    free(c);
}

/* Can the file `name` in the directory `dir` be read? */
static int readable_in(const char *dir, const char *name) {
    size_t n = strlen(dir) + strlen(name) + 2;
    char *path = malloc(n);
    if (path == NULL) return 1;
    snprintf(path, n, "%s/%s", dir, name);
    FILE *f = fopen(path, "rb");
    free(path);
    if (f == NULL) return 0;
    fclose(f);
    return 1;
}

/* A resourcePath (a path, with or without the trailing '/', or a file:// URI) as a path. */
static char *resources_path(const char *p) {
    if (p == NULL) return NULL;
    if (strncmp(p, "file:", 5) == 0) return uri_to_path(p);
    if (p[0] != '/') return NULL;
    char *out = copy_string(p);
    if (out == NULL) return NULL;
    size_t n = strlen(out);
    while (n > 1 && out[n - 1] == '/') out[--n] = 0;
    return out;
}

EXPORT fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)earlyReturnAllowed, (void)requiredIntermediateVariables, (void)intermediateUpdate;
    Instance *c = calloc(1, sizeof *c);
    if (c == NULL) return NULL;
    /* every failure below goes to `cleanup`, with its message logged */
    fmi3Instance instance = NULL;
    char *resources = NULL, *msg = NULL;
    const char *description = NULL;
    char err[512] = "";
    Front *f = &c->f;
    f->magic = INSTANCE_MAGIC;
    f->name = copy_string(instanceName ? instanceName : "");
    f->any_state = ANY_STATE;
    f->state_name = state_name;
    f->standard = "FMI 3.0";
    f->serial_magic = SERIAL_MAGIC;
    f->log = log_to_host;
    c->log_message = logMessage;
    c->env = instanceEnvironment;
    c->event_mode_used = eventModeUsed ? 1 : 0;
    /* the runtime logs through FMI 2.0's callbacks: bridge_logger passes its messages on (the
     * fields are const: copied in whole) */
    const fmi2CallbackFunctions cb = {bridge_logger, NULL, NULL, NULL, c};
    memcpy(&c->rt_callbacks, &cb, sizeof cb);
    if (f->name == NULL) goto cleanup;
    if (nRequiredIntermediateVariables > 0) {
        front_log(f, fmi3Error, "%s: this FMU provides no intermediate updates "
                  "(providesIntermediateUpdate=\"false\"): requiredIntermediateVariables must be "
                  "empty, not %zu", __func__, nRequiredIntermediateVariables);
        goto cleanup;
    }
    resources = resources_path(resourcePath);
    if (resources == NULL) {
        front_log(f, fmi3Error, "%s: resourcePath %s is not the absolute path (or file:// URI) of "
                  "a local directory", __func__, resourcePath ? resourcePath : "(null)");
        goto cleanup;
    }
    if (read_variables(resources, &f->vars, err, sizeof err) != 0) {
        if (!readable_in(resources, VARIABLES_FILE)) /* the loader's text names FMI 2.0's argument */
            snprintf(err, sizeof err, "cannot read the FMU's resources/" VARIABLES_FILE
                     " (in resourcePath)");
        front_log(f, fmi3Error, "%s: %s", __func__, err);
        goto cleanup;
    }
    if (instantiationToken != NULL && f->vars.guid != NULL &&
        strcmp(instantiationToken, f->vars.guid) != 0) {
        front_log(f, fmi3Error, "%s: instantiationToken %s does not match the FMU's "
                  "modelDescription.xml (%s)", __func__, instantiationToken, f->vars.guid);
        goto cleanup;
    }
    msg = malloc(8192);
    f->api = msg ? ensure_runtime(resources, &description, msg, 8192) : NULL;
    if (f->api == NULL) {
        front_log(f, fmi3Error, "%s: %s", __func__, msg ? msg : "out of memory");
        goto cleanup;
    }
    if (loggingOn) front_log(f, fmi3OK, "%s: %s", __func__, description);
    f->rt = f->api->instantiate(f->name, resources, BIGLIDE_MODEL_IDENTIFIER, &c->rt_callbacks,
                                (visible ? 1 : 0) | RT_FMI_VERSION, loggingOn ? 1 : 0);
    if (f->rt == NULL) goto cleanup; /* the runtime has logged why */
    f->state = Instantiated;
    instance = c;
cleanup:
    free(msg);
    free(resources);
    if (instance == NULL) free_instance_memory(c);
    return instance;
}

/* Another interface type than co-simulation: NULL, with a message. */
static void only_co_simulation(fmi3InstanceEnvironment env, fmi3LogMessageCallback logMessage,
                               const char *function) {
    char text[160];
    snprintf(text, sizeof text, "%s: this FMU supports co-simulation only", function);
    if (logMessage != NULL) logMessage(env, fmi3Error, "logStatusError", text);
}

EXPORT fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName,
                                                 fmi3String instantiationToken,
                                                 fmi3String resourcePath, fmi3Boolean visible,
                                                 fmi3Boolean loggingOn,
                                                 fmi3InstanceEnvironment instanceEnvironment,
                                                 fmi3LogMessageCallback logMessage) {
    (void)instanceName, (void)instantiationToken, (void)resourcePath, (void)visible,
        (void)loggingOn;
    only_co_simulation(instanceEnvironment, logMessage, __func__);
    return NULL;
}

EXPORT fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
    fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName, (void)instantiationToken, (void)resourcePath, (void)visible,
        (void)loggingOn, (void)clockUpdate, (void)lockPreemption, (void)unlockPreemption;
    only_co_simulation(instanceEnvironment, logMessage, __func__);
    return NULL;
}

EXPORT void fmi3FreeInstance(fmi3Instance instance) {
    Instance *c = as_instance(instance);
    if (c == NULL) return;
    if (c->f.rt != NULL) c->f.api->free_instance(c->f.rt);
    free_instance_memory(c);
}

EXPORT fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn,
                                      size_t nCategories, const fmi3String categories[]) {
    BEGIN(instance, MASK_fmi3SetDebugLogging);
    if (nCategories > 0 && categories == NULL)
        return REFUSE("NULL categories for nCategories = %zu",
                      nCategories);
    return AFTER(c->f.api->set_debug_logging(c->f.rt, loggingOn ? 1 : 0, nCategories,
                                              (const fmi2String *)categories));
}

EXPORT fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                              fmi3Float64 tolerance, fmi3Float64 startTime,
                                              fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    BEGIN(instance, MASK_fmi3EnterInitializationMode);
    if (!isfinite(startTime) || (stopTimeDefined && !(isfinite(stopTime) && stopTime >= startTime)))
        return REFUSE("startTime %.17g, stopTime %.17g%s: "
                      "expected finite times with stopTime >= startTime", startTime, stopTime,
                      stopTimeDefined ? "" : " (undefined)");
    if (toleranceDefined && !(isfinite(tolerance) && tolerance >= 0.0))
        return REFUSE("tolerance %.17g: expected a finite tolerance >= 0 (or "
                      "toleranceDefined = false)", tolerance);
    int st = c->f.api->setup_experiment(c->f.rt, toleranceDefined ? 1 : 0, tolerance, startTime,
                                      stopTimeDefined ? 1 : 0, stopTime);
    if (st <= fmi3Warning) {
        int st2 = c->f.api->enter_initialization_mode(c->f.rt);
        st = st2 > st ? st2 : st;
    }
    if (st <= fmi3Warning) {
        c->f.start_time = c->f.next_time = startTime;
        c->f.stop_time = stopTime;
        c->f.stop_defined = stopTimeDefined ? 1 : 0;
        c->f.state = InitializationMode;
    }
    return AFTER(st);
}

EXPORT fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    BEGIN(instance, MASK_fmi3ExitInitializationMode);
    int st = c->f.api->exit_initialization_mode(c->f.rt);
    if (st <= fmi3Warning) {
        c->f.state = c->event_mode_used ? EventMode : StepMode;
        c->f.next_time = c->f.start_time;
    }
    return AFTER(st);
}

EXPORT fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    BEGIN(instance, MASK_fmi3EnterEventMode);
    if (!c->event_mode_used)
        return REFUSE("the instance was created with eventModeUsed = "
                      "false");
    c->f.state = EventMode;
    return fmi3OK;
}

EXPORT fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance,
                                           fmi3Boolean *discreteStatesNeedUpdate,
                                           fmi3Boolean *terminateSimulation,
                                           fmi3Boolean *nominalsOfContinuousStatesChanged,
                                           fmi3Boolean *valuesOfContinuousStatesChanged,
                                           fmi3Boolean *nextEventTimeDefined,
                                           fmi3Float64 *nextEventTime) {
    BEGIN(instance, MASK_fmi3UpdateDiscreteStates);
    /* no events, no discrete states that change at events */
    if (discreteStatesNeedUpdate) *discreteStatesNeedUpdate = false;
    if (terminateSimulation) *terminateSimulation = false;
    if (nominalsOfContinuousStatesChanged) *nominalsOfContinuousStatesChanged = false;
    if (valuesOfContinuousStatesChanged) *valuesOfContinuousStatesChanged = false;
    if (nextEventTimeDefined) *nextEventTimeDefined = false;
    if (nextEventTime) *nextEventTime = 0.0;
    return fmi3OK;
}

EXPORT fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    BEGIN(instance, MASK_fmi3EnterStepMode);
    c->f.state = StepMode;
    return fmi3OK;
}

EXPORT fmi3Status fmi3Terminate(fmi3Instance instance) {
    BEGIN(instance, MASK_fmi3Terminate);
    int st = c->f.api->terminate(c->f.rt);
    if (st <= fmi3Warning) c->f.state = Terminated;
    return AFTER(st);
}

EXPORT fmi3Status fmi3Reset(fmi3Instance instance) {
    BEGIN(instance, MASK_fmi3Reset);
    int st = c->f.api->reset(c->f.rt);
    if (st <= fmi3Warning) {
        c->f.state = Instantiated;
        c->f.start_time = c->f.next_time = 0.0;
        c->f.stop_defined = 0;
    }
    return AFTER(st);
}

EXPORT fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                             fmi3Float64 communicationStepSize,
                             fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                             fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                             fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    BEGIN(instance, MASK_fmi3DoStep);
    double t = currentCommunicationPoint, h = communicationStepSize;
    /* the four are the step's outputs: the standard has the importer pass them all */
    if (!eventHandlingNeeded || !terminateSimulation || !earlyReturn || !lastSuccessfulTime)
        return REFUSE("NULL eventHandlingNeeded, terminateSimulation, earlyReturn "
                      "or lastSuccessfulTime; expected a pointer for each of the step's outputs");
    *eventHandlingNeeded = false;
    *terminateSimulation = false;
    *earlyReturn = false;
    *lastSuccessfulTime = c->f.next_time;
    double tol = 1e-9 * dmax(1.0, fabs(c->f.next_time));
    if (!isfinite(t) || !isfinite(h) || h <= 0.0)
        return REFUSE("currentCommunicationPoint %.17g, communicationStepSize "
                      "%.17g: expected finite values and a step > 0", t, h);
    if (fabs(t - c->f.next_time) > tol)
        return REFUSE("currentCommunicationPoint %.17g, expected %.17g (the "
                      "previous communication point plus the previous step; only "
                      "fmi3SetFMUState may move the time)", t, c->f.next_time);
    if (c->f.stop_defined && t + h > c->f.stop_time + 1e-9 * dmax(1.0, fabs(c->f.stop_time)))
        return REFUSE("a step from %.17g to %.17g passes the stop time %.17g "
                      "given to fmi3EnterInitializationMode", t, t + h, c->f.stop_time);
    int st = c->f.api->do_step(c->f.rt, t, h, noSetFMUStatePriorToCurrentPoint ? 1 : 0);
    if (st <= fmi3Warning) {
        c->f.next_time = t + h;
        *lastSuccessfulTime = t + h;
    } else if (st == fmi3Discard) {
        c->f.state = StepDiscarded;
    }
    return AFTER(st);
}

/* -- getters and setters ------------------------------------------------------------------- */

EXPORT fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                 fmi3Float64 values[], size_t nValues) {
    BEGIN(instance, MASK_fmi3GetFloat64);
    if (!check_vrs(c, vr, nvr, nValues, D_FLOAT64, 0, __func__)) return fmi3Error;
    if (nvr == 0) return fmi3OK;
    if (values == NULL) return REFUSE("NULL values array");
    int has_time = 0;
    for (size_t i = 0; i < nvr && !has_time; i++) has_time = is_time(c, vr[i]);
    if (!has_time) return AFTER(c->f.api->get_real(c->f.rt, vr, nvr, values));
    int st = fmi3OK;
    for (size_t i = 0; i < nvr; i++) { /* the time answered here, the rest one by one */
        if (is_time(c, vr[i])) {
            values[i] = c->f.next_time;
            continue;
        }
        int s = c->f.api->get_real(c->f.rt, &vr[i], 1, &values[i]);
        if (s > st) st = s;
    }
    return AFTER(st);
}

EXPORT fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                 const fmi3Float64 values[], size_t nValues) {
    BEGIN(instance, MASK_fmi3SetFloat64);
    if (!check_vrs(c, vr, nvr, nValues, D_FLOAT64, 1, __func__)) return fmi3Error;
    if (nvr == 0) return fmi3OK;
    if (values == NULL) return REFUSE("NULL values array");
    return AFTER(c->f.api->set_real(c->f.rt, vr, nvr, values));
}

static fmi3Status get_integers(Instance *c, const fmi3ValueReference vr[], size_t nvr,
                               void *values, size_t nValues, int declared, const char *function) {
    if (!check_vrs(c, vr, nvr, nValues, declared, 0, function)) return fmi3Error;
    if (nvr == 0) return fmi3OK;
    if (values == NULL) return REFUSE_IN(function, "NULL values array");
    int *tmp = scratch(c, nvr * sizeof(int));
    if (tmp == NULL) return REFUSE_IN(function, "out of memory");
    int st = c->f.api->get_integer(c->f.rt, vr, nvr, tmp);
    if (st > fmi3Warning) return AFTER(st);
    for (size_t i = 0; i < nvr; i++) {
        if (declared == D_UINT32) {
            if (tmp[i] < 0)
                return REFUSE_IN(function, "%s = %d is negative: not a UInt32",
                              c->f.vars.v[vr[i]].name, tmp[i]);
            ((fmi3UInt32 *)values)[i] = (fmi3UInt32)tmp[i];
        } else {
            ((fmi3Int32 *)values)[i] = (fmi3Int32)tmp[i];
        }
    }
    return AFTER(st);
}

static fmi3Status set_integers(Instance *c, const fmi3ValueReference vr[], size_t nvr,
                               const void *values, size_t nValues, int declared,
                               const char *function) {
    if (!check_vrs(c, vr, nvr, nValues, declared, 1, function)) return fmi3Error;
    if (nvr == 0) return fmi3OK;
    if (values == NULL) return REFUSE_IN(function, "NULL values array");
    int *tmp = scratch(c, nvr * sizeof(int));
    if (tmp == NULL) return REFUSE_IN(function, "out of memory");
    for (size_t i = 0; i < nvr; i++) {
        if (declared == D_UINT32) {
            fmi3UInt32 u = ((const fmi3UInt32 *)values)[i];
            if (u > (fmi3UInt32)INT_MAX)
                return REFUSE_IN(function, "%s = %u is out of range (at most %d)",
                              c->f.vars.v[vr[i]].name, u, INT_MAX);
            tmp[i] = (int)u;
        } else {
            tmp[i] = ((const fmi3Int32 *)values)[i];
        }
    }
    return AFTER(c->f.api->set_integer(c->f.rt, vr, nvr, tmp));
}

EXPORT fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                               fmi3Int32 values[], size_t nValues) {
    BEGIN(instance, MASK_fmi3GetInt32);
    return get_integers(c, vr, nvr, values, nValues, D_INT32, __func__);
}

EXPORT fmi3Status fmi3GetUInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                fmi3UInt32 values[], size_t nValues) {
    BEGIN(instance, MASK_fmi3GetUInt32);
    return get_integers(c, vr, nvr, values, nValues, D_UINT32, __func__);
}

EXPORT fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                               const fmi3Int32 values[], size_t nValues) {
    BEGIN(instance, MASK_fmi3SetInt32);
    return set_integers(c, vr, nvr, values, nValues, D_INT32, __func__);
}

EXPORT fmi3Status fmi3SetUInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                const fmi3UInt32 values[], size_t nValues) {
    BEGIN(instance, MASK_fmi3SetUInt32);
    return set_integers(c, vr, nvr, values, nValues, D_UINT32, __func__);
}

EXPORT fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                 fmi3Boolean values[], size_t nValues) {
    BEGIN(instance, MASK_fmi3GetBoolean);
    if (!check_vrs(c, vr, nvr, nValues, D_BOOLEAN, 0, __func__)) return fmi3Error;
    if (nvr == 0) return fmi3OK;
    if (values == NULL) return REFUSE("NULL values array");
    int *tmp = scratch(c, nvr * sizeof(int));
    if (tmp == NULL) return REFUSE("out of memory");
    int st = c->f.api->get_boolean(c->f.rt, vr, nvr, tmp);
    for (size_t i = 0; i < nvr && st <= fmi3Warning; i++) values[i] = tmp[i] != 0;
    return AFTER(st);
}

EXPORT fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                 const fmi3Boolean values[], size_t nValues) {
    BEGIN(instance, MASK_fmi3SetBoolean);
    if (!check_vrs(c, vr, nvr, nValues, D_BOOLEAN, 1, __func__)) return fmi3Error;
    if (nvr == 0) return fmi3OK;
    if (values == NULL) return REFUSE("NULL values array");
    int *tmp = scratch(c, nvr * sizeof(int));
    if (tmp == NULL) return REFUSE("out of memory");
    for (size_t i = 0; i < nvr; i++) tmp[i] = values[i] ? 1 : 0;
    return AFTER(c->f.api->set_boolean(c->f.rt, vr, nvr, tmp));
}

/* Types this FMU has no variable of: any access is an error (none for an empty list). */
#define NO_VARIABLES(Function, T, what)                                                        \
    EXPORT fmi3Status Function(fmi3Instance instance, const fmi3ValueReference vr[],          \
                               size_t nvr, T values[], size_t nValues) {                      \
        (void)values, (void)nValues;                                                           \
        BEGIN(instance, MASK_##Function);                                                      \
        if (nvr == 0) return fmi3OK;                                                           \
        return REFUSE("this FMU has no " what " variables (value reference %u)",              \
                      vr ? vr[0] : 0u);                                                        \
    }

NO_VARIABLES(fmi3GetFloat32, fmi3Float32, "Float32")
NO_VARIABLES(fmi3GetInt8, fmi3Int8, "Int8")
NO_VARIABLES(fmi3GetUInt8, fmi3UInt8, "UInt8")
NO_VARIABLES(fmi3GetInt16, fmi3Int16, "Int16")
NO_VARIABLES(fmi3GetUInt16, fmi3UInt16, "UInt16")
NO_VARIABLES(fmi3GetInt64, fmi3Int64, "Int64")
NO_VARIABLES(fmi3GetUInt64, fmi3UInt64, "UInt64")
NO_VARIABLES(fmi3GetString, fmi3String, "String")
NO_VARIABLES(fmi3SetFloat32, const fmi3Float32, "Float32")
NO_VARIABLES(fmi3SetInt8, const fmi3Int8, "Int8")
NO_VARIABLES(fmi3SetUInt8, const fmi3UInt8, "UInt8")
NO_VARIABLES(fmi3SetInt16, const fmi3Int16, "Int16")
NO_VARIABLES(fmi3SetUInt16, const fmi3UInt16, "UInt16")
NO_VARIABLES(fmi3SetInt64, const fmi3Int64, "Int64")
NO_VARIABLES(fmi3SetUInt64, const fmi3UInt64, "UInt64")
NO_VARIABLES(fmi3SetString, const fmi3String, "String")

EXPORT fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                size_t valueSizes[], fmi3Binary values[], size_t nValues) {
    (void)valueSizes, (void)values, (void)nValues;
    BEGIN(instance, MASK_fmi3GetBinary);
    if (nvr == 0) return fmi3OK;
    return REFUSE("this FMU has no Binary variables (value reference %u)",
                  vr ? vr[0] : 0u);
}

EXPORT fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                const size_t valueSizes[], const fmi3Binary values[],
                                size_t nValues) {
    (void)valueSizes, (void)values, (void)nValues;
    BEGIN(instance, MASK_fmi3SetBinary);
    if (nvr == 0) return fmi3OK;
    return REFUSE("this FMU has no Binary variables (value reference %u)",
                  vr ? vr[0] : 0u);
}

EXPORT fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                               fmi3Clock values[]) {
    (void)values;
    BEGIN(instance, MASK_fmi3GetClock);
    if (nvr == 0) return fmi3OK;
    return REFUSE("this FMU has no clocks (value reference %u)",
                  vr ? vr[0] : 0u);
}

EXPORT fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                               const fmi3Clock values[]) {
    (void)values;
    BEGIN(instance, MASK_fmi3SetClock);
    if (nvr == 0) return fmi3OK;
    return REFUSE("this FMU has no clocks (value reference %u)",
                  vr ? vr[0] : 0u);
}

/* -- FMU state ----------------------------------------------------------------------------- */

EXPORT fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    BEGIN(instance, MASK_fmi3GetFMUState);
    return (fmi3Status)front_get_state(&c->f, FMUState, __func__);
}

EXPORT fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    BEGIN(instance, MASK_fmi3SetFMUState);
    return (fmi3Status)front_set_state(&c->f, FMUState, __func__);
}

EXPORT fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    BEGIN(instance, MASK_fmi3FreeFMUState);
    return (fmi3Status)front_free_state(&c->f, FMUState, __func__);
}

EXPORT fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState,
                                             size_t *size) {
    BEGIN(instance, MASK_fmi3SerializedFMUStateSize);
    return (fmi3Status)front_state_size(&c->f, FMUState, size, __func__);
}

EXPORT fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState,
                                        fmi3Byte serializedState[], size_t size) {
    BEGIN(instance, MASK_fmi3SerializeFMUState);
    if (FMUState != NULL && serializedState != NULL && size >= FRONT_SERIAL_HEADER) {
        /* a short buffer refused here: the runtime's message names fmi2SerializeFMUstate and
         * sizes without the front's header */
        size_t need = 0;
        fmi3Status st = (fmi3Status)front_state_size(&c->f, FMUState, &need, __func__);
        if (st > fmi3Warning) return st;
        if (size < need)
            return REFUSE("buffer of %zu bytes for a state of %zu "
                          "(fmi3SerializedFMUStateSize)", size, need);
    }
    return (fmi3Status)front_serialize(&c->f, FMUState, serializedState, size, __func__);
}

EXPORT fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[],
                                          size_t size, fmi3FMUState *FMUState) {
    BEGIN(instance, MASK_fmi3DeserializeFMUState);
    return (fmi3Status)front_deserialize(&c->f, serializedState, size, FMUState, __func__);
}

/* -- unsupported --------------------------------------------------------------------------- */

/* After BEGIN: refuse a function this FMU does not support, saying why. */
#define UNSUPPORTED(why) REFUSE("not supported (%s)", (why))

EXPORT fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance,
                                                      fmi3ValueReference valueReference,
                                                      size_t *nDependencies) {
    (void)valueReference, (void)nDependencies;
    BEGIN(instance, MASK_fmi3GetNumberOfVariableDependencies);
    return UNSUPPORTED("the dependencies are in modelDescription.xml's ModelStructure");
}

EXPORT fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                              size_t elementIndicesOfDependent[],
                                              fmi3ValueReference independents[],
                                              size_t elementIndicesOfIndependents[],
                                              fmi3DependencyKind dependencyKinds[],
                                              size_t nDependencies) {
    (void)dependent, (void)elementIndicesOfDependent, (void)independents,
        (void)elementIndicesOfIndependents, (void)dependencyKinds, (void)nDependencies;
    BEGIN(instance, MASK_fmi3GetVariableDependencies);
    return UNSUPPORTED("the dependencies are in modelDescription.xml's ModelStructure");
}

#define DERIVATIVE(Function)                                                                   \
    EXPORT fmi3Status Function(fmi3Instance instance, const fmi3ValueReference unknowns[],    \
                               size_t nUnknowns, const fmi3ValueReference knowns[],           \
                               size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,        \
                               fmi3Float64 sensitivity[], size_t nSensitivity) {              \
        (void)unknowns, (void)nUnknowns, (void)knowns, (void)nKnowns, (void)seed, (void)nSeed, \
            (void)sensitivity, (void)nSensitivity;                                             \
        BEGIN(instance, MASK_##Function);                                                      \
        return UNSUPPORTED("providesDirectionalDerivatives and providesAdjointDerivatives are " \
                           "false");                                                           \
    }
DERIVATIVE(fmi3GetDirectionalDerivative)
DERIVATIVE(fmi3GetAdjointDerivative)

#define NO_ARGS(Function, why)                                                                 \
    EXPORT fmi3Status Function(fmi3Instance instance) {                                       \
        BEGIN(instance, MASK_##Function);                                                      \
        return UNSUPPORTED(why);                                                               \
    }
NO_ARGS(fmi3EnterConfigurationMode, "this FMU has no structural parameters")
NO_ARGS(fmi3ExitConfigurationMode, "this FMU has no structural parameters")
NO_ARGS(fmi3EvaluateDiscreteStates, "co-simulation without clocks")
NO_ARGS(fmi3EnterContinuousTimeMode, "co-simulation only")

EXPORT fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[],
                                         size_t nvr, fmi3Float64 intervals[],
                                         fmi3IntervalQualifier qualifiers[]) {
    (void)vr, (void)nvr, (void)intervals, (void)qualifiers;
    BEGIN(instance, MASK_fmi3GetIntervalDecimal);
    return UNSUPPORTED("this FMU has no clocks");
}

EXPORT fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[],
                                          size_t nvr, fmi3UInt64 counters[],
                                          fmi3UInt64 resolutions[],
                                          fmi3IntervalQualifier qualifiers[]) {
    (void)vr, (void)nvr, (void)counters, (void)resolutions, (void)qualifiers;
    BEGIN(instance, MASK_fmi3GetIntervalFraction);
    return UNSUPPORTED("this FMU has no clocks");
}

EXPORT fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[],
                                      size_t nvr, fmi3Float64 shifts[]) {
    (void)vr, (void)nvr, (void)shifts;
    BEGIN(instance, MASK_fmi3GetShiftDecimal);
    return UNSUPPORTED("this FMU has no clocks");
}

EXPORT fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[],
                                       size_t nvr, fmi3UInt64 counters[],
                                       fmi3UInt64 resolutions[]) {
    (void)vr, (void)nvr, (void)counters, (void)resolutions;
    BEGIN(instance, MASK_fmi3GetShiftFraction);
    return UNSUPPORTED("this FMU has no clocks");
}

EXPORT fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[],
                                         size_t nvr, const fmi3Float64 intervals[]) {
    (void)vr, (void)nvr, (void)intervals;
    BEGIN(instance, MASK_fmi3SetIntervalDecimal);
    return UNSUPPORTED("this FMU has no clocks");
}

EXPORT fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[],
                                          size_t nvr, const fmi3UInt64 counters[],
                                          const fmi3UInt64 resolutions[]) {
    (void)vr, (void)nvr, (void)counters, (void)resolutions;
    BEGIN(instance, MASK_fmi3SetIntervalFraction);
    return UNSUPPORTED("this FMU has no clocks");
}

EXPORT fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[],
                                      size_t nvr, const fmi3Float64 shifts[]) {
    (void)vr, (void)nvr, (void)shifts;
    BEGIN(instance, MASK_fmi3SetShiftDecimal);
    return UNSUPPORTED("this FMU has no clocks");
}

EXPORT fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[],
                                       size_t nvr, const fmi3UInt64 counters[],
                                       const fmi3UInt64 resolutions[]) {
    (void)vr, (void)nvr, (void)counters, (void)resolutions;
    BEGIN(instance, MASK_fmi3SetShiftFraction);
    return UNSUPPORTED("this FMU has no clocks");
}

EXPORT fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance,
                                              fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                              fmi3Boolean *enterEventMode,
                                              fmi3Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint, (void)enterEventMode, (void)terminateSimulation;
    BEGIN(instance, MASK_fmi3CompletedIntegratorStep);
    return UNSUPPORTED("co-simulation only");
}

EXPORT fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    (void)time;
    BEGIN(instance, MASK_fmi3SetTime);
    return UNSUPPORTED("co-simulation only");
}

#define ME_ARRAY(Function, T)                                                                  \
    EXPORT fmi3Status Function(fmi3Instance instance, T values[], size_t n) {                 \
        (void)values, (void)n;                                                                 \
        BEGIN(instance, MASK_##Function);                                                      \
        return UNSUPPORTED("co-simulation only");                                              \
    }
ME_ARRAY(fmi3SetContinuousStates, const fmi3Float64)
ME_ARRAY(fmi3GetContinuousStateDerivatives, fmi3Float64)
ME_ARRAY(fmi3GetEventIndicators, fmi3Float64)
ME_ARRAY(fmi3GetContinuousStates, fmi3Float64)
ME_ARRAY(fmi3GetNominalsOfContinuousStates, fmi3Float64)

EXPORT fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *n) {
    (void)n;
    BEGIN(instance, MASK_fmi3GetNumberOfEventIndicators);
    return UNSUPPORTED("co-simulation only");
}

EXPORT fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *n) {
    (void)n;
    BEGIN(instance, MASK_fmi3GetNumberOfContinuousStates);
    return UNSUPPORTED("co-simulation only");
}

EXPORT fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference vr[],
                                           size_t nvr, const fmi3Int32 orders[],
                                           fmi3Float64 values[], size_t nValues) {
    (void)vr, (void)nvr, (void)orders, (void)values, (void)nValues;
    BEGIN(instance, MASK_fmi3GetOutputDerivatives);
    return UNSUPPORTED("maxOutputDerivativeOrder = 0");
}

EXPORT fmi3Status fmi3ActivateModelPartition(fmi3Instance instance,
                                             fmi3ValueReference clockReference,
                                             fmi3Float64 activationTime) {
    (void)clockReference, (void)activationTime;
    BEGIN(instance, MASK_fmi3ActivateModelPartition);
    return UNSUPPORTED("co-simulation only");
}
