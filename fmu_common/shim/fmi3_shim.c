/* FMI 3.0 co-simulation shim in front of pythonfmu3's binary.
 *
 * `heartlander build --fmi 3` compiles this file into binaries/x86_64-linux/<modelIdentifier>.so
 * and keeps pythonfmu3's binary beside it (SHIM_INNER_LIBRARY), loaded with dlopen; every FMI
 * function goes through here. As the FMI 2.0 shim (fmi2_shim.c) it adds:
 *
 * 1. Python for native hosts: python_loader.c, before pythonfmu3's binary runs.
 * 2. The arguments of fmi3InstantiateCoSimulation checked (a NULL name or token, a token not
 *    this FMU's, event mode asked for, a resource path that names no folder: a logged error and
 *    NULL); the resource path given to pythonfmu3 as resource_uri.c makes it.
 * 3. The FMU state calls as FMI 3.0 says: states wrapped and tracked per instance (free sets the
 *    pointer to NULL, NULL or unknown states are refused, a get into an existing state replaces
 *    it), a refused state reaches the host as fmi3Error (slave_state.c).
 * 4. The life cycle (the slaves' phases, shim_life_cycle.h; fmi3EnterInitializationMode takes
 *    the start time as fmi2SetupExperiment does), the fixed parameters after initialization,
 *    and the time of each step (finite, the end of the last one within TIME_TOLERANCE).
 * 5. No abort at exit: see finalize_inner.
 *
 * The calls that only check the phase (and their value arguments) and forward are written at
 * build time from the FMI 3.0 headers (fmu_common/shim/fmi3.py: shim_forward3.h,
 * shim_forward3_calls.h); the model's token, identifier and fixed variables come from
 * shim_model.h.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <fcntl.h>
#include <link.h>
#include <math.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "fmi3Functions.h"
#include "python_loader.h"
#include "resource_uri.h"
#include "slave_state.h"

typedef struct {
    const char *type; /* the FMI 3.0 setter's type: "Float64", "Int32", "UInt64", "Boolean", ... */
    fmi3ValueReference vr;
    const char *name;
} shim_variable;

#include "shim_model.h" /* SHIM_MODEL_IDENTIFIER, SHIM_GUID, SHIM_INNER_LIBRARY, SHIM_LIFE_CYCLE_MODULE, SHIM_FIXED[] */
#include "shim_life_cycle.h" /* enum phase, PHASE_NAMES[], ALLOWED_<call> */
#include "shim_forward3.h" /* INNER_FUNCTIONS(X): the calls taken from pythonfmu3's binary */

#define MESSAGE_SIZE 8192
#define TIME_TOLERANCE 1e-9 /* as in fmi2_shim.c */
#define PATH_SIZE 4096

/* --- pythonfmu3's binary -------------------------------------------------------------------- */

typedef struct {
#define X(name) fmi3##name##TYPE *name;
    INNER_FUNCTIONS(X) /* shim_forward3.h */
#undef X
} inner_api;

static inner_api inner;
static int inner_loaded = 0;
static pthread_mutex_t load_lock = PTHREAD_MUTEX_INITIALIZER;

/* pythonfmu3's binary keeps its Python state (PyState, whose thread starts and ends the
 * interpreter) in a static shared_ptr and releases it again from a library destructor
 * (finalizePythonInterpreter, exported): at exit() the static is destroyed first, by an exit
 * handler, and the destructor then assigns to the destroyed shared_ptr, releasing its control
 * block twice (the process aborts, "free(): double free detected" or a corrupted heap). The shim
 * calls the finalizer itself from an exit handler registered after the binary's static
 * constructor, hence run before its destructor: the static is then empty, and both later
 * releases do nothing. The shim pins itself so that its handler runs at exit only. */
static void (*inner_finalizer)(void) = NULL;

static void finalize_inner(void) {
    void (*finalizer)(void) = inner_finalizer;
    inner_finalizer = NULL;
    if (finalizer != NULL) finalizer();
}

static void arrange_finalizer(void *handle) {
    Dl_info self;
    void (*finalizer)(void) = (void (*)(void))dlsym(handle, "finalizePythonInterpreter");
    if (finalizer == NULL || !dladdr((void *)&finalize_inner, &self) ||
        dlopen(self.dli_fname, RTLD_NOW | RTLD_NOLOAD | RTLD_NODELETE) == NULL) return;
    inner_finalizer = finalizer;
    atexit(finalize_inner);
}

/* --- instances and states ------------------------------------------------------------------ */

typedef struct shim_state {
    struct shim_state *next;
    fmi3FMUState inner;
} shim_state;

typedef struct {
    fmi3Instance inner;
    fmi3InstanceEnvironment environment; /* the host's */
    fmi3LogMessageCallback log;          /* the host's, or NULL: messages go to stderr */
    char *name;
    enum phase phase;
    shim_state *states;
    double time, after_discard;
    int time_known, discarded;
    int freed;
    int resources_fd; /* the folder pythonfmu3's resource location goes through, or -1 */
} shim_instance;

static void pass_message(fmi3LogMessageCallback log, fmi3InstanceEnvironment environment, const char *name,
                         fmi3Status status, const char *category, const char *text) {
    if (log != NULL) log(environment, status, category ? category : "", text ? text : "");
    else fprintf(stderr, "%s: %s\n", name ? name : SHIM_MODEL_IDENTIFIER, text ? text : "");
}

static void log_to(fmi3LogMessageCallback log, fmi3InstanceEnvironment environment, const char *name,
                   fmi3Status status, const char *format, ...) {
    char message[MESSAGE_SIZE];
    va_list args;
    va_start(args, format);
    vsnprintf(message, sizeof message, format, args);
    va_end(args);
    pass_message(log, environment, name, status, status >= fmi3Error ? "logStatusError" : "logStatusWarning",
                 message);
}

#define LOG_ERROR(s, ...) log_to((s)->log, (s)->environment, (s)->name, fmi3Error, __VA_ARGS__)

/* The logger pythonfmu3 calls: its environment is our instance. FMI 3.0 messages are plain text. */
static void inner_logger(fmi3InstanceEnvironment environment, fmi3Status status, fmi3String category,
                         fmi3String message) {
    const shim_instance *s = environment;
    if (s != NULL) pass_message(s->log, s->environment, s->name, status, category, message);
}

static fmi3Status track(shim_instance *s, fmi3Status status) {
    if (status == fmi3Fatal) s->phase = FATAL;
    return status;
}

static int freed(const shim_instance *s, const char *function) {
    if (!s->freed) return 0;
    fprintf(stderr, "%s: %s: refused: the instance was freed (fmi3FreeInstance)\n", s->name, function);
    return 1;
}

static fmi3Status check_phase(shim_instance *s, unsigned allowed, const char *function) {
    if (s == NULL || freed(s, function)) return fmi3Error;
    if (s->phase == FATAL) {
        LOG_ERROR(s, "%s: refused: the instance failed fatally earlier; only fmi3FreeInstance is allowed",
                  function);
        return fmi3Error;
    }
    if (allowed & (1u << s->phase)) return fmi3OK;
    LOG_ERROR(s, "%s: refused: not allowed while the instance is %s (FMI 3.0 life cycle); the instance is "
                 "unchanged", function, PHASE_NAMES[s->phase]);
    return fmi3Error;
}

static void restored_life_cycle(shim_instance *s, fmi3FMUState state) {
    int phase = -1;
    double time = 0.0;
    if (!shim_saved_life_cycle(state, SHIM_LIFE_CYCLE_MODULE, &phase, &time) || phase >= FATAL) return;
    s->phase = (enum phase)phase;
    s->time = time;
    s->time_known = 1;
    s->discarded = 0;
}

/* --- loading ---------------------------------------------------------------------------------- */

static int own_folder(char *folder, size_t size) {
    Dl_info info;
    if (!dladdr((void *)&own_folder, &info) || info.dli_fname == NULL) return 0;
    snprintf(folder, size, "%s", info.dli_fname);
    char *slash = strrchr(folder, '/');
    if (slash == NULL) snprintf(folder, size, ".");
    else *slash = '\0';
    return 1;
}

static int load_inner(const char *folder, char *why, size_t size) {
    char file[PATH_SIZE + 256];
    snprintf(file, sizeof file, "%s/%s", folder, SHIM_INNER_LIBRARY);
    void *handle = dlopen(file, RTLD_NOW | RTLD_LOCAL);
    if (handle == NULL) {
        snprintf(why, size, "cannot load pythonfmu3's binary: %s", dlerror());
        return 0;
    }
#define X(name)                                                                               \
    inner.name = (fmi3##name##TYPE *)dlsym(handle, "fmi3" #name);                              \
    if (inner.name == NULL) {                                                                  \
        snprintf(why, size, "%s has no fmi3" #name, file);                                    \
        return 0;                                                                              \
    }
    INNER_FUNCTIONS(X)
#undef X
    inner_loaded = 1;
    arrange_finalizer(handle);
    return 1;
}

/* --- instantiation --------------------------------------------------------------------------- */

const char *fmi3GetVersion(void) { return fmi3Version; }

static const char *bad_argument(fmi3String instanceName, fmi3String token, fmi3Boolean eventModeUsed) {
    if (instanceName == NULL) return "instanceName is NULL";
    if (token == NULL) return "instantiationToken is NULL";
    if (strcmp(token, SHIM_GUID) != 0) return "the instantiationToken is not this FMU's";
    if (eventModeUsed) return "eventModeUsed: this FMU has no event mode";
    return NULL;
}

/* The resources folder: the host's resourcePath (a path, or a file URI), or, where it gives
 * NULL, the one beside the binary. */
static int resources_folder(fmi3String resourcePath, const char *binaries, char *folder, size_t size,
                            char *why, size_t why_size) {
    char beside[PATH_SIZE + 32];
    if (resourcePath != NULL) return shim_resource_folder(resourcePath, 1, folder, size, why, why_size);
    snprintf(beside, sizeof beside, "%s/../../resources", binaries);
    return shim_resource_folder(beside, 1, folder, size, why, why_size);
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    char why[MESSAGE_SIZE] = "", folder[PATH_SIZE], resources[PATH_SIZE + 32];
    char given[PATH_SIZE], location[PATH_SIZE + 64];
    int fd = -1;
    (void)earlyReturnAllowed; (void)requiredIntermediateVariables; (void)nRequiredIntermediateVariables;
    (void)intermediateUpdate; /* pythonfmu3 neither returns early nor has intermediate updates */
    const char *bad = bad_argument(instanceName, instantiationToken, eventModeUsed);
    int located = own_folder(folder, sizeof folder);
    if (bad == NULL && !located) bad = "cannot locate the FMU's binary";
    if (bad == NULL && (!resources_folder(resourcePath, folder, given, sizeof given, why, sizeof why) ||
                        !shim_pythonfmu_location(given, location, sizeof location, &fd, why, sizeof why)))
        bad = why;
    if (bad != NULL) {
        log_to(logMessage, instanceEnvironment, instanceName, fmi3Error,
               "fmi3InstantiateCoSimulation: refused: %s; no instance was made", bad);
        return NULL;
    }
    pthread_mutex_lock(&load_lock);
    snprintf(resources, sizeof resources, "%s/../../resources", folder);
    int ready = shim_prepare_python(resources, why, sizeof why);
    ready = ready && (inner_loaded || load_inner(folder, why, sizeof why));
    shim_instance *s = ready ? calloc(1, sizeof *s) : NULL;
    if (s != NULL && (s->name = strdup(instanceName)) != NULL) {
        s->environment = instanceEnvironment;
        s->log = logMessage;
        s->resources_fd = fd;
        /* pythonfmu3 starts Python here, the first time */
        s->inner = inner.InstantiateCoSimulation(instanceName, instantiationToken, location, visible, loggingOn,
                                                 fmi3False, fmi3False, NULL, 0, s, inner_logger, NULL);
    } else if (ready) {
        snprintf(why, sizeof why, "out of memory");
        ready = 0;
    }
    shim_restore_environment();
    pthread_mutex_unlock(&load_lock);
    if (!ready) log_to(logMessage, instanceEnvironment, instanceName, fmi3Error, "fmi3InstantiateCoSimulation: %s", why);
    if (s != NULL && s->inner == NULL) { /* pythonfmu3 logged why */
        free(s->name);
        free(s);
        s = NULL;
    }
    if (s == NULL && fd >= 0) close(fd);
    return s;
}

static fmi3Instance not_co_simulation(fmi3String instanceName, fmi3InstanceEnvironment environment,
                                      fmi3LogMessageCallback logMessage, const char *function) {
    log_to(logMessage, environment, instanceName, fmi3Error,
           "%s: refused: this FMU is for co-simulation only (fmi3InstantiateCoSimulation)", function);
    return NULL;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    return not_co_simulation(instanceName, instanceEnvironment, logMessage, "fmi3InstantiateModelExchange");
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible,
                                               fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage,
                                               fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn; (void)clockUpdate;
    (void)lockPreemption; (void)unlockPreemption;
    return not_co_simulation(instanceName, instanceEnvironment, logMessage, "fmi3InstantiateScheduledExecution");
}

void fmi3FreeInstance(fmi3Instance instance) {
    shim_instance *s = instance;
    if (s == NULL || freed(s, "fmi3FreeInstance")) return;
    for (shim_state *state = s->states, *next; state != NULL; state = next) {
        next = state->next;
        if (state->inner != NULL) inner.FreeFMUState(s->inner, &state->inner);
        free(state);
    }
    if (s->phase != FATAL) inner.FreeInstance(s->inner);
    if (s->resources_fd >= 0) close(s->resources_fd);
    s->resources_fd = -1;
    s->log = NULL;
    s->states = NULL;
    s->inner = NULL;
    s->freed = 1; /* the tombstone, as in fmi2_shim.c */
}

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    shim_instance *s = instance;
    if (check_phase(s, ALLOWED_Other, "fmi3SetDebugLogging") != fmi3OK) return fmi3Error;
    for (size_t i = 0; i < nCategories; i++) {
        if (categories == NULL || categories[i] == NULL) {
            LOG_ERROR(s, "fmi3SetDebugLogging: refused: %s with nCategories = %zu; logging is unchanged",
                      categories == NULL ? "categories is NULL" : "a category is NULL", nCategories);
            return fmi3Error;
        }
    }
    return track(s, inner.SetDebugLogging(s->inner, loggingOn, nCategories, categories));
}

/* --- life cycle ------------------------------------------------------------------------------ */

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    shim_instance *s = instance;
    if (check_phase(s, ALLOWED_EnterInitializationMode, "fmi3EnterInitializationMode") != fmi3OK) return fmi3Error;
    fmi3Status status = track(s, inner.EnterInitializationMode(s->inner, toleranceDefined, tolerance, startTime,
                                                               stopTimeDefined, stopTime));
    if (status <= fmi3Warning) {
        s->phase = INITIALIZATION;
        s->time_known = isfinite(startTime); /* the first step starts here */
        s->time = startTime;
        s->discarded = 0;
    }
    return status;
}

#define TRANSITION(Name, allowed, next)                                                          \
    fmi3Status fmi3##Name(fmi3Instance instance) {                                               \
        shim_instance *s = instance;                                                             \
        if (check_phase(s, allowed, "fmi3" #Name) != fmi3OK) return fmi3Error;                   \
        fmi3Status status = track(s, inner.Name(s->inner));                                     \
        if (status <= fmi3Warning) {                                                             \
            s->phase = next;                                                                     \
            if (next == INSTANTIATED) s->time_known = 0;                                         \
        }                                                                                        \
        return status;                                                                           \
    }

TRANSITION(ExitInitializationMode, ALLOWED_ExitInitializationMode, STEPPING)
TRANSITION(Terminate, ALLOWED_Terminate, TERMINATED)
TRANSITION(Reset, ALLOWED_Reset, INSTANTIATED)

/* --- get and set ----------------------------------------------------------------------------- */

static const shim_variable *fixed_variable(const char *type, fmi3ValueReference vr) {
    for (size_t i = 0; i < SHIM_FIXED_COUNT; i++) {
        if (SHIM_FIXED[i].vr == vr && strcmp(SHIM_FIXED[i].type, type) == 0) return &SHIM_FIXED[i];
    }
    return NULL;
}

static fmi3Status check_values(shim_instance *s, const fmi3ValueReference vr[], size_t nvr, const void *values,
                               size_t nValues, const char *function) {
    if ((nvr > 0 && vr == NULL) || (nValues > 0 && values == NULL)) {
        LOG_ERROR(s, "%s: refused: NULL value references or values", function);
        return fmi3Error;
    }
    return fmi3OK;
}

static fmi3Status check_get(shim_instance *s, const fmi3ValueReference vr[], size_t nvr, const void *values,
                            size_t nValues, const char *function) {
    if (check_phase(s, ALLOWED_Get, function) != fmi3OK) return fmi3Error;
    return check_values(s, vr, nvr, values, nValues, function);
}

static fmi3Status check_set(shim_instance *s, const char *type, const fmi3ValueReference vr[], size_t nvr,
                            const void *values, size_t nValues, const char *function) {
    if (check_phase(s, ALLOWED_Set, function) != fmi3OK) return fmi3Error;
    if (check_values(s, vr, nvr, values, nValues, function) != fmi3OK) return fmi3Error;
    if (s->phase != STEPPING && s->phase != ERROR) return fmi3OK;
    for (size_t i = 0; i < nvr; i++) {
        const shim_variable *fixed = fixed_variable(type, vr[i]);
        if (fixed != NULL) {
            LOG_ERROR(s, "%s: refused: %s (value reference %u) is a fixed parameter and cannot change after "
                         "fmi3ExitInitializationMode; nothing was set", function, fixed->name, (unsigned)vr[i]);
            return fmi3Error;
        }
    }
    return fmi3OK;
}

/* --- FMU state ------------------------------------------------------------------------------- */

static shim_state *find_state(shim_instance *s, fmi3FMUState state) {
    for (shim_state *known = s->states; known != NULL; known = known->next) {
        if ((fmi3FMUState)known == state) return known;
    }
    return NULL;
}

static int target_state(shim_instance *s, fmi3FMUState *state, shim_state **found, const char *function) {
    *found = NULL;
    if (state == NULL) {
        LOG_ERROR(s, "%s: refused: FMUState is NULL", function);
        return 0;
    }
    if (*state == NULL) return 1;
    if ((*found = find_state(s, *state)) == NULL) {
        LOG_ERROR(s, "%s: refused: *FMUState is not a live state of this instance (freed already, or from "
                     "another instance)", function);
        return 0;
    }
    return 1;
}

static fmi3Status store_state(shim_instance *s, fmi3FMUState *state, shim_state *existing, fmi3FMUState fresh,
                              const char *function) {
    if (existing == NULL) {
        if ((existing = calloc(1, sizeof *existing)) == NULL) {
            inner.FreeFMUState(s->inner, &fresh);
            LOG_ERROR(s, "%s: out of memory", function);
            return fmi3Error;
        }
        existing->next = s->states;
        s->states = existing;
        *state = existing;
    } else if (existing->inner != NULL) {
        inner.FreeFMUState(s->inner, &existing->inner);
    }
    existing->inner = fresh;
    return fmi3OK;
}

static fmi3Status accept_state(shim_instance *s, fmi3Status status, fmi3FMUState fresh, const char *function,
                               int logged) {
    char reason[MESSAGE_SIZE];
    if (status > fmi3Warning) {
        if (status != fmi3Fatal && fresh != NULL) inner.FreeFMUState(s->inner, &fresh);
        return status;
    }
    if (shim_state_refusal(fresh, reason, sizeof reason)) {
        if (fresh != NULL) inner.FreeFMUState(s->inner, &fresh);
        if (!logged) LOG_ERROR(s, "%s: refused: %s; the instance is unchanged", function, reason);
        return fmi3Error;
    }
    return fmi3OK;
}

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    shim_instance *s = instance;
    shim_state *existing;
    fmi3FMUState fresh = NULL;
    if (check_phase(s, ALLOWED_FMUstate, "fmi3GetFMUState") != fmi3OK) return fmi3Error;
    if (!target_state(s, FMUState, &existing, "fmi3GetFMUState")) return fmi3Error;
    fmi3Status status = track(s, inner.GetFMUState(s->inner, &fresh));
    if ((status = accept_state(s, status, fresh, "fmi3GetFMUState", 1)) != fmi3OK) return status;
    return store_state(s, FMUState, existing, fresh, "fmi3GetFMUState");
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    shim_instance *s = instance;
    char reason[MESSAGE_SIZE];
    if (check_phase(s, ALLOWED_FMUstate, "fmi3SetFMUState") != fmi3OK) return fmi3Error;
    shim_state *state = FMUState ? find_state(s, FMUState) : NULL;
    if (state == NULL) {
        LOG_ERROR(s, "fmi3SetFMUState: refused: not a live state of this instance (NULL, freed already, or from "
                     "another instance); the instance is unchanged");
        return fmi3Error;
    }
    fmi3Status status = track(s, inner.SetFMUState(s->inner, state->inner));
    if (status > fmi3Warning) return status;
    if (shim_state_refusal(state->inner, reason, sizeof reason)) return fmi3Error; /* the slave logged it */
    restored_life_cycle(s, state->inner);
    return status;
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    shim_instance *s = instance;
    if (s != NULL && freed(s, "fmi3FreeFMUState")) return fmi3Error;
    if (FMUState == NULL || *FMUState == NULL) return fmi3OK;
    if (s == NULL) return fmi3Error;
    shim_state **link = &s->states;
    while (*link != NULL && (fmi3FMUState)*link != *FMUState) link = &(*link)->next;
    if (*link == NULL) {
        LOG_ERROR(s, "fmi3FreeFMUState: ignored: not a live state of this instance (freed already, or from "
                     "another instance)");
        return fmi3Error;
    }
    shim_state *state = *link;
    *link = state->next;
    if (state->inner != NULL) inner.FreeFMUState(s->inner, &state->inner);
    free(state);
    *FMUState = NULL;
    return fmi3OK;
}

static shim_state *usable_state(shim_instance *s, fmi3FMUState FMUState, const char *function) {
    char reason[MESSAGE_SIZE];
    if (check_phase(s, ALLOWED_FMUstate, function) != fmi3OK) return NULL;
    shim_state *state = FMUState ? find_state(s, FMUState) : NULL;
    if (state == NULL) {
        LOG_ERROR(s, "%s: refused: not a live state of this instance", function);
        return NULL;
    }
    if (shim_state_refusal(state->inner, reason, sizeof reason)) {
        LOG_ERROR(s, "%s: refused: %s", function, reason);
        return NULL;
    }
    return state;
}

static size_t serialized_size(shim_instance *s, shim_state *state, const char *function, fmi3Status *status) {
    size_t size = 0;
    *status = track(s, inner.SerializedFMUStateSize(s->inner, state->inner, &size));
    if (*status > fmi3Warning) return 0;
    if (size == 0) {
        LOG_ERROR(s, "%s: the state could not be serialized", function);
        *status = fmi3Error;
    }
    return size;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size) {
    shim_instance *s = instance;
    fmi3Status status;
    if (size != NULL) *size = 0;
    shim_state *state = usable_state(s, FMUState, "fmi3SerializedFMUStateSize");
    if (state == NULL || size == NULL) return fmi3Error;
    size_t found = serialized_size(s, state, "fmi3SerializedFMUStateSize", &status);
    if (status <= fmi3Warning) *size = found;
    return status;
}

/* pythonfmu3 copies `size` bytes out of the state's byte string without looking at its length,
 * as pythonfmu does: see fmi2SerializeFMUstate. */
fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                 size_t size) {
    shim_instance *s = instance;
    fmi3Status status;
    shim_state *state = usable_state(s, FMUState, "fmi3SerializeFMUState");
    if (state == NULL) return fmi3Error;
    if (serializedState == NULL) {
        LOG_ERROR(s, "fmi3SerializeFMUState: refused: NULL buffer");
        return fmi3Error;
    }
    size_t needed = serialized_size(s, state, "fmi3SerializeFMUState", &status);
    if (status > fmi3Warning) return status;
    if (size < needed) {
        LOG_ERROR(s, "fmi3SerializeFMUState: refused: a buffer of %zu bytes; the state needs %zu "
                     "(fmi3SerializedFMUStateSize)", size, needed);
        return fmi3Error;
    }
    return track(s, inner.SerializeFMUState(s->inner, state->inner, serializedState, needed));
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState) {
    shim_instance *s = instance;
    shim_state *existing;
    fmi3FMUState fresh = NULL;
    static const fmi3Byte empty[1] = {0};
    if (check_phase(s, ALLOWED_FMUstate, "fmi3DeserializeFMUState") != fmi3OK) return fmi3Error;
    if (!target_state(s, FMUState, &existing, "fmi3DeserializeFMUState")) return fmi3Error;
    if (serializedState == NULL) {
        if (size > 0) {
            LOG_ERROR(s, "fmi3DeserializeFMUState: refused: NULL bytes");
            return fmi3Error;
        }
        serializedState = empty;
    }
    fmi3Status status = track(s, inner.DeserializeFMUState(s->inner, serializedState, size, &fresh));
    if ((status = accept_state(s, status, fresh, "fmi3DeserializeFMUState", 0)) != fmi3OK) return status;
    return store_state(s, FMUState, existing, fresh, "fmi3DeserializeFMUState");
}

/* --- stepping -------------------------------------------------------------------------------- */

static int near(double t, double expected, double h) {
    return fabs(t - expected) <= TIME_TOLERANCE * fmax(fabs(expected), fabs(h));
}

static fmi3Status check_time(shim_instance *s, double t, double h) {
    if (!isfinite(t)) {
        LOG_ERROR(s, "fmi3DoStep: refused: currentCommunicationPoint %g is not finite; the instance is unchanged", t);
        return fmi3Error;
    }
    if (!s->time_known || near(t, s->time, h) || (s->discarded && near(t, s->after_discard, h))) return fmi3OK;
    LOG_ERROR(s, "fmi3DoStep: refused: currentCommunicationPoint %.17g is not %.17g, where the last step ended "
                 "(or the start time, or the time of the state set last); the instance is unchanged", t, s->time);
    return fmi3Error;
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime) {
    shim_instance *s = instance;
    if (check_phase(s, ALLOWED_DoStep, "fmi3DoStep") != fmi3OK) return fmi3Error;
    if (!eventHandlingNeeded || !terminateSimulation || !earlyReturn || !lastSuccessfulTime) {
        LOG_ERROR(s, "fmi3DoStep: refused: NULL output argument (eventHandlingNeeded, terminateSimulation, "
                     "earlyReturn or lastSuccessfulTime)");
        return fmi3Error;
    }
    if (check_time(s, currentCommunicationPoint, communicationStepSize) != fmi3OK) return fmi3Error;
    fmi3Status status = track(s, inner.DoStep(s->inner, currentCommunicationPoint, communicationStepSize,
                                              noSetFMUStatePriorToCurrentPoint, eventHandlingNeeded,
                                              terminateSimulation, earlyReturn, lastSuccessfulTime));
    double end = currentCommunicationPoint + communicationStepSize;
    if (status <= fmi3Warning) {
        s->time = end;
        s->time_known = 1;
        s->discarded = 0;
    } else if (status == fmi3Discard && isfinite(end)) {
        s->after_discard = end;
        s->discarded = 1;
    }
    return status;
}

/* --- everything else: written from the FMI 3.0 headers ---------------------------------------- */

#define FORWARD_BODY(Name, CHECK, ARGUMENTS)                                                     \
    shim_instance *s = instance;                                                                 \
    if ((CHECK) != fmi3OK) return fmi3Error;                                                     \
    return track(s, inner.Name ARGUMENTS);

#include "shim_forward3_calls.h"
