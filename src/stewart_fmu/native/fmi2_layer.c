/* A native FMU's FMI 2.0 co-simulation layer: each call translated to the core (core.h). */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "core.h"

typedef struct {
    fmi2CallbackFunctions callbacks;
    char *name;
    Core *core;
} Instance;

#define CORE(c) (((Instance *)(c))->core)

/* FMI 2.0's co-simulation state machine (the Reference FMUs' masks): the phases each call may come in. */
enum {
    READABLE = PHASE_INITIALIZATION | PHASE_STEPPING | PHASE_TERMINATED,
    SETTABLE = PHASE_INSTANTIATED | PHASE_INITIALIZATION | PHASE_STEPPING,
};
#define ALLOW(c, call, phases)                                                                                      \
    do {                                                                                                             \
        if ((c) == NULL || core_allowed(CORE(c), call, phases)) return fmi2Error;                                   \
    } while (0)

static void forward(void *environment, int status, const char *category, const char *text) {
    Instance *m = environment;
    if (m->callbacks.logger != NULL)
        m->callbacks.logger(m->callbacks.componentEnvironment, m->name, (fmi2Status)status, category, "%s", text);
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions *callbacks, fmi2Boolean visible, fmi2Boolean logging) {
    Instance *m;
    (void)resources, (void)visible;
    if (callbacks == NULL || name == NULL) return NULL;
    if (type != fmi2CoSimulation || guid == NULL || strcmp(guid, MODEL_GUID) != 0) {
        if (callbacks->logger != NULL)
            callbacks->logger(callbacks->componentEnvironment, name, fmi2Error, "logStatusError",
                              "fmi2Instantiate: this is a co-simulation FMU with GUID %s (got %s)", MODEL_GUID,
                              guid != NULL ? guid : "none");
        return NULL;
    }
    m = calloc(1, sizeof *m);
    if (m == NULL) return NULL;
    m->callbacks = *callbacks;
    m->name = malloc(strlen(name) + 1);
    if (m->name != NULL) strcpy(m->name, name);
    m->core = core_new(forward, m, logging);
    if (m->name == NULL || m->core == NULL) {
        free(m->name), free(m);
        return NULL;
    }
    return m;
}

void fmi2FreeInstance(fmi2Component c) {
    Instance *m = c;
    if (m == NULL) return;
    core_free(m->core);
    free(m->name), free(m);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String categories[]) {
    (void)n, (void)categories;
    ALLOW(c, "fmi2SetDebugLogging", PHASE_ANY);
    core_set_logging(CORE(c), on);
    return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean has_tolerance, fmi2Real tolerance, fmi2Real start,
                               fmi2Boolean has_stop, fmi2Real stop) {
    (void)has_tolerance, (void)tolerance;
    ALLOW(c, "fmi2SetupExperiment", PHASE_INSTANTIATED);
    return (fmi2Status)core_setup(CORE(c), "fmi2SetupExperiment", start, has_stop, stop);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    ALLOW(c, "fmi2EnterInitializationMode", PHASE_INSTANTIATED);
    return (fmi2Status)core_enter_initialization(CORE(c), "fmi2EnterInitializationMode");
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    ALLOW(c, "fmi2ExitInitializationMode", PHASE_INITIALIZATION);
    return (fmi2Status)core_exit_initialization(CORE(c), "fmi2ExitInitializationMode");
}

fmi2Status fmi2Terminate(fmi2Component c) {
    ALLOW(c, "fmi2Terminate", PHASE_STEPPING);
    core_terminate(CORE(c));
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    ALLOW(c, "fmi2Reset", PHASE_ANY);
    core_reset(CORE(c));
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real value[]) {
    ALLOW(c, "fmi2GetReal", READABLE);
    return (fmi2Status)core_get_real(CORE(c), "fmi2GetReal", vr, n, value);
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real value[]) {
    ALLOW(c, "fmi2SetReal", SETTABLE);
    return (fmi2Status)core_set_real(CORE(c), "fmi2SetReal", vr, n, value);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean value[]) {
    ALLOW(c, "fmi2GetBoolean", READABLE);
    return (fmi2Status)core_get_boolean(CORE(c), "fmi2GetBoolean", vr, n, value); /* fmi2Boolean is an int */
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean value[]) {
    ALLOW(c, "fmi2SetBoolean", SETTABLE);
    return (fmi2Status)core_set_boolean(CORE(c), "fmi2SetBoolean", vr, n, value);
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer value[]) {
    ALLOW(c, "fmi2GetInteger", READABLE);
    return (fmi2Status)core_get_integer(CORE(c), "fmi2GetInteger", vr, n, value);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer value[]) {
    ALLOW(c, "fmi2SetInteger", SETTABLE);
    return (fmi2Status)core_set_integer(CORE(c), "fmi2SetInteger", vr, n, value);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String value[]) {
    ALLOW(c, "fmi2GetString", READABLE);
    return (fmi2Status)core_get_string(CORE(c), "fmi2GetString", vr, n, value);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String value[]) {
    ALLOW(c, "fmi2SetString", SETTABLE);
    return (fmi2Status)core_set_string(CORE(c), "fmi2SetString", vr, n, value);
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real current, fmi2Real step, fmi2Boolean no_prior) {
    (void)no_prior;
    ALLOW(c, "fmi2DoStep", PHASE_STEPPING);
    return (fmi2Status)core_do_step(CORE(c), "fmi2DoStep", current, step);
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    return (fmi2Status)core_fail(CORE(c), "fmi2CancelStep: steps are not asynchronous");
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr, (void)n, (void)order, (void)value;
    return (fmi2Status)core_fail(CORE(c), "fmi2SetRealInputDerivatives: the FMU holds its inputs over a step");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr, (void)n, (void)order, (void)value;
    return (fmi2Status)core_fail(CORE(c), "fmi2GetRealOutputDerivatives: not provided (maxOutputDerivativeOrder 0)");
}

/* FMI 2.0 names the unknowns first (z, their references vUnknown_ref) and the knowns second. */
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference unknowns[], size_t n_unknowns,
                                        const fmi2ValueReference knowns[], size_t n_knowns, const fmi2Real seed[],
                                        fmi2Real sensitivity[]) {
    ALLOW(c, "fmi2GetDirectionalDerivative", READABLE);
    return (fmi2Status)core_directional_derivative(CORE(c), "fmi2GetDirectionalDerivative", unknowns, n_unknowns,
                                                   knowns, n_knowns, seed, sensitivity);
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)s, (void)value;
    return (fmi2Status)core_fail(CORE(c), "fmi2GetStatus: steps are not asynchronous; there is no status to ask for");
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    ALLOW(c, "fmi2GetRealStatus", PHASE_STEPPING | PHASE_TERMINATED);
    if (s != fmi2LastSuccessfulTime) return (fmi2Status)core_fail(CORE(c), "fmi2GetRealStatus: only fmi2LastSuccessfulTime");
    *value = core_time(CORE(c));
    return fmi2OK;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s, (void)value;
    return (fmi2Status)core_fail(CORE(c), "fmi2GetIntegerStatus: no Integer status");
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    (void)s, (void)value;
    return (fmi2Status)core_fail(CORE(c), "fmi2GetBooleanStatus: no Boolean status");
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)s, (void)value;
    return (fmi2Status)core_fail(CORE(c), "fmi2GetStringStatus: no String status");
}

/* -- FMU state (the core's blocks) -------------------------------------------------------------- */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) {
    ALLOW(c, "fmi2GetFMUstate", PHASE_ANY);
    return (fmi2Status)core_get_state(CORE(c), "fmi2GetFMUstate", state);
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    ALLOW(c, "fmi2SetFMUstate", PHASE_ANY);
    return (fmi2Status)core_set_state(CORE(c), "fmi2SetFMUstate", state);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) {
    ALLOW(c, "fmi2FreeFMUstate", PHASE_ANY);
    core_free_state(CORE(c), state);
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size) {
    ALLOW(c, "fmi2SerializedFMUstateSize", PHASE_ANY);
    return (fmi2Status)core_state_size(CORE(c), "fmi2SerializedFMUstateSize", state, size);
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size) {
    ALLOW(c, "fmi2SerializeFMUstate", PHASE_ANY);
    return (fmi2Status)core_serialize_state(CORE(c), "fmi2SerializeFMUstate", state, (unsigned char *)bytes, size);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate *state) {
    ALLOW(c, "fmi2DeSerializeFMUstate", PHASE_ANY);
    return (fmi2Status)core_deserialize_state(CORE(c), "fmi2DeSerializeFMUstate", (const unsigned char *)bytes, size,
                                           state);
}
