/*
 * biglide_front.h - what the FMI 2.0 front (biglide_fmi2.c) and the FMI 3.0 front
 * (biglide_fmi3.c) share at the level of an instance (biglide_front.c): the state machine's
 * refusals, the checks of value references, and the FMU states (wrapping the runtime's, with
 * the instance's state and time saved beside them). Each front's instance starts with a Front.
 */
#ifndef BIGLIDE_FRONT_H
#define BIGLIDE_FRONT_H

#include <stddef.h>

#include "biglide_loader.h"

/* A serialised state's header: magic (4 bytes), state (int32, a FrontState), next
 * communication point, start time, stop time (doubles), stop time defined (int32), layout
 * version (int32). Version 3: the states as FrontState numbers them (2 had each front's own
 * numbers), so a state saved by an earlier build is refused by its version, not misread. */
#define FRONT_SERIAL_HEADER 40
#define FRONT_SERIAL_VERSION 3

/* The co-simulation states, one bit each so that a mask is a set of them, named as the
 * standards name them: FMI 2.0.4 section 4.2.4 (instantiated ... stepCanceled) and FMI 3.0
 * sections 2.3.5 and 4.2 (Event Mode, Step Mode). One vocabulary for both fronts: each uses
 * its standard's states (its `any_state`) and writes its own masks from them, one per FMI
 * function (MASK_fmi2DoStep, MASK_fmi3DoStep, ...). */
typedef enum {
    Instantiated = 1 << 0,       /* FMI 2.0 and 3.0 */
    InitializationMode = 1 << 1, /* FMI 2.0 and 3.0 */
    StepComplete = 1 << 2,       /* FMI 2.0 */
    StepInProgress = 1 << 3,     /* FMI 2.0; never entered: fmi2DoStep is synchronous */
    StepFailed = 1 << 4,         /* FMI 2.0: fmi2DoStep returned fmi2Discard */
    StepCanceled = 1 << 5,       /* FMI 2.0; never entered from a step (no fmi2CancelStep) */
    EventMode = 1 << 6,          /* FMI 3.0 */
    StepMode = 1 << 7,           /* FMI 3.0 */
    StepDiscarded = 1 << 8,      /* FMI 3.0: Step Mode after fmi3DoStep returned fmi3Discard */
    Terminated = 1 << 9,         /* FMI 2.0 and 3.0 */
    Error = 1 << 10, /* both: after an Error status, until fmi2SetFMUstate/fmi3SetFMUState (a
                      * state saved before) or fmi2Reset/fmi3Reset */
} FrontState;
/* Before initialisation ends: what may be set is wider (front_check_vrs). */
#define FRONT_SETUP_STATES (Instantiated | InitializationMode)

typedef struct Front Front;

/* The value references of an accepted call of one getter or setter (hosts pass the same ones
 * every step): checked once, then compared. */
typedef struct {
    unsigned *vr;
    size_t n, cap;
    int state; /* setters: the state they were accepted in (what may be set depends on it) */
} VrCheck;

/* The last FRONT_VR_SLOTS accepted sets of one getter or setter (a master reads an FMU's
 * outputs for its connections and for its records: two sets that alternate every step). */
#define FRONT_VR_SLOTS 4
typedef struct {
    VrCheck slot[FRONT_VR_SLOTS];
    int next; /* the slot the next new set replaces */
} VrChecks;

struct Front {
    unsigned magic;
    char *name;
    int state;            /* a FrontState */
    int any_state;        /* the FrontStates of the front's standard */
    const char *(*state_name)(int state); /* as the front's standard writes it, for messages */
    const char *standard; /* "FMI 2.0" or "FMI 3.0", for messages */
    const char *serial_magic; /* 4 bytes heading a serialised state */
    /* the front's logger: status as FMI 2.0/3.0 number it (the same 0..4) */
    void (*log)(Front *f, int status, const char *category, const char *text);
    const BiglidePyrtApi *api;
    void *rt; /* the runtime's instance */
    Variables vars;
    double next_time; /* the next communication point */
    double start_time, stop_time; /* as the host gave them at initialisation */
    int stop_defined;
    VrChecks checked[D_UINT32 + 1][2];
    /* The FMU states this instance handed out (get or deserialize) and has not freed: a state
     * pointer from the host is used only when it is one of these, compared by address and
     * never read before (a pointer of another instance, a freed or a forged one is refused) */
    void **states;
    size_t n_states, cap_states;
};

/* Log a message of the binary's own (whatever loggingOn says: it explains an error). */
void front_log(Front *f, int status, const char *fmt, ...);
/* Log "<function>: <text>" as an error, enter the Error state, return 3 (Error). The
 * `function` arguments here are the calling FMI function's __func__. */
int front_refuse(Front *f, const char *function, const char *fmt, ...);
/* A status from the runtime: Error and worse enter the Error state. */
int front_after(Front *f, int status);
/* Is the current state in `mask` (the function's MASK_...)? Otherwise refuse. */
int front_allowed(Front *f, int mask, const char *function);
/* Every vr names a variable of type `want` (declared types when `by_declared`, else the
 * runtime's; the runtime's Integer also takes Enumerations) that may be accessed now; a setter
 * (`set`) only what the state permits. The independent variable is accepted by getters. */
int front_check_vrs(Front *f, const unsigned vr[], size_t nvr, int want, int by_declared,
                    int set, const char *function);
void front_free(Front *f);

/* FMU states: the runtime's, plus the instance's state, next communication point, start and
 * stop time (a state restored into a fresh instance keeps the experiment it was taken in). */
int front_get_state(Front *f, void **FMUstate, const char *function);
int front_set_state(Front *f, void *FMUstate, const char *function);
int front_free_state(Front *f, void **FMUstate, const char *function);
int front_state_size(Front *f, void *FMUstate, size_t *size, const char *function);
int front_serialize(Front *f, void *FMUstate, unsigned char buffer[], size_t size,
                    const char *function);
int front_deserialize(Front *f, const unsigned char buffer[], size_t size, void **FMUstate,
                      const char *function);

#endif
