/*
 * biglide_loader.h - the loader (biglide_loader.c), shared by the FMI 2.0 and FMI 3.0 fronts:
 * finding and starting a compatible CPython with its runtime (biglide_pyrt.c), and the table of
 * variables the build writes to resources/biglide_variables.txt. No Python symbol here.
 */
#ifndef BIGLIDE_LOADER_H
#define BIGLIDE_LOADER_H

#include <stddef.h>

#include "biglide_pyrt.h"

#define PYTHON_ENV "BIGLIDE_FMU_PYTHON"
#define PYTHON_RECORD "biglide_python.txt"
#define VARIABLES_FILE "biglide_variables.txt"
#define MAX_VR 100000

/* What the runtime is called with (Real, Integer, Boolean, String; Enumerations are Integers). */
enum { T_NONE, T_REAL, T_INTEGER, T_BOOLEAN, T_STRING, T_ENUMERATION };
/* The type the FMU declares (FMI 2.0 names, then the FMI 3.0 ones). */
enum { D_NONE, D_REAL, D_INTEGER, D_BOOLEAN, D_STRING, D_ENUMERATION, D_FLOAT64, D_INT32,
       D_UINT32 };
enum { C_LOCAL, C_PARAMETER, C_CALCULATED_PARAMETER, C_INPUT, C_OUTPUT, C_INDEPENDENT };
enum { V_CONTINUOUS, V_CONSTANT, V_FIXED, V_TUNABLE, V_DISCRETE };
enum { I_NONE, I_EXACT, I_APPROX, I_CALCULATED };

typedef struct {
    unsigned char type, declared, causality, variability, initial;
    char *name;
} Variable;

typedef struct {
    Variable *v; /* indexed by value reference, v[vr].type == T_NONE: no such variable */
    size_t n;
    int has_strings;
    char *guid;
} Variables;

const char *type_name(int t);
const char *declared_name(int d);
const char *causality_name(int c);
char *copy_string(const char *s);
char *read_file(const char *path, size_t max);
char *uri_to_path(const char *uri);
void free_variables(Variables *t);
/* resources/biglide_variables.txt into t; 0, or -1 with a message in err */
int read_variables(const char *resources, Variables *t, char *err, size_t errlen);

/* The process's runtime, found and started at the first call (docs/fmus.md, "Finding Python");
 * later calls return it at once. NULL with the whole story (what was tried, how to fix it) in
 * msg; *description says which interpreter and runtime. Thread-safe. */
const BiglidePyrtApi *ensure_runtime(const char *resources, const char **description, char *msg,
                                     size_t msglen);

#endif
