/* The native trajectory (model.h): the reference pose and rate of the paper's trajectories, in C.
 *
 * Each trajectory is CasADi's generated C (trajectory_functions.c, from the same expressions as
 * stewart_fmu.trajectories); the outputs at a communication point are the reference there.
 */
#include <stdio.h>
#include <string.h>

#include "trajectory_functions.h"
#include "model.h"

const ModelWork MODEL_WORK[] = {REFERENCE_WORK, NULL};
static const ModelFunction REFERENCES[N_TRAJECTORIES] = {REFERENCE_FUNCTIONS}; /* by trajectory number - 1 */

static void publish(Core *core, double time) {
    double *values = core_values(core), pose[6], rate[6];
    const ModelState *state = core_model(core);
    const double *in[2] = {&time, &state->scale};
    double *out[2] = {pose, rate};
    int k;
    core_call(core, REFERENCES[state->number - 1], in, 2, out, 2);
    for (k = 0; k < 6; ++k) {
        values[VR_POSE + k] = pose[k];
        values[VR_RATE + k] = rate[k];
    }
}

/* The trajectory chosen by number, else by name, its amplitudes scaled (the Python adapter's checks). */
int model_start(Core *core, const char *call_name) {
    const double *values = core_values(core);
    ModelState *state = core_model(core);
    double scale = values[VR_SCALE];
    int number = (int)values[VR_NUMBER], k;
    if (core_check_finite(core, call_name, VR_SCALE)) return CORE_ERROR;
    if (!(0.0 <= scale && scale <= 2.0))
        return core_fail(core, "%s: amplitude_scale = %g is out of range; allowed range [0, 2]", call_name, scale);
    if (number < 0 || number > N_TRAJECTORIES)
        return core_fail(core, "%s: trajectory_number = %d is out of range; allowed range [0, %d]", call_name, number,
                         N_TRAJECTORIES);
    if (number == 0) {
        const char *name = core_string(core, VR_NAME);
        for (k = 0; k < N_TRAJECTORIES && number == 0; ++k)
            if (strcmp(name, TRAJECTORY_NAMES[k]) == 0) number = k + 1;
        if (number == 0)
            return core_fail(core, "%s: trajectory = '%s' is unknown; allowed: " TRAJECTORY_LIST, call_name, name);
    }
    state->number = number, state->scale = scale;
    publish(core, core_start_time(core));
    return CORE_OK;
}

void model_outputs_in_initialization(Core *core) { (void)model_start(core, "get"); }

int model_step(Core *core, const char *call_name, double current, double step) {
    (void)call_name;
    publish(core, current + step);
    return CORE_OK;
}
