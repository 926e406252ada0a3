/* Python for a native host (python_loader.h).
 *
 * pythonfmu's binary leaves the Python C-API undefined and takes it from the host process.
 * Before Python runs (Py_IsInitialized absent or false), shim_prepare_python loads the libpython
 * recorded at build time in resources/python-env.txt with RTLD_GLOBAL (numpy's extension modules
 * need its symbols in the global scope), and sets PYTHONHOME and PYTHONPATH to the build
 * interpreter's home and the build environment's site-packages for the interpreter's start;
 * shim_restore_environment puts them back. A process that runs Python already is left as it is.
 */
#define _GNU_SOURCE
#include "python_loader.h"

#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#define PATH_SIZE 4096

typedef struct {
    char libpython[PATH_SIZE];
    char home[PATH_SIZE];
    char stdlib[PATH_SIZE];
    char path[4 * PATH_SIZE]; /* site-packages folders, ':'-separated */
} python_env;

static int read_python_env(const char *file, python_env *env) {
    FILE *f = fopen(file, "r");
    char line[4 * PATH_SIZE + 64];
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
    }
    fclose(f);
    return 1;
}

/* Whether every ':'-separated folder in `path` exists; names the first missing one. */
static int folders_exist(const char *path, char *missing, size_t size) {
    char copy[4 * PATH_SIZE];
    snprintf(copy, sizeof copy, "%s", path);
    for (char *save = NULL, *part = strtok_r(copy, ":", &save); part; part = strtok_r(NULL, ":", &save)) {
        if (access(part, R_OK | X_OK) != 0) {
            snprintf(missing, size, "%s", part);
            return 0;
        }
    }
    return 1;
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

int shim_prepare_python(const char *resources_dir, char *why, size_t size) {
    int (*is_initialized)(void) = (int (*)(void))dlsym(RTLD_DEFAULT, "Py_IsInitialized");
    if (is_initialized != NULL && is_initialized()) return 1; /* a Python host: nothing to do */

    char file[PATH_SIZE + 64];
    python_env env;
    snprintf(file, sizeof file, "%s/python-env.txt", resources_dir);
    if (!read_python_env(file, &env)) {
        snprintf(why, size, "no Python is running in this process and %s cannot be read", file);
        return 0;
    }
    if (env.libpython[0] == '\0') {
        snprintf(why, size, "no Python is running in this process and the interpreter this FMU "
                            "was built with has no shared libpython (see resources/python-env.txt)");
        return 0;
    }
    if (is_initialized == NULL) {
        if (access(env.libpython, R_OK) != 0) {
            snprintf(why, size, "the Python this FMU was built with is missing: %s not found "
                                "(recorded in resources/python-env.txt)", env.libpython);
            return 0;
        }
        if (dlopen(env.libpython, RTLD_NOW | RTLD_GLOBAL) == NULL) {
            snprintf(why, size, "cannot load %s: %s", env.libpython, dlerror());
            return 0;
        }
    } else if (dlopen(env.libpython, RTLD_NOW | RTLD_GLOBAL | RTLD_NOLOAD) == NULL) {
        Dl_info info; /* a libpython is loaded but not started: it must be the recorded one */
        const char *loaded = dladdr((void *)is_initialized, &info) ? info.dli_fname : "another one";
        snprintf(why, size, "this process has loaded a libpython (%s) that is not %s, the one this "
                            "FMU was built with", loaded, env.libpython);
        return 0;
    }
    char stdlib_os[PATH_SIZE + 16];
    snprintf(stdlib_os, sizeof stdlib_os, "%s/os.py", env.stdlib);
    if (access(stdlib_os, R_OK) != 0) {
        snprintf(why, size, "the standard library of the Python this FMU was built with is "
                            "missing: %s not found (recorded in resources/python-env.txt)", stdlib_os);
        return 0;
    }
    char missing[PATH_SIZE];
    if (!folders_exist(env.path, missing, sizeof missing)) {
        snprintf(why, size, "the packages this FMU was built with are missing: folder %s not found "
                            "(recorded in resources/python-env.txt)", missing);
        return 0;
    }
    if (!set_variable(&saved[0], "PYTHONHOME", env.home, 0) ||
        !set_variable(&saved[1], "PYTHONPATH", env.path, 1)) {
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
