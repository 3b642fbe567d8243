/* The NMPC's loop-delay search and the first step's Anderson mixing in C: the twins of
 * control/loop_delay.py and control/anderson.py, on arrays laid out as the Python controller's.
 */
#ifndef NMPC_SEARCH_H
#define NMPC_SEARCH_H

#include "nmpc_rti.h"

#define MAX_LOOP_DELAY 5
#define HYPOTHESES (MAX_LOOP_DELAY + 1)

/* The delay search's memory (NmpcMemory's delay_* and hypothesis_* fields). */
typedef struct {
    int found, candidate, count, confirmed;
    double disturbances[HYPOTHESES * 6]; /* N */
    double scores[HYPOTHESES];           /* N^2 */
    double rate_changes[HYPOTHESES * 6];
} DelaySearch;

/* Score every hypothesis on the measurement (12) from their predictions (HYPOTHESES x 12) and the
   prediction's pseudo-inverse B^+ (6 x 12); force_limit (6, N) bounds the disturbances. Whether the
   delay found changed (LoopDelaySearch.learn). */
int delay_learn(DelaySearch *search, const double *predictions, const double *inverse, const double *measured,
                const double *force_limit, double sample_time);

/* Whether the delay found is kept for the run: no more predictions for the hypotheses. */
int delay_settled(const DelaySearch *search);

/* Each hypothesis's prediction (HYPOTHESES x 12) of the next measurement from this one (12) and the
   forces given out (kept x 6, oldest first, kept >= HYPOTHESES) (LoopDelaySearch.predict). */
void delay_predict(DelaySearch *search, RtiSolver *solver, const double *measured, const double *forces_out,
                   int kept, int differenced, double *predictions);

/* Anderson mixing of a fixed-point iteration z = g(z) in `size` unknowns (AndersonMixing). */
typedef struct Anderson Anderson;
Anderson *anderson_new(int size, int depth, double damping);
void anderson_free(Anderson *mixing);
/* Forget the history (a new iteration). */
void anderson_reset(Anderson *mixing);
/* The next point to evaluate g at, given g(iterate) = image; 0, or 1 when out of memory. */
int anderson_next(Anderson *mixing, const double *iterate, const double *image, double *next);

#endif
