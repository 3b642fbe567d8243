/* The native plant (model.h): the PythonFMU plant's rules, in C.
 *
 * The model is CasADi's generated C (plant_functions.c: the RK4 step with the forces and the
 * wrench held, the leg lengths and rates, the legs at home, and forward derivatives of the
 * first two).
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "plant_functions.h"
#include "platform.h"

const ModelWork MODEL_WORK[] = {native_step_work, native_outputs_work, native_home_legs_work,
                                fwd1_native_step_work, fwd1_native_outputs_work, NULL};

static void legs_of(Core *core, const double *state, double *lengths, double *rates) {
    double p[N_PARAMS];
    const double *in[2] = {state, p};
    double *out[2] = {lengths, rates};
    platform_parameters(core_values(core), p);
    core_call(core, native_outputs, in, 2, out, 2);
}

static void publish(Core *core) {
    double lengths[6], rates[6], *values = core_values(core);
    const double *state = core_model(core)->state;
    int k;
    legs_of(core, state, lengths, rates);
    for (k = 0; k < 12; ++k) values[VR_STATE + k] = state[k];
    for (k = 0; k < 6; ++k) {
        values[VR_LEGS + k] = lengths[k];
        values[VR_LEG_RATES + k] = rates[k];
    }
}

int model_parameters_changed(Core *core, const char *call_name) {
    return platform_check(core, call_name, native_home_legs);
}

/* The state from the initial-state parameters: checked, then published. */
int model_start(Core *core, const char *call_name) {
    double lengths[6], rates[6], *values = core_values(core), *state = core_model(core)->state;
    int k, leg;
    if (platform_check(core, call_name, native_home_legs)) return CORE_ERROR;
    for (k = 0; k < 12; ++k) {
        if (core_check_finite(core, call_name, VR_INITIAL + k)) return CORE_ERROR;
        state[k] = values[VR_INITIAL + k];
    }
    if (fabs(state[4]) > MAX_ABS_PITCH)
        return core_fail(core,
                         "%s: pitch = %.6g rad is out of range; allowed range [-%.4f, %.4f] rad (Euler angles "
                         "are singular at 90 deg)",
                         call_name, state[4], MAX_ABS_PITCH, MAX_ABS_PITCH);
    legs_of(core, state, lengths, rates);
    leg = platform_outside_stroke(values, lengths);
    if (leg >= 0)
        return core_fail(core, "%s: " STROKE_MESSAGE, call_name, leg + 1, leg + 1, lengths[leg], values[VR_L_min],
                         values[VR_L_max], " in the initial state");
    publish(core);
    return CORE_OK;
}

void model_outputs_in_initialization(Core *core) { (void)model_start(core, "get"); }

/* A step is integrated in pieces of at most the nominal step (the integrator's tuning). */
static int pieces_of(double step, double *h) {
    int pieces = (int)ceil(step / NOMINAL_STEP - 1e-9);
    if (pieces < 1) pieces = 1;
    *h = step / pieces;
    return pieces;
}

int model_step(Core *core, const char *call_name, double current, double step) {
    double p[N_PARAMS], forces[6], wrench[6], next[12], lengths[6], rates[6], h, end, *values = core_values(core);
    const double *in[5] = {next, forces, wrench, p, &h};
    double *out[1] = {next};
    char when[64];
    int k, leg, pieces, finite = 1;
    for (k = 0; k < 6; ++k) {
        if (core_check_finite(core, call_name, VR_FORCES + k)) return CORE_ERROR;
        if (core_check_finite(core, call_name, VR_WRENCH + k)) return CORE_ERROR;
        forces[k] = values[VR_FORCES + k];
        wrench[k] = values[VR_WRENCH + k];
    }
    platform_parameters(values, p);
    pieces = pieces_of(step, &h);
    memcpy(next, core_model(core)->state, sizeof next);
    for (k = 0; k < pieces && finite; ++k) { /* a diverged state is reported below, not integrated on */
        int j;
        core_call(core, native_step, in, 5, out, 1);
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
    leg = platform_outside_stroke(values, lengths);
    if (leg >= 0) {
        if (values[VR_STROKE_POLICY] != 0.0) /* the state stays as it was */
            return core_fail(core, "%s: " STROKE_MESSAGE, call_name, leg + 1, leg + 1, lengths[leg], values[VR_L_min],
                             values[VR_L_max], when);
        core_warn(core, STROKE_MESSAGE, leg + 1, leg + 1, lengths[leg], values[VR_L_min], values[VR_L_max], when);
    }
    memcpy(core_model(core)->state, next, sizeof next);
    publish(core);
    return CORE_OK;
}

/* -- directional derivatives --------------------------------------------------------------------- */
int model_directional_derivative(Core *core, const char *call_name, const unsigned *unknowns, size_t n_unknowns,
                                const unsigned *knowns, size_t n_knowns, const double *seed, double *sensitivity) {
    double p[N_PARAMS], forces[6], wrench[6], x[12], next[12], dx[12], dnext[12], dinputs[12] = {0};
    double zero_p[N_PARAMS] = {0}, zero = 0.0, dlengths[6], drates[6], h;
    const double *step_in[5] = {x, forces, wrench, p, &h};
    double *step_out[1] = {next};
    const double *fwd_in[11] = {x, forces, wrench, p, &h, NULL, dx, dinputs, dinputs + 6, zero_p, &zero};
    double *fwd_out[1] = {dnext};
    const double *out_in[6] = {next, p, NULL, NULL, dx, zero_p};
    double *out_out[2] = {dlengths, drates};
    const double *values = core_values(core);
    size_t k;
    int j, piece, pieces;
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
        forces[j] = values[VR_FORCES + j];
        wrench[j] = values[VR_WRENCH + j];
        if (!isfinite(forces[j]) || !isfinite(wrench[j]))
            return core_fail(core, "%s: the inputs must be finite (%s)", call_name,
                             VARIABLES[isfinite(forces[j]) ? VR_WRENCH + j : VR_FORCES + j].name);
    }
    /* The outputs after a step like the last one (its size), from now, with the inputs held over all its
       pieces (their seed the same in each): forward mode through the pieces, the state's sensitivity
       carried from one piece to the next. */
    platform_parameters(values, p);
    pieces = pieces_of(core_last_step(core), &h);
    memcpy(x, core_model(core)->state, sizeof x);
    memset(dx, 0, sizeof dx);
    for (piece = 0; piece < pieces; ++piece) {
        core_call(core, native_step, step_in, 5, step_out, 1);
        core_call(core, fwd1_native_step, fwd_in, 11, fwd_out, 1);
        memcpy(x, next, sizeof x);
        memcpy(dx, dnext, sizeof dx);
    }
    memcpy(next, x, sizeof next);
    core_call(core, fwd1_native_outputs, out_in, 6, out_out, 2);
    for (k = 0; k < n_unknowns; ++k) {
        unsigned vr = unknowns[k];
        sensitivity[k] = vr < VR_LEGS        ? dx[vr - VR_STATE]
                         : vr < VR_LEG_RATES ? dlengths[vr - VR_LEGS]
                                             : drates[vr - VR_LEG_RATES];
    }
    return CORE_OK;
}

