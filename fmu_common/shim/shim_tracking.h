/* The instance tracking of the FMI 2.0 and 3.0 shims (fmi2_shim.c, fmi3_shim.c), written once.
 *
 * Each shim includes this file once, after call_checks.h (its INNER_API) and its shim_state,
 * shim_instance, LOG_ERROR and find_finalizer, with FMI_NAME(fmi2_name, fmi3_name) defined to
 * pick its own version's name of a type, status, call or message word. The two versions' calls have the same arguments and rules; only the
 * names differ. It holds:
 *
 * - the phase each call is allowed in (check_phase), and Fatal from the binary behind (track);
 * - the FMU state calls: states are wrapped and tracked per instance, so that a free sets the
 *   caller's pointer to NULL and ignores NULL or unknown states, a get or deserialize into an
 *   existing state replaces its content (no leak), a refused state reaches the host as Error
 *   (slave_state.c), and a set takes the phase and time Python restored with the state;
 * - the time each step starts at (check_time, step_taken);
 * - SetDebugLogging, which refuses a NULL category before the binary behind reads it;
 * - loading the binary behind from the shim's own folder.
 */
#ifndef SHIM_TRACKING_H
#define SHIM_TRACKING_H

#include <stdlib.h>
#include <string.h>

#include "call_checks.h"
#include "slave_state.h"

#define SHIM_FMI(name) FMI_NAME(fmi2##name, fmi3##name) /* fmi2OK or fmi3OK, fmi2Status or fmi3Status */
#define SHIM_TEXT_(x) #x
#define SHIM_TEXT(x) SHIM_TEXT_(x)
#define SHIM_CALL(fmi2_name, fmi3_name) FMI_NAME(fmi2_name, fmi3_name) /* an FMI function's name */
#define SHIM_CALL_TEXT(fmi2_name, fmi3_name) SHIM_TEXT(SHIM_CALL(fmi2_name, fmi3_name))
#define INNER_STATE_CALL(fmi2_name, fmi3_name) inner.FMI_NAME(fmi2_name, fmi3_name)

typedef SHIM_FMI(Status) fmi_status;
typedef FMI_NAME(fmi2FMUstate, fmi3FMUState) fmu_state;
typedef FMI_NAME(fmi2Component, fmi3Instance) fmi_instance;

#define STATE_WORD FMI_NAME("FMUstate", "FMUState")
#define FREE_INSTANCE FMI_NAME("fmi2FreeInstance", "fmi3FreeInstance")
#define FREE_INNER_STATE INNER_STATE_CALL(FreeFMUstate, FreeFMUState)

/* A life-cycle call in the shim's FMI version (call_checks.h: TRANSITION_CALL). */
#define TRANSITION(Name, allowed, next) TRANSITION_CALL(FMI_NAME(fmi2, fmi3), shim_instance, Name, allowed, next)

/* --- the binary behind --------------------------------------------------------------------- */

/* The folder this shim was loaded from (binaries/<platform>), without a trailing slash. */
static int own_folder(char *folder, size_t size) {
    Dl_info info;
    if (!dladdr((void *)&own_folder, &info) || info.dli_fname == NULL) return 0;
    snprintf(folder, size, "%s", info.dli_fname);
    char *slash = strrchr(folder, '/');
    if (slash == NULL) snprintf(folder, size, ".");
    else *slash = '\0';
    return 1;
}

static shim_finalizer inner_finalizer = NULL;

static void finalize_inner(void) {
    shim_finalizer finalizer = inner_finalizer;
    inner_finalizer = NULL;
    if (finalizer != NULL) finalizer();
}

/* `finalizer` (the shim's find_finalizer: the binary behind would release its Python state twice
 * at exit) called from an exit handler registered after the binary's, hence run before it. The
 * shim pins itself so that its handler runs at exit only, not when a host unloads it. */
static void arrange_finalizer(shim_finalizer finalizer) {
    Dl_info self;
    if (finalizer == NULL || !dladdr((void *)&finalize_inner, &self) ||
        dlopen(self.dli_fname, RTLD_NOW | RTLD_NOLOAD | RTLD_NODELETE) == NULL) return;
    inner_finalizer = finalizer;
    atexit(finalize_inner);
}

/* pythonfmu's (pythonfmu3's) binary, SHIM_INNER_LIBRARY in `folder`, with its finalizer arranged;
 * 0 with why. */
static int load_inner(const char *folder, char *why, size_t size) {
    char file[PATH_SIZE + 256];
    snprintf(file, sizeof file, "%s/%s", folder, SHIM_INNER_LIBRARY);
    void *handle = open_inner(file, FMI_NAME("pythonfmu's binary", "pythonfmu3's binary"), why, size);
    if (handle == NULL) return 0;
    INNER_FUNCTIONS(FMI_NAME(RESOLVE_FMI2, RESOLVE_FMI3))
    inner_loaded = 1;
    arrange_finalizer(find_finalizer(handle));
    return 1;
}

/* --- phases --------------------------------------------------------------------------------- */

/* A status from the binary behind: after Fatal its Python object is gone, so it is never called again. */
static fmi_status track(shim_instance *s, fmi_status status) {
    if (status == SHIM_FMI(Fatal)) s->phase = FATAL;
    return status;
}

/* Whether s was freed, saying so (call_checks.h). */
static int freed(const shim_instance *s, const char *function) {
    if (!s->freed) return 0;
    say_freed(s->name, function, FREE_INSTANCE);
    return 1;
}

/* OK when `function` may run in the current phase (a bit of `allowed` per phase), else logs why
 * and gives Error. */
static fmi_status check_phase(shim_instance *s, unsigned allowed, const char *function) {
    char why[256];
    if (s == NULL || freed(s, function)) return SHIM_FMI(Error);
    if (phase_refusal(s->phase, allowed, FREE_INSTANCE, FMI_NAME("FMI 2.0", "FMI 3.0"), why, sizeof why) == NULL)
        return SHIM_FMI(OK);
    LOG_ERROR(s, "%s: refused: %s", function, why);
    return SHIM_FMI(Error);
}

fmi_status SHIM_CALL(fmi2SetDebugLogging, fmi3SetDebugLogging)(fmi_instance instance, SHIM_FMI(Boolean) loggingOn,
                                                               size_t nCategories,
                                                               const SHIM_FMI(String) categories[]) {
    shim_instance *s = instance;
    const char *function = SHIM_CALL_TEXT(fmi2SetDebugLogging, fmi3SetDebugLogging);
    if (check_phase(s, ALLOWED_Other, function) != SHIM_FMI(OK)) return SHIM_FMI(Error);
    for (size_t i = 0; i < nCategories; i++) {
        if (categories == NULL || categories[i] == NULL) {
            LOG_ERROR(s, "%s: refused: %s with nCategories = %zu; logging is unchanged", function,
                      categories == NULL ? "categories is NULL" : "a category is NULL", nCategories);
            return SHIM_FMI(Error);
        }
    }
    return track(s, inner.SetDebugLogging(s->inner, loggingOn, nCategories, categories));
}

/* --- the states' phase and time --------------------------------------------------------------- */

/* After a restored state: the instance takes the phase and time Python restored with it, as
 * fmu_common.life_cycle.saved_life_cycle(state) gives them (the FMU's own copy, imported under
 * its namespace: SHIM_LIFE_CYCLE_MODULE); unchanged when it cannot say. */
static void restored_life_cycle(shim_instance *s, fmu_state state) {
    int phase = -1;
    double time = 0.0;
    if (!shim_saved_life_cycle(state, SHIM_LIFE_CYCLE_MODULE, &phase, &time) || phase >= FATAL) return;
    s->phase = (enum phase)phase;
    s->time = time;
    s->time_known = 1;
    s->discarded = 0;
}

/* OK when the step may start at t: finite, and where the last one ended (the start time before
 * the first, the restored time after a set state), within TIME_TOLERANCE. */
static fmi_status check_time(shim_instance *s, double t, double h) {
    const char *function = SHIM_CALL_TEXT(fmi2DoStep, fmi3DoStep);
    if (!isfinite(t)) {
        LOG_ERROR(s, "%s: refused: currentCommunicationPoint %g is not finite; the instance is unchanged",
                  function, t);
        return SHIM_FMI(Error);
    }
    if (!s->time_known || near(t, s->time, h) || (s->discarded && near(t, s->after_discard, h)))
        return SHIM_FMI(OK);
    LOG_ERROR(s, "%s: refused: currentCommunicationPoint %.17g is not %.17g, where the last step ended (or the "
                 "start time, or the time of the state set last); the instance is unchanged", function, t, s->time);
    return SHIM_FMI(Error);
}

/* After a step from t to `end` that returned `status`: where the next one starts. */
static void step_taken(shim_instance *s, fmi_status status, double end) {
    if (status <= SHIM_FMI(Warning)) {
        s->time = end;
        s->time_known = 1;
        s->discarded = 0;
    } else if (status == SHIM_FMI(Discard) && isfinite(end)) { /* not taken: the same point, or the next */
        s->after_discard = end;
        s->discarded = 1;
    }
}

/* --- the states themselves ------------------------------------------------------------------------ */

static shim_state *find_state(shim_instance *s, fmu_state state) {
    for (shim_state *known = s->states; known != NULL; known = known->next) {
        if ((fmu_state)known == state) return known;
    }
    return NULL;
}

/* Every live state of a freed instance, with their inner states. */
static void free_states(shim_instance *s) {
    for (shim_state *state = s->states, *next; state != NULL; state = next) {
        next = state->next;
        if (state->inner != NULL) FREE_INNER_STATE(s->inner, &state->inner);
        free(state);
    }
    s->states = NULL;
}

/* The existing state *state names (NULL if none); 0 when *state is neither NULL nor ours. */
static int target_state(shim_instance *s, fmu_state *state, shim_state **found, const char *function) {
    *found = NULL;
    if (state == NULL) {
        LOG_ERROR(s, "%s: refused: %s is NULL", function, STATE_WORD);
        return 0;
    }
    if (*state == NULL) return 1;
    if ((*found = find_state(s, *state)) == NULL) {
        LOG_ERROR(s, "%s: refused: *%s is not a live state of this instance (freed already, or from another "
                     "instance)", function, STATE_WORD);
        return 0;
    }
    return 1;
}

/* Puts the fresh inner state into *state: into the existing wrapper (freeing its old content)
 * or into a new one. */
static fmi_status store_state(shim_instance *s, fmu_state *state, shim_state *existing, fmu_state fresh,
                              const char *function) {
    if (existing == NULL) {
        if ((existing = calloc(1, sizeof *existing)) == NULL) {
            FREE_INNER_STATE(s->inner, &fresh);
            LOG_ERROR(s, "%s: out of memory", function);
            return SHIM_FMI(Error);
        }
        existing->next = s->states;
        s->states = existing;
        *state = existing;
    } else if (existing->inner != NULL) {
        FREE_INNER_STATE(s->inner, &existing->inner);
    }
    existing->inner = fresh;
    return SHIM_FMI(OK);
}

/* After a call that made `fresh`: OK when it is a usable state, else frees it and logs why unless
 * the slave `logged` it (the instance and any existing state are unchanged). */
static fmi_status accept_state(shim_instance *s, fmi_status status, fmu_state fresh, const char *function,
                               int logged) {
    char reason[MESSAGE_SIZE];
    if (status > SHIM_FMI(Warning)) {
        if (status != SHIM_FMI(Fatal) && fresh != NULL) FREE_INNER_STATE(s->inner, &fresh);
        return status;
    }
    if (shim_state_refusal(fresh, reason, sizeof reason)) {
        if (fresh != NULL) FREE_INNER_STATE(s->inner, &fresh);
        if (!logged) LOG_ERROR(s, "%s: refused: %s; the instance is unchanged", function, reason);
        return SHIM_FMI(Error);
    }
    return SHIM_FMI(OK);
}

/* The state FMUstate names, if it is ours and usable; logs why not. */
static shim_state *usable_state(shim_instance *s, fmu_state FMUstate, const char *function) {
    char reason[MESSAGE_SIZE];
    if (check_phase(s, ALLOWED_FMUstate, function) != SHIM_FMI(OK)) return NULL;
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

/* The length of the state's byte string, from the binary behind; 0 with a logged message when it
 * cannot be serialized (the slave gives b"" then). */
static size_t serialized_size(shim_instance *s, shim_state *state, const char *function, fmi_status *status) {
    size_t size = 0; /* pythonfmu leaves it unset when it fails */
    *status = track(s, INNER_STATE_CALL(SerializedFMUstateSize, SerializedFMUStateSize)(s->inner, state->inner,
                                                                                         &size));
    if (*status > SHIM_FMI(Warning)) return 0;
    if (size == 0) {
        LOG_ERROR(s, "%s: the state could not be serialized", function);
        *status = SHIM_FMI(Error);
    }
    return size;
}

/* --- the FMU state calls -------------------------------------------------------------------------- */

fmi_status SHIM_CALL(fmi2GetFMUstate, fmi3GetFMUState)(fmi_instance instance, fmu_state *FMUstate) {
    shim_instance *s = instance;
    const char *function = SHIM_CALL_TEXT(fmi2GetFMUstate, fmi3GetFMUState);
    shim_state *existing;
    fmu_state fresh = NULL;
    if (check_phase(s, ALLOWED_FMUstate, function) != SHIM_FMI(OK)) return SHIM_FMI(Error);
    if (!target_state(s, FMUstate, &existing, function)) return SHIM_FMI(Error);
    fmi_status status = track(s, INNER_STATE_CALL(GetFMUstate, GetFMUState)(s->inner, &fresh));
    /* a failed save: the slave logged why */
    if ((status = accept_state(s, status, fresh, function, 1)) != SHIM_FMI(OK)) return status;
    return store_state(s, FMUstate, existing, fresh, function);
}

fmi_status SHIM_CALL(fmi2SetFMUstate, fmi3SetFMUState)(fmi_instance instance, fmu_state FMUstate) {
    shim_instance *s = instance;
    const char *function = SHIM_CALL_TEXT(fmi2SetFMUstate, fmi3SetFMUState);
    char reason[MESSAGE_SIZE];
    if (check_phase(s, ALLOWED_FMUstate, function) != SHIM_FMI(OK)) return SHIM_FMI(Error);
    shim_state *state = FMUstate ? find_state(s, FMUstate) : NULL;
    if (state == NULL) {
        LOG_ERROR(s, "%s: refused: not a live state of this instance (NULL, freed already, or from another "
                     "instance); the instance is unchanged", function);
        return SHIM_FMI(Error);
    }
    fmi_status status = track(s, INNER_STATE_CALL(SetFMUstate, SetFMUState)(s->inner, state->inner));
    if (status > SHIM_FMI(Warning)) return status;
    if (shim_state_refusal(state->inner, reason, sizeof reason)) return SHIM_FMI(Error); /* the slave logged it */
    restored_life_cycle(s, state->inner);
    return status;
}

fmi_status SHIM_CALL(fmi2FreeFMUstate, fmi3FreeFMUState)(fmi_instance instance, fmu_state *FMUstate) {
    shim_instance *s = instance;
    const char *function = SHIM_CALL_TEXT(fmi2FreeFMUstate, fmi3FreeFMUState);
    if (s != NULL && freed(s, function)) return SHIM_FMI(Error);
    if (FMUstate == NULL || *FMUstate == NULL) return SHIM_FMI(OK);
    if (s == NULL) return SHIM_FMI(Error);
    shim_state **link = &s->states;
    while (*link != NULL && (fmu_state)*link != *FMUstate) link = &(*link)->next;
    if (*link == NULL) {
        LOG_ERROR(s, "%s: ignored: not a live state of this instance (freed already, or from another instance)",
                  function);
        return SHIM_FMI(Error);
    }
    shim_state *state = *link;
    *link = state->next;
    if (state->inner != NULL) FREE_INNER_STATE(s->inner, &state->inner);
    free(state);
    *FMUstate = NULL;
    return SHIM_FMI(OK);
}

fmi_status SHIM_CALL(fmi2SerializedFMUstateSize, fmi3SerializedFMUStateSize)(fmi_instance instance,
                                                                             fmu_state FMUstate, size_t *size) {
    shim_instance *s = instance;
    const char *function = SHIM_CALL_TEXT(fmi2SerializedFMUstateSize, fmi3SerializedFMUStateSize);
    fmi_status status;
    if (size != NULL) *size = 0;
    shim_state *state = usable_state(s, FMUstate, function);
    if (state == NULL || size == NULL) return SHIM_FMI(Error);
    size_t found = serialized_size(s, state, function, &status);
    if (status <= SHIM_FMI(Warning)) *size = found;
    return status;
}

/* pythonfmu (and pythonfmu3) copies `size` bytes out of the state's byte string without looking
 * at its length: the length is asked first (the slave caches the bytes in the state), a smaller
 * buffer is refused, and only the string itself is copied into a larger one. */
fmi_status SHIM_CALL(fmi2SerializeFMUstate, fmi3SerializeFMUState)(fmi_instance instance, fmu_state FMUstate,
                                                                   SHIM_FMI(Byte) serializedState[], size_t size) {
    shim_instance *s = instance;
    const char *function = SHIM_CALL_TEXT(fmi2SerializeFMUstate, fmi3SerializeFMUState);
    fmi_status status;
    shim_state *state = usable_state(s, FMUstate, function);
    if (state == NULL) return SHIM_FMI(Error);
    if (serializedState == NULL) {
        LOG_ERROR(s, "%s: refused: NULL buffer", function);
        return SHIM_FMI(Error);
    }
    size_t needed = serialized_size(s, state, function, &status);
    if (status > SHIM_FMI(Warning)) return status;
    if (size < needed) {
        LOG_ERROR(s, "%s: refused: a buffer of %zu bytes; the state needs %zu (%s)", function, size, needed,
                  SHIM_CALL_TEXT(fmi2SerializedFMUstateSize, fmi3SerializedFMUStateSize));
        return SHIM_FMI(Error);
    }
    return track(s, INNER_STATE_CALL(SerializeFMUstate, SerializeFMUState)(s->inner, state->inner, serializedState,
                                                                           needed));
}

fmi_status SHIM_CALL(fmi2DeSerializeFMUstate, fmi3DeserializeFMUState)(fmi_instance instance,
                                                                       const SHIM_FMI(Byte) serializedState[],
                                                                       size_t size, fmu_state *FMUstate) {
    shim_instance *s = instance;
    const char *function = SHIM_CALL_TEXT(fmi2DeSerializeFMUstate, fmi3DeserializeFMUState);
    shim_state *existing;
    fmu_state fresh = NULL;
    static const SHIM_FMI(Byte) empty[1] = {0};
    if (check_phase(s, ALLOWED_FMUstate, function) != SHIM_FMI(OK)) return SHIM_FMI(Error);
    if (!target_state(s, FMUstate, &existing, function)) return SHIM_FMI(Error);
    if (serializedState == NULL) {
        if (size > 0) {
            LOG_ERROR(s, "%s: refused: NULL bytes", function);
            return SHIM_FMI(Error);
        }
        serializedState = empty;
    }
    fmi_status status = track(s, INNER_STATE_CALL(DeSerializeFMUstate, DeserializeFMUState)(s->inner,
                                                                                          serializedState, size,
                                                                                          &fresh));
    /* a refused byte string: deserializing has no instance in Python, so the shim logs why */
    if ((status = accept_state(s, status, fresh, function, 0)) != SHIM_FMI(OK)) return status;
    return store_state(s, FMUstate, existing, fresh, function);
}

#endif
