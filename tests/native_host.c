/* A minimal native FMI 2.0 host for tests/test_shim.py: no Python of its own.
 *
 *   native_host DIR MODEL_IDENTIFIER GUID CASE REAL_VR [RESOURCE_LOCATION]
 *
 * DIR is an unzipped FMU. It prints one `key=value` line per result; the logger prints
 * `log=<status>:<message>`. Every case ends with 100 steps of 0.01 s and prints the Real
 * REAL_VR. Cases:
 *   run        instantiate, initialize, step
 *   lifecycle  doStep before initialization; REAL_VR, a fixed parameter, set in and after it
 *   states     double free through a copied pointer; set of a freed state; 300 gets into one
 *              existing state (resident memory before and after); the instance still steps
 *   time       doStep at NaN, inf, back, ahead, within rounding, and after a state set back
 *   tiny       doStep of 5e-324 s and of 1e-9 s, then the state from before them set back
 *   freed      doStep, fmi2GetReal and fmi2FreeInstance again on a freed instance (no steps after)
 *   location   instantiate with RESOURCE_LOCATION as given, then run (no steps if it is refused)
 *   nulls      fmi2Instantiate with a NULL or empty location, a non-file URI, a NULL name, guid,
 *              callbacks or logger (each printed, `null_<what>=1` for a NULL instance), and with
 *              no allocateMemory (an instance); then run, with fmi2SetDebugLogging(c, true, 5, NULL)
 * Every case prints whether PYTHONPATH is, after fmi2Instantiate, exactly what it was before.
 */
#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    (void)env; (void)name; (void)category;
    printf("log=%d:%s\n", (int)status, message);
    fflush(stdout);
}

static long resident_kb(void) {
    long pages = 0, resident = 0;
    FILE *f = fopen("/proc/self/statm", "r");
    if (f == NULL) return -1;
    if (fscanf(f, "%ld %ld", &pages, &resident) != 2) resident = -1;
    fclose(f);
    return resident * 4;
}

#define LOAD(name) fmi2##name##TYPE *name = (fmi2##name##TYPE *)dlsym(lib, "fmi2" #name)

int main(int argc, char **argv) {
    if (argc < 6) return 2;
    char path[4096], resources[4096];
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", argv[1], argv[2]);
    snprintf(resources, sizeof resources, "file://%s/resources", argv[1]);
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (lib == NULL) {
        printf("load=%s\n", dlerror());
        return 3;
    }
    LOAD(Instantiate); LOAD(FreeInstance); LOAD(SetupExperiment); LOAD(EnterInitializationMode);
    LOAD(ExitInitializationMode); LOAD(DoStep); LOAD(GetReal); LOAD(SetReal); LOAD(Terminate);
    LOAD(GetFMUstate); LOAD(SetFMUstate); LOAD(FreeFMUstate);
    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    const char *what = argv[4];
    if (strcmp(what, "location") == 0 && argc > 6) snprintf(resources, sizeof resources, "%s", argv[6]);
    if (strcmp(what, "nulls") == 0) {
        fmi2CallbackFunctions no_logger = {NULL, calloc, free, NULL, NULL};
        fmi2CallbackFunctions no_memory = {logger, NULL, free, NULL, NULL};
#define REFUSED(what, name, guid, location, functions)                                              \
        printf("null_" what "=%d\n", Instantiate(name, fmi2CoSimulation, guid, location, functions, \
                                                 fmi2False, fmi2False) == NULL);                     \
        fflush(stdout);
        REFUSED("location", "native", argv[3], NULL, &callbacks)
        REFUSED("empty_location", "native", argv[3], "", &callbacks)
        REFUSED("http_location", "native", argv[3], "http://example.org/resources", &callbacks)
        REFUSED("relative_location", "native", argv[3], "file:resources", &callbacks)
        REFUSED("remote_location", "native", argv[3], "file://elsewhere/tmp", &callbacks)
        REFUSED("missing_folder", "native", argv[3], "file:///no/such/folder", &callbacks)
        REFUSED("name", NULL, argv[3], resources, &callbacks)
        REFUSED("guid", "native", NULL, resources, &callbacks)
        REFUSED("callbacks", "native", argv[3], resources, NULL)
        REFUSED("logger", "native", argv[3], resources, &no_logger)
        fmi2Component own = Instantiate("native", fmi2CoSimulation, argv[3], resources, &no_memory, fmi2False,
                                        fmi2False); /* the shim gives pythonfmu calloc and free */
        printf("instance_without_allocator=%d\n", own != NULL);
        fmi2FreeInstanceTYPE *Free = (fmi2FreeInstanceTYPE *)dlsym(lib, "fmi2FreeInstance");
        if (own != NULL) Free(own);
    }
    const char *before = getenv("PYTHONPATH"); /* the shim sets it for Python's start, and restores it */
    char *kept = before ? strdup(before) : NULL;
    fmi2Component c = Instantiate("native", fmi2CoSimulation, argv[3], resources, &callbacks,
                                  fmi2False, fmi2False);
    const char *after = getenv("PYTHONPATH");
    printf("instantiated=%d\n", c != NULL);
    printf("pythonpath_kept=%d pythonpath_length=%zu\n",
           kept == NULL ? after == NULL : after != NULL && strcmp(kept, after) == 0, after ? strlen(after) : 0);
    free(kept);
    if (c == NULL) return 0;
    if (strcmp(what, "nulls") == 0) {
        fmi2SetDebugLoggingTYPE *SetDebugLogging = (fmi2SetDebugLoggingTYPE *)dlsym(lib, "fmi2SetDebugLogging");
        printf("debug_logging_null_categories=%d\n", SetDebugLogging(c, fmi2True, 5, NULL));
    }
    fmi2ValueReference probe = (fmi2ValueReference)atoi(argv[5]);
    fmi2Real value = 0.0;
    if (strcmp(what, "lifecycle") == 0) {
        printf("step_before_init=%d\n", DoStep(c, 0.0, 0.01, fmi2True));
    }
    SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
    EnterInitializationMode(c);
    if (strcmp(what, "lifecycle") == 0) {
        GetReal(c, &probe, 1, &value);
        printf("set_fixed_in_init=%d\n", SetReal(c, &probe, 1, &value));
        ExitInitializationMode(c);
        printf("set_fixed_after_init=%d\n", SetReal(c, &probe, 1, &value));
    } else {
        ExitInitializationMode(c);
    }
    if (strcmp(what, "states") == 0) {
        fmi2FMUstate state = NULL, copy = NULL, kept = NULL;
        printf("get=%d\n", GetFMUstate(c, &state));
        copy = state;
        fmi2Status freed = FreeFMUstate(c, &state);
        printf("free=%d null_after_free=%d\n", freed, state == NULL);
        printf("free_again=%d\n", FreeFMUstate(c, &state));
        printf("free_copy=%d\n", FreeFMUstate(c, &copy));
        printf("set_freed=%d\n", SetFMUstate(c, copy));
        GetFMUstate(c, &kept);
        long before = resident_kb();
        int failures = 0;
        for (int i = 0; i < 300; i++) failures += GetFMUstate(c, &kept) != fmi2OK;
        printf("get_into_existing_failures=%d rss_growth_kb=%ld\n", failures, resident_kb() - before);
        printf("set_kept=%d\n", SetFMUstate(c, kept));
        FreeFMUstate(c, &kept);
    }
    if (strcmp(what, "time") == 0 || strcmp(what, "tiny") == 0) {
        fmi2FMUstate start = NULL;
        GetFMUstate(c, &start);
        if (strcmp(what, "time") == 0) {
            printf("nan=%d\n", DoStep(c, NAN, 0.01, fmi2True));
            printf("inf=%d\n", DoStep(c, INFINITY, 0.01, fmi2True));
            printf("first=%d\n", DoStep(c, 0.0, 0.01, fmi2True));
            printf("back=%d\n", DoStep(c, 0.0, 0.01, fmi2True));
            printf("ahead=%d\n", DoStep(c, 0.02, 0.01, fmi2True));
            printf("rounded=%d\n", DoStep(c, 0.01 + 1e-15, 0.01, fmi2True));
            printf("set=%d\n", SetFMUstate(c, start));
            printf("after_set_at_old_end=%d\n", DoStep(c, 0.02, 0.01, fmi2True));
        } else {
            printf("subnormal=%d\n", DoStep(c, 0.0, 5e-324, fmi2True));
            printf("minimum=%d\n", DoStep(c, 0.0, 1e-9, fmi2True));
            printf("set=%d\n", SetFMUstate(c, start));
        }
        FreeFMUstate(c, &start);
    }
    if (strcmp(what, "freed") == 0) {
        printf("step=%d\n", DoStep(c, 0.0, 0.01, fmi2True));
        FreeInstance(c);
        printf("step_after_free=%d get_after_free=%d\n", DoStep(c, 0.01, 0.01, fmi2True),
               GetReal(c, &probe, 1, &value));
        fflush(stdout);
        FreeInstance(c);
        printf("done=1\n");
        return 0;
    }
    int failures = 0;
    for (int k = 0; k < 100; k++) failures += DoStep(c, k * 0.01, 0.01, fmi2True) != fmi2OK;
    GetReal(c, &probe, 1, &value);
    printf("step_failures=%d value=%.17g\n", failures, value);
    Terminate(c);
    FreeInstance(c);
    printf("done=1\n");
    /* and leaves through exit(): pythonfmu's binary alone then aborts in this host ("free():
     * corrupted unsorted chunks", its Python state released twice); the shim prevents that */
    return 0;
}
