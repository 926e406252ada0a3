/* FMI 2.0 co-simulation shim in front of pythonfmu's binary.
 *
 * `heartlander build` compiles this file into binaries/linux64/<modelIdentifier>.so and keeps
 * pythonfmu's own binary beside it (SHIM_INNER_LIBRARY), which this shim loads with dlopen and
 * calls for every FMI function. It adds four things:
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
 * The phase checks, the FMU state calls and the time of each step are written once for both
 * shims in shim_tracking.h (with call_checks.h, shared with the container guard); this file
 * includes it in FMI 2.0's names. The model's guid, identifier and fixed variables come from
 * shim_model.h, written at build time from the model description.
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
#include "call_checks.h"     /* INNER_API, TIME_TOLERANCE, the tombstone */

#define MESSAGE_SIZE FMI2_LOG_MESSAGE_SIZE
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

INNER_API(fmi2); /* call_checks.h */

/* pythonfmu 0.7.0's binary keeps its Python state in a static shared_ptr and releases it again
 * from a library destructor (finalizePythonInterpreter): at exit() the static is destroyed
 * first, by an exit handler, and the destructor then releases the freed control block a second
 * time, corrupting the heap ("corrupted double-linked list", "free(): corrupted unsorted
 * chunks"; the binary is never unloaded before exit, its C++ unique symbols make it
 * RTLD_NODELETE). The shim calls that finalizer itself from an exit handler registered after
 * the binary's, hence run before it: the static is then empty, and both later releases do
 * nothing. Its offset in this very binary is found at build time (SHIM_INNER_FINALIZER, 0 if
 * absent); shim_tracking.h calls it at exit (arrange_finalizer). */
static shim_finalizer find_finalizer(void *handle) {
    struct link_map *map = NULL;
    Dl_info found;
    if (SHIM_INNER_FINALIZER == 0 || dlinfo(handle, RTLD_DI_LINKMAP, &map) != 0 || map == NULL) return NULL;
    void *address = (void *)(map->l_addr + SHIM_INNER_FINALIZER);
    if (!dladdr(address, &found) || found.dli_fbase != (void *)map->l_addr) return NULL; /* not in that binary */
    return (shim_finalizer)address;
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

/* The phases, the FMU states and the time of each step, as the FMI 3.0 shim tracks them. */
#define FMI_NAME(fmi2_name, fmi3_name) fmi2_name
#include "shim_tracking.h"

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
    free_states(s);
    /* after fmi2Fatal pythonfmu has released the Python instance already; freeing it again
     * would crash the host, so that instance is left (a small leak instead of a crash) */
    if (s->phase != FATAL) inner.FreeInstance(s->inner);
    free(s->callbacks);
    if (s->resources_fd >= 0) close(s->resources_fd);
    s->resources_fd = -1;
    s->callbacks = NULL;
    s->inner = NULL;
    s->freed = 1; /* the tombstone: s and its name stay, so that a later call is refused */
}

/* The calls that only check the phase and forward. FORWARD defines fmi2<Name>(PARAMETERS), which
 * runs in the phases `allowed` and passes ARGUMENTS on to pythonfmu's fmi2<Name>; TRANSITION
 * (shim_tracking.h) defines a life-cycle call fmi2<Name>(c), which on success moves the instance
 * to phase `next`. */
#define FORWARD(Name, allowed, PARAMETERS, ARGUMENTS)                                            \
    fmi2Status fmi2##Name PARAMETERS {                                                           \
        shim_instance *s = c;                                                                    \
        if (check_phase(s, allowed, "fmi2" #Name) != fmi2OK) return fmi2Error;                   \
        return track(s, inner.Name ARGUMENTS);                                                   \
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

/* --- stepping and status ------------------------------------------------------------------------ */

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    shim_instance *s = c;
    if (check_phase(s, ALLOWED_DoStep, "fmi2DoStep") != fmi2OK) return fmi2Error;
    if (check_time(s, currentCommunicationPoint, communicationStepSize) != fmi2OK) return fmi2Error;
    fmi2Status status = track(s, inner.DoStep(s->inner, currentCommunicationPoint, communicationStepSize,
                                              noSetFMUStatePriorToCurrentPoint));
    step_taken(s, status, currentCommunicationPoint + communicationStepSize);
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
