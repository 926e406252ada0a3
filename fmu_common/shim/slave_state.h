/* The Python/C contract of the slaves' FMU states (slave_state.c): a state is a dict; a
 * non-empty string under "refused" says why it cannot be used; the life cycle it restores is
 * saved_life_cycle's of the FMU's fmu_common.life_cycle. */
#ifndef SHIM_SLAVE_STATE_H
#define SHIM_SLAVE_STATE_H

#include <stddef.h>

/* 1 with the reason copied into `reason` when the state is refused (or NULL), else 0. */
int shim_state_refusal(void *state, char *reason, size_t size);

/* 1 with the phase and time the state restored, as saved_life_cycle(state) of the module
 * `life_cycle` (the FMU's fmu_common.life_cycle) gives them; 0 when it cannot say. */
int shim_saved_life_cycle(void *state, const char *life_cycle, int *phase, double *time);

#endif
