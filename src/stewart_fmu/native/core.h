/* A native FMU's core, shared by its FMI 2.0 and FMI 3.0 layers: values, checks, phases, steps, state.
 *
 * The core is the same for every native FMU; what the FMU computes is its model's (model.h:
 * the plant, the PID, the trajectory, ...), and its variables are the generated variables.h.
 * The FMI layers only translate calls and statuses (both standards number OK, Warning,
 * Discard and Error alike: 0 to 3). Every function that can fail logs why through the
 * instance's logger and returns CORE_ERROR; the instance stays usable.
 */
#ifndef NATIVE_CORE_H
#define NATIVE_CORE_H

#include <stddef.h>

#include "variables.h"

enum { CORE_OK = 0, CORE_WARNING = 1, CORE_ERROR = 3 };

/* Receives a message: status (CORE_*), category ("logStatusError", ...), text. */
typedef void (*CoreLogger)(void *environment, int status, const char *category, const char *text);

typedef struct Core Core;

/* The phases of an instance's life, as bits: each FMI layer says which phases allow a call (its
   standard's state machine, as the FMI Reference FMUs check it) and asks core_allowed first. */
enum { PHASE_INSTANTIATED = 1, PHASE_INITIALIZATION = 2, PHASE_STEPPING = 4, PHASE_TERMINATED = 8, PHASE_ANY = 15 };

Core *core_new(CoreLogger logger, void *environment, int logging);
/* Frees the instance and every FMU state it made that the host did not free. */
void core_free(Core *core);
void core_set_logging(Core *core, int on);
void core_reset(Core *core);

/* CORE_OK when the instance is in one of the phases, else it logs which phases allow the call. */
int core_allowed(Core *core, const char *call, int phases);
int core_setup(Core *core, const char *call, double start_time, int has_stop, double stop_time);
int core_enter_initialization(Core *core, const char *call);
int core_exit_initialization(Core *core, const char *call);
void core_terminate(Core *core);
/* Where the next step must start (s). */
double core_time(const Core *core);

/* type: one of TYPE_*; Booleans are passed as ints 0 or 1, Integers as ints. */
int core_check_reference(Core *core, const char *call, unsigned vr, int type);
int core_get_real(Core *core, const char *call, const unsigned *vr, size_t n, double *values);
int core_set_real(Core *core, const char *call, const unsigned *vr, size_t n, const double *values);
int core_get_boolean(Core *core, const char *call, const unsigned *vr, size_t n, int *values);
int core_set_boolean(Core *core, const char *call, const unsigned *vr, size_t n, const int *values);
int core_get_integer(Core *core, const char *call, const unsigned *vr, size_t n, int *values);
int core_set_integer(Core *core, const char *call, const unsigned *vr, size_t n, const int *values);
/* The strings returned stay valid until the next call on the instance. */
int core_get_string(Core *core, const char *call, const unsigned *vr, size_t n, const char **values);
int core_set_string(Core *core, const char *call, const unsigned *vr, size_t n, const char *const *values);

int core_do_step(Core *core, const char *call, double current, double step);

/* The derivatives of outputs after a step of the last step's size from now, the inputs held, along
   the seed on inputs: sensitivity = sum over knowns of d unknown/d known * seed (where the model
   provides them: PROVIDES_DIRECTIONAL_DERIVATIVES). */
int core_directional_derivative(Core *core, const char *call, const unsigned *unknowns, size_t n_unknowns,
                                const unsigned *knowns, size_t n_knowns, const double *seed, double *sensitivity);

/* FMU state: opaque blocks (allocated on a get into a NULL *state, kept on the instance's list
   until freed, at the latest with the instance), serialized as they are; another FMU's block or
   bytes are refused. */
int core_get_state(Core *core, const char *call, void **state);
int core_set_state(Core *core, const char *call, const void *state);
void core_free_state(Core *core, void **state);
int core_state_size(Core *core, const char *call, const void *state, size_t *size);
int core_serialize_state(Core *core, const char *call, const void *state, unsigned char *bytes, size_t size);
int core_deserialize_state(Core *core, const char *call, const unsigned char *bytes, size_t size, void **state);

/* Log an error on the instance's logger (printf format); returns CORE_ERROR. */
int core_fail(Core *core, const char *format, ...);

#endif
