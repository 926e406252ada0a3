/* What the FMU shims (fmi2_shim.c, fmi3_shim.c, also through shim_tracking.h) and the container
 * guard (orchestration/cosim/container_guard.c) do alike, model-free and for either FMI version:
 * the phase a call may run in, a freed instance's tombstone, the time a step starts at, the
 * life-cycle transitions, and the table and loading of the binary behind them. Included after
 * shim_life_cycle.h (enum phase, PHASE_NAMES[]).
 */
#ifndef SHIM_CALL_CHECKS_H
#define SHIM_CALL_CHECKS_H

#include <dlfcn.h>
#include <math.h>
#include <pthread.h>
#include <stdio.h>

/* How far currentCommunicationPoint may be from the end of the last step, relative to the larger
 * of that time and the step: hosts compute it as k * h, or in integer nanoseconds. */
#define TIME_TOLERANCE 1e-9

static int near(double t, double expected, double h) {
    return fabs(t - expected) <= TIME_TOLERANCE * fmax(fabs(expected), fabs(h));
}

/* A call on a freed instance, refused: the instance is a tombstone (its name and a flag kept for
 * the life of the process), and the host's callbacks may be gone with it, so this goes to stderr. */
static void say_freed(const char *name, const char *function, const char *free_call) {
    fprintf(stderr, "%s: %s: refused: the instance was freed (%s)\n", name, function, free_call);
}

/* Why a call allowed in the phases `allowed` (a bit per phase) may not run in `phase`, written
 * into `why`; NULL when it may. After Fatal only `free_call` is; `version` is "FMI 2.0" or "3.0". */
static const char *phase_refusal(enum phase phase, unsigned allowed, const char *free_call, const char *version,
                                 char *why, size_t size) {
    if (phase == FATAL) {
        snprintf(why, size, "the instance failed fatally earlier; only %s is allowed", free_call);
    } else if (!(allowed & (1u << phase))) {
        snprintf(why, size, "not allowed while the instance is %s (%s life cycle); the instance is unchanged",
                 PHASE_NAMES[phase], version);
    } else {
        return NULL;
    }
    return why;
}

/* The calls of the binary behind: inner.<name> for each of INNER_FUNCTIONS' names, of the type
 * PREFIX<name>TYPE (PREFIX fmi2 or fmi3), taken once (inner_loaded) under load_lock. */
#define INNER_API(PREFIX)                                                                      \
    typedef struct {                                                                           \
        INNER_FUNCTIONS(INNER_FIELD_##PREFIX)                                                  \
    } inner_api;                                                                               \
    static inner_api inner;                                                                    \
    static int inner_loaded = 0;                                                               \
    static pthread_mutex_t load_lock = PTHREAD_MUTEX_INITIALIZER
#define INNER_FIELD_fmi2(name) fmi2##name##TYPE *name;
#define INNER_FIELD_fmi3(name) fmi3##name##TYPE *name;

/* A life-cycle call PREFIX<Name>(instance) (PREFIX fmi2 or fmi3; fmi2Component and fmi3Instance
 * are both void *) on an INSTANCE with phase and time_known: runs in the phases `allowed` and on
 * success moves the instance to phase `next`. The includer gives check_phase(instance, allowed,
 * function) and track(instance, status) in its version's statuses. */
#define TRANSITION_CALL(PREFIX, INSTANCE, Name, allowed, next) TRANSITION_CALL_(PREFIX, INSTANCE, Name, allowed, next)
#define TRANSITION_CALL_(PREFIX, INSTANCE, Name, allowed, next)                                  \
    PREFIX##Status PREFIX##Name(void *instance) {                                                \
        INSTANCE *s = instance;                                                                  \
        if (check_phase(s, allowed, #PREFIX #Name) != PREFIX##OK) return PREFIX##Error;          \
        PREFIX##Status status = track(s, inner.Name(s->inner));                                  \
        if (status <= PREFIX##Warning) {                                                         \
            s->phase = next;                                                                     \
            if (next == INSTANTIATED) s->time_known = 0; /* a reset: the start time comes anew */ \
        }                                                                                        \
        return status;                                                                           \
    }

/* A library's finalizer, which the FMU shims call at exit themselves (shim_tracking.h). */
typedef void (*shim_finalizer)(void);

/* The binary behind, loaded; NULL with why (`what` names it in the message). */
static void *open_inner(const char *file, const char *what, char *why, size_t size) {
    void *handle = dlopen(file, RTLD_NOW | RTLD_LOCAL);
    if (handle == NULL) snprintf(why, size, "cannot load %s: %s", what, dlerror());
    return handle;
}

/* In a loader that gives 0 on failure, with `handle`, `file`, `why` and `size` in scope:
 * INNER_FUNCTIONS(RESOLVE_FMI2) takes each inner.<name> from `handle` as the symbol fmi2<name>
 * (RESOLVE_FMI3: fmi3<name>); a missing one is said in `why`. */
#define RESOLVE_FMI2(name) RESOLVE_ONE(fmi2, name)
#define RESOLVE_FMI3(name) RESOLVE_ONE(fmi3, name)
#define RESOLVE_ONE(PREFIX, name)                                                              \
    inner.name = (PREFIX##name##TYPE *)dlsym(handle, #PREFIX #name);                           \
    if (inner.name == NULL) {                                                                  \
        snprintf(why, size, "%s has no " #PREFIX #name, file);                                \
        return 0;                                                                              \
    }

#endif
