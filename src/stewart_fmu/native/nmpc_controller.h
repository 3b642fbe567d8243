/* The NMPC controller in C: the twin of control/nmpc.py's Nmpc.step and Nmpc.prepare_next
 * around the C real-time iteration (nmpc_rti.h), estimator (nmpc_estimate.h), delay search and
 * Anderson mixing (nmpc_search.h).
 *
 * Not yet here: new settings or parameters within a run.
 */
#ifndef NMPC_CONTROLLER_H
#define NMPC_CONTROLLER_H

#include <stddef.h>

#include "nmpc_rti.h"

/* The settings the step reads, with the numbers Python derives from them (row-major matrices). */
typedef struct {
    int horizon, relinearise, offset_free, bias_correction, input_delay, terminal_cost, legs_only, first_step_qps;
    int rates_from_lengths; /* legs_only with leg_rates_from_lengths: the filter reads the pose alone */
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

#endif
