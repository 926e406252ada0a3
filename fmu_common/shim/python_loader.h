/* Python for a native host: what the FMI 2.0 and FMI 3.0 shims call before pythonfmu's binary
 * runs, and the Python C-API they use once it does (python_loader.c). Independent of the FMI
 * version; the callers serialize calls to shim_prepare_python/shim_restore_environment. */
#ifndef SHIM_PYTHON_LOADER_H
#define SHIM_PYTHON_LOADER_H

#include <stddef.h>

/* Makes Python loadable for pythonfmu's binary, from the FMU's resources folder (holding
 * python-env.txt). Returns 1 when ready, else 0 with `error` naming what is missing. When
 * Python will start in this process, the environment variables set for its start are saved, to
 * be put back by shim_restore_environment once it runs. */
int shim_prepare_python(const char *resources_dir, char *error, size_t error_size);

/* Puts back the environment variables shim_prepare_python set (nothing when it set none). */
void shim_restore_environment(void);

/* The part of the Python C-API the shims call, looked up in the process. */
typedef void *py_object;
typedef struct {
    int (*gil_ensure)(void);
    void (*gil_release)(int);
    py_object (*type_of)(py_object);
    unsigned long (*type_flags)(py_object);
    void (*decref)(py_object);
    py_object (*dict_item)(py_object, const char *);
    const char *(*utf8)(py_object);
    int (*is_true)(py_object);
    void (*clear_error)(void);
    py_object (*import)(const char *);
    py_object (*attribute)(py_object, const char *);
    py_object (*call)(py_object, ...);
    int (*parse)(py_object, const char *, ...);
} python_api;

/* Fills `api` from the process; 0 when Python is not loaded (or lacks one of them). */
int shim_python_api(python_api *api);

#endif
