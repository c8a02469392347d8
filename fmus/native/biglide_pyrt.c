/*
 * biglide_pyrt.c - the runtime: the Python half of the FMUs' native binary, which runs a
 * pythonfmu ``Fmi2Slave`` subclass (resources/slavemodule.txt names its module) in CPython.
 *
 * It is compiled once per CPython minor version, against that version's headers, into
 * ``binaries/linux64/biglide_pyrt_cp3XY.so``, and it is NOT linked against libpython: it is
 * loaded by the loader (biglide_loader.c, in the FMU's ``<modelIdentifier>.so`` with its
 * front) only after the loader has found a compatible interpreter in the process or loaded
 * one's libpython with global symbols. The fronts (biglide_fmi2.c, biglide_fmi3.c) own the FMI
 * state machine and the checks of value references;
 * this file owns everything that touches Python, and exports one symbol,
 * ``biglide_pyrt_api`` (biglide_pyrt.h).
 *
 * What it does differently from pythonfmu 0.7.0's binary (see docs/fmus.md):
 *  - do_step may return a bool (True -> fmi2OK, False -> fmi2Discard) or an int status
 *    (0 OK, 1 Warning, 2 Discard, 3 Error); exit_initialization_mode returning False or 3 gives
 *    fmi2Error. A Python exception escaping a callback gives fmi2Error with its text logged
 *    (never fmi2Fatal), and every reference is owned exactly once: fmi2FreeInstance is safe.
 *  - a call returns the worst of its own status and the statuses of the messages the Python
 *    code logged during it (a getter that logs a Warning returns fmi2Warning).
 *  - the interpreter, when this library starts it, is configured with PyConfig (its home and
 *    program name from the installation the loader found, no signal handlers), is never
 *    finalised, and nothing runs at unload or exit.
 *  - per call: one tuple of value references (cached while the host passes the same ones),
 *    vectorcall of the method (the per-step ones, do_step, set_real and the output reads, as
 *    bound methods kept per object), the log queue looked at and flushed only when non-empty.
 *  - log messages are passed to the host's logger as ("%s", message): no printf escaping.
 *  - the Real outputs are read from Python once per change: the first fmi2GetReal of outputs
 *    after any other call asks the adapter for all of them (``_native_output_values``, see
 *    OutCache below); until the next non-get call, fmi2GetReal of outputs copies from that
 *    buffer without entering Python.
 *
 * Build (done by cosim/fmubuild.py, once per CPython version):
 *     cc -shared -fPIC -O2 -fvisibility=hidden -DNDEBUG -pthread -Wl,-z,nodelete \
 *        -I<python include> -o biglide_pyrt_cp311.so biglide_pyrt.c
 * (-z nodelete: the library stays loaded after dlclose, as hosts like fmpy unload the FMU in
 * fmi2FreeInstance's wrapper and may call it again.)
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <pthread.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "biglide_fmi2.h"
#include "biglide_pyrt.h"

#define EXPORT __attribute__((visibility("default")))
#define INSTANCE_MAGIC 0x42474644u /* "BGFD" */
#define STATE_MAGIC 0x42475354u    /* "BGST" */
/* Set on each Python instance as `_fmi2_shim` (the attribute's name is the adapter's): which
 * binary runs it. */
#define RUNTIME_ID "biglide_fmi2/1"


enum { C_GET_REAL, C_GET_INTEGER, C_GET_BOOLEAN, C_GET_STRING,
       C_SET_REAL, C_SET_INTEGER, C_SET_BOOLEAN, C_SET_STRING, N_CACHES };

/* The methods called at every step (call_hot): their bound methods are kept. */
enum { HOT_DO_STEP, HOT_SET_REAL, HOT_OUTPUT_ROWS, HOT_OUTPUT_VALUES, N_HOT };

/* The value references of the last call of one function, and their Python tuple. */
typedef struct {
    fmi2ValueReference *vr;
    size_t n, cap;
    PyObject *tuple;
} VrCache;

/* The Real (and, apart, the Integer) outputs of the instance, read from Python in one call per
 * change of state.
 *
 * The adapter names them once (``_native_outputs(kind)``, kind "Real" or "Integer": a tuple of
 * value references, or None for no cache) and returns their values on demand
 * (``_native_output_values(kind, vrs)``: a list of numbers, or None when it cannot now, e.g.
 * outside step mode; ``_native_output_rows(real_vrs, integer_vrs)``, if the adapter has it:
 * both in one call, see out_cache_fill). Every runtime call other than
 * the getters increments the instance's generation; the buffer is valid for the generation it
 * was filled in. An fmi2GetReal whose value references are all outputs is served from it
 * (filling it first if stale); any other, or one whose fill failed, takes the per-call path
 * (the adapter's get_real, with its error reporting). Filling never logs nor raises to the
 * host: a failure just leaves the cache empty for that generation. */
typedef struct {
    PyObject **kind;      /* &s_real or &s_integer: the adapter's name of the variables' type */
    int state;            /* 0 not asked yet, 1 ready, -1 none (the adapter has no cache) */
    PyObject *tuple;      /* the output value references */
    size_t n;             /* their number */
    int *slot;            /* slot[vr]: index in vals, or -1 (vr < nslot) */
    size_t nslot;
    double *vals;         /* Integer values too (int32: exact as doubles) */
    unsigned long filled; /* the generation vals belong to (valid when == Instance.gen) */
    int has_values;       /* vals filled at least once for `filled` */
} OutCache;

typedef struct {
    unsigned magic;
    char *name;
    fmi2CallbackLogger logger;
    fmi2ComponentEnvironment env;
    int logging_on;
    int log_errors;    /* warnings and errors forwarded with loggingOn off (see flush_log) */
    char **categories; /* fmi2SetDebugLogging's categories (NULL: all) */
    size_t ncategories;
    PyObject *cls;     /* the Fmi2Slave subclass */
    PyObject *kwargs;  /* its constructor's keyword arguments (for fmi2Reset) */
    PyObject *obj;     /* the instance */
    PyObject *queue;   /* its log_queue list, read once (pythonfmu's Fmi2Slave makes it once) */
    PyObject *strings; /* keeps the last fmi2GetString results alive */
    VrCache cache[N_CACHES];
    double last_successful_time;
    unsigned long gen; /* incremented by every call but the getters (OutCache) */
    OutCache out[2];   /* Real, Integer */
    int both;          /* the adapter fills both caches in one call: 0 not asked yet, 1 yes, -1 no */
    PyObject *hot[N_HOT]; /* the bound methods of the per-step calls, looked up once per object */
    int fmi_version;      /* of the front that runs it (see rt_Instantiate): _fmi_version */
} Instance;

typedef struct {
    unsigned magic;
    PyObject *state; /* what _get_fmu_state returned */
    PyObject *bytes; /* its serialisation, once computed */
} State;

/* Interned method names, created once under the GIL (never freed: the interpreter is never
 * finalised by this library). */
static PyObject *s_do_step, *s_get_real, *s_get_integer, *s_get_boolean, *s_get_string,
    *s_set_real, *s_set_integer, *s_set_boolean, *s_set_string, *s_setup_experiment,
    *s_enter_init, *s_exit_init, *s_terminate, *s_reset, *s_get_state, *s_set_state,
    *s_state_to_bytes, *s_state_from_bytes, *s_log_queue, *s_status, *s_category, *s_msg,
    *s_runtime_attr, *s_version_attr, *s_native_outputs, *s_native_output_values,
    *s_native_output_rows, *s_real, *s_integer;
static int names_ready = 0;
static pthread_mutex_t init_lock = PTHREAD_MUTEX_INITIALIZER;

/* ---------------------------------------------------------------------------------------- */
/* logging                                                                                    */

static void emit(fmi2CallbackLogger logger, fmi2ComponentEnvironment env, const char *name,
                 fmi2Status status, const char *category, const char *fmt, va_list ap) {
    if (logger == NULL) return;
    char small[512];
    va_list ap2;
    va_copy(ap2, ap);
    int n = vsnprintf(small, sizeof small, fmt, ap);
    if (n < 0) {
        va_end(ap2);
        return;
    }
    if ((size_t)n < sizeof small) {
        logger(env, name, status, category, "%s", small);
    } else {
        char *big = malloc((size_t)n + 1);
        if (big != NULL) {
            vsnprintf(big, (size_t)n + 1, fmt, ap2);
            logger(env, name, status, category, "%s", big);
            free(big);
        } else {
            logger(env, name, status, category, "%s", small);
        }
    }
    va_end(ap2);
}

/* The runtime's own messages (they explain an fmi2Error): logged whatever loggingOn says. */
static void pyrt_log(Instance *c, fmi2Status status, const char *fmt, ...) {
    if (c == NULL) return;
    va_list ap;
    va_start(ap, fmt);
    emit(c->logger, c->env, c->name ? c->name : "", status,
         status >= fmi2Error ? "logStatusError" : status == fmi2Warning ? "logStatusWarning"
                                                                        : "logAll",
         fmt, ap);
    va_end(ap);
}

static int category_enabled(const Instance *c, const char *category) {
    if (c->categories == NULL) return 1;
    for (size_t i = 0; i < c->ncategories; i++) {
        if (strcmp(c->categories[i], "logAll") == 0 ||
            (category != NULL && strcmp(c->categories[i], category) == 0))
            return 1;
    }
    return 0;
}

/* Forward the instance's queued messages (pythonfmu.logmsg.LogMsg: status, category, msg) to
 * the host, and empty the queue: all of them (in the enabled categories) when loggingOn; with
 * loggingOn off, those with status fmi2Warning or worse, as the Reference FMUs log errors
 * whatever loggingOn says at instantiation: they are why a call did not return fmi2OK, and a
 * host that instantiates with loggingOn off (most C hosts' default) would otherwise get a status
 * without a reason. fmi2SetDebugLogging(fmi2False) without categories, or naming logAll or
 * logStatusError, turns them off too. Returns the worst status among them (fmi2OK if
 * none; capped at fmi2Error): the status of the call that logged them. Under the GIL; never
 * leaves an exception set. */
static fmi2Status flush_log(Instance *c) {
    fmi2Status worst = fmi2OK;
    if (c->obj == NULL) return worst;
    if (c->queue == NULL) { /* once per object: an attribute lookup per call cost ~1k instr */
        c->queue = PyObject_GetAttr(c->obj, s_log_queue);
        if (c->queue == NULL) {
            PyErr_Clear();
            return worst;
        }
    }
    PyObject *queue = c->queue;
    if (PyList_Check(queue) && PyList_GET_SIZE(queue) > 0) {
        Py_ssize_t n = PyList_GET_SIZE(queue);
        PyObject *items = PyList_GetSlice(queue, 0, n);
        if (PyList_SetSlice(queue, 0, n, NULL) < 0) PyErr_Clear();
        int forward = c->logger != NULL && (c->logging_on || c->log_errors);
        for (Py_ssize_t i = 0; items != NULL && i < PyList_GET_SIZE(items); i++) {
            PyObject *item = PyList_GET_ITEM(items, i);
            long status = fmi2OK;
            PyObject *st = PyObject_GetAttr(item, s_status);
            if (st != NULL) {
                status = PyLong_AsLong(st);
                if (status == -1 && PyErr_Occurred()) status = fmi2OK;
            }
            PyErr_Clear();
            if (status < fmi2OK || status > fmi2Pending) status = fmi2OK;
            fmi2Status capped = status > fmi2Error ? fmi2Error : (fmi2Status)status;
            if (capped > worst) worst = capped;
            if (forward && (c->logging_on || status >= fmi2Warning)) {
                const char *category = "logAll";
                PyObject *cat = PyObject_GetAttr(item, s_category);
                PyObject *msg = PyObject_GetAttr(item, s_msg);
                PyObject *text = msg ? PyObject_Str(msg) : NULL;
                if (cat != NULL && PyUnicode_Check(cat)) {
                    const char *s = PyUnicode_AsUTF8(cat);
                    if (s != NULL) category = s;
                }
                PyErr_Clear();
                const char *s = text ? PyUnicode_AsUTF8(text) : NULL;
                if (s == NULL) {
                    PyErr_Clear();
                    s = "<unprintable log message>";
                }
                if (!c->logging_on || category_enabled(c, category))
                    c->logger(c->env, c->name, (fmi2Status)status, category, "%s", s);
                Py_XDECREF(cat);
                Py_XDECREF(msg);
                Py_XDECREF(text);
            }
            Py_XDECREF(st);
        }
        Py_XDECREF(items);
        PyErr_Clear();
    }
    return worst;
}

/* Log the pending Python exception (type, message, traceback) as an error and clear it. */
static void log_exception(Instance *c, const char *function) {
    PyObject *type, *value, *tb;
    PyErr_Fetch(&type, &value, &tb);
    if (type == NULL) return;
    PyErr_NormalizeException(&type, &value, &tb);
    if (tb != NULL && value != NULL) PyException_SetTraceback(value, tb);
    PyObject *text = NULL;
    PyObject *traceback = PyImport_ImportModule("traceback");
    if (traceback != NULL) {
        PyObject *lines = PyObject_CallMethod(traceback, "format_exception", "OOO", type,
                                              value ? value : Py_None, tb ? tb : Py_None);
        if (lines != NULL) {
            PyObject *empty = PyUnicode_FromString("");
            if (empty != NULL) text = PyUnicode_Join(empty, lines);
            Py_XDECREF(empty);
            Py_DECREF(lines);
        }
        Py_DECREF(traceback);
    }
    if (text == NULL) {
        PyErr_Clear();
        text = value ? PyObject_Str(value) : NULL;
    }
    const char *s = text ? PyUnicode_AsUTF8(text) : NULL;
    PyErr_Clear();
    pyrt_log(c, fmi2Error, "%s: Python exception (the call returns fmi2Error): %s", function,
             s ? s : "<unprintable exception>");
    Py_XDECREF(text);
    Py_XDECREF(type);
    Py_XDECREF(value);
    Py_XDECREF(tb);
}

/* ---------------------------------------------------------------------------------------- */
/* helpers                                                                                    */

static Instance *as_instance(fmi2Component c) {
    Instance *inst = (Instance *)c;
    return (inst != NULL && inst->magic == INSTANCE_MAGIC) ? inst : NULL;
}

/* ENTER: a call that may change the outputs (the output cache's generation moves on);
 * ENTER_GET: a getter. */
#define ENTER_GET(c, inst)                          \
    Instance *inst = as_instance(c);                \
    if (inst == NULL) return fmi2Error;             \
    PyGILState_STATE gil_ = PyGILState_Ensure()
#define ENTER(c, inst) \
    ENTER_GET(c, inst); \
    inst->gen++
#define LEAVE(status) \
    do {                                            \
        fmi2Status s_ = (status);                   \
        PyGILState_Release(gil_);                   \
        return s_;                                  \
    } while (0)

/* Call obj.<name>(*args) (nargs <= 3). Returns a new reference or NULL (exception set). */
static PyObject *call_method(Instance *c, PyObject *name, PyObject *a, PyObject *b,
                             PyObject *d, size_t nargs) {
    PyObject *args[5] = {NULL, c->obj, a, b, d};
    return PyObject_VectorcallMethod(name, args + 1, (1 + nargs) | PY_VECTORCALL_ARGUMENTS_OFFSET,
                                     NULL);
}

/* call_method for the per-step methods: the bound method obj.<name> is looked up once per
 * object (a lookup on an instance of ~100 attributes is most of a call's cost) and kept in
 * c->hot[slot] until the object goes (fmi2Reset, fmi2FreeInstance). */
static PyObject *call_hot(Instance *c, int slot, PyObject *name, PyObject *a, PyObject *b,
                          size_t nargs) {
    PyObject *m = c->hot[slot];
    if (m == NULL) {
        m = PyObject_GetAttr(c->obj, name);
        if (m == NULL) return NULL;
        c->hot[slot] = m;
    }
    PyObject *args[3] = {NULL, a, b};
    return PyObject_Vectorcall(m, args + 1, nargs | PY_VECTORCALL_ARGUMENTS_OFFSET, NULL);
}

static void release_hot(Instance *c) {
    for (int i = 0; i < N_HOT; i++) Py_CLEAR(c->hot[i]);
}

/* After a call: flush the log queue and return the worst status logged; on an exception log
 * it and return fmi2Error. */
static fmi2Status finish(Instance *c, PyObject *result, const char *function) {
    if (result == NULL) {
        PyObject *type, *value, *tb;
        PyErr_Fetch(&type, &value, &tb);
        flush_log(c);
        PyErr_Restore(type, value, tb);
        log_exception(c, function);
        return fmi2Error;
    }
    return flush_log(c);
}

static fmi2Status worst(fmi2Status a, fmi2Status b) { return a > b ? a : b; }

/* A status returned by Python: None/True -> OK, False -> on_false, int 0..3 -> it. */
static fmi2Status status_of(Instance *c, PyObject *r, fmi2Status on_false, const char *function) {
    if (r == Py_None || r == Py_True) return fmi2OK;
    if (r == Py_False) return on_false;
    if (PyLong_CheckExact(r)) {
        long v = PyLong_AsLong(r);
        if (v >= fmi2OK && v <= fmi2Error) return (fmi2Status)v;
        PyErr_Clear();
        pyrt_log(c, fmi2Error, "%s returned the status %ld (expected 0 OK, 1 Warning, 2 Discard "
                 "or 3 Error)", function, v);
        return fmi2Error;
    }
    if (PyLong_Check(r)) { /* an IntEnum such as pythonfmu's Fmi2Status */
        long v = PyLong_AsLong(r);
        if (v >= fmi2OK && v <= fmi2Error) return (fmi2Status)v;
        PyErr_Clear();
        return fmi2Error;
    }
    int truth = PyObject_IsTrue(r);
    if (truth < 0) {
        PyErr_Clear();
        return fmi2Error;
    }
    return truth ? fmi2OK : on_false;
}

/* The tuple of value references vr[0..n): reused while the host passes the same ones. */
static PyObject *vr_tuple(VrCache *k, const fmi2ValueReference vr[], size_t n) {
    if (k->tuple != NULL && k->n == n && (n == 0 || memcmp(k->vr, vr, n * sizeof *vr) == 0)) {
        Py_INCREF(k->tuple);
        return k->tuple;
    }
    PyObject *t = PyTuple_New((Py_ssize_t)n);
    if (t == NULL) return NULL;
    for (size_t i = 0; i < n; i++) {
        PyObject *v = PyLong_FromUnsignedLong(vr[i]);
        if (v == NULL) {
            Py_DECREF(t);
            return NULL;
        }
        PyTuple_SET_ITEM(t, (Py_ssize_t)i, v);
    }
    if (n > k->cap) {
        fmi2ValueReference *p = realloc(k->vr, n * sizeof *vr);
        if (p == NULL) return t; /* not cached */
        k->vr = p;
        k->cap = n;
    }
    if (n > 0) memcpy(k->vr, vr, n * sizeof *vr);
    k->n = n;
    Py_XDECREF(k->tuple);
    k->tuple = t;
    Py_INCREF(t);
    return t;
}

static char *copy_string(const char *s) {
    if (s == NULL) return NULL;
    size_t n = strlen(s) + 1;
    char *d = malloc(n);
    if (d != NULL) memcpy(d, s, n);
    return d;
}

static void free_categories(Instance *c) {
    for (size_t i = 0; i < c->ncategories; i++) free(c->categories[i]);
    free(c->categories);
    c->categories = NULL;
    c->ncategories = 0;
}

static void release_out_cache(OutCache *k) {
    Py_CLEAR(k->tuple);
    free(k->slot);
    free(k->vals);
    k->slot = NULL;
    k->vals = NULL;
    k->n = k->nslot = 0;
    k->state = 0;
    k->has_values = 0;
}

static void release_python(Instance *c) { /* under the GIL */
    release_hot(c);
    release_out_cache(&c->out[0]);
    release_out_cache(&c->out[1]);
    Py_CLEAR(c->queue);
    Py_CLEAR(c->obj);
    Py_CLEAR(c->cls);
    Py_CLEAR(c->kwargs);
    Py_CLEAR(c->strings);
    for (int i = 0; i < N_CACHES; i++) {
        Py_CLEAR(c->cache[i].tuple);
        free(c->cache[i].vr);
        c->cache[i].vr = NULL;
        c->cache[i].n = c->cache[i].cap = 0;
    }
}

static void free_instance_memory(Instance *c) {
    free_categories(c);
    free(c->name);
    c->magic = 0;
    free(c);
}

static char *read_text(const char *path, size_t max) {
    FILE *f = fopen(path, "rb");
    if (f == NULL) return NULL;
    char *buf = malloc(max + 1);
    if (buf == NULL) {
        fclose(f);
        return NULL;
    }
    size_t n = fread(buf, 1, max, f);
    fclose(f);
    buf[n] = 0;
    return buf;
}

static int init_names(void) { /* under the GIL */
    if (names_ready) return 0;
#define NAME(var, text) \
    if ((var = PyUnicode_InternFromString(text)) == NULL) return -1
    NAME(s_do_step, "do_step");
    NAME(s_get_real, "get_real");
    NAME(s_get_integer, "get_integer");
    NAME(s_get_boolean, "get_boolean");
    NAME(s_get_string, "get_string");
    NAME(s_set_real, "set_real");
    NAME(s_set_integer, "set_integer");
    NAME(s_set_boolean, "set_boolean");
    NAME(s_set_string, "set_string");
    NAME(s_setup_experiment, "setup_experiment");
    NAME(s_enter_init, "enter_initialization_mode");
    NAME(s_exit_init, "exit_initialization_mode");
    NAME(s_terminate, "terminate");
    NAME(s_reset, "reset");
    NAME(s_get_state, "_get_fmu_state");
    NAME(s_set_state, "_set_fmu_state");
    NAME(s_state_to_bytes, "_fmu_state_to_bytes");
    NAME(s_state_from_bytes, "_fmu_state_from_bytes");
    NAME(s_log_queue, "log_queue");
    NAME(s_status, "status");
    NAME(s_category, "category");
    NAME(s_msg, "msg");
    NAME(s_runtime_attr, "_fmi2_shim");
    NAME(s_version_attr, "_fmi_version");
    NAME(s_native_outputs, "_native_outputs");
    NAME(s_native_output_values, "_native_output_values");
    NAME(s_native_output_rows, "_native_output_rows");
    NAME(s_real, "Real");
    NAME(s_integer, "Integer");
#undef NAME
    names_ready = 1;
    return 0;
}

/* A new instance of c->cls(**c->kwargs), marked as run by this runtime, under c->fmi_version. */
static PyObject *create_object(Instance *c) {
    PyObject *empty = PyTuple_New(0);
    if (empty == NULL) return NULL;
    PyObject *obj = PyObject_Call(c->cls, empty, c->kwargs);
    Py_DECREF(empty);
    if (obj == NULL) return NULL;
    PyObject *id = PyUnicode_FromString(RUNTIME_ID);
    if (id == NULL || PyObject_SetAttr(obj, s_runtime_attr, id) < 0) PyErr_Clear();
    Py_XDECREF(id);
    PyObject *version = PyLong_FromLong(c->fmi_version);
    if (version == NULL || PyObject_SetAttr(obj, s_version_attr, version) < 0) PyErr_Clear();
    Py_XDECREF(version);
    return obj;
}

/* ---------------------------------------------------------------------------------------- */
/* FMI 2.0 functions                                                                          */


/* Everything of fmi2Instantiate that needs the GIL. Returns 0 on success (c->obj set). */
static int instantiate_python(Instance *c, const char *resources, const char *model,
                              int visible) {
    if (init_names() < 0) {
        log_exception(c, "fmi2Instantiate");
        return -1;
    }
    /* the FMU's resources directory on sys.path (once) */
    PyObject *sys_path = PySys_GetObject("path"); /* borrowed */
    PyObject *res = PyUnicode_DecodeFSDefault(resources);
    if (res == NULL || sys_path == NULL || !PyList_Check(sys_path)) {
        Py_XDECREF(res);
        pyrt_log(c, fmi2Error, "fmi2Instantiate: no usable sys.path");
        PyErr_Clear();
        return -1;
    }
    int present = PySequence_Contains(sys_path, res);
    if (present == 0 && PyList_Insert(sys_path, 0, res) < 0) present = -1;
    if (present < 0) {
        Py_DECREF(res);
        log_exception(c, "fmi2Instantiate (sys.path)");
        return -1;
    }
    /* the module named in resources/slavemodule.txt */
    size_t rl = strlen(resources);
    char *path = malloc(rl + 64);
    if (path == NULL) {
        Py_DECREF(res);
        return -1;
    }
    snprintf(path, rl + 64, "%s/slavemodule.txt", resources);
    char *module_name = read_text(path, 4096);
    if (module_name == NULL) {
        pyrt_log(c, fmi2Error, "fmi2Instantiate: cannot read %s", path);
        free(path);
        Py_DECREF(res);
        return -1;
    }
    char *end = module_name + strlen(module_name);
    while (end > module_name && (end[-1] == '\n' || end[-1] == '\r' || end[-1] == ' ' ||
                                 end[-1] == '\t'))
        *--end = 0;
    free(path);
    PyObject *module = PyImport_ImportModule(module_name);
    if (module == NULL) {
        char what[512];
        snprintf(what, sizeof what, "fmi2Instantiate (import of %s)", module_name);
        log_exception(c, what);
        free(module_name);
        Py_DECREF(res);
        return -1;
    }
    c->cls = PyObject_GetAttrString(module, model);
    Py_DECREF(module);
    if (c->cls == NULL || !PyType_Check(c->cls)) {
        PyErr_Clear();
        pyrt_log(c, fmi2Error, "fmi2Instantiate: module %s has no class %s (the model "
                 "identifier)", module_name, model);
        free(module_name);
        Py_DECREF(res);
        return -1;
    }
    free(module_name);
    c->kwargs = Py_BuildValue("{s:s,s:O,s:O}", "instance_name", c->name, "resources", res,
                              "visible", visible ? Py_True : Py_False);
    Py_DECREF(res);
    if (c->kwargs == NULL) {
        log_exception(c, "fmi2Instantiate");
        return -1;
    }
    c->obj = create_object(c);
    if (c->obj == NULL) {
        log_exception(c, "fmi2Instantiate (constructor)");
        return -1;
    }
    flush_log(c);
    return 0;
}

/* The interpreter: started here with PyConfig unless the process already runs one. */
static int rt_init(const BiglidePyrtConfig *cfg, char *err, size_t errlen) {
    int rc = 0;
    pthread_mutex_lock(&init_lock);
    if (!Py_IsInitialized()) {
        PyConfig config;
        PyConfig_InitPythonConfig(&config);
        config.install_signal_handlers = 0; /* the host owns the signals */
        config.parse_argv = 0;
        PyStatus status = PyStatus_Ok();
        /* PYTHONHOME, when the user set it, wins (PyConfig reads it: use_environment) */
        const char *env_home = getenv("PYTHONHOME");
        if (cfg->home != NULL && cfg->home[0] != 0 && (env_home == NULL || env_home[0] == 0))
            status = PyConfig_SetBytesString(&config, &config.home, cfg->home);
        if (!PyStatus_Exception(status) && cfg->program != NULL && cfg->program[0] != 0)
            status = PyConfig_SetBytesString(&config, &config.program_name, cfg->program);
        if (!PyStatus_Exception(status)) status = Py_InitializeFromConfig(&config);
        PyConfig_Clear(&config);
        if (PyStatus_Exception(status)) {
            snprintf(err, errlen, "Py_InitializeFromConfig (home %s, program %s) failed: %s%s%s",
                     cfg->home ? cfg->home : "(default)", cfg->program ? cfg->program : "(default)",
                     status.func ? status.func : "", status.func ? ": " : "",
                     status.err_msg ? status.err_msg : "unknown error");
            rc = -1;
        } else {
            PyEval_SaveThread(); /* release the GIL; every call takes it with PyGILState_Ensure */
        }
    }
    pthread_mutex_unlock(&init_lock);
    return rc;
}

static fmi2Component rt_Instantiate(fmi2String instanceName, const char *resources,
                                    const char *identifier,
                                    const fmi2CallbackFunctions *functions, int visible,
                                    int loggingOn) {
    Instance *c = calloc(1, sizeof *c);
    if (c == NULL) return NULL;
    c->magic = INSTANCE_MAGIC;
    c->name = copy_string(instanceName ? instanceName : "");
    if (functions != NULL) {
        c->logger = functions->logger;
        c->env = functions->componentEnvironment;
    }
    c->logging_on = loggingOn ? 1 : 0;
    /* `visible` carries the front's FMI major version above bit 0: the FMI 3.0 front
     * (biglide_fmi3.c) passes visible | 3 << 1, the FMI 2.0 front 0 or 1 (version 2). */
    c->fmi_version = (visible >> 1) != 0 ? visible >> 1 : 2;
    visible &= 1;
    c->log_errors = 1;
    c->gen = 1;
    c->out[0].kind = &s_real;
    c->out[1].kind = &s_integer;
    if (c->name == NULL || !Py_IsInitialized()) {
        free_instance_memory(c);
        return NULL;
    }
    PyGILState_STATE gil = PyGILState_Ensure();
    int rc = instantiate_python(c, resources, identifier, visible);
    if (rc != 0) release_python(c);
    PyGILState_Release(gil);
    if (rc != 0) {
        free_instance_memory(c);
        return NULL;
    }
    return c;
}

static void rt_FreeInstance(fmi2Component component) {
    Instance *c = as_instance(component);
    if (c == NULL) return;
    if (Py_IsInitialized()) {
        PyGILState_STATE gil = PyGILState_Ensure();
        release_python(c);
        PyGILState_Release(gil);
    }
    free_instance_memory(c);
}

static fmi2Status rt_SetDebugLogging(fmi2Component component, fmi2Boolean loggingOn,
                                      size_t nCategories, const fmi2String categories[]) {
    Instance *c = as_instance(component);
    if (c == NULL) return fmi2Error;
    c->logging_on = loggingOn ? 1 : 0;
    free_categories(c);
    if (nCategories == 0 || categories == NULL) c->log_errors = loggingOn ? 1 : 0;
    for (size_t i = 0; categories != NULL && i < nCategories; i++)
        if (categories[i] != NULL && (strcmp(categories[i], "logAll") == 0 ||
                                      strcmp(categories[i], "logStatusError") == 0))
            c->log_errors = loggingOn ? 1 : 0;
    if (loggingOn && nCategories > 0 && categories != NULL) {
        c->categories = calloc(nCategories, sizeof *c->categories);
        if (c->categories == NULL) return fmi2Error;
        for (size_t i = 0; i < nCategories; i++) {
            c->categories[i] = copy_string(categories[i] ? categories[i] : "");
            if (c->categories[i] == NULL) {
                c->ncategories = i;
                free_categories(c);
                return fmi2Error;
            }
        }
        c->ncategories = nCategories;
    }
    return fmi2OK;
}

static fmi2Status rt_SetupExperiment(fmi2Component component, fmi2Boolean toleranceDefined,
                                      fmi2Real tolerance, fmi2Real startTime,
                                      fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    ENTER(component, c);
    c->last_successful_time = startTime;
    PyObject *t0 = PyFloat_FromDouble(startTime);
    PyObject *t1 = stopTimeDefined ? PyFloat_FromDouble(stopTime) : Py_NewRef(Py_None);
    PyObject *tol = toleranceDefined ? PyFloat_FromDouble(tolerance) : Py_NewRef(Py_None);
    PyObject *r = (t0 && t1 && tol) ? call_method(c, s_setup_experiment, t0, t1, tol, 3) : NULL;
    Py_XDECREF(t0);
    Py_XDECREF(t1);
    Py_XDECREF(tol);
    fmi2Status st = finish(c, r, "fmi2SetupExperiment");
    if (r != NULL) {
        st = worst(st, status_of(c, r, fmi2Error, "setup_experiment"));
        Py_DECREF(r);
    }
    LEAVE(st);
}

static fmi2Status simple_call(fmi2Component component, PyObject **name, const char *function,
                              const char *method) {
    ENTER(component, c);
    PyObject *r = call_method(c, *name, NULL, NULL, NULL, 0);
    fmi2Status st = finish(c, r, function);
    if (r != NULL) {
        st = worst(st, status_of(c, r, fmi2Error, method));
        Py_DECREF(r);
    }
    LEAVE(st);
}

static fmi2Status rt_EnterInitializationMode(fmi2Component c) {
    return simple_call(c, &s_enter_init, "fmi2EnterInitializationMode",
                       "enter_initialization_mode");
}

static fmi2Status rt_ExitInitializationMode(fmi2Component c) {
    return simple_call(c, &s_exit_init, "fmi2ExitInitializationMode",
                       "exit_initialization_mode");
}

static fmi2Status rt_Terminate(fmi2Component c) {
    return simple_call(c, &s_terminate, "fmi2Terminate", "terminate");
}

static fmi2Status rt_Reset(fmi2Component component) {
    ENTER(component, c);
    int has_reset = PyObject_HasAttr(c->obj, s_reset);
    if (has_reset) { /* the model's own reset */
        PyObject *r = call_method(c, s_reset, NULL, NULL, NULL, 0);
        fmi2Status st = finish(c, r, "fmi2Reset");
        if (r != NULL) {
            st = worst(st, status_of(c, r, fmi2Error, "reset"));
            Py_DECREF(r);
        }
        LEAVE(st);
    }
    /* otherwise, like pythonfmu: a new instance with the same constructor arguments */
    flush_log(c);
    PyObject *fresh = create_object(c);
    if (fresh == NULL) {
        log_exception(c, "fmi2Reset (constructor; the old instance is kept)");
        LEAVE(fmi2Error);
    }
    Py_SETREF(c->obj, fresh);
    Py_CLEAR(c->queue); /* the new object's own list */
    release_out_cache(&c->out[0]); /* the new object names its outputs again */
    release_out_cache(&c->out[1]);
    release_hot(c); /* the old object's methods */
    c->both = 0;
    flush_log(c);
    c->last_successful_time = 0.0;
    LEAVE(fmi2OK);
}

static fmi2Status rt_DoStep(fmi2Component component, fmi2Real currentCommunicationPoint,
                             fmi2Real communicationStepSize,
                             fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    (void)noSetFMUStatePriorToCurrentPoint;
    ENTER(component, c);
    PyObject *t = PyFloat_FromDouble(currentCommunicationPoint);
    PyObject *h = PyFloat_FromDouble(communicationStepSize);
    PyObject *r = (t && h) ? call_hot(c, HOT_DO_STEP, s_do_step, t, h, 2) : NULL;
    Py_XDECREF(t);
    Py_XDECREF(h);
    fmi2Status st = finish(c, r, "fmi2DoStep");
    if (r != NULL) {
        st = worst(st, status_of(c, r, fmi2Discard, "do_step"));
        Py_DECREF(r);
    }
    if (st <= fmi2Warning) c->last_successful_time = currentCommunicationPoint + communicationStepSize;
    LEAVE(st);
}

/* -- getters ------------------------------------------------------------------------------- */

/* Call get_<type>(vrs); returns the result as a PySequence_Fast of n items, or NULL with
 * *status set (the error logged). */
static PyObject *get_values(Instance *c, int which, PyObject *name, const fmi2ValueReference vr[],
                            size_t nvr, const char *function, fmi2Status *status) {
    PyObject *vrs = vr_tuple(&c->cache[which], vr, nvr);
    PyObject *r = vrs ? call_method(c, name, vrs, NULL, NULL, 1) : NULL;
    Py_XDECREF(vrs);
    *status = finish(c, r, function);
    if (r == NULL) return NULL;
    PyObject *seq = PySequence_Fast(r, "the getter did not return a sequence");
    Py_DECREF(r);
    if (seq == NULL) {
        log_exception(c, function);
        *status = fmi2Error;
        return NULL;
    }
    if ((size_t)PySequence_Fast_GET_SIZE(seq) != nvr) {
        pyrt_log(c, fmi2Error, "%s: the getter returned %zd values for %zu value references",
                 function, PySequence_Fast_GET_SIZE(seq), nvr);
        Py_DECREF(seq);
        *status = fmi2Error;
        return NULL;
    }
    return seq;
}

/* Ask the adapter which Real outputs it serves through the cache (once per object). */
static void out_cache_setup(Instance *c, OutCache *k) {
    k->state = -1;
    PyObject *t = PyObject_HasAttr(c->obj, s_native_outputs)
                      ? call_method(c, s_native_outputs, *k->kind, NULL, NULL, 1) : NULL;
    if (t == NULL || !PyTuple_Check(t) || PyTuple_GET_SIZE(t) == 0) {
        PyErr_Clear();
        Py_XDECREF(t);
        return;
    }
    size_t n = (size_t)PyTuple_GET_SIZE(t), nslot = 0;
    for (size_t i = 0; i < n; i++) {
        unsigned long v = PyLong_AsUnsignedLong(PyTuple_GET_ITEM(t, (Py_ssize_t)i));
        if (PyErr_Occurred() || v > 1000000ul) {
            PyErr_Clear();
            Py_DECREF(t);
            return;
        }
        if (v + 1 > nslot) nslot = v + 1;
    }
    k->slot = malloc(nslot * sizeof *k->slot);
    k->vals = malloc(n * sizeof *k->vals);
    if (k->slot == NULL || k->vals == NULL) {
        free(k->slot);
        free(k->vals);
        k->slot = NULL;
        k->vals = NULL;
        Py_DECREF(t);
        return;
    }
    for (size_t i = 0; i < nslot; i++) k->slot[i] = -1;
    for (size_t i = 0; i < n; i++)
        k->slot[PyLong_AsUnsignedLong(PyTuple_GET_ITEM(t, (Py_ssize_t)i))] = (int)i;
    k->tuple = t;
    k->n = n;
    k->nslot = nslot;
    k->state = 1;
}

/* Store the values r (a list, or anything else for none) in cache k for the current
 * generation; 0 on success, -1 if they are not usable (the per-call path answers then). */
static int out_cache_store(Instance *c, OutCache *k, PyObject *r) {
    if (r == NULL || r == Py_None || !PyList_Check(r) || (size_t)PyList_GET_SIZE(r) != k->n) return -1;
    for (size_t i = 0; i < k->n; i++) {
        PyObject *v = PyList_GET_ITEM(r, (Py_ssize_t)i);
        double d;
        int bad;
        if (k->kind == &s_real) {
            d = PyFloat_CheckExact(v) ? PyFloat_AS_DOUBLE(v) : PyFloat_AsDouble(v);
            bad = d == -1.0 && PyErr_Occurred();
        } else { /* an fmi2Integer: in int32, else not cached (the per-call path tells) */
            long l = PyLong_AsLong(v);
            bad = (l == -1 && PyErr_Occurred()) || l < INT32_MIN || l > INT32_MAX;
            d = (double)l;
        }
        if (bad) {
            PyErr_Clear();
            k->has_values = 0;
            return -1;
        }
        k->vals[i] = d;
    }
    k->filled = c->gen;
    k->has_values = 1;
    return 0;
}

static int out_cache_current(const Instance *c, const OutCache *k) {
    return k->has_values && k->filled == c->gen;
}

/* Fill the cache for the current generation; 0 on success, -1 if not possible now. When the
 * other cache is in use and stale too, both are filled in one call into Python
 * (``_native_output_rows(real_vrs, integer_vrs)``: a pair of what two calls of
 * ``_native_output_values`` would return), if the adapter has it. */
static int out_cache_fill(Instance *c, OutCache *k) {
    if (out_cache_current(c, k)) return 0;
    OutCache *other = k == &c->out[0] ? &c->out[1] : &c->out[0];
    if (other->state == 1 && !out_cache_current(c, other) && c->both >= 0) {
        if (c->both == 0) c->both = PyObject_HasAttr(c->obj, s_native_output_rows) ? 1 : -1;
        if (c->both == 1) {
            PyObject *r = call_hot(c, HOT_OUTPUT_ROWS, s_native_output_rows, c->out[0].tuple,
                                   c->out[1].tuple, 2);
            if (r != NULL && PyTuple_Check(r) && PyTuple_GET_SIZE(r) == 2) {
                out_cache_store(c, &c->out[0], PyTuple_GET_ITEM(r, 0));
                out_cache_store(c, &c->out[1], PyTuple_GET_ITEM(r, 1));
            }
            PyErr_Clear();
            Py_XDECREF(r);
            return out_cache_current(c, k) ? 0 : -1;
        }
    }
    PyObject *r = call_hot(c, HOT_OUTPUT_VALUES, s_native_output_values, *k->kind, k->tuple, 2);
    PyErr_Clear();
    int rc = out_cache_store(c, k, r);
    Py_XDECREF(r);
    return rc;
}

/* The outputs vr[0..nvr) of cache k, ready to copy: 1, or 0 if the per-call path must answer. */
static int out_cache_ready(Instance *c, OutCache *k, const fmi2ValueReference vr[], size_t nvr) {
    if (k->state == 0) out_cache_setup(c, k);
    if (k->state != 1 || nvr == 0) return 0;
    for (size_t i = 0; i < nvr; i++)
        if (vr[i] >= k->nslot || k->slot[vr[i]] < 0) return 0;
    return out_cache_fill(c, k) == 0;
}

static int out_cache_get(Instance *c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2Real value[]) {
    OutCache *k = &c->out[0];
    if (!out_cache_ready(c, k, vr, nvr)) return 0;
    for (size_t i = 0; i < nvr; i++) value[i] = k->vals[k->slot[vr[i]]];
    return 1;
}

static int out_cache_get_integer(Instance *c, const fmi2ValueReference vr[], size_t nvr,
                                 fmi2Integer value[]) {
    OutCache *k = &c->out[1];
    if (!out_cache_ready(c, k, vr, nvr)) return 0;
    for (size_t i = 0; i < nvr; i++) value[i] = (fmi2Integer)k->vals[k->slot[vr[i]]];
    return 1;
}

static fmi2Status rt_GetReal(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                              fmi2Real value[]) {
    ENTER_GET(component, c);
    if (out_cache_get(c, vr, nvr, value)) LEAVE(fmi2OK);
    fmi2Status st;
    PyObject *seq = get_values(c, C_GET_REAL, s_get_real, vr, nvr, "fmi2GetReal", &st);
    if (seq == NULL) LEAVE(st);
    PyObject **items = PySequence_Fast_ITEMS(seq);
    for (size_t i = 0; i < nvr; i++) {
        PyObject *v = items[i];
        double d = PyFloat_CheckExact(v) ? PyFloat_AS_DOUBLE(v) : PyFloat_AsDouble(v);
        if (d == -1.0 && PyErr_Occurred()) {
            log_exception(c, "fmi2GetReal (value conversion)");
            st = fmi2Error;
            break;
        }
        value[i] = d;
    }
    Py_DECREF(seq);
    LEAVE(st);
}

static fmi2Status rt_GetInteger(fmi2Component component, const fmi2ValueReference vr[],
                                 size_t nvr, fmi2Integer value[]) {
    ENTER_GET(component, c);
    if (out_cache_get_integer(c, vr, nvr, value)) LEAVE(fmi2OK);
    fmi2Status st;
    PyObject *seq = get_values(c, C_GET_INTEGER, s_get_integer, vr, nvr, "fmi2GetInteger", &st);
    if (seq == NULL) LEAVE(st);
    PyObject **items = PySequence_Fast_ITEMS(seq);
    for (size_t i = 0; i < nvr; i++) {
        long v = PyLong_AsLong(items[i]);
        if (v == -1 && PyErr_Occurred()) {
            log_exception(c, "fmi2GetInteger (value conversion)");
            st = fmi2Error;
            break;
        }
        value[i] = (fmi2Integer)v;
    }
    Py_DECREF(seq);
    LEAVE(st);
}

static fmi2Status rt_GetBoolean(fmi2Component component, const fmi2ValueReference vr[],
                                 size_t nvr, fmi2Boolean value[]) {
    ENTER_GET(component, c);
    fmi2Status st;
    PyObject *seq = get_values(c, C_GET_BOOLEAN, s_get_boolean, vr, nvr, "fmi2GetBoolean", &st);
    if (seq == NULL) LEAVE(st);
    PyObject **items = PySequence_Fast_ITEMS(seq);
    for (size_t i = 0; i < nvr; i++) {
        int v = PyObject_IsTrue(items[i]);
        if (v < 0) {
            log_exception(c, "fmi2GetBoolean (value conversion)");
            st = fmi2Error;
            break;
        }
        value[i] = v ? fmi2True : fmi2False;
    }
    Py_DECREF(seq);
    LEAVE(st);
}

static fmi2Status rt_GetString(fmi2Component component, const fmi2ValueReference vr[],
                                size_t nvr, fmi2String value[]) {
    ENTER_GET(component, c);
    fmi2Status st;
    PyObject *seq = get_values(c, C_GET_STRING, s_get_string, vr, nvr, "fmi2GetString", &st);
    if (seq == NULL) LEAVE(st);
    PyObject *keep = PyList_New((Py_ssize_t)nvr); /* the str objects own the UTF-8 buffers */
    if (keep == NULL) {
        Py_DECREF(seq);
        log_exception(c, "fmi2GetString");
        LEAVE(fmi2Error);
    }
    PyObject **items = PySequence_Fast_ITEMS(seq);
    for (size_t i = 0; i < nvr; i++) {
        PyObject *s = PyObject_Str(items[i]);
        const char *u = s ? PyUnicode_AsUTF8(s) : NULL;
        if (u == NULL) {
            Py_XDECREF(s);
            log_exception(c, "fmi2GetString (value conversion)");
            st = fmi2Error;
            break;
        }
        PyList_SET_ITEM(keep, (Py_ssize_t)i, s);
        value[i] = u;
    }
    Py_DECREF(seq);
    Py_XSETREF(c->strings, keep); /* valid until the next fmi2GetString of this instance */
    LEAVE(st);
}

/* -- setters ------------------------------------------------------------------------------- */

static fmi2Status set_values(Instance *c, int which, PyObject *name, const fmi2ValueReference vr[],
                             size_t nvr, PyObject *values, const char *function) {
    if (values == NULL) {
        log_exception(c, function);
        return fmi2Error;
    }
    PyObject *vrs = vr_tuple(&c->cache[which], vr, nvr);
    PyObject *r = vrs == NULL ? NULL
                  : which == C_SET_REAL ? call_hot(c, HOT_SET_REAL, name, vrs, values, 2)
                  : call_method(c, name, vrs, values, NULL, 2);
    Py_XDECREF(vrs);
    Py_DECREF(values);
    fmi2Status st = finish(c, r, function);
    if (r != NULL) {
        if (r != Py_None) st = worst(st, status_of(c, r, fmi2Error, function));
        Py_DECREF(r);
    }
    return st;
}

#define BUILD_VALUES(expr)                                                   \
    PyObject *vals = PyTuple_New((Py_ssize_t)nvr);                           \
    if (vals != NULL) {                                                      \
        for (size_t i = 0; i < nvr; i++) {                                   \
            PyObject *v_ = (expr);                                           \
            if (v_ == NULL) {                                                \
                Py_CLEAR(vals);                                              \
                break;                                                       \
            }                                                                \
            PyTuple_SET_ITEM(vals, (Py_ssize_t)i, v_);                       \
        }                                                                    \
    }

static fmi2Status rt_SetReal(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                              const fmi2Real value[]) {
    ENTER(component, c);
    BUILD_VALUES(PyFloat_FromDouble(value[i]));
    LEAVE(set_values(c, C_SET_REAL, s_set_real, vr, nvr, vals, "fmi2SetReal"));
}

static fmi2Status rt_SetInteger(fmi2Component component, const fmi2ValueReference vr[],
                                 size_t nvr, const fmi2Integer value[]) {
    ENTER(component, c);
    BUILD_VALUES(PyLong_FromLong(value[i]));
    LEAVE(set_values(c, C_SET_INTEGER, s_set_integer, vr, nvr, vals, "fmi2SetInteger"));
}

static fmi2Status rt_SetBoolean(fmi2Component component, const fmi2ValueReference vr[],
                                 size_t nvr, const fmi2Boolean value[]) {
    ENTER(component, c);
    BUILD_VALUES(PyBool_FromLong(value[i]));
    LEAVE(set_values(c, C_SET_BOOLEAN, s_set_boolean, vr, nvr, vals, "fmi2SetBoolean"));
}

static fmi2Status rt_SetString(fmi2Component component, const fmi2ValueReference vr[],
                                size_t nvr, const fmi2String value[]) {
    ENTER(component, c);
    BUILD_VALUES(PyUnicode_FromString(value[i] ? value[i] : ""));
    LEAVE(set_values(c, C_SET_STRING, s_set_string, vr, nvr, vals, "fmi2SetString"));
}

/* -- FMU state ----------------------------------------------------------------------------- */

static State *as_state(fmi2FMUstate s) {
    State *st = (State *)s;
    return (st != NULL && st->magic == STATE_MAGIC) ? st : NULL;
}

static fmi2Status rt_GetFMUstate(fmi2Component component, fmi2FMUstate *FMUstate) {
    if (FMUstate == NULL) return fmi2Error;
    ENTER(component, c);
    PyObject *r = call_method(c, s_get_state, NULL, NULL, NULL, 0);
    fmi2Status st = finish(c, r, "fmi2GetFMUstate");
    if (r == NULL) LEAVE(st);
    State *s = as_state(*FMUstate);
    if (s == NULL) {
        s = calloc(1, sizeof *s);
        if (s == NULL) {
            Py_DECREF(r);
            LEAVE(fmi2Error);
        }
        s->magic = STATE_MAGIC;
        *FMUstate = s;
    }
    Py_XSETREF(s->state, r);
    Py_CLEAR(s->bytes);
    LEAVE(fmi2OK);
}

static fmi2Status rt_SetFMUstate(fmi2Component component, fmi2FMUstate FMUstate) {
    ENTER(component, c);
    State *s = as_state(FMUstate);
    if (s == NULL) {
        pyrt_log(c, fmi2Error, "fmi2SetFMUstate: not a state of this FMU");
        LEAVE(fmi2Error);
    }
    PyObject *r = call_method(c, s_set_state, s->state, NULL, NULL, 1);
    fmi2Status st = finish(c, r, "fmi2SetFMUstate");
    if (r != NULL) {
        st = worst(st, status_of(c, r, fmi2Error, "_set_fmu_state"));
        Py_DECREF(r);
    }
    LEAVE(st);
}

static fmi2Status rt_FreeFMUstate(fmi2Component component, fmi2FMUstate *FMUstate) {
    if (FMUstate == NULL || *FMUstate == NULL) return fmi2OK;
    ENTER(component, c);
    (void)c;
    State *s = as_state(*FMUstate);
    if (s == NULL) LEAVE(fmi2Error);
    Py_CLEAR(s->state);
    Py_CLEAR(s->bytes);
    s->magic = 0;
    free(s);
    *FMUstate = NULL;
    LEAVE(fmi2OK);
}

/* The serialised state (cached in the state). Under the GIL; NULL after logging an error. */
static PyObject *state_bytes(Instance *c, State *s, const char *function) {
    if (s->bytes != NULL) return s->bytes;
    PyObject *r = call_method(c, s_state_to_bytes, s->state, NULL, NULL, 1);
    if (finish(c, r, function) != fmi2OK) return NULL;
    if (!PyBytes_Check(r)) {
        PyObject *b = PyBytes_FromObject(r);
        Py_DECREF(r);
        if (b == NULL) {
            log_exception(c, function);
            return NULL;
        }
        r = b;
    }
    s->bytes = r;
    return r;
}

static fmi2Status rt_SerializedFMUstateSize(fmi2Component component, fmi2FMUstate FMUstate,
                                             size_t *size) {
    ENTER(component, c);
    State *s = as_state(FMUstate);
    if (s == NULL || size == NULL) LEAVE(fmi2Error);
    PyObject *b = state_bytes(c, s, "fmi2SerializedFMUstateSize");
    if (b == NULL) LEAVE(fmi2Error);
    *size = (size_t)PyBytes_GET_SIZE(b);
    LEAVE(fmi2OK);
}

static fmi2Status rt_SerializeFMUstate(fmi2Component component, fmi2FMUstate FMUstate,
                                        fmi2Byte serializedState[], size_t size) {
    ENTER(component, c);
    State *s = as_state(FMUstate);
    if (s == NULL) LEAVE(fmi2Error);
    PyObject *b = state_bytes(c, s, "fmi2SerializeFMUstate");
    if (b == NULL) LEAVE(fmi2Error);
    size_t n = (size_t)PyBytes_GET_SIZE(b);
    if (size < n) {
        pyrt_log(c, fmi2Error, "fmi2SerializeFMUstate: buffer of %zu bytes for a state of %zu",
                 size, n);
        LEAVE(fmi2Error);
    }
    memcpy(serializedState, PyBytes_AS_STRING(b), n);
    LEAVE(fmi2OK);
}

static fmi2Status rt_DeSerializeFMUstate(fmi2Component component,
                                          const fmi2Byte serializedState[], size_t size,
                                          fmi2FMUstate *FMUstate) {
    if (FMUstate == NULL) return fmi2Error;
    ENTER(component, c);
    PyObject *b = PyBytes_FromStringAndSize(serializedState, (Py_ssize_t)size);
    PyObject *r = b ? call_method(c, s_state_from_bytes, b, NULL, NULL, 1) : NULL;
    fmi2Status st = finish(c, r, "fmi2DeSerializeFMUstate");
    if (r == NULL) {
        Py_XDECREF(b);
        LEAVE(st);
    }
    State *s = as_state(*FMUstate);
    if (s == NULL) {
        s = calloc(1, sizeof *s);
        if (s == NULL) {
            Py_DECREF(r);
            Py_DECREF(b);
            LEAVE(fmi2Error);
        }
        s->magic = STATE_MAGIC;
        *FMUstate = s;
    }
    Py_XSETREF(s->state, r);
    Py_XSETREF(s->bytes, b); /* the same bytes serialise it again */
    LEAVE(fmi2OK);
}

/* -- the table the loader uses ------------------------------------------------------------- */

static const BiglidePyrtApi api = {
    BIGLIDE_PYRT_API_VERSION, PY_MAJOR_VERSION, PY_MINOR_VERSION,
    rt_init, rt_Instantiate, rt_FreeInstance, rt_SetDebugLogging, rt_SetupExperiment,
    rt_EnterInitializationMode, rt_ExitInitializationMode, rt_Terminate, rt_Reset,
    rt_GetReal, rt_GetInteger, rt_GetBoolean, rt_GetString,
    rt_SetReal, rt_SetInteger, rt_SetBoolean, rt_SetString,
    rt_GetFMUstate, rt_SetFMUstate, rt_FreeFMUstate, rt_SerializedFMUstateSize,
    rt_SerializeFMUstate, rt_DeSerializeFMUstate, rt_DoStep,
};

EXPORT const BiglidePyrtApi *biglide_pyrt_api(void) { return &api; }
