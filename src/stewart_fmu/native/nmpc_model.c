/* The native NMPC (model.h): fmu/nmpc_fmu.py's NMPC on the C controller (nmpc_controller.h).
 *
 * Leaving initialization, the settings and the prediction model's parameters are checked with the
 * Python twin's messages, the problem's declaration (nmpc_declaration.h, generated from
 * control/nmpc_problem.py) is resolved from them, the controller is made and the first step is
 * prepared from the inputs set so far. A step is the feedback phase, the outputs, then the next
 * step's preparation. The controller is the model's own memory: an FMU state carries its bytes.
 */
#if !defined(_WIN32) && !defined(_POSIX_C_SOURCE)
#define _POSIX_C_SOURCE 199309L /* clock_gettime in a C99 build (a tool's, from sources/) */
#endif
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#ifdef _WIN32
#include <windows.h>
#else
#include <time.h>
#endif

#include "nmpc_controller.h"
#include "nmpc_declaration.h"
#include "platform.h"

const ModelWork MODEL_WORK[] = {NULL}; /* (the controller has its own work buffers) */

/* The instance's controller and the variables its numbers were resolved from. */
typedef struct {
    NmpcController *controller;
    double made_from[N_VARIABLES];
} Owned;

/* The declaration with its numbers, as nmpc_new takes them (it copies what it keeps). */
typedef struct {
    double params[N_PARAMS], pool[N_DECLARED_NUMBERS];
    RtiCostTerm terms[N_TERMS];
    RtiBound bounds[N_BOUNDS];
    RtiProblem problem;
    double process[24 * 24], initial[24 * 24], noise[144], state_weight[144], force_weight[36];
    NmpcNumbers numbers;
} Resolved;

static Owned *owned(Core *core) { return *core_model_data(core); }

static int has_controller(Core *core) {
    Owned *o = owned(core);
    return o != NULL && o->controller != NULL;
}

/* A monotonic clock (s), for the solve and preparation times the FMU reports. */
static double seconds(void) {
#ifdef _WIN32
    LARGE_INTEGER frequency, count;
    QueryPerformanceFrequency(&frequency);
    QueryPerformanceCounter(&count);
    return (double)count.QuadPart / (double)frequency.QuadPart;
#else
    struct timespec now;
    clock_gettime(CLOCK_MONOTONIC, &now);
    return (double)now.tv_sec + 1e-9 * (double)now.tv_nsec;
#endif
}

/* -- the problem's numbers from the variables ------------------------------------------------- */
static const double *declared(const double *values, const DeclaredNumber *entries, int count, double **pool) {
    double *out = *pool;
    int k;
    for (k = 0; k < count; ++k)
        out[k] = entries[k].vr < 0 ? entries[k].value : entries[k].sign * values[entries[k].vr];
    *pool += count;
    return out;
}

static RtiMap map_of(const DeclaredMap *map) {
    RtiMap out;
    out.size = map->size, out.c_x = map->c_x, out.c_u = map->c_u, out.c_v = map->c_v;
    return out;
}

/* total += C^T diag(w) C for one term's C (rows x size): the Riccati equation's Q or R (NmpcProblem._weight_sum). */
static void add_weight(double *total, const double *c, const double *w, int rows, int size) {
    int i, j, k;
    for (i = 0; i < size; ++i)
        for (j = 0; j < size; ++j)
            for (k = 0; k < rows; ++k) total[i * size + j] += c[k * size + i] * (w[k] * c[k * size + j]);
}

static void diagonal(double *matrix, int size, const double *entries) {
    int k;
    memset(matrix, 0, sizeof(double) * (size_t)size * size);
    for (k = 0; k < size; ++k) matrix[k * size + k] = entries[k];
}

/* The Kalman filter's covariances (control/kalman.py): the state's measurement noise, the initial
   covariance and the process noise per sample. */
static void kalman_numbers(const double *v, Resolved *r) {
    double noise[12], initial[24], process[24], rates[6], spread = (v[VR_F_max] - v[VR_F_min]) / 4;
    const double deviations[4] = {v[VR_noise_position], v[VR_noise_angle], v[VR_noise_velocity],
                                  v[VR_noise_angular_rate]};
    int k;
    for (k = 0; k < 12; ++k) noise[k] = deviations[k / 3] * deviations[k / 3];
    for (k = 0; k < 6; ++k) rates[k] = k < 3 ? v[VR_process_noise_velocity] : v[VR_process_noise_angular_rate];
    for (k = 0; k < 24; ++k) {
        double half = 0.5 * v[VR_sample_time] * (k < 6 ? rates[k] : 0.0);
        initial[k] = k < 12 ? noise[k] : k < 18 ? spread * spread
                                                : v[VR_process_noise_disturbance_rate] * v[VR_process_noise_disturbance_rate];
        process[k] = k < 6    ? half * half
                     : k < 12 ? rates[k - 6] * rates[k - 6]
                     : k < 18 ? v[VR_process_noise_disturbance] * v[VR_process_noise_disturbance]
                              : v[VR_process_noise_disturbance_rate] * v[VR_process_noise_disturbance_rate];
    }
    diagonal(r->noise, 12, noise);
    diagonal(r->initial, 24, initial);
    diagonal(r->process, 24, process);
}

static void resolve(const double *v, Resolved *r) {
    double *pool = r->pool;
    NmpcNumbers *n = &r->numbers;
    int k;
    memset(r, 0, sizeof *r);
    platform_parameters(v, r->params);
    for (k = 0; k < N_TERMS; ++k) {
        const DeclaredTerm *term = &DECLARED_TERMS[k];
        const double *weight = declared(v, term->weight, term->map.size, &pool);
        r->terms[k].map = map_of(&term->map);
        r->terms[k].weight = weight;
        r->terms[k].tracks = term->tracks;
        if (term->state_weight) add_weight(r->state_weight, term->map.c_x, weight, term->map.size, 12);
        if (term->force_weight) add_weight(r->force_weight, term->map.c_u, weight, term->map.size, 6);
    }
    for (k = 0; k < N_BOUNDS; ++k) {
        const DeclaredBound *bound = &DECLARED_BOUNDS[k];
        int rows = bound->legs ? 6 : bound->map.size;
        r->bounds[k].legs = bound->legs;
        r->bounds[k].force_range = bound->force_range;
        r->bounds[k].map = map_of(&bound->map);
        r->bounds[k].lower = declared(v, bound->lower, rows, &pool);
        r->bounds[k].upper = declared(v, bound->upper, rows, &pool);
        r->bounds[k].slack_weight = bound->slack ? declared(v, bound->slack, rows, &pool) : NULL;
    }
    r->problem.horizon = (int)v[VR_horizon];
    r->problem.sample_time = v[VR_sample_time];
    r->problem.n_params = N_PARAMS;
    r->problem.params = r->params;
    r->problem.n_terms = N_TERMS;
    r->problem.terms = r->terms;
    r->problem.n_bounds = N_BOUNDS;
    r->problem.bounds = r->bounds;
    kalman_numbers(v, r);
    n->horizon = (int)v[VR_horizon];
    n->relinearise = (int)v[VR_relinearise];
    n->offset_free = v[VR_offset_free] != 0.0;
    n->bias_correction = v[VR_bias_correction] != 0.0;
    n->input_delay = (int)v[VR_input_delay];
    n->terminal_cost = v[VR_terminal_cost] != 0.0;
    n->legs_only = v[VR_legs_only] != 0.0;
    n->first_step_qps = (int)v[VR_first_step_qps];
    n->rates_from_lengths = n->legs_only && v[VR_leg_rates_from_lengths] != 0.0;
    n->anderson_depth = ANDERSON_DEPTH, n->anderson_damping = ANDERSON_DAMPING;
    n->sample_time = v[VR_sample_time];
    n->leg_min = v[VR_L_min], n->leg_max = v[VR_L_max];
    n->noise_leg = v[VR_noise_leg], n->noise_leg_rate = v[VR_noise_leg_rate];
    n->home_height = HOME_HEIGHT, n->max_pitch = MAX_ABS_PITCH;
    n->process = r->process, n->initial_covariance = r->initial, n->state_noise = r->noise;
    n->state_weight = r->state_weight, n->force_weight = r->force_weight;
    n->change_low = CHANGE_BOUND >= 0 ? r->bounds[CHANGE_BOUND].lower : NULL;
    n->change_high = CHANGE_BOUND >= 0 ? r->bounds[CHANGE_BOUND].upper : NULL;
}

/* NmpcSettings.validate, then PlatformParameters.validate (the Python twin reads them in this order). */
static int check_parameters(Core *core, const char *call_name) {
    const double *v = core_values(core);
    char low[32], high[32];
    int k;
    if (core_check_ranges(core, call_name, CHECKED_SETTINGS, N_CHECKED_SETTINGS)) return CORE_ERROR;
    if (!(v[VR_F_min] < v[VR_F_max]))
        return core_fail(core, "%s: F_max = %s N must be greater than F_min = %s N", call_name,
                         python_float(v[VR_F_max], high), python_float(v[VR_F_min], low));
    for (k = 0; k < 6; ++k) {
        int below = POSE_LIMITS[k][0], above = POSE_LIMITS[k][1];
        if (!(v[below] < v[above]))
            return core_fail(core, "%s: %s = %s must be greater than %s = %s", call_name, VARIABLES[above].name,
                             python_float(v[above], high), VARIABLES[below].name, python_float(v[below], low));
    }
    return platform_check(core, call_name, NULL);
}

/* A controller from the variables `values` (checked), or NULL with the error logged. */
static NmpcController *make_controller(Core *core, const char *call_name, const double *values) {
    char message[RTI_MESSAGE] = "";
    NmpcController *controller = NULL;
    Resolved *resolved = malloc(sizeof *resolved);
    if (resolved != NULL) {
        resolve(values, resolved);
        controller = nmpc_new(&resolved->problem, &resolved->numbers, message, sizeof message);
        free(resolved);
    }
    if (controller == NULL) core_fail(core, "%s: %s", call_name, *message ? message : "out of memory");
    return controller;
}

/* The instance's controller becomes `controller`, made from `values` (the old one is freed). */
static int keep(Core *core, const char *call_name, NmpcController *controller, const double *values) {
    Owned *o = owned(core);
    if (o == NULL) {
        o = calloc(1, sizeof *o);
        if (o == NULL) {
            nmpc_free(controller);
            return core_fail(core, "%s: out of memory", call_name);
        }
        *core_model_data(core) = o;
    }
    nmpc_free(o->controller);
    o->controller = controller;
    memcpy(o->made_from, values, sizeof o->made_from);
    return CORE_OK;
}

/* The measured state: the pose inputs, or with legs_only the pose found from the leg inputs (0, or 3 and why). */
static int measurement(Core *core, NmpcController *c, double *state, char *message, size_t size) {
    const double *v = core_values(core);
    if (v[VR_legs_only] != 0.0) return nmpc_state_from_legs(c, v + VR_LEGS, v + VR_LEG_RATES, state, message, size);
    memcpy(state, v + VR_MEASURED, sizeof(double) * 12);
    return 0;
}

int model_start(Core *core, const char *call_name) {
    double *v = core_values(core), state[12];
    char message[RTI_MESSAGE];
    NmpcController *c;
    if (check_parameters(core, call_name)) return CORE_ERROR;
    c = make_controller(core, call_name, v);
    if (c == NULL || keep(core, call_name, c, v)) return CORE_ERROR;
    /* The first step solved ahead from the inputs set in initialization mode; a host that sets none
       leaves the start values (no reachable reference), and the first step then starts cold. */
    if (measurement(core, c, state, message, sizeof message) ||
        nmpc_prepare(c, state, v + VR_REFERENCE, message, sizeof message))
        core_note(core, "first step not prepared from the initial inputs (%s): it starts cold", message);
    return CORE_OK;
}

void model_outputs_in_initialization(Core *core) { (void)core; /* the outputs are their starts until a step */ }

static int all_finite(const double *values, int count) {
    int k;
    for (k = 0; k < count; ++k)
        if (!isfinite(values[k])) return 0;
    return 1;
}

int model_step(Core *core, const char *call_name, double current, double step) {
    double *v = core_values(core), state[12], force[6], start = seconds(), h = v[VR_sample_time];
    NmpcController *c = has_controller(core) ? owned(core)->controller : NULL;
    NmpcReport report;
    char message[RTI_MESSAGE];
    int status, iterations, k;
    (void)current;
    if (c == NULL) return core_fail(core, "%s: the NMPC has no controller (a state set that had none)", call_name);
    if (measurement(core, c, state, message, sizeof message)) return core_fail(core, "%s: %s", call_name, message);
    /* (a value that is not finite is named first, as the Python controller checks it first) */
    if (all_finite(state, 12) && all_finite(v + VR_REFERENCE, 12) && fabs(step - h) > 1e-9 * h)
        return core_fail(core,
                         "%s: step size = %g s differs from the NMPC's sample_time = %g s; step it at its sample "
                         "time (or set sample_time)",
                         call_name, step, h);
    if (nmpc_step(c, state, v + VR_REFERENCE, force, &status, &iterations, message, sizeof message))
        return core_fail(core, "%s: %s", call_name, message);
    nmpc_report(c, &report);
    for (k = 0; k < 6; ++k) {
        v[VR_FORCES + k] = force[k];
        v[VR_DISTURBANCE + k] = report.disturbance[k];
        v[VR_DISTURBANCE_RATE + k] = report.estimate[18 + k];
    }
    for (k = 0; k < 12; ++k) v[VR_ESTIMATE + k] = report.estimate[k];
    v[VR_loop_delay] = report.loop_delay;
    v[VR_loop_delay_found] = report.delay_found;
    v[VR_reference_lead] = report.reference_lead;
    v[VR_status] = status;
    v[VR_solve_time] = seconds() - start;
    if (*message) core_warn(core, "%s", message); /* the QP failed, or a first step's plan did not converge */
    start = seconds(); /* the forces are set: what is left of this step is the next one's preparation */
    nmpc_prepare_next(c);
    v[VR_preparation_time] = seconds() - start;
    return CORE_OK;
}

/* New settings or model parameters (Nmpc.set_settings, set_parameters): a controller made with them
   takes the old one's state (a new horizon starts cold) and forgets what the old numbers made. */
int model_parameters_changed(Core *core, const char *call_name) {
    Owned *o = owned(core);
    double *v = core_values(core);
    const double *old;
    int settings = 0, parameters = 0, k, failed = 0;
    NmpcController *c;
    if (!has_controller(core)) return core_fail(core, "%s: the NMPC has no controller (a state set that had none)", call_name);
    if (check_parameters(core, call_name)) return CORE_ERROR;
    old = o->made_from;
    for (k = 0; k < N_VARIABLES; ++k)
        if (VARIABLES[k].causality == CAUSALITY_PARAMETER && v[k] != old[k]) {
            if (VARIABLES[k].parameter_index >= 0) parameters = 1;
            else settings = 1;
        }
    c = make_controller(core, call_name, v);
    if (c == NULL) return CORE_ERROR;
    if (v[VR_horizon] == old[VR_horizon]) {
        size_t size = nmpc_state_size(o->controller);
        unsigned char *bytes = malloc(size);
        char message[RTI_MESSAGE] = "out of memory";
        failed = bytes == NULL || nmpc_get_state(o->controller, bytes, size) ||
                 nmpc_set_state(c, bytes, size, message, sizeof message);
        free(bytes);
        if (failed) {
            nmpc_free(c);
            return core_fail(core, "%s: %s", call_name, message);
        }
        nmpc_forget(c, settings, v[VR_sample_time] != old[VR_sample_time] || v[VR_input_delay] != old[VR_input_delay],
                    parameters);
    }
    return keep(core, call_name, c, v);
}

/* -- the controller's memory in FMU states ---------------------------------------------------------- */
void model_release(Core *core) {
    Owned *o = owned(core);
    if (o == NULL) return;
    nmpc_free(o->controller);
    free(o);
    *core_model_data(core) = NULL;
}

size_t model_saved_size(Core *core) { return has_controller(core) ? nmpc_state_size(owned(core)->controller) : 0; }

void model_save(Core *core, unsigned char *bytes, size_t size) {
    if (has_controller(core)) nmpc_get_state(owned(core)->controller, bytes, size);
}

/* The snapshot is set: a controller of its accepted parameters (made again, checked, when they are not
   this one's) takes the bytes. */
int model_restore(Core *core, const char *call_name, const unsigned char *bytes, size_t size) {
    const double *accepted = core_accepted(core);
    double *values = core_values(core), *set = NULL;
    char message[RTI_MESSAGE] = "";
    NmpcController *c = NULL;
    int failed;
    if (size == 0) return CORE_OK; /* saved with no controller: the snapshot says whether it may step */
    if (has_controller(core) && memcmp(owned(core)->made_from, accepted, sizeof(double) * N_VARIABLES) == 0) {
        if (nmpc_set_state(owned(core)->controller, bytes, size, message, sizeof message) == 0) return CORE_OK;
        return core_fail(core, "%s: not a state saved by %s (%s)", call_name, MODEL_IDENTIFIER_TEXT, message);
    }
    /* (checked as at the exit from initialization: the bytes may come from anywhere) */
    set = malloc(sizeof(double) * N_VARIABLES);
    if (set == NULL) return core_fail(core, "%s: out of memory", call_name);
    memcpy(set, values, sizeof(double) * N_VARIABLES);
    memcpy(values, accepted, sizeof(double) * N_VARIABLES);
    failed = check_parameters(core, call_name);
    if (!failed) c = make_controller(core, call_name, values);
    memcpy(values, set, sizeof(double) * N_VARIABLES);
    free(set);
    if (c == NULL) return CORE_ERROR;
    if (nmpc_set_state(c, bytes, size, message, sizeof message)) {
        nmpc_free(c);
        return core_fail(core, "%s: not a state saved by %s (%s)", call_name, MODEL_IDENTIFIER_TEXT, message);
    }
    return keep(core, call_name, c, accepted);
}
