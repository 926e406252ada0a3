/* FMI 2.0 co-simulation guard in front of fmu-manipulation-toolbox's container binary.
 *
 * `heartlander build` compiles this file into binaries/linux64/<modelIdentifier>.so of the
 * closed-loop FMU and keeps the toolbox's container.so beside it (GUARD_INNER_LIBRARY), which
 * this guard loads with dlopen and calls. container.so trusts its caller; the guard refuses,
 * with fmi2Error and a logged message, what would crash or hang it:
 *
 * - a value reference the model description does not declare for that type (container.so
 *   indexes its ports with it unchecked), a set of a variable that is neither a parameter nor
 *   an input, a fixed parameter set after fmi2ExitInitializationMode, NULL arrays;
 * - fmi2DoStep with a currentCommunicationPoint that is not finite or not where the last step
 *   ended, or a step size that is not in (0, GUARD_MAX_STEP] (container.so loops over its
 *   internal steps up to the end: NaN or inf never ends);
 * - fmi2SetupExperiment with a start time beyond GUARD_MAX_START_TIME or NaN, a stop time that
 *   is not finite or before the start;
 * - a call outside the FMI 2.0 life cycle: the phases and the phases each call is allowed in
 *   are the FMUs' own (fmu_common/life_cycle.py, shim_life_cycle.h);
 * - any call on a freed instance, fmi2FreeInstance again included: a freed instance keeps a
 *   small tombstone (its name and a flag) for the life of the process;
 * - the FMU state and derivative calls, which the container does not provide.
 *
 * A host that gives no allocateMemory/freeMemory (this FMU declares
 * canNotUseMemoryManagementFunctions) has calloc and free passed on in their place: container.so
 * hands them to the FMUs inside, and calls through a NULL one otherwise.
 *
 * The phase check, the tombstone, the time tolerance, the life-cycle transitions and the loading
 * of container.so are the FMUs' shims' own (fmu_common/shim/call_checks.h).
 *
 * container.so's messages reach the host through fmi2_log.h (every '%' escaped), except the
 * "Solver configure...." line its solver_new logs at error level each time it is instantiated
 * before anything is configured: it reports no error.
 *
 * The guid, identifier, step bounds and variables come from guard_model.h, written at build time
 * from the container's model description (orchestration/cosim/container_guard.py).
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmi2_log.h"

#define SETTABLE 1u /* a parameter or an input */
#define FIXED 2u    /* variability fixed or constant: no set after initialization */

typedef struct {
    fmi2ValueReference vr;
    unsigned flags;
    const char *name;
} guard_variable;

#include "guard_model.h" /* GUARD_MODEL_IDENTIFIER, GUARD_GUID, GUARD_INNER_LIBRARY, GUARD_<TYPE>S[] */
#include "shim_life_cycle.h" /* enum phase, PHASE_NAMES[], ALLOWED_<call> */
#include "call_checks.h"     /* as the FMUs' shims: phases, tombstones, TIME_TOLERANCE, loading */

#define PATH_SIZE 4096
#define SOLVER_NOTICE "Solver configure...."

/* --- container.so ------------------------------------------------------------------------------ */

#define INNER_FUNCTIONS(X)                                                                     \
    X(Instantiate) X(FreeInstance) X(SetDebugLogging) X(SetupExperiment)                       \
    X(EnterInitializationMode) X(ExitInitializationMode) X(Terminate) X(Reset) X(GetReal)      \
    X(GetInteger) X(GetBoolean) X(GetString) X(SetReal) X(SetInteger) X(SetBoolean)            \
    X(SetString) X(DoStep) X(GetRealStatus) X(GetBooleanStatus)

INNER_API(fmi2); /* call_checks.h */

static int load_inner(char *why, size_t size) {
    Dl_info info;
    char file[PATH_SIZE + 256];
    if (!dladdr((void *)&load_inner, &info) || info.dli_fname == NULL) {
        snprintf(why, size, "cannot locate the FMU's binary");
        return 0;
    }
    snprintf(file, sizeof file, "%s", info.dli_fname);
    char *slash = strrchr(file, '/');
    snprintf(slash ? slash + 1 : file, sizeof file - (slash ? (size_t)(slash + 1 - file) : 0), "%s",
             GUARD_INNER_LIBRARY);
    void *handle = open_inner(file, "the container's binary", why, size);
    if (handle == NULL) return 0;
    INNER_FUNCTIONS(RESOLVE_FMI2)
    /* Pinned: a host that unloads the FMU after fmi2FreeInstance (fmpy does) and calls it again
     * reaches the tombstone instead of unmapped code. */
    if (dlopen(info.dli_fname, RTLD_NOW | RTLD_NOLOAD | RTLD_NODELETE) == NULL) {
        snprintf(why, size, "cannot pin the FMU's binary: %s", dlerror());
        return 0;
    }
    inner_loaded = 1;
    return 1;
}

/* --- instances ------------------------------------------------------------------------------------ */

typedef struct {
    fmi2Component inner;
    fmi2CallbackFunctions callbacks;       /* our copy of the host's */
    fmi2CallbackFunctions inner_callbacks; /* what container.so gets: its messages pass inner_logger */
    char *name;
    enum phase phase;
    double time; /* where the next step starts, when time_known */
    int time_known;
    int freed; /* fmi2FreeInstance was called: every later call is refused */
} guard_instance;

#define LOG_ERROR(g, ...) fmi2_log(&(g)->callbacks, (g)->name, fmi2Error, __VA_ARGS__)

/* container.so calls its logger with the format "%s" and its message as the argument. */
static void inner_logger(fmi2ComponentEnvironment environment, fmi2String instanceName, fmi2Status status,
                         fmi2String category, fmi2String format, ...) {
    const guard_instance *g = environment;
    char message[FMI2_LOG_MESSAGE_SIZE];
    va_list args;
    va_start(args, format);
    vsnprintf(message, sizeof message, format ? format : "", args);
    va_end(args);
    if (g == NULL || (status == fmi2Error && strcmp(message, SOLVER_NOTICE) == 0)) return;
    fmi2_pass_message(&g->callbacks, instanceName ? instanceName : g->name, status, category, message);
}

static fmi2Status track(guard_instance *g, fmi2Status status) {
    if (status == fmi2Fatal) g->phase = FATAL;
    return status;
}

/* Whether g is usable by `function` now; logs why not (a freed instance's host callbacks may be
 * gone with it, so that goes to stderr). */
static int allowed(guard_instance *g, unsigned phases, const char *function) {
    char why[256];
    if (g == NULL) {
        fprintf(stderr, "%s: %s: refused: the instance is NULL\n", GUARD_MODEL_IDENTIFIER, function);
        return 0;
    }
    if (g->freed) {
        say_freed(g->name, function, "fmi2FreeInstance");
        return 0;
    }
    if (phase_refusal(g->phase, phases, "fmi2FreeInstance", "FMI 2.0", why, sizeof why) == NULL) return 1;
    LOG_ERROR(g, "%s: refused: %s", function, why);
    return 0;
}

/* --- FMI functions ---------------------------------------------------------------------------- */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

/* Why these arguments cannot make an instance, or NULL when they can. */
static const char *bad_instantiation(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                                     fmi2String fmuResourceLocation) {
    if (instanceName == NULL || instanceName[0] == '\0') return "the instance name is NULL or empty";
    if (fmuType != fmi2CoSimulation) return "only co-simulation (fmi2CoSimulation) is provided";
    if (fmuGUID == NULL || strcmp(fmuGUID, GUARD_GUID) != 0) return "the guid is not this FMU's (" GUARD_GUID ")";
    if (fmuResourceLocation == NULL || fmuResourceLocation[0] == '\0') return "the resource location is NULL or empty";
    return NULL;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    char why[FMI2_LOG_MESSAGE_SIZE] = "";
    const char *name = instanceName && instanceName[0] ? instanceName : GUARD_MODEL_IDENTIFIER;
    const char *bad = functions == NULL ? "the callback functions are NULL"
                                        : bad_instantiation(instanceName, fmuType, fmuGUID, fmuResourceLocation);
    if (bad != NULL) {
        fmi2_log(functions, name, fmi2Error, "fmi2Instantiate: refused: %s", bad);
        return NULL;
    }
    pthread_mutex_lock(&load_lock);
    int ready = inner_loaded || load_inner(why, sizeof why);
    pthread_mutex_unlock(&load_lock);
    guard_instance *g = ready ? calloc(1, sizeof *g) : NULL;
    if (g != NULL && (g->name = strdup(name)) == NULL) {
        free(g);
        g = NULL;
    }
    if (g == NULL) {
        fmi2_log(functions, name, fmi2Error, "fmi2Instantiate: %s", ready ? "out of memory" : why);
        return NULL;
    }
    g->callbacks = *functions;
    g->inner_callbacks = *functions;
    g->inner_callbacks.logger = inner_logger;
    g->inner_callbacks.stepFinished = NULL;
    g->inner_callbacks.componentEnvironment = g;
    if (functions->allocateMemory == NULL || functions->freeMemory == NULL) {
        /* container.so hands them on to the FMUs inside, which call them; this FMU needs none
         * from the host (canNotUseMemoryManagementFunctions) */
        g->inner_callbacks.allocateMemory = calloc;
        g->inner_callbacks.freeMemory = free;
    }
    g->phase = INSTANTIATED;
    g->inner = inner.Instantiate(instanceName, fmuType, fmuGUID, fmuResourceLocation, &g->inner_callbacks,
                                 visible, loggingOn);
    if (g->inner == NULL) { /* container.so logged why */
        free(g->name);
        free(g);
        return NULL;
    }
    return g;
}

void fmi2FreeInstance(fmi2Component c) {
    guard_instance *g = c;
    if (g == NULL) return;
    if (g->freed) {
        fprintf(stderr, "%s: fmi2FreeInstance: refused: the instance was freed already\n", g->name);
        return;
    }
    inner.FreeInstance(g->inner);
    g->inner = NULL;
    g->freed = 1; /* the tombstone: g and its name stay, so that a later call is refused */
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    guard_instance *g = c;
    if (!allowed(g, ALLOWED_Other, "fmi2SetDebugLogging")) return fmi2Error;
    if (nCategories > 0 && categories == NULL) {
        LOG_ERROR(g, "fmi2SetDebugLogging: refused: %zu categories in a NULL array", nCategories);
        return fmi2Error;
    }
    return track(g, inner.SetDebugLogging(g->inner, loggingOn, nCategories, categories));
}

/* Why these experiment bounds are refused, or NULL. */
static const char *bad_experiment(fmi2Boolean toleranceDefined, fmi2Real tolerance, fmi2Real startTime,
                                  fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    if (!(fabs(startTime) <= GUARD_MAX_START_TIME)) return "the start time must be finite, |t| <= " GUARD_MAX_START_TIME_TEXT " s";
    if (stopTimeDefined && !(isfinite(stopTime) && stopTime >= startTime)) return "the stop time must be finite and not before the start time";
    if (toleranceDefined && !(isfinite(tolerance) && tolerance > 0)) return "the tolerance must be finite and positive";
    return NULL;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    guard_instance *g = c;
    if (!allowed(g, ALLOWED_SetupExperiment, "fmi2SetupExperiment")) return fmi2Error;
    const char *bad = bad_experiment(toleranceDefined, tolerance, startTime, stopTimeDefined, stopTime);
    if (bad != NULL) {
        LOG_ERROR(g, "fmi2SetupExperiment: refused: %s (start %g, stop %g, tolerance %g); the instance is "
                     "unchanged", bad, startTime, stopTime, tolerance);
        return fmi2Error;
    }
    fmi2Status status = track(g, inner.SetupExperiment(g->inner, toleranceDefined, tolerance, startTime,
                                                       stopTimeDefined, stopTime));
    if (status <= fmi2Warning) {
        g->time = startTime;
        g->time_known = 1;
    }
    return status;
}

/* allowed() in the statuses TRANSITION_CALL (call_checks.h) takes. */
static fmi2Status check_phase(guard_instance *g, unsigned phases, const char *function) {
    return allowed(g, phases, function) ? fmi2OK : fmi2Error;
}

/* A life-cycle call fmi2<Name>(c), which on success moves the instance to phase `next`. */
#define TRANSITION(Name, phases, next) TRANSITION_CALL(fmi2, guard_instance, Name, phases, next)

TRANSITION(EnterInitializationMode, ALLOWED_EnterInitializationMode, INITIALIZATION)
TRANSITION(ExitInitializationMode, ALLOWED_ExitInitializationMode, STEPPING)
TRANSITION(Terminate, ALLOWED_Terminate, TERMINATED)
TRANSITION(Reset, ALLOWED_Reset, INSTANTIATED)

/* --- get and set ------------------------------------------------------------------------------- */

static const guard_variable *declared(const guard_variable *table, size_t count, fmi2ValueReference vr) {
    size_t low = 0, high = count;
    while (low < high) {
        size_t middle = low + (high - low) / 2;
        if (table[middle].vr == vr) return &table[middle];
        if (table[middle].vr < vr) low = middle + 1;
        else high = middle;
    }
    return NULL;
}

/* Whether the call may pass: phase, arrays, and every value reference declared (and settable). */
static int check_access(guard_instance *g, const guard_variable *table, size_t count, const char *type,
                        const fmi2ValueReference vr[], size_t nvr, const void *values, int set,
                        const char *function) {
    if (!allowed(g, set ? ALLOWED_Set : ALLOWED_Get, function)) return 0;
    if (nvr > 0 && (vr == NULL || values == NULL)) {
        LOG_ERROR(g, "%s: refused: NULL value references or values", function);
        return 0;
    }
    int initialized = g->phase == STEPPING || g->phase == ERROR || g->phase == TERMINATED;
    for (size_t i = 0; i < nvr; i++) {
        const guard_variable *variable = declared(table, count, vr[i]);
        const char *why = variable == NULL ? "is not declared for a %s variable of this FMU"
                          : !set ? NULL
                          : !(variable->flags & SETTABLE) ? "is not a parameter or an input: it cannot be set"
                          : initialized && (variable->flags & FIXED) ? "is a fixed parameter: it cannot change after fmi2ExitInitializationMode"
                          : NULL;
        if (why != NULL) {
            char what[256];
            snprintf(what, sizeof what, why, type);
            LOG_ERROR(g, "%s: refused: value reference %u%s%s%s %s; nothing was %s", function, (unsigned)vr[i],
                      variable ? " (" : "", variable ? variable->name : "", variable ? ")" : "", what,
                      set ? "set" : "read");
            return 0;
        }
    }
    return 1;
}

#define ACCESSORS(Name, Type, TABLE)                                                              \
    fmi2Status fmi2Get##Name(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,         \
                             Type value[]) {                                                     \
        guard_instance *g = c;                                                                    \
        if (!check_access(g, TABLE, TABLE##_COUNT, #Name, vr, nvr, value, 0, "fmi2Get" #Name))     \
            return fmi2Error;                                                                     \
        return track(g, inner.Get##Name(g->inner, vr, nvr, value));                              \
    }                                                                                             \
    fmi2Status fmi2Set##Name(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,         \
                             const Type value[]) {                                               \
        guard_instance *g = c;                                                                    \
        if (!check_access(g, TABLE, TABLE##_COUNT, #Name, vr, nvr, value, 1, "fmi2Set" #Name))     \
            return fmi2Error;                                                                     \
        return track(g, inner.Set##Name(g->inner, vr, nvr, value));                              \
    }

ACCESSORS(Real, fmi2Real, GUARD_REALS)
ACCESSORS(Integer, fmi2Integer, GUARD_INTEGERS)
ACCESSORS(Boolean, fmi2Boolean, GUARD_BOOLEANS)
ACCESSORS(String, fmi2String, GUARD_STRINGS)

/* --- stepping and status ------------------------------------------------------------------------ */

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    guard_instance *g = c;
    double t = currentCommunicationPoint, h = communicationStepSize;
    if (!allowed(g, ALLOWED_DoStep, "fmi2DoStep")) return fmi2Error;
    if (!(h > 0 && h <= GUARD_MAX_STEP)) {
        LOG_ERROR(g, "fmi2DoStep: refused: the step size %g is not in (0, " GUARD_MAX_STEP_TEXT "] s; the "
                     "instance is unchanged", h);
        return fmi2Error;
    }
    if (!isfinite(t) || (g->time_known && !near(t, g->time, h))) {
        LOG_ERROR(g, "fmi2DoStep: refused: currentCommunicationPoint %.17g is not %.17g, where the last step "
                     "ended (or the start time); the instance is unchanged", t, g->time);
        return fmi2Error;
    }
    fmi2Status status = track(g, inner.DoStep(g->inner, t, h, noSetFMUStatePriorToCurrentPoint));
    if (status <= fmi2Warning) {
        g->time = t + h;
        g->time_known = 1;
    }
    return status;
}

/* fmi2Get<Name>Status(c, kind, value): container.so answers only the one status kind KIND. */
#define STATUS_CALL(Name, Type, KIND)                                                            \
    fmi2Status fmi2Get##Name##Status(fmi2Component c, const fmi2StatusKind kind, Type *value) {  \
        guard_instance *g = c;                                                                   \
        if (!allowed(g, ALLOWED_Other, "fmi2Get" #Name "Status")) return fmi2Error;              \
        if (kind != KIND || value == NULL) {                                                     \
            LOG_ERROR(g, "fmi2Get" #Name "Status: refused: only " #KIND ", into a non-NULL value"); \
            return fmi2Error;                                                                    \
        }                                                                                        \
        return track(g, inner.Get##Name##Status(g->inner, kind, value));                        \
    }

STATUS_CALL(Real, fmi2Real, fmi2LastSuccessfulTime)
STATUS_CALL(Boolean, fmi2Boolean, fmi2Terminated)

/* The calls the container does not provide (its model description says so): refused here, so that
 * no argument reaches container.so. */
#define NOT_PROVIDED(Name, PARAMETERS)                                                           \
    fmi2Status fmi2##Name PARAMETERS {                                                           \
        guard_instance *g = c;                                                                   \
        if (!allowed(g, ALLOWED_Other, "fmi2" #Name)) return fmi2Error;                          \
        LOG_ERROR(g, "fmi2" #Name ": refused: the container FMU does not provide it");           \
        return fmi2Error;                                                                        \
    }

NOT_PROVIDED(GetFMUstate, (fmi2Component c, fmi2FMUstate *FMUstate))
NOT_PROVIDED(SetFMUstate, (fmi2Component c, fmi2FMUstate FMUstate))
NOT_PROVIDED(FreeFMUstate, (fmi2Component c, fmi2FMUstate *FMUstate))
NOT_PROVIDED(SerializedFMUstateSize, (fmi2Component c, fmi2FMUstate FMUstate, size_t *size))
NOT_PROVIDED(SerializeFMUstate, (fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte bytes[], size_t size))
NOT_PROVIDED(DeSerializeFMUstate, (fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate *FMUstate))
NOT_PROVIDED(GetDirectionalDerivative,
             (fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
              const fmi2ValueReference vKnown_ref[], size_t nKnown, const fmi2Real dvKnown[], fmi2Real dvUnknown[]))
NOT_PROVIDED(SetRealInputDerivatives, (fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]))
NOT_PROVIDED(GetRealOutputDerivatives, (fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]))
NOT_PROVIDED(CancelStep, (fmi2Component c))
NOT_PROVIDED(GetStatus, (fmi2Component c, const fmi2StatusKind kind, fmi2Status *value))
NOT_PROVIDED(GetIntegerStatus, (fmi2Component c, const fmi2StatusKind kind, fmi2Integer *value))
NOT_PROVIDED(GetStringStatus, (fmi2Component c, const fmi2StatusKind kind, fmi2String *value))
