/* The NMPC's real-time iteration in C (nmpc_rti.h): the glue between CasADi's generated
 * functions and DAQP, step for step as control/shooting.py and control/staged_qp.py do it.
 */
#include "nmpc_rti.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "api.h" /* DAQP's (its include folder, or beside this file in an FMU's sources) */

#include "generated_avx.h"
#include "nmpc_functions.h"

#define N_X RTI_STATE
#define N_U RTI_FORCES
#define N_Z RTI_AUGMENTED

typedef int (*Generated)(const casadi_real **, casadi_real **, casadi_int *, casadi_real *, int);
typedef int (*GeneratedWork)(casadi_int *, casadi_int *, casadi_int *, casadi_int *);

/* The generated functions the solver calls: one copy or the other (generated_avx.h), the same bits. */
typedef struct {
    Generated stage, exact_stage, interval, legs, lq_matrix, lq_vector, lq_forward, hold;
} GeneratedSet;

static const GeneratedSet PORTABLE = {nmpc_stage,     nmpc_exact_stage,  nmpc_interval,   nmpc_legs,
                                      nmpc_lq_matrix, nmpc_lq_vector,    nmpc_lq_forward, nmpc_hold};
#if GENERATED_AVX_COPY
int nmpc_avx_stage(const casadi_real **, casadi_real **, casadi_int *, casadi_real *, int);
int nmpc_avx_exact_stage(const casadi_real **, casadi_real **, casadi_int *, casadi_real *, int);
int nmpc_avx_interval(const casadi_real **, casadi_real **, casadi_int *, casadi_real *, int);
int nmpc_avx_legs(const casadi_real **, casadi_real **, casadi_int *, casadi_real *, int);
int nmpc_avx_lq_matrix(const casadi_real **, casadi_real **, casadi_int *, casadi_real *, int);
int nmpc_avx_lq_vector(const casadi_real **, casadi_real **, casadi_int *, casadi_real *, int);
int nmpc_avx_lq_forward(const casadi_real **, casadi_real **, casadi_int *, casadi_real *, int);
int nmpc_avx_hold(const casadi_real **, casadi_real **, casadi_int *, casadi_real *, int);
static const GeneratedSet WITH_AVX = {nmpc_avx_stage,     nmpc_avx_exact_stage, nmpc_avx_interval,
                                      nmpc_avx_legs,      nmpc_avx_lq_matrix,   nmpc_avx_lq_vector,
                                      nmpc_avx_lq_forward, nmpc_avx_hold};
#endif

/* A bound's rows over the horizon, E U + offset within [lower, upper] (rows x nu, row-major). */
typedef struct {
    int count;
    double *rows, *offset, *lower, *upper;
} Rows;

struct RtiSolver {
    int n, nu, n_terms, n_bounds, hard_rows, soft_rows, slacks;
    double h;
    double *params; /* the model vector (nmpc_model_vector of the problem's parameters) */
    RtiCostTerm *terms;
    RtiBound *bounds;
    double *tables; /* every copied matrix and vector of the declaration */
    double force_low[N_U], force_high[N_U];
    /* the generated functions (the copy for this processor) and their work */
    const GeneratedSet *generated;
    const casadi_real **arg;
    casadi_real **res;
    casadi_int *iw;
    casadi_real *w;
    /* the stage weights: first stage with / without a previous force, the others */
    double *first_weights[2], *inner_weights;
    /* the condensed QP's fixed parts: each term's and bound's rows over the intervals, the forces' Hessian */
    double **stacked;        /* per term, then per bound (NULL where on the nodes) */
    double *force_hessian[2]; /* [has previous], nu x nu */
    /* scratch */
    double *values, *gains, *inverses, *affine, *feedforward, *sensitivity, *free_states, *hessian, *gradient;
    double *scratch;        /* N x 18 */
    double *terminal_rows; /* 12 x 6N: P G_N, the terminal weight's part of the objective */
    Rows *rows; /* per bound */
    /* the QP handed to DAQP */
    int qp_n, qp_m;
    double *qp_h, *qp_f, *qp_a, *qp_lower, *qp_upper, *qp_x, *qp_lam;
    int *qp_sense;
    int soft_active; /* a soft bound is active in the last answer (the full QP's) */
};

/* -- small helpers ------------------------------------------------------------------------------ */
static void say(char *message, size_t size, const char *format, ...) {
    va_list args;
    if (!message || !size) return;
    va_start(args, format);
    vsnprintf(message, size, format, args);
    va_end(args);
}

/* Row-major (rows x cols) from CasADi's column-major. */
static void from_columns(double *dst, const double *src, int rows, int cols) {
    int r, c;
    for (r = 0; r < rows; ++r)
        for (c = 0; c < cols; ++c) dst[r * cols + c] = src[c * rows + r];
}

/* CasADi's column-major from row-major. */
static void to_columns(double *dst, const double *src, int rows, int cols) {
    int r, c;
    for (r = 0; r < rows; ++r)
        for (c = 0; c < cols; ++c) dst[c * rows + r] = src[r * cols + c];
}

/* Block `block` (rows x cols) of a row-major matrix of blocks side by side, to / from column-major. */
static void block_from_columns(double *wide, int blocks, int block, const double *src, int rows, int cols) {
    int r, c;
    for (r = 0; r < rows; ++r)
        for (c = 0; c < cols; ++c) wide[r * cols * blocks + block * cols + c] = src[c * rows + r];
}

static void block_to_columns(double *dst, const double *wide, int blocks, int block, int rows, int cols) {
    int r, c;
    for (r = 0; r < rows; ++r)
        for (c = 0; c < cols; ++c) dst[c * rows + r] = wide[r * cols * blocks + block * cols + c];
}

static void call(RtiSolver *s, Generated f, const double **in, int n_in, double **out, int n_out) {
    int k;
    for (k = 0; k < n_in; ++k) s->arg[k] = in[k];
    for (k = 0; k < n_out; ++k) s->res[k] = out[k];
    f(s->arg, s->res, s->iw, s->w, 0);
}

static int within(double value, double lower, double upper) { return lower <= value && value <= upper; }

/* y = C_x x (m rows) of a map of the state. */
static double map_state(const RtiMap *map, int i, const double *x) {
    double y = 0.0;
    int k;
    for (k = 0; k < N_X; ++k) y += map->c_x[i * N_X + k] * x[k];
    return y;
}

static int nonzero(const double *values, int count) {
    int k;
    for (k = 0; k < count; ++k)
        if (values[k] != 0.0) return 1;
    return 0;
}

static int on_state(const RtiMap *map) { return nonzero(map->c_x, map->size * N_X); }
static int on_previous(const RtiMap *map) { return nonzero(map->c_v, map->size * N_U); }
static int on_nodes(const RtiBound *bound) { return bound->legs || on_state(&bound->map); }
static int bound_size(const RtiBound *bound) { return bound->legs ? N_U : bound->map.size; }

/* -- making and freeing ------------------------------------------------------------------------ */
static double *table(double **cursor, const double *from, int count) {
    double *start = *cursor;
    if (from) memcpy(start, from, sizeof(double) * (size_t)count);
    *cursor += count;
    return start;
}

static void copy_map(RtiMap *to, const RtiMap *from, double **cursor) {
    to->size = from->size;
    to->c_x = table(cursor, from->c_x, from->size * N_X);
    to->c_u = table(cursor, from->c_u, from->size * N_U);
    to->c_v = table(cursor, from->c_v, from->size * N_U);
}

/* E (N m x 6N) of a map of the forces over the intervals: C_u on stage j's own forces, C_v on the ones before. */
static double *stack_map(const RtiMap *map, int n) {
    int m = map->size, nu = N_U * n, j, i, c;
    double *e = calloc((size_t)n * m * nu, sizeof(double));
    if (!e) return NULL;
    for (j = 0; j < n; ++j)
        for (i = 0; i < m; ++i)
            for (c = 0; c < N_U; ++c) {
                e[(j * m + i) * nu + N_U * j + c] = map->c_u[i * N_U + c];
                if (j) e[(j * m + i) * nu + N_U * (j - 1) + c] = map->c_v[i * N_U + c];
            }
    return e;
}

/* The weights of every term at one stage, stacked (control/nmpc_problem.py, stage_weights). */
static void stage_weights(const RtiSolver *s, int first, int has_previous, double *weights) {
    int t, i, offset = 0;
    for (t = 0; t < s->n_terms; ++t) {
        const RtiCostTerm *term = &s->terms[t];
        int off = first && (on_state(&term->map) || (on_previous(&term->map) && !has_previous));
        for (i = 0; i < term->map.size; ++i) weights[offset + i] = off ? 0.0 : term->weight[i];
        offset += term->map.size;
    }
}

/* A term's weight over the intervals; stage 0's left out for a term of the previous force without one. */
static void stacked_weight(const RtiSolver *s, const RtiCostTerm *term, int has_previous, double *w) {
    int m = term->map.size, j, i;
    for (j = 0; j < s->n; ++j)
        for (i = 0; i < m; ++i) w[j * m + i] = term->weight[i];
    if (on_previous(&term->map) && !has_previous)
        for (i = 0; i < m; ++i) w[i] = 0.0;
}

/* sum E^T W E over the terms of the forces alone. */
static int make_force_hessian(RtiSolver *s, int has_previous) {
    int nu = s->nu, t, r, a, b;
    double *w = malloc(sizeof(double) * (size_t)s->n * N_Z); /* (a term's weights over the horizon) */
    double *hessian = calloc((size_t)nu * nu, sizeof(double));
    if (!w || !hessian) {
        free(w);
        free(hessian);
        return 1;
    }
    for (t = 0; t < s->n_terms; ++t) {
        const RtiCostTerm *term = &s->terms[t];
        const double *e = s->stacked[t];
        int count = s->n * term->map.size;
        if (!e) continue;
        stacked_weight(s, term, has_previous, w);
        for (r = 0; r < count; ++r) {
            if (w[r] == 0.0) continue;
            for (a = 0; a < nu; ++a) {
                double left = e[r * nu + a] * w[r];
                if (left == 0.0) continue;
                for (b = 0; b < nu; ++b) hessian[a * nu + b] += left * e[r * nu + b];
            }
        }
    }
    free(w);
    s->force_hessian[has_previous] = hessian;
    return 0;
}

static int largest_work(RtiSolver *s) {
    static const GeneratedWork works[] = {nmpc_stage_work,      nmpc_exact_stage_work, nmpc_interval_work,
                                          nmpc_legs_work,       nmpc_lq_matrix_work,   nmpc_lq_vector_work,
                                          nmpc_lq_forward_work, nmpc_hold_work,        nmpc_model_vector_work};
    casadi_int most[4] = {0, 0, 0, 0}, sizes[4];
    size_t k;
    int i;
    for (k = 0; k < sizeof works / sizeof works[0]; ++k) {
        works[k](&sizes[0], &sizes[1], &sizes[2], &sizes[3]);
        for (i = 0; i < 4; ++i)
            if (sizes[i] > most[i]) most[i] = sizes[i];
    }
    s->arg = calloc((size_t)most[0] + 1, sizeof(*s->arg));
    s->res = calloc((size_t)most[1] + 1, sizeof(*s->res));
    s->iw = calloc((size_t)most[2] + 1, sizeof(*s->iw));
    s->w = calloc((size_t)most[3] + 1, sizeof(*s->w));
    return !(s->arg && s->res && s->iw && s->w);
}

RtiSolver *rti_new(const RtiProblem *problem, char *message, size_t size) {
    RtiSolver *s;
    double *cursor;
    /* the functions take the model vector (the parameters and their geometry), made here once */
    const casadi_int given = nmpc_model_vector_sparsity_in(0)[0], made = nmpc_model_vector_sparsity_out(0)[0];
    size_t doubles = (size_t)made;
    int t, b, n = problem->horizon, nu, total_rows = 0, nz_weights = 0;
    if (problem->n_params != given) {
        say(message, size, "the prediction model has %d parameters; the compiled functions take %d", problem->n_params,
            (int)given);
        return NULL;
    }
    if (n < 2) {
        say(message, size, "horizon = %d: the real-time iteration needs at least 2 intervals", n);
        return NULL;
    }
    for (t = 0; t < problem->n_terms; ++t) {
        doubles += (size_t)problem->terms[t].map.size * (N_X + 2 * N_U + 1);
        nz_weights += problem->terms[t].map.size;
    }
    if (nz_weights != N_Z) {
        say(message, size, "the cost terms have %d weights per stage; the compiled Riccati stages take %d",
            nz_weights, N_Z);
        return NULL;
    }
    for (b = 0; b < problem->n_bounds; ++b) doubles += (size_t)problem->bounds[b].map.size * (N_X + 2 * N_U) + 3 * N_U;
    s = calloc(1, sizeof *s);
    if (!s) return NULL;
    s->n = n;
    rti_use_avx(s, 1);
    s->nu = nu = N_U * n;
    s->h = problem->sample_time;
    s->n_terms = problem->n_terms;
    s->n_bounds = problem->n_bounds;
    s->tables = cursor = calloc(doubles, sizeof(double));
    s->terms = calloc((size_t)problem->n_terms + 1, sizeof *s->terms);
    s->bounds = calloc((size_t)problem->n_bounds + 1, sizeof *s->bounds);
    s->stacked = calloc((size_t)(problem->n_terms + problem->n_bounds) + 1, sizeof *s->stacked);
    s->rows = calloc((size_t)problem->n_bounds + 1, sizeof *s->rows);
    if (!s->tables || !s->terms || !s->bounds || !s->stacked || !s->rows || largest_work(s)) goto no_memory;
    s->params = cursor;
    cursor += made;
    {
        const double *in[1] = {problem->params};
        double *out[1] = {s->params};
        call(s, nmpc_model_vector, in, 1, out, 1);
    }
    for (t = 0; t < s->n_terms; ++t) {
        const RtiCostTerm *from = &problem->terms[t];
        RtiCostTerm *to = &s->terms[t];
        copy_map(&to->map, &from->map, &cursor);
        to->weight = table(&cursor, from->weight, from->map.size);
        to->tracks = from->tracks;
        if (!on_state(&to->map) && !(s->stacked[t] = stack_map(&to->map, n))) goto no_memory;
    }
    for (t = 0; t < N_U; ++t) {
        s->force_low[t] = -INFINITY;
        s->force_high[t] = INFINITY;
    }
    for (b = 0; b < s->n_bounds; ++b) {
        const RtiBound *from = &problem->bounds[b];
        RtiBound *to = &s->bounds[b];
        int m = from->legs ? N_U : from->map.size, i;
        to->legs = from->legs;
        to->force_range = from->force_range;
        if (!from->legs) copy_map(&to->map, &from->map, &cursor);
        to->lower = table(&cursor, from->lower, m);
        to->upper = table(&cursor, from->upper, m);
        to->slack_weight = from->slack_weight ? table(&cursor, from->slack_weight, m) : NULL;
        if (to->force_range)
            for (i = 0; i < N_U; ++i) {
                s->force_low[i] = to->lower[i];
                s->force_high[i] = to->upper[i];
            }
        if (!on_nodes(to) && !(s->stacked[s->n_terms + b] = stack_map(&to->map, n))) goto no_memory;
        s->rows[b].count = n * m;
        s->rows[b].rows = calloc((size_t)n * m * nu, sizeof(double));
        s->rows[b].offset = calloc((size_t)n * m * 3, sizeof(double));
        if (!s->rows[b].rows || !s->rows[b].offset) goto no_memory;
        s->rows[b].lower = s->rows[b].offset + n * m;
        s->rows[b].upper = s->rows[b].lower + n * m;
        if (to->slack_weight) {
            s->soft_rows += 2 * n * m;
            s->slacks += m;
        } else if (!to->force_range) {
            s->hard_rows += n * m;
        }
    }
    total_rows = s->hard_rows + s->soft_rows;
    s->first_weights[0] = calloc((size_t)N_Z * 3, sizeof(double));
    if (!s->first_weights[0]) goto no_memory;
    s->first_weights[1] = s->first_weights[0] + N_Z;
    s->inner_weights = s->first_weights[1] + N_Z;
    stage_weights(s, 1, 0, s->first_weights[0]);
    stage_weights(s, 1, 1, s->first_weights[1]);
    stage_weights(s, 0, 1, s->inner_weights);
    if (make_force_hessian(s, 0) || make_force_hessian(s, 1)) goto no_memory;
    s->values = malloc(sizeof(double) * (size_t)N_Z * N_Z * n);
    s->gains = malloc(sizeof(double) * (size_t)N_U * N_Z * n);
    s->inverses = malloc(sizeof(double) * (size_t)N_U * N_U * n);
    s->affine = malloc(sizeof(double) * (size_t)N_X * n);
    s->feedforward = malloc(sizeof(double) * (size_t)N_U * n);
    s->sensitivity = malloc(sizeof(double) * (size_t)n * N_X * nu);
    s->free_states = malloc(sizeof(double) * (size_t)n * N_X);
    s->hessian = malloc(sizeof(double) * (size_t)nu * nu);
    s->gradient = malloc(sizeof(double) * (size_t)nu);
    s->scratch = malloc(sizeof(double) * (size_t)n * N_Z); /* (>= 6N: a row in the forces) */
    s->terminal_rows = malloc(sizeof(double) * (size_t)N_X * nu);
    s->qp_n = nu + s->slacks;
    s->qp_m = s->qp_n + total_rows;
    s->qp_h = malloc(sizeof(double) * (size_t)s->qp_n * s->qp_n);
    s->qp_f = malloc(sizeof(double) * (size_t)s->qp_n);
    s->qp_a = malloc(sizeof(double) * ((size_t)total_rows * s->qp_n + 1));
    s->qp_lower = malloc(sizeof(double) * (size_t)s->qp_m);
    s->qp_upper = malloc(sizeof(double) * (size_t)s->qp_m);
    s->qp_x = malloc(sizeof(double) * (size_t)s->qp_n);
    s->qp_lam = malloc(sizeof(double) * (size_t)s->qp_m);
    s->qp_sense = malloc(sizeof(int) * (size_t)s->qp_m);
    if (!s->values || !s->gains || !s->inverses || !s->affine || !s->feedforward || !s->sensitivity ||
        !s->free_states || !s->hessian || !s->gradient || !s->scratch || !s->terminal_rows || !s->qp_h || !s->qp_f || !s->qp_a ||
        !s->qp_lower || !s->qp_upper || !s->qp_x || !s->qp_lam || !s->qp_sense)
        goto no_memory;
    return s;
no_memory:
    rti_free(s);
    say(message, size, "not enough memory for the NMPC's real-time iteration with horizon %d", n);
    return NULL;
}

int rti_use_avx(RtiSolver *s, int avx) {
#if GENERATED_AVX_COPY
    if (avx && PROCESSOR_HAS_AVX()) {
        s->generated = &WITH_AVX;
        return 1;
    }
#else
    (void)avx;
#endif
    s->generated = &PORTABLE;
    return 0;
}

void rti_free(RtiSolver *s) {
    int k;
    if (!s) return;
    if (s->stacked)
        for (k = 0; k < s->n_terms + s->n_bounds; ++k) free(s->stacked[k]);
    if (s->rows)
        for (k = 0; k < s->n_bounds; ++k) {
            free(s->rows[k].rows);
            free(s->rows[k].offset);
        }
    free(s->stacked);
    free(s->rows);
    free(s->force_hessian[0]);
    free(s->force_hessian[1]);
    free(s->first_weights[0]);
    free(s->tables);
    free(s->terms);
    free(s->bounds);
    free((void *)s->arg);
    free(s->res);
    free(s->iw);
    free(s->w);
    free(s->values);
    free(s->gains);
    free(s->inverses);
    free(s->affine);
    free(s->feedforward);
    free(s->sensitivity);
    free(s->free_states);
    free(s->hessian);
    free(s->gradient);
    free(s->scratch);
    free(s->terminal_rows);
    free(s->qp_h);
    free(s->qp_f);
    free(s->qp_a);
    free(s->qp_lower);
    free(s->qp_upper);
    free(s->qp_x);
    free(s->qp_lam);
    free(s->qp_sense);
    free(s);
}

/* -- the shooting intervals (control/shooting.py) ---------------------------------------------- */
static void driven(const double *force, const double *disturbance, double *u) {
    int k;
    for (k = 0; k < N_U; ++k) u[k] = force[k] + disturbance[k];
}

void rti_linearise(RtiSolver *s, int count, const int *which, const double *states, const double *plan,
                   const double *disturbance, int exact, double *ends, double *model_a, double *model_b) {
    double u[N_U], a[N_X * N_X], b[N_X * N_U];
    int k;
    for (k = 0; k < count; ++k) {
        int j = which[k];
        const double *in[4] = {states + N_X * j, u, s->params, &s->h};
        double *out[3] = {ends + N_X * j, a, b};
        driven(plan + N_U * j, disturbance, u);
        call(s, exact ? s->generated->exact_stage : s->generated->stage, in, 4, out, 3);
        from_columns(model_a + N_X * N_X * j, a, N_X, N_X);
        from_columns(model_b + N_X * N_U * j, b, N_X, N_U);
    }
}

void rti_ends(RtiSolver *s, int count, const int *which, const double *states, const double *plan,
              const double *disturbance, double *ends) {
    double u[N_U];
    int k;
    for (k = 0; k < count; ++k) {
        int j = which[k];
        const double *in[4] = {states + N_X * j, u, s->params, &s->h};
        double *out[1] = {ends + N_X * j};
        driven(plan + N_U * j, disturbance, u);
        call(s, s->generated->interval, in, 4, out, 1);
    }
}

void rti_legs(RtiSolver *s, const double *node_states, double *lengths, double *jacobians) {
    double jacobian[N_U * N_U];
    int j;
    for (j = 0; j < s->n; ++j) {
        const double *in[2] = {node_states + N_X * j, s->params};
        double *out[2] = {lengths + N_U * j, jacobian};
        call(s, s->generated->legs, in, 2, out, 2);
        from_columns(jacobians + N_U * N_U * j, jacobian, N_U, N_U);
    }
}

void rti_interval(RtiSolver *s, const double *x, const double *u, double *x_next) {
    const double *in[4] = {x, u, s->params, &s->h};
    double *out[1] = {x_next};
    call(s, s->generated->interval, in, 4, out, 1);
}

void rti_leg(RtiSolver *s, const double *x, double *lengths, double *jacobian) {
    double columns[N_U * N_U];
    const double *in[2] = {x, s->params};
    double *out[2] = {lengths, columns};
    call(s, s->generated->legs, in, 2, out, 2);
    from_columns(jacobian, columns, N_U, N_U);
}

void rti_hold(RtiSolver *s, const double *pose, const double *rate, const double *acceleration, double *force) {
    const double *in[4] = {pose, rate, acceleration, s->params};
    double *out[1] = {force};
    call(s, s->generated->hold, in, 4, out, 1);
}

void rti_force_range(const RtiSolver *s, double *low, double *high) {
    memcpy(low, s->force_low, sizeof s->force_low);
    memcpy(high, s->force_high, sizeof s->force_high);
}

void rti_rollout(RtiSolver *s, const double *x0, const double *plan, const double *disturbance, double *states) {
    double u[N_U];
    int j;
    for (j = 0; j < s->n; ++j) {
        const double *in[4] = {j ? states + N_X * (j - 1) : x0, u, s->params, &s->h};
        double *out[1] = {states + N_X * j};
        driven(plan + N_U * j, disturbance, u);
        call(s, s->generated->interval, in, 4, out, 1);
    }
}

/* -- the Riccati recursion (control/lq_steps.py) ----------------------------------------------- */
static void terminal_value(const double *terminal, double *value) {
    int r, c;
    memset(value, 0, sizeof(double) * N_Z * N_Z);
    for (r = 0; r < N_X; ++r)
        for (c = 0; c < N_X; ++c) value[c * N_Z + r] = terminal[r * N_X + c];
}

/* One backward stage of the Riccati equation, in CasADi's column-major: W_prev, K, H_inv. */
static void matrix_stage(RtiSolver *s, const double *value, const double *a_rows, const double *b_rows,
                         const double *weights, double *previous, double *gain, double *inverse) {
    double a[N_X * N_X], b[N_X * N_U];
    const double *in[4] = {value, a, b, weights};
    double *out[3] = {previous, gain, inverse};
    to_columns(a, a_rows, N_X, N_X);
    to_columns(b, b_rows, N_X, N_U);
    call(s, s->generated->lq_matrix, in, 4, out, 3);
}

void rti_riccati_matrices(RtiSolver *s, const double *terminal, const double *a_rest, const double *b_rest,
                          double *values, double *gains, double *inverses) {
    double after[N_Z * N_Z], previous[N_Z * N_Z], gain[N_U * N_Z], inverse[N_U * N_U];
    int blocks = s->n - 1, j;
    terminal_value(terminal, after);
    for (j = blocks - 1; j >= 0; --j) { /* stage j + 1 of the horizon, backward */
        matrix_stage(s, after, a_rest + N_X * N_X * j, b_rest + N_X * N_U * j, s->inner_weights, previous, gain,
                     inverse);
        block_from_columns(values, blocks, j, previous, N_Z, N_Z);
        block_from_columns(gains, blocks, j, gain, N_U, N_Z);
        block_from_columns(inverses, blocks, j, inverse, N_U, N_U);
        memcpy(after, previous, sizeof after);
    }
}

/* The QP's minimiser without bounds (StagedQp.minimise_unbounded): forces (6N), predicted states (N x 12). */
static void minimise_unbounded(RtiSolver *s, const RtiStep *step, double *forces, double *predicted) {
    int n = s->n, blocks = n - 1, j, k, has_previous = step->previous_force != NULL;
    const double *values = step->values, *gains = step->gains, *inverses = step->inverses;
    double linear[N_Z], previous_linear[N_Z], value[N_Z * N_Z], first_value[N_Z * N_Z], gain[N_U * N_Z], inverse[N_U * N_U];
    double a[N_X * N_X], b[N_X * N_U], reference[N_X], z[N_Z], z_next[N_Z];
    double *first_gain = s->gains + N_U * N_Z * blocks, *first_inverse = s->inverses + N_U * N_U * blocks;
    double unused[N_Z * N_Z];
    if (!values) {
        rti_riccati_matrices(s, step->terminal, step->model_a + N_X * N_X, step->model_b + N_X * N_U, s->values,
                             s->gains, s->inverses);
        values = s->values;
        gains = s->gains;
        inverses = s->inverses;
    }
    /* the first stage's gain, from the value at node 1 */
    block_to_columns(first_value, values, blocks, 0, N_Z, N_Z);
    matrix_stage(s, first_value, step->model_a, step->model_b, s->first_weights[has_previous], unused, first_gain,
                 first_inverse);
    /* the vectors backward: w_after of the last stage is -P x_ref,N */
    memset(linear, 0, sizeof linear);
    for (k = 0; k < N_X; ++k) {
        double sum = 0.0;
        int c;
        for (c = 0; c < N_X; ++c) sum += step->terminal[k * N_X + c] * step->target[N_X * (n - 1) + c];
        linear[k] = -sum;
    }
    for (j = n - 1; j >= 0; --j) {
        const double *in[10] = {linear, value, gain, inverse, a, b, s->affine + N_X * j, reference,
                                step->hold + N_U * j, j ? s->inner_weights : s->first_weights[has_previous]};
        double *out[2] = {previous_linear, s->feedforward + N_U * j};
        if (j == n - 1)
            terminal_value(step->terminal, value);
        else
            block_to_columns(value, values, blocks, j, N_Z, N_Z);
        if (j) {
            block_to_columns(gain, gains, blocks, j - 1, N_U, N_Z);
            block_to_columns(inverse, inverses, blocks, j - 1, N_U, N_U);
        } else {
            memcpy(gain, first_gain, sizeof gain);
            memcpy(inverse, first_inverse, sizeof inverse);
        }
        to_columns(a, step->model_a + N_X * N_X * j, N_X, N_X);
        to_columns(b, step->model_b + N_X * N_U * j, N_X, N_U);
        if (j)
            memcpy(reference, step->target + N_X * (j - 1), sizeof reference);
        else
            memset(reference, 0, sizeof reference); /* (no state cost at the measured node) */
        call(s, s->generated->lq_vector, in, 10, out, 2);
        memcpy(linear, previous_linear, sizeof linear);
    }
    /* forward */
    memcpy(z, step->x0, sizeof(double) * N_X);
    for (k = 0; k < N_U; ++k) z[N_X + k] = has_previous ? step->previous_force[k] : 0.0;
    for (j = 0; j < n; ++j) {
        const double *in[6] = {z, gain, s->feedforward + N_U * j, a, b, s->affine + N_X * j};
        double *out[2] = {z_next, forces + N_U * j};
        if (j)
            block_to_columns(gain, gains, blocks, j - 1, N_U, N_Z);
        else
            memcpy(gain, first_gain, sizeof gain);
        to_columns(a, step->model_a + N_X * N_X * j, N_X, N_X);
        to_columns(b, step->model_b + N_X * N_U * j, N_X, N_U);
        call(s, s->generated->lq_forward, in, 6, out, 2);
        memcpy(z, z_next, sizeof z);
        memcpy(predicted + N_X * j, z, sizeof(double) * N_X);
    }
}

/* -- the bounds (control/condensing.py) -------------------------------------------------------- */
/* A bound's quantity at node j for the predicted state x (row i): the pose with the bias, or the legs
   linearised at the step's points. */
static double node_value(const RtiSolver *s, const RtiBound *bound, int i, int j, const double *x,
                         const RtiStep *step) {
    if (bound->legs) {
        const double *jacobian = step->leg_jacobians + N_U * N_U * j, *at = step->states + N_X * (j + 1);
        double y = step->lengths[N_U * j + i];
        int k;
        for (k = 0; k < N_U; ++k) y += jacobian[i * N_U + k] * (x[k] - at[k]);
        (void)s;
        return y;
    } else {
        double biased[N_X];
        int k;
        for (k = 0; k < N_X; ++k) biased[k] = x[k] + (k < N_U ? step->bias[k] : 0.0);
        return map_state(&bound->map, i, biased);
    }
}

/* Whether the forces (6N) keep an interval bound: stage 0's change is free without a previous force. */
static int interval_kept(const RtiSolver *s, const RtiBound *bound, const double *forces, const double *previous) {
    const RtiMap *map = &bound->map;
    int j, i, k;
    for (j = 0; j < s->n; ++j) {
        if (!j && !previous && on_previous(map)) continue;
        for (i = 0; i < map->size; ++i) {
            double y = 0.0;
            for (k = 0; k < N_U; ++k) {
                y += map->c_u[i * N_U + k] * forces[N_U * j + k];
                if (j)
                    y += map->c_v[i * N_U + k] * forces[N_U * (j - 1) + k];
                else if (previous)
                    y += map->c_v[i * N_U + k] * previous[k];
            }
            if (!within(y, bound->lower[i], bound->upper[i])) return 0;
        }
    }
    return 1;
}

static int bound_kept(const RtiSolver *s, const RtiBound *bound, const double *forces, const double *predicted,
                      const RtiStep *step) {
    int j, i;
    if (!on_nodes(bound)) return interval_kept(s, bound, forces, step->previous_force);
    for (j = 0; j < s->n; ++j)
        for (i = 0; i < bound_size(bound); ++i)
            if (!within(node_value(s, bound, i, j, predicted + N_X * j, step), bound->lower[i], bound->upper[i]))
                return 0;
    return 1;
}

/* Whether the forces and predicted states keep every hard (soft = 0) or soft (soft = 1) bound but the forces' range. */
static int all_kept(const RtiSolver *s, int soft, const double *forces, const double *predicted,
                    const RtiStep *step) {
    int b;
    for (b = 0; b < s->n_bounds; ++b) {
        const RtiBound *bound = &s->bounds[b];
        if (bound->force_range || (bound->slack_weight != NULL) != soft) continue;
        if (!bound_kept(s, bound, forces, predicted, step)) return 0;
    }
    return 1;
}

static int in_range(const RtiSolver *s, const double *forces) {
    int k;
    for (k = 0; k < s->nu; ++k)
        if (!within(forces[k], s->force_low[k % N_U], s->force_high[k % N_U])) return 0;
    return 1;
}

/* X = free + G U at nodes 1..N (condense): G is N x 12 x 6N; dx_0 = x0 - states_0. */
static void condense(RtiSolver *s, const RtiStep *step) {
    int n = s->n, nu = s->nu, j, r, c, k;
    double *g = s->sensitivity, offset[N_X], next_offset[N_X];
    /* (the measured state is off the first interval's linearisation point, the predicted one) */
    for (r = 0; r < N_X; ++r) offset[r] = step->x0[r] - step->states[r];
    for (j = 0; j < n; ++j) {
        const double *a = step->model_a + N_X * N_X * j, *b = step->model_b + N_X * N_U * j;
        double *now = g + (size_t)N_X * nu * j;
        for (r = 0; r < N_X; ++r) {
            for (c = 0; c < nu; ++c) { /* (the columns of later intervals stay zero) */
                double sum = 0.0;
                if (j && c < N_U * j)
                    for (k = 0; k < N_X; ++k) sum += a[r * N_X + k] * g[(size_t)N_X * nu * (j - 1) + k * nu + c];
                now[r * nu + c] = sum;
            }
            for (c = 0; c < N_U; ++c) now[r * nu + N_U * j + c] += b[r * N_U + c];
            next_offset[r] = step->ends[N_X * j + r] - step->states[N_X * (j + 1) + r];
            for (k = 0; k < N_X; ++k) next_offset[r] += a[r * N_X + k] * offset[k];
        }
        memcpy(offset, next_offset, sizeof offset);
        for (r = 0; r < N_X; ++r) {
            double sum = 0.0;
            for (c = 0; c < nu; ++c) sum += now[r * nu + c] * step->plan[c];
            s->free_states[N_X * j + r] = step->states[N_X * (j + 1) + r] + offset[r] - sum;
        }
    }
}

/* H and g of U^T H U + 2 g^T U (CondensedQp.objective); H's lower triangle alone (b <= a), the part
   DAQP reads (qp_objective mirrors it). */
static void objective(RtiSolver *s, const RtiStep *step) {
    int n = s->n, nu = s->nu, tracked = n - 1, t, j, i, a, b, k, has_previous = step->previous_force != NULL;
    double *h = s->hessian, *g = s->gradient, *weights = s->scratch;
    const double *last = s->sensitivity + (size_t)N_X * nu * (n - 1), *terminal = step->terminal;
    memset(h, 0, sizeof(double) * (size_t)nu * nu);
    memset(g, 0, sizeof(double) * (size_t)nu);
    for (t = 0; t < s->n_terms; ++t) {
        const RtiCostTerm *term = &s->terms[t];
        if (!on_state(&term->map)) continue;
        for (j = 0; j < tracked; ++j) {
            /* node j + 1 depends on the forces of intervals 0..j alone: G_j's other columns are zero */
            const double *gj = s->sensitivity + (size_t)N_X * nu * j;
            int width = N_U * (j + 1);
            for (i = 0; i < term->map.size; ++i) {
                double w = term->weight[i], residual = 0.0, *row = s->scratch;
                for (k = 0; k < N_X; ++k) {
                    double reference = term->tracks ? step->target[N_X * j + k] : 0.0;
                    residual += term->map.c_x[i * N_X + k] * (s->free_states[N_X * j + k] - reference);
                }
                for (a = 0; a < width; ++a) {
                    double sum = 0.0;
                    for (k = 0; k < N_X; ++k) sum += term->map.c_x[i * N_X + k] * gj[k * nu + a];
                    row[a] = sum;
                }
                for (a = 0; a < width; ++a) {
                    double left = row[a] * w;
                    if (left == 0.0) continue;
                    g[a] += left * residual;
                    for (b = 0; b <= a; ++b) h[a * nu + b] += left * row[b];
                }
            }
        }
    }
    /* the terminal weight: G_N^T P G_N and -G_N^T P (x_ref,N - free_N) */
    {
        double *pg = s->terminal_rows, error[N_X], perror[N_X];
        for (i = 0; i < N_X; ++i)
            for (a = 0; a < nu; ++a) {
                double sum = 0.0;
                for (k = 0; k < N_X; ++k) sum += terminal[i * N_X + k] * last[k * nu + a];
                pg[i * nu + a] = sum;
            }
        for (a = 0; a < nu; ++a)
            for (b = 0; b <= a; ++b) {
                double sum = 0.0;
                for (k = 0; k < N_X; ++k) sum += last[k * nu + a] * pg[k * nu + b];
                h[a * nu + b] += sum;
            }
        for (k = 0; k < N_X; ++k) error[k] = step->target[N_X * (n - 1) + k] - s->free_states[N_X * (n - 1) + k];
        for (i = 0; i < N_X; ++i) {
            perror[i] = 0.0;
            for (k = 0; k < N_X; ++k) perror[i] += terminal[i * N_X + k] * error[k];
        }
        for (a = 0; a < nu; ++a) {
            double sum = 0.0;
            for (k = 0; k < N_X; ++k) sum += last[k * nu + a] * perror[k];
            g[a] -= sum;
        }
    }
    /* the terms of the forces: their targets, then their fixed Hessian */
    for (t = 0; t < s->n_terms; ++t) {
        const RtiCostTerm *term = &s->terms[t];
        const double *e = s->stacked[t];
        int m = term->map.size, count = n * m, r;
        if (!e) continue;
        if (term->tracks) {
            for (r = 0; r < count; ++r) {
                double aim = 0.0;
                j = r / m;
                i = r % m;
                for (k = 0; k < N_U; ++k) aim += term->map.c_u[i * N_U + k] * step->hold[N_U * j + k];
                weights[r] = term->weight[i] * -aim;
            }
        } else if (on_previous(&term->map) && has_previous) {
            stacked_weight(s, term, 1, weights);
            for (r = 0; r < count; ++r) {
                double offset = 0.0;
                if (r < m)
                    for (k = 0; k < N_U; ++k) offset += term->map.c_v[r * N_U + k] * step->previous_force[k];
                weights[r] *= offset;
            }
        } else {
            continue;
        }
        for (r = 0; r < count; ++r)
            if (weights[r] != 0.0)
                for (a = 0; a < nu; ++a) g[a] += e[r * nu + a] * weights[r];
    }
    for (a = 0; a < nu; ++a)
        for (b = 0; b <= a; ++b) h[a * nu + b] += s->force_hessian[has_previous][a * nu + b];
}

/* A bound's rows lower <= E U + offset <= upper over the horizon (node_rows, interval_rows). */
static void bound_rows(RtiSolver *s, int index, const RtiStep *step) {
    const RtiBound *bound = &s->bounds[index];
    Rows *rows = &s->rows[index];
    int n = s->n, nu = s->nu, m = bound_size(bound), j, i, k, c;
    for (j = 0; j < n; ++j)
        for (i = 0; i < m; ++i) {
            int r = j * m + i;
            rows->lower[r] = bound->lower[i];
            rows->upper[r] = bound->upper[i];
        }
    if (on_nodes(bound)) {
        for (j = 0; j < n; ++j) {
            const double *gj = s->sensitivity + (size_t)N_X * nu * j;
            int width = N_U * (j + 1); /* (node j + 1 depends on the forces of intervals 0..j alone) */
            for (i = 0; i < m; ++i) {
                double *row = rows->rows + (size_t)(j * m + i) * nu;
                for (c = width; c < nu; ++c) row[c] = 0.0;
                for (c = 0; c < width; ++c) {
                    double sum = 0.0;
                    if (bound->legs)
                        for (k = 0; k < N_U; ++k) sum += step->leg_jacobians[N_U * N_U * j + i * N_U + k] * gj[k * nu + c];
                    else
                        for (k = 0; k < N_X; ++k) sum += bound->map.c_x[i * N_X + k] * gj[k * nu + c];
                    row[c] = sum;
                }
                rows->offset[j * m + i] = node_value(s, bound, i, j, s->free_states + N_X * j, step);
            }
        }
        return;
    }
    memcpy(rows->rows, s->stacked[s->n_terms + index], sizeof(double) * (size_t)n * m * nu);
    memset(rows->offset, 0, sizeof(double) * (size_t)n * m);
    if (step->previous_force) {
        for (i = 0; i < m; ++i)
            for (k = 0; k < N_U; ++k) rows->offset[i] += bound->map.c_v[i * N_U + k] * step->previous_force[k];
    } else if (on_previous(&bound->map)) {
        for (i = 0; i < m; ++i) {
            rows->lower[i] = -INFINITY;
            rows->upper[i] = INFINITY;
        }
    }
}

/* -- the dense QP, by DAQP as CasADi's conic calls it ------------------------------------------ */
/* Row `row` of a QP of n_var variables: the forces' coefficients (nu), zero for the slacks, its range.
   The bounds are kept as DAQP reads them, [variables' (n_var); rows']. */
static void qp_row(RtiSolver *s, int n_var, int row, const double *values, double lower, double upper) {
    double *a = s->qp_a + (size_t)row * n_var;
    memset(a, 0, sizeof(double) * (size_t)n_var);
    memcpy(a, values, sizeof(double) * (size_t)s->nu);
    s->qp_lower[n_var + row] = lower;
    s->qp_upper[n_var + row] = upper;
}

/* Solve the QP of n variables and m rows set in the buffers (H column-major n x n, A row-major): 0 and x, or why not. */
static int run_qp(RtiSolver *s, int n, int rows, char *message, size_t size) {
    DAQPProblem qp;
    DAQPWorkspace work;
    DAQPSettings settings;
    DAQPResult result;
    double setup_time = 0.0;
    int m = n + rows, k, flag;
    const double *lower = s->qp_lower, *upper = s->qp_upper; /* (DAQP's [lb; lbA], set so by qp_row) */
    for (k = 0; k < m; ++k) {
        if (!(lower[k] <= upper[k] && lower[k] != INFINITY && upper[k] != -INFINITY)) {
            say(message, size, "QP rejected: ill-posed bounds at entry %d (%g, %g)", k, lower[k], upper[k]);
            return 1;
        }
        s->qp_sense[k] = lower[k] == upper[k] ? 5 : 0;
    }
    memset(&qp, 0, sizeof qp);
    memset(&work, 0, sizeof work);
    memset(&result, 0, sizeof result);
    qp.n = n;
    qp.m = m;
    qp.ms = n;
    qp.H = s->qp_h;
    qp.f = s->qp_f;
    qp.A = s->qp_a;
    qp.blower = s->qp_lower;
    qp.bupper = s->qp_upper;
    qp.sense = s->qp_sense;
    daqp_default_settings(&settings);
    work.settings = &settings;
    result.x = s->qp_x;
    result.lam = s->qp_lam;
    flag = setup_daqp(&qp, &work, &setup_time);
    if (flag >= 0) { /* (a failed setup has freed its workspace, not the problem's transformed data) */
        daqp_solve(&result, &work);
        work.settings = NULL;
        free_daqp_workspace(&work);
    }
    free_daqp_ldp(&work);
    if (flag < 0) {
        say(message, size, "QP rejected: DAQP's setup failed (%d)", flag);
        return 1;
    }
    if (result.exitflag != EXIT_OPTIMAL) {
        say(message, size, "QP failed (%d)", result.exitflag); /* (as CasADi's DAQP plugin gives its exit flag) */
        return 1;
    }
    for (k = 0; k < s->nu; ++k) {
        if (!isfinite(s->qp_x[k])) {
            say(message, size, "QP failed (a force is not finite)");
            return 1;
        }
    }
    return 0;
}

/* The forces of the solved QP, clipped to their range (the QP meets it to its tolerance). */
static void qp_forces(const RtiSolver *s, double *forces) {
    int k;
    for (k = 0; k < s->nu; ++k) {
        double x = s->qp_x[k], low = s->force_low[k % N_U], high = s->force_high[k % N_U];
        forces[k] = x < low ? low : (x > high ? high : x);
    }
}

static void predict(const RtiSolver *s, const double *forces, double *predicted) {
    int r, c, nu = s->nu;
    for (r = 0; r < s->n * N_X; ++r) {
        double sum = 0.0;
        const double *g = s->sensitivity + (size_t)r * nu;
        for (c = 0; c < nu; ++c) sum += g[c] * forces[c];
        predicted[r] = s->free_states[r] + sum;
    }
}

/* The QP's objective (the forces' block) and the variables' bounds; slack variables after the forces. */
static void qp_objective(RtiSolver *s, int n_var) {
    int nu = s->nu, a, b, k, column = nu, i;
    memset(s->qp_h, 0, sizeof(double) * (size_t)n_var * n_var);
    for (a = 0; a < nu; ++a)
        for (b = 0; b <= a; ++b) s->qp_h[b * n_var + a] = s->qp_h[a * n_var + b] = s->hessian[a * nu + b];
    for (k = 0; k < n_var; ++k) s->qp_f[k] = k < nu ? s->gradient[k] : 0.0;
    for (k = 0; k < nu; ++k) {
        s->qp_lower[k] = s->force_low[k % N_U];
        s->qp_upper[k] = s->force_high[k % N_U];
    }
    for (k = 0; k < s->n_bounds && n_var > nu; ++k) {
        const RtiBound *bound = &s->bounds[k];
        if (!bound->slack_weight) continue;
        for (i = 0; i < bound_size(bound); ++i, ++column) {
            s->qp_h[column * n_var + column] = bound->slack_weight[i];
            s->qp_lower[column] = 0.0;
            s->qp_upper[column] = INFINITY;
        }
    }
}

/* The hard bounds' rows but the forces' range (the variables' bounds), from row 0 on; the next row. */
static int set_hard_rows(RtiSolver *s, int n_var) {
    int b, r, row = 0, nu = s->nu;
    for (b = 0; b < s->n_bounds; ++b) {
        const RtiBound *bound = &s->bounds[b];
        const Rows *rows = &s->rows[b];
        if (bound->force_range || bound->slack_weight) continue;
        for (r = 0; r < rows->count; ++r, ++row)
            qp_row(s, n_var, row, rows->rows + (size_t)r * nu, rows->lower[r] - rows->offset[r],
                   rows->upper[r] - rows->offset[r]);
    }
    return row;
}

static int solve_staged(RtiSolver *s, const RtiStep *step, double *forces, double *predicted, int *stage,
                        char *message, size_t size) {
    int n = s->n, nu = s->nu, j, r, k, b, row, column, hard;
    *stage = 1;
    s->soft_active = 0;
    if (message && size) message[0] = '\0';
    for (j = 0; j < n; ++j)
        for (r = 0; r < N_X; ++r) {
            double sum = 0.0;
            for (k = 0; k < N_X; ++k) sum += step->model_a[N_X * N_X * j + r * N_X + k] * step->states[N_X * j + k];
            for (k = 0; k < N_U; ++k) sum += step->model_b[N_X * N_U * j + r * N_U + k] * step->plan[N_U * j + k];
            s->affine[N_X * j + r] = step->ends[N_X * j + r] - sum;
        }
    if (!step->full_qp_first) {
        minimise_unbounded(s, step, forces, predicted);
        if (in_range(s, forces) && all_kept(s, 0, forces, predicted, step) && all_kept(s, 1, forces, predicted, step))
            return 0;
    }

    condense(s, step);
    objective(s, step);
    for (b = 0; b < s->n_bounds; ++b)
        if (!s->bounds[b].force_range) bound_rows(s, b, step);
    /* the tracking QP: the forces and their hard bounds */
    if (!step->full_qp_first) {
        *stage = 2;
        /* First with the forces' range alone: DAQP's set-up then multiplies no rows. An answer that
           keeps the rows left out is the tracking QP's (a left-out row can only raise the cost);
           DAQP leaves the QP's data as it was, so the rows go on top of the same objective. */
        qp_objective(s, nu);
        if (!run_qp(s, nu, 0, message, size)) {
            qp_forces(s, forces);
            predict(s, forces, predicted);
            if (all_kept(s, 0, forces, predicted, step)) {
                if (all_kept(s, 1, forces, predicted, step)) return 0;
                goto full;
            }
        }
        row = set_hard_rows(s, nu);
        if (!run_qp(s, nu, row, message, size)) {
            qp_forces(s, forces);
            predict(s, forces, predicted);
            if (all_kept(s, 1, forces, predicted, step)) return 0;
        }
    }
    /* the full QP: the soft bounds' rows with their slacks as well */
full:
    *stage = 3;
    qp_objective(s, s->qp_n);
    row = hard = set_hard_rows(s, s->qp_n);
    column = nu;
    for (b = 0; b < s->n_bounds; ++b) {
        const RtiBound *bound = &s->bounds[b];
        const Rows *rows = &s->rows[b];
        int m = bound_size(bound), sign;
        if (!bound->slack_weight) continue;
        for (sign = 1; sign >= -1; sign -= 2)
            for (r = 0; r < rows->count; ++r, ++row) {
                qp_row(s, s->qp_n, row, rows->rows + (size_t)r * nu,
                       sign > 0 ? rows->lower[r] - rows->offset[r] : -INFINITY,
                       sign > 0 ? INFINITY : rows->upper[r] - rows->offset[r]);
                s->qp_a[(size_t)row * s->qp_n + column + r % m] = (double)sign;
            }
        column += m;
    }
    if (run_qp(s, s->qp_n, row, message, size)) {
        if (step->full_qp_first) { /* (the stages before may still answer) */
            RtiStep staged = *step;
            staged.full_qp_first = 0;
            return solve_staged(s, &staged, forces, predicted, stage, message, size);
        }
        return 1;
    }
    qp_forces(s, forces);
    predict(s, forces, predicted);
    for (r = hard; r < row; ++r) s->soft_active |= s->qp_lam[s->qp_n + r] != 0.0;
    return 0;
}

/* A stage that failed before a later one answered leaves no message: the caller warns of one. */
int rti_solve(RtiSolver *s, const RtiStep *step, double *forces, double *predicted, int *stage, char *message,
              size_t size) {
    int failed = solve_staged(s, step, forces, predicted, stage, message, size);
    if (!failed && message && size) message[0] = '\0';
    return failed;
}

int rti_soft_active(const RtiSolver *s) { return s->soft_active; }
