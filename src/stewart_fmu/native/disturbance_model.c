/* The native disturbance (model.h): stewart_fmu.signals.disturbance.WrenchDisturbance, in C.
 *
 * An external wrench: none, a step, a sine, or white noise (numpy's, noise.h) through a
 * first-order low-pass filter, each axis scaled by its amplitude; zero before start_time. The
 * same operations in the same order as the Python core, so that the wrench agrees bit for bit.
 */
#include <math.h>
#include <string.h>

#include "model.h"

#define PI 3.14159265358979323846 /* (math.pi; M_PI is not C99) */

enum { PROFILE_NONE, PROFILE_STEP, PROFILE_SINE, PROFILE_RANDOM };

const ModelWork MODEL_WORK[] = {NULL};

static const int SETTINGS[] = {VR_profile,     VR_amplitude_Fx, VR_amplitude_Fy, VR_amplitude_Fz, VR_amplitude_Mx,
                               VR_amplitude_My, VR_amplitude_Mz, VR_start_time,   VR_frequency,    VR_seed};

/* The wrench at `time` (s): the random profile's is its filter's present value. */
static void publish(Core *core, double time) {
    double *values = core_values(core);
    const double *filtered = core_model(core)->filtered;
    int profile = (int)values[VR_profile], k;
    for (k = 0; k < 6; ++k) {
        double amplitude = values[VR_AMPLITUDES + k], wrench = 0.0;
        if (profile != PROFILE_NONE && time >= values[VR_start_time]) {
            if (profile == PROFILE_STEP)
                wrench = amplitude;
            else if (profile == PROFILE_SINE)
                wrench = amplitude * sin(2 * PI * values[VR_frequency] * (time - values[VR_start_time]));
            else
                wrench = amplitude * filtered[k];
        }
        values[VR_WRENCH + k] = wrench;
    }
}

int model_start(Core *core, const char *call_name) {
    ModelState *state = core_model(core);
    if (core_check_ranges(core, call_name, SETTINGS, sizeof SETTINGS / sizeof *SETTINGS)) return CORE_ERROR;
    noise_seed(&state->generator, (uint32_t)core_values(core)[VR_seed]);
    memset(state->filtered, 0, sizeof state->filtered);
    publish(core, core_start_time(core));
    return CORE_OK;
}

void model_outputs_in_initialization(Core *core) { (void)model_start(core, "get"); }

int model_step(Core *core, const char *call_name, double current, double step) {
    const double *values = core_values(core);
    ModelState *state = core_model(core);
    double end = current + step;
    int k;
    (void)call_name;
    if ((int)values[VR_profile] == PROFILE_RANDOM && end >= values[VR_start_time]) {
        double decay = exp(-2 * PI * values[VR_frequency] * step), gain = sqrt(1 - pow(decay, 2.0));
        for (k = 0; k < 6; ++k) state->filtered[k] = decay * state->filtered[k] + gain * noise_standard_normal(&state->generator);
    }
    publish(core, end);
    return CORE_OK;
}
