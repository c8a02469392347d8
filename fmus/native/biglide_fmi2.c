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
#include "biglide_loader.h"

#define EXPORT __attribute__((visibility("default")))
#define INSTANCE_MAGIC 0x42474c49u /* "BGLI" */
#define STATE_MAGIC 0x42474c53u    /* "BGLS" */
#define SERIAL_MAGIC "BGL2"        /* header of a serialised state: magic, state, time */
#define SERIAL_HEADER 16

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

/* The value references of the last accepted call of one getter or setter (hosts pass the same
 * ones every step): checked once, then compared. */
typedef struct {
    fmi2ValueReference *vr;
    size_t n, cap;
    int state; /* setters: the state they were accepted in (what may be set depends on it) */
} VrCheck;

typedef struct {
    unsigned magic;
    char *name;
    fmi2CallbackLogger logger;
    fmi2ComponentEnvironment env;
    int state;
    fmi2Component rt; /* the runtime's instance */
    const BiglidePyrtApi *api;
    Variables vars;
    double start_time, stop_time, next_time, last_successful_time;
    int stop_defined;
    VrCheck checked[2 * (T_ENUMERATION + 1)]; /* [2 * type + set] */
} Instance;

typedef struct {
    unsigned magic;
    fmi2FMUstate rt;  /* the runtime's state */
    int machine;      /* the instance's state when it was saved */
    double next_time; /* its next communication point */
} State;

static void vlog(fmi2CallbackLogger logger, fmi2ComponentEnvironment env, const char *name,
                 fmi2Status status, const char *fmt, va_list ap) {
    if (logger == NULL) return;
    char small[1024];
    va_list ap2;
    va_copy(ap2, ap);
    int n = vsnprintf(small, sizeof small, fmt, ap);
    const char *category = status >= fmi2Error ? "logStatusError"
                           : status == fmi2Warning ? "logStatusWarning" : "logAll";
    if (n >= 0 && (size_t)n >= sizeof small) {
        char *big = malloc((size_t)n + 1);
        if (big != NULL) {
            vsnprintf(big, (size_t)n + 1, fmt, ap2);
            logger(env, name ? name : "", status, category, "%s", big);
            free(big);
            va_end(ap2);
            return;
        }
    }
    va_end(ap2);
    if (n >= 0) logger(env, name ? name : "", status, category, "%s", small);
}

/* The binary's own messages explain an fmi2Error: logged whatever loggingOn says. */
static void ilog(Instance *c, fmi2Status status, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vlog(c->logger, c->env, c->name, status, fmt, ap);
    va_end(ap);
}

static Instance *as_instance(fmi2Component c) {
    Instance *inst = (Instance *)c;
    return (inst != NULL && inst->magic == INSTANCE_MAGIC) ? inst : NULL;
}

/* A status returned by the runtime: fmi2Error and worse put the instance into the error state. */
static fmi2Status after(Instance *c, fmi2Status st) {
    if (st >= fmi2Error) c->state = ST_ERROR;
    return st;
}

static fmi2Status refuse(Instance *c, const char *function, const char *fmt, ...) {
    char text[1024];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    ilog(c, fmi2Error, "%s: %s", function, text);
    c->state = ST_ERROR;
    return fmi2Error;
}

static int allowed(Instance *c, int mask, const char *function) {
    if (c->state & mask) return 1;
    refuse(c, function, "not permitted in the state %s (FMI 2.0 co-simulation state machine; "
           "see the table in docs/fmus.md)", state_name(c->state));
    return 0;
}

#define BEGIN(component, mask, function)                                      \
    Instance *c = as_instance(component);                                     \
    if (c == NULL) return fmi2Error;                                          \
    if (!allowed(c, (mask), (function))) return fmi2Error

/* Every vr is a variable of `type` (Integer getters and setters also take Enumerations) that
 * may be accessed now (setters: `set`). */
static int check_vrs_now(Instance *c, const fmi2ValueReference vr[], size_t nvr, int type,
                         int set, const char *function);

static int check_vrs(Instance *c, const fmi2ValueReference vr[], size_t nvr, int type, int set,
                     const char *function) {
    VrCheck *k = &c->checked[2 * type + set];
    if (vr != NULL && nvr > 0 && k->n == nvr && (!set || k->state == c->state) &&
        memcmp(k->vr, vr, nvr * sizeof *vr) == 0)
        return 1;
    if (!check_vrs_now(c, vr, nvr, type, set, function)) return 0;
    if (nvr > k->cap) {
        fmi2ValueReference *p = realloc(k->vr, nvr * sizeof *vr);
        if (p == NULL) return 1; /* accepted, not remembered */
        k->vr = p;
        k->cap = nvr;
    }
    if (nvr > 0) memcpy(k->vr, vr, nvr * sizeof *vr);
    k->n = nvr;
    k->state = c->state;
    return 1;
}

static int check_vrs_now(Instance *c, const fmi2ValueReference vr[], size_t nvr, int type,
                         int set, const char *function) {
    if (nvr > 0 && vr == NULL) {
        refuse(c, function, "NULL value reference array for %zu values", nvr);
        return 0;
    }
    if (nvr > 0 && type == T_STRING && !c->vars.has_strings) {
        refuse(c, function, "this FMU has no String variables (value reference %u)", vr[0]);
        return 0;
    }
    for (size_t i = 0; i < nvr; i++) {
        fmi2ValueReference r = vr[i];
        const Variable *v = r < c->vars.n ? &c->vars.v[r] : NULL;
        if (v == NULL || v->type == T_NONE) {
            refuse(c, function, "unknown value reference %u (not in modelDescription.xml)", r);
            return 0;
        }
        if (!(v->type == type || (type == T_INTEGER && v->type == T_ENUMERATION))) {
            refuse(c, function, "value reference %u (%s) is a %s variable, not %s", r, v->name,
                   type_name(v->type), type_name(type));
            return 0;
        }
        if (set) {
            int ok;
            if (v->causality == C_INPUT) ok = 1;
            else if (v->variability == V_CONSTANT) ok = 0;
            else if (c->state & (ST_INSTANTIATED | ST_INIT))
                ok = v->causality == C_PARAMETER || v->initial == I_EXACT ||
                     v->initial == I_APPROX;
            else ok = v->causality == C_PARAMETER && v->variability == V_TUNABLE;
            if (!ok) {
                refuse(c, function, "%s (value reference %u, %s%s%s) cannot be set in the state "
                       "%s: %s", v->name, r, causality_name(v->causality),
                       v->causality == C_PARAMETER ? ", " : "",
                       v->causality == C_PARAMETER ? (v->variability == V_FIXED ? "fixed"
                                                                                : "tunable")
                                                   : "",
                       state_name(c->state),
                       (c->state & (ST_INSTANTIATED | ST_INIT))
                           ? "only inputs, parameters and variables with a start value can"
                           : "after initialisation only inputs and tunable parameters can");
                return 0;
            }
        }
    }
    return 1;
}

/* ---------------------------------------------------------------------------------------- */
/* FMI 2.0 functions                                                                          */

EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
EXPORT const char *fmi2GetVersion(void) { return "2.0"; }

static void free_instance_memory(Instance *c) {
    for (size_t i = 0; i < sizeof c->checked / sizeof c->checked[0]; i++) free(c->checked[i].vr);
    free_variables(&c->vars);
    free(c->name);
    c->magic = 0;
    free(c);
}

EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType,
                                     fmi2String fmuGUID, fmi2String fmuResourceLocation,
                                     const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                                     fmi2Boolean loggingOn) {
    Instance *c = calloc(1, sizeof *c);
    if (c == NULL) return NULL;
    c->magic = INSTANCE_MAGIC;
    c->name = copy_string(instanceName ? instanceName : "");
    if (functions != NULL) {
        c->logger = functions->logger;
        c->env = functions->componentEnvironment;
    }
    if (c->name == NULL) {
        free_instance_memory(c);
        return NULL;
    }
    if (fmuType != fmi2CoSimulation) {
        ilog(c, fmi2Error, "fmi2Instantiate: this FMU supports co-simulation only");
        free_instance_memory(c);
        return NULL;
    }
    char *resources = uri_to_path(fmuResourceLocation);
    if (resources == NULL) {
        ilog(c, fmi2Error, "fmi2Instantiate: fmuResourceLocation %s is not a file:// URI of a "
             "local directory", fmuResourceLocation ? fmuResourceLocation : "(null)");
        free_instance_memory(c);
        return NULL;
    }
    char err[512] = "";
    if (read_variables(resources, &c->vars, err, sizeof err) != 0) {
        ilog(c, fmi2Error, "fmi2Instantiate: %s", err);
        free(resources);
        free_instance_memory(c);
        return NULL;
    }
    if (fmuGUID != NULL && c->vars.guid != NULL && strcmp(fmuGUID, c->vars.guid) != 0) {
        ilog(c, fmi2Error, "fmi2Instantiate: GUID %s does not match the FMU's "
             "modelDescription.xml (%s)", fmuGUID, c->vars.guid);
        free(resources);
        free_instance_memory(c);
        return NULL;
    }

    const char *description = NULL;
    char *msg = malloc(8192);
    c->api = msg ? ensure_runtime(resources, &description, msg, 8192) : NULL;
    if (c->api == NULL) {
        ilog(c, fmi2Error, "fmi2Instantiate: %s", msg ? msg : "out of memory");
        free(msg);
        free(resources);
        free_instance_memory(c);
        return NULL;
    }
    free(msg);
    if (loggingOn)
        ilog(c, fmi2OK, "fmi2Instantiate: %s", description);
    c->rt = c->api->instantiate(c->name, resources, BIGLIDE_MODEL_IDENTIFIER, functions,
                                visible ? 1 : 0, loggingOn ? 1 : 0);
    free(resources);
    if (c->rt == NULL) { /* the runtime has logged why */
        free_instance_memory(c);
        return NULL;
    }
    c->state = ST_INSTANTIATED;
    return c;
}

EXPORT void fmi2FreeInstance(fmi2Component component) {
    Instance *c = as_instance(component);
    if (c == NULL) return;
    if (c->rt != NULL) c->api->free_instance(c->rt);
    free_instance_memory(c);
}

EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component component, fmi2Boolean loggingOn,
                                      size_t nCategories, const fmi2String categories[]) {
    BEGIN(component, ST_ANY, "fmi2SetDebugLogging");
    if (nCategories > 0 && categories == NULL)
        return refuse(c, "fmi2SetDebugLogging", "NULL categories for nCategories = %zu",
                      nCategories);
    return after(c, c->api->set_debug_logging(c->rt, loggingOn, nCategories, categories));
}

EXPORT fmi2Status fmi2SetupExperiment(fmi2Component component, fmi2Boolean toleranceDefined,
                                      fmi2Real tolerance, fmi2Real startTime,
                                      fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    BEGIN(component, M_SETUP, "fmi2SetupExperiment");
    if (!isfinite(startTime) || (stopTimeDefined && !(isfinite(stopTime) && stopTime >= startTime)))
        return refuse(c, "fmi2SetupExperiment", "startTime %.17g, stopTime %.17g%s: expected "
                      "finite times with stopTime >= startTime", startTime, stopTime,
                      stopTimeDefined ? "" : " (undefined)");
    fmi2Status st = after(c, c->api->setup_experiment(c->rt, toleranceDefined, tolerance,
                                                      startTime, stopTimeDefined, stopTime));
    if (st <= fmi2Warning) {
        c->start_time = c->next_time = c->last_successful_time = startTime;
        c->stop_time = stopTime;
        c->stop_defined = stopTimeDefined ? 1 : 0;
    }
    return st;
}

EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component component) {
    BEGIN(component, M_ENTER_INIT, "fmi2EnterInitializationMode");
    fmi2Status st = after(c, c->api->enter_initialization_mode(c->rt));
    if (st <= fmi2Warning) c->state = ST_INIT;
    return st;
}

EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component component) {
    BEGIN(component, M_EXIT_INIT, "fmi2ExitInitializationMode");
    fmi2Status st = after(c, c->api->exit_initialization_mode(c->rt));
    if (st <= fmi2Warning) {
        c->state = ST_STEP_COMPLETE;
        c->next_time = c->last_successful_time = c->start_time;
    }
    return st;
}

EXPORT fmi2Status fmi2Terminate(fmi2Component component) {
    BEGIN(component, M_TERMINATE, "fmi2Terminate");
    fmi2Status st = after(c, c->api->terminate(c->rt));
    if (st <= fmi2Warning) c->state = ST_TERMINATED;
    return st;
}

EXPORT fmi2Status fmi2Reset(fmi2Component component) {
    BEGIN(component, M_RESET, "fmi2Reset");
    fmi2Status st = after(c, c->api->reset(c->rt));
    if (st <= fmi2Warning) {
        c->state = ST_INSTANTIATED;
        c->start_time = c->next_time = c->last_successful_time = 0.0;
        c->stop_defined = 0;
    }
    return st;
}

EXPORT fmi2Status fmi2DoStep(fmi2Component component, fmi2Real currentCommunicationPoint,
                             fmi2Real communicationStepSize,
                             fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    BEGIN(component, M_DO_STEP, "fmi2DoStep");
    double t = currentCommunicationPoint, h = communicationStepSize;
    /* the master's communication points are computed (n * H, integer nanoseconds...), not
     * accumulated: equal within a few ulps of the time */
    double tol = 1e-9 * dmax(1.0, fabs(c->next_time));
    if (!isfinite(t) || !isfinite(h) || h <= 0.0)
        return refuse(c, "fmi2DoStep", "currentCommunicationPoint %.17g, communicationStepSize "
                      "%.17g: expected finite values and a step > 0", t, h);
    if (fabs(t - c->next_time) > tol)
        return refuse(c, "fmi2DoStep", "currentCommunicationPoint %.17g, expected %.17g (the "
                      "previous communication point plus the previous step; only "
                      "fmi2SetFMUstate may move the time)", t, c->next_time);
    if (c->stop_defined && t + h > c->stop_time + 1e-9 * dmax(1.0, fabs(c->stop_time)))
        return refuse(c, "fmi2DoStep", "a step from %.17g to %.17g passes the stop time %.17g "
                      "given to fmi2SetupExperiment", t, t + h, c->stop_time);
    fmi2Status st = c->api->do_step(c->rt, t, h, noSetFMUStatePriorToCurrentPoint);
    if (st <= fmi2Warning) {
        c->next_time = c->last_successful_time = t + h;
    } else if (st == fmi2Discard) {
        c->state = ST_STEP_FAILED;
    }
    return after(c, st);
}

EXPORT fmi2Status fmi2CancelStep(fmi2Component component) {
    BEGIN(component, ST_STEP_IN_PROGRESS, "fmi2CancelStep");
    return fmi2Error;
}

/* -- getters and setters ------------------------------------------------------------------- */

#define GETTER(Name, T, type, field)                                                           \
    EXPORT fmi2Status fmi2Get##Name(fmi2Component component, const fmi2ValueReference vr[],   \
                                    size_t nvr, T value[]) {                                  \
        BEGIN(component, M_GET, "fmi2Get" #Name);                                              \
        if (!check_vrs(c, vr, nvr, type, 0, "fmi2Get" #Name)) return fmi2Error;               \
        if (nvr == 0) return fmi2OK;                                                           \
        if (value == NULL) return refuse(c, "fmi2Get" #Name, "NULL value array");             \
        return after(c, c->api->field(c->rt, vr, nvr, value));                                 \
    }
#define SETTER(Name, T, type, field)                                                           \
    EXPORT fmi2Status fmi2Set##Name(fmi2Component component, const fmi2ValueReference vr[],   \
                                    size_t nvr, const T value[]) {                            \
        BEGIN(component, M_SET, "fmi2Set" #Name);                                              \
        if (!check_vrs(c, vr, nvr, type, 1, "fmi2Set" #Name)) return fmi2Error;               \
        if (nvr == 0) return fmi2OK;                                                           \
        if (value == NULL) return refuse(c, "fmi2Set" #Name, "NULL value array");             \
        return after(c, c->api->field(c->rt, vr, nvr, value));                                 \
    }

GETTER(Real, fmi2Real, T_REAL, get_real)
GETTER(Integer, fmi2Integer, T_INTEGER, get_integer)
GETTER(Boolean, fmi2Boolean, T_BOOLEAN, get_boolean)
GETTER(String, fmi2String, T_STRING, get_string)
SETTER(Real, fmi2Real, T_REAL, set_real)
SETTER(Integer, fmi2Integer, T_INTEGER, set_integer)
SETTER(Boolean, fmi2Boolean, T_BOOLEAN, set_boolean)
SETTER(String, fmi2String, T_STRING, set_string)

/* -- FMU state ----------------------------------------------------------------------------- */

static State *as_state(fmi2FMUstate s) {
    State *st = (State *)s;
    return (st != NULL && st->magic == STATE_MAGIC) ? st : NULL;
}

EXPORT fmi2Status fmi2GetFMUstate(fmi2Component component, fmi2FMUstate *FMUstate) {
    BEGIN(component, M_STATE, "fmi2GetFMUstate");
    if (FMUstate == NULL) return refuse(c, "fmi2GetFMUstate", "NULL FMUstate pointer");
    State *s = *FMUstate ? as_state(*FMUstate) : NULL;
    if (*FMUstate != NULL && s == NULL)
        return refuse(c, "fmi2GetFMUstate", "*FMUstate is neither NULL nor a state of this FMU");
    int fresh = s == NULL;
    if (fresh) {
        s = calloc(1, sizeof *s);
        if (s == NULL) return refuse(c, "fmi2GetFMUstate", "out of memory");
        s->magic = STATE_MAGIC;
    }
    fmi2Status st = c->api->get_fmu_state(c->rt, &s->rt);
    if (st > fmi2Warning) {
        if (fresh) {
            s->magic = 0;
            free(s);
        }
        return after(c, st);
    }
    s->machine = c->state;
    s->next_time = c->next_time;
    *FMUstate = s;
    return st;
}

EXPORT fmi2Status fmi2SetFMUstate(fmi2Component component, fmi2FMUstate FMUstate) {
    BEGIN(component, M_STATE, "fmi2SetFMUstate");
    State *s = as_state(FMUstate);
    if (s == NULL) return refuse(c, "fmi2SetFMUstate", "not a state of this FMU");
    fmi2Status st = c->api->set_fmu_state(c->rt, s->rt);
    if (st <= fmi2Warning) {
        c->state = s->machine;
        c->next_time = c->last_successful_time = s->next_time;
    }
    return after(c, st);
}

EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component component, fmi2FMUstate *FMUstate) {
    BEGIN(component, M_STATE, "fmi2FreeFMUstate");
    if (FMUstate == NULL || *FMUstate == NULL) return fmi2OK;
    State *s = as_state(*FMUstate);
    if (s == NULL) return refuse(c, "fmi2FreeFMUstate", "not a state of this FMU");
    fmi2Status st = c->api->free_fmu_state(c->rt, &s->rt);
    s->magic = 0;
    free(s);
    *FMUstate = NULL;
    return after(c, st);
}

EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component component, fmi2FMUstate FMUstate,
                                             size_t *size) {
    BEGIN(component, M_STATE, "fmi2SerializedFMUstateSize");
    State *s = as_state(FMUstate);
    if (s == NULL || size == NULL)
        return refuse(c, "fmi2SerializedFMUstateSize", "not a state of this FMU, or NULL size");
    size_t n = 0;
    fmi2Status st = c->api->serialized_fmu_state_size(c->rt, s->rt, &n);
    if (st <= fmi2Warning) *size = n + SERIAL_HEADER;
    return after(c, st);
}

EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component component, fmi2FMUstate FMUstate,
                                        fmi2Byte serializedState[], size_t size) {
    BEGIN(component, M_STATE, "fmi2SerializeFMUstate");
    State *s = as_state(FMUstate);
    if (s == NULL || serializedState == NULL || size < SERIAL_HEADER)
        return refuse(c, "fmi2SerializeFMUstate", "not a state of this FMU, or a buffer of %zu "
                      "bytes", size);
    memcpy(serializedState, SERIAL_MAGIC, 4);
    int32_t machine = s->machine;
    memcpy(serializedState + 4, &machine, 4);
    memcpy(serializedState + 8, &s->next_time, 8);
    return after(c, c->api->serialize_fmu_state(c->rt, s->rt, serializedState + SERIAL_HEADER,
                                                size - SERIAL_HEADER));
}

EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component component,
                                          const fmi2Byte serializedState[], size_t size,
                                          fmi2FMUstate *FMUstate) {
    BEGIN(component, M_STATE, "fmi2DeSerializeFMUstate");
    int32_t machine = 0;
    if (FMUstate == NULL || serializedState == NULL || size < SERIAL_HEADER ||
        memcmp(serializedState, SERIAL_MAGIC, 4) != 0)
        return refuse(c, "fmi2DeSerializeFMUstate", "not a serialised state of this FMU (%zu "
                      "bytes)", size);
    memcpy(&machine, serializedState + 4, 4);
    if (machine == 0 || (machine & ~ST_ANY) != 0 || (machine & (machine - 1)) != 0)
        return refuse(c, "fmi2DeSerializeFMUstate", "corrupt state header (state %d)",
                      (int)machine);
    State *s = *FMUstate ? as_state(*FMUstate) : NULL;
    if (*FMUstate != NULL && s == NULL)
        return refuse(c, "fmi2DeSerializeFMUstate", "*FMUstate is neither NULL nor a state of "
                      "this FMU");
    int fresh = s == NULL;
    if (fresh) {
        s = calloc(1, sizeof *s);
        if (s == NULL) return refuse(c, "fmi2DeSerializeFMUstate", "out of memory");
        s->magic = STATE_MAGIC;
    }
    fmi2Status st = c->api->deserialize_fmu_state(c->rt, serializedState + SERIAL_HEADER,
                                                  size - SERIAL_HEADER, &s->rt);
    if (st > fmi2Warning) {
        if (fresh) {
            s->magic = 0;
            free(s);
        }
        return after(c, st);
    }
    s->machine = machine;
    memcpy(&s->next_time, serializedState + 8, 8);
    *FMUstate = s;
    return st;
}

/* -- status and unsupported functions ------------------------------------------------------ */

EXPORT fmi2Status fmi2GetStatus(fmi2Component component, const fmi2StatusKind s,
                                fmi2Status *value) {
    BEGIN(component, M_STATUS, "fmi2GetStatus");
    (void)s;
    (void)value;
    return fmi2Discard; /* fmi2DoStep never returns fmi2Pending: no asynchronous status */
}

EXPORT fmi2Status fmi2GetRealStatus(fmi2Component component, const fmi2StatusKind s,
                                    fmi2Real *value) {
    BEGIN(component, M_STATUS, "fmi2GetRealStatus");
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
    (void)value;
    return fmi2Discard;
}

EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component component, const fmi2StatusKind s,
                                       fmi2Boolean *value) {
    BEGIN(component, M_STATUS, "fmi2GetBooleanStatus");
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
    (void)value;
    return fmi2Discard;
}

EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component component,
                                              const fmi2ValueReference vr[], size_t nvr,
                                              const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr, (void)nvr, (void)order, (void)value;
    BEGIN(component, M_INPUT_DERIVATIVES, "fmi2SetRealInputDerivatives");
    return refuse(c, "fmi2SetRealInputDerivatives", "not supported (canInterpolateInputs=\"false\")");
}

EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component component,
                                               const fmi2ValueReference vr[], size_t nvr,
                                               const fmi2Integer order[], fmi2Real value[]) {
    (void)vr, (void)nvr, (void)order, (void)value;
    BEGIN(component, M_OUTPUT_DERIVATIVES, "fmi2GetRealOutputDerivatives");
    return refuse(c, "fmi2GetRealOutputDerivatives", "not supported (maxOutputDerivativeOrder=0)");
}

EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component component,
                                               const fmi2ValueReference u[], size_t nu,
                                               const fmi2ValueReference z[], size_t nz,
                                               const fmi2Real du[], fmi2Real dz[]) {
    (void)u, (void)nu, (void)z, (void)nz, (void)du, (void)dz;
    BEGIN(component, M_GET, "fmi2GetDirectionalDerivative");
    return refuse(c, "fmi2GetDirectionalDerivative",
                  "not supported (providesDirectionalDerivative=\"false\")");
}
