/*
 * biglide_pyrt.h - the table of functions between the fronts (biglide_fmi2.c, biglide_fmi3.c:
 * no Python symbol) and the Python runtime the loader starts (biglide_pyrt.c, compiled per
 * CPython minor version as biglide_pyrt_cp3XY.so). The runtime exports one symbol,
 * biglide_pyrt_api(), returning this table; api_version is checked by the loader
 * (biglide_loader.c).
 *
 * The front has already checked the FMI state machine, the value references and their types;
 * the runtime functions keep the FMI 2.0 signatures except rt_instantiate, which gets the
 * resources directory as a path and the model identifier (= the Fmi2Slave subclass's name).
 */
#ifndef BIGLIDE_PYRT_H
#define BIGLIDE_PYRT_H

#include "biglide_fmi2.h"

#define BIGLIDE_PYRT_API_VERSION 1

typedef struct {
    const char *home;    /* the interpreter's prefix (PyConfig.home), or NULL: Python's own search */
    const char *program; /* the interpreter's executable (PyConfig.program_name), or NULL */
} BiglidePyrtConfig;

typedef struct {
    int api_version;
    int py_major, py_minor; /* the CPython version this runtime was compiled for */
    /* starts the interpreter if the process has none yet; 0, or -1 with a message in err */
    int (*init)(const BiglidePyrtConfig *cfg, char *err, size_t errlen);
    fmi2Component (*instantiate)(fmi2String instanceName, const char *resources_dir,
                                 const char *model_identifier,
                                 const fmi2CallbackFunctions *functions, int visible,
                                 int loggingOn);
    void (*free_instance)(fmi2Component);
    fmi2Status (*set_debug_logging)(fmi2Component, fmi2Boolean, size_t, const fmi2String[]);
    fmi2Status (*setup_experiment)(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean,
                                   fmi2Real);
    fmi2Status (*enter_initialization_mode)(fmi2Component);
    fmi2Status (*exit_initialization_mode)(fmi2Component);
    fmi2Status (*terminate)(fmi2Component);
    fmi2Status (*reset)(fmi2Component);
    fmi2Status (*get_real)(fmi2Component, const fmi2ValueReference[], size_t, fmi2Real[]);
    fmi2Status (*get_integer)(fmi2Component, const fmi2ValueReference[], size_t, fmi2Integer[]);
    fmi2Status (*get_boolean)(fmi2Component, const fmi2ValueReference[], size_t, fmi2Boolean[]);
    fmi2Status (*get_string)(fmi2Component, const fmi2ValueReference[], size_t, fmi2String[]);
    fmi2Status (*set_real)(fmi2Component, const fmi2ValueReference[], size_t, const fmi2Real[]);
    fmi2Status (*set_integer)(fmi2Component, const fmi2ValueReference[], size_t,
                              const fmi2Integer[]);
    fmi2Status (*set_boolean)(fmi2Component, const fmi2ValueReference[], size_t,
                              const fmi2Boolean[]);
    fmi2Status (*set_string)(fmi2Component, const fmi2ValueReference[], size_t,
                             const fmi2String[]);
    fmi2Status (*get_fmu_state)(fmi2Component, fmi2FMUstate *);
    fmi2Status (*set_fmu_state)(fmi2Component, fmi2FMUstate);
    fmi2Status (*free_fmu_state)(fmi2Component, fmi2FMUstate *);
    fmi2Status (*serialized_fmu_state_size)(fmi2Component, fmi2FMUstate, size_t *);
    fmi2Status (*serialize_fmu_state)(fmi2Component, fmi2FMUstate, fmi2Byte[], size_t);
    fmi2Status (*deserialize_fmu_state)(fmi2Component, const fmi2Byte[], size_t, fmi2FMUstate *);
    fmi2Status (*do_step)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean);
} BiglidePyrtApi;

typedef const BiglidePyrtApi *(*BiglidePyrtApiFunction)(void);

#endif
