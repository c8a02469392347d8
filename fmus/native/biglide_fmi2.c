/*
 * biglide_fmi2.c - the FMI 2.0 front: the FMI 2.0 co-simulation functions of the project's
 * FMUs, compiled with what the fronts share (biglide_front.c) and the loader
 * (biglide_loader.c) into ``binaries/linux64/<modelIdentifier>.so``. Written for this project
 * (biglide-cosim); docs/fmus.md names the parts ("The native binary").
 *
 * It has no link-time dependency on Python: any FMI importer can dlopen() it with nothing
 * preloaded. It does three things, and leaves everything that touches Python to the runtime
 * the loader starts (biglide_pyrt.c, compiled per CPython minor version as
 * biglide_pyrt_cp3XY.so, beside this library):
 *
 *  1. Finds a compatible CPython at the first fmi2Instantiate (the loader). On failure
 *     fmi2Instantiate returns NULL after one message through the importer's logger that lists
 *     what was tried and how to fix it.
 *  2. Enforces the FMI 2.0 co-simulation state machine (the table in docs/fmus.md): a call in
 *     a state where the standard does not permit it returns fmi2Error with a logged message,
 *     as does a communication point that is not the previous one plus the previous step (but
 *     after fmi2SetFMUstate, where it must be the restored state's time), a non-positive step,
 *     a step past the stop time, and any fmi2Error puts the instance into the error state
 *     (fmi2SetFMUstate or fmi2Reset leave it).
 *  3. Checks value references against the FMU's variables before Python sees them: unknown
 *     references, a getter or setter of the wrong type, and setting a variable the current
 *     state does not allow (outputs, fixed parameters after initialisation) return fmi2Error.
 *
 * Build (done by cosim/fmubuild.py):
 *     cc -shared -fPIC -O2 -fvisibility=hidden -DNDEBUG -pthread -Wl,-z,nodelete \
 *        -DBIGLIDE_MODEL_IDENTIFIER='"Model"' -o Model.so biglide_fmi2.c biglide_front.c \
 *        biglide_loader.c -ldl
 */
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "biglide_fmi2.h"
#include "biglide_front.h"
#include "biglide_loader.h"

#define EXPORT __attribute__((visibility("default")))
#define INSTANCE_MAGIC 0x42474c49u /* "BGLI" */
#define SERIAL_MAGIC "BGL2"        /* header of a serialised state: magic, state, time */

#ifndef BIGLIDE_MODEL_IDENTIFIER
#error "compile with -DBIGLIDE_MODEL_IDENTIFIER=\"<modelIdentifier>\""
#endif

/* ---------------------------------------------------------------------------------------- */
/* the state machine                                                                          */

/* The states of FMI 2.0's co-simulation (FrontState, biglide_front.h). StepInProgress is not
 * one of them here: fmi2DoStep is synchronous, so no instance is ever in it (and no saved state
 * may claim it). */
#define ANY_STATE (Instantiated | InitializationMode | StepComplete | StepFailed | StepCanceled | \
                   Terminated | Error)

/* Where each function is permitted: FMI 2.0.4, section 4.2.4 (the table in docs/fmus.md),
 * one mask per function; fmi2GetTypesPlatform, fmi2GetVersion, fmi2Instantiate and
 * fmi2FreeInstance have no instance, so no state to check. */
#define MASK_fmi2SetDebugLogging ANY_STATE
#define MASK_fmi2SetupExperiment Instantiated
#define MASK_fmi2EnterInitializationMode Instantiated
#define MASK_fmi2ExitInitializationMode InitializationMode
#define MASK_fmi2Terminate (StepComplete | StepFailed)
#define MASK_fmi2Reset ANY_STATE
#define MASK_fmi2GetReal (InitializationMode | StepComplete | StepFailed | StepCanceled | \
                          Terminated | Error)
#define MASK_fmi2GetInteger MASK_fmi2GetReal
#define MASK_fmi2GetBoolean MASK_fmi2GetReal
#define MASK_fmi2GetString MASK_fmi2GetReal
#define MASK_fmi2SetReal (Instantiated | InitializationMode | StepComplete)
#define MASK_fmi2SetInteger MASK_fmi2SetReal
#define MASK_fmi2SetBoolean MASK_fmi2SetReal
#define MASK_fmi2SetString MASK_fmi2SetReal
#define MASK_fmi2GetFMUstate ANY_STATE
#define MASK_fmi2SetFMUstate ANY_STATE
#define MASK_fmi2FreeFMUstate ANY_STATE
#define MASK_fmi2SerializedFMUstateSize ANY_STATE
#define MASK_fmi2SerializeFMUstate ANY_STATE
#define MASK_fmi2DeSerializeFMUstate ANY_STATE
#define MASK_fmi2GetDirectionalDerivative MASK_fmi2GetReal
#define MASK_fmi2SetRealInputDerivatives (Instantiated | InitializationMode | StepComplete)
#define MASK_fmi2GetRealOutputDerivatives (StepComplete | StepFailed | StepCanceled | \
                                           Terminated | Error)
#define MASK_fmi2DoStep StepComplete
#define MASK_fmi2CancelStep StepInProgress
#define MASK_fmi2GetStatus (StepComplete | StepFailed | Terminated)
#define MASK_fmi2GetRealStatus MASK_fmi2GetStatus
#define MASK_fmi2GetIntegerStatus MASK_fmi2GetStatus
#define MASK_fmi2GetBooleanStatus MASK_fmi2GetStatus
#define MASK_fmi2GetStringStatus MASK_fmi2GetStatus

static double dmax(double a, double b) { return a > b ? a : b; } /* no libm needed */

/* The state as FMI 2.0.4's state machine writes it, for messages. */
static const char *state_name(int s) {
    switch (s) {
    case Instantiated: return "instantiated";
    case InitializationMode: return "initializationMode";
    case StepComplete: return "stepComplete";
    case StepFailed: return "stepFailed";
    case StepCanceled: return "stepCanceled";
    case Terminated: return "terminated";
    case Error: return "error";
    default: return "unknown";
    }
}

/* ---------------------------------------------------------------------------------------- */
/* instances                                                                                  */

typedef struct {
    Front f; /* first: the shared part (biglide_front.h) */
    fmi2CallbackLogger logger;
    fmi2ComponentEnvironment env;
    double last_successful_time; /* start and stop time: in the Front (saved with a state) */
} Instance;

static void log_to_host(Front *f, int status, const char *category, const char *text) {
    Instance *c = (Instance *)f;
    if (c->logger != NULL)
        c->logger(c->env, f->name ? f->name : "", (fmi2Status)status, category, "%s", text);
}

static Instance *as_instance(fmi2Component c) {
    Instance *inst = (Instance *)c;
    return (inst != NULL && inst->f.magic == INSTANCE_MAGIC) ? inst : NULL;
}

/* The start of every function with an instance: the instance, and the function's mask
 * checked; messages name the function by its __func__. */
#define BEGIN(component, mask)                                                \
    Instance *c = as_instance(component);                                     \
    if (c == NULL) return fmi2Error;                                          \
    if (!front_allowed(&c->f, (mask), __func__)) return fmi2Error
/* Refuse the call: "<function>: <message>", fmi2Error and the Error state. */
#define REFUSE(...) ((fmi2Status)front_refuse(&c->f, __func__, __VA_ARGS__))
#define AFTER(status) ((fmi2Status)front_after(&c->f, (status)))

/* ---------------------------------------------------------------------------------------- */
/* FMI 2.0 functions                                                                          */

EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
EXPORT const char *fmi2GetVersion(void) { return "2.0"; }

static void free_instance_memory(Instance *c) {
    front_free(&c->f);
    free(c);
}

EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType,
                                     fmi2String fmuGUID, fmi2String fmuResourceLocation,
                                     const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                                     fmi2Boolean loggingOn) {
    Instance *c = calloc(1, sizeof *c);
    if (c == NULL) return NULL;
    /* every failure below goes to `cleanup`, with its message logged */
    fmi2Component instance = NULL;
    char *resources = NULL, *msg = NULL;
    const char *description = NULL;
    char err[512] = "";
    Front *f = &c->f;
    f->magic = INSTANCE_MAGIC;
    f->name = copy_string(instanceName ? instanceName : "");
    f->any_state = ANY_STATE;
    f->state_name = state_name;
    f->standard = "FMI 2.0";
    f->serial_magic = SERIAL_MAGIC;
    f->log = log_to_host;
    if (functions != NULL) {
        c->logger = functions->logger;
        c->env = functions->componentEnvironment;
    }
    if (f->name == NULL) goto cleanup;
    if (fmuType != fmi2CoSimulation) {
        front_log(f, fmi2Error, "%s: this FMU supports co-simulation only", __func__);
        goto cleanup;
    }
    resources = uri_to_path(fmuResourceLocation);
    if (resources == NULL) {
        front_log(f, fmi2Error, "%s: fmuResourceLocation %s is not a file:// URI of a local "
                  "directory", __func__, fmuResourceLocation ? fmuResourceLocation : "(null)");
        goto cleanup;
    }
    if (read_variables(resources, &f->vars, err, sizeof err) != 0) {
        front_log(f, fmi2Error, "%s: %s", __func__, err);
        goto cleanup;
    }
    if (fmuGUID != NULL && f->vars.guid != NULL && strcmp(fmuGUID, f->vars.guid) != 0) {
        front_log(f, fmi2Error, "%s: GUID %s does not match the FMU's modelDescription.xml (%s)",
                  __func__, fmuGUID, f->vars.guid);
        goto cleanup;
    }
    msg = malloc(8192);
    f->api = msg ? ensure_runtime(resources, &description, msg, 8192) : NULL;
    if (f->api == NULL) {
        front_log(f, fmi2Error, "%s: %s", __func__, msg ? msg : "out of memory");
        goto cleanup;
    }
    if (loggingOn) front_log(f, fmi2OK, "%s: %s", __func__, description);
    f->rt = f->api->instantiate(f->name, resources, BIGLIDE_MODEL_IDENTIFIER, functions,
                                visible ? 1 : 0, loggingOn ? 1 : 0);
    if (f->rt == NULL) goto cleanup; /* the runtime has logged why */
    f->state = Instantiated;
    instance = c;
cleanup:
    free(msg);
    free(resources);
    if (instance == NULL) free_instance_memory(c);
    return instance;
}

EXPORT void fmi2FreeInstance(fmi2Component component) {
    Instance *c = as_instance(component);
    if (c == NULL) return;
    if (c->f.rt != NULL) c->f.api->free_instance(c->f.rt);
    free_instance_memory(c);
}

EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component component, fmi2Boolean loggingOn,
                                      size_t nCategories, const fmi2String categories[]) {
    BEGIN(component, MASK_fmi2SetDebugLogging);
    if (nCategories > 0 && categories == NULL)
        return REFUSE("NULL categories for nCategories = %zu", nCategories);
    return AFTER(c->f.api->set_debug_logging(c->f.rt, loggingOn, nCategories, categories));
}

EXPORT fmi2Status fmi2SetupExperiment(fmi2Component component, fmi2Boolean toleranceDefined,
                                      fmi2Real tolerance, fmi2Real startTime,
                                      fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    BEGIN(component, MASK_fmi2SetupExperiment);
    if (!isfinite(startTime) || (stopTimeDefined && !(isfinite(stopTime) && stopTime >= startTime)))
        return REFUSE("startTime %.17g, stopTime %.17g%s: expected "
                      "finite times with stopTime >= startTime", startTime, stopTime,
                      stopTimeDefined ? "" : " (undefined)");
    if (toleranceDefined && !(isfinite(tolerance) && tolerance >= 0.0))
        return REFUSE("tolerance %.17g: expected a finite tolerance >= 0 (or "
                      "toleranceDefined = false)", tolerance);
    fmi2Status st = AFTER(c->f.api->setup_experiment(c->f.rt, toleranceDefined, tolerance,
                                                     startTime, stopTimeDefined, stopTime));
    if (st <= fmi2Warning) {
        c->f.start_time = c->f.next_time = c->last_successful_time = startTime;
        c->f.stop_time = stopTime;
        c->f.stop_defined = stopTimeDefined ? 1 : 0;
    }
    return st;
}

EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component component) {
    BEGIN(component, MASK_fmi2EnterInitializationMode);
    fmi2Status st = AFTER(c->f.api->enter_initialization_mode(c->f.rt));
    if (st <= fmi2Warning) c->f.state = InitializationMode;
    return st;
}

EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component component) {
    BEGIN(component, MASK_fmi2ExitInitializationMode);
    fmi2Status st = AFTER(c->f.api->exit_initialization_mode(c->f.rt));
    if (st <= fmi2Warning) {
        c->f.state = StepComplete;
        c->f.next_time = c->last_successful_time = c->f.start_time;
    }
    return st;
}

EXPORT fmi2Status fmi2Terminate(fmi2Component component) {
    BEGIN(component, MASK_fmi2Terminate);
    fmi2Status st = AFTER(c->f.api->terminate(c->f.rt));
    if (st <= fmi2Warning) c->f.state = Terminated;
    return st;
}

EXPORT fmi2Status fmi2Reset(fmi2Component component) {
    BEGIN(component, MASK_fmi2Reset);
    fmi2Status st = AFTER(c->f.api->reset(c->f.rt));
    if (st <= fmi2Warning) {
        c->f.state = Instantiated;
        c->f.start_time = c->f.next_time = c->last_successful_time = 0.0;
        c->f.stop_defined = 0;
    }
    return st;
}

EXPORT fmi2Status fmi2DoStep(fmi2Component component, fmi2Real currentCommunicationPoint,
                             fmi2Real communicationStepSize,
                             fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    BEGIN(component, MASK_fmi2DoStep);
    double t = currentCommunicationPoint, h = communicationStepSize, next = c->f.next_time;
    /* the master's communication points are computed (n * H, integer nanoseconds...), not
     * accumulated: equal within a few ulps of the time */
    double tol = 1e-9 * dmax(1.0, fabs(next));
    if (!isfinite(t) || !isfinite(h) || h <= 0.0)
        return REFUSE("currentCommunicationPoint %.17g, communicationStepSize "
                      "%.17g: expected finite values and a step > 0", t, h);
    if (fabs(t - next) > tol)
        return REFUSE("currentCommunicationPoint %.17g, expected %.17g (the "
                      "previous communication point plus the previous step; only "
                      "fmi2SetFMUstate may move the time)", t, next);
    if (c->f.stop_defined && t + h > c->f.stop_time + 1e-9 * dmax(1.0, fabs(c->f.stop_time)))
        return REFUSE("a step from %.17g to %.17g passes the stop time %.17g "
                      "given to fmi2SetupExperiment", t, t + h, c->f.stop_time);
    fmi2Status st = c->f.api->do_step(c->f.rt, t, h, noSetFMUStatePriorToCurrentPoint);
    if (st <= fmi2Warning) c->f.next_time = c->last_successful_time = t + h;
    else if (st == fmi2Discard) c->f.state = StepFailed;
    return AFTER(st);
}

EXPORT fmi2Status fmi2CancelStep(fmi2Component component) {
    BEGIN(component, MASK_fmi2CancelStep);
    return fmi2Error;
}

/* -- getters and setters ------------------------------------------------------------------- */

#define ACCESSOR(Name, Verb, T, type, field, set)                                              \
    EXPORT fmi2Status fmi2##Verb##Name(fmi2Component component, const fmi2ValueReference vr[], \
                                       size_t nvr, T value[]) {                                \
        BEGIN(component, MASK_fmi2##Verb##Name);                                               \
        if (!front_check_vrs(&c->f, vr, nvr, type, 0, set, __func__)) return fmi2Error;        \
        if (nvr == 0) return fmi2OK;                                                           \
        if (value == NULL) return REFUSE("NULL value array");                                  \
        return AFTER(c->f.api->field(c->f.rt, vr, nvr, value));                               \
    }

ACCESSOR(Real, Get, fmi2Real, T_REAL, get_real, 0)
ACCESSOR(Integer, Get, fmi2Integer, T_INTEGER, get_integer, 0)
ACCESSOR(Boolean, Get, fmi2Boolean, T_BOOLEAN, get_boolean, 0)
ACCESSOR(String, Get, fmi2String, T_STRING, get_string, 0)
ACCESSOR(Real, Set, const fmi2Real, T_REAL, set_real, 1)
ACCESSOR(Integer, Set, const fmi2Integer, T_INTEGER, set_integer, 1)
ACCESSOR(Boolean, Set, const fmi2Boolean, T_BOOLEAN, set_boolean, 1)
ACCESSOR(String, Set, const fmi2String, T_STRING, set_string, 1)

/* -- FMU state ----------------------------------------------------------------------------- */

EXPORT fmi2Status fmi2GetFMUstate(fmi2Component component, fmi2FMUstate *FMUstate) {
    BEGIN(component, MASK_fmi2GetFMUstate);
    return (fmi2Status)front_get_state(&c->f, FMUstate, __func__);
}

EXPORT fmi2Status fmi2SetFMUstate(fmi2Component component, fmi2FMUstate FMUstate) {
    BEGIN(component, MASK_fmi2SetFMUstate);
    fmi2Status st = (fmi2Status)front_set_state(&c->f, FMUstate, __func__);
    if (st <= fmi2Warning) c->last_successful_time = c->f.next_time;
    return st;
}

EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component component, fmi2FMUstate *FMUstate) {
    BEGIN(component, MASK_fmi2FreeFMUstate);
    return (fmi2Status)front_free_state(&c->f, FMUstate, __func__);
}

EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component component, fmi2FMUstate FMUstate,
                                             size_t *size) {
    BEGIN(component, MASK_fmi2SerializedFMUstateSize);
    return (fmi2Status)front_state_size(&c->f, FMUstate, size, __func__);
}

EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component component, fmi2FMUstate FMUstate,
                                        fmi2Byte serializedState[], size_t size) {
    BEGIN(component, MASK_fmi2SerializeFMUstate);
    return (fmi2Status)front_serialize(&c->f, FMUstate, (unsigned char *)serializedState, size,
                                       __func__);
}

EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component component,
                                          const fmi2Byte serializedState[], size_t size,
                                          fmi2FMUstate *FMUstate) {
    BEGIN(component, MASK_fmi2DeSerializeFMUstate);
    return (fmi2Status)front_deserialize(&c->f, (const unsigned char *)serializedState, size,
                                         FMUstate, __func__);
}

/* -- status and unsupported functions ------------------------------------------------------ */

EXPORT fmi2Status fmi2GetStatus(fmi2Component component, const fmi2StatusKind s,
                                fmi2Status *value) {
    BEGIN(component, MASK_fmi2GetStatus);
    (void)s;
    if (value == NULL) return REFUSE("NULL value pointer");
    return fmi2Discard; /* fmi2DoStep never returns fmi2Pending: no asynchronous status */
}

EXPORT fmi2Status fmi2GetRealStatus(fmi2Component component, const fmi2StatusKind s,
                                    fmi2Real *value) {
    BEGIN(component, MASK_fmi2GetRealStatus);
    if (value == NULL) return REFUSE("NULL value pointer");
    if (s == fmi2LastSuccessfulTime && value != NULL) {
        *value = c->last_successful_time;
        return fmi2OK;
    }
    return fmi2Discard;
}

EXPORT fmi2Status fmi2GetIntegerStatus(fmi2Component component, const fmi2StatusKind s,
                                       fmi2Integer *value) {
    BEGIN(component, MASK_fmi2GetIntegerStatus);
    (void)s;
    if (value == NULL) return REFUSE("NULL value pointer");
    return fmi2Discard;
}

EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component component, const fmi2StatusKind s,
                                       fmi2Boolean *value) {
    BEGIN(component, MASK_fmi2GetBooleanStatus);
    if (value == NULL) return REFUSE("NULL value pointer");
    if (s == fmi2Terminated && value != NULL) {
        /* A Discard means "step rejected, retry smaller" (a fault that ends the run returns
         * fmi2Error): the FMU never asks the master to terminate. */
        *value = fmi2False;
        return fmi2OK;
    }
    return fmi2Discard;
}

EXPORT fmi2Status fmi2GetStringStatus(fmi2Component component, const fmi2StatusKind s,
                                      fmi2String *value) {
    BEGIN(component, MASK_fmi2GetStringStatus);
    (void)s;
    if (value == NULL) return REFUSE("NULL value pointer");
    return fmi2Discard;
}

EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component component,
                                              const fmi2ValueReference vr[], size_t nvr,
                                              const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr, (void)nvr, (void)order, (void)value;
    BEGIN(component, MASK_fmi2SetRealInputDerivatives);
    return REFUSE("not supported (canInterpolateInputs=\"false\")");
}

EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component component,
                                               const fmi2ValueReference vr[], size_t nvr,
                                               const fmi2Integer order[], fmi2Real value[]) {
    (void)vr, (void)nvr, (void)order, (void)value;
    BEGIN(component, MASK_fmi2GetRealOutputDerivatives);
    return REFUSE("not supported (maxOutputDerivativeOrder=0)");
}

EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component component,
                                               const fmi2ValueReference u[], size_t nu,
                                               const fmi2ValueReference z[], size_t nz,
                                               const fmi2Real du[], fmi2Real dz[]) {
    (void)u, (void)nu, (void)z, (void)nz, (void)du, (void)dz;
    BEGIN(component, MASK_fmi2GetDirectionalDerivative);
    return REFUSE("not supported (providesDirectionalDerivative=\"false\")");
}
