/* The native plant FMU's FMI 2.0 co-simulation functions: the Stewart platform without Python.
 *
 * The model is CasADi's generated C (stewart_model.c: the RK4 step with the forces and the
 * wrench held, the leg lengths and rates, the legs at home); plant_variables.h, generated from
 * the PythonFMU plant's variable table, gives every variable (value reference = index), its
 * start, range and place in the parameter vector. This file is the FMI glue and the checks,
 * with the PythonFMU plant's rules: bad input is fmi2Error with a logged message naming the
 * variable, its value and the allowed range, and the instance stays usable. No global state:
 * every instance has its own values, state and work memory.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "plant_variables.h"
#include "stewart_model.h"

#define MESSAGE_SIZE 1024
#define STATE_MAGIC "stewart-fmu native plant state 1"

enum mode { INSTANTIATED, INITIALIZATION, STEPPING, TERMINATED };

typedef struct {
    double values[N_VARIABLES]; /* Reals, and Booleans as 0 or 1, by value reference */
    double state[12];           /* [q; q'] */
    double time;
    int mode;
    int have_core;                  /* the state was made from valid parameters */
    double accepted[N_VARIABLES];   /* the tunable parameters last validated */
} Snapshot;

typedef struct {
    fmi2CallbackFunctions callbacks;
    char *name;
    int logging;
    Snapshot now;
    casadi_real *work;
    casadi_int *iwork;
    const casadi_real **arg;
    casadi_real **res;
} Instance;

/* -- messages ------------------------------------------------------------------------------ */
static void log_status(Instance *m, fmi2Status status, const char *category, const char *format, ...) {
    char text[MESSAGE_SIZE];
    va_list args;
    if (m->callbacks.logger == NULL) return;
    /* Warnings and errors reach the host with logging off too (the PythonFMU FMUs' status shim does the same). */
    if (!m->logging && status < fmi2Warning) return;
    va_start(args, format);
    vsnprintf(text, sizeof text, format, args);
    va_end(args);
    m->callbacks.logger(m->callbacks.componentEnvironment, m->name, status, category, "%s", text);
}

#define FAIL(m, ...)                                                  \
    do {                                                              \
        log_status((m), fmi2Error, "logStatusError", __VA_ARGS__);    \
        return fmi2Error;                                             \
    } while (0)

/* -- the generated model ---------------------------------------------------------------------- */
static int call(Instance *m, int (*f)(const casadi_real **, casadi_real **, casadi_int *, casadi_real *, int),
                const double **inputs, int n_in, double **outputs, int n_out) {
    int k;
    for (k = 0; k < n_in; ++k) m->arg[k] = inputs[k];
    for (k = 0; k < n_out; ++k) m->res[k] = outputs[k];
    return f(m->arg, m->res, m->iwork, m->work, 0);
}

static void parameter_vector(const double *values, double *p) {
    int k;
    for (k = 0; k < N_VARIABLES; ++k)
        if (VARIABLES[k].parameter_index >= 0) p[VARIABLES[k].parameter_index] = values[k];
}

static void publish(Instance *m) {
    double p[N_PARAMS], lengths[6], rates[6];
    const double *in[2] = {m->now.state, p};
    double *out[2] = {lengths, rates};
    int k;
    parameter_vector(m->now.values, p);
    call(m, native_outputs, in, 2, out, 2);
    for (k = 0; k < 12; ++k) m->now.values[VR_STATE + k] = m->now.state[k];
    for (k = 0; k < 6; ++k) {
        m->now.values[VR_LEGS + k] = lengths[k];
        m->now.values[VR_LEG_RATES + k] = rates[k];
    }
}

/* -- checks ----------------------------------------------------------------------------------- */
static const char *unit_of(const VariableInfo *v) { return v->unit[0] ? v->unit : ""; }

static fmi2Status check_parameter_range(Instance *m, int vr) {
    const VariableInfo *v = &VARIABLES[vr];
    double value = m->now.values[vr];
    char allowed[160];
    snprintf(allowed, sizeof allowed, "allowed range %s%g, %g] %s", v->low_open ? "(" : "[", v->low, v->high,
             unit_of(v));
    if (!isfinite(value)) FAIL(m, "%s = %g is not finite; %s", v->name, value, allowed);
    if ((v->low_open ? value <= v->low : value < v->low) || value > v->high)
        FAIL(m, "%s = %g %s is out of range; %s", v->name, value, unit_of(v), allowed);
    return fmi2OK;
}

static fmi2Status check_parameters(Instance *m, const char *call_name) {
    const double *x = m->now.values;
    double p[N_PARAMS], legs[18], inertia[3], others;
    const double *in[1] = {p};
    double *out[1] = {legs};
    int k;
    for (k = 0; k < N_VARIABLES; ++k)
        if (VARIABLES[k].parameter_index >= 0 && VARIABLES[k].type == TYPE_REAL && check_parameter_range(m, k))
            return fmi2Error;
    if (!(x[VR_L_min] < x[VR_L_max]))
        FAIL(m, "%s: L_max = %g m must be greater than L_min = %g m", call_name, x[VR_L_max], x[VR_L_min]);
    if (x[VR_d_lower_pod] > x[VR_L_min] || x[VR_d_upper_pod] > x[VR_L_min]) {
        int vr = x[VR_d_lower_pod] > x[VR_L_min] ? VR_d_lower_pod : VR_d_upper_pod;
        FAIL(m, "%s: %s = %g m puts the pod's centre of mass beyond the shortest leg; allowed range [0, L_min = %g] m",
             call_name, VARIABLES[vr].name, x[vr], x[VR_L_min]);
    }
    inertia[0] = x[VR_I_platform_xx], inertia[1] = x[VR_I_platform_yy], inertia[2] = x[VR_I_platform_zz];
    for (k = 0; k < 3; ++k) {
        others = inertia[0] + inertia[1] + inertia[2] - inertia[k];
        if (inertia[k] > others * (1 + 1e-12))
            FAIL(m, "%s: %s = %g kg.m2 breaks the triangle inequality of a rigid body; allowed range (0, %g] kg.m2",
                 call_name, k == 0 ? "I_platform_xx" : k == 1 ? "I_platform_yy" : "I_platform_zz", inertia[k], others);
    }
    if (x[VR_I_pod_axial] > 2.0 * x[VR_I_pod_transverse] * (1 + 1e-12))
        FAIL(m, "%s: I_pod_axial = %g kg.m2 is out of range; allowed range [0, %g] kg.m2", call_name,
             x[VR_I_pod_axial], 2.0 * x[VR_I_pod_transverse]);
    parameter_vector(x, p);
    call(m, native_home_legs, in, 1, out, 1);
    for (k = 0; k < 6; ++k) {
        double horizontal = hypot(legs[3 * k], legs[3 * k + 1]);
        double length = sqrt(horizontal * horizontal + legs[3 * k + 2] * legs[3 * k + 2]);
        if (horizontal < 1e-9 * (length > 1e-12 ? length : 1e-12))
            FAIL(m, "%s: leg %d is vertical at the home pose, so its universal joint axis is undefined", call_name,
                 k + 1);
    }
    return fmi2OK;
}

static fmi2Status check_stroke(Instance *m, const double *lengths, const char *when) {
    int k;
    double low = m->now.values[VR_L_min], high = m->now.values[VR_L_max];
    for (k = 0; k < 6; ++k)
        if (!(low <= lengths[k] && lengths[k] <= high)) {
            log_status(m, fmi2Error, "logStatusError",
                       "leg %d (L%d) length %.6g m is outside the stroke [%g, %g] m%s", k + 1, k + 1, lengths[k],
                       low, high, when);
            return fmi2Error;
        }
    return fmi2OK;
}

static void remember_parameters(Instance *m) { memcpy(m->now.accepted, m->now.values, sizeof m->now.values); }

static int parameters_changed(const Instance *m) {
    int k;
    for (k = 0; k < N_VARIABLES; ++k)
        if (VARIABLES[k].parameter_index >= 0 && m->now.values[k] != m->now.accepted[k]) return 1;
    return 0;
}

/* The state from the initial-state parameters: checked, published. */
static fmi2Status make_core(Instance *m, const char *call_name) {
    double p[N_PARAMS], lengths[6], rates[6];
    const double *in[2] = {m->now.state, p};
    double *out[2] = {lengths, rates};
    char when[64];
    int k;
    if (check_parameters(m, call_name)) return fmi2Error;
    for (k = 0; k < 12; ++k) {
        double value = m->now.values[VR_INITIAL + k];
        if (!isfinite(value))
            FAIL(m, "%s: %s = %g is not finite; allowed: a finite real number", call_name,
                 VARIABLES[VR_INITIAL + k].name, value);
        m->now.state[k] = value;
    }
    if (fabs(m->now.state[4]) > MAX_ABS_PITCH)
        FAIL(m, "%s: pitch = %.6g rad is out of range; allowed range [-%.4f, %.4f] rad (Euler angles are singular "
             "at 90 deg)", call_name, m->now.state[4], MAX_ABS_PITCH, MAX_ABS_PITCH);
    parameter_vector(m->now.values, p);
    call(m, native_outputs, in, 2, out, 2);
    snprintf(when, sizeof when, " in the initial state");
    if (check_stroke(m, lengths, when)) return fmi2Error;
    m->now.have_core = 1;
    remember_parameters(m);
    publish(m);
    return fmi2OK;
}

/* -- lifecycle ------------------------------------------------------------------------------------ */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions *callbacks, fmi2Boolean visible, fmi2Boolean logging) {
    Instance *m;
    casadi_int n_arg, n_res, n_iw, n_w, a, r, i, w;
    int k;
    (void)resources, (void)visible;
    if (callbacks == NULL || name == NULL) return NULL;
    if (type != fmi2CoSimulation || guid == NULL || strcmp(guid, MODEL_GUID) != 0) {
        if (callbacks->logger)
            callbacks->logger(callbacks->componentEnvironment, name, fmi2Error, "logStatusError",
                              "fmi2Instantiate: a co-simulation FMU with GUID %s (got %s)", MODEL_GUID,
                              guid ? guid : "none");
        return NULL;
    }
    m = calloc(1, sizeof *m);
    if (m == NULL) return NULL;
    m->callbacks = *callbacks;
    m->name = malloc(strlen(name) + 1);
    strcpy(m->name, name);
    m->logging = logging;
    n_arg = n_res = n_iw = n_w = 0;
    native_step_work(&n_arg, &n_res, &n_iw, &n_w);
    native_outputs_work(&a, &r, &i, &w);
    n_arg = a > n_arg ? a : n_arg, n_res = r > n_res ? r : n_res, n_iw = i > n_iw ? i : n_iw, n_w = w > n_w ? w : n_w;
    native_home_legs_work(&a, &r, &i, &w);
    n_arg = a > n_arg ? a : n_arg, n_res = r > n_res ? r : n_res, n_iw = i > n_iw ? i : n_iw, n_w = w > n_w ? w : n_w;
    m->arg = calloc(n_arg + 1, sizeof *m->arg);
    m->res = calloc(n_res + 1, sizeof *m->res);
    m->iwork = calloc(n_iw + 1, sizeof *m->iwork);
    m->work = calloc(n_w + 1, sizeof *m->work);
    for (k = 0; k < N_VARIABLES; ++k) m->now.values[k] = VARIABLES[k].start;
    m->now.mode = INSTANTIATED;
    return m;
}

void fmi2FreeInstance(fmi2Component c) {
    Instance *m = c;
    if (m == NULL) return;
    free(m->arg), free(m->res), free(m->iwork), free(m->work), free(m->name);
    free(m);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String categories[]) {
    (void)n, (void)categories;
    ((Instance *)c)->logging = on;
    return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean has_tolerance, fmi2Real tolerance, fmi2Real start,
                               fmi2Boolean has_stop, fmi2Real stop) {
    Instance *m = c;
    (void)has_tolerance, (void)tolerance, (void)has_stop, (void)stop;
    if (m->now.mode != INSTANTIATED) FAIL(m, "fmi2SetupExperiment: only before fmi2EnterInitializationMode");
    m->now.time = start;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    Instance *m = c;
    if (m->now.mode != INSTANTIATED)
        FAIL(m, "fmi2EnterInitializationMode: only once, after fmi2Instantiate or fmi2Reset");
    m->now.mode = INITIALIZATION;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Instance *m = c;
    if (m->now.mode != INITIALIZATION)
        FAIL(m, "fmi2ExitInitializationMode: not in initialization mode (fmi2EnterInitializationMode comes first, once)");
    m->now.mode = STEPPING;
    m->now.have_core = 0;
    return make_core(m, "fmi2ExitInitializationMode");
}

fmi2Status fmi2Terminate(fmi2Component c) {
    ((Instance *)c)->now.mode = TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    Instance *m = c;
    int k;
    memset(&m->now, 0, sizeof m->now);
    for (k = 0; k < N_VARIABLES; ++k) m->now.values[k] = VARIABLES[k].start;
    m->now.mode = INSTANTIATED;
    return fmi2OK;
}

/* -- variables -------------------------------------------------------------------------------------- */
static fmi2Status check_reference(Instance *m, const char *call_name, fmi2ValueReference vr, int type) {
    if (vr >= N_VARIABLES)
        FAIL(m, "%s: value reference %u is unknown; allowed: 0 .. %d", call_name, vr, N_VARIABLES - 1);
    if (VARIABLES[vr].type != type)
        FAIL(m, "%s: %s (value reference %u) is a %s, not a %s", call_name, VARIABLES[vr].name, vr,
             VARIABLES[vr].type == TYPE_REAL ? "Real" : "Boolean", type == TYPE_REAL ? "Real" : "Boolean");
    return fmi2OK;
}

/* In initialization mode the outputs follow the parameters set so far (for hosts that read them there). */
static void outputs_in_initialization(Instance *m) {
    if (m->now.mode != INITIALIZATION) return;
    {
        fmi2CallbackLogger logger = m->callbacks.logger;
        m->callbacks.logger = NULL; /* a bad value is reported by fmi2ExitInitializationMode, not here */
        (void)make_core(m, "fmi2GetReal");
        m->callbacks.logger = logger;
        m->now.have_core = 0;
    }
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real value[]) {
    Instance *m = c;
    size_t k;
    for (k = 0; k < n; ++k)
        if (check_reference(m, "fmi2GetReal", vr[k], TYPE_REAL)) return fmi2Error;
    for (k = 0; k < n; ++k)
        if (VARIABLES[vr[k]].causality == CAUSALITY_OUTPUT) {
            outputs_in_initialization(m);
            break;
        }
    for (k = 0; k < n; ++k) value[k] = m->now.values[vr[k]];
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean value[]) {
    Instance *m = c;
    size_t k;
    for (k = 0; k < n; ++k)
        if (check_reference(m, "fmi2GetBoolean", vr[k], TYPE_BOOLEAN)) return fmi2Error;
    for (k = 0; k < n; ++k) value[k] = m->now.values[vr[k]] != 0.0;
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer value[]) {
    (void)value;
    if (n == 0) return fmi2OK;
    return check_reference(c, "fmi2GetInteger", vr[0], TYPE_INTEGER);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String value[]) {
    (void)value;
    if (n == 0) return fmi2OK;
    return check_reference(c, "fmi2GetString", vr[0], TYPE_STRING);
}

static fmi2Status check_settable(Instance *m, const char *call_name, fmi2ValueReference vr) {
    const VariableInfo *v = &VARIABLES[vr];
    if (v->causality == CAUSALITY_OUTPUT) FAIL(m, "%s: %s is an output; a host may not set it", call_name, v->name);
    if (v->causality == CAUSALITY_PARAMETER && !v->tunable && m->now.mode >= STEPPING)
        FAIL(m, "%s: %s is a fixed parameter; set it before fmi2ExitInitializationMode", call_name, v->name);
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real value[]) {
    Instance *m = c;
    size_t k;
    for (k = 0; k < n; ++k)
        if (check_reference(m, "fmi2SetReal", vr[k], TYPE_REAL) || check_settable(m, "fmi2SetReal", vr[k]))
            return fmi2Error;
    for (k = 0; k < n; ++k) m->now.values[vr[k]] = value[k]; /* checked where used */
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean value[]) {
    Instance *m = c;
    size_t k;
    for (k = 0; k < n; ++k)
        if (check_reference(m, "fmi2SetBoolean", vr[k], TYPE_BOOLEAN) || check_settable(m, "fmi2SetBoolean", vr[k]))
            return fmi2Error;
    for (k = 0; k < n; ++k) m->now.values[vr[k]] = value[k] ? 1.0 : 0.0;
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer value[]) {
    (void)value;
    if (n == 0) return fmi2OK;
    return check_reference(c, "fmi2SetInteger", vr[0], TYPE_INTEGER);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String value[]) {
    (void)value;
    if (n == 0) return fmi2OK;
    return check_reference(c, "fmi2SetString", vr[0], TYPE_STRING);
}

/* -- stepping ------------------------------------------------------------------------------------- */
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real current, fmi2Real step, fmi2Boolean no_prior) {
    Instance *m = c;
    double p[N_PARAMS], forces[6], wrench[6], next[12], lengths[6], rates[6], h, end;
    const double *in[5] = {next, forces, wrench, p, &h};
    double *out[1] = {next};
    int k, pieces, finite = 1;
    char when[64];
    (void)no_prior;
    if (m->now.mode != STEPPING || !m->now.have_core)
        FAIL(m, "fmi2DoStep: the plant is not initialized (fmi2ExitInitializationMode failed or was not called)");
    if (!(isfinite(step) && step > 0 && step <= MAX_STEP_SIZE))
        FAIL(m, "fmi2DoStep: step size = %.4g s is out of range; allowed: greater than 0 and at most %g s", step,
             MAX_STEP_SIZE);
    if (parameters_changed(m)) {
        if (check_parameters(m, "fmi2DoStep")) return fmi2Error;
        remember_parameters(m);
    }
    for (k = 0; k < 6; ++k) {
        forces[k] = m->now.values[VR_FORCES + k];
        wrench[k] = m->now.values[VR_WRENCH + k];
        if (!isfinite(forces[k]))
            FAIL(m, "fmi2DoStep: %s = %g is not finite; allowed: a finite real number", VARIABLES[VR_FORCES + k].name,
                 forces[k]);
        if (!isfinite(wrench[k]))
            FAIL(m, "fmi2DoStep: %s = %g is not finite; allowed: a finite real number", VARIABLES[VR_WRENCH + k].name,
                 wrench[k]);
    }
    parameter_vector(m->now.values, p);
    pieces = (int)ceil(step / NOMINAL_STEP - 1e-9);
    if (pieces < 1) pieces = 1;
    h = step / pieces;
    memcpy(next, m->now.state, sizeof next);
    for (k = 0; k < pieces && finite; ++k) {
        int j;
        call(m, native_step, in, 5, out, 1);
        for (j = 0; j < 12; ++j) finite = finite && isfinite(next[j]);
    }
    end = current + step;
    if (!finite || fabs(next[4]) > MAX_ABS_PITCH)
        FAIL(m, "fmi2DoStep: the plant state left the valid region at t = %.4f s (pitch = %.4g rad, finite = %s); "
             "the forces [%.4g, %.4g, %.4g, %.4g, %.4g, %.4g] N drove it away", end, next[4], finite ? "True" : "False",
             forces[0], forces[1], forces[2], forces[3], forces[4], forces[5]);
    {
        const double *out_in[2] = {next, p};
        double *out_out[2] = {lengths, rates};
        call(m, native_outputs, out_in, 2, out_out, 2);
    }
    snprintf(when, sizeof when, " at t = %.4f s", end);
    if (m->now.values[VR_STROKE_POLICY] != 0.0) {
        if (check_stroke(m, lengths, when)) return fmi2Error; /* the state stays as it was */
    } else {
        double low = m->now.values[VR_L_min], high = m->now.values[VR_L_max];
        for (k = 0; k < 6; ++k)
            if (!(low <= lengths[k] && lengths[k] <= high)) {
                log_status(m, fmi2Warning, "logStatusWarning",
                           "leg %d (L%d) length %.6g m is outside the stroke [%g, %g] m%s", k + 1, k + 1, lengths[k],
                           low, high, when);
                break;
            }
    }
    memcpy(m->now.state, next, sizeof next);
    m->now.time = end;
    publish(m);
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) { FAIL((Instance *)c, "fmi2CancelStep: steps are not asynchronous"); }

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr, (void)n, (void)order, (void)value;
    FAIL((Instance *)c, "fmi2SetRealInputDerivatives: the plant holds its inputs over a step (canInterpolateInputs=false)");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr, (void)n, (void)order, (void)value;
    FAIL((Instance *)c, "fmi2GetRealOutputDerivatives: not provided (maxOutputDerivativeOrder=0)");
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real du[], fmi2Real dz[]) {
    (void)u, (void)nu, (void)z, (void)nz, (void)du, (void)dz;
    FAIL((Instance *)c, "fmi2GetDirectionalDerivative: not provided (providesDirectionalDerivative=false)");
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)s, (void)value;
    FAIL((Instance *)c, "fmi2GetStatus: steps are not asynchronous; there is no status to ask for");
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    Instance *m = c;
    if (s == fmi2LastSuccessfulTime) {
        *value = m->now.time;
        return fmi2OK;
    }
    FAIL(m, "fmi2GetRealStatus: only fmi2LastSuccessfulTime");
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s, (void)value;
    FAIL((Instance *)c, "fmi2GetIntegerStatus: no Integer status");
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    (void)s, (void)value;
    FAIL((Instance *)c, "fmi2GetBooleanStatus: no Boolean status");
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)s, (void)value;
    FAIL((Instance *)c, "fmi2GetStringStatus: no String status");
}

/* -- FMU state -------------------------------------------------------------------------------------- */
typedef struct {
    char magic[sizeof STATE_MAGIC];
    char guid[sizeof MODEL_GUID];
    Snapshot snapshot;
} SavedState;

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) {
    Instance *m = c;
    SavedState *saved = *state != NULL ? *state : malloc(sizeof *saved);
    if (saved == NULL) FAIL(m, "fmi2GetFMUstate: out of memory");
    memcpy(saved->magic, STATE_MAGIC, sizeof saved->magic);
    memcpy(saved->guid, MODEL_GUID, sizeof saved->guid);
    saved->snapshot = m->now;
    *state = saved;
    return fmi2OK;
}

static fmi2Status check_state(Instance *m, const char *call_name, const SavedState *saved) {
    if (saved == NULL || memcmp(saved->magic, STATE_MAGIC, sizeof saved->magic) != 0 ||
        memcmp(saved->guid, MODEL_GUID, sizeof saved->guid) != 0)
        FAIL(m, "%s: not a state saved by StewartPlatformNative", call_name);
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    Instance *m = c;
    if (check_state(m, "fmi2SetFMUstate", state)) return fmi2Error;
    m->now = ((SavedState *)state)->snapshot;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) {
    (void)c;
    if (state != NULL) {
        free(*state);
        *state = NULL;
    }
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size) {
    if (check_state(c, "fmi2SerializedFMUstateSize", state)) return fmi2Error;
    *size = sizeof(SavedState);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size) {
    if (check_state(c, "fmi2SerializeFMUstate", state)) return fmi2Error;
    if (size < sizeof(SavedState)) FAIL((Instance *)c, "fmi2SerializeFMUstate: %zu bytes given, %zu needed", size,
                                       sizeof(SavedState));
    memcpy(bytes, state, sizeof(SavedState));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate *state) {
    Instance *m = c;
    SavedState *saved;
    if (size != sizeof(SavedState) || memcmp(bytes, STATE_MAGIC, sizeof STATE_MAGIC) != 0 ||
        memcmp(bytes + sizeof STATE_MAGIC, MODEL_GUID, sizeof MODEL_GUID) != 0)
        FAIL(m, "fmi2DeSerializeFMUstate: not a state saved by StewartPlatformNative");
    saved = *state != NULL ? *state : malloc(sizeof *saved);
    if (saved == NULL) FAIL(m, "fmi2DeSerializeFMUstate: out of memory");
    memcpy(saved, bytes, sizeof *saved);
    *state = saved;
    return fmi2OK;
}
