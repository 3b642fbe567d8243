/* The platform's parameters (see platform.h): PlatformParameters.validate and the home-pose check, in C. */
#include <math.h>
#include <string.h>

#include "platform.h"

void platform_parameters(const double *values, double *p) {
    int k;
    memcpy(p, DEFAULT_PARAMS, sizeof DEFAULT_PARAMS);
    for (k = 0; k < N_VARIABLES; ++k)
        if (VARIABLES[k].parameter_index >= 0) p[VARIABLES[k].parameter_index] = values[k];
}

int platform_outside_stroke(const double *values, const double *lengths) {
    int k;
    for (k = 0; k < 6; ++k)
        if (!(values[VR_L_min] <= lengths[k] && lengths[k] <= values[VR_L_max])) return k;
    return -1;
}

/* The relations between parameters that only the plant has (its masses and inertias). */
static int check_bodies(Core *core, const char *call_name) {
#ifdef VR_I_platform_xx
    const double *x = core_values(core);
    const char *inertia_names[3] = {"I_platform_xx", "I_platform_yy", "I_platform_zz"};
    double inertia[3], others;
    char text[32], other[32];
    int k;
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
#else
    (void)core, (void)call_name;
#endif
    return CORE_OK;
}

int platform_check(Core *core, const char *call_name, ModelFunction home_legs) {
    const double *x = core_values(core);
    double p[N_PARAMS], legs[18];
    char text[32], other[32];
    const double *in[1] = {p};
    double *out[1] = {legs};
    int k;
    for (k = 0; k < N_VARIABLES; ++k)
        if (VARIABLES[k].parameter_index >= 0 && VARIABLES[k].type == TYPE_REAL && core_check_range(core, call_name, k))
            return CORE_ERROR;
    if (!(x[VR_L_min] < x[VR_L_max]))
        return core_fail(core, "%s: L_max = %s m must be greater than L_min = %s m", call_name,
                         python_float(x[VR_L_max], text), python_float(x[VR_L_min], other));
    if (check_bodies(core, call_name)) return CORE_ERROR;
    if (home_legs == NULL) return CORE_OK;
    platform_parameters(x, p);
    core_call(core, home_legs, in, 1, out, 1);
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
