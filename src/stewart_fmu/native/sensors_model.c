/* The native sensors (model.h): stewart_fmu.signals.sensors.Sensors, in C.
 *
 * Each of the plant's 24 outputs gets white noise of its group's deviation (numpy's, noise.h,
 * drawn in channel order for the noisy channels only); the leg lengths are rounded to the
 * encoder's resolution (half to even, as numpy.round); with leg_rates_from_lengths the leg rates
 * are the difference of the measured lengths over the step; the result is delayed by whole
 * samples, the first measurement repeated until the delay has filled.
 */
#include <math.h>
#include <string.h>

#include "model.h"

const ModelWork MODEL_WORK[] = {NULL};

static const int SETTINGS[] = {VR_noise_position, VR_noise_angle, VR_noise_velocity, VR_noise_angular_rate,
                               VR_noise_leg,      VR_noise_leg_rate, VR_leg_resolution, VR_delay_samples, VR_seed};

/* The noise's deviation on channel k: its group's (three channels each, six for the legs). */
static double deviation(const double *values, int k) {
    static const int GROUPS[6] = {VR_noise_position, VR_noise_angle,    VR_noise_velocity,
                                  VR_noise_angular_rate, VR_noise_leg, VR_noise_leg_rate};
    return values[GROUPS[k < 12 ? k / 3 : 4 + (k - 12) / 6]];
}

int model_start(Core *core, const char *call_name) {
    ModelState *state = core_model(core);
    if (core_check_ranges(core, call_name, SETTINGS, sizeof SETTINGS / sizeof *SETTINGS)) return CORE_ERROR;
    noise_seed(&state->generator, (uint32_t)core_values(core)[VR_seed]);
    state->have_previous = state->filled = state->newest = 0;
    return CORE_OK;
}

/* In initialization mode the outputs are the inputs, without noise. */
void model_outputs_in_initialization(Core *core) {
    double *values = core_values(core);
    int k;
    for (k = 0; k < N_CHANNELS; ++k) values[VR_MEASURED + k] = values[VR_TRUE + k];
}

int model_step(Core *core, const char *call_name, double current, double dt) {
    double *values = core_values(core), measured[N_CHANNELS], resolution = values[VR_leg_resolution];
    ModelState *state = core_model(core);
    int k, delay = (int)values[VR_delay_samples], slots = delay + 1;
    (void)current;
    for (k = 0; k < N_CHANNELS; ++k) {
        if (core_check_finite(core, call_name, VR_TRUE + k)) return CORE_ERROR;
        measured[k] = values[VR_TRUE + k];
    }
    for (k = 0; k < N_CHANNELS; ++k) /* (no draw at all without noise: exact pass-through) */
        if (deviation(values, k) > 0) measured[k] += deviation(values, k) * noise_standard_normal(&state->generator);
    if (resolution > 0)
        for (k = 0; k < 6; ++k) { /* (a length whose count of steps overflows is coarser than the resolution: kept) */
            double count = measured[12 + k] / resolution;
            if (isfinite(count)) measured[12 + k] = nearbyint(count) * resolution;
        }
    if (values[VR_leg_rates_from_lengths] != 0.0) {
        if (state->have_previous)
            for (k = 0; k < 6; ++k) {
                measured[18 + k] = (measured[12 + k] - state->previous_lengths[k]) / dt;
                if (!isfinite(measured[18 + k])) {
                    char before[32], after[32], step[32];
                    return core_fail(core,
                                     "%s: dL%d from the lengths is not finite: L%d went from %s m to %s m in %s s; "
                                     "allowed: lengths whose change over the step is finite",
                                     call_name, k + 1, k + 1, python_float(state->previous_lengths[k], before),
                                     python_float(measured[12 + k], after), python_float(dt, step));
                }
            }
        memcpy(state->previous_lengths, measured + 12, sizeof state->previous_lengths);
        state->have_previous = 1;
    }
    if (!state->filled) { /* the first measurement stands in for the ones before it */
        for (k = 0; k < slots; ++k) memcpy(state->queue[k], measured, sizeof measured);
        state->filled = 1;
    } else { /* the oldest gives way to the newest */
        state->newest = (state->newest + 1) % slots;
        memcpy(state->queue[state->newest], measured, sizeof measured);
    }
    for (k = 0; k < N_CHANNELS; ++k) values[VR_MEASURED + k] = state->queue[(state->newest + 1) % slots][k];
    return CORE_OK;
}
