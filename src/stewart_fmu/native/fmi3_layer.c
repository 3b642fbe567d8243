/* A native FMU's FMI 3.0 co-simulation layer: each call translated to the core (core.h).
 *
 * Co-simulation without event mode; Float64, Boolean, Int32 and String variables. Every other
 * function of the standard is there, and answers fmi3Error with a message saying why.
 */
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "core.h"

typedef struct {
    fmi3InstanceEnvironment environment;
    fmi3LogMessageCallback log;
    Core *core;
} Instance;

#define CORE(i) (((Instance *)(i))->core)
#define REFUSE(i, what) return (fmi3Status)core_fail(CORE(i), "%s: %s", __func__, what)
#define NOT_HERE(i) REFUSE(i, "not provided by this co-simulation FMU")
/* FMI 3.0's state machine for these calls (the Reference FMUs' masks; gets and sets come in any phase). */
#define ALLOW(i, call, phases)                                                                                      \
    do {                                                                                                             \
        if ((i) == NULL || core_allowed(CORE(i), call, phases)) return fmi3Error;                                   \
    } while (0)

static void forward(void *environment, int status, const char *category, const char *text) {
    Instance *m = environment;
    if (m->log != NULL) m->log(m->environment, (fmi3Status)status, category, text);
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean on, size_t n, const fmi3String categories[]) {
    (void)n, (void)categories;
    core_set_logging(CORE(instance), on);
    return fmi3OK;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String resources, fmi3Boolean visible,
                                         fmi3Boolean logging, fmi3Boolean event_mode, fmi3Boolean early_return,
                                         const fmi3ValueReference required[], size_t n_required,
                                         fmi3InstanceEnvironment environment, fmi3LogMessageCallback log,
                                         fmi3IntermediateUpdateCallback intermediate) {
    Instance *m;
    (void)name, (void)resources, (void)visible, (void)early_return, (void)required, (void)n_required,
        (void)intermediate;
    if (token == NULL || strcmp(token, MODEL_GUID) != 0 || event_mode) {
        if (log != NULL)
            log(environment, fmi3Error, "logStatusError",
                event_mode ? "fmi3InstantiateCoSimulation: this FMU has no event mode (hasEventMode=false)"
                           : "fmi3InstantiateCoSimulation: the instantiation token is not this FMU's");
        return NULL;
    }
    m = calloc(1, sizeof *m);
    if (m == NULL) return NULL;
    m->environment = environment, m->log = log;
    m->core = core_new(forward, m, logging);
    if (m->core == NULL) {
        free(m);
        return NULL;
    }
    return m;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String name, fmi3String token, fmi3String resources, fmi3Boolean visible,
                                          fmi3Boolean logging, fmi3InstanceEnvironment environment,
                                          fmi3LogMessageCallback log) {
    (void)name, (void)token, (void)resources, (void)visible, (void)logging;
    if (log != NULL) log(environment, fmi3Error, "logStatusError", "a co-simulation FMU only: no model exchange");
    return NULL;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String name, fmi3String token, fmi3String resources,
                                               fmi3Boolean visible, fmi3Boolean logging,
                                               fmi3InstanceEnvironment environment, fmi3LogMessageCallback log,
                                               fmi3ClockUpdateCallback clock, fmi3LockPreemptionCallback lock,
                                               fmi3UnlockPreemptionCallback unlock) {
    (void)name, (void)token, (void)resources, (void)visible, (void)logging, (void)clock, (void)lock, (void)unlock;
    if (log != NULL) log(environment, fmi3Error, "logStatusError", "a co-simulation FMU only: no scheduled execution");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) {
    if (instance == NULL) return;
    core_free(CORE(instance));
    free(instance);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean tolerance_defined, fmi3Float64 tolerance,
                                       fmi3Float64 start, fmi3Boolean stop_defined, fmi3Float64 stop) {
    (void)tolerance_defined, (void)tolerance;
    ALLOW(instance, "fmi3EnterInitializationMode", PHASE_INSTANTIATED);
    if (core_setup(CORE(instance), "fmi3EnterInitializationMode", start, stop_defined, stop)) return fmi3Error;
    return (fmi3Status)core_enter_initialization(CORE(instance), "fmi3EnterInitializationMode");
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    ALLOW(instance, "fmi3ExitInitializationMode", PHASE_INITIALIZATION);
    return (fmi3Status)core_exit_initialization(CORE(instance), "fmi3ExitInitializationMode");
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) { REFUSE(instance, "this FMU has no event mode"); }

fmi3Status fmi3Terminate(fmi3Instance instance) {
    ALLOW(instance, "fmi3Terminate", PHASE_STEPPING);
    core_terminate(CORE(instance));
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    ALLOW(instance, "fmi3Reset", PHASE_ANY);
    core_reset(CORE(instance));
    return fmi3OK;
}

#define TIME_REFERENCE N_VARIABLES /* the independent variable, after the FMU's own */

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, fmi3Float64 values[],
                          size_t n_values) {
    size_t k;
    ALLOW(instance, "fmi3GetFloat64", PHASE_ANY);
    if (n_values != n) REFUSE(instance, "the variables are scalars: nValues must be nValueReferences");
    for (k = 0; k < n; ++k)
        if (vr[k] == TIME_REFERENCE) {
            values[k] = core_time(CORE(instance));
        } else if (core_get_real(CORE(instance), "fmi3GetFloat64", &vr[k], 1, &values[k])) {
            return fmi3Error;
        }
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, const fmi3Float64 values[],
                          size_t n_values) {
    ALLOW(instance, "fmi3SetFloat64", PHASE_ANY);
    if (n_values != n) REFUSE(instance, "the variables are scalars: nValues must be nValueReferences");
    return (fmi3Status)core_set_real(CORE(instance), "fmi3SetFloat64", vr, n, values);
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, fmi3Boolean values[],
                          size_t n_values) {
    size_t k;
    for (k = 0; k < n; ++k) {
        int value;
        if (n_values != n || core_get_boolean(CORE(instance), "fmi3GetBoolean", &vr[k], 1, &value)) return fmi3Error;
        values[k] = value != 0;
    }
    return fmi3OK;
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, const fmi3Boolean values[],
                          size_t n_values) {
    size_t k;
    if (n_values != n) REFUSE(instance, "the variables are scalars: nValues must be nValueReferences");
    for (k = 0; k < n; ++k) /* all checked before any is set */
        if (core_check_reference(CORE(instance), "fmi3SetBoolean", vr[k], TYPE_BOOLEAN)) return fmi3Error;
    for (k = 0; k < n; ++k) {
        int value = values[k] ? 1 : 0;
        if (core_set_boolean(CORE(instance), "fmi3SetBoolean", &vr[k], 1, &value)) return fmi3Error;
    }
    return fmi3OK;
}

/* Int32 and String: the core's Integers (an fmi3Int32 is an int) and Strings. */
fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, fmi3Int32 values[],
                        size_t n_values) {
    ALLOW(instance, "fmi3GetInt32", PHASE_ANY);
    if (n_values != n) REFUSE(instance, "the variables are scalars: nValues must be nValueReferences");
    return (fmi3Status)core_get_integer(CORE(instance), "fmi3GetInt32", vr, n, values);
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, const fmi3Int32 values[],
                        size_t n_values) {
    ALLOW(instance, "fmi3SetInt32", PHASE_ANY);
    if (n_values != n) REFUSE(instance, "the variables are scalars: nValues must be nValueReferences");
    return (fmi3Status)core_set_integer(CORE(instance), "fmi3SetInt32", vr, n, values);
}

fmi3Status fmi3GetString(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, fmi3String values[],
                         size_t n_values) {
    ALLOW(instance, "fmi3GetString", PHASE_ANY);
    if (n_values != n) REFUSE(instance, "the variables are scalars: nValues must be nValueReferences");
    return (fmi3Status)core_get_string(CORE(instance), "fmi3GetString", vr, n, values);
}

fmi3Status fmi3SetString(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, const fmi3String values[],
                         size_t n_values) {
    ALLOW(instance, "fmi3SetString", PHASE_ANY);
    if (n_values != n) REFUSE(instance, "the variables are scalars: nValues must be nValueReferences");
    return (fmi3Status)core_set_string(CORE(instance), "fmi3SetString", vr, n, values);
}

/* Types the FMU has none of: a reference is an error naming what the variable is. */
#define NONE_OF(kind, type_code, ...)                                                                         \
    fmi3Status fmi3##kind(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, __VA_ARGS__) {       \
        return n == 0 ? fmi3OK : (fmi3Status)core_check_reference(CORE(instance), "fmi3" #kind, vr[0], type_code); \
    }
NONE_OF(GetFloat32, TYPE_FLOAT32, fmi3Float32 values[], size_t n_values)
NONE_OF(GetInt8, TYPE_INTEGER, fmi3Int8 values[], size_t n_values)
NONE_OF(GetUInt8, TYPE_INTEGER, fmi3UInt8 values[], size_t n_values)
NONE_OF(GetInt16, TYPE_INTEGER, fmi3Int16 values[], size_t n_values)
NONE_OF(GetUInt16, TYPE_INTEGER, fmi3UInt16 values[], size_t n_values)
NONE_OF(GetUInt32, TYPE_INTEGER, fmi3UInt32 values[], size_t n_values)
NONE_OF(GetInt64, TYPE_INTEGER, fmi3Int64 values[], size_t n_values)
NONE_OF(GetUInt64, TYPE_INTEGER, fmi3UInt64 values[], size_t n_values)
NONE_OF(GetBinary, TYPE_STRING, size_t sizes[], fmi3Binary values[], size_t n_values)
NONE_OF(GetClock, TYPE_INTEGER, fmi3Clock values[])
NONE_OF(SetFloat32, TYPE_FLOAT32, const fmi3Float32 values[], size_t n_values)
NONE_OF(SetInt8, TYPE_INTEGER, const fmi3Int8 values[], size_t n_values)
NONE_OF(SetUInt8, TYPE_INTEGER, const fmi3UInt8 values[], size_t n_values)
NONE_OF(SetInt16, TYPE_INTEGER, const fmi3Int16 values[], size_t n_values)
NONE_OF(SetUInt16, TYPE_INTEGER, const fmi3UInt16 values[], size_t n_values)
NONE_OF(SetUInt32, TYPE_INTEGER, const fmi3UInt32 values[], size_t n_values)
NONE_OF(SetInt64, TYPE_INTEGER, const fmi3Int64 values[], size_t n_values)
NONE_OF(SetUInt64, TYPE_INTEGER, const fmi3UInt64 values[], size_t n_values)
NONE_OF(SetBinary, TYPE_STRING, const size_t sizes[], const fmi3Binary values[], size_t n_values)
NONE_OF(SetClock, TYPE_INTEGER, const fmi3Clock values[])

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference vr, size_t *n) {
    (void)vr, (void)n;
    NOT_HERE(instance);
}
fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent, size_t element[],
                                       fmi3ValueReference independents[], size_t independent_elements[],
                                       fmi3DependencyKind kinds[], size_t n) {
    (void)dependent, (void)element, (void)independents, (void)independent_elements, (void)kinds, (void)n;
    NOT_HERE(instance);
}

/* -- FMU state (the core's blocks) -------------------------------------------------------------- */
fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *state) {
    return (fmi3Status)core_get_state(CORE(instance), "fmi3GetFMUState", state);
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState state) {
    return (fmi3Status)core_set_state(CORE(instance), "fmi3SetFMUState", state);
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *state) {
    ALLOW(instance, "fmi3FreeFMUState", PHASE_ANY);
    core_free_state(CORE(instance), state);
    return fmi3OK;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState state, size_t *size) {
    return (fmi3Status)core_state_size(CORE(instance), "fmi3SerializedFMUStateSize", state, size);
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState state, fmi3Byte bytes[], size_t size) {
    return (fmi3Status)core_serialize_state(CORE(instance), "fmi3SerializeFMUState", state, (unsigned char *)bytes, size);
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte bytes[], size_t size, fmi3FMUState *state) {
    return (fmi3Status)core_deserialize_state(CORE(instance), "fmi3DeserializeFMUState", (const unsigned char *)bytes, size,
                                           state);
}

/* -- what a co-simulation FMU without events, clocks or derivatives does not do -------------------- */
fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t n_unknowns,
                                        const fmi3ValueReference knowns[], size_t n_knowns, const fmi3Float64 seed[],
                                        size_t n_seed, fmi3Float64 sensitivity[], size_t n_sensitivity) {
    ALLOW(instance, "fmi3GetDirectionalDerivative", PHASE_INITIALIZATION | PHASE_STEPPING | PHASE_TERMINATED);
    if (n_seed != n_knowns || n_sensitivity != n_unknowns)
        REFUSE(instance, "the variables are scalars: nSeed must be nKnowns, nSensitivity nUnknowns");
    return (fmi3Status)core_directional_derivative(CORE(instance), "fmi3GetDirectionalDerivative", unknowns,
                                                   n_unknowns, knowns, n_knowns, seed, sensitivity);
}
fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t n_unknowns,
                                    const fmi3ValueReference knowns[], size_t n_knowns, const fmi3Float64 seed[],
                                    size_t n_seed, fmi3Float64 sensitivity[], size_t n_sensitivity) {
    (void)unknowns, (void)n_unknowns, (void)knowns, (void)n_knowns, (void)seed, (void)n_seed, (void)sensitivity,
        (void)n_sensitivity;
    NOT_HERE(instance);
}
fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) { REFUSE(instance, "no structural parameters"); }
fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) { REFUSE(instance, "no structural parameters"); }
fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                                  fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[]) {
    (void)vr, (void)n, (void)intervals, (void)qualifiers;
    REFUSE(instance, "no clocks");
}
fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                                   fmi3UInt64 counters[], fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[]) {
    (void)vr, (void)n, (void)counters, (void)resolutions, (void)qualifiers;
    REFUSE(instance, "no clocks");
}
fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, fmi3Float64 shifts[]) {
    (void)vr, (void)n, (void)shifts;
    REFUSE(instance, "no clocks");
}
fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, fmi3UInt64 counters[],
                                fmi3UInt64 resolutions[]) {
    (void)vr, (void)n, (void)counters, (void)resolutions;
    REFUSE(instance, "no clocks");
}
fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                                  const fmi3Float64 intervals[]) {
    (void)vr, (void)n, (void)intervals;
    REFUSE(instance, "no clocks");
}
fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                                   const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)vr, (void)n, (void)counters, (void)resolutions;
    REFUSE(instance, "no clocks");
}
fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                               const fmi3Float64 shifts[]) {
    (void)vr, (void)n, (void)shifts;
    REFUSE(instance, "no clocks");
}
fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                                const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)vr, (void)n, (void)counters, (void)resolutions;
    REFUSE(instance, "no clocks");
}
fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) { REFUSE(instance, "this FMU has no event mode"); }
fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *update, fmi3Boolean *terminate,
                                    fmi3Boolean *nominals, fmi3Boolean *values, fmi3Boolean *next_defined,
                                    fmi3Float64 *next) {
    (void)update, (void)terminate, (void)nominals, (void)values, (void)next_defined, (void)next;
    REFUSE(instance, "this FMU has no event mode");
}
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) { REFUSE(instance, "no model exchange"); }
fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean no_prior, fmi3Boolean *event,
                                       fmi3Boolean *terminate) {
    (void)no_prior, (void)event, (void)terminate;
    REFUSE(instance, "no model exchange");
}
fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    (void)time;
    REFUSE(instance, "no model exchange");
}
fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 x[], size_t n) {
    (void)x, (void)n;
    REFUSE(instance, "no model exchange");
}
fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 dx[], size_t n) {
    (void)dx, (void)n;
    REFUSE(instance, "no model exchange");
}
fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 indicators[], size_t n) {
    (void)indicators, (void)n;
    REFUSE(instance, "no model exchange");
}
fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 x[], size_t n) {
    (void)x, (void)n;
    REFUSE(instance, "no model exchange");
}
fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[], size_t n) {
    (void)nominals, (void)n;
    REFUSE(instance, "no model exchange");
}
fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *n) {
    (void)n;
    REFUSE(instance, "no model exchange");
}
fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *n) {
    (void)n;
    REFUSE(instance, "no model exchange");
}
fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    (void)instance;
    return fmi3OK; /* without event mode the FMU is in step mode once initialized */
}
fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                                    const fmi3Int32 orders[], fmi3Float64 values[], size_t n_values) {
    (void)vr, (void)n, (void)orders, (void)values, (void)n_values;
    REFUSE(instance, "not provided (maxOutputDerivativeOrder 0)");
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 current, fmi3Float64 step, fmi3Boolean no_prior,
                      fmi3Boolean *event_needed, fmi3Boolean *terminate, fmi3Boolean *early_return,
                      fmi3Float64 *last_time) {
    int status;
    (void)no_prior;
    ALLOW(instance, "fmi3DoStep", PHASE_STEPPING);
    status = core_do_step(CORE(instance), "fmi3DoStep", current, step);
    if (event_needed != NULL) *event_needed = fmi3False;
    if (terminate != NULL) *terminate = fmi3False;
    if (early_return != NULL) *early_return = fmi3False;
    if (last_time != NULL) *last_time = core_time(CORE(instance));
    return (fmi3Status)status;
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clock, fmi3Float64 time) {
    (void)clock, (void)time;
    REFUSE(instance, "no scheduled execution");
}
