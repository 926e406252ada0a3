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
 * 5. No abort at exit: see find_finalizer.
 *
 * 3 and 4 are the FMI 2.0 shim's own code, shim_tracking.h, included here in FMI 3.0's names.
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

typedef struct {
    const char *type; /* the FMI 3.0 setter's type: "Float64", "Int32", "UInt64", "Boolean", ... */
    fmi3ValueReference vr;
    const char *name;
} shim_variable;

#include "shim_model.h" /* SHIM_MODEL_IDENTIFIER, SHIM_GUID, SHIM_INNER_LIBRARY, SHIM_LIFE_CYCLE_MODULE, SHIM_FIXED[] */
#include "shim_life_cycle.h" /* enum phase, PHASE_NAMES[], ALLOWED_<call> */
#include "shim_forward3.h" /* INNER_FUNCTIONS(X): the calls taken from pythonfmu3's binary */
#include "call_checks.h"   /* INNER_API, TIME_TOLERANCE, the tombstone */

#define MESSAGE_SIZE 8192
#define PATH_SIZE 4096

/* --- pythonfmu3's binary -------------------------------------------------------------------- */

INNER_API(fmi3); /* call_checks.h, with shim_forward3.h's INNER_FUNCTIONS */

/* pythonfmu3's binary keeps its Python state (PyState, whose thread starts and ends the
 * interpreter) in a static shared_ptr and releases it again from a library destructor
 * (finalizePythonInterpreter, exported): at exit() the static is destroyed first, by an exit
 * handler, and the destructor then assigns to the destroyed shared_ptr, releasing its control
 * block twice (the process aborts, "free(): double free detected" or a corrupted heap). The shim
 * calls the finalizer itself from an exit handler registered after the binary's static
 * constructor, hence run before its destructor: the static is then empty, and both later
 * releases do nothing (shim_tracking.h: arrange_finalizer). */
static shim_finalizer find_finalizer(void *handle) {
    return (shim_finalizer)dlsym(handle, "finalizePythonInterpreter");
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

/* The phases, the FMU states and the time of each step, as the FMI 2.0 shim tracks them. */
#define FMI_NAME(fmi2_name, fmi3_name) fmi3_name
#include "shim_tracking.h"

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
    free_states(s);
    if (s->phase != FATAL) inner.FreeInstance(s->inner);
    if (s->resources_fd >= 0) close(s->resources_fd);
    s->resources_fd = -1;
    s->log = NULL;
    s->inner = NULL;
    s->freed = 1; /* the tombstone, as in fmi2_shim.c */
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

/* --- stepping -------------------------------------------------------------------------------- */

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
    step_taken(s, status, currentCommunicationPoint + communicationStepSize);
    return status;
}

/* --- everything else: written from the FMI 3.0 headers ---------------------------------------- */

#define FORWARD_BODY(Name, CHECK, ARGUMENTS)                                                     \
    shim_instance *s = instance;                                                                 \
    if ((CHECK) != fmi3OK) return fmi3Error;                                                     \
    return track(s, inner.Name ARGUMENTS);

#include "shim_forward3_calls.h"
