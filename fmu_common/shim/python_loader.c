/* Python for a native host (python_loader.h).
 *
 * pythonfmu's binary leaves the Python C-API undefined and takes it from the host process.
 * Before Python runs (Py_IsInitialized absent or false), shim_prepare_python finds a Python of
 * the FMU's minor version with a shared libpython, its standard library and numpy, in this order:
 *
 *   1. HEARTLANDER_PYTHON (a prefix, a venv or a libpython file), when set the only one tried;
 *   2. the one resources/python-env.txt names: the build interpreter and environment, or, in a
 *      standalone FMU (`standalone=python3.X`), the prefix resources/python3.X it carries;
 *   3. one found on the machine: the venv named by VIRTUAL_ENV, /usr/local, /usr, pyenv's versions.
 *
 * A libpython already loaded but not started (LD_PRELOAD) is used when it is of that minor
 * version, with the home of the first candidate holding that very file (or the prefix it lies
 * in, with the recorded site-packages: a standalone FMU's numpy serves any build of 3.X).
 * The chosen libpython is loaded (or promoted) with RTLD_GLOBAL (numpy's extension modules need
 * its symbols in the global scope), PYTHONHOME set to its home and its site-packages (after
 * HEARTLANDER_SITE_PACKAGES) put first on PYTHONPATH for the interpreter's start;
 * shim_restore_environment puts them back. A process that runs Python already is left as it is.
 * When none serves, the message names each Python tried, why it did not, and the fixes.
 */
#define _GNU_SOURCE
#include "python_loader.h"

#include <dlfcn.h>
#include <glob.h>
#include <pwd.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#define PATH_SIZE 4096
#define LIST_SIZE (4 * PATH_SIZE)

/* What resources/python-env.txt says (keys absent there are empty). */
typedef struct {
    char libpython[PATH_SIZE];
    char home[PATH_SIZE];
    char stdlib[PATH_SIZE];
    char path[LIST_SIZE]; /* site-packages folders, ':'-separated */
    char version[64];     /* the build interpreter's, e.g. 3.11.7 */
    char standalone[64];  /* the carried prefix under resources/, e.g. python3.11 */
} python_env;

/* One Python that could serve: what is loaded and set for it. */
typedef struct {
    char libpython[PATH_SIZE];
    char home[PATH_SIZE];
    char stdlib[PATH_SIZE]; /* a folder holding os.py, or a zip of the standard library */
    char path[LIST_SIZE];
} candidate;

/* The search's state: the minor version wanted, the libpython loaded already (or ""), the
 * folders every candidate's path starts with, and what was tried so far (for the message). */
typedef struct {
    char minor[16];  /* "3.11" */
    char loaded[PATH_SIZE];
    char extra[LIST_SIZE]; /* HEARTLANDER_SITE_PACKAGES */
    char tried[6144];
} search;

static void append(char *buffer, size_t size, const char *format, ...) {
    size_t used = strlen(buffer);
    if (used + 1 >= size) return;
    va_list args;
    va_start(args, format);
    vsnprintf(buffer + used, size - used, format, args);
    va_end(args);
}

static int is_file(const char *path) {
    struct stat info;
    return stat(path, &info) == 0 && S_ISREG(info.st_mode);
}

static int is_folder(const char *path) {
    struct stat info;
    return stat(path, &info) == 0 && S_ISDIR(info.st_mode);
}

static int read_python_env(const char *file, python_env *env) {
    FILE *f = fopen(file, "r");
    char line[LIST_SIZE + 64];
    memset(env, 0, sizeof *env);
    if (f == NULL) return 0;
    while (fgets(line, sizeof line, f) != NULL) {
        line[strcspn(line, "\r\n")] = '\0';
        char *value = strchr(line, '=');
        if (line[0] == '#' || value == NULL) continue;
        *value++ = '\0';
        if (strcmp(line, "libpython") == 0) snprintf(env->libpython, PATH_SIZE, "%s", value);
        else if (strcmp(line, "home") == 0) snprintf(env->home, PATH_SIZE, "%s", value);
        else if (strcmp(line, "stdlib") == 0) snprintf(env->stdlib, PATH_SIZE, "%s", value);
        else if (strcmp(line, "path") == 0) snprintf(env->path, sizeof env->path, "%s", value);
        else if (strcmp(line, "version") == 0) snprintf(env->version, sizeof env->version, "%s", value);
        else if (strcmp(line, "standalone") == 0) snprintf(env->standalone, sizeof env->standalone, "%s", value);
    }
    fclose(f);
    return 1;
}

/* "3.11" from "3.11.7" (or from a libpython's name, libpython3.11.so.1.0); 0 when neither says. */
static int minor_version(const python_env *env, char *minor, size_t size) {
    const char *from = env->version;
    const char *name = strstr(env->libpython, "libpython");
    if (from[0] == '\0' && name != NULL) from = name + strlen("libpython");
    const char *dot = strchr(from, '.');
    if (dot == NULL || dot == from) return 0;
    size_t length = strspn(dot + 1, "0123456789");
    if (length == 0) return 0;
    snprintf(minor, size, "%.*s", (int)(dot + 1 + length - from), from);
    return 1;
}

/* The first ':'-separated folder of `path` holding numpy (into `where`); 0 when none does. */
static int numpy_in(const char *path, char *where, size_t size) {
    char copy[LIST_SIZE], init[PATH_SIZE + 32];
    snprintf(copy, sizeof copy, "%s", path);
    for (char *save = NULL, *part = strtok_r(copy, ":", &save); part; part = strtok_r(NULL, ":", &save)) {
        snprintf(init, sizeof init, "%s/numpy/__init__.py", part);
        if (is_file(init)) {
            snprintf(where, size, "%s", part);
            return 1;
        }
    }
    return 0;
}

/* The site-packages folders of a prefix that exist (Debian's dist-packages included). */
static void prefix_site_packages(const char *prefix, const char *minor, char *path, size_t size) {
    const char *patterns[] = {"%s/lib/python%s/site-packages", "%s/local/lib/python%s/dist-packages",
                              "%s/lib/python3/dist-packages"};
    char folder[PATH_SIZE];
    path[0] = '\0';
    for (size_t i = 0; i < sizeof patterns / sizeof patterns[0]; i++) {
        snprintf(folder, sizeof folder, patterns[i], prefix, minor);
        if (is_folder(folder)) append(path, size, "%s%s", path[0] ? ":" : "", folder);
    }
}

/* The libpython of a prefix, in lib/ or a multiarch folder under it; 0 when there is none. */
static int prefix_libpython(const char *prefix, const char *minor, char *libpython, size_t size) {
    char pattern[PATH_SIZE + 64];
    const char *layouts[] = {"%s/lib/libpython%s.so.1.0", "%s/lib/*/libpython%s.so.1.0", "%s/lib64/libpython%s.so.1.0"};
    for (size_t i = 0; i < sizeof layouts / sizeof layouts[0]; i++) {
        glob_t found;
        snprintf(pattern, sizeof pattern, layouts[i], prefix, minor);
        if (glob(pattern, 0, NULL, &found) == 0 && found.gl_pathc > 0) {
            snprintf(libpython, size, "%s", found.gl_pathv[0]);
            globfree(&found);
            return 1;
        }
        globfree(&found);
    }
    return 0;
}

/* A candidate from a prefix (an installation, not a venv): its libpython, stdlib, site-packages. */
static void from_prefix(const char *prefix, const char *minor, candidate *c) {
    memset(c, 0, sizeof *c);
    snprintf(c->home, sizeof c->home, "%s", prefix);
    snprintf(c->stdlib, sizeof c->stdlib, "%s/lib/python%s", prefix, minor);
    prefix_libpython(prefix, minor, c->libpython, sizeof c->libpython);
    prefix_site_packages(prefix, minor, c->path, sizeof c->path);
}

/* A venv's base prefix from its pyvenv.cfg ("home = <base>/bin"); 0 when `venv` is no venv. */
static int venv_base(const char *venv, char *base, size_t size) {
    char file[PATH_SIZE + 16], line[PATH_SIZE + 16];
    snprintf(file, sizeof file, "%s/pyvenv.cfg", venv);
    FILE *f = fopen(file, "r");
    if (f == NULL) return 0;
    int found = 0;
    while (!found && fgets(line, sizeof line, f) != NULL) {
        line[strcspn(line, "\r\n")] = '\0';
        char *value = strchr(line, '=');
        if (strncmp(line, "home", 4) != 0 || value == NULL || strspn(line + 4, " \t") != (size_t)(value - line - 4)) continue;
        value += strspn(value + 1, " \t") + 1;
        snprintf(base, size, "%s", value);
        char *slash = strrchr(base, '/');
        if (slash != NULL && strcmp(slash, "/bin") == 0) *slash = '\0';
        found = 1;
    }
    fclose(f);
    return found;
}

/* A candidate from a venv: its base interpreter with the venv's site-packages first. */
static int from_venv(const char *venv, const char *minor, candidate *c) {
    char base[PATH_SIZE], site[PATH_SIZE + 64];
    if (!venv_base(venv, base, sizeof base)) return 0;
    from_prefix(base, minor, c);
    snprintf(site, sizeof site, "%s/lib/python%s/site-packages", venv, minor);
    char rest[LIST_SIZE];
    snprintf(rest, sizeof rest, "%s", c->path);
    snprintf(c->path, sizeof c->path, "%s%s%s", site, rest[0] ? ":" : "", rest);
    return 1;
}

/* The prefix a libpython file belongs to: the nearest folder above it with lib/python3.X/os.py. */
static void from_libpython(const char *libpython, const char *minor, candidate *c) {
    char folder[PATH_SIZE], landmark[PATH_SIZE + 64];
    snprintf(folder, sizeof folder, "%s", libpython);
    for (int up = 0; up < 4; up++) {
        char *slash = strrchr(folder, '/');
        if (slash == NULL) break;
        *slash = '\0';
        snprintf(landmark, sizeof landmark, "%s/lib/python%s/os.py", folder, minor);
        if (is_file(landmark)) break;
    }
    from_prefix(folder, minor, c);
    snprintf(c->libpython, sizeof c->libpython, "%s", libpython);
}

/* HEARTLANDER_PYTHON: a libpython file, a venv or a prefix. */
static void from_setting(const char *value, const char *minor, candidate *c) {
    if (is_file(value)) from_libpython(value, minor, c);
    else if (!from_venv(value, minor, c)) from_prefix(value, minor, c);
}

/* The candidate resources/python-env.txt names. */
static void from_record(const python_env *env, const char *resources_dir, const char *minor, candidate *c) {
    memset(c, 0, sizeof *c);
    if (env->standalone[0] != '\0') {
        snprintf(c->home, sizeof c->home, "%s/%s", resources_dir, env->standalone);
        snprintf(c->libpython, sizeof c->libpython, "%s/lib/libpython%s.so.1.0", c->home, minor);
        snprintf(c->stdlib, sizeof c->stdlib, "%s/lib/python%c%s.zip", c->home, minor[0], strchr(minor, '.') + 1);
        snprintf(c->path, sizeof c->path, "%s/lib/python%s/site-packages", c->home, minor);
        return;
    }
    snprintf(c->libpython, sizeof c->libpython, "%s", env->libpython);
    snprintf(c->home, sizeof c->home, "%s", env->home);
    snprintf(c->stdlib, sizeof c->stdlib, "%s", env->stdlib);
    snprintf(c->path, sizeof c->path, "%s", env->path);
}

static int same_file(const char *a, const char *b) {
    struct stat x, y;
    return stat(a, &x) == 0 && stat(b, &y) == 0 && x.st_dev == y.st_dev && x.st_ino == y.st_ino;
}

/* Whether `c` can serve; else 0 with what it lacks appended to the search's list. */
static int usable(search *q, const char *label, candidate *c) {
    char landmark[PATH_SIZE + 16], where[PATH_SIZE], with_extra[2 * LIST_SIZE], problem[PATH_SIZE + 64] = "";
    snprintf(landmark, sizeof landmark, "%s/os.py", c->stdlib);
    snprintf(with_extra, sizeof with_extra, "%s%s%s", q->extra, q->extra[0] && c->path[0] ? ":" : "", c->path);
    if (c->libpython[0] == '\0') snprintf(problem, sizeof problem, "no shared libpython%s", q->minor);
    else if (!is_file(c->libpython)) snprintf(problem, sizeof problem, "%s not found", c->libpython);
    else if (q->loaded[0] != '\0' && !same_file(c->libpython, q->loaded))
        snprintf(problem, sizeof problem, "%s is not the libpython loaded already", c->libpython);
    else if (!is_file(landmark) && !is_file(c->stdlib))
        snprintf(problem, sizeof problem, "no standard library at %s", c->stdlib);
    else if (!numpy_in(with_extra, where, sizeof where))
        snprintf(problem, sizeof problem, "no numpy in %s", with_extra[0] ? with_extra : "its site-packages (it has none)");
    if (problem[0] == '\0') {
        snprintf(c->path, sizeof c->path, "%s", with_extra);
        return 1;
    }
    append(q->tried, sizeof q->tried, "%s%s: %s", q->tried[0] ? "; " : "", label, problem);
    return 0;
}

/* pyenv's versions of the minor version: under PYENV_ROOT, else ~/.pyenv (HOME, else the user's). */
static int from_pyenv(search *q, candidate *c) {
    const char *root = getenv("PYENV_ROOT");
    char pattern[PATH_SIZE + 64];
    if (root != NULL && root[0] != '\0') snprintf(pattern, sizeof pattern, "%s/versions/%s.*", root, q->minor);
    else {
        const char *home = getenv("HOME");
        struct passwd *user = (home == NULL || home[0] == '\0') ? getpwuid(getuid()) : NULL;
        if (user != NULL) home = user->pw_dir;
        snprintf(pattern, sizeof pattern, "%s/.pyenv/versions/%s.*", home ? home : "", q->minor);
    }
    glob_t found;
    int served = 0;
    if (glob(pattern, GLOB_ONLYDIR, NULL, &found) == 0) {
        for (size_t i = 0; !served && i < found.gl_pathc; i++) {
            from_prefix(found.gl_pathv[i], q->minor, c);
            served = usable(q, found.gl_pathv[i], c);
        }
    }
    globfree(&found);
    return served;
}

/* A Python found on the machine: the venv named by VIRTUAL_ENV, /usr/local, /usr, pyenv's. */
static int from_machine(search *q, candidate *c) {
    const char *venv = getenv("VIRTUAL_ENV");
    char label[PATH_SIZE + 64];
    if (venv != NULL && venv[0] != '\0' && from_venv(venv, q->minor, c)) {
        snprintf(label, sizeof label, "VIRTUAL_ENV=%s", venv);
        if (usable(q, label, c)) return 1;
    }
    const char *prefixes[] = {"/usr/local", "/usr"};
    for (size_t i = 0; i < sizeof prefixes / sizeof prefixes[0]; i++) {
        from_prefix(prefixes[i], q->minor, c);
        if (usable(q, prefixes[i], c)) return 1;
    }
    return from_pyenv(q, c);
}

/* The libpython loaded already, in the prefix it lies in, with the recorded site-packages too
 * (a standalone FMU's numpy serves any build of its minor version). */
static int from_loaded(search *q, const python_env *env, const char *resources_dir, candidate *c) {
    static candidate record;
    from_record(env, resources_dir, q->minor, &record);
    from_libpython(q->loaded, q->minor, c);
    append(c->path, sizeof c->path, "%s%s", c->path[0] && record.path[0] ? ":" : "", record.path);
    return usable(q, "the libpython loaded already", c);
}

/* The first Python that serves, in the order of the file's comment; 0 when none does. */
static int find_python(search *q, const python_env *env, const char *resources_dir, candidate *c) {
    const char *setting = getenv("HEARTLANDER_PYTHON");
    char label[PATH_SIZE + 64];
    if (setting != NULL && setting[0] != '\0') {
        from_setting(setting, q->minor, c);
        snprintf(label, sizeof label, "HEARTLANDER_PYTHON=%s", setting);
        return usable(q, label, c);
    }
    from_record(env, resources_dir, q->minor, c);
    snprintf(label, sizeof label, "%s (resources/python-env.txt)",
             env->standalone[0] ? "the Python this FMU carries" : "the Python this FMU was built with");
    if (usable(q, label, c) || from_machine(q, c)) return 1;
    return q->loaded[0] != '\0' && from_loaded(q, env, resources_dir, c);
}

/* A variable set for Python's start and what it was before: `value` is a heap copy of the old
 * value, whatever its length (NULL when it was unset). */
typedef struct {
    const char *name; /* NULL: nothing saved */
    char *value;
} saved_variable;

static saved_variable saved[2];

static int set_variable(saved_variable *slot, const char *name, const char *value, int prepend) {
    const char *old = getenv(name);
    size_t length = strlen(value) + (old ? strlen(old) : 0) + 2;
    char *joined = malloc(length);
    char *copy = old ? strdup(old) : NULL;
    if (joined == NULL || (old != NULL && copy == NULL)) {
        free(joined);
        free(copy);
        return 0;
    }
    if (prepend && old && *old) snprintf(joined, length, "%s:%s", value, old);
    else snprintf(joined, length, "%s", value);
    slot->name = name;
    slot->value = copy;
    int done = setenv(name, joined, 1) == 0;
    free(joined);
    return done;
}

void shim_restore_environment(void) {
    for (size_t i = 0; i < sizeof saved / sizeof saved[0]; i++) {
        if (saved[i].name == NULL) continue;
        if (saved[i].value != NULL) setenv(saved[i].name, saved[i].value, 1);
        else unsetenv(saved[i].name);
        free(saved[i].value);
        saved[i].name = NULL;
        saved[i].value = NULL;
    }
}

/* The libpython loaded but not started, checked to be of the FMU's minor version. */
static int loaded_libpython(void *symbol, search *q, char *why, size_t size) {
    Dl_info info;
    const char *(*version)(void) = (const char *(*)(void))dlsym(RTLD_DEFAULT, "Py_GetVersion");
    const char *file = dladdr(symbol, &info) && info.dli_fname ? info.dli_fname : "";
    const char *running = version != NULL ? version() : "";
    size_t length = strlen(q->minor);
    snprintf(q->loaded, sizeof q->loaded, "%s", file);
    if (strncmp(running, q->minor, length) == 0 && running[length] == '.') return 1;
    snprintf(why, size, "this process has loaded a libpython (%s, Python %.16s) that is not Python %s, "
                        "the version this FMU was built for: preload a libpython%s.so.1.0 or none",
             file[0] ? file : "of unknown file", running, q->minor, q->minor);
    return 0;
}

int shim_prepare_python(const char *resources_dir, char *why, size_t size) {
    int (*is_initialized)(void) = (int (*)(void))dlsym(RTLD_DEFAULT, "Py_IsInitialized");
    if (is_initialized != NULL && is_initialized()) return 1; /* a Python host: nothing to do */

    char file[PATH_SIZE + 64], resources[PATH_SIZE];
    static python_env env;
    static search q;
    static candidate c;
    memset(&q, 0, sizeof q);
    if (realpath(resources_dir, resources) == NULL) snprintf(resources, sizeof resources, "%s", resources_dir);
    snprintf(file, sizeof file, "%s/python-env.txt", resources);
    if (!read_python_env(file, &env)) {
        snprintf(why, size, "no Python is running in this process and %s cannot be read", file);
        return 0;
    }
    if (!minor_version(&env, q.minor, sizeof q.minor)) {
        snprintf(why, size, "no Python is running in this process and %s names no Python version", file);
        return 0;
    }
    const char *extra = getenv("HEARTLANDER_SITE_PACKAGES");
    snprintf(q.extra, sizeof q.extra, "%s", extra ? extra : "");
    if (is_initialized != NULL && !loaded_libpython((void *)is_initialized, &q, why, size)) return 0;
    if (!find_python(&q, &env, resources, &c)) {
        snprintf(why, size, "no Python %s with numpy found for this FMU; tried %s. To fix: "
                            "eval \"$(heartlander host-env)\" in a Python %s environment with numpy, or set "
                            "HEARTLANDER_PYTHON=<prefix, venv or libpython> (and HEARTLANDER_SITE_PACKAGES=<folder "
                            "with numpy>), or build with heartlander build --standalone",
                 q.minor, q.tried, q.minor);
        return 0;
    }
    int flags = RTLD_NOW | RTLD_GLOBAL | (q.loaded[0] ? RTLD_NOLOAD : 0);
    if (dlopen(q.loaded[0] ? q.loaded : c.libpython, flags) == NULL) {
        snprintf(why, size, "cannot load %s: %s", c.libpython, dlerror());
        return 0;
    }
    if (!set_variable(&saved[0], "PYTHONHOME", c.home, 0) ||
        !set_variable(&saved[1], "PYTHONPATH", c.path, 1)) {
        shim_restore_environment();
        snprintf(why, size, "out of memory setting PYTHONHOME and PYTHONPATH");
        return 0;
    }
    return 1;
}

int shim_python_api(python_api *api) {
    void **slots = (void **)api;
    static const char *names[] = {"PyGILState_Ensure", "PyGILState_Release", "PyObject_Type",
                                  "PyType_GetFlags", "Py_DecRef", "PyDict_GetItemString",
                                  "PyUnicode_AsUTF8", "PyObject_IsTrue", "PyErr_Clear",
                                  "PyImport_ImportModule", "PyObject_GetAttrString",
                                  "PyObject_CallFunctionObjArgs", "PyArg_ParseTuple"};
    for (size_t i = 0; i < sizeof names / sizeof names[0]; i++) {
        slots[i] = dlsym(RTLD_DEFAULT, names[i]);
        if (slots[i] == NULL) return 0;
    }
    return 1;
}
