/*
 * biglide_fmi2.c - the FMI 2.0 co-simulation binary of the project's FMUs
 * (``binaries/linux64/<modelIdentifier>.so``). Written for this project (biglide-cosim).
 *
 * It has no link-time dependency on Python: any FMI importer can dlopen() it with nothing
 * preloaded. It does three things, and leaves everything that touches Python to the runtime
 * it loads (biglide_pyrt.c, compiled per CPython minor version as biglide_pyrt_cp3XY.so,
 * beside this library):
 *
 *  1. Finds a compatible CPython at the first fmi2Instantiate (docs/using-the-fmus.md):
 *       - the process's own interpreter when it has one (a Python host: fmpy, libcosimpy, our
 *         master), which must then be a version the FMU has a runtime for;
 *       - else, in this order: $BIGLIDE_FMU_PYTHON (an interpreter executable or a
 *         libpython3.X.so; when set, nothing else is tried), the interpreter recorded at build
 *         time in resources/biglide_python.txt, then python3.X (each X the FMU has a runtime
 *         for) and python3 on PATH. An interpreter must be a shared build (libpython), not
 *         free-threaded, and of a version the FMU has a runtime for.
 *     The chosen libpython is loaded with global symbols (its extension modules need them),
 *     then the runtime, whose interpreter is configured with PyConfig (home = the
 *     installation's prefix, so that the standard library is found in an ``env -i``
 *     environment). On failure fmi2Instantiate returns NULL after one message through the
 *     importer's logger that lists what was tried and how to fix it.
 *  2. Enforces the FMI 2.0 co-simulation state machine (the table in docs/fmus.md): a call in
 *     a state where the standard does not permit it returns fmi2Error with a logged message,
 *     as does a communication point that is not the previous one plus the previous step (but
 *     after fmi2SetFMUstate, where it must be the restored state's time), a non-positive step,
 *     a step past the stop time, and any fmi2Error puts the instance into the error state
 *     (fmi2SetFMUstate or fmi2Reset leave it).
 *  3. Checks value references against modelDescription.xml before Python sees them: unknown
 *     references, a getter or setter of the wrong type, and setting a variable the current
 *     state does not allow (outputs, fixed parameters after initialisation) return fmi2Error.
 *
 * Build (done by cosim/fmubuild.py):
 *     cc -shared -fPIC -O2 -fvisibility=hidden -DNDEBUG -pthread -Wl,-z,nodelete \
 *        -DBIGLIDE_MODEL_IDENTIFIER='"Model"' -o Model.so biglide_fmi2.c -ldl
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <math.h>
#include <pthread.h>
#include <spawn.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include "biglide_fmi2.h"
#include "biglide_pyrt.h"

extern char **environ;

#define EXPORT __attribute__((visibility("default")))
#define INSTANCE_MAGIC 0x42474c49u /* "BGLI" */
#define STATE_MAGIC 0x42474c53u    /* "BGLS" */
#define SERIAL_MAGIC "BGL2"        /* header of a serialised state: magic, state, time */
#define SERIAL_HEADER 16
#define PYTHON_ENV "BIGLIDE_FMU_PYTHON"
#define PYTHON_RECORD "biglide_python.txt"
#define MAX_VR 100000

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
/* the variables of modelDescription.xml                                                      */

enum { T_NONE, T_REAL, T_INTEGER, T_BOOLEAN, T_STRING, T_ENUMERATION };
enum { C_LOCAL, C_PARAMETER, C_CALCULATED_PARAMETER, C_INPUT, C_OUTPUT, C_INDEPENDENT };
enum { V_CONTINUOUS, V_CONSTANT, V_FIXED, V_TUNABLE, V_DISCRETE };
enum { I_NONE, I_EXACT, I_APPROX, I_CALCULATED };

typedef struct {
    unsigned char type, causality, variability, initial;
    char *name;
} Variable;

typedef struct {
    Variable *v; /* indexed by value reference, v[vr].type == T_NONE: no such variable */
    size_t n;
    int has_strings;
    char *guid;
} Variables;

static const char *type_name(int t) {
    static const char *names[] = {"(none)", "Real", "Integer", "Boolean", "String",
                                  "Enumeration"};
    return (t >= 0 && t <= T_ENUMERATION) ? names[t] : "?";
}

static const char *causality_name(int c) {
    static const char *names[] = {"local", "parameter", "calculatedParameter", "input", "output",
                                  "independent"};
    return (c >= 0 && c <= C_INDEPENDENT) ? names[c] : "?";
}

static char *copy_string(const char *s) {
    if (s == NULL) return NULL;
    size_t n = strlen(s) + 1;
    char *d = malloc(n);
    if (d != NULL) memcpy(d, s, n);
    return d;
}

static int code_of(const char *s, const char *const *names, int n, int fallback) {
    if (s == NULL) return fallback;
    for (int i = 0; i < n; i++)
        if (strcmp(s, names[i]) == 0) return i;
    return fallback;
}

static void free_variables(Variables *t) {
    for (size_t i = 0; i < t->n; i++) free(t->v[i].name);
    free(t->v);
    free(t->guid);
    memset(t, 0, sizeof *t);
}

/* Parse resources/biglide_variables.txt (written by the build from the modelDescription: the
 * standard does not promise an importer unzips modelDescription.xml): a line "guid GUID", then
 * one line "VR TYPE CAUSALITY VARIABILITY INITIAL NAME" per variable (INITIAL "-" if none).
 * 0, or -1 with a message in err. */
static int parse_variables(const char *text, Variables *t, char *err, size_t errlen) {
    static const char *types[] = {"", "Real", "Integer", "Boolean", "String", "Enumeration"};
    static const char *causalities[] = {"local", "parameter", "calculatedParameter", "input",
                                        "output", "independent"};
    static const char *variabilities[] = {"continuous", "constant", "fixed", "tunable",
                                          "discrete"};
    static const char *initials[] = {"-", "exact", "approx", "calculated"};
    memset(t, 0, sizeof *t);
    int lineno = 0;
    for (const char *line = text; line != NULL && *line;) {
        const char *nl = strchr(line, '\n');
        size_t len = nl ? (size_t)(nl - line) : strlen(line);
        lineno++;
        char buf[1024];
        if (len >= sizeof buf) len = sizeof buf - 1;
        memcpy(buf, line, len);
        buf[len] = 0;
        line = nl ? nl + 1 : NULL;
        if (buf[0] == 0 || buf[0] == '#') continue;
        if (strncmp(buf, "guid ", 5) == 0) {
            free(t->guid);
            t->guid = copy_string(buf + 5);
            continue;
        }
        unsigned long vr;
        char type[32], causality[32], variability[32], initial[32], name[512];
        int n = sscanf(buf, "%lu %31s %31s %31s %31s %511s", &vr, type, causality, variability,
                       initial, name);
        int ty = n == 6 ? code_of(type, types, 6, T_NONE) : T_NONE;
        if (n != 6 || ty == T_NONE || vr >= MAX_VR) {
            snprintf(err, errlen, "resources/biglide_variables.txt, line %d: unreadable (%.200s)",
                     lineno, buf);
            free_variables(t);
            return -1;
        }
        if (vr >= t->n) {
            size_t size = (size_t)vr + 1;
            Variable *v = realloc(t->v, size * sizeof *v);
            if (v == NULL) {
                snprintf(err, errlen, "out of memory");
                free_variables(t);
                return -1;
            }
            memset(v + t->n, 0, (size - t->n) * sizeof *v);
            t->v = v;
            t->n = size;
        }
        Variable *v = &t->v[vr];
        if (v->type != T_NONE) continue; /* an alias: the first declaration decides */
        v->type = (unsigned char)ty;
        v->causality = (unsigned char)code_of(causality, causalities, 6, C_LOCAL);
        v->variability = (unsigned char)code_of(variability, variabilities, 5, V_CONTINUOUS);
        v->initial = (unsigned char)code_of(initial, initials, 4, I_NONE);
        v->name = copy_string(name);
        if (ty == T_STRING) t->has_strings = 1;
    }
    return 0;
}

/* ---------------------------------------------------------------------------------------- */
/* files and paths                                                                            */

static char *read_file(const char *path, size_t max) {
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

static int is_file(const char *path) {
    struct stat st;
    return path != NULL && stat(path, &st) == 0 && S_ISREG(st.st_mode);
}

/* file:///a/b%20c -> /a/b c (file:/a, file://localhost/a and plain paths accepted). */
static char *uri_to_path(const char *uri) {
    if (uri == NULL) return NULL;
    const char *p = uri;
    if (strncmp(p, "file://localhost/", 17) == 0) p += 16;
    else if (strncmp(p, "file:///", 8) == 0) p += 7;
    else if (strncmp(p, "file:/", 6) == 0) p += 5;
    else if (strncmp(p, "file:", 5) == 0) return NULL; /* a remote host */
    else if (p[0] != '/') return NULL;
    size_t n = strlen(p);
    char *out = malloc(n + 1);
    if (out == NULL) return NULL;
    size_t j = 0;
    for (size_t i = 0; i < n; i++) {
        if (p[i] == '%' && i + 2 < n) {
            char hex[3] = {p[i + 1], p[i + 2], 0};
            char *end;
            long v = strtol(hex, &end, 16);
            if (*end == 0 && v > 0) {
                out[j++] = (char)v;
                i += 2;
                continue;
            }
        }
        out[j++] = p[i];
    }
    while (j > 1 && out[j - 1] == '/') j--;
    out[j] = 0;
    return out;
}

/* The directory of this library (binaries/linux64), from dladdr. */
static int own_directory(char *out, size_t n) {
    Dl_info info;
    if (dladdr((void *)&own_directory, &info) == 0 || info.dli_fname == NULL) return -1;
    char resolved[PATH_MAX];
    const char *path = realpath(info.dli_fname, resolved) ? resolved : info.dli_fname;
    const char *slash = strrchr(path, '/');
    if (slash == NULL) return -1;
    size_t len = (size_t)(slash - path);
    if (len + 1 > n) return -1;
    memcpy(out, path, len);
    out[len] = 0;
    return 0;
}

/* ---------------------------------------------------------------------------------------- */
/* finding and loading Python                                                                 */

typedef struct {
    char source[160];     /* how it was found, for messages */
    char executable[PATH_MAX];
    char prefix[PATH_MAX];
    char libpython[PATH_MAX];
    char version[32];
    int major, minor, shared, gil_disabled;
} Interpreter;

/* The process-wide result: the runtime, once loaded (never unloaded). */
static pthread_mutex_t python_lock = PTHREAD_MUTEX_INITIALIZER;
static const BiglidePyrtApi *runtime = NULL;
static char runtime_description[PATH_MAX + 256];

/* A growing message buffer. */
typedef struct {
    char text[8192];
    size_t len;
} Message;

static void say(Message *m, const char *fmt, ...) {
    if (m->len + 1 >= sizeof m->text) return;
    va_list ap;
    va_start(ap, fmt);
    int n = vsnprintf(m->text + m->len, sizeof m->text - m->len, fmt, ap);
    va_end(ap);
    if (n > 0) m->len += (size_t)n;
    if (m->len >= sizeof m->text) m->len = sizeof m->text - 1;
}

/* "key=value" lines (the build record, or what the query script prints) into it. */
static void parse_record(const char *text, Interpreter *it) {
    for (const char *line = text; line != NULL && *line; ) {
        const char *nl = strchr(line, '\n');
        size_t len = nl ? (size_t)(nl - line) : strlen(line);
        const char *eq = memchr(line, '=', len);
        if (eq != NULL) {
            size_t kl = (size_t)(eq - line), vl = len - kl - 1;
            char value[PATH_MAX];
            if (vl >= sizeof value) vl = sizeof value - 1;
            memcpy(value, eq + 1, vl);
            value[vl] = 0;
            if (vl > 0 && value[vl - 1] == '\r') value[vl - 1] = 0;
#define KEY(k) (kl == strlen(k) && strncmp(line, k, kl) == 0)
            if (KEY("executable")) snprintf(it->executable, sizeof it->executable, "%s", value);
            else if (KEY("prefix")) snprintf(it->prefix, sizeof it->prefix, "%s", value);
            else if (KEY("libpython")) snprintf(it->libpython, sizeof it->libpython, "%s", value);
            else if (KEY("version")) snprintf(it->version, sizeof it->version, "%s", value);
            else if (KEY("shared")) it->shared = atoi(value);
            else if (KEY("gil_disabled")) it->gil_disabled = atoi(value);
#undef KEY
        }
        line = nl ? nl + 1 : NULL;
    }
    if (sscanf(it->version, "%d.%d", &it->major, &it->minor) != 2) it->major = it->minor = -1;
}

/* What an interpreter says of itself (run as `exe -S -c SCRIPT`). */
static const char QUERY[] =
    "import os, sys, sysconfig\n"
    "v = sysconfig.get_config_var\n"
    "lib = ''\n"
    "dirs = [v('LIBDIR') or '', os.path.join(v('LIBDIR') or '', v('MULTIARCH') or ''), v('LIBPL') or '']\n"
    "for n in (v('INSTSONAME'), v('LDLIBRARY')):\n"
    "    if n and '.so' in n and not lib:\n"
    "        lib = next((os.path.join(d, n) for d in dirs if d and os.path.isfile(os.path.join(d, n))), '')\n"
    "print('version=%d.%d.%d' % sys.version_info[:3])\n"
    "print('executable=' + (getattr(sys, '_base_executable', '') or sys.executable))\n"
    "print('prefix=' + sys.base_prefix)\n"
    "print('libpython=' + lib)\n"
    "print('shared=%d' % int(v('Py_ENABLE_SHARED') or 0))\n"
    "print('gil_disabled=%d' % int(v('Py_GIL_DISABLED') or 0))\n";

/* Run `exe -S -c QUERY` (exe searched on PATH if it has no '/'); 0 and `it` filled, or -1. */
static int query_interpreter(const char *exe, Interpreter *it, char *why, size_t whylen) {
    int fd[2];
    if (pipe(fd) != 0) {
        snprintf(why, whylen, "pipe: %s", strerror(errno));
        return -1;
    }
    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    posix_spawn_file_actions_addclose(&actions, fd[0]);
    posix_spawn_file_actions_adddup2(&actions, fd[1], 1);
    posix_spawn_file_actions_addopen(&actions, 2, "/dev/null", O_WRONLY, 0);
    posix_spawn_file_actions_addopen(&actions, 0, "/dev/null", O_RDONLY, 0);
    char *argv[] = {(char *)exe, "-S", "-c", (char *)QUERY, NULL};
    pid_t pid;
    int rc = posix_spawnp(&pid, exe, &actions, NULL, argv, environ);
    posix_spawn_file_actions_destroy(&actions);
    close(fd[1]);
    if (rc != 0) {
        close(fd[0]);
        snprintf(why, whylen, "%s", rc == ENOENT ? "not found" : strerror(rc));
        return -1;
    }
    char out[8192];
    size_t len = 0;
    for (;;) {
        ssize_t n = read(fd[0], out + len, sizeof out - 1 - len);
        if (n > 0) len += (size_t)n;
        else if (n < 0 && errno == EINTR) continue;
        else break;
        if (len >= sizeof out - 1) break;
    }
    out[len] = 0;
    close(fd[0]);
    int status = 0;
    while (waitpid(pid, &status, 0) < 0 && errno == EINTR) {
    }
    if (!WIFEXITED(status) || WEXITSTATUS(status) != 0 || strstr(out, "version=") == NULL) {
        snprintf(why, whylen, "it did not run as a Python interpreter (exit status %d)",
                 WIFEXITED(status) ? WEXITSTATUS(status) : -1);
        return -1;
    }
    parse_record(out, it);
    return 0;
}

static int have_runtime(const char *bindir, int major, int minor, char *path, size_t n) {
    snprintf(path, n, "%s/biglide_pyrt_cp%d%d.so", bindir, major, minor);
    return is_file(path);
}

/* The runtimes beside this library, as "3.11, 3.12" (for messages). */
static void list_runtimes(const char *bindir, char *out, size_t n, int *minors, int *count) {
    out[0] = 0;
    *count = 0;
    for (int minor = 8; minor <= 40; minor++) {
        char path[PATH_MAX];
        if (have_runtime(bindir, 3, minor, path, sizeof path)) {
            size_t l = strlen(out);
            snprintf(out + l, n - l, "%s3.%d", l ? ", " : "", minor);
            minors[(*count)++] = minor;
        }
    }
    if (out[0] == 0) snprintf(out, n, "none");
}

/* Is `it` usable? 0, or -1 with the reason in why. */
static int check_interpreter(const Interpreter *it, const char *bindir, char *why, size_t whylen) {
    char path[PATH_MAX];
    if (it->major < 0) {
        snprintf(why, whylen, "no version");
        return -1;
    }
    if (it->gil_disabled) {
        snprintf(why, whylen, "CPython %s is a free-threaded build, which this FMU does not "
                 "support", it->version);
        return -1;
    }
    if (!have_runtime(bindir, it->major, it->minor, path, sizeof path)) {
        snprintf(why, whylen, "CPython %s: this FMU has no runtime for %d.%d", it->version,
                 it->major, it->minor);
        return -1;
    }
    if (it->libpython[0] == 0 || !is_file(it->libpython)) {
        snprintf(why, whylen, "CPython %s has no shared library%s%s%s", it->version,
                 it->libpython[0] ? " (" : " (not built with --enable-shared)",
                 it->libpython[0] ? it->libpython : "", it->libpython[0] ? " does not exist)" : "");
        return -1;
    }
    return 0;
}

/* An override that names a library: version from its name, prefix from its location. */
static int interpreter_from_library(const char *lib, Interpreter *it, char *why, size_t whylen) {
    const char *base = strrchr(lib, '/');
    base = base ? base + 1 : lib;
    int major, minor;
    char flags[8] = "";
    if (sscanf(base, "libpython%d.%d%7[a-z]", &major, &minor, flags) < 2) {
        snprintf(why, whylen, "%s is not named libpython3.X.so", lib);
        return -1;
    }
    if (!is_file(lib)) {
        snprintf(why, whylen, "%s does not exist", lib);
        return -1;
    }
    it->major = major;
    it->minor = minor;
    it->shared = 1;
    it->gil_disabled = strchr(flags, 't') != NULL;
    snprintf(it->version, sizeof it->version, "%d.%d", major, minor);
    snprintf(it->libpython, sizeof it->libpython, "%s", lib);
    /* <prefix>/lib/libpython3.X.so or <prefix>/lib/<multiarch>/libpython3.X.so */
    char dir[PATH_MAX];
    snprintf(dir, sizeof dir, "%s", lib);
    for (int up = 0; up < 3; up++) {
        char *slash = strrchr(dir, '/');
        if (slash == NULL) break;
        *slash = 0;
        char landmark[PATH_MAX + 64];
        snprintf(landmark, sizeof landmark, "%s/lib/python%d.%d/os.py", dir, major, minor);
        if (is_file(landmark)) {
            snprintf(it->prefix, sizeof it->prefix, "%s", dir);
            break;
        }
    }
    return 0;
}

/* dlopen the runtime for major.minor (libpython already in the process) and start Python. */
static int load_runtime(const char *bindir, int major, int minor, const Interpreter *it,
                        int in_process, char *why, size_t whylen) {
    char path[PATH_MAX];
    have_runtime(bindir, major, minor, path, sizeof path);
    void *h = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (h == NULL) {
        snprintf(why, whylen, "cannot load the runtime %s: %s", path, dlerror());
        return -1;
    }
    BiglidePyrtApiFunction get = (BiglidePyrtApiFunction)dlsym(h, "biglide_pyrt_api");
    const BiglidePyrtApi *api = get ? get() : NULL;
    if (api == NULL || api->api_version != BIGLIDE_PYRT_API_VERSION || api->py_major != major ||
        api->py_minor != minor) {
        snprintf(why, whylen, "the runtime %s does not match this FMU's binary", path);
        return -1;
    }
    BiglidePyrtConfig cfg = {it && it->prefix[0] ? it->prefix : NULL,
                             it && it->executable[0] ? it->executable : NULL};
    char err[1024] = "";
    if (api->init(&cfg, err, sizeof err) != 0) {
        snprintf(why, whylen, "the interpreter did not start: %s", err);
        return -1;
    }
    runtime = api;
    snprintf(runtime_description, sizeof runtime_description, "CPython %d.%d (%s), runtime %s",
             major, minor, in_process ? "the process's own interpreter" : it->libpython, path);
    return 0;
}

/* The process's own interpreter, if it has one: its version, or -1. */
static int process_python(int *major, int *minor, char *version, size_t n) {
    const char *(*get_version)(void) = (const char *(*)(void))dlsym(RTLD_DEFAULT, "Py_GetVersion");
    if (get_version == NULL) return -1;
    const char *v = get_version();
    snprintf(version, n, "%s", v ? v : "?");
    char *sp = strchr(version, ' ');
    if (sp) *sp = 0;
    if (v == NULL || sscanf(v, "%d.%d", major, minor) != 2) return -1;
    return 0;
}

/* Try one candidate: load its libpython globally, then the runtime. */
static int try_interpreter(Interpreter *it, const char *bindir, Message *m) {
    char why[PATH_MAX + 256];
    if (check_interpreter(it, bindir, why, sizeof why) != 0) {
        say(m, "\n  - %s: %s", it->source, why);
        return -1;
    }
    void *lib = dlopen(it->libpython, RTLD_NOW | RTLD_GLOBAL);
    if (lib == NULL) {
        say(m, "\n  - %s: cannot load %s: %s", it->source, it->libpython, dlerror());
        return -1;
    }
    if (load_runtime(bindir, it->major, it->minor, it, 0, why, sizeof why) != 0) {
        say(m, "\n  - %s (%s): %s", it->source, it->libpython, why);
        return -1;
    }
    return 0;
}

/* Make `runtime` usable; 0, or -1 with the whole story in m. Under python_lock. */
static int ensure_runtime(const char *resources, Message *m) {
    if (runtime != NULL) return 0;
    char bindir[PATH_MAX], why[PATH_MAX + 256], available[256];
    int minors[40], count;
    if (own_directory(bindir, sizeof bindir) != 0) {
        say(m, "cannot find the directory of this FMU's binary (dladdr)");
        return -1;
    }
    list_runtimes(bindir, available, sizeof available, minors, &count);
    Interpreter recorded;
    memset(&recorded, 0, sizeof recorded);
    char record_path[PATH_MAX + 64];
    snprintf(record_path, sizeof record_path, "%s/%s", resources, PYTHON_RECORD);
    char *record = read_file(record_path, 1 << 16);
    if (record != NULL) {
        parse_record(record, &recorded);
        free(record);
    }

    /* a Python host: its interpreter or nothing */
    int major, minor;
    char version[64];
    if (process_python(&major, &minor, version, sizeof version) == 0) {
        char path[PATH_MAX];
        if (!have_runtime(bindir, major, minor, path, sizeof path)) {
            say(m, "this process already runs CPython %s, and this FMU has runtimes for CPython "
                "%s only (a process can hold one interpreter). Run the FMU in a process with "
                "CPython %s or with no Python, or rebuild the FMU with this Python "
                "(cosim build)", version, available, available);
            return -1;
        }
        /* its installation (PyConfig.home) only matters if nobody has started it yet */
        const Interpreter *it = (recorded.major == major && recorded.minor == minor) ? &recorded
                                                                                     : NULL;
        if (load_runtime(bindir, major, minor, it, 1, why, sizeof why) != 0) {
            say(m, "the process's CPython %s: %s", version, why);
            return -1;
        }
        return 0;
    }

    say(m, "no compatible CPython found: this FMU needs a shared (libpython) CPython %s, not "
        "free-threaded. Tried:", available);
    const char *override = getenv(PYTHON_ENV);
    if (override != NULL && override[0] != 0) {
        Interpreter it;
        memset(&it, 0, sizeof it);
        snprintf(it.source, sizeof it.source, "$" PYTHON_ENV "=%.120s", override);
        int is_lib = strstr(override, "libpython") != NULL;
        int ok = is_lib ? interpreter_from_library(override, &it, why, sizeof why)
                        : query_interpreter(override, &it, why, sizeof why);
        if (ok != 0) say(m, "\n  - %s: %s", it.source, why);
        else if (try_interpreter(&it, bindir, m) == 0) return 0;
        say(m, "\nFix: point $" PYTHON_ENV " at a CPython %s executable or its libpython3.X.so, "
            "or unset it to let the FMU search (the build's interpreter, then PATH).", available);
        return -1;
    }
    say(m, "\n  - $" PYTHON_ENV ": not set");
    if (recorded.major >= 0 && recorded.version[0]) {
        snprintf(recorded.source, sizeof recorded.source, "the build's interpreter %.120s",
                 recorded.executable);
        if (try_interpreter(&recorded, bindir, m) == 0) return 0;
    } else {
        say(m, "\n  - the build's interpreter: no readable %s", record_path);
    }
    for (int i = 0; i <= count; i++) {
        char exe[32];
        if (i < count) snprintf(exe, sizeof exe, "python3.%d", minors[i]);
        else snprintf(exe, sizeof exe, "python3");
        Interpreter it;
        memset(&it, 0, sizeof it);
        snprintf(it.source, sizeof it.source, "%s on PATH", exe);
        if (query_interpreter(exe, &it, why, sizeof why) != 0) {
            say(m, "\n  - %s: %s", it.source, why);
            continue;
        }
        snprintf(it.source, sizeof it.source, "%s on PATH (%.100s)", exe, it.executable);
        if (try_interpreter(&it, bindir, m) == 0) return 0;
    }
    say(m, "\nFix: install CPython %s with its shared library (e.g. Debian's python3.X and "
        "libpython3.X packages) on PATH, or set $" PYTHON_ENV " to such an interpreter or its "
        "libpython3.X.so, or rebuild the FMU (cosim build) with a Python it can find.", available);
    return -1;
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
    size_t rl = strlen(resources);
    char *md_path = malloc(rl + 64);
    char *md = NULL;
    if (md_path != NULL) {
        snprintf(md_path, rl + 64, "%s/biglide_variables.txt", resources);
        md = read_file(md_path, 16u << 20);
    }
    char err[512] = "";
    if (md == NULL || parse_variables(md, &c->vars, err, sizeof err) != 0) {
        ilog(c, fmi2Error, "fmi2Instantiate: %s", md == NULL ? "cannot read the FMU's "
             "resources/biglide_variables.txt (in fmuResourceLocation)" : err);
        free(md);
        free(md_path);
        free(resources);
        free_instance_memory(c);
        return NULL;
    }
    free(md);
    free(md_path);
    if (fmuGUID != NULL && c->vars.guid != NULL && strcmp(fmuGUID, c->vars.guid) != 0) {
        ilog(c, fmi2Error, "fmi2Instantiate: GUID %s does not match the FMU's "
             "modelDescription.xml (%s)", fmuGUID, c->vars.guid);
        free(resources);
        free_instance_memory(c);
        return NULL;
    }

    Message m;
    m.len = 0;
    m.text[0] = 0;
    pthread_mutex_lock(&python_lock);
    int rc = ensure_runtime(resources, &m);
    pthread_mutex_unlock(&python_lock);
    if (rc != 0) {
        ilog(c, fmi2Error, "fmi2Instantiate: %s", m.text);
        free(resources);
        free_instance_memory(c);
        return NULL;
    }
    c->api = runtime;
    if (loggingOn)
        ilog(c, fmi2OK, "fmi2Instantiate: %s", runtime_description);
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
