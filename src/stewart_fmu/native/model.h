/* What a native FMU's model supplies to the core (core.h), and what the core offers it.
 *
 * A model is one C file (plant_model.c, pid_model.c, trajectory_model.c): its state between
 * steps is its ModelState (declared in its header, which variables.h includes), kept inside
 * the core's snapshot so that an FMU state is a plain copy. Its computations are CasADi's
 * generated C, called through core_call with the instance's work buffers.
 */
#ifndef NATIVE_MODEL_H
#define NATIVE_MODEL_H

#include "core.h"

/* CasADi's generated functions (casadi_int is long long int, casadi_real double, by default). */
typedef int (*ModelFunction)(const double **, double **, long long *, double *, int);
typedef int (*ModelWork)(long long *, long long *, long long *, long long *);

/* -- the model's hooks ------------------------------------------------------------------------ */
/* The work functions of every generated function the model calls (a NULL-terminated list). */
extern const ModelWork MODEL_WORK[];
/* Leaving initialization: check the parameters (and inputs it needs), make the model's state and
   publish the outputs. A failure leaves the FMU in initialization mode, to be set again. */
int model_start(Core *core, const char *call);
/* A read of an output in initialization mode: the outputs as the parameters set so far make them
   (the core mutes the logger and forgets the state made here). */
void model_outputs_in_initialization(Core *core);
/* One step of `step` s from `current` s (the core checked the time and the step size). */
int model_step(Core *core, const char *call, double current, double step);
#if TUNABLE_PARAMETERS
/* Tunable parameters changed since they were last accepted: check them (before the step). */
int model_parameters_changed(Core *core, const char *call);
#endif
#if MODEL_OWNS_MEMORY
/* A model whose state does not fit a plain struct (the NMPC's is sized by its horizon) keeps it in
   memory of its own, on core_model_data: it frees it here (on a reset and with the instance), ... */
void model_release(Core *core);
/* ... writes it after the core's snapshot in an FMU state (its size in bytes, then the bytes), ... */
size_t model_saved_size(Core *core);
void model_save(Core *core, unsigned char *bytes, size_t size);
/* ... and takes it back with the snapshot already set (the parameters it was saved with): CORE_OK,
   or an error when the bytes are not its state (the core then puts its snapshot back). */
int model_restore(Core *core, const char *call, const unsigned char *bytes, size_t size);
#endif
#if PROVIDES_DIRECTIONAL_DERIVATIVES
int model_directional_derivative(Core *core, const char *call, const unsigned *unknowns, size_t n_unknowns,
                                 const unsigned *knowns, size_t n_knowns, const double *seed, double *sensitivity);
#endif

/* -- the core's services ---------------------------------------------------------------------- */
/* The variables by value reference (Reals, Booleans as 0 or 1, Integers), the model's state. */
double *core_values(Core *core);
/* The parameters as they were last accepted (validated: by model_start or model_parameters_changed). */
const double *core_accepted(const Core *core);
ModelState *core_model(Core *core);
/* The model's own memory (MODEL_OWNS_MEMORY), NULL until it sets it. */
void **core_model_data(Core *core);
const char *core_string(Core *core, unsigned vr);
/* The size (s) of the last step, the start time (s). */
double core_last_step(const Core *core);
double core_start_time(const Core *core);
void core_call(Core *core, ModelFunction f, const double **inputs, int n_in, double **outputs, int n_out);
/* CORE_OK, or an error naming the variable, its value and its range (from variables.h). */
int core_check_range(Core *core, const char *call, int vr);
/* The same for n variables, in their order: the first out of range is the error. */
int core_check_ranges(Core *core, const char *call, const int *vr, size_t n);
/* An error naming a value that is not finite. */
int core_check_finite(Core *core, const char *call, int vr);
void core_warn(Core *core, const char *format, ...);
/* A message of status OK (category logAll), shown when logging is on. */
void core_note(Core *core, const char *format, ...);
/* x as Python's str(float) writes it (messages read as the PythonFMU twin's); text: >= 32 chars. */
const char *python_float(double x, char *text);

#endif
