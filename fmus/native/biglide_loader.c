/*
 * biglide_loader.c - the loader, which the FMI 2.0 front (biglide_fmi2.c) and the FMI 3.0 front
 * (biglide_fmi3.c) share: finding a compatible CPython and starting it with the runtime
 * (biglide_pyrt.c), and reading the table of variables (docs/fmus.md). Written for this
 * project (biglide-cosim). No Python symbol: linked into each FMU's binary with its front.
 *
 * Finding Python, at the first instantiation of a process:
 *   - a process that already has an interpreter (a Python host) keeps it: its version must be
 *     one the FMU has a runtime for;
 *   - else $BIGLIDE_FMU_PYTHON (an interpreter executable or a libpython3.X.so; when set,
 *     nothing else is tried), the interpreter recorded at build time in
 *     resources/biglide_python.txt, then python3.X (each X the FMU has a runtime for) and
 *     python3 on PATH. A candidate must be a shared build (libpython), not free-threaded, and
 *     of a version the FMU has a runtime for.
 * Its libpython is loaded with global symbols (its extension modules need them), then the
 * runtime, which configures the interpreter with PyConfig (home = the installation's prefix).
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <pthread.h>
#include <spawn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include "biglide_loader.h"

extern char **environ;
/* ---------------------------------------------------------------------------------------- */
/* the variables of modelDescription.xml                                                      */



const char *declared_name(int d) {
    static const char *names[] = {"(none)", "Real", "Integer", "Boolean", "String", "Enumeration",
                                  "Float64", "Int32", "UInt32"};
    return (d >= 0 && d <= D_UINT32) ? names[d] : "?";
}

const char *type_name(int t) {
    static const char *names[] = {"(none)", "Real", "Integer", "Boolean", "String",
                                  "Enumeration"};
    return (t >= 0 && t <= T_ENUMERATION) ? names[t] : "?";
}

const char *causality_name(int c) {
    static const char *names[] = {"local", "parameter", "calculatedParameter", "input", "output",
                                  "independent"};
    return (c >= 0 && c <= C_INDEPENDENT) ? names[c] : "?";
}

char *copy_string(const char *s) {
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

void free_variables(Variables *t) {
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
    static const char *declared[] = {"", "Real", "Integer", "Boolean", "String", "Enumeration",
                                     "Float64", "Int32", "UInt32"};
    static const unsigned char runtime_type[] = {T_NONE, T_REAL, T_INTEGER, T_BOOLEAN, T_STRING,
                                                 T_ENUMERATION, T_REAL, T_INTEGER, T_INTEGER};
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
        int d = n == 6 ? code_of(type, declared, 9, D_NONE) : D_NONE;
        int ty = runtime_type[d];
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
        v->declared = (unsigned char)d;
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

char *read_file(const char *path, size_t max) {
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
char *uri_to_path(const char *uri) {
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
static int find_runtime(const char *resources, Message *m) {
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

int read_variables(const char *resources, Variables *t, char *err, size_t errlen) {
    size_t rl = strlen(resources);
    char *path = malloc(rl + 64);
    if (path == NULL) {
        snprintf(err, errlen, "out of memory");
        return -1;
    }
    snprintf(path, rl + 64, "%s/" VARIABLES_FILE, resources);
    char *text = read_file(path, 16u << 20);
    free(path);
    if (text == NULL) {
        snprintf(err, errlen, "cannot read the FMU's resources/" VARIABLES_FILE
                 " (in fmuResourceLocation)");
        return -1;
    }
    int rc = parse_variables(text, t, err, errlen);
    free(text);
    return rc;
}

const BiglidePyrtApi *ensure_runtime(const char *resources, const char **description, char *msg,
                                     size_t msglen) {
    Message m;
    m.len = 0;
    m.text[0] = 0;
    pthread_mutex_lock(&python_lock);
    int rc = find_runtime(resources, &m);
    pthread_mutex_unlock(&python_lock);
    if (rc != 0) {
        snprintf(msg, msglen, "%s", m.text);
        return NULL;
    }
    *description = runtime_description;
    return runtime;
}
