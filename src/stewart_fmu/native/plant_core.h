/* The native plant's core, shared by its FMI 2.0 and FMI 3.0 layers: values, checks, step, state.
 *
 * The FMI layers only translate calls and statuses (both standards number OK, Warning, Discard
 * and Error alike: 0 to 3). Every function that can fail logs why through the instance's logger
 * and returns CORE_ERROR; the instance stays usable.
 */
#ifndef PLANT_CORE_H
#define PLANT_CORE_H

#include <stddef.h>

#include "plant_variables.h"

enum { CORE_OK = 0, CORE_WARNING = 1, CORE_ERROR = 3 };

/* Receives a message: status (CORE_*), category ("logStatusError", ...), text. */
typedef void (*CoreLogger)(void *environment, int status, const char *category, const char *text);

typedef struct PlantCore PlantCore;

/* The phases of an instance's life, as bits: each FMI layer says which phases allow a call (its
   standard's state machine, as the FMI Reference FMUs check it) and asks core_allowed first. */
enum { PHASE_INSTANTIATED = 1, PHASE_INITIALIZATION = 2, PHASE_STEPPING = 4, PHASE_TERMINATED = 8, PHASE_ANY = 15 };

PlantCore *core_new(CoreLogger logger, void *environment, int logging);
/* Frees the instance and every FMU state it made that the host did not free. */
void core_free(PlantCore *core);
void core_set_logging(PlantCore *core, int on);
void core_reset(PlantCore *core);

/* CORE_OK when the instance is in one of the phases, else it logs which phases allow the call. */
int core_allowed(PlantCore *core, const char *call, int phases);
int core_setup(PlantCore *core, const char *call, double start_time, int has_stop, double stop_time);
int core_enter_initialization(PlantCore *core, const char *call);
int core_exit_initialization(PlantCore *core, const char *call);
void core_terminate(PlantCore *core);
/* Where the next step must start (s). */
double core_time(const PlantCore *core);

/* type: TYPE_REAL or TYPE_BOOLEAN (Booleans are passed as ints 0 or 1). */
int core_check_reference(PlantCore *core, const char *call, unsigned vr, int type);
int core_get_real(PlantCore *core, const char *call, const unsigned *vr, size_t n, double *values);
int core_set_real(PlantCore *core, const char *call, const unsigned *vr, size_t n, const double *values);
int core_get_boolean(PlantCore *core, const char *call, const unsigned *vr, size_t n, int *values);
int core_set_boolean(PlantCore *core, const char *call, const unsigned *vr, size_t n, const int *values);

int core_do_step(PlantCore *core, const char *call, double current, double step);

/* The derivatives of outputs (x .. dL6) after a step of the last step's size from now, the inputs
   held, along the seed on inputs (F1 .. Mz_ext): sensitivity = sum over knowns of d unknown/d known * seed. */
int core_directional_derivative(PlantCore *core, const char *call, const unsigned *unknowns, size_t n_unknowns,
                                const unsigned *knowns, size_t n_knowns, const double *seed, double *sensitivity);

/* FMU state: opaque blocks (allocated on a get into a NULL *state, kept on the instance's list
   until freed, at the latest with the instance), serialized as they are; another FMU's block or
   bytes are refused. */
int core_get_state(PlantCore *core, const char *call, void **state);
int core_set_state(PlantCore *core, const char *call, const void *state);
void core_free_state(PlantCore *core, void **state);
int core_state_size(PlantCore *core, const char *call, const void *state, size_t *size);
int core_serialize_state(PlantCore *core, const char *call, const void *state, unsigned char *bytes, size_t size);
int core_deserialize_state(PlantCore *core, const char *call, const unsigned char *bytes, size_t size,
                           void **state);

/* Log a message on the instance's logger (printf format). */
int core_fail(PlantCore *core, const char *format, ...);

#endif
