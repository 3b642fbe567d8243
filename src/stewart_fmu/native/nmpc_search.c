/* The NMPC's loop-delay search and Anderson mixing in C (nmpc_search.h). */
#include "nmpc_search.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "nmpc_linalg.h"

#define WINDOW_S 0.05       /* the scores' exponential window (s) */
#define SWITCH_RATIO 0.3    /* a hypothesis replaces the delay found below this share of its score ... */
#define DWELL_STEPS 5       /* ... this many steps in a row */
#define CONFIRMED_STEPS 50  /* steps as the clear best before the delay is kept for the run */
#define RESTART_GROWTH 2.0  /* Anderson: a residual this much above the smallest kept drops the history */

int delay_learn(DelaySearch *s, const double *predictions, const double *inverse, const double *measured,
                const double *force_limit, double sample_time) {
    double weight = exp(-sample_time / WINDOW_S), second = INFINITY, lowest = INFINITY;
    int h, i, k, best = 0;
    for (h = 0; h < HYPOTHESES; ++h) {
        double squares = 0.0;
        for (i = 0; i < 6; ++i) {
            double as_force = 0.0, *d = &s->disturbances[h * 6 + i];
            for (k = 0; k < 12; ++k) as_force += (measured[k] - predictions[h * 12 + k]) * inverse[i * 12 + k];
            *d += as_force;
            if (*d < -force_limit[i]) *d = -force_limit[i];
            if (*d > force_limit[i]) *d = force_limit[i];
            squares += as_force * as_force;
        }
        s->scores[h] = weight * s->scores[h] + (1 - weight) * squares;
    }
    if (s->confirmed >= CONFIRMED_STEPS) return 0; /* kept for the run */
    for (h = 0; h < HYPOTHESES; ++h) /* argmin, the first of equals (numpy's) */
        if (s->scores[h] < s->scores[best]) best = h;
    for (h = 0; h < HYPOTHESES; ++h) { /* the second smallest score (np.partition(scores, 1)[1]) */
        double v = s->scores[h];
        if (v < lowest) {
            second = lowest;
            lowest = v;
        } else if (v < second) {
            second = v;
        }
    }
    if (best == s->found && s->scores[s->found] < SWITCH_RATIO * second) s->confirmed += 1;
    if (best == s->found || !(s->scores[best] < SWITCH_RATIO * s->scores[s->found])) {
        s->candidate = -1;
        s->count = 0;
        return 0;
    }
    s->count = s->candidate == best ? s->count + 1 : 1;
    s->candidate = best;
    if (s->count < DWELL_STEPS) return 0;
    s->found = best;
    s->confirmed = 0;
    s->candidate = -1;
    s->count = 0;
    return 1;
}

int delay_settled(const DelaySearch *s) { return s->confirmed >= CONFIRMED_STEPS; }

void delay_predict(DelaySearch *s, RtiSolver *solver, const double *measured, const double *forces_out, int kept,
                   int differenced, double *predictions) {
    int h, k;
    for (h = 0; h < HYPOTHESES; ++h) {
        double start[12], u[6], *next = predictions + 12 * h;
        const double *force = forces_out + 6 * (kept - 1 - h); /* hypothesis h: the force given out h samples ago */
        memcpy(start, measured, sizeof start);
        if (differenced)
            for (k = 0; k < 6; ++k) start[6 + k] += 0.5 * s->rate_changes[h * 6 + k];
        for (k = 0; k < 6; ++k) u[k] = force[k] + s->disturbances[h * 6 + k];
        rti_interval(solver, start, u, next);
        if (differenced)
            for (k = 0; k < 6; ++k) {
                s->rate_changes[h * 6 + k] = next[6 + k] - start[6 + k];
                next[6 + k] = 0.5 * (next[6 + k] + start[6 + k]); /* the mean rate the sensor will give */
            }
    }
}

struct Anderson {
    int size, depth, kept;
    double damping;
    double *iterates, *residuals; /* (depth + 1) x size each, oldest first */
    double *changes, *residual_changes, *weights, *step;
};

Anderson *anderson_new(int size, int depth, double damping) {
    Anderson *a = calloc(1, sizeof *a);
    size_t rows = (size_t)depth + 1;
    if (!a || depth < 0 || depth >= LINALG_MAX || !(damping > 0.0 && damping <= 1.0)) {
        free(a);
        return NULL;
    }
    a->size = size;
    a->depth = depth;
    a->damping = damping;
    a->iterates = malloc(sizeof(double) * rows * size);
    a->residuals = malloc(sizeof(double) * rows * size);
    a->changes = malloc(sizeof(double) * rows * size);
    a->residual_changes = malloc(sizeof(double) * rows * size);
    a->weights = malloc(sizeof(double) * rows);
    a->step = malloc(sizeof(double) * size);
    if (!a->iterates || !a->residuals || !a->changes || !a->residual_changes || !a->weights || !a->step) {
        anderson_free(a);
        return NULL;
    }
    return a;
}

void anderson_free(Anderson *a) {
    if (!a) return;
    free(a->iterates);
    free(a->residuals);
    free(a->changes);
    free(a->residual_changes);
    free(a->weights);
    free(a->step);
    free(a);
}

void anderson_reset(Anderson *a) { a->kept = 0; }

static double norm(const double *v, int n) {
    double sum = 0.0;
    int i;
    for (i = 0; i < n; ++i) sum += v[i] * v[i];
    return sqrt(sum);
}

int anderson_next(Anderson *a, const double *iterate, const double *image, double *next) {
    int n = a->size, i, j, columns;
    double *residual = a->step, smallest = INFINITY;
    for (i = 0; i < n; ++i) residual[i] = image[i] - iterate[i];
    for (j = 0; j < a->kept; ++j) {
        double r = norm(a->residuals + (size_t)j * n, n);
        if (r < smallest) smallest = r;
    }
    if (a->kept && norm(residual, n) > RESTART_GROWTH * smallest) a->kept = 0; /* restart */
    if (a->kept == a->depth + 1) { /* keep the last depth + 1 */
        memmove(a->iterates, a->iterates + n, sizeof(double) * (size_t)a->depth * n);
        memmove(a->residuals, a->residuals + n, sizeof(double) * (size_t)a->depth * n);
        a->kept -= 1;
    }
    memcpy(a->iterates + (size_t)a->kept * n, iterate, sizeof(double) * n);
    memcpy(a->residuals + (size_t)a->kept * n, residual, sizeof(double) * n);
    a->kept += 1;
    for (i = 0; i < n; ++i) next[i] = iterate[i] + a->damping * residual[i];
    if (a->kept < 2) return 0;
    columns = a->kept - 1; /* the differences, one column each (n x columns, row-major) */
    for (i = 0; i < n; ++i)
        for (j = 0; j < columns; ++j) {
            a->changes[i * columns + j] = a->iterates[(size_t)(j + 1) * n + i] - a->iterates[(size_t)j * n + i];
            a->residual_changes[i * columns + j] =
                a->residuals[(size_t)(j + 1) * n + i] - a->residuals[(size_t)j * n + i];
        }
    if (linalg_least_squares(n, columns, a->residual_changes, residual, 1e-12, a->weights)) return 1;
    for (i = 0; i < n; ++i) {
        double sum = 0.0;
        for (j = 0; j < columns; ++j)
            sum += (a->changes[i * columns + j] + a->damping * a->residual_changes[i * columns + j]) * a->weights[j];
        next[i] -= sum;
    }
    return 0;
}
