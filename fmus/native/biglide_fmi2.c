/*
 * biglide_fmi2.c - the FMI 2.0 co-simulation binary of the project's FMUs
 * (``binaries/linux64/<modelIdentifier>.so``, linked with biglide_loader.c). Written for this
 * project (biglide-cosim).
 *
 * It has no link-time dependency on Python: any FMI importer can dlopen() it with nothing
 * preloaded. It does three things, and leaves everything that touches Python to the runtime
 * it loads (biglide_pyrt.c, compiled per CPython minor version as biglide_pyrt_cp3XY.so,
 * beside this library):
 *
 *  1. Finds a compatible CPython at the first fmi2Instantiate (biglide_loader.c). On failure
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
 *        -DBIGLIDE_MODEL_IDENTIFIER='"Model"' -o Model.so biglide_fmi2.c biglide_loader.c -ldl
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

enum {
    ST_INSTANTIATED = 1 << 0,
    ST_INIT = 1 << 1,
    ST_STEP_COMPLETE = 1 << 2,
    ST_STEP_FAILED = 1 << 3,
    ST_STEP_CANCELED = 1 << 4, /* never entered: fmi2DoStep is synchronous */
    ST_TERMINATED = 1 << 5,
    ST_ERROR = 1 << 6,
    ST_STEP_IN_PROGRESS = 1 << 7, /* never entered: fmi2DoStep is synchronous */
};
#define ST_ANY (ST_INSTANTIATED | ST_INIT | ST_STEP_COMPLETE | ST_STEP_FAILED | ST_STEP_CANCELED | \
                ST_TERMINATED | ST_ERROR)
/* Where each function is permitted (FMI 2.0.4, section 4.2.4; docs/fmus.md has the table). */
#define M_SETUP ST_INSTANTIATED
#define M_ENTER_INIT ST_INSTANTIATED
#define M_EXIT_INIT ST_INIT
#define M_TERMINATE (ST_STEP_COMPLETE | ST_STEP_FAILED)
#define M_RESET ST_ANY
#define M_GET (ST_INIT | ST_STEP_COMPLETE | ST_STEP_FAILED | ST_STEP_CANCELED | ST_TERMINATED | \
               ST_ERROR)
#define M_SET (ST_INSTANTIATED | ST_INIT | ST_STEP_COMPLETE)
#define M_STATE ST_ANY
#define M_DO_STEP ST_STEP_COMPLETE
#define M_STATUS (ST_STEP_COMPLETE | ST_STEP_FAILED | ST_TERMINATED)
#define M_INPUT_DERIVATIVES (ST_INSTANTIATED | ST_INIT | ST_STEP_COMPLETE)
#define M_OUTPUT_DERIVATIVES (ST_STEP_COMPLETE | ST_STEP_FAILED | ST_STEP_CANCELED | ST_TERMINATED | \
                              ST_ERROR)

static double dmax(double a, double b) { return a > b ? a : b; } /* no libm needed */

static const char *state_name(int s) {
    switch (s) {
    case ST_INSTANTIATED: return "instantiated";
    case ST_INIT: return "initializationMode";
    case ST_STEP_COMPLETE: return "stepComplete";
    case ST_STEP_FAILED: return "stepFailed";
    case ST_STEP_CANCELED: return "stepCanceled";
    case ST_TERMINATED: return "terminated";
    case ST_ERROR: return "error";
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

#define BEGIN(component, mask, function)                                      \
    Instance *c = as_instance(component);                                     \
    if (c == NULL) return fmi2Error;                                          \
    if (!front_allowed(&c->f, (mask), (function))) return fmi2Error
#define REFUSE(...) ((fmi2Status)front_refuse(&c->f, __VA_ARGS__))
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
    Front *f = &c->f;
    f->magic = INSTANCE_MAGIC;
    f->name = copy_string(instanceName ? instanceName : "");
    f->any_state = ST_ANY;
    f->error_state = ST_ERROR;
    f->setup_states = ST_INSTANTIATED | ST_INIT;
    f->state_name = state_name;
    f->standard = "FMI 2.0";
    f->serial_magic = SERIAL_MAGIC;
    f->log = log_to_host;
    if (functions != NULL) {
        c->logger = functions->logger;
        c->env = functions->componentEnvironment;
    }
    if (f->name == NULL) {
        free_instance_memory(c);
        return NULL;
    }
    if (fmuType != fmi2CoSimulation) {
        front_log(f, fmi2Error, "fmi2Instantiate: this FMU supports co-simulation only");
        free_instance_memory(c);
        return NULL;
    }
    char *resources = uri_to_path(fmuResourceLocation);
    if (resources == NULL) {
        front_log(f, fmi2Error, "fmi2Instantiate: fmuResourceLocation %s is not a file:// URI "
                  "of a local directory", fmuResourceLocation ? fmuResourceLocation : "(null)");
        free_instance_memory(c);
        return NULL;
    }
    char err[512] = "";
    if (read_variables(resources, &f->vars, err, sizeof err) != 0) {
        front_log(f, fmi2Error, "fmi2Instantiate: %s", err);
        free(resources);
        free_instance_memory(c);
        return NULL;
    }
    if (fmuGUID != NULL && f->vars.guid != NULL && strcmp(fmuGUID, f->vars.guid) != 0) {
        front_log(f, fmi2Error, "fmi2Instantiate: GUID %s does not match the FMU's "
                  "modelDescription.xml (%s)", fmuGUID, f->vars.guid);
        free(resources);
        free_instance_memory(c);
        return NULL;
    }
    const char *description = NULL;
    char *msg = malloc(8192);
    f->api = msg ? ensure_runtime(resources, &description, msg, 8192) : NULL;
    if (f->api == NULL) {
        front_log(f, fmi2Error, "fmi2Instantiate: %s", msg ? msg : "out of memory");
        free(msg);
        free(resources);
        free_instance_memory(c);
        return NULL;
    }
    free(msg);
    if (loggingOn) front_log(f, fmi2OK, "fmi2Instantiate: %s", description);
    f->rt = f->api->instantiate(f->name, resources, BIGLIDE_MODEL_IDENTIFIER, functions,
                                visible ? 1 : 0, loggingOn ? 1 : 0);
    free(resources);
    if (f->rt == NULL) { /* the runtime has logged why */
        free_instance_memory(c);
        return NULL;
    }
    f->state = ST_INSTANTIATED;
    return c;
}

EXPORT void fmi2FreeInstance(fmi2Component component) {
    Instance *c = as_instance(component);
    if (c == NULL) return;
    if (c->f.rt != NULL) c->f.api->free_instance(c->f.rt);
    free_instance_memory(c);
}

EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component component, fmi2Boolean loggingOn,
                                      size_t nCategories, const fmi2String categories[]) {
    BEGIN(component, ST_ANY, "fmi2SetDebugLogging");
    if (nCategories > 0 && categories == NULL)
        return REFUSE("fmi2SetDebugLogging", "NULL categories for nCategories = %zu", nCategories);
    return AFTER(c->f.api->set_debug_logging(c->f.rt, loggingOn, nCategories, categories));
}

EXPORT fmi2Status fmi2SetupExperiment(fmi2Component component, fmi2Boolean toleranceDefined,
                                      fmi2Real tolerance, fmi2Real startTime,
                                      fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    BEGIN(component, M_SETUP, "fmi2SetupExperiment");
    if (!isfinite(startTime) || (stopTimeDefined && !(isfinite(stopTime) && stopTime >= startTime)))
        return REFUSE("fmi2SetupExperiment", "startTime %.17g, stopTime %.17g%s: expected "
                      "finite times with stopTime >= startTime", startTime, stopTime,
                      stopTimeDefined ? "" : " (undefined)");
    if (toleranceDefined && !(isfinite(tolerance) && tolerance >= 0.0))
        return REFUSE("fmi2SetupExperiment", "tolerance %.17g: expected a finite tolerance >= 0 (or "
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
    BEGIN(component, M_ENTER_INIT, "fmi2EnterInitializationMode");
    fmi2Status st = AFTER(c->f.api->enter_initialization_mode(c->f.rt));
    if (st <= fmi2Warning) c->f.state = ST_INIT;
    return st;
}

EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component component) {
    BEGIN(component, M_EXIT_INIT, "fmi2ExitInitializationMode");
    fmi2Status st = AFTER(c->f.api->exit_initialization_mode(c->f.rt));
    if (st <= fmi2Warning) {
        c->f.state = ST_STEP_COMPLETE;
        c->f.next_time = c->last_successful_time = c->f.start_time;
    }
    return st;
}

EXPORT fmi2Status fmi2Terminate(fmi2Component component) {
    BEGIN(component, M_TERMINATE, "fmi2Terminate");
    fmi2Status st = AFTER(c->f.api->terminate(c->f.rt));
    if (st <= fmi2Warning) c->f.state = ST_TERMINATED;
    return st;
}

EXPORT fmi2Status fmi2Reset(fmi2Component component) {
    BEGIN(component, M_RESET, "fmi2Reset");
    fmi2Status st = AFTER(c->f.api->reset(c->f.rt));
    if (st <= fmi2Warning) {
        c->f.state = ST_INSTANTIATED;
        c->f.start_time = c->f.next_time = c->last_successful_time = 0.0;
        c->f.stop_defined = 0;
    }
    return st;
}

EXPORT fmi2Status fmi2DoStep(fmi2Component component, fmi2Real currentCommunicationPoint,
                             fmi2Real communicationStepSize,
                             fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    BEGIN(component, M_DO_STEP, "fmi2DoStep");
    double t = currentCommunicationPoint, h = communicationStepSize, next = c->f.next_time;
    /* the master's communication points are computed (n * H, integer nanoseconds...), not
     * accumulated: equal within a few ulps of the time */
    double tol = 1e-9 * dmax(1.0, fabs(next));
    if (!isfinite(t) || !isfinite(h) || h <= 0.0)
        return REFUSE("fmi2DoStep", "currentCommunicationPoint %.17g, communicationStepSize "
                      "%.17g: expected finite values and a step > 0", t, h);
    if (fabs(t - next) > tol)
        return REFUSE("fmi2DoStep", "currentCommunicationPoint %.17g, expected %.17g (the "
                      "previous communication point plus the previous step; only "
                      "fmi2SetFMUstate may move the time)", t, next);
    if (c->f.stop_defined && t + h > c->f.stop_time + 1e-9 * dmax(1.0, fabs(c->f.stop_time)))
        return REFUSE("fmi2DoStep", "a step from %.17g to %.17g passes the stop time %.17g "
                      "given to fmi2SetupExperiment", t, t + h, c->f.stop_time);
    fmi2Status st = c->f.api->do_step(c->f.rt, t, h, noSetFMUStatePriorToCurrentPoint);
    if (st <= fmi2Warning) c->f.next_time = c->last_successful_time = t + h;
    else if (st == fmi2Discard) c->f.state = ST_STEP_FAILED;
    return AFTER(st);
}

EXPORT fmi2Status fmi2CancelStep(fmi2Component component) {
    BEGIN(component, ST_STEP_IN_PROGRESS, "fmi2CancelStep");
    return fmi2Error;
}

/* -- getters and setters ------------------------------------------------------------------- */

#define ACCESSOR(Name, Verb, T, type, field, set)                                              \
    EXPORT fmi2Status fmi2##Verb##Name(fmi2Component component, const fmi2ValueReference vr[], \
                                       size_t nvr, T value[]) {                                \
        BEGIN(component, set ? M_SET : M_GET, "fmi2" #Verb #Name);                             \
        if (!front_check_vrs(&c->f, vr, nvr, type, 0, set, "fmi2" #Verb #Name)) return fmi2Error; \
        if (nvr == 0) return fmi2OK;                                                           \
        if (value == NULL) return REFUSE("fmi2" #Verb #Name, "NULL value array");             \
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
    BEGIN(component, M_STATE, "fmi2GetFMUstate");
    return (fmi2Status)front_get_state(&c->f, FMUstate, "fmi2GetFMUstate");
}

EXPORT fmi2Status fmi2SetFMUstate(fmi2Component component, fmi2FMUstate FMUstate) {
    BEGIN(component, M_STATE, "fmi2SetFMUstate");
    fmi2Status st = (fmi2Status)front_set_state(&c->f, FMUstate, "fmi2SetFMUstate");
    if (st <= fmi2Warning) c->last_successful_time = c->f.next_time;
    return st;
}

EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component component, fmi2FMUstate *FMUstate) {
    BEGIN(component, M_STATE, "fmi2FreeFMUstate");
    return (fmi2Status)front_free_state(&c->f, FMUstate, "fmi2FreeFMUstate");
}

EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component component, fmi2FMUstate FMUstate,
                                             size_t *size) {
    BEGIN(component, M_STATE, "fmi2SerializedFMUstateSize");
    return (fmi2Status)front_state_size(&c->f, FMUstate, size, "fmi2SerializedFMUstateSize");
}

EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component component, fmi2FMUstate FMUstate,
                                        fmi2Byte serializedState[], size_t size) {
    BEGIN(component, M_STATE, "fmi2SerializeFMUstate");
    return (fmi2Status)front_serialize(&c->f, FMUstate, (unsigned char *)serializedState, size,
                                       "fmi2SerializeFMUstate");
}

EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component component,
                                          const fmi2Byte serializedState[], size_t size,
                                          fmi2FMUstate *FMUstate) {
    BEGIN(component, M_STATE, "fmi2DeSerializeFMUstate");
    return (fmi2Status)front_deserialize(&c->f, (const unsigned char *)serializedState, size,
                                         FMUstate, "fmi2DeSerializeFMUstate");
}

/* -- status and unsupported functions ------------------------------------------------------ */

EXPORT fmi2Status fmi2GetStatus(fmi2Component component, const fmi2StatusKind s,
                                fmi2Status *value) {
    BEGIN(component, M_STATUS, "fmi2GetStatus");
    (void)s;
    if (value == NULL) return REFUSE("fmi2GetStatus", "NULL value pointer");
    return fmi2Discard; /* fmi2DoStep never returns fmi2Pending: no asynchronous status */
}

EXPORT fmi2Status fmi2GetRealStatus(fmi2Component component, const fmi2StatusKind s,
                                    fmi2Real *value) {
    BEGIN(component, M_STATUS, "fmi2GetRealStatus");
    if (value == NULL) return REFUSE("fmi2GetRealStatus", "NULL value pointer");
    if (s == fmi2LastSuccessfulTime && value != NULL) {
        *value = c->last_successful_time;
        return fmi2OK;
    }
    return fmi2Discard;
}

EXPORT fmi2Status fmi2GetIntegerStatus(fmi2Component component, const fmi2StatusKind s,
                                       fmi2Integer *value) {
    BEGIN(component, M_STATUS, "fmi2GetIntegerStatus");
    (void)s;
    if (value == NULL) return REFUSE("fmi2GetIntegerStatus", "NULL value pointer");
    return fmi2Discard;
}

EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component component, const fmi2StatusKind s,
                                       fmi2Boolean *value) {
    BEGIN(component, M_STATUS, "fmi2GetBooleanStatus");
    if (value == NULL) return REFUSE("fmi2GetBooleanStatus", "NULL value pointer");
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
    BEGIN(component, M_STATUS, "fmi2GetStringStatus");
    (void)s;
    if (value == NULL) return REFUSE("fmi2GetStringStatus", "NULL value pointer");
    return fmi2Discard;
}

EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component component,
                                              const fmi2ValueReference vr[], size_t nvr,
                                              const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr, (void)nvr, (void)order, (void)value;
    BEGIN(component, M_INPUT_DERIVATIVES, "fmi2SetRealInputDerivatives");
    return REFUSE("fmi2SetRealInputDerivatives", "not supported (canInterpolateInputs=\"false\")");
}

EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component component,
                                               const fmi2ValueReference vr[], size_t nvr,
                                               const fmi2Integer order[], fmi2Real value[]) {
    (void)vr, (void)nvr, (void)order, (void)value;
    BEGIN(component, M_OUTPUT_DERIVATIVES, "fmi2GetRealOutputDerivatives");
    return REFUSE("fmi2GetRealOutputDerivatives", "not supported (maxOutputDerivativeOrder=0)");
}

EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component component,
                                               const fmi2ValueReference u[], size_t nu,
                                               const fmi2ValueReference z[], size_t nz,
                                               const fmi2Real du[], fmi2Real dz[]) {
    (void)u, (void)nu, (void)z, (void)nz, (void)du, (void)dz;
    BEGIN(component, M_GET, "fmi2GetDirectionalDerivative");
    return REFUSE("fmi2GetDirectionalDerivative",
                  "not supported (providesDirectionalDerivative=\"false\")");
}
