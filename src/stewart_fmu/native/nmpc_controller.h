/* The NMPC controller in C: the twin of control/nmpc.py's Nmpc.step and Nmpc.prepare_next
 * around the C real-time iteration (nmpc_rti.h), estimator (nmpc_estimate.h), delay search and
 * Anderson mixing (nmpc_search.h).
 *
 * New settings or parameters within a run: a controller made with them takes the old one's state
 * (nmpc_get_state, nmpc_set_state, same horizon) and forgets what the old numbers made (nmpc_forget).
 */
#ifndef NMPC_CONTROLLER_H
#define NMPC_CONTROLLER_H

#include <stddef.h>

#include "nmpc_rti.h"

/* The settings the step reads, with the numbers Python derives from them (row-major matrices). */
typedef struct {
    int horizon, relinearise, offset_free, bias_correction, input_delay, terminal_cost, legs_only, first_step_qps;
    int rates_from_lengths; /* legs_only with leg_rates_from_lengths: the filter reads the pose alone */
    int anderson_depth;     /* the converging first step's mixing: earlier steps combined ... */
    double anderson_damping; /* ... and the damping (control/anderson.py's DEPTH, DAMPING) */
    double sample_time;     /* s */
    double leg_min, leg_max; /* the reference's legs must be within (m) */
    double noise_leg, noise_leg_rate;
    double home_height, max_pitch; /* m: home is [0, 0, home_height, 0, 0, 0]; rad: the Euler angles' limit */
    const double *process;            /* 24 x 24 */
    const double *initial_covariance; /* 24 x 24 */
    const double *state_noise;        /* 12 x 12 */
    const double *state_weight;       /* 12 x 12: the Riccati equation's Q */
    const double *force_weight;       /* 6 x 6: its R */
    const double *change_low, *change_high; /* the force change's hard range (6 each), or NULL */
} NmpcNumbers;

typedef struct NmpcController NmpcController;

/* A controller on the problem (the C solver's) and numbers, or NULL with why in message. */
NmpcController *nmpc_new(const RtiProblem *problem, const NmpcNumbers *numbers, char *message, size_t size);
void nmpc_free(NmpcController *controller);

/* The feedback phase: the forces (6, N) from the measured state (12) and the reference pose and rate (12).
   0 and the status (0 solved, 1 the shifted plan applied) with the QPs it took; else 3 and why in message
   (bad input: the controller is unchanged). */
int nmpc_step(NmpcController *controller, const double *measured, const double *reference, double *force,
              int *status, int *iterations, char *message, size_t size);
/* The first step solved ahead for the state (12) and reference (12) expected at it (Nmpc.prepare):
   0, or 3 and why in message (the reference is kept either way: it tells the step order). */
int nmpc_prepare(NmpcController *controller, const double *state, const double *reference, char *message,
                 size_t size);
/* The state [q; q'] (12) whose leg lengths (6, m) and rates (6, m/s) are the measured ones, by Newton's
   method from the pose predicted for this measurement (home before any): 0, or 3 and why in message. */
int nmpc_state_from_legs(NmpcController *controller, const double *lengths, const double *rates, double *state,
                         char *message, size_t size);
/* The preparation phase (does nothing when done already). */
void nmpc_prepare_next(NmpcController *controller);

/* The controller's state as bytes (an FMU state): its memory, its prepared first step. The size, then
   get (0, or 1 when `size` is too small) and set (0, or 3 and why when the bytes are not a state of a
   controller of this horizon: the controller is then unchanged). */
size_t nmpc_state_size(const NmpcController *controller);
int nmpc_get_state(const NmpcController *controller, unsigned char *bytes, size_t size);
int nmpc_set_state(NmpcController *controller, const unsigned char *bytes, size_t size, char *message,
                   size_t message_size);

/* What the NMPC FMU gives out besides the forces: the disturbance the prediction adds (6, N), the
   Kalman filter's estimate at the last measurement (24: state, disturbance, its rate; zero before any),
   the loop delay predicted with, the one found (-1: none yet) and the reference preview's lead (samples). */
typedef struct {
    double disturbance[6], estimate[24];
    int loop_delay, delay_found, reference_lead;
} NmpcReport;
void nmpc_report(const NmpcController *controller, NmpcReport *report);

/* After nmpc_set_state of the old controller's state into one made with new numbers (Nmpc.set_settings
   and set_parameters): the prepared first step, terminal weight and filter gain are dropped; with
   `relinearise` (a new sample time or input delay) or new model `parameters` every interval's model. */
void nmpc_forget(NmpcController *controller, int settings, int relinearise, int parameters);

#endif
