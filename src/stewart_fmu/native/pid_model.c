/* The native PID (model.h): stewart_fmu.control.pid.Pid, in C, with its checks and messages.
 *
 * Reference pose -> inverse kinematics (CasADi's generated C, pid_functions.c) -> reference leg
 * lengths; with e = L_ref - L: F = kp e + ki int(e) dt + kd (L_ref' - L'), L_ref' the reference
 * lengths' change over the last sample; with saturate, clipped to [-F_limit, F_limit] and the
 * integrator held while a loop is pushed further into its limit. The same operations in the
 * same order as the Python core, so that the forces agree to rounding.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "pid_functions.h"
#include "platform.h"

const ModelWork MODEL_WORK[] = {native_leg_lengths_work, native_home_legs_work, NULL};

/* The gains (PidSettings) in their ranges, then the geometry (PlatformParameters, the platform model). */
static int check_parameters(Core *core, const char *call_name) {
    const int settings[] = {VR_kp, VR_ki, VR_kd, VR_F_limit};
    if (core_check_ranges(core, call_name, settings, sizeof settings / sizeof *settings)) return CORE_ERROR;
    return platform_check(core, call_name, native_home_legs);
}

int model_start(Core *core, const char *call_name) {
    if (check_parameters(core, call_name)) return CORE_ERROR;
    memset(core_model(core), 0, sizeof(ModelState)); /* the integrators start at zero */
    return CORE_OK;
}

void model_outputs_in_initialization(Core *core) { (void)core; /* the forces are their starts until a step */ }

int model_parameters_changed(Core *core, const char *call_name) { return check_parameters(core, call_name); }

/* The first of n values from `first` outside [low, high] (unit): an error naming it. */
static int check_within(Core *core, const char *call_name, int first, double low, double high, const char *unit) {
    const double *values = core_values(core);
    int k;
    for (k = 0; k < 6; ++k)
        if (values[first + k] < low || values[first + k] > high)
            return core_fail(core, "%s: %s = %g %s is out of range; allowed range [%g, %g] %s", call_name,
                             VARIABLES[first + k].name, values[first + k], unit, low, high, unit);
    return CORE_OK;
}

static double sign(double x) { return x > 0 ? 1.0 : x < 0 ? -1.0 : 0.0; }

int model_step(Core *core, const char *call_name, double current, double dt) {
    double *values = core_values(core), p[N_PARAMS], pose[6], reference[6], integral[6], force[6];
    const double *in[2] = {pose, p};
    double *out[1] = {reference};
    ModelState *state = core_model(core);
    const int inputs[3] = {VR_REFERENCE, VR_LEGS, VR_LEG_RATES};
    int k, leg;
    (void)current;
    for (k = 0; k < 18; ++k) /* the reference pose, the leg lengths, their rates */
        if (core_check_finite(core, call_name, inputs[k / 6] + k % 6)) return CORE_ERROR;
    if (check_within(core, call_name, VR_LEGS, 0.0, MEASUREMENT_MARGIN * values[VR_L_max], "m") ||
        check_within(core, call_name, VR_LEG_RATES, -MAX_LEG_RATE, MAX_LEG_RATE, "m/s"))
        return CORE_ERROR;
    for (k = 0; k < 6; ++k) pose[k] = values[VR_REFERENCE + k];
    if (fabs(pose[4]) > MAX_ABS_PITCH)
        return core_fail(core,
                         "%s: pitch = %.6g rad is out of range; allowed range [-%.4f, %.4f] rad (Euler angles "
                         "are singular at 90 deg)",
                         call_name, pose[4], MAX_ABS_PITCH, MAX_ABS_PITCH);
    platform_parameters(values, p);
    core_call(core, native_leg_lengths, in, 2, out, 1);
    leg = platform_outside_stroke(values, reference);
    if (leg >= 0) {
        char when[160];
        snprintf(when, sizeof when, " at pose q = [%.4g %.4g %.4g %.4g %.4g %.4g]", pose[0], pose[1], pose[2], pose[3],
                 pose[4], pose[5]);
        return core_fail(core, "%s: " STROKE_MESSAGE, call_name, leg + 1, leg + 1, reference[leg], values[VR_L_min],
                         values[VR_L_max], when);
    }
    for (k = 0; k < 6; ++k) {
        double error = reference[k] - values[VR_LEGS + k];
        double reference_rate = state->have_previous ? (reference[k] - state->previous_reference[k]) / dt : 0.0;
        integral[k] = state->integral[k] + error * dt;
        force[k] = values[VR_kp] * error + values[VR_ki] * integral[k] +
                   values[VR_kd] * (reference_rate - values[VR_LEG_RATES + k]);
        if (values[VR_saturate] != 0.0) {
            double limit = values[VR_F_limit];
            double clipped = force[k] < -limit ? -limit : force[k] > limit ? limit : force[k];
            /* Conditional integration: hold the integrator of a loop pushed further into its limit. */
            if (clipped != force[k] && sign(error) == sign(force[k])) integral[k] = state->integral[k];
            force[k] = clipped;
        }
    }
    memcpy(state->previous_reference, reference, sizeof reference); /* (as the Python core: before the check) */
    state->have_previous = 1;
    for (k = 0; k < 6; ++k)
        if (!isfinite(force[k])) { /* gains and step at the top of their ranges can still overflow */
            char text[32];
            return core_fail(core, "%s: F%d = %s is not finite: the gains and the step %g s overflow it", call_name,
                             k + 1, python_float(force[k], text), dt);
        }
    memcpy(state->integral, integral, sizeof integral);
    for (k = 0; k < 6; ++k) values[VR_FORCES + k] = force[k];
    return CORE_OK;
}
