/* The NMPC controller in C (nmpc_controller.h), step for step as control/nmpc.py's Nmpc. */
#include "nmpc_controller.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "nmpc_estimate.h"
#include "nmpc_linalg.h"
#include "nmpc_search.h"

#define FORCES_KEPT 11           /* forces given out that are kept (the largest fixed input_delay is 10) */
#define MAX_REFERENCE_RATE 10.0  /* m/s, rad/s */
#define CONVERGED_CHANGE 1e-10   /* a first step's plan is converged when nothing moves more (N, SI) */
#define MAX_ITERATIONS 100       /* QPs a first step may run */
#define KZ KALMAN_SIZE
#define NEWTON_TOLERANCE 1e-12 /* m: the largest leg-length residual of a pose found from the legs */
#define NEWTON_ITERATIONS 20

static const char *const REFERENCE_NAMES[12] = {"x_ref",      "y_ref",      "z_ref",     "roll_ref",
                                                "pitch_ref",  "yaw_ref",    "vx_ref",    "vy_ref",
                                                "vz_ref",     "droll_ref",  "dpitch_ref", "dyaw_ref"};
static const char *const STATE_NAMES[12] = {"x", "y", "z", "roll", "pitch", "yaw",
                                            "vx", "vy", "vz", "droll", "dpitch", "dyaw"};
static const char *const RATE_UNITS[6] = {"m/s", "m/s", "m/s", "rad/s", "rad/s", "rad/s"};

/* One step's intervals at their linearisation points (control/intervals.py). */
typedef struct {
    double *plan, *states, *ends, *lengths, *leg_jacobians, *values, *gains, *inverses;
    int has_riccati;
} Intervals;

/* What the controller remembers from one step to the next (control/nmpc_memory.py) but the arrays
   sized by the horizon, which are in the controller's block: a plain struct, so that a copy of it and
   of the block is a copy of the memory (the prepared first step, an FMU state). has_* where Python
   has None. */
typedef struct {
    int has_plan, has_models, cursor, has_next, next_riccati;
    double previous_force[6], previous_rate_ref[6], previous_acceleration_ref[6], measured[12];
    int has_previous_force, has_previous_rate, has_previous_acceleration, has_measured;
    double predicted_state[12], predicted_transition[144], predicted_sensitivity[72], predicted_inverse[72];
    int has_prediction, has_inverse;
    double predicted_from[24]; /* a delayed loop's prediction: its state, force, disturbance ... */
    int has_predicted_from;    /* ... until the preparation makes its derivatives */
    double bias[6], disturbance[6], estimate[KZ], covariance[KZ * KZ], gain[KZ * 12];
    int has_estimate, has_covariance, has_gain;
    double forces_out[FORCES_KEPT * 6];
    int loop_delay, reference_lag;
    DelaySearch search;
    int has_search;
    double hypothesis_predictions[HYPOTHESES * 12];
    int has_hypotheses;
    double terminal[144];
    int has_terminal;
    double initial_reference[12];
    int has_initial_reference;
    int full_qp; /* a soft bound was active in the last QP: the next starts at the full QP */
} Memory;

/* A first step solved ahead (Nmpc.prepare): its inputs, result, the memory it left, and by the
   reference's lag (1: Jacobi order, 0: Gauss-Seidel) the plan and states another first step starts from. */
typedef struct {
    int ready, status, iterations, has_guess[2], guess_full_qp[2];
    double inputs[24], force[6];
    char message[RTI_MESSAGE];
    Memory memory;
} Prepared;

/* A plan solved ahead for one step order, which a first step with other inputs starts from: its states (x0
   first) and every interval linearised exactly at them, with the disturbance they were linearised under
   (the first step's own linearisation when its x0 and disturbance are these: the same numbers, cached). */
typedef struct {
    double *data; /* one block: */
    double *plan, *states, *ends, *model_a, *model_b, *lengths, *leg_jacobians, *disturbance;
} Guess;

struct NmpcController {
    RtiSolver *solver;
    NmpcNumbers numbers;
    double *tables; /* the numbers' matrices, copied */
    int n;
    size_t block_size; /* doubles in the memory's block */
    double h, force_low[6], force_high[6], change_low[6], change_high[6];
    int has_change;
    Anderson *mixing;
    Memory m;
    double *block; /* the memory's arrays: */
    double *plan, *states, *model_a, *model_b;
    Intervals next, iterate; /* the prepared (then the step's) intervals (in the block); a first step's iterates */
    Prepared prepared;
    double *prepared_block;
    Guess guess[2];
    size_t guess_size; /* doubles in a guess's block */
    /* scratch */
    double *answer_forces, *answer_predicted, *mixed, *image, *previous_iterate, *hold, *own_hold, *target;
    double *pose_preview, *rate_preview, *acceleration_preview, *shifted_plan, *shifted_states;
    int *which;
};

static void start_from(NmpcController *c, const double *initial_reference);

static void say(char *message, size_t size, const char *format, ...) {
    va_list args;
    if (!message || !size) return;
    va_start(args, format);
    vsnprintf(message, size, format, args);
    va_end(args);
}

/* Whether two arrays hold the same numbers (numpy's array_equal: 0.0 and -0.0 are the same). */
static int same(const double *a, const double *b, int count) {
    int k;
    for (k = 0; k < count; ++k)
        if (a[k] != b[k]) return 0;
    return 1;
}

static double clip(double value, double low, double high) { return value < low ? low : (value > high ? high : value); }

static int make_intervals(Intervals *v, int n) {
    v->plan = malloc(sizeof(double) * (size_t)n * 6);
    v->states = malloc(sizeof(double) * (size_t)(n + 1) * 12);
    v->ends = malloc(sizeof(double) * (size_t)n * 12);
    v->lengths = malloc(sizeof(double) * (size_t)n * 6);
    v->leg_jacobians = malloc(sizeof(double) * (size_t)n * 36);
    v->values = malloc(sizeof(double) * (size_t)18 * 18 * n);
    v->gains = malloc(sizeof(double) * (size_t)6 * 18 * n);
    v->inverses = malloc(sizeof(double) * (size_t)6 * 6 * n);
    v->has_riccati = 0;
    return !(v->plan && v->states && v->ends && v->lengths && v->leg_jacobians && v->values && v->gains &&
             v->inverses);
}

static void free_intervals(Intervals *v) {
    free(v->plan);
    free(v->states);
    free(v->ends);
    free(v->lengths);
    free(v->leg_jacobians);
    free(v->values);
    free(v->gains);
    free(v->inverses);
}

NmpcController *nmpc_new(const RtiProblem *problem, const NmpcNumbers *numbers, char *message, size_t size) {
    NmpcController *c = calloc(1, sizeof *c);
    int n = problem->horizon, k;
    double *cursor;
    if (!c) return NULL;
    c->solver = rti_new(problem, message, size);
    if (!c->solver) {
        free(c);
        return NULL;
    }
    c->n = n;
    c->h = problem->sample_time;
    c->numbers = *numbers;
    c->tables = cursor = malloc(sizeof(double) * (3 * KZ * KZ + 12 * 12 * 2 + 36));
    c->mixing = anderson_new(18 * n, numbers->anderson_depth, numbers->anderson_damping);
    if (!c->tables || !c->mixing) goto no_memory;
#define COPY(field, count)                                                   \
    do {                                                                     \
        memcpy(cursor, numbers->field, sizeof(double) * (size_t)(count));     \
        c->numbers.field = cursor;                                           \
        cursor += (count);                                                   \
    } while (0)
    COPY(process, KZ * KZ);
    COPY(initial_covariance, KZ * KZ);
    COPY(state_noise, 144);
    COPY(state_weight, 144);
    COPY(force_weight, 36);
#undef COPY
    c->has_change = numbers->change_low != NULL;
    for (k = 0; k < 6 && c->has_change; ++k) {
        c->change_low[k] = numbers->change_low[k];
        c->change_high[k] = numbers->change_high[k];
    }
    c->numbers.change_low = c->numbers.change_high = NULL;
    rti_force_range(c->solver, c->force_low, c->force_high);
    /* the memory's arrays, one block: plan, states, models, the prepared intervals */
    c->block_size = (size_t)n * (6 + 144 + 72) + (size_t)(n + 1) * 12 + (size_t)n * (6 + 12 + 6 + 36) +
                    (size_t)(n + 1) * 12 + (size_t)n * (18 * 18 + 6 * 18 + 36);
    c->block = calloc(c->block_size, sizeof(double));
    c->prepared_block = calloc(c->block_size, sizeof(double));
    if (!c->block || !c->prepared_block) goto no_memory;
    cursor = c->block;
    c->plan = cursor, cursor += n * 6;
    c->states = cursor, cursor += (n + 1) * 12;
    c->model_a = cursor, cursor += n * 144;
    c->model_b = cursor, cursor += n * 72;
    c->next.plan = cursor, cursor += n * 6;
    c->next.states = cursor, cursor += (n + 1) * 12;
    c->next.ends = cursor, cursor += n * 12;
    c->next.lengths = cursor, cursor += n * 6;
    c->next.leg_jacobians = cursor, cursor += n * 36;
    c->next.values = cursor, cursor += n * 18 * 18;
    c->next.gains = cursor, cursor += n * 6 * 18;
    c->next.inverses = cursor, cursor += n * 36;
    c->guess_size = (size_t)n * (6 + 12 + 144 + 72 + 6 + 36) + (size_t)(n + 1) * 12 + 6;
    for (k = 0; k < 2; ++k) {
        Guess *g = &c->guess[k];
        g->data = cursor = calloc(c->guess_size, sizeof(double));
        if (!g->data) goto no_memory;
        g->plan = cursor, cursor += n * 6;
        g->states = cursor, cursor += (n + 1) * 12;
        g->ends = cursor, cursor += n * 12;
        g->model_a = cursor, cursor += n * 144;
        g->model_b = cursor, cursor += n * 72;
        g->lengths = cursor, cursor += n * 6;
        g->leg_jacobians = cursor, cursor += n * 36;
        g->disturbance = cursor;
    }
    c->answer_forces = malloc(sizeof(double) * (size_t)n * 6);
    c->answer_predicted = malloc(sizeof(double) * (size_t)n * 12);
    c->mixed = malloc(sizeof(double) * (size_t)n * 18);
    c->image = malloc(sizeof(double) * (size_t)n * 18);
    c->previous_iterate = malloc(sizeof(double) * (size_t)n * 18);
    c->hold = malloc(sizeof(double) * (size_t)n * 6);
    c->own_hold = malloc(sizeof(double) * (size_t)n * 6);
    c->target = malloc(sizeof(double) * (size_t)n * 12);
    c->pose_preview = malloc(sizeof(double) * (size_t)n * 6);
    c->rate_preview = malloc(sizeof(double) * (size_t)n * 6);
    c->acceleration_preview = malloc(sizeof(double) * (size_t)n * 6);
    c->shifted_plan = malloc(sizeof(double) * (size_t)n * 6);
    c->shifted_states = malloc(sizeof(double) * (size_t)(n + 1) * 12);
    c->which = malloc(sizeof(int) * (size_t)n);
    if (make_intervals(&c->iterate, n) || !c->answer_forces || !c->answer_predicted || !c->mixed || !c->image ||
        !c->previous_iterate || !c->hold || !c->own_hold || !c->target || !c->pose_preview || !c->rate_preview ||
        !c->acceleration_preview || !c->shifted_plan || !c->shifted_states || !c->which)
        goto no_memory;
    start_from(c, NULL);
    return c;
no_memory:
    nmpc_free(c);
    say(message, size, "not enough memory for the NMPC with horizon %d", n);
    return NULL;
}

void nmpc_free(NmpcController *c) {
    if (!c) return;
    rti_free(c->solver);
    anderson_free(c->mixing);
    free_intervals(&c->iterate);
    free(c->tables);
    free(c->block);
    free(c->prepared_block);
    free(c->guess[0].data);
    free(c->guess[1].data);
    free(c->answer_forces);
    free(c->answer_predicted);
    free(c->mixed);
    free(c->image);
    free(c->previous_iterate);
    free(c->hold);
    free(c->own_hold);
    free(c->target);
    free(c->pose_preview);
    free(c->rate_preview);
    free(c->acceleration_preview);
    free(c->shifted_plan);
    free(c->shifted_states);
    free(c->which);
    free(c);
}

/* -- the shooting (control/shooting.py) over the controller's buffers -------------------------- */
static void forget_models(NmpcController *c) {
    c->m.has_models = 0;
    c->m.cursor = 0;
    c->m.has_next = 0;
}

/* Intervals at plan (N x 6) and states ((N + 1) x 12): the legs at nodes 1..N, no end states yet. */
static void at_points(NmpcController *c, Intervals *v, const double *plan, const double *states) {
    int k;
    if (v->plan != plan) memcpy(v->plan, plan, sizeof(double) * (size_t)c->n * 6);
    if (v->states != states) memcpy(v->states, states, sizeof(double) * (size_t)(c->n + 1) * 12);
    for (k = 0; k < c->n * 12; ++k) v->ends[k] = NAN;
    rti_legs(c->solver, v->states + 12, v->lengths, v->leg_jacobians);
    v->has_riccati = 0;
}

/* Every interval at states and plan, driven by disturbance: end states and models (exact: RK4's own). */
static void linearise_intervals(NmpcController *c, const double *states, const double *plan,
                                const double *disturbance, int exact, double *ends, double *model_a, double *model_b) {
    int j;
    for (j = 0; j < c->n; ++j) c->which[j] = j;
    rti_linearise(c->solver, c->n, c->which, states, plan, disturbance, exact, ends, model_a, model_b);
}

static void linearise_every(NmpcController *c, Intervals *v, const double *plan, const double *states, int exact) {
    c->m.has_models = 1;
    at_points(c, v, plan, states);
    linearise_intervals(c, v->states, v->plan, c->m.disturbance, exact, v->ends, c->model_a, c->model_b);
}

/* The points to linearise at from x0 when none were prepared (Shooting.points), into the shifted buffers. */
static void points(NmpcController *c, const double *x0, const double *hold) {
    int n = c->n, j, k;
    memcpy(c->shifted_states, x0, sizeof(double) * 12);
    if (!c->m.has_plan) {
        for (j = 0; j < n; ++j)
            for (k = 0; k < 6; ++k) c->shifted_plan[6 * j + k] = clip(hold[6 * j + k], c->force_low[k], c->force_high[k]);
        rti_rollout(c->solver, x0, c->shifted_plan, c->m.disturbance, c->shifted_states + 12);
        return;
    }
    memcpy(c->shifted_plan, c->plan + 6, sizeof(double) * (size_t)(n - 1) * 6);
    memcpy(c->shifted_plan + 6 * (n - 1), c->plan + 6 * (n - 1), sizeof(double) * 6);
    memcpy(c->shifted_states + 12, c->states + 24, sizeof(double) * (size_t)(n - 1) * 12);
    memcpy(c->shifted_states + 12 * n, c->states + 12 * n, sizeof(double) * 12);
}

/* -- the solver's phases (control/rti.py) ---------------------------------------------------------- */
static void solver_prepare_next(NmpcController *c) {
    int n = c->n, fresh = c->numbers.relinearise < n ? c->numbers.relinearise : n, count = fresh - 1, k, j;
    int *kept;
    if (c->m.has_next || !c->m.has_plan || !c->m.has_models) return;
    memmove(c->model_a, c->model_a + 144, sizeof(double) * (size_t)(n - 1) * 144);
    memmove(c->model_b, c->model_b + 72, sizeof(double) * (size_t)(n - 1) * 72);
    memcpy(c->shifted_plan, c->plan + 6, sizeof(double) * (size_t)(n - 1) * 6);
    memcpy(c->shifted_plan + 6 * (n - 1), c->plan + 6 * (n - 1), sizeof(double) * 6);
    memcpy(c->shifted_states, c->states + 12, sizeof(double) * (size_t)n * 12);
    memcpy(c->shifted_states + 12 * n, c->states + 12 * n, sizeof(double) * 12);
    at_points(c, &c->next, c->shifted_plan, c->shifted_states);
    /* the first interval at the state predicted for the next measurement, and `count` others in turn */
    c->which[0] = 0;
    for (k = 0; k < count; ++k) c->which[1 + k] = (c->m.cursor + k) % (n - 1) + 1;
    if (count > 0) c->m.cursor = c->which[count];
    rti_linearise(c->solver, count + 1, c->which, c->next.states, c->next.plan, c->m.disturbance, 0, c->next.ends,
                  c->model_a, c->model_b);
    kept = c->which + count + 1; /* the others' end states, without sensitivities */
    {
        int m = 0;
        for (j = 1; j < n; ++j) {
            int fresh_one = 0;
            for (k = 1; k <= count; ++k) fresh_one |= c->which[k] == j;
            if (!fresh_one) kept[m++] = j;
        }
        if (m) rti_ends(c->solver, m, kept, c->next.states, c->next.plan, c->m.disturbance, c->next.ends);
    }
    c->m.has_next = 1;
    if (c->m.has_terminal) {
        rti_riccati_matrices(c->solver, c->m.terminal, c->model_a + 144, c->model_b + 72, c->next.values,
                             c->next.gains, c->next.inverses);
        c->next.has_riccati = 1;
    }
}

/* The step's intervals: as prepared (the QP starts the first from x0, off its linearisation point); a
   first step's at the plan solved ahead for its order (guess >= 0), exactly; else all now (cold). */
static void step_intervals(NmpcController *c, const double *x0, const double *hold, int guess) {
    if (c->m.has_next) {
        c->m.has_next = 0;
        return;
    }
    if (guess >= 0) {
        const Guess *g = &c->guess[guess];
        int n = c->n;
        if (!memcmp(x0, g->states, sizeof(double) * 12) &&
            !memcmp(c->m.disturbance, g->disturbance, sizeof(double) * 6)) {
            c->m.has_models = 1; /* (as linearise_every leaves it, from the prepared linearisation) */
            memcpy(c->next.plan, g->plan, sizeof(double) * (size_t)n * 6);
            memcpy(c->next.states, g->states, sizeof(double) * (size_t)(n + 1) * 12);
            memcpy(c->next.ends, g->ends, sizeof(double) * (size_t)n * 12);
            memcpy(c->next.lengths, g->lengths, sizeof(double) * (size_t)n * 6);
            memcpy(c->next.leg_jacobians, g->leg_jacobians, sizeof(double) * (size_t)n * 36);
            memcpy(c->model_a, g->model_a, sizeof(double) * (size_t)n * 144);
            memcpy(c->model_b, g->model_b, sizeof(double) * (size_t)n * 72);
            c->next.has_riccati = 0;
            return;
        }
        memcpy(c->shifted_states, x0, sizeof(double) * 12);
        memcpy(c->shifted_states + 12, g->states + 12, sizeof(double) * (size_t)n * 12);
        linearise_every(c, &c->next, g->plan, c->shifted_states, 1);
        return;
    }
    points(c, x0, hold);
    linearise_every(c, &c->next, c->shifted_plan, c->shifted_states, 0);
}

static int qp_solve(NmpcController *c, const Intervals *v, const double *x0, char *message, size_t size) {
    RtiStep step;
    int stage;
    step.x0 = x0;
    step.plan = v->plan;
    step.states = v->states;
    step.ends = v->ends;
    step.lengths = v->lengths;
    step.leg_jacobians = v->leg_jacobians;
    step.values = v->has_riccati ? v->values : NULL;
    step.gains = v->has_riccati ? v->gains : NULL;
    step.inverses = v->has_riccati ? v->inverses : NULL;
    step.model_a = c->model_a;
    step.model_b = c->model_b;
    step.terminal = c->m.terminal;
    step.previous_force = c->m.has_previous_force ? c->m.previous_force : NULL;
    step.bias = c->m.bias;
    step.target = c->target;
    step.hold = c->own_hold;
    step.full_qp_first = c->m.full_qp;
    if (rti_solve(c->solver, &step, c->answer_forces, c->answer_predicted, &stage, message, size)) return 1;
    c->m.full_qp = rti_soft_active(c->solver);
    return 0;
}

/* SQP iterations until the plan is a fixed point (RealTimeIteration.solve_converged). 0 with the answer
   in answer_*, or 1 (no answer); message: why not converged or failed. */
static int solve_converged(NmpcController *c, const double *x0, int budget, int *done, char *message, size_t size) {
    int n = c->n, unknowns = 18 * n, k;
    char why[RTI_MESSAGE];
    anderson_reset(c->mixing);
    if (qp_solve(c, &c->next, x0, message, size)) {
        *done = 1;
        return 1;
    }
    memcpy(c->previous_iterate, c->next.plan, sizeof(double) * (size_t)n * 6);
    memcpy(c->previous_iterate + 6 * n, c->next.states + 12, sizeof(double) * (size_t)n * 12);
    *done = 1;
    for (;;) {
        double change = 0.0;
        memcpy(c->image, c->answer_forces, sizeof(double) * (size_t)n * 6);
        memcpy(c->image + 6 * n, c->answer_predicted, sizeof(double) * (size_t)n * 12);
        for (k = 0; k < unknowns; ++k) {
            double d = fabs(c->image[k] - c->previous_iterate[k]);
            if (d > change || isnan(d)) change = d;
        }
        if (change <= CONVERGED_CHANGE) return 0;
        if (*done == budget) {
            if (budget < MAX_ITERATIONS) return 0;
            say(message, size, "the first plan did not converge in %d iterations (last change %.3g)", *done, change);
            return 0;
        }
        if (anderson_next(c->mixing, c->previous_iterate, c->image, c->mixed)) {
            say(message, size, "no memory for the first step's iteration");
            return 0;
        }
        memcpy(c->previous_iterate, c->mixed, sizeof(double) * (size_t)unknowns);
        memcpy(c->iterate.states, x0, sizeof(double) * 12);
        memcpy(c->iterate.states + 12, c->mixed + 6 * n, sizeof(double) * (size_t)n * 12);
        linearise_every(c, &c->iterate, c->mixed, c->iterate.states, 1);
        {
            double *forces = c->answer_forces, *predicted = c->answer_predicted;
            double *kept_forces = c->image, *kept_predicted = c->image + 6 * n; /* the last answer, kept */
            memcpy(kept_forces, forces, sizeof(double) * (size_t)n * 6);
            memcpy(kept_predicted, predicted, sizeof(double) * (size_t)n * 12);
            *done += 1;
            if (qp_solve(c, &c->iterate, x0, why, sizeof why)) {
                memcpy(forces, kept_forces, sizeof(double) * (size_t)n * 6);
                memcpy(predicted, kept_predicted, sizeof(double) * (size_t)n * 12);
                say(message, size, "iteration %d of the first plan failed (%s): kept the one before", *done, why);
                return 0;
            }
        }
    }
}

/* -- the controller (control/nmpc.py) ---------------------------------------------------------------- */
static void one_interval(NmpcController *c, const double *state, const double *force, const double *disturbance,
                         double *end, double *a, double *b) {
    double u[6], plan[6], ends[12];
    int k, first = 0;
    for (k = 0; k < 6; ++k) {
        plan[k] = force[k];
        u[k] = disturbance[k];
    }
    rti_linearise(c->solver, 1, &first, state, plan, u, 0, ends, a, b);
    memcpy(end, ends, sizeof ends);
}

static int check_reference(NmpcController *c, const double *reference, char *message, size_t size) {
    double x[12] = {0}, lengths[6], jacobian[36];
    int k;
    for (k = 0; k < 6; ++k)
        if (fabs(reference[6 + k]) > MAX_REFERENCE_RATE) {
            say(message, size, "%s = %g %s is out of range; allowed range [-%g, %g] %s", REFERENCE_NAMES[6 + k],
                reference[6 + k], RATE_UNITS[k], MAX_REFERENCE_RATE, MAX_REFERENCE_RATE, RATE_UNITS[k]);
            return 1;
        }
    memcpy(x, reference, sizeof(double) * 6);
    rti_leg(c->solver, x, lengths, jacobian);
    for (k = 0; k < 6; ++k)
        if (!(lengths[k] >= c->numbers.leg_min && lengths[k] <= c->numbers.leg_max)) {
            say(message, size,
                "the reference pose (x_ref .. yaw_ref = [%.4g, %.4g, %.4g, %.4g, %.4g, %.4g]) is outside the "
                "workspace: leg %d would be %.4g m long; allowed stroke [%g, %g] m",
                reference[0], reference[1], reference[2], reference[3], reference[4], reference[5], k + 1, lengths[k],
                c->numbers.leg_min, c->numbers.leg_max);
            return 1;
        }
    return 0;
}

/* Forget everything: a cold start next (Nmpc.reset); the reference set before the first step is kept. */
static void start_from(NmpcController *c, const double *initial_reference) {
    memset(&c->m, 0, sizeof c->m);
    c->m.loop_delay = c->m.reference_lag = -1;
    c->m.search.found = c->m.search.candidate = -1;
    c->next.has_riccati = 0;
    if (initial_reference) {
        memcpy(c->m.initial_reference, initial_reference, sizeof c->m.initial_reference);
        c->m.has_initial_reference = 1;
    }
}

static void save_memory(const NmpcController *c, Memory *memory, double *block) {
    *memory = c->m;
    memory->next_riccati = c->next.has_riccati;
    memcpy(block, c->block, sizeof(double) * c->block_size);
}

static void restore_memory(NmpcController *c, const Memory *memory, const double *block) {
    c->m = *memory;
    c->next.has_riccati = memory->next_riccati;
    memcpy(c->block, block, sizeof(double) * c->block_size);
}

/* A run's first step: the reference's lag (1 when it is still the one set in initialization, as in
   Jacobi order), the loop delay to start from, no forces given out yet. */
static void begin(NmpcController *c, const double *reference) {
    int delay;
    c->m.reference_lag = c->m.has_initial_reference && same(c->m.initial_reference, reference, 12);
    delay = c->numbers.input_delay >= 0 ? c->numbers.input_delay : c->m.reference_lag;
    c->m.loop_delay = delay;
    memset(c->m.forces_out, 0, sizeof c->m.forces_out);
    memset(&c->m.search, 0, sizeof c->m.search);
    c->m.search.found = delay;
    c->m.search.candidate = -1;
    c->m.has_search = 1;
    c->m.has_hypotheses = 0;
}

static void change_delay(NmpcController *c, int delay) {
    int k;
    c->m.loop_delay = delay;
    forget_models(c);
    if (c->numbers.offset_free && c->m.has_search)
        for (k = 0; k < 6; ++k) {
            c->m.estimate[12 + k] = c->m.search.disturbances[delay * 6 + k];
            c->m.estimate[18 + k] = 0.0;
        }
}

static void learn(NmpcController *c, const double *measured) {
    const NmpcNumbers *s = &c->numbers;
    double limit[6], ahead[6], change[6];
    int k, j, rows = s->rates_from_lengths ? 6 : 12;
    int stale = c->m.has_measured && same(measured, c->m.measured, 12);
    memset(c->m.bias, 0, sizeof c->m.bias);
    if (c->m.has_prediction && s->bias_correction)
        for (k = 0; k < 6; ++k) c->m.bias[k] = measured[k] - c->m.predicted_state[k];
    for (k = 0; k < 6; ++k) limit[k] = c->force_high[k] - c->force_low[k];
    if (!s->offset_free || !c->m.has_prediction || !c->m.has_estimate || !c->m.has_gain) {
        memset(c->m.estimate, 0, sizeof c->m.estimate);
        memcpy(c->m.estimate, measured, sizeof(double) * 12);
        if (s->offset_free) {
            memcpy(c->m.covariance, s->initial_covariance, sizeof c->m.covariance);
            c->m.has_covariance = 1;
        }
        c->m.has_estimate = 1;
    } else if (stale) {
        memcpy(c->m.estimate, measured, sizeof(double) * 12);
    } else {
        double before[KZ], after[KZ];
        memcpy(before, c->m.predicted_state, sizeof(double) * 12);
        for (k = 0; k < 6; ++k) {
            before[12 + k] = c->m.estimate[12 + k] + c->h * c->m.estimate[18 + k];
            before[18 + k] = c->m.estimate[18 + k];
        }
        kalman_update(before, c->m.gain, rows, measured, after);
        for (k = 0; k < 6; ++k) after[12 + k] = clip(after[12 + k], -limit[k], limit[k]);
        memcpy(c->m.estimate, after, sizeof after);
    }
    c->m.has_gain = 0;
    if (!stale && c->m.has_hypotheses && c->m.has_inverse &&
        delay_learn(&c->m.search, c->m.hypothesis_predictions, c->m.predicted_inverse, measured, limit, c->h) &&
        s->input_delay < 0)
        change_delay(c, c->m.search.found);
    c->m.has_hypotheses = 0;
    memcpy(c->m.measured, measured, sizeof c->m.measured);
    c->m.has_measured = 1;
    for (k = 0; k < 6; ++k) {
        ahead[k] = clip(c->m.estimate[12 + k] + c->m.loop_delay * c->h * c->m.estimate[18 + k], -limit[k], limit[k]);
        change[k] = ahead[k] - c->m.disturbance[k];
    }
    if (c->m.has_next && c->m.has_models) /* the prepared end states, moved to first order */
        for (j = 0; j < c->n; ++j)
            for (k = 0; k < 12; ++k) {
                double sum = 0.0;
                int i;
                for (i = 0; i < 6; ++i) sum += c->model_b[72 * j + 6 * k + i] * change[i];
                c->next.ends[12 * j + k] += sum;
            }
    memcpy(c->m.disturbance, ahead, sizeof ahead);
}

/* The state when the next force takes effect (Nmpc._propagate), into x0: end states alone; the first
   interval's derivatives (the next measurement's prediction's) are the preparation's. */
static void propagate(NmpcController *c, double *x0) {
    double state[12], next[12], disturbance[6];
    int delay = c->m.loop_delay, k, i, first = 0;
    memcpy(state, c->m.estimate, sizeof state);
    for (k = 0; k < delay; ++k) {
        const double *force = c->m.forces_out + 6 * (FORCES_KEPT - delay + k);
        for (i = 0; i < 6; ++i) disturbance[i] = c->m.estimate[12 + i] + k * c->h * c->m.estimate[18 + i];
        if (k == 0) {
            memcpy(c->m.predicted_from, state, sizeof state);
            memcpy(c->m.predicted_from + 12, force, sizeof(double) * 6);
            memcpy(c->m.predicted_from + 18, disturbance, sizeof disturbance);
        }
        rti_ends(c->solver, 1, &first, state, force, disturbance, next);
        memcpy(state, next, sizeof state);
        if (k == 0) {
            memcpy(c->m.predicted_state, state, sizeof state);
            c->m.has_predicted_from = 1;
            c->m.has_prediction = 1;
            c->m.has_inverse = 0;
        }
    }
    memcpy(x0, state, sizeof state);
}

static int reference_lead(const NmpcController *c) {
    int lag = c->m.reference_lag > 0 ? c->m.reference_lag : 0, delay = c->m.loop_delay > 0 ? c->m.loop_delay : 0;
    return lag + (lag < delay ? lag : delay);
}

static void preview(NmpcController *c, const double *reference) {
    double acceleration[6] = {0}, jerk[6] = {0};
    int lead = reference_lead(c), j, k;
    if (c->m.has_previous_rate) {
        for (k = 0; k < 6; ++k) acceleration[k] = (reference[6 + k] - c->m.previous_rate_ref[k]) / c->h;
        if (c->m.has_previous_acceleration && lead)
            for (k = 0; k < 6; ++k) jerk[k] = (acceleration[k] - c->m.previous_acceleration_ref[k]) / c->h;
        memcpy(c->m.previous_acceleration_ref, acceleration, sizeof acceleration);
        c->m.has_previous_acceleration = 1;
    }
    memcpy(c->m.previous_rate_ref, reference + 6, sizeof(double) * 6);
    c->m.has_previous_rate = 1;
    for (k = 0; k < 6; ++k) acceleration[k] += 0.5 * c->h * jerk[k];
    for (j = 0; j < c->n; ++j) {
        double ahead = c->h * (j + lead);
        for (k = 0; k < 6; ++k) {
            c->pose_preview[6 * j + k] = reference[k] + ahead * reference[6 + k] + ahead * ahead / 2 * acceleration[k] +
                                         ahead * ahead * ahead / 6 * jerk[k];
            c->rate_preview[6 * j + k] = reference[6 + k] + ahead * acceleration[k] + ahead * ahead / 2 * jerk[k];
            c->acceleration_preview[6 * j + k] = acceleration[k] + ahead * jerk[k];
        }
    }
}

static void terminal_weight(NmpcController *c) {
    double x[12], end[12], a[144], b[72], zero[6] = {0};
    memcpy(x, c->pose_preview + 6 * (c->n - 1), sizeof(double) * 6);
    memcpy(x + 6, c->rate_preview + 6 * (c->n - 1), sizeof(double) * 6);
    memcpy(c->m.terminal, c->numbers.state_weight, sizeof c->m.terminal);
    c->m.has_terminal = 1;
    if (!c->numbers.terminal_cost) return;
    one_interval(c, x, c->hold + 6 * (c->n - 1), zero, end, a, b);
    if (riccati_solve(12, 6, a, b, c->numbers.state_weight, c->numbers.force_weight, 100, c->m.terminal))
        memcpy(c->m.terminal, c->numbers.state_weight, sizeof c->m.terminal);
}

/* Keep a solved plan or fall back (Nmpc._apply); the status. */
static int apply(NmpcController *c, const double *x0, int solved, double *force) {
    int n = c->n, k;
    if (solved) {
        memcpy(c->plan, c->answer_forces, sizeof(double) * (size_t)n * 6);
        memcpy(c->states, x0, sizeof(double) * 12);
        memcpy(c->states + 12, c->answer_predicted, sizeof(double) * (size_t)n * 12);
        c->m.has_plan = 1;
        memcpy(force, c->plan, sizeof(double) * 6);
        return 0;
    }
    {
        int finite = 1;
        for (k = 0; k < 6; ++k) finite &= isfinite(c->next.plan[k]) != 0;
        for (k = 0; k < 6; ++k) {
            double value = finite ? c->next.plan[k] : (c->m.has_previous_force ? c->m.previous_force[k] : 0.0);
            value = clip(value, c->force_low[k], c->force_high[k]);
            if (c->m.has_previous_force && c->has_change)
                value = clip(value, c->m.previous_force[k] + c->change_low[k], c->m.previous_force[k] + c->change_high[k]);
            force[k] = value;
        }
    }
    memcpy(c->plan, c->next.plan, sizeof(double) * (size_t)n * 6);
    memcpy(c->states, c->next.states, sizeof(double) * (size_t)(n + 1) * 12);
    c->m.has_plan = 1;
    return 1;
}

static void expect(NmpcController *c, const double *x0, const double *force, int solved) {
    if (solved && c->m.has_models) {
        memcpy(c->m.predicted_state, c->answer_predicted, sizeof(double) * 12);
        memcpy(c->m.predicted_transition, c->model_a, sizeof c->m.predicted_transition);
        memcpy(c->m.predicted_sensitivity, c->model_b, sizeof c->m.predicted_sensitivity);
    } else {
        one_interval(c, x0, force, c->m.disturbance, c->m.predicted_state, c->m.predicted_transition,
                     c->m.predicted_sensitivity);
    }
    c->m.has_predicted_from = 0;
    c->m.has_prediction = 1;
    c->m.has_inverse = 0;
}

void nmpc_prepare_next(NmpcController *c) {
    const NmpcNumbers *s = &c->numbers;
    const int searching = !delay_settled(&c->m.search); /* (the inverse below is the search's alone) */
    solver_prepare_next(c);
    if (c->m.has_predicted_from) {
        double end[12];
        const double *from = c->m.predicted_from;
        one_interval(c, from, from + 12, from + 18, end, c->m.predicted_transition, c->m.predicted_sensitivity);
        c->m.has_predicted_from = 0;
    }
    if (searching && c->m.has_prediction && !c->m.has_inverse) {
        double measured[72];
        int k;
        memcpy(measured, c->m.predicted_sensitivity, sizeof measured);
        if (s->rates_from_lengths) /* a differenced rate is the mean over the sample */
            for (k = 36; k < 72; ++k) measured[k] *= 0.5;
        if (!linalg_pseudo_inverse(12, 6, measured, c->m.predicted_inverse)) c->m.has_inverse = 1;
    }
    if (s->offset_free && !c->m.has_gain && c->m.has_covariance && c->m.has_prediction) {
        double f[KZ * KZ], noise[144], after[KZ * KZ];
        int rows = s->rates_from_lengths ? 6 : 12;
        kalman_transition(c->m.predicted_transition, c->m.predicted_sensitivity, c->h, f);
        if (s->legs_only) {
            double lengths[6], jacobian[36], identity[36] = {0}, inverse[36], legs[36];
            int i, j;
            for (i = 0; i < 6; ++i) identity[7 * i] = 1.0;
            rti_leg(c->solver, c->m.predicted_state, lengths, jacobian);
            if (linalg_solve(6, 6, jacobian, identity, inverse)) linalg_pseudo_inverse(6, 6, jacobian, inverse);
            linalg_multiply_by_transposed(6, 6, 6, inverse, inverse, legs);
            memset(noise, 0, sizeof noise);
            for (i = 0; i < 6; ++i)
                for (j = 0; j < 6; ++j) {
                    noise[12 * i + j] = s->noise_leg * s->noise_leg * legs[6 * i + j];
                    noise[12 * (6 + i) + 6 + j] = s->noise_leg_rate * s->noise_leg_rate * legs[6 * i + j];
                }
        } else {
            memcpy(noise, s->state_noise, sizeof noise);
        }
        kalman_prepare_update(c->m.covariance, f, s->process, noise, rows, c->m.gain, after);
        memcpy(c->m.covariance, after, sizeof after);
        c->m.has_gain = 1;
    }
    if (searching && !c->m.has_hypotheses && c->m.has_measured && c->m.has_search) {
        delay_predict(&c->m.search, c->solver, c->m.measured, c->m.forces_out, FORCES_KEPT, s->rates_from_lengths,
                      c->m.hypothesis_predictions);
        c->m.has_hypotheses = 1;
    }
}

/* nmpc_step, a first step started from guess `warm` (>= 0) and solved to convergence; -1: as the
   step is given (Nmpc._step). */
static int step_from(NmpcController *c, const double *measured, const double *reference, double *force,
                     int *status, int *iterations, char *message, size_t size, int warm) {
    double x0[12];
    int k, j, first, solved, had, guess = -1;
    if (message && size) message[0] = '\0';
    for (k = 0; k < 24; ++k) {
        double value = k < 12 ? measured[k] : reference[k - 12];
        if (!isfinite(value)) { /* (as Python writes a float: nan, inf, -inf) */
            say(message, size, "%s = %s is not finite; allowed: a finite real number",
                k < 12 ? STATE_NAMES[k] : REFERENCE_NAMES[k - 12], isnan(value) ? "nan" : value > 0 ? "inf" : "-inf");
            return 3;
        }
    }
    if (check_reference(c, reference, message, size)) return 3;
    had = c->prepared.ready;
    c->prepared.ready = 0; /* (used by this step or never) */
    if (had && same(c->prepared.inputs, measured, 12) && same(c->prepared.inputs + 12, reference, 12)) {
        restore_memory(c, &c->prepared.memory, c->prepared_block);
        memcpy(force, c->prepared.force, sizeof(double) * 6);
        *status = c->prepared.status;
        *iterations = c->prepared.iterations;
        say(message, size, "%s", c->prepared.message);
        return 0;
    }
    nmpc_prepare_next(c); /* when the caller did not */
    first = !c->m.has_previous_force;
    if (first) {
        begin(c, reference);
        if (warm >= 0)
            guess = warm;
        else if (had && c->prepared.has_guess[c->m.reference_lag])
            guess = c->m.reference_lag;
        if (guess >= 0) c->m.full_qp = c->prepared.guess_full_qp[guess];
    }
    learn(c, measured);
    propagate(c, x0);
    preview(c, reference);
    for (j = 0; j < c->n; ++j) {
        rti_hold(c->solver, c->pose_preview + 6 * j, c->rate_preview + 6 * j, c->acceleration_preview + 6 * j,
                 c->hold + 6 * j);
        for (k = 0; k < 6; ++k) c->own_hold[6 * j + k] = c->hold[6 * j + k] - c->m.disturbance[k];
    }
    step_intervals(c, x0, c->own_hold, guess);
    if (!c->m.has_terminal) terminal_weight(c);
    for (j = 0; j < c->n; ++j)
        for (k = 0; k < 6; ++k) {
            c->target[12 * j + k] = c->pose_preview[6 * j + k] - c->m.bias[k];
            c->target[12 * j + 6 + k] = c->rate_preview[6 * j + k];
        }
    *iterations = 1;
    if (first) { /* from a plan solved ahead within the sample's budget, else cold to convergence */
        int budget = guess >= 0 && warm < 0 && c->numbers.first_step_qps ? c->numbers.first_step_qps : MAX_ITERATIONS;
        solved = !solve_converged(c, x0, budget, iterations, message, size);
    } else {
        solved = !qp_solve(c, &c->next, x0, message, size);
    }
    *status = apply(c, x0, solved, force);
    if (*status) { /* (as the Python controller says it) */
        size_t used = message ? strlen(message) : 0;
        if (message && used < size) snprintf(message + used, size - used, ": applied the shifted previous plan");
    }
    if (!c->m.loop_delay) expect(c, x0, force, solved);
    memmove(c->m.forces_out, c->m.forces_out + 6, sizeof(double) * (FORCES_KEPT - 1) * 6);
    memcpy(c->m.forces_out + 6 * (FORCES_KEPT - 1), force, sizeof(double) * 6);
    memcpy(c->m.previous_force, force, sizeof c->m.previous_force);
    c->m.has_previous_force = 1;
    return 0;
}

int nmpc_step(NmpcController *c, const double *measured, const double *reference, double *force, int *status,
              int *iterations, char *message, size_t size) {
    return step_from(c, measured, reference, force, status, iterations, message, size, -1);
}

/* The plan just solved as the guess for step order `lag`, linearised exactly at it (what a first step
   from it would do first; here, in initialization, rather than in the first sample). */
static void keep_guess(NmpcController *c, int lag) {
    Guess *g = &c->guess[lag];
    int n = c->n;
    memcpy(g->plan, c->plan, sizeof(double) * (size_t)n * 6);
    memcpy(g->states, c->states, sizeof(double) * (size_t)(n + 1) * 12);
    memcpy(g->disturbance, c->m.disturbance, sizeof(double) * 6);
    rti_legs(c->solver, g->states + 12, g->lengths, g->leg_jacobians);
    linearise_intervals(c, g->states, g->plan, g->disturbance, 1, g->ends, g->model_a, g->model_b);
    c->prepared.guess_full_qp[lag] = c->m.full_qp;
}

int nmpc_prepare(NmpcController *c, const double *state, const double *reference, char *message, size_t size) {
    double force[6], ahead[12];
    int status, iterations, k, failed;
    char ignored[RTI_MESSAGE];
    Prepared *p = &c->prepared;
    if (c->m.has_previous_force) return 0; /* stepped already: nothing to prepare */
    p->ready = 0;
    start_from(c, reference);
    failed = nmpc_step(c, state, reference, force, &status, &iterations, p->message, sizeof p->message);
    if (failed) {
        say(message, size, "%s", p->message);
        start_from(c, reference); /* (the reference is kept: it tells the step order) */
        return failed;
    }
    save_memory(c, &p->memory, c->prepared_block);
    memcpy(p->force, force, sizeof force);
    p->status = status;
    p->iterations = iterations;
    keep_guess(c, 1);
    p->has_guess[1] = 1;
    /* Gauss-Seidel order's first reference is the next sample's: the one given, a sample on */
    for (k = 0; k < 6; ++k) {
        ahead[k] = reference[k] + c->h * reference[6 + k];
        ahead[6 + k] = reference[6 + k];
    }
    start_from(c, reference);
    /* from the plan just solved: a nearby problem, fewer QPs than from cold */
    p->has_guess[0] = !step_from(c, state, ahead, force, &status, &iterations, ignored, sizeof ignored, 1);
    if (p->has_guess[0]) keep_guess(c, 0);
    start_from(c, reference);
    memcpy(p->inputs, state, sizeof(double) * 12);
    memcpy(p->inputs + 12, reference, sizeof(double) * 12);
    p->ready = 1;
    return 0;
}

/* -- the state as bytes (an FMU state's serialization) ---------------------------------------- */
#define STATE_MAGIC 0x4e4d5043u /* "NMPC" */

typedef struct {
    unsigned magic, horizon;
    unsigned long long block_size, memory_size, prepared_size;
} StateHeader;

size_t nmpc_state_size(const NmpcController *c) {
    return sizeof(StateHeader) + sizeof(Memory) + sizeof(Prepared) + sizeof(double) * c->block_size * 2 +
           sizeof(double) * c->guess_size * 2;
}

/* Append `count` bytes at *cursor. */
static void put(unsigned char **cursor, const void *from, size_t count) {
    memcpy(*cursor, from, count);
    *cursor += count;
}

static void take(const unsigned char **cursor, void *to, size_t count) {
    memcpy(to, *cursor, count);
    *cursor += count;
}

int nmpc_get_state(const NmpcController *c, unsigned char *bytes, size_t size) {
    StateHeader header = {STATE_MAGIC, (unsigned)c->n, c->block_size, sizeof(Memory), sizeof(Prepared)};
    Memory memory;
    unsigned char *cursor = bytes;
    int k;
    if (size < nmpc_state_size(c)) return 1;
    memory = c->m;
    memory.next_riccati = c->next.has_riccati;
    put(&cursor, &header, sizeof header);
    put(&cursor, &memory, sizeof memory);
    put(&cursor, &c->prepared, sizeof c->prepared);
    put(&cursor, c->block, sizeof(double) * c->block_size);
    put(&cursor, c->prepared_block, sizeof(double) * c->block_size);
    for (k = 0; k < 2; ++k) put(&cursor, c->guess[k].data, sizeof(double) * c->guess_size);
    return 0;
}

int nmpc_set_state(NmpcController *c, const unsigned char *bytes, size_t size, char *message, size_t message_size) {
    StateHeader header;
    Memory memory;
    const unsigned char *cursor = bytes;
    int k;
    if (size != nmpc_state_size(c)) {
        say(message, message_size, "the NMPC state has %zu bytes; this controller's has %zu", size,
            nmpc_state_size(c));
        return 3;
    }
    take(&cursor, &header, sizeof header);
    if (header.magic != STATE_MAGIC || header.horizon != (unsigned)c->n || header.block_size != c->block_size ||
        header.memory_size != sizeof(Memory) || header.prepared_size != sizeof(Prepared)) {
        say(message, message_size, "the NMPC state is not one of this controller's (horizon %u, here %d)",
            header.horizon, c->n);
        return 3;
    }
    take(&cursor, &memory, sizeof memory);
    take(&cursor, &c->prepared, sizeof c->prepared);
    take(&cursor, c->block, sizeof(double) * c->block_size);
    take(&cursor, c->prepared_block, sizeof(double) * c->block_size);
    for (k = 0; k < 2; ++k) take(&cursor, c->guess[k].data, sizeof(double) * c->guess_size);
    c->m = memory;
    c->next.has_riccati = memory.next_riccati;
    return 0;
}

int nmpc_state_from_legs(NmpcController *c, const double *lengths, const double *rates, double *state, char *message,
                         size_t size) {
    double pose[6], x[12] = {0}, found[6], jacobian[36], error[6], step[6], residual = INFINITY;
    int k, iteration;
    for (k = 0; k < 12; ++k) {
        double value = k < 6 ? lengths[k] : rates[k - 6];
        if (!isfinite(value)) {
            say(message, size, "%sL%d = %s is not finite; allowed: a finite real number", k < 6 ? "" : "d", k % 6 + 1,
                isnan(value) ? "nan" : value > 0 ? "inf" : "-inf");
            return 3;
        }
    }
    if (c->m.has_prediction) {
        memcpy(pose, c->m.predicted_state, sizeof pose);
    } else {
        memset(pose, 0, sizeof pose);
        pose[2] = c->numbers.home_height;
    }
    for (iteration = 0; iteration < NEWTON_ITERATIONS; ++iteration) {
        memcpy(x, pose, sizeof pose);
        rti_leg(c->solver, x, found, jacobian);
        residual = 0.0;
        for (k = 0; k < 6; ++k) {
            error[k] = found[k] - lengths[k];
            if (fabs(error[k]) > residual || isnan(error[k])) residual = fabs(error[k]);
        }
        if (residual <= NEWTON_TOLERANCE) {
            if (linalg_solve(6, 1, jacobian, rates, state + 6)) break;
            memcpy(state, pose, sizeof pose);
            return 0;
        }
        if (linalg_solve(6, 1, jacobian, error, step)) break;
        for (k = 0; k < 6; ++k) pose[k] -= step[k];
        {
            int finite = 1;
            for (k = 0; k < 6; ++k) finite &= isfinite(pose[k]) != 0;
            if (!finite || fabs(pose[4]) > c->numbers.max_pitch) break;
        }
    }
    say(message, size,
        "forward kinematics found no pose for the measured leg lengths L1 .. L6 = [%.6g, %.6g, %.6g, %.6g, %.6g, "
        "%.6g] m (residual %.3g m, allowed %g m); the measurement is not of this platform's geometry or jumped far "
        "from the predicted pose",
        lengths[0], lengths[1], lengths[2], lengths[3], lengths[4], lengths[5], residual, NEWTON_TOLERANCE);
    return 3;
}

/* -- what the NMPC FMU reports, and new settings within a run ----------------------------------- */
void nmpc_report(const NmpcController *c, NmpcReport *report) {
    memcpy(report->disturbance, c->m.disturbance, sizeof report->disturbance);
    if (c->m.has_estimate) memcpy(report->estimate, c->m.estimate, sizeof report->estimate);
    else memset(report->estimate, 0, sizeof report->estimate);
    report->loop_delay = c->m.loop_delay;
    report->delay_found = c->m.search.found;
    report->reference_lead = reference_lead(c);
}

void nmpc_forget(NmpcController *c, int settings, int relinearise, int parameters) {
    c->prepared.ready = 0; /* (Python drops the prepared first step with its guesses) */
    c->prepared.has_guess[0] = c->prepared.has_guess[1] = 0;
    c->m.has_terminal = 0;
    if (settings) {
        c->m.has_gain = 0; /* made again with the new noise levels */
        if (relinearise) {
            forget_models(c);
            if (c->numbers.input_delay >= 0 && c->m.has_previous_force) c->m.loop_delay = c->numbers.input_delay;
        } else if (c->m.has_next) {
            c->next.has_riccati = 0; /* the prepared Riccati matrices used the old weights */
        }
    }
    if (parameters) forget_models(c);
}
