/* The Python/C contract of the slaves' FMU states, for both shims (slave_state.h). */
#define _GNU_SOURCE
#include "slave_state.h"

#include <stdio.h>

#include "python_loader.h"

#define PY_TPFLAGS_DICT_SUBCLASS (1UL << 29)

/* The Python/C contract of our slaves: a state is a dict; a non-empty string under "refused"
 * says why it cannot be used (a damaged or foreign byte string, a failed save or restore).
 * Copies that reason into `reason` and gives 1, else 0. */
int shim_state_refusal(void *state, char *reason, size_t size) {
    python_api py;
    int refused = 0;
    if (state == NULL) {
        snprintf(reason, size, "no state was returned");
        return 1;
    }
    if (!shim_python_api(&py)) return 0;
    int gil = py.gil_ensure();
    py_object type = py.type_of(state);
    if (type != NULL) {
        unsigned long flags = py.type_flags(type);
        py.decref(type);
        if (flags & PY_TPFLAGS_DICT_SUBCLASS) {
            py_object why = py.dict_item(state, "refused"); /* borrowed */
            if (why != NULL && py.is_true(why) == 1) {
                const char *text = py.utf8(why);
                snprintf(reason, size, "%s", text ? text : "refused");
                refused = 1;
            }
        }
    }
    py.clear_error();
    py.gil_release(gil);
    return refused;
}

int shim_saved_life_cycle(void *state, const char *life_cycle, int *phase, double *time) {
    python_api py;
    *phase = -1;
    if (state == NULL || !shim_python_api(&py)) return 0;
    int gil = py.gil_ensure();
    py_object module = py.import(life_cycle);
    py_object function = module ? py.attribute(module, "saved_life_cycle") : NULL;
    py_object result = function ? py.call(function, (py_object)state, NULL) : NULL;
    if (result == NULL || !py.parse(result, "id", phase, time)) *phase = -1;
    if (result) py.decref(result);
    if (function) py.decref(function);
    if (module) py.decref(module);
    py.clear_error();
    py.gil_release(gil);
    return *phase >= 0;
}
