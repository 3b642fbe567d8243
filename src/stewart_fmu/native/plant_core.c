/* The native plant's core (see plant_core.h): the PythonFMU plant's rules, in C.
 *
 * The model is CasADi's generated C (stewart_model.c: the RK4 step with the forces and the
 * wrench held, the leg lengths and rates, the legs at home); plant_variables.h gives every
 * variable (value reference = index), its start, range and place in the parameter vector.
 * Bad input is an error with a message naming the variable, its value and the allowed range;
 * the instance stays usable. No global state: each instance has its own values and memory.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "plant_core.h"
#include "stewart_model.h"

#define MESSAGE_SIZE 1024
#define STATE_MAGIC "stewart-fmu native plant state 2"
#define TIME_TOLERANCE 1e-5 /* how far (s, or relative) a step may start from where the last one ended */

enum mode { INSTANTIATED = PHASE_INSTANTIATED, INITIALIZATION = PHASE_INITIALIZATION, STEPPING = PHASE_STEPPING,
            TERMINATED = PHASE_TERMINATED };

typedef struct {
    double values[N_VARIABLES];   /* Reals, and Booleans as 0 or 1, by value reference */
    double state[12];             /* [q; q'] */
    double time;                  /* where the next step must start (s) */
    double stop_time;             /* the stop time the host gave (has_stop) */
    int has_stop;
    double last_step;             /* the last step's size (s): the directional derivatives are of such a step */
    int mode;
    int have_state;               /* the state was made from valid parameters */
    double accepted[N_VARIABLES]; /* the parameters last validated */
} Snapshot;

typedef struct {
    char magic[sizeof STATE_MAGIC];
    char guid[sizeof MODEL_GUID];
    Snapshot snapshot;
} SavedState;

/* An FMU state as the host holds it: the bytes it serializes, on the list of its instance. */
typedef struct StateNode {
    SavedState saved;
    struct StateNode *previous, *next;
    PlantCore *owner;
} StateNode;

struct PlantCore {
    CoreLogger logger;
    void *environment;
    int logging;
    Snapshot now;
    StateNode *states; /* the FMU states made and not yet freed */
    casadi_real *work;
    casadi_int *iwork;
    const casadi_real **arg;
    casadi_real **res;
};

/* -- messages ------------------------------------------------------------------------------ */
static void vlog(PlantCore *core, int status, const char *category, const char *format, va_list args) {
    char text[MESSAGE_SIZE];
    /* Warnings and errors reach the host with logging off too (as the PythonFMU FMUs' status shim does). */
    if (core->logger == NULL || (!core->logging && status < CORE_WARNING)) return;
    vsnprintf(text, sizeof text, format, args);
    core->logger(core->environment, status, category, text);
}

/* x as Python's str(float) writes it, so that messages read as the PythonFMU plant's: the
 * shortest digits that give x back, fixed notation for exponents -4 .. 15 (".0" when whole),
 * else d.ddde+XX; "nan", "inf", "-inf". text holds at least 32 characters. */
static const char *python_float(double x, char *text) {
    char digits[40], *mantissa = digits;
    int precision, exponent, n, k, at = 0;
    if (isnan(x)) return strcpy(text, "nan");
    if (isinf(x)) return strcpy(text, x > 0 ? "inf" : "-inf");
    for (precision = 1; precision <= 17; ++precision) {
        snprintf(digits, sizeof digits, "%.*e", precision - 1, x);
        if (strtod(digits, NULL) == x) break;
    }
    exponent = atoi(strchr(digits, 'e') + 1);
    if (exponent < -4 || exponent >= 16) return strcpy(text, digits);
    if (*mantissa == '-') text[at++] = '-', ++mantissa;
    for (k = 0, n = 0; mantissa[k] != 'e'; ++k)
        if (mantissa[k] != '.') mantissa[n++] = mantissa[k]; /* the significant digits, in place */
    if (exponent < 0) {
        text[at++] = '0', text[at++] = '.';
        for (k = 1; k < -exponent; ++k) text[at++] = '0';
        for (k = 0; k < n; ++k) text[at++] = mantissa[k];
    } else {
        for (k = 0; k <= exponent; ++k) text[at++] = k < n ? mantissa[k] : '0';
        text[at++] = '.';
        if (n <= exponent + 1) text[at++] = '0';
        for (k = exponent + 1; k < n; ++k) text[at++] = mantissa[k];
    }
    text[at] = '\0';
    return text;
}

int core_fail(PlantCore *core, const char *format, ...) {
    va_list args;
    va_start(args, format);
    vlog(core, CORE_ERROR, "logStatusError", format, args);
    va_end(args);
    return CORE_ERROR;
}

static void warn(PlantCore *core, const char *format, ...) {
    va_list args;
    va_start(args, format);
    vlog(core, CORE_WARNING, "logStatusWarning", format, args);
    va_end(args);
}

/* -- the generated model ---------------------------------------------------------------------- */
typedef int (*ModelFunction)(const casadi_real **, casadi_real **, casadi_int *, casadi_real *, int);

static void call(PlantCore *core, ModelFunction f, const double **inputs, int n_in, double **outputs, int n_out) {
    int k;
    for (k = 0; k < n_in; ++k) core->arg[k] = inputs[k];
    for (k = 0; k < n_out; ++k) core->res[k] = outputs[k];
    f(core->arg, core->res, core->iwork, core->work, 0);
}

static void parameter_vector(const double *values, double *p) {
    int k;
    for (k = 0; k < N_VARIABLES; ++k)
        if (VARIABLES[k].parameter_index >= 0) p[VARIABLES[k].parameter_index] = values[k];
}

static void legs_of(PlantCore *core, const double *state, double *lengths, double *rates) {
    double p[N_PARAMS];
    const double *in[2] = {state, p};
    double *out[2] = {lengths, rates};
    parameter_vector(core->now.values, p);
    call(core, native_outputs, in, 2, out, 2);
}

static void publish(PlantCore *core) {
    double lengths[6], rates[6];
    int k;
    legs_of(core, core->now.state, lengths, rates);
    for (k = 0; k < 12; ++k) core->now.values[VR_STATE + k] = core->now.state[k];
    for (k = 0; k < 6; ++k) {
        core->now.values[VR_LEGS + k] = lengths[k];
        core->now.values[VR_LEG_RATES + k] = rates[k];
    }
}

/* -- checks ----------------------------------------------------------------------------------- */
static int check_range(PlantCore *core, const char *call_name, int vr) {
    const VariableInfo *v = &VARIABLES[vr];
    double value = core->now.values[vr];
    char allowed[160], text[32];
    snprintf(allowed, sizeof allowed, "allowed range %s%g, %g] %s", v->low_open ? "(" : "[", v->low, v->high, v->unit);
    if (!isfinite(value))
        return core_fail(core, "%s: %s = %s is not finite; %s", call_name, v->name, python_float(value, text), allowed);
    if ((v->low_open ? value <= v->low : value < v->low) || value > v->high)
        return core_fail(core, "%s: %s = %g %s is out of range; %s", call_name, v->name, value, v->unit, allowed);
    return CORE_OK;
}

static int check_parameters(PlantCore *core, const char *call_name) {
    const double *x = core->now.values;
    const char *inertia_names[3] = {"I_platform_xx", "I_platform_yy", "I_platform_zz"};
    double p[N_PARAMS], legs[18], inertia[3], others;
    char text[32], other[32];
    const double *in[1] = {p};
    double *out[1] = {legs};
    int k;
    for (k = 0; k < N_VARIABLES; ++k)
        if (VARIABLES[k].parameter_index >= 0 && VARIABLES[k].type == TYPE_REAL && check_range(core, call_name, k))
            return CORE_ERROR;
    if (!(x[VR_L_min] < x[VR_L_max]))
        return core_fail(core, "%s: L_max = %s m must be greater than L_min = %s m", call_name,
                         python_float(x[VR_L_max], text), python_float(x[VR_L_min], other));
    for (k = 0; k < 2; ++k) {
        int vr = k == 0 ? VR_d_lower_pod : VR_d_upper_pod;
        if (x[vr] > x[VR_L_min])
            return core_fail(core,
                             "%s: %s = %s m puts the pod's centre of mass beyond the shortest leg; allowed range "
                             "[0, L_min = %s] m",
                             call_name, VARIABLES[vr].name, python_float(x[vr], text),
                             python_float(x[VR_L_min], other));
    }
    inertia[0] = x[VR_I_platform_xx], inertia[1] = x[VR_I_platform_yy], inertia[2] = x[VR_I_platform_zz];
    for (k = 0; k < 3; ++k) {
        others = inertia[0] + inertia[1] + inertia[2] - inertia[k];
        if (inertia[k] > others * (1 + 1e-12))
            return core_fail(core,
                             "%s: %s = %s kg.m2 breaks the triangle inequality of a rigid body; allowed range "
                             "(0, %s] kg.m2 (the sum of the other two)",
                             call_name, inertia_names[k], python_float(inertia[k], text), python_float(others, other));
    }
    if (x[VR_I_pod_axial] > 2.0 * x[VR_I_pod_transverse] * (1 + 1e-12))
        return core_fail(core,
                         "%s: I_pod_axial = %s kg.m2 is out of range; allowed range [0, %g] kg.m2 (2 "
                         "I_pod_transverse, the largest a rigid body can have)",
                         call_name, python_float(x[VR_I_pod_axial], text), 2.0 * x[VR_I_pod_transverse]);
    parameter_vector(x, p);
    call(core, native_home_legs, in, 1, out, 1);
    for (k = 0; k < 6; ++k) {
        double horizontal = hypot(legs[3 * k], legs[3 * k + 1]);
        double length = hypot(horizontal, legs[3 * k + 2]);
        if (horizontal < 1e-9 * (length > 1e-12 ? length : 1e-12))
            return core_fail(core,
                             "%s: leg %d is vertical at the home pose, so its universal joint axis (e_z x n0) is "
                             "undefined; change base_angle_%d, platform_angle_%d or the radii",
                             call_name, k + 1, k + 1, k + 1);
    }
    return CORE_OK;
}

/* The first leg outside the stroke, or -1. */
static int outside_stroke(const PlantCore *core, const double *lengths) {
    int k;
    for (k = 0; k < 6; ++k)
        if (!(core->now.values[VR_L_min] <= lengths[k] && lengths[k] <= core->now.values[VR_L_max])) return k;
    return -1;
}

#define STROKE_MESSAGE "leg %d (L%d) length %.6g m is outside the stroke [%g, %g] m%s"

static void remember_parameters(PlantCore *core) { memcpy(core->now.accepted, core->now.values, sizeof core->now.values); }

static int parameters_changed(const PlantCore *core) {
    int k;
    for (k = 0; k < N_VARIABLES; ++k)
        if (VARIABLES[k].parameter_index >= 0 && core->now.values[k] != core->now.accepted[k]) return 1;
    return 0;
}

/* The state from the initial-state parameters: checked, then published. */
static int make_state(PlantCore *core, const char *call_name) {
    double lengths[6], rates[6];
    char text[32];
    int k, leg;
    if (check_parameters(core, call_name)) return CORE_ERROR;
    for (k = 0; k < 12; ++k) {
        double value = core->now.values[VR_INITIAL + k];
        if (!isfinite(value))
            return core_fail(core, "%s: %s = %s is not finite; allowed: a finite real number", call_name,
                             VARIABLES[VR_INITIAL + k].name, python_float(value, text));
        core->now.state[k] = value;
    }
    if (fabs(core->now.state[4]) > MAX_ABS_PITCH)
        return core_fail(core,
                         "%s: pitch = %.6g rad is out of range; allowed range [-%.4f, %.4f] rad (Euler angles "
                         "are singular at 90 deg)",
                         call_name, core->now.state[4], MAX_ABS_PITCH, MAX_ABS_PITCH);
    legs_of(core, core->now.state, lengths, rates);
    leg = outside_stroke(core, lengths);
    if (leg >= 0)
        return core_fail(core, "%s: " STROKE_MESSAGE, call_name, leg + 1, leg + 1, lengths[leg],
                         core->now.values[VR_L_min], core->now.values[VR_L_max], " in the initial state");
    core->now.have_state = 1;
    remember_parameters(core);
    publish(core);
    return CORE_OK;
}

/* -- lifecycle ------------------------------------------------------------------------------------ */
PlantCore *core_new(CoreLogger logger, void *environment, int logging) {
    PlantCore *core = calloc(1, sizeof *core);
    casadi_int n[4] = {0, 0, 0, 0}, m[4];
    int (*work[5])(casadi_int *, casadi_int *, casadi_int *, casadi_int *) = {
        native_step_work, native_outputs_work, native_home_legs_work, fwd1_native_step_work, fwd1_native_outputs_work};
    int k, j;
    if (core == NULL) return NULL;
    core->logger = logger, core->environment = environment, core->logging = logging;
    for (k = 0; k < 5; ++k) {
        work[k](&m[0], &m[1], &m[2], &m[3]);
        for (j = 0; j < 4; ++j) n[j] = m[j] > n[j] ? m[j] : n[j];
    }
    core->arg = calloc(n[0] + 1, sizeof *core->arg);
    core->res = calloc(n[1] + 1, sizeof *core->res);
    core->iwork = calloc(n[2] + 1, sizeof *core->iwork);
    core->work = calloc(n[3] + 1, sizeof *core->work);
    if (!core->arg || !core->res || !core->iwork || !core->work) {
        core_free(core);
        return NULL;
    }
    core_reset(core);
    return core;
}

void core_free(PlantCore *core) {
    if (core == NULL) return;
    while (core->states != NULL) {
        void *state = core->states;
        core_free_state(core, &state);
    }
    free(core->arg), free(core->res), free(core->iwork), free(core->work);
    free(core);
}

void core_set_logging(PlantCore *core, int on) { core->logging = on; }

void core_reset(PlantCore *core) {
    int k;
    memset(&core->now, 0, sizeof core->now);
    for (k = 0; k < N_VARIABLES; ++k) core->now.values[k] = VARIABLES[k].start;
    core->now.last_step = NOMINAL_STEP;
    core->now.mode = INSTANTIATED;
}

static const char *phase_name(int phase) {
    switch (phase) {
    case INSTANTIATED: return "instantiated";
    case INITIALIZATION: return "in initialization mode";
    case STEPPING: return "initialized (stepping)";
    default: return "terminated";
    }
}

int core_allowed(PlantCore *core, const char *call_name, int phases) {
    char allowed[128] = "";
    int phase;
    if (core->now.mode & phases) return CORE_OK;
    for (phase = INSTANTIATED; phase <= TERMINATED; phase <<= 1)
        if (phase & phases) {
            if (*allowed) strcat(allowed, " or ");
            strcat(allowed, phase_name(phase));
        }
    return core_fail(core, "%s: not allowed now: the FMU is %s; %s is allowed when it is %s", call_name,
                     phase_name(core->now.mode), call_name, allowed);
}

int core_setup(PlantCore *core, const char *call_name, double start_time, int has_stop, double stop_time) {
    char start_text[32], stop_text[32];
    if (!isfinite(start_time) || (has_stop && !(stop_time >= start_time)))
        return core_fail(core, "%s: startTime = %s s, stopTime = %s s; allowed: finite, stop >= start", call_name,
                         python_float(start_time, start_text), has_stop ? python_float(stop_time, stop_text) : "none");
    core->now.time = start_time;
    core->now.has_stop = has_stop;
    core->now.stop_time = stop_time;
    return CORE_OK;
}

int core_enter_initialization(PlantCore *core, const char *call_name) {
    (void)call_name;
    core->now.mode = INITIALIZATION;
    return CORE_OK;
}

int core_exit_initialization(PlantCore *core, const char *call_name) {
    int status;
    core->now.have_state = 0;
    status = make_state(core, call_name); /* a bad parameter: still in initialization mode, to be set again */
    if (status == CORE_OK) core->now.mode = STEPPING;
    return status;
}

void core_terminate(PlantCore *core) { core->now.mode = TERMINATED; }

double core_time(const PlantCore *core) { return core->now.time; }

/* -- variables -------------------------------------------------------------------------------------- */
static const char *type_name(int type) {
    static const char *names[5] = {"Real", "Boolean", "Integer", "String", "Float32"};
    return type >= 0 && type < 5 ? names[type] : "?";
}

int core_check_reference(PlantCore *core, const char *call_name, unsigned vr, int type) {
    if (vr >= N_VARIABLES)
        return core_fail(core, "%s: value reference %u is unknown; allowed: 0 .. %d", call_name, vr, N_VARIABLES - 1);
    if (VARIABLES[vr].type != type)
        return core_fail(core, "%s: %s (value reference %u) is a %s, not a %s", call_name, VARIABLES[vr].name, vr,
                         type_name(VARIABLES[vr].type), type_name(type));
    return CORE_OK;
}

/* In initialization mode the outputs follow the parameters set so far (for hosts that read them there). */
static void outputs_in_initialization(PlantCore *core) {
    CoreLogger logger = core->logger;
    if (core->now.mode != INITIALIZATION) return;
    core->logger = NULL; /* a bad value is reported by the exit from initialization, not here */
    (void)make_state(core, "get");
    core->logger = logger;
    core->now.have_state = 0;
}

int core_get_real(PlantCore *core, const char *call_name, const unsigned *vr, size_t n, double *values) {
    size_t k;
    int outputs = 0;
    for (k = 0; k < n; ++k) {
        if (core_check_reference(core, call_name, vr[k], TYPE_REAL)) return CORE_ERROR;
        outputs = outputs || VARIABLES[vr[k]].causality == CAUSALITY_OUTPUT;
    }
    if (outputs) outputs_in_initialization(core);
    for (k = 0; k < n; ++k) values[k] = core->now.values[vr[k]];
    return CORE_OK;
}

int core_get_boolean(PlantCore *core, const char *call_name, const unsigned *vr, size_t n, int *values) {
    size_t k;
    for (k = 0; k < n; ++k)
        if (core_check_reference(core, call_name, vr[k], TYPE_BOOLEAN)) return CORE_ERROR;
    for (k = 0; k < n; ++k) values[k] = core->now.values[vr[k]] != 0.0;
    return CORE_OK;
}

static int check_settable(PlantCore *core, const char *call_name, unsigned vr) {
    const VariableInfo *v = &VARIABLES[vr];
    if (v->causality == CAUSALITY_OUTPUT)
        return core_fail(core, "%s: %s is an output; a host may not set it", call_name, v->name);
    if (v->causality == CAUSALITY_PARAMETER && !v->tunable && core->now.mode >= STEPPING)
        return core_fail(core, "%s: %s is a fixed parameter; set it before the end of initialization", call_name,
                         v->name);
    return CORE_OK;
}

int core_set_real(PlantCore *core, const char *call_name, const unsigned *vr, size_t n, const double *values) {
    size_t k;
    for (k = 0; k < n; ++k)
        if (core_check_reference(core, call_name, vr[k], TYPE_REAL) || check_settable(core, call_name, vr[k]))
            return CORE_ERROR;
    for (k = 0; k < n; ++k) core->now.values[vr[k]] = values[k]; /* checked where they are used */
    return CORE_OK;
}

int core_set_boolean(PlantCore *core, const char *call_name, const unsigned *vr, size_t n, const int *values) {
    size_t k;
    for (k = 0; k < n; ++k)
        if (core_check_reference(core, call_name, vr[k], TYPE_BOOLEAN) || check_settable(core, call_name, vr[k]))
            return CORE_ERROR;
    for (k = 0; k < n; ++k) core->now.values[vr[k]] = values[k] ? 1.0 : 0.0;
    return CORE_OK;
}

/* -- stepping ------------------------------------------------------------------------------------- */
static int close_to(double a, double b) {
    double difference = fabs(a - b), larger = fabs(a) > fabs(b) ? fabs(a) : fabs(b);
    return difference <= TIME_TOLERANCE || difference <= TIME_TOLERANCE * larger;
}

/* A step is integrated in pieces of at most the nominal step (the integrator's tuning). */
static int pieces_of(double step, double *h) {
    int pieces = (int)ceil(step / NOMINAL_STEP - 1e-9);
    if (pieces < 1) pieces = 1;
    *h = step / pieces;
    return pieces;
}

int core_do_step(PlantCore *core, const char *call_name, double current, double step) {
    double p[N_PARAMS], forces[6], wrench[6], next[12], lengths[6], rates[6], h, end;
    const double *in[5] = {next, forces, wrench, p, &h};
    double *out[1] = {next};
    char when[64], text[32];
    int k, leg, pieces, finite = 1;
    if (core->now.mode != STEPPING || !core->now.have_state)
        return core_fail(core, "%s: the plant is not initialized (the exit from initialization failed or was not "
                               "called)", call_name);
    if (!(isfinite(current) && close_to(current, core->now.time)))
        return core_fail(core, "%s: currentCommunicationPoint = %s s, but the last step ended at %s s (a step starts "
                               "where the last one ended; setting a saved FMU state goes back)",
                         call_name, python_float(current, text), python_float(core->now.time, when));
    if (core->now.has_stop && current + step > core->now.stop_time && !close_to(current + step, core->now.stop_time))
        return core_fail(core, "%s: a step from %s s of %.6g s ends after the stop time %.6g s given at setup",
                         call_name, python_float(current, text), step, core->now.stop_time);
    if (!(isfinite(step) && step > 0 && step <= MAX_STEP_SIZE))
        return core_fail(core, "%s: step size = %.4g s is out of range; allowed: greater than 0 and at most %g s",
                         call_name, step, MAX_STEP_SIZE);
    if (parameters_changed(core)) {
        if (check_parameters(core, call_name)) return CORE_ERROR;
        remember_parameters(core);
    }
    for (k = 0; k < 6; ++k) {
        forces[k] = core->now.values[VR_FORCES + k];
        wrench[k] = core->now.values[VR_WRENCH + k];
        if (!isfinite(forces[k]))
            return core_fail(core, "%s: %s = %s is not finite; allowed: a finite real number", call_name,
                             VARIABLES[VR_FORCES + k].name, python_float(forces[k], text));
        if (!isfinite(wrench[k]))
            return core_fail(core, "%s: %s = %s is not finite; allowed: a finite real number", call_name,
                             VARIABLES[VR_WRENCH + k].name, python_float(wrench[k], text));
    }
    parameter_vector(core->now.values, p);
    pieces = pieces_of(step, &h);
    memcpy(next, core->now.state, sizeof next);
    for (k = 0; k < pieces && finite; ++k) { /* a diverged state is reported below, not integrated on */
        int j;
        call(core, native_step, in, 5, out, 1);
        for (j = 0; j < 12; ++j) finite = finite && isfinite(next[j]);
    }
    end = current + step;
    if (!finite || fabs(next[4]) > MAX_ABS_PITCH)
        return core_fail(core,
                         "%s: the plant state left the valid region at t = %.4f s (pitch = %.4g rad, finite = %s); "
                         "the forces [%.4g, %.4g, %.4g, %.4g, %.4g, %.4g] N drove it away",
                         call_name, end, next[4], finite ? "True" : "False", forces[0], forces[1], forces[2],
                         forces[3], forces[4], forces[5]);
    legs_of(core, next, lengths, rates);
    snprintf(when, sizeof when, " at t = %.4f s", end);
    leg = outside_stroke(core, lengths);
    if (leg >= 0) {
        if (core->now.values[VR_STROKE_POLICY] != 0.0) /* the state stays as it was */
            return core_fail(core, "%s: " STROKE_MESSAGE, call_name, leg + 1, leg + 1, lengths[leg],
                             core->now.values[VR_L_min], core->now.values[VR_L_max], when);
        warn(core, STROKE_MESSAGE, leg + 1, leg + 1, lengths[leg], core->now.values[VR_L_min],
             core->now.values[VR_L_max], when);
    }
    memcpy(core->now.state, next, sizeof next);
    core->now.time = end;
    core->now.last_step = step;
    publish(core);
    return CORE_OK;
}

/* -- directional derivatives --------------------------------------------------------------------- */
int core_directional_derivative(PlantCore *core, const char *call_name, const unsigned *unknowns, size_t n_unknowns,
                                const unsigned *knowns, size_t n_knowns, const double *seed, double *sensitivity) {
    double p[N_PARAMS], forces[6], wrench[6], x[12], next[12], dx[12], dnext[12], dinputs[12] = {0};
    double zero_p[N_PARAMS] = {0}, zero = 0.0, dlengths[6], drates[6], h;
    const double *step_in[5] = {x, forces, wrench, p, &h};
    double *step_out[1] = {next};
    const double *fwd_in[11] = {x, forces, wrench, p, &h, NULL, dx, dinputs, dinputs + 6, zero_p, &zero};
    double *fwd_out[1] = {dnext};
    const double *out_in[6] = {next, p, NULL, NULL, dx, zero_p};
    double *out_out[2] = {dlengths, drates};
    size_t k;
    int j, piece, pieces;
    if (core->now.mode != STEPPING || !core->now.have_state)
        return core_fail(core, "%s: the plant is not initialized", call_name);
    for (k = 0; k < n_knowns; ++k) {
        if (knowns[k] >= 12)
            return core_fail(core, "%s: the knowns must be inputs (F1 .. Mz_ext, value references 0 .. 11); got %u",
                             call_name, knowns[k]);
        if (!isfinite(seed[k])) return core_fail(core, "%s: seed %zu = %g is not finite", call_name, k, seed[k]);
        dinputs[knowns[k]] += seed[k];
    }
    for (k = 0; k < n_unknowns; ++k)
        if (unknowns[k] < VR_STATE || unknowns[k] >= VR_LEG_RATES + 6)
            return core_fail(core, "%s: the unknowns must be outputs (x .. dL6, value references %d .. %d); got %u",
                             call_name, VR_STATE, VR_LEG_RATES + 5, unknowns[k]);
    for (j = 0; j < 6; ++j) {
        forces[j] = core->now.values[VR_FORCES + j];
        wrench[j] = core->now.values[VR_WRENCH + j];
        if (!isfinite(forces[j]) || !isfinite(wrench[j]))
            return core_fail(core, "%s: the inputs must be finite (%s)", call_name,
                             VARIABLES[isfinite(forces[j]) ? VR_WRENCH + j : VR_FORCES + j].name);
    }
    /* The outputs after a step like the last one (its size), from now, with the inputs held over all its
       pieces (their seed the same in each): forward mode through the pieces, the state's sensitivity
       carried from one piece to the next. */
    parameter_vector(core->now.values, p);
    pieces = pieces_of(core->now.last_step, &h);
    memcpy(x, core->now.state, sizeof x);
    memset(dx, 0, sizeof dx);
    for (piece = 0; piece < pieces; ++piece) {
        call(core, native_step, step_in, 5, step_out, 1);
        call(core, fwd1_native_step, fwd_in, 11, fwd_out, 1);
        memcpy(x, next, sizeof x);
        memcpy(dx, dnext, sizeof dx);
    }
    memcpy(next, x, sizeof next);
    call(core, fwd1_native_outputs, out_in, 6, out_out, 2);
    for (k = 0; k < n_unknowns; ++k) {
        unsigned vr = unknowns[k];
        sensitivity[k] = vr < VR_LEGS        ? dx[vr - VR_STATE]
                         : vr < VR_LEG_RATES ? dlengths[vr - VR_LEGS]
                                             : drates[vr - VR_LEG_RATES];
    }
    return CORE_OK;
}

/* -- FMU state: blocks of sizeof(SavedState) bytes, serializable as they are --------------------- */
static int check_bytes(PlantCore *core, const char *call_name, const void *bytes, size_t size) {
    const SavedState *saved = bytes;
    if (saved == NULL || size != sizeof *saved || memcmp(saved->magic, STATE_MAGIC, sizeof saved->magic) != 0 ||
        memcmp(saved->guid, MODEL_GUID, sizeof saved->guid) != 0)
        return core_fail(core, "%s: not a state saved by %s", call_name, MODEL_IDENTIFIER_TEXT);
    return CORE_OK;
}

static int check_state(PlantCore *core, const char *call_name, const void *state) {
    return check_bytes(core, call_name, state == NULL ? NULL : &((const StateNode *)state)->saved, sizeof(SavedState));
}

/* The block to write a state into: the host's, or a new one on this instance's list. */
static StateNode *state_block(PlantCore *core, const char *call_name, void *reuse) {
    StateNode *node;
    if (reuse != NULL) return check_state(core, call_name, reuse) ? NULL : reuse;
    node = calloc(1, sizeof *node);
    if (node == NULL) {
        core_fail(core, "%s: out of memory", call_name);
        return NULL;
    }
    node->owner = core;
    node->next = core->states;
    if (core->states != NULL) core->states->previous = node;
    core->states = node;
    return node;
}

int core_get_state(PlantCore *core, const char *call_name, void **state) {
    StateNode *node = state_block(core, call_name, *state);
    if (node == NULL) return CORE_ERROR;
    memcpy(node->saved.magic, STATE_MAGIC, sizeof node->saved.magic);
    memcpy(node->saved.guid, MODEL_GUID, sizeof node->saved.guid);
    node->saved.snapshot = core->now;
    *state = node;
    return CORE_OK;
}

int core_set_state(PlantCore *core, const char *call_name, const void *state) {
    if (check_state(core, call_name, state)) return CORE_ERROR;
    core->now = ((const StateNode *)state)->saved.snapshot;
    return CORE_OK;
}

void core_free_state(PlantCore *core, void **state) {
    StateNode *node;
    (void)core;
    if (state == NULL || *state == NULL) return;
    node = *state;
    if (node->previous != NULL) node->previous->next = node->next;
    else node->owner->states = node->next; /* freed by another instance than its own: still unlinked */
    if (node->next != NULL) node->next->previous = node->previous;
    free(node);
    *state = NULL;
}

int core_state_size(PlantCore *core, const char *call_name, const void *state, size_t *size) {
    if (check_state(core, call_name, state)) return CORE_ERROR;
    *size = sizeof(SavedState);
    return CORE_OK;
}

int core_serialize_state(PlantCore *core, const char *call_name, const void *state, unsigned char *bytes,
                         size_t size) {
    if (check_state(core, call_name, state)) return CORE_ERROR;
    if (size < sizeof(SavedState))
        return core_fail(core, "%s: %zu bytes given, %zu needed", call_name, size, sizeof(SavedState));
    memcpy(bytes, &((const StateNode *)state)->saved, sizeof(SavedState));
    return CORE_OK;
}

int core_deserialize_state(PlantCore *core, const char *call_name, const unsigned char *bytes, size_t size,
                           void **state) {
    StateNode *node;
    if (check_bytes(core, call_name, bytes, size)) return CORE_ERROR;
    node = state_block(core, call_name, *state);
    if (node == NULL) return CORE_ERROR;
    memcpy(&node->saved, bytes, sizeof node->saved);
    *state = node;
    return CORE_OK;
}
