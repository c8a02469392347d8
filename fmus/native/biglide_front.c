/*
 * biglide_front.c - what the FMI 2.0 and FMI 3.0 fronts share per instance (biglide_front.h).
 * Written for this project (biglide-cosim). No Python symbol.
 */
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "biglide_front.h"

#define STATE_MAGIC 0x42475354u /* "BGST" */

typedef struct {
    unsigned magic;
    void *rt;         /* the runtime's state */
    int machine;      /* the instance's state when it was saved */
    double next_time; /* its next communication point */
    double start_time, stop_time;
    int stop_defined;
} State;

static void vlog_text(Front *f, int status, const char *fmt, va_list ap) {
    if (f->log == NULL) return;
    char small[1024];
    va_list ap2;
    va_copy(ap2, ap);
    int n = vsnprintf(small, sizeof small, fmt, ap);
    const char *category = status >= 3 ? "logStatusError"
                           : status == 1 ? "logStatusWarning" : "logAll";
    if (n >= 0 && (size_t)n >= sizeof small) {
        char *big = malloc((size_t)n + 1);
        if (big != NULL) {
            vsnprintf(big, (size_t)n + 1, fmt, ap2);
            f->log(f, status, category, big);
            free(big);
            va_end(ap2);
            return;
        }
    }
    va_end(ap2);
    if (n >= 0) f->log(f, status, category, small);
}

void front_log(Front *f, int status, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vlog_text(f, status, fmt, ap);
    va_end(ap);
}

int front_refuse(Front *f, const char *function, const char *fmt, ...) {
    char text[1024];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    front_log(f, 3, "%s: %s", function, text);
    f->state = Error;
    return 3;
}

int front_after(Front *f, int status) {
    if (status >= 3) f->state = Error;
    return status;
}

int front_allowed(Front *f, int mask, const char *function) {
    if (f->state & mask) return 1;
    front_refuse(f, function, "not permitted in the state %s (%s co-simulation state machine; "
                 "see the table in docs/fmus.md)", f->state_name(f->state), f->standard);
    return 0;
}

static int check_now(Front *f, const unsigned vr[], size_t nvr, int want, int by_declared,
                     int set, const char *function) {
    if (nvr > 0 && !by_declared && want == T_STRING && !f->vars.has_strings) {
        front_refuse(f, function, "this FMU has no String variables (value reference %u)", vr[0]);
        return 0;
    }
    for (size_t i = 0; i < nvr; i++) {
        unsigned r = vr[i];
        const Variable *v = r < f->vars.n ? &f->vars.v[r] : NULL;
        if (v == NULL || v->type == T_NONE) {
            front_refuse(f, function, "unknown value reference %u (not in modelDescription.xml)",
                         r);
            return 0;
        }
        int ok = by_declared ? v->declared == want
                             : (v->type == want || (want == T_INTEGER && v->type == T_ENUMERATION));
        if (!ok) {
            front_refuse(f, function, "value reference %u (%s) is a %s variable, not %s", r,
                         v->name, by_declared ? declared_name(v->declared) : type_name(v->type),
                         by_declared ? declared_name(want) : type_name(want));
            return 0;
        }
        if (!set) continue;
        int before_init = (f->state & FRONT_SETUP_STATES) != 0;
        if (v->causality == C_INPUT) ok = 1;
        else if (v->variability == V_CONSTANT || v->causality == C_INDEPENDENT) ok = 0;
        else if (before_init)
            ok = v->causality == C_PARAMETER || v->initial == I_EXACT || v->initial == I_APPROX;
        else ok = v->causality == C_PARAMETER && v->variability == V_TUNABLE;
        if (!ok) {
            front_refuse(f, function, "%s (value reference %u, %s%s%s) cannot be set in the "
                         "state %s: %s", v->name, r, causality_name(v->causality),
                         v->causality == C_PARAMETER ? ", " : "",
                         v->causality == C_PARAMETER
                             ? (v->variability == V_FIXED ? "fixed" : "tunable") : "",
                         f->state_name(f->state),
                         v->causality == C_INDEPENDENT ? "it is the independent variable"
                         : before_init ? "only inputs, parameters and variables with a start "
                                         "value can"
                                       : "after initialisation only inputs and tunable "
                                         "parameters can");
            return 0;
        }
    }
    return 1;
}

int front_check_vrs(Front *f, const unsigned vr[], size_t nvr, int want, int by_declared,
                    int set, const char *function) {
    if (nvr > 0 && vr == NULL) {
        front_refuse(f, function, "NULL value reference array for %zu values", nvr);
        return 0;
    }
    VrChecks *ks = &f->checked[want][set ? 1 : 0];
    for (int i = 0; i < FRONT_VR_SLOTS; i++) {
        const VrCheck *s = &ks->slot[i];
        if (nvr > 0 && s->n == nvr && (!set || s->state == f->state) &&
            memcmp(s->vr, vr, nvr * sizeof *vr) == 0)
            return 1;
    }
    if (!check_now(f, vr, nvr, want, by_declared, set, function)) return 0;
    VrCheck *k = &ks->slot[ks->next];
    ks->next = (ks->next + 1) % FRONT_VR_SLOTS;
    if (nvr > k->cap) {
        unsigned *p = realloc(k->vr, nvr * sizeof *vr);
        if (p == NULL) return 1; /* accepted, not remembered */
        k->vr = p;
        k->cap = nvr;
    }
    if (nvr > 0) memcpy(k->vr, vr, nvr * sizeof *vr);
    k->n = nvr;
    k->state = f->state;
    return 1;
}

void front_free(Front *f) {
    for (int d = 0; d <= D_UINT32; d++)
        for (int s = 0; s < 2; s++)
            for (int i = 0; i < FRONT_VR_SLOTS; i++) free(f->checked[d][s].slot[i].vr);
    free_variables(&f->vars);
    free(f->name);
    /* the wrappers of the states the host did not free (their runtime states went with the
     * runtime's instance) */
    for (size_t i = 0; i < f->n_states; i++) free(f->states[i]);
    free(f->states);
    f->states = NULL;
    f->n_states = f->cap_states = 0;
    f->magic = 0;
}

/* -- FMU states ---------------------------------------------------------------------------- */

/* The state `s` if this instance handed it out, else NULL: looked up by address in the
 * instance's own list, so that a pointer the host made up is never dereferenced. */
static State *as_state(Front *f, void *s) {
    if (s == NULL) return NULL;
    for (size_t i = 0; i < f->n_states; i++)
        if (f->states[i] == s) return (State *)s;
    return NULL;
}

/* Add a new state to the instance's list; 0 when out of memory. */
static int remember_state(Front *f, State *s) {
    if (f->n_states == f->cap_states) {
        size_t cap = f->cap_states ? 2 * f->cap_states : 8;
        void **grown = realloc(f->states, cap * sizeof *grown);
        if (grown == NULL) return 0;
        f->states = grown;
        f->cap_states = cap;
    }
    f->states[f->n_states++] = s;
    return 1;
}

static void forget_state(Front *f, State *s) {
    for (size_t i = 0; i < f->n_states; i++)
        if (f->states[i] == s) {
            f->states[i] = f->states[--f->n_states];
            return;
        }
}

int front_get_state(Front *f, void **FMUstate, const char *function) {
    if (FMUstate == NULL) return front_refuse(f, function, "NULL FMU state pointer");
    State *s = as_state(f, *FMUstate);
    if (*FMUstate != NULL && s == NULL)
        return front_refuse(f, function, "the FMU state is neither NULL nor a state this "
                            "instance handed out");
    int fresh = s == NULL;
    if (fresh) {
        s = calloc(1, sizeof *s);
        if (s == NULL || !remember_state(f, s)) {
            free(s);
            return front_refuse(f, function, "out of memory");
        }
        s->magic = STATE_MAGIC;
    }
    int st = f->api->get_fmu_state(f->rt, &s->rt);
    if (st > 1) {
        if (fresh) {
            forget_state(f, s);
            s->magic = 0;
            free(s);
        }
        return front_after(f, st);
    }
    s->machine = f->state;
    s->next_time = f->next_time;
    s->start_time = f->start_time;
    s->stop_time = f->stop_time;
    s->stop_defined = f->stop_defined;
    *FMUstate = s;
    return st;
}

int front_set_state(Front *f, void *FMUstate, const char *function) {
    State *s = as_state(f, FMUstate);
    if (s == NULL) return front_refuse(f, function, "not a state this instance handed out");
    int st = f->api->set_fmu_state(f->rt, s->rt);
    if (st <= 1) {
        f->state = s->machine;
        f->next_time = s->next_time;
        f->start_time = s->start_time;
        f->stop_time = s->stop_time;
        f->stop_defined = s->stop_defined;
    }
    return front_after(f, st);
}

int front_free_state(Front *f, void **FMUstate, const char *function) {
    if (FMUstate == NULL) return front_refuse(f, function, "NULL FMU state pointer");
    if (*FMUstate == NULL) return 0; /* the standard: a NULL state is ignored */
    State *s = as_state(f, *FMUstate);
    if (s == NULL) return front_refuse(f, function, "not a state this instance handed out");
    int st = f->api->free_fmu_state(f->rt, &s->rt);
    forget_state(f, s);
    s->magic = 0;
    free(s);
    *FMUstate = NULL;
    return front_after(f, st);
}

int front_state_size(Front *f, void *FMUstate, size_t *size, const char *function) {
    State *s = as_state(f, FMUstate);
    if (s == NULL || size == NULL)
        return front_refuse(f, function, "not a state this instance handed out, or NULL size");
    size_t n = 0;
    int st = f->api->serialized_fmu_state_size(f->rt, s->rt, &n);
    if (st <= 1) *size = n + FRONT_SERIAL_HEADER;
    return front_after(f, st);
}

int front_serialize(Front *f, void *FMUstate, unsigned char buffer[], size_t size,
                    const char *function) {
    State *s = as_state(f, FMUstate);
    if (s == NULL || buffer == NULL || size < FRONT_SERIAL_HEADER)
        return front_refuse(f, function, "not a state this instance handed out, or a buffer "
                            "of %zu bytes", size);
    memcpy(buffer, f->serial_magic, 4);
    int32_t machine = s->machine, defined = s->stop_defined, version = FRONT_SERIAL_VERSION;
    memcpy(buffer + 4, &machine, 4);
    memcpy(buffer + 8, &s->next_time, 8);
    memcpy(buffer + 16, &s->start_time, 8);
    memcpy(buffer + 24, &s->stop_time, 8);
    memcpy(buffer + 32, &defined, 4);
    memcpy(buffer + 36, &version, 4);
    return front_after(f, f->api->serialize_fmu_state(f->rt, s->rt,
                                                      (char *)buffer + FRONT_SERIAL_HEADER,
                                                      size - FRONT_SERIAL_HEADER));
}

int front_deserialize(Front *f, const unsigned char buffer[], size_t size, void **FMUstate,
                      const char *function) {
    int32_t machine = 0;
    if (FMUstate == NULL || buffer == NULL || size < FRONT_SERIAL_HEADER ||
        memcmp(buffer, f->serial_magic, 4) != 0)
        return front_refuse(f, function, "not a serialised state of this FMU (%zu bytes)", size);
    memcpy(&machine, buffer + 4, 4);
    if (machine == 0 || (machine & ~f->any_state) != 0 || (machine & (machine - 1)) != 0)
        return front_refuse(f, function, "corrupt state header (state %d)", (int)machine);
    double next_time, start_time, stop_time;
    int32_t defined, version;
    memcpy(&next_time, buffer + 8, 8);
    memcpy(&start_time, buffer + 16, 8);
    memcpy(&stop_time, buffer + 24, 8);
    memcpy(&defined, buffer + 32, 4);
    memcpy(&version, buffer + 36, 4);
    if (version != FRONT_SERIAL_VERSION)
        return front_refuse(f, function, "a state serialised by another version of this FMU "
                            "(header layout %d, expected %d)", (int)version, FRONT_SERIAL_VERSION);
    /* a NaN time would pass every later comparison of the communication point */
    if (!isfinite(next_time) || !isfinite(start_time) || (defined != 0 && defined != 1) ||
        (defined && !(isfinite(stop_time) && stop_time >= start_time)) ||
        !(next_time >= start_time - 1e-9 * (fabs(start_time) > 1.0 ? fabs(start_time) : 1.0)))
        return front_refuse(f, function, "corrupt state header (times %.17g, %.17g, %.17g, "
                            "stop time defined %d)", next_time, start_time, stop_time,
                            (int)defined);
    State *s = as_state(f, *FMUstate);
    if (*FMUstate != NULL && s == NULL)
        return front_refuse(f, function, "the FMU state is neither NULL nor a state this "
                            "instance handed out");
    int fresh = s == NULL;
    if (fresh) {
        s = calloc(1, sizeof *s);
        if (s == NULL || !remember_state(f, s)) {
            free(s);
            return front_refuse(f, function, "out of memory");
        }
        s->magic = STATE_MAGIC;
    }
    int st = f->api->deserialize_fmu_state(f->rt, (const char *)buffer + FRONT_SERIAL_HEADER,
                                           size - FRONT_SERIAL_HEADER, &s->rt);
    if (st > 1) {
        if (fresh) {
            forget_state(f, s);
            s->magic = 0;
            free(s);
        }
        return front_after(f, st);
    }
    s->machine = machine;
    s->next_time = next_time;
    s->start_time = start_time;
    s->stop_time = stop_time;
    s->stop_defined = defined;
    *FMUstate = s;
    return st;
}
