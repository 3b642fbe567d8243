/* A native FMU's core (see core.h): the PythonFMU adapters' rules (base.py, access.py), in C.
 *
 * variables.h (generated from the PythonFMU twin's variable table) gives every variable (value
 * reference = index), its type, start and range; the model (model.h) computes. Bad input is an
 * error with a message naming the variable, its value and the allowed range; the instance stays
 * usable. No global state: each instance has its own values, strings and model state.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "model.h"

#define MESSAGE_SIZE 1024
#define STATE_MAGIC "stewart-fmu native state 3"
#define TIME_TOLERANCE 1e-5 /* how far (s, or relative) a step may start from where the last one ended */

enum mode { INSTANTIATED = PHASE_INSTANTIATED, INITIALIZATION = PHASE_INITIALIZATION, STEPPING = PHASE_STEPPING,
            TERMINATED = PHASE_TERMINATED };

typedef struct {
    double values[N_VARIABLES];   /* Reals, Booleans as 0 or 1 and Integers, by value reference */
    char strings[N_STRING_SLOTS][STRING_CAPACITY]; /* the String variables, by VARIABLES[vr].string_slot */
    double time;                  /* where the next step must start (s) */
    double start_time;            /* the start time the host gave (s) */
    double stop_time;             /* the stop time the host gave (has_stop) */
    int has_stop;
    double last_step;             /* the last step's size (s) */
    int mode;
    int started;                  /* the model's state was made from valid parameters */
    double accepted[N_VARIABLES]; /* the parameters last validated */
    ModelState model;
} Snapshot;

typedef struct {
    char magic[sizeof STATE_MAGIC];
    char guid[sizeof MODEL_GUID];
    Snapshot snapshot;
} SavedState;

/* An FMU state as the host holds it: the bytes it serializes, on the list of its instance. */
typedef struct StateNode {
    SavedState saved;
    unsigned char *extra; /* the model's own memory (MODEL_OWNS_MEMORY), serialized after `saved` */
    size_t extra_size;
    struct StateNode *previous, *next;
    Core *owner;
} StateNode;

struct Core {
    CoreLogger logger;
    void *environment;
    int logging;
    Snapshot now;
    StateNode *states; /* the FMU states made and not yet freed */
    void *model_data;  /* the model's own memory (MODEL_OWNS_MEMORY) */
    double *work;
    long long *iwork;
    const double **arg;
    double **res;
};

/* -- messages ------------------------------------------------------------------------------ */
static void vlog(Core *core, int status, const char *category, const char *format, va_list args) {
    char text[MESSAGE_SIZE];
    /* Warnings and errors reach the host with logging off too (as the PythonFMU FMUs' status shim does). */
    if (core->logger == NULL || (!core->logging && status < CORE_WARNING)) return;
    vsnprintf(text, sizeof text, format, args);
    core->logger(core->environment, status, category, text);
}

/* x as Python's str(float) writes it, so that messages read as the PythonFMU twin's: the
 * shortest digits that give x back, fixed notation for exponents -4 .. 15 (".0" when whole),
 * else d.ddde+XX; "nan", "inf", "-inf". text holds at least 32 characters. */
const char *python_float(double x, char *text) {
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

int core_fail(Core *core, const char *format, ...) {
    va_list args;
    va_start(args, format);
    vlog(core, CORE_ERROR, "logStatusError", format, args);
    va_end(args);
    return CORE_ERROR;
}

void core_warn(Core *core, const char *format, ...) {
    va_list args;
    va_start(args, format);
    vlog(core, CORE_WARNING, "logStatusWarning", format, args);
    va_end(args);
}

void core_note(Core *core, const char *format, ...) {
    va_list args;
    va_start(args, format);
    vlog(core, CORE_OK, "logAll", format, args);
    va_end(args);
}

/* -- services to the model ------------------------------------------------------------------ */
double *core_values(Core *core) { return core->now.values; }
const double *core_accepted(const Core *core) { return core->now.accepted; }
ModelState *core_model(Core *core) { return &core->now.model; }
void **core_model_data(Core *core) { return &core->model_data; }
const char *core_string(Core *core, unsigned vr) { return core->now.strings[VARIABLES[vr].string_slot]; }
double core_last_step(const Core *core) { return core->now.last_step; }
double core_start_time(const Core *core) { return core->now.start_time; }

void core_call(Core *core, ModelFunction f, const double **inputs, int n_in, double **outputs, int n_out) {
    int k;
    for (k = 0; k < n_in; ++k) core->arg[k] = inputs[k];
    for (k = 0; k < n_out; ++k) core->res[k] = outputs[k];
    f(core->arg, core->res, core->iwork, core->work, 0);
}

int core_check_finite(Core *core, const char *call_name, int vr) {
    char text[32];
    double value = core->now.values[vr];
    if (isfinite(value)) return CORE_OK;
    return core_fail(core, "%s: %s = %s is not finite; allowed: a finite real number", call_name, VARIABLES[vr].name,
                     python_float(value, text));
}

int core_check_range(Core *core, const char *call_name, int vr) {
    const VariableInfo *v = &VARIABLES[vr];
    double value = core->now.values[vr];
    const char *space = *v->unit ? " " : ""; /* (no unit: no space before it, as the Python message) */
    char allowed[160], text[32];
    snprintf(allowed, sizeof allowed, "allowed range %s%g, %g]%s%s", v->low_open ? "(" : "[", v->low, v->high, space,
             v->unit);
    if (!isfinite(value))
        return core_fail(core, "%s: %s = %s is not finite; %s", call_name, v->name, python_float(value, text), allowed);
    if ((v->low_open ? value <= v->low : value < v->low) || value > v->high)
        return core_fail(core, "%s: %s = %g%s%s is out of range; %s", call_name, v->name, value, space, v->unit,
                         allowed);
    return CORE_OK;
}

int core_check_ranges(Core *core, const char *call_name, const int *vr, size_t n) {
    size_t k;
    for (k = 0; k < n; ++k)
        if (core_check_range(core, call_name, vr[k])) return CORE_ERROR;
    return CORE_OK;
}

static void remember_parameters(Core *core) { memcpy(core->now.accepted, core->now.values, sizeof core->now.values); }

#if TUNABLE_PARAMETERS
static int parameters_changed(const Core *core) {
    int k;
    for (k = 0; k < N_VARIABLES; ++k)
        if (VARIABLES[k].causality == CAUSALITY_PARAMETER && core->now.values[k] != core->now.accepted[k]) return 1;
    return 0;
}
#endif

/* The model started from the parameters: its state made, its outputs published. */
static int start_model(Core *core, const char *call_name) {
    if (model_start(core, call_name)) return CORE_ERROR;
    core->now.started = 1;
    remember_parameters(core);
    return CORE_OK;
}

/* -- lifecycle ------------------------------------------------------------------------------------ */
Core *core_new(CoreLogger logger, void *environment, int logging) {
    Core *core = calloc(1, sizeof *core);
    long long n[4] = {0, 0, 0, 0}, m[4];
    int k, j;
    if (core == NULL) return NULL;
    core->logger = logger, core->environment = environment, core->logging = logging;
    for (k = 0; MODEL_WORK[k] != NULL; ++k) {
        MODEL_WORK[k](&m[0], &m[1], &m[2], &m[3]);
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

void core_free(Core *core) {
    if (core == NULL) return;
    while (core->states != NULL) {
        void *state = core->states;
        core_free_state(core, &state);
    }
#if MODEL_OWNS_MEMORY
    model_release(core);
#endif
    free(core->arg), free(core->res), free(core->iwork), free(core->work);
    free(core);
}

void core_set_logging(Core *core, int on) { core->logging = on; }

void core_reset(Core *core) {
    int k;
#if MODEL_OWNS_MEMORY
    model_release(core);
#endif
    memset(&core->now, 0, sizeof core->now);
    for (k = 0; k < N_VARIABLES; ++k) {
        core->now.values[k] = VARIABLES[k].start;
        if (VARIABLES[k].type == TYPE_STRING) strcpy(core->now.strings[VARIABLES[k].string_slot], VARIABLES[k].text);
    }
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

int core_allowed(Core *core, const char *call_name, int phases) {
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

int core_setup(Core *core, const char *call_name, double start_time, int has_stop, double stop_time) {
    char start_text[32], stop_text[32];
    if (!isfinite(start_time) || (has_stop && !(stop_time >= start_time)))
        return core_fail(core, "%s: startTime = %s s, stopTime = %s s; allowed: finite, stop >= start", call_name,
                         python_float(start_time, start_text), has_stop ? python_float(stop_time, stop_text) : "none");
    core->now.time = core->now.start_time = start_time;
    core->now.has_stop = has_stop;
    core->now.stop_time = stop_time;
    return CORE_OK;
}

int core_enter_initialization(Core *core, const char *call_name) {
    (void)call_name;
    core->now.mode = INITIALIZATION;
    return CORE_OK;
}

int core_exit_initialization(Core *core, const char *call_name) {
    int status;
    core->now.started = 0;
    status = start_model(core, call_name); /* a bad parameter: still in initialization mode, to be set again */
    if (status == CORE_OK) core->now.mode = STEPPING;
    return status;
}

void core_terminate(Core *core) { core->now.mode = TERMINATED; }

double core_time(const Core *core) { return core->now.time; }

/* -- variables -------------------------------------------------------------------------------------- */
static const char *type_name(int type) {
    static const char *names[5] = {"Real", "Boolean", "Integer", "String", "Float32"};
    return type >= 0 && type < 5 ? names[type] : "?";
}

int core_check_reference(Core *core, const char *call_name, unsigned vr, int type) {
    if (vr >= N_VARIABLES)
        return core_fail(core, "%s: value reference %u is unknown; allowed: 0 .. %d", call_name, vr, N_VARIABLES - 1);
    if (VARIABLES[vr].type != type)
        return core_fail(core, "%s: %s (value reference %u) is a %s, not a %s", call_name, VARIABLES[vr].name, vr,
                         type_name(VARIABLES[vr].type), type_name(type));
    return CORE_OK;
}

/* In initialization mode the outputs follow the parameters set so far (for hosts that read them there). */
static void outputs_in_initialization(Core *core) {
    CoreLogger logger = core->logger;
    if (core->now.mode != INITIALIZATION) return;
    core->logger = NULL; /* a bad value is reported by the exit from initialization, not here */
    model_outputs_in_initialization(core);
    core->logger = logger;
    core->now.started = 0;
}

/* Checks the references (and reads outputs in initialization mode) before a get of any. */
static int check_get(Core *core, const char *call_name, const unsigned *vr, size_t n, int type) {
    size_t k;
    int outputs = 0;
    for (k = 0; k < n; ++k) {
        if (core_check_reference(core, call_name, vr[k], type)) return CORE_ERROR;
        outputs = outputs || VARIABLES[vr[k]].causality == CAUSALITY_OUTPUT;
    }
    if (outputs) outputs_in_initialization(core);
    return CORE_OK;
}

int core_get_real(Core *core, const char *call_name, const unsigned *vr, size_t n, double *values) {
    size_t k;
    if (check_get(core, call_name, vr, n, TYPE_REAL)) return CORE_ERROR;
    for (k = 0; k < n; ++k) values[k] = core->now.values[vr[k]];
    return CORE_OK;
}

int core_get_boolean(Core *core, const char *call_name, const unsigned *vr, size_t n, int *values) {
    size_t k;
    if (check_get(core, call_name, vr, n, TYPE_BOOLEAN)) return CORE_ERROR;
    for (k = 0; k < n; ++k) values[k] = core->now.values[vr[k]] != 0.0;
    return CORE_OK;
}

int core_get_integer(Core *core, const char *call_name, const unsigned *vr, size_t n, int *values) {
    size_t k;
    if (check_get(core, call_name, vr, n, TYPE_INTEGER)) return CORE_ERROR;
    for (k = 0; k < n; ++k) values[k] = (int)core->now.values[vr[k]];
    return CORE_OK;
}

int core_get_string(Core *core, const char *call_name, const unsigned *vr, size_t n, const char **values) {
    size_t k;
    if (check_get(core, call_name, vr, n, TYPE_STRING)) return CORE_ERROR;
    for (k = 0; k < n; ++k) values[k] = core_string(core, vr[k]);
    return CORE_OK;
}

static int check_settable(Core *core, const char *call_name, unsigned vr) {
    const VariableInfo *v = &VARIABLES[vr];
    if (v->causality == CAUSALITY_OUTPUT)
        return core_fail(core, "%s: %s is an output; a host may not set it", call_name, v->name);
    if (v->causality == CAUSALITY_PARAMETER && !v->tunable && core->now.mode >= STEPPING)
        return core_fail(core, "%s: %s is a fixed parameter; set it before the end of initialization", call_name,
                         v->name);
    return CORE_OK;
}

/* A set is all or nothing: every reference is checked before any value is written. */
static int check_set(Core *core, const char *call_name, const unsigned *vr, size_t n, int type) {
    size_t k;
    for (k = 0; k < n; ++k)
        if (core_check_reference(core, call_name, vr[k], type) || check_settable(core, call_name, vr[k]))
            return CORE_ERROR;
    return CORE_OK;
}

int core_set_real(Core *core, const char *call_name, const unsigned *vr, size_t n, const double *values) {
    size_t k;
    if (check_set(core, call_name, vr, n, TYPE_REAL)) return CORE_ERROR;
    for (k = 0; k < n; ++k) core->now.values[vr[k]] = values[k]; /* checked where they are used */
    return CORE_OK;
}

int core_set_boolean(Core *core, const char *call_name, const unsigned *vr, size_t n, const int *values) {
    size_t k;
    if (check_set(core, call_name, vr, n, TYPE_BOOLEAN)) return CORE_ERROR;
    for (k = 0; k < n; ++k) core->now.values[vr[k]] = values[k] ? 1.0 : 0.0;
    return CORE_OK;
}

int core_set_integer(Core *core, const char *call_name, const unsigned *vr, size_t n, const int *values) {
    size_t k;
    if (check_set(core, call_name, vr, n, TYPE_INTEGER)) return CORE_ERROR;
    for (k = 0; k < n; ++k) core->now.values[vr[k]] = values[k];
    return CORE_OK;
}

int core_set_string(Core *core, const char *call_name, const unsigned *vr, size_t n, const char *const *values) {
    size_t k;
    if (check_set(core, call_name, vr, n, TYPE_STRING)) return CORE_ERROR;
    for (k = 0; k < n; ++k) {
        if (values[k] == NULL) return core_fail(core, "%s: %s = NULL is not a String", call_name, VARIABLES[vr[k]].name);
        if (strlen(values[k]) >= STRING_CAPACITY)
            return core_fail(core, "%s: %s = '%.40s...' is too long; allowed: at most %d characters", call_name,
                             VARIABLES[vr[k]].name, values[k], STRING_CAPACITY - 1);
    }
    for (k = 0; k < n; ++k) strcpy(core->now.strings[VARIABLES[vr[k]].string_slot], values[k]);
    return CORE_OK;
}

/* -- stepping ------------------------------------------------------------------------------------- */
static int close_to(double a, double b) {
    double difference = fabs(a - b), larger = fabs(a) > fabs(b) ? fabs(a) : fabs(b);
    return difference <= TIME_TOLERANCE || difference <= TIME_TOLERANCE * larger;
}

int core_do_step(Core *core, const char *call_name, double current, double step) {
    char when[32], text[32];
    if (core->now.mode != STEPPING || !core->now.started)
        return core_fail(core, "%s: the %s is not initialized (the exit from initialization failed or was not "
                               "called)", call_name, CORE_NAME);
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
#if TUNABLE_PARAMETERS /* (fixed ones cannot change after initialization: a set is refused) */
    if (parameters_changed(core)) {
        if (model_parameters_changed(core, call_name)) return CORE_ERROR;
        remember_parameters(core);
    }
#endif
    if (model_step(core, call_name, current, step)) return CORE_ERROR;
    core->now.time = current + step;
    core->now.last_step = step;
    return CORE_OK;
}

int core_directional_derivative(Core *core, const char *call_name, const unsigned *unknowns, size_t n_unknowns,
                                const unsigned *knowns, size_t n_knowns, const double *seed, double *sensitivity) {
#if PROVIDES_DIRECTIONAL_DERIVATIVES
    if (core->now.mode != STEPPING || !core->now.started)
        return core_fail(core, "%s: the %s is not initialized", call_name, CORE_NAME);
    return model_directional_derivative(core, call_name, unknowns, n_unknowns, knowns, n_knowns, seed, sensitivity);
#else
    (void)unknowns, (void)n_unknowns, (void)knowns, (void)n_knowns, (void)seed, (void)sensitivity;
    return core_fail(core, "%s: not provided by this FMU (providesDirectionalDerivative is false)", call_name);
#endif
}

/* -- FMU state: blocks of sizeof(SavedState) bytes (then the model's own, MODEL_OWNS_MEMORY), serializable as
   they are ------------------------------------------------------------------------------------------------ */
static int check_bytes(Core *core, const char *call_name, const void *bytes, size_t size) {
    const SavedState *saved = bytes;
    if (saved == NULL || size < sizeof *saved || (!MODEL_OWNS_MEMORY && size != sizeof *saved) || memcmp(saved->magic, STATE_MAGIC, sizeof saved->magic) != 0 ||
        memcmp(saved->guid, MODEL_GUID, sizeof saved->guid) != 0)
        return core_fail(core, "%s: not a state saved by %s", call_name, MODEL_IDENTIFIER_TEXT);
    return CORE_OK;
}

static int check_state(Core *core, const char *call_name, const void *state) {
    return check_bytes(core, call_name, state == NULL ? NULL : &((const StateNode *)state)->saved, sizeof(SavedState));
}

/* The block to write a state into: the host's, or a new one on this instance's list. */
static StateNode *state_block(Core *core, const char *call_name, void *reuse) {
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

/* The node's room for `size` bytes of the model's own state. */
static int extra_room(Core *core, const char *call_name, StateNode *node, size_t size) {
    if (node->extra_size == size) return CORE_OK;
    free(node->extra);
    node->extra_size = 0;
    node->extra = size ? malloc(size) : NULL;
    if (size && node->extra == NULL) return core_fail(core, "%s: out of memory", call_name);
    node->extra_size = size;
    return CORE_OK;
}

int core_get_state(Core *core, const char *call_name, void **state) {
    StateNode *node = state_block(core, call_name, *state);
    if (node == NULL) return CORE_ERROR;
#if MODEL_OWNS_MEMORY
    if (extra_room(core, call_name, node, model_saved_size(core))) return CORE_ERROR;
    model_save(core, node->extra, node->extra_size);
#endif
    memcpy(node->saved.magic, STATE_MAGIC, sizeof node->saved.magic);
    memcpy(node->saved.guid, MODEL_GUID, sizeof node->saved.guid);
    node->saved.snapshot = core->now;
    *state = node;
    return CORE_OK;
}

int core_set_state(Core *core, const char *call_name, const void *state) {
    const StateNode *node = state;
#if MODEL_OWNS_MEMORY
    Snapshot *before;
#endif
    if (check_state(core, call_name, state)) return CORE_ERROR;
#if MODEL_OWNS_MEMORY
    before = malloc(sizeof *before);
    if (before == NULL) return core_fail(core, "%s: out of memory", call_name);
    *before = core->now;
    core->now = node->saved.snapshot;
    if (model_restore(core, call_name, node->extra, node->extra_size)) {
        core->now = *before; /* (the model kept its own state) */
        free(before);
        return CORE_ERROR;
    }
    free(before);
#else
    core->now = node->saved.snapshot;
#endif
    return CORE_OK;
}

void core_free_state(Core *core, void **state) {
    StateNode *node;
    (void)core;
    if (state == NULL || *state == NULL) return;
    node = *state;
    if (node->previous != NULL) node->previous->next = node->next;
    else node->owner->states = node->next; /* freed by another instance than its own: still unlinked */
    if (node->next != NULL) node->next->previous = node->previous;
    free(node->extra);
    free(node);
    *state = NULL;
}

int core_state_size(Core *core, const char *call_name, const void *state, size_t *size) {
    if (check_state(core, call_name, state)) return CORE_ERROR;
    *size = sizeof(SavedState) + ((const StateNode *)state)->extra_size;
    return CORE_OK;
}

int core_serialize_state(Core *core, const char *call_name, const void *state, unsigned char *bytes,
                         size_t size) {
    const StateNode *node = state;
    if (check_state(core, call_name, state)) return CORE_ERROR;
    if (size < sizeof(SavedState) + node->extra_size)
        return core_fail(core, "%s: %zu bytes given, %zu needed", call_name, size,
                         sizeof(SavedState) + node->extra_size);
    memcpy(bytes, &node->saved, sizeof(SavedState));
    if (node->extra_size) memcpy(bytes + sizeof(SavedState), node->extra, node->extra_size);
    return CORE_OK;
}

int core_deserialize_state(Core *core, const char *call_name, const unsigned char *bytes, size_t size,
                           void **state) {
    StateNode *node;
    if (check_bytes(core, call_name, bytes, size)) return CORE_ERROR;
    node = state_block(core, call_name, *state);
    if (node == NULL || extra_room(core, call_name, node, size - sizeof(SavedState))) return CORE_ERROR;
    memcpy(&node->saved, bytes, sizeof node->saved);
    if (node->extra_size) memcpy(node->extra, bytes + sizeof(SavedState), node->extra_size);
    *state = node;
    return CORE_OK;
}
