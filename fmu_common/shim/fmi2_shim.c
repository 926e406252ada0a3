/* FMI 2.0 co-simulation shim in front of pythonfmu's binary.
 *
 * `heartlander build` compiles this file into binaries/linux64/<modelIdentifier>.so and keeps
 * pythonfmu's own binary beside it (SHIM_INNER_LIBRARY), which this shim loads with dlopen and
 * calls for every FMI function. It adds three things:
 *
 * 1. Python for native hosts: before pythonfmu's binary runs, python_loader.c makes the Python
 *    C-API it takes from the host process available (python_loader.h).
 * 2. The FMU state calls as FMI 2.0 says: states are wrapped and tracked per instance, so that
 *    fmi2FreeFMUstate sets the caller's pointer to NULL and ignores NULL or unknown states,
 *    fmi2GetFMUstate/fmi2DeSerializeFMUstate into an existing state replace its content (no
 *    leak), and a refused state reaches the host as fmi2Error (slave_state.c).
 * 3. The life cycle: calls that FMI 2.0 forbids in the current phase and pythonfmu would accept
 *    (doStep before fmi2ExitInitializationMode, a fixed parameter set after it, ...) are refused
 *    with fmi2Error and a logged message; the instance stays usable. The phases and the phases
 *    each call is allowed in are the slaves' own (fmu_common/life_cycle.py: Phase and ALLOWED,
 *    written into shim_life_cycle.h at build time); after fmi2SetFMUstate the instance takes the
 *    phase Python restored with the state (saved_life_cycle).
 * 4. Time: fmi2DoStep's currentCommunicationPoint must be finite and the end of the last step
 *    (the start time before the first, the restored time after fmi2SetFMUstate), within
 *    TIME_TOLERANCE, else fmi2Error with a message. A call on a freed instance is refused: a
 *    freed instance keeps a small tombstone (its name and a flag) for the life of the process.
 *
 * The model's guid, identifier and fixed variables come from shim_model.h, written at build
 * time from the model description.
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

#include "fmi2Functions.h"
#include "fmi2_log.h"
#include "python_loader.h"
#include "resource_uri.h"
#include "slave_state.h"

typedef struct {
    char type; /* 'R', 'I', 'B', 'S' */
    fmi2ValueReference vr;
    const char *name;
} shim_variable;

typedef struct {
    char type; /* 'R', 'I'; 0: no bounds at this value reference */
    double min, max; /* modelDescription.xml's, inclusive */
    const char *range, *name;
} shim_bound;

#include "shim_model.h" /* SHIM_MODEL_IDENTIFIER, SHIM_GUID, SHIM_INNER_LIBRARY, SHIM_LIFE_CYCLE_MODULE, SHIM_FIXED[], ... */
#include "shim_life_cycle.h" /* enum phase, PHASE_NAMES[], ALLOWED_<call> */

#define MESSAGE_SIZE FMI2_LOG_MESSAGE_SIZE
/* How far currentCommunicationPoint may be from the end of the last step, relative to the larger
 * of that time and the step: hosts compute it as k * h, or in integer nanoseconds. */
#define TIME_TOLERANCE 1e-9
#define PATH_SIZE 4096

/* --- pythonfmu's binary -------------------------------------------------------------------- */

#define INNER_FUNCTIONS(X)                                                                     \
    X(Instantiate) X(FreeInstance) X(SetDebugLogging) X(SetupExperiment)                       \
    X(EnterInitializationMode) X(ExitInitializationMode) X(Terminate) X(Reset) X(GetReal)      \
    X(GetInteger) X(GetBoolean) X(GetString) X(SetReal) X(SetInteger) X(SetBoolean)            \
    X(SetString) X(GetFMUstate) X(SetFMUstate) X(FreeFMUstate) X(SerializedFMUstateSize)       \
    X(SerializeFMUstate) X(DeSerializeFMUstate) X(GetDirectionalDerivative)                    \
    X(SetRealInputDerivatives) X(GetRealOutputDerivatives) X(DoStep) X(CancelStep)             \
    X(GetStatus) X(GetRealStatus) X(GetIntegerStatus) X(GetBooleanStatus) X(GetStringStatus)

typedef struct {
#define X(name) fmi2##name##TYPE *name;
    INNER_FUNCTIONS(X)
#undef X
} inner_api;

static inner_api inner;
static int inner_loaded = 0;
static pthread_mutex_t load_lock = PTHREAD_MUTEX_INITIALIZER;

/* pythonfmu 0.7.0's binary keeps its Python state in a static shared_ptr and releases it again
 * from a library destructor (finalizePythonInterpreter): at exit() the static is destroyed
 * first, by an exit handler, and the destructor then releases the freed control block a second
 * time, corrupting the heap ("corrupted double-linked list", "free(): corrupted unsorted
 * chunks"; the binary is never unloaded before exit, its C++ unique symbols make it
 * RTLD_NODELETE). The shim calls that finalizer itself from an exit handler registered after
 * the binary's, hence run before it: the static is then empty, and both later releases do
 * nothing. Its offset in this very binary is found at build time (SHIM_INNER_FINALIZER, 0 if
 * absent); the shim pins itself so that its handler runs at exit only, not when a host
 * unloads it. */
static void (*inner_finalizer)(void) = NULL;

static void finalize_inner(void) {
    void (*finalizer)(void) = inner_finalizer;
    inner_finalizer = NULL;
    if (finalizer != NULL) finalizer();
}

static void arrange_finalizer(void *handle) {
    struct link_map *map = NULL;
    Dl_info found, self;
    if (SHIM_INNER_FINALIZER == 0 || dlinfo(handle, RTLD_DI_LINKMAP, &map) != 0 || map == NULL) return;
    void *address = (void *)(map->l_addr + SHIM_INNER_FINALIZER);
    if (!dladdr(address, &found) || found.dli_fbase != (void *)map->l_addr) return; /* not in that binary */
    if (!dladdr((void *)&finalize_inner, &self) ||
        dlopen(self.dli_fname, RTLD_NOW | RTLD_NOLOAD | RTLD_NODELETE) == NULL) return;
    inner_finalizer = (void (*)(void))address;
    atexit(finalize_inner);
}

/* --- instances and states ------------------------------------------------------------------ */

typedef struct shim_state {
    struct shim_state *next;
    fmi2FMUstate inner;
} shim_state;

typedef struct {
    fmi2Component inner;
    fmi2CallbackFunctions *callbacks; /* our copy of the host's */
    fmi2CallbackFunctions inner_callbacks; /* what pythonfmu gets: its messages pass inner_logger */
    char *name;
    enum phase phase;
    shim_state *states; /* the live states of this instance */
    double time;        /* where the next step starts, when time_known */
    double after_discard; /* taken too after a discarded step (a host may go on or retry) */
    int time_known, discarded;
    int freed;          /* fmi2FreeInstance was called: every later call is refused */
    int resources_fd;   /* the folder pythonfmu's resource location goes through, or -1 */
} shim_instance;

#define LOG_ERROR(s, ...) fmi2_log((s)->callbacks, (s)->name, fmi2Error, __VA_ARGS__)

/* The logger pythonfmu calls (its componentEnvironment is our instance). pythonfmu hands on the
 * slave's messages and its own error texts as they are, as the format string: they go to the
 * host escaped (fmi2_log.h). */
static void inner_logger(fmi2ComponentEnvironment environment, fmi2String instanceName,
                         fmi2Status status, fmi2String category, fmi2String message, ...) {
    const shim_instance *s = environment;
    if (s == NULL) return;
    fmi2_pass_message(s->callbacks, instanceName ? instanceName : s->name, status, category, message);
}

/* A status from pythonfmu: after fmi2Fatal its Python object is gone, so it is never called again. */
static fmi2Status track(shim_instance *s, fmi2Status status) {
    if (status == fmi2Fatal) s->phase = FATAL;
    return status;
}

/* fmi2OK when `function` may run in the current phase (a bit of `allowed` per phase), else
 * logs why and gives fmi2Error. */
/* Whether s was freed, saying so: the host's callbacks may be gone with it, so to stderr. */
static int freed(const shim_instance *s, const char *function) {
    if (!s->freed) return 0;
    fprintf(stderr, "%s: %s: refused: the instance was freed (fmi2FreeInstance)\n", s->name, function);
    return 1;
}

static fmi2Status check_phase(shim_instance *s, unsigned allowed, const char *function) {
    if (s == NULL || freed(s, function)) return fmi2Error;
    if (s->phase == FATAL) {
        LOG_ERROR(s, "%s: refused: the instance failed fatally earlier; only fmi2FreeInstance "
                     "is allowed", function);
        return fmi2Error;
    }
    if (allowed & (1u << s->phase)) return fmi2OK;
    LOG_ERROR(s, "%s: refused: not allowed while the instance is %s (FMI 2.0 life cycle); the "
                 "instance is unchanged", function, PHASE_NAMES[s->phase]);
    return fmi2Error;
}


/* After a restored state: the instance takes the phase and time Python restored with it, as
 * fmu_common.life_cycle.saved_life_cycle(state) gives them (the FMU's own copy, imported under
 * its namespace: SHIM_LIFE_CYCLE_MODULE); unchanged when it cannot say. */
static void restored_life_cycle(shim_instance *s, fmi2FMUstate state) {
    int phase = -1;
    double time = 0.0;
    if (!shim_saved_life_cycle(state, SHIM_LIFE_CYCLE_MODULE, &phase, &time) || phase >= FATAL) return;
    s->phase = (enum phase)phase;
    s->time = time;
    s->time_known = 1;
    s->discarded = 0;
}

/* --- loading pythonfmu's binary ------------------------------------------------------------ */

/* The folder this shim was loaded from (binaries/linux64), without a trailing slash. */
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
        snprintf(why, size, "cannot load pythonfmu's binary: %s", dlerror());
        return 0;
    }
#define X(name)                                                                               \
    inner.name = (fmi2##name##TYPE *)dlsym(handle, "fmi2" #name);                              \
    if (inner.name == NULL) {                                                                  \
        snprintf(why, size, "%s has no fmi2" #name, file);                                    \
        return 0;                                                                              \
    }
    INNER_FUNCTIONS(X)
#undef X
    inner_loaded = 1;
    arrange_finalizer(handle);
    return 1;
}

/* --- FMI functions --------------------------------------------------------------------------- */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

/* What is wrong with fmi2Instantiate's arguments (the resource location aside), NULL if nothing.
 * pythonfmu takes the name as given and would crash on a NULL. */
static const char *bad_argument(fmi2String instanceName, fmi2String fmuGUID,
                                const fmi2CallbackFunctions *functions) {
    if (functions == NULL) return "the callback functions are NULL";
    if (functions->logger == NULL) return "the callback functions' logger is NULL";
    if (instanceName == NULL) return "instanceName is NULL";
    if (fmuGUID == NULL) return "fmuGUID is NULL";
    return NULL;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    char why[MESSAGE_SIZE] = "", folder[PATH_SIZE], resources[PATH_SIZE + 32];
    char given[PATH_SIZE], location[PATH_SIZE + 64];
    int fd = -1;
    const char *bad = bad_argument(instanceName, fmuGUID, functions);
    if (bad != NULL) { /* without a logger, to stderr */
        fmi2_log(functions != NULL && functions->logger != NULL ? functions : NULL,
                 instanceName ? instanceName : SHIM_MODEL_IDENTIFIER, fmi2Error,
                 "fmi2Instantiate: refused: %s; no instance was made", bad);
        return NULL;
    }
    if (strcmp(fmuGUID, SHIM_GUID) != 0) {
        fmi2_log(functions, instanceName, fmi2Error, "fmi2Instantiate: guid %s is not this FMU's (%s)",
               fmuGUID, SHIM_GUID);
        return NULL;
    }
    if (!shim_resource_folder(fmuResourceLocation, 0, given, sizeof given, why, sizeof why) ||
        !shim_pythonfmu_location(given, location, sizeof location, &fd, why, sizeof why)) {
        fmi2_log(functions, instanceName, fmi2Error, "fmi2Instantiate: refused: %s; no instance was made", why);
        return NULL;
    }
    pthread_mutex_lock(&load_lock);
    int ready = own_folder(folder, sizeof folder) || (snprintf(why, sizeof why, "cannot locate the FMU's binary"), 0);
    snprintf(resources, sizeof resources, "%s/../../resources", folder);
    ready = ready && shim_prepare_python(resources, why, sizeof why);
    ready = ready && (inner_loaded || load_inner(folder, why, sizeof why));
    shim_instance *s = NULL;
    if (ready) {
        s = calloc(1, sizeof *s);
        if (s != NULL) {
            s->callbacks = malloc(sizeof *functions);
            s->name = strdup(instanceName);
            s->resources_fd = fd;
        }
        if (s == NULL || s->callbacks == NULL || s->name == NULL) {
            snprintf(why, sizeof why, "out of memory");
            ready = 0;
        } else {
            memcpy(s->callbacks, functions, sizeof *functions);
            s->inner_callbacks = *functions;
            s->inner_callbacks.logger = inner_logger;
            if (functions->allocateMemory == NULL || functions->freeMemory == NULL) { /* a host that has none */
                s->inner_callbacks.allocateMemory = calloc;
                s->inner_callbacks.freeMemory = free;
            }
            s->inner_callbacks.stepFinished = NULL; /* pythonfmu never steps asynchronously */
            s->inner_callbacks.componentEnvironment = s;
            /* pythonfmu starts Python here, the first time */
            s->inner = inner.Instantiate(instanceName, fmuType, fmuGUID, location, &s->inner_callbacks, visible,
                                         loggingOn);
        }
    }
    shim_restore_environment();
    pthread_mutex_unlock(&load_lock);
    if (!ready) {
        fmi2_log(functions, instanceName, fmi2Error, "fmi2Instantiate: %s", why);
    }
    if (!ready || s->inner == NULL) { /* pythonfmu logged why */
        if (fd >= 0) close(fd);
        if (s != NULL) {
            free(s->callbacks);
            free(s->name);
            free(s);
        }
        s = NULL;
    }
    return s;
}

void fmi2FreeInstance(fmi2Component c) {
    shim_instance *s = c;
    if (s == NULL || freed(s, "fmi2FreeInstance")) return;
    for (shim_state *state = s->states, *next; state != NULL; state = next) {
        next = state->next;
        if (state->inner != NULL) inner.FreeFMUstate(s->inner, &state->inner);
        free(state);
    }
    /* after fmi2Fatal pythonfmu has released the Python instance already; freeing it again
     * would crash the host, so that instance is left (a small leak instead of a crash) */
    if (s->phase != FATAL) inner.FreeInstance(s->inner);
    free(s->callbacks);
    if (s->resources_fd >= 0) close(s->resources_fd);
    s->resources_fd = -1;
    s->callbacks = NULL;
    s->states = NULL;
    s->inner = NULL;
    s->freed = 1; /* the tombstone: s and its name stay, so that a later call is refused */
}

/* The calls that only check the phase and forward. FORWARD defines fmi2<Name>(PARAMETERS), which
 * runs in the phases `allowed` and passes ARGUMENTS on to pythonfmu's fmi2<Name>; TRANSITION
 * defines a life-cycle call fmi2<Name>(c), which on success moves the instance to phase `next`. */
#define FORWARD(Name, allowed, PARAMETERS, ARGUMENTS)                                            \
    fmi2Status fmi2##Name PARAMETERS {                                                           \
        shim_instance *s = c;                                                                    \
        if (check_phase(s, allowed, "fmi2" #Name) != fmi2OK) return fmi2Error;                   \
        return track(s, inner.Name ARGUMENTS);                                                   \
    }

#define TRANSITION(Name, allowed, next)                                                          \
    fmi2Status fmi2##Name(fmi2Component c) {                                                     \
        shim_instance *s = c;                                                                    \
        if (check_phase(s, allowed, "fmi2" #Name) != fmi2OK) return fmi2Error;                   \
        fmi2Status status = track(s, inner.Name(s->inner));                                     \
        if (status <= fmi2Warning) {                                                             \
            s->phase = next;                                                                     \
            if (next == INSTANTIATED) s->time_known = 0; /* a reset: the start time comes anew */ \
        }                                                                                        \
        return status;                                                                           \
    }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    shim_instance *s = c;
    if (check_phase(s, ALLOWED_Other, "fmi2SetDebugLogging") != fmi2OK) return fmi2Error;
    for (size_t i = 0; i < nCategories; i++) {
        if (categories == NULL || categories[i] == NULL) {
            LOG_ERROR(s, "fmi2SetDebugLogging: refused: %s with nCategories = %zu; logging is unchanged",
                      categories == NULL ? "categories is NULL" : "a category is NULL", nCategories);
            return fmi2Error;
        }
    }
    return track(s, inner.SetDebugLogging(s->inner, loggingOn, nCategories, categories));
}
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    shim_instance *s = c;
    if (check_phase(s, ALLOWED_SetupExperiment, "fmi2SetupExperiment") != fmi2OK) return fmi2Error;
    fmi2Status status = track(s, inner.SetupExperiment(s->inner, toleranceDefined, tolerance, startTime,
                                                       stopTimeDefined, stopTime));
    if (status <= fmi2Warning && isfinite(startTime)) { /* the first step starts here */
        s->time = startTime;
        s->time_known = 1;
        s->discarded = 0;
    }
    return status;
}
TRANSITION(EnterInitializationMode, ALLOWED_EnterInitializationMode, INITIALIZATION)
TRANSITION(ExitInitializationMode, ALLOWED_ExitInitializationMode, STEPPING)
TRANSITION(Terminate, ALLOWED_Terminate, TERMINATED)
TRANSITION(Reset, ALLOWED_Reset, INSTANTIATED)

/* --- get and set ------------------------------------------------------------------------------ */

static const shim_variable *fixed_variable(char type, fmi2ValueReference vr) {
    /* The inputs lie above every fixed parameter (the slaves declare them after the
     * parameters): a set of inputs, every step, skips the table. */
    if (vr > SHIM_FIXED_MAX_VR) return NULL;
    for (size_t i = 0; i < SHIM_FIXED_COUNT; i++) {
        if (SHIM_FIXED[i].type == type && SHIM_FIXED[i].vr == vr) return &SHIM_FIXED[i];
    }
    return NULL;
}

/* fmi2OK when a set of these variables is allowed now; the whole call is refused otherwise. */
static fmi2Status check_set(shim_instance *s, char type, const fmi2ValueReference vr[], size_t nvr,
                            const void *values, const char *function) {
    if (check_phase(s, ALLOWED_Set, function) != fmi2OK) return fmi2Error;
    if (nvr > 0 && (vr == NULL || values == NULL)) {
        LOG_ERROR(s, "%s: refused: NULL value references or values", function);
        return fmi2Error;
    }
    if (s->phase != STEPPING && s->phase != ERROR) return fmi2OK; /* before the end of initialization */
    for (size_t i = 0; i < nvr; i++) {
        const shim_variable *fixed = fixed_variable(type, vr[i]);
        if (fixed != NULL) {
            LOG_ERROR(s, "%s: refused: %s (value reference %u) is a fixed parameter and cannot "
                         "change after fmi2ExitInitializationMode; nothing was set", function,
                      fixed->name, (unsigned)vr[i]);
            return fmi2Error;
        }
    }
    return fmi2OK;
}

static fmi2Status check_get(shim_instance *s, const fmi2ValueReference vr[], size_t nvr,
                            const void *values, const char *function) {
    if (check_phase(s, ALLOWED_Get, function) != fmi2OK) return fmi2Error;
    if (nvr > 0 && (vr == NULL || values == NULL)) {
        LOG_ERROR(s, "%s: refused: NULL value references or values", function);
        return fmi2Error;
    }
    return fmi2OK;
}

/* fmi2OK when every value is within its variable's declared min and max (NaN is not); the whole
 * call is refused otherwise, before pythonfmu sees a value. */
static fmi2Status check_bounds(shim_instance *s, char type, const fmi2ValueReference vr[], size_t nvr,
                               const fmi2Real reals[], const fmi2Integer integers[], const char *function) {
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= SHIM_BOUNDED_COUNT || SHIM_BOUNDS[vr[i]].type != type) continue; /* the inputs lie above */
        const shim_bound *b = &SHIM_BOUNDS[vr[i]];
        double value = reals != NULL ? reals[i] : (double)integers[i];
        if (value >= b->min && value <= b->max) continue;
        LOG_ERROR(s, "%s: refused: %s = %.17g is outside its range %s (min and max in modelDescription.xml); "
                     "nothing was set", function, b->name, value, b->range);
        return fmi2Error;
    }
    return fmi2OK;
}

#define CHECK_BOUNDS_Real(s, vr, nvr, value, f) check_bounds(s, 'R', vr, nvr, value, NULL, f)
#define CHECK_BOUNDS_Integer(s, vr, nvr, value, f) check_bounds(s, 'I', vr, nvr, NULL, value, f)
#define CHECK_BOUNDS_Boolean(s, vr, nvr, value, f) fmi2OK
#define CHECK_BOUNDS_String(s, vr, nvr, value, f) fmi2OK

#define GETTER(Name, Type)                                                                       \
    fmi2Status fmi2Get##Name(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,        \
                             Type value[]) {                                                    \
        shim_instance *s = c;                                                                    \
        if (check_get(s, vr, nvr, value, "fmi2Get" #Name) != fmi2OK) return fmi2Error;           \
        return track(s, inner.Get##Name(s->inner, vr, nvr, value));                             \
    }

#define SETTER(Name, Type, Letter)                                                               \
    fmi2Status fmi2Set##Name(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,        \
                             const Type value[]) {                                              \
        shim_instance *s = c;                                                                    \
        if (check_set(s, Letter, vr, nvr, value, "fmi2Set" #Name) != fmi2OK) return fmi2Error;   \
        if (CHECK_BOUNDS_##Name(s, vr, nvr, value, "fmi2Set" #Name) != fmi2OK) return fmi2Error; \
        return track(s, inner.Set##Name(s->inner, vr, nvr, value));                             \
    }

GETTER(Real, fmi2Real)
GETTER(Integer, fmi2Integer)
GETTER(Boolean, fmi2Boolean)
GETTER(String, fmi2String)
SETTER(Real, fmi2Real, 'R')
SETTER(Integer, fmi2Integer, 'I')
SETTER(Boolean, fmi2Boolean, 'B')
SETTER(String, fmi2String, 'S')

/* --- FMU state ---------------------------------------------------------------------------------- */

static shim_state *find_state(shim_instance *s, fmi2FMUstate state) {
    for (shim_state *known = s->states; known != NULL; known = known->next) {
        if ((fmi2FMUstate)known == state) return known;
    }
    return NULL;
}

/* The existing state *state names (NULL if none); 0 when *state is neither NULL nor ours. */
static int target_state(shim_instance *s, fmi2FMUstate *state, shim_state **found, const char *function) {
    *found = NULL;
    if (state == NULL) {
        LOG_ERROR(s, "%s: refused: FMUstate is NULL", function);
        return 0;
    }
    if (*state == NULL) return 1;
    *found = find_state(s, *state);
    if (*found == NULL) {
        LOG_ERROR(s, "%s: refused: *FMUstate is not a live state of this instance (freed "
                     "already, or from another instance)", function);
        return 0;
    }
    return 1;
}

/* Puts the fresh inner state into *state: into the existing wrapper (freeing its old content)
 * or into a new one. */
static fmi2Status store_state(shim_instance *s, fmi2FMUstate *state, shim_state *existing,
                              fmi2FMUstate fresh, const char *function) {
    if (existing == NULL) {
        existing = calloc(1, sizeof *existing);
        if (existing == NULL) {
            inner.FreeFMUstate(s->inner, &fresh);
            LOG_ERROR(s, "%s: out of memory", function);
            return fmi2Error;
        }
        existing->next = s->states;
        s->states = existing;
        *state = existing;
    } else if (existing->inner != NULL) {
        inner.FreeFMUstate(s->inner, &existing->inner);
    }
    existing->inner = fresh;
    return fmi2OK;
}

/* After a pythonfmu call that made `fresh`: fmi2OK when it is a usable state, else frees it and
 * logs why unless the slave `logged` it (the instance and any existing state are unchanged). */
static fmi2Status accept_state(shim_instance *s, fmi2Status status, fmi2FMUstate fresh,
                               const char *function, int logged) {
    char reason[MESSAGE_SIZE];
    if (status > fmi2Warning) {
        if (status != fmi2Fatal && fresh != NULL) inner.FreeFMUstate(s->inner, &fresh);
        return status;
    }
    if (shim_state_refusal(fresh, reason, sizeof reason)) {
        if (fresh != NULL) inner.FreeFMUstate(s->inner, &fresh);
        if (!logged) LOG_ERROR(s, "%s: refused: %s; the instance is unchanged", function, reason);
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    shim_instance *s = c;
    shim_state *existing;
    fmi2FMUstate fresh = NULL;
    if (check_phase(s, ALLOWED_FMUstate, "fmi2GetFMUstate") != fmi2OK) return fmi2Error;
    if (!target_state(s, FMUstate, &existing, "fmi2GetFMUstate")) return fmi2Error;
    fmi2Status status = track(s, inner.GetFMUstate(s->inner, &fresh));
    /* a failed save: the slave logged why */
    if ((status = accept_state(s, status, fresh, "fmi2GetFMUstate", 1)) != fmi2OK) return status;
    return store_state(s, FMUstate, existing, fresh, "fmi2GetFMUstate");
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    shim_instance *s = c;
    char reason[MESSAGE_SIZE];
    if (check_phase(s, ALLOWED_FMUstate, "fmi2SetFMUstate") != fmi2OK) return fmi2Error;
    shim_state *state = FMUstate ? find_state(s, FMUstate) : NULL;
    if (state == NULL) {
        LOG_ERROR(s, "fmi2SetFMUstate: refused: not a live state of this instance (NULL, freed "
                     "already, or from another instance); the instance is unchanged");
        return fmi2Error;
    }
    fmi2Status status = track(s, inner.SetFMUstate(s->inner, state->inner));
    if (status > fmi2Warning) return status;
    if (shim_state_refusal(state->inner, reason, sizeof reason)) return fmi2Error; /* the slave logged it */
    restored_life_cycle(s, state->inner);
    return status;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    shim_instance *s = c;
    if (s != NULL && freed(s, "fmi2FreeFMUstate")) return fmi2Error;
    if (FMUstate == NULL || *FMUstate == NULL) return fmi2OK;
    if (s == NULL) return fmi2Error;
    shim_state **link = &s->states;
    while (*link != NULL && (fmi2FMUstate)*link != *FMUstate) link = &(*link)->next;
    if (*link == NULL) {
        LOG_ERROR(s, "fmi2FreeFMUstate: ignored: not a live state of this instance (freed "
                     "already, or from another instance)");
        return fmi2Error;
    }
    shim_state *state = *link;
    *link = state->next;
    if (state->inner != NULL) inner.FreeFMUstate(s->inner, &state->inner);
    free(state);
    *FMUstate = NULL;
    return fmi2OK;
}

/* The state FMUstate names, if it is ours and usable; logs why not. */
static shim_state *usable_state(shim_instance *s, fmi2FMUstate FMUstate, const char *function) {
    char reason[MESSAGE_SIZE];
    if (check_phase(s, ALLOWED_FMUstate, function) != fmi2OK) return NULL;
    shim_state *state = FMUstate ? find_state(s, FMUstate) : NULL;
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

/* The length of the state's byte string, from pythonfmu; 0 with a logged message when it cannot
 * be serialized (the slave gives b"" then). */
static size_t serialized_size(shim_instance *s, shim_state *state, const char *function,
                              fmi2Status *status) {
    size_t size = 0; /* pythonfmu leaves it unset when it fails */
    *status = track(s, inner.SerializedFMUstateSize(s->inner, state->inner, &size));
    if (*status > fmi2Warning) return 0;
    if (size == 0) {
        LOG_ERROR(s, "%s: the state could not be serialized", function);
        *status = fmi2Error;
    }
    return size;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    shim_instance *s = c;
    fmi2Status status;
    if (size != NULL) *size = 0;
    shim_state *state = usable_state(s, FMUstate, "fmi2SerializedFMUstateSize");
    if (state == NULL || size == NULL) return fmi2Error;
    size_t found = serialized_size(s, state, "fmi2SerializedFMUstateSize", &status);
    if (status <= fmi2Warning) *size = found;
    return status;
}

/* pythonfmu copies `size` bytes out of the state's byte string without looking at its length:
 * the length is asked first (the slave caches the bytes in the state), a smaller buffer is
 * refused, and only the string itself is copied into a larger one. */
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                 size_t size) {
    shim_instance *s = c;
    fmi2Status status;
    shim_state *state = usable_state(s, FMUstate, "fmi2SerializeFMUstate");
    if (state == NULL) return fmi2Error;
    if (serializedState == NULL) {
        LOG_ERROR(s, "fmi2SerializeFMUstate: refused: NULL buffer");
        return fmi2Error;
    }
    size_t needed = serialized_size(s, state, "fmi2SerializeFMUstate", &status);
    if (status > fmi2Warning) return status;
    if (size < needed) {
        LOG_ERROR(s, "fmi2SerializeFMUstate: refused: a buffer of %zu bytes; the state needs %zu "
                     "(fmi2SerializedFMUstateSize)", size, needed);
        return fmi2Error;
    }
    return track(s, inner.SerializeFMUstate(s->inner, state->inner, serializedState, needed));
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    shim_instance *s = c;
    shim_state *existing;
    fmi2FMUstate fresh = NULL;
    static const fmi2Byte empty[1] = {0};
    if (check_phase(s, ALLOWED_FMUstate, "fmi2DeSerializeFMUstate") != fmi2OK) return fmi2Error;
    if (!target_state(s, FMUstate, &existing, "fmi2DeSerializeFMUstate")) return fmi2Error;
    if (serializedState == NULL) {
        if (size > 0) {
            LOG_ERROR(s, "fmi2DeSerializeFMUstate: refused: NULL bytes");
            return fmi2Error;
        }
        serializedState = empty;
    }
    fmi2Status status = track(s, inner.DeSerializeFMUstate(s->inner, serializedState, size, &fresh));
    /* a refused byte string: deserializing has no instance in Python, so the shim logs why */
    if ((status = accept_state(s, status, fresh, "fmi2DeSerializeFMUstate", 0)) != fmi2OK) return status;
    return store_state(s, FMUstate, existing, fresh, "fmi2DeSerializeFMUstate");
}

/* --- stepping and status ------------------------------------------------------------------------ */

static int near(double t, double expected, double h) {
    return fabs(t - expected) <= TIME_TOLERANCE * fmax(fabs(expected), fabs(h));
}

/* fmi2OK when the step may start at t: finite, and where the last one ended (see the top). */
static fmi2Status check_time(shim_instance *s, double t, double h) {
    if (!isfinite(t)) {
        LOG_ERROR(s, "fmi2DoStep: refused: currentCommunicationPoint %g is not finite; the instance is "
                     "unchanged", t);
        return fmi2Error;
    }
    if (!s->time_known || near(t, s->time, h) || (s->discarded && near(t, s->after_discard, h))) return fmi2OK;
    LOG_ERROR(s, "fmi2DoStep: refused: currentCommunicationPoint %.17g is not %.17g, where the last step "
                 "ended (or the start time, or the time of the state set last); the instance is unchanged",
              t, s->time);
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    shim_instance *s = c;
    if (check_phase(s, ALLOWED_DoStep, "fmi2DoStep") != fmi2OK) return fmi2Error;
    if (check_time(s, currentCommunicationPoint, communicationStepSize) != fmi2OK) return fmi2Error;
    fmi2Status status = track(s, inner.DoStep(s->inner, currentCommunicationPoint, communicationStepSize,
                                              noSetFMUStatePriorToCurrentPoint));
    double end = currentCommunicationPoint + communicationStepSize;
    if (status <= fmi2Warning) {
        s->time = end;
        s->time_known = 1;
        s->discarded = 0;
    } else if (status == fmi2Discard && isfinite(end)) { /* not taken: the same point, or the next */
        s->after_discard = end;
        s->discarded = 1;
    }
    return status;
}
FORWARD(CancelStep, ALLOWED_Other, (fmi2Component c), (s->inner))
FORWARD(GetDirectionalDerivative, ALLOWED_Other,
        (fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
         const fmi2ValueReference vKnown_ref[], size_t nKnown, const fmi2Real dvKnown[],
         fmi2Real dvUnknown[]),
        (s->inner, vUnknown_ref, nUnknown, vKnown_ref, nKnown, dvKnown, dvUnknown))
FORWARD(SetRealInputDerivatives, ALLOWED_Other,
        (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer order[],
         const fmi2Real value[]),
        (s->inner, vr, nvr, order, value))
FORWARD(GetRealOutputDerivatives, ALLOWED_Other,
        (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer order[],
         fmi2Real value[]),
        (s->inner, vr, nvr, order, value))

#define STATUS_GETTER(Name, Type)                                                                \
    FORWARD(Get##Name, ALLOWED_Other, (fmi2Component c, const fmi2StatusKind kind, Type *value), (s->inner, kind, value))

STATUS_GETTER(Status, fmi2Status)
STATUS_GETTER(RealStatus, fmi2Real)
STATUS_GETTER(IntegerStatus, fmi2Integer)
STATUS_GETTER(BooleanStatus, fmi2Boolean)
STATUS_GETTER(StringStatus, fmi2String)
