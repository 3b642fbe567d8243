/* A plain C host for a whole loop, all native: Trajectory, a controller (PID or NMPC) and plant, FMI 2.0 or 3.0.
 *
 * Usage: loop_host TRAJECTORY.so TOKEN CONTROLLER.so TOKEN PLANT.so TOKEN NUMBER STEPS (.dll on Windows)
 * Built with -DFMI_VERSION=2 or 3 and the wiring header the test writes (loop_wiring.h: the
 * value references of the connected variables, from the model descriptions: the reference the
 * controller reads (N_REFERENCE), what it measures of the plant (N_MEASURED: leg lengths and
 * rates, or the pose and rates), and a setting to bind (SETTING, where there is one)). Steps the three in
 * Gauss-Seidel order as the project's master does (trajectory, controller, plant; each reads the
 * newest outputs), the trajectory chosen by number (no String set), and prints one line per step:
 * the forces and the pose (%.17g). Then takes an FMU state of each FMU, serializes it, steps the loop on,
 * sets each FMU from its bytes again and checks that the same steps follow, bit for bit; checks that a NaN
 * reference is an error that leaves the controller usable, and that a wrong token is refused. Exits 0 only when every check held.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "dynamic_library.h"

#include "loop_wiring.h"

#if FMI_VERSION == 3
#include "fmi3Functions.h"
typedef fmi3Instance Instance;
typedef fmi3Status Status;
#define STATUS_OK fmi3OK
#define STATUS_ERROR fmi3Error
#else
#include "fmi2Functions.h"
typedef fmi2Component Instance;
typedef fmi2Status Status;
#define STATUS_OK fmi2OK
#define STATUS_ERROR fmi2Error
#endif
#include "host_logger.h"

#define CHECK(condition, ...)             \
    do {                                  \
        if (!(condition)) {               \
            fprintf(stderr, __VA_ARGS__); \
            fprintf(stderr, "\n");        \
            exit(1);                      \
        }                                 \
    } while (0)

typedef struct {
    void *library;
    Instance instance;
    const char *name;
} Fmu;

static void *symbol(const Fmu *fmu, const char *name) {
    void *found = SYMBOL(fmu->library, name);
    CHECK(found != NULL, "%s: no %s", fmu->name, name);
    return found;
}
#define CALL(fmu, function) ((function##TYPE *)symbol(fmu, #function))

#define REPLAYED 5 /* steps made twice: after the FMU states are taken, and after they are set again */

#if FMI_VERSION == 3
static Instance instantiate(Fmu *fmu, const char *token) {
    return CALL(fmu, fmi3InstantiateCoSimulation)(fmu->name, token, NULL, fmi3False, fmi3False, fmi3False, fmi3False,
                                                   NULL, 0, (void *)fmu->name, logger, NULL);
}
static Status enter(Fmu *fmu, double stop) {
    return CALL(fmu, fmi3EnterInitializationMode)(fmu->instance, fmi3False, 0.0, 0.0, fmi3True, stop);
}
static Status leave(Fmu *fmu) { return CALL(fmu, fmi3ExitInitializationMode)(fmu->instance); }
static Status get(Fmu *fmu, const unsigned *vr, size_t n, double *values) {
    return CALL(fmu, fmi3GetFloat64)(fmu->instance, vr, n, values, n);
}
static Status set(Fmu *fmu, const unsigned *vr, size_t n, const double *values) {
    return CALL(fmu, fmi3SetFloat64)(fmu->instance, vr, n, values, n);
}
static Status set_integer(Fmu *fmu, unsigned vr, int value) {
    fmi3Int32 number = value;
    return CALL(fmu, fmi3SetInt32)(fmu->instance, &vr, 1, &number, 1);
}
static Status step(Fmu *fmu, double time, double h) {
    fmi3Boolean event, terminate, early;
    fmi3Float64 last;
    return CALL(fmu, fmi3DoStep)(fmu->instance, time, h, fmi3True, &event, &terminate, &early, &last);
}
static void finish(Fmu *fmu) {
    CALL(fmu, fmi3Terminate)(fmu->instance);
    CALL(fmu, fmi3FreeInstance)(fmu->instance);
}
/* The instance's state as bytes (malloc'd, *size of them). */
static unsigned char *saved_bytes(Fmu *fmu, size_t *size) {
    fmi3FMUState state = NULL;
    unsigned char *bytes;
    CHECK(CALL(fmu, fmi3GetFMUState)(fmu->instance, &state) == fmi3OK, "%s: get state", fmu->name);
    CHECK(CALL(fmu, fmi3SerializedFMUStateSize)(fmu->instance, state, size) == fmi3OK, "%s: state size", fmu->name);
    bytes = malloc(*size);
    CHECK(bytes != NULL, "no memory");
    CHECK(CALL(fmu, fmi3SerializeFMUState)(fmu->instance, state, bytes, *size) == fmi3OK, "%s: serialize", fmu->name);
    CHECK(CALL(fmu, fmi3FreeFMUState)(fmu->instance, &state) == fmi3OK, "%s: free state", fmu->name);
    return bytes;
}
static void set_from_bytes(Fmu *fmu, const unsigned char *bytes, size_t size) {
    fmi3FMUState state = NULL;
    CHECK(CALL(fmu, fmi3DeserializeFMUState)(fmu->instance, bytes, size, &state) == fmi3OK, "%s: deserialize", fmu->name);
    CHECK(CALL(fmu, fmi3SetFMUState)(fmu->instance, state) == fmi3OK, "%s: set state", fmu->name);
    CHECK(CALL(fmu, fmi3FreeFMUState)(fmu->instance, &state) == fmi3OK, "%s: free state", fmu->name);
}
#else
static const fmi2CallbackFunctions CALLBACKS = {logger, calloc, free, NULL, NULL};

static Instance instantiate(Fmu *fmu, const char *token) {
    return CALL(fmu, fmi2Instantiate)(fmu->name, fmi2CoSimulation, token, "", &CALLBACKS, fmi2False, fmi2False);
}
static Status enter(Fmu *fmu, double stop) {
    Status status = CALL(fmu, fmi2SetupExperiment)(fmu->instance, fmi2False, 0.0, 0.0, fmi2True, stop);
    return status != STATUS_OK ? status : CALL(fmu, fmi2EnterInitializationMode)(fmu->instance);
}
static Status leave(Fmu *fmu) { return CALL(fmu, fmi2ExitInitializationMode)(fmu->instance); }
static Status get(Fmu *fmu, const unsigned *vr, size_t n, double *values) {
    return CALL(fmu, fmi2GetReal)(fmu->instance, vr, n, values);
}
static Status set(Fmu *fmu, const unsigned *vr, size_t n, const double *values) {
    return CALL(fmu, fmi2SetReal)(fmu->instance, vr, n, values);
}
static Status set_integer(Fmu *fmu, unsigned vr, int value) {
    return CALL(fmu, fmi2SetInteger)(fmu->instance, &vr, 1, &value);
}
static Status step(Fmu *fmu, double time, double h) { return CALL(fmu, fmi2DoStep)(fmu->instance, time, h, fmi2True); }
static void finish(Fmu *fmu) {
    CALL(fmu, fmi2Terminate)(fmu->instance);
    CALL(fmu, fmi2FreeInstance)(fmu->instance);
}
static unsigned char *saved_bytes(Fmu *fmu, size_t *size) {
    fmi2FMUstate state = NULL;
    unsigned char *bytes;
    CHECK(CALL(fmu, fmi2GetFMUstate)(fmu->instance, &state) == fmi2OK, "%s: get state", fmu->name);
    CHECK(CALL(fmu, fmi2SerializedFMUstateSize)(fmu->instance, state, size) == fmi2OK, "%s: state size", fmu->name);
    bytes = malloc(*size);
    CHECK(bytes != NULL, "no memory");
    CHECK(CALL(fmu, fmi2SerializeFMUstate)(fmu->instance, state, (fmi2Byte *)bytes, *size) == fmi2OK, "%s: serialize",
          fmu->name);
    CHECK(CALL(fmu, fmi2FreeFMUstate)(fmu->instance, &state) == fmi2OK, "%s: free state", fmu->name);
    return bytes;
}
static void set_from_bytes(Fmu *fmu, const unsigned char *bytes, size_t size) {
    fmi2FMUstate state = NULL;
    CHECK(CALL(fmu, fmi2DeSerializeFMUstate)(fmu->instance, (const fmi2Byte *)bytes, size, &state) == fmi2OK,
          "%s: deserialize", fmu->name);
    CHECK(CALL(fmu, fmi2SetFMUstate)(fmu->instance, state) == fmi2OK, "%s: set state", fmu->name);
    CHECK(CALL(fmu, fmi2FreeFMUstate)(fmu->instance, &state) == fmi2OK, "%s: free state", fmu->name);
}
#endif

/* The controller's inputs from the trajectory's and the plant's outputs; the plant's from the controller's. */
static void wire_controller(Fmu *trajectory, Fmu *controller, Fmu *plant) {
    double reference[N_REFERENCE], measured[N_MEASURED];
    CHECK(get(trajectory, REFERENCE_OUT, N_REFERENCE, reference) == STATUS_OK &&
              set(controller, REFERENCE_IN, N_REFERENCE, reference) == STATUS_OK,
          "ref");
    CHECK(get(plant, MEASURED_OUT, N_MEASURED, measured) == STATUS_OK &&
              set(controller, MEASURED_IN, N_MEASURED, measured) == STATUS_OK,
          "measured");
}
static void wire_plant(Fmu *pid, Fmu *plant) {
    double forces[6];
    CHECK(get(pid, FORCES_OUT, 6, forces) == STATUS_OK && set(plant, FORCES_IN, 6, forces) == STATUS_OK, "forces");
}

/* One step of the loop from sample k in Gauss-Seidel order; the forces and the pose after it. */
static void loop_step(Fmu *fmus, int k, double h, double *forces, double *pose) {
    Fmu *trajectory = &fmus[0], *controller = &fmus[1], *plant = &fmus[2];
    double time = k * h;
    CHECK(step(trajectory, time, h) == STATUS_OK, "trajectory step %d", k);
    wire_controller(trajectory, controller, plant);
    CHECK(step(controller, time, h) == STATUS_OK, "controller step %d", k);
    wire_plant(controller, plant);
    CHECK(step(plant, time, h) == STATUS_OK, "platform step %d", k);
    CHECK(get(controller, FORCES_OUT, 6, forces) == STATUS_OK && get(plant, POSE_OUT, 6, pose) == STATUS_OK,
          "outputs %d", k);
}

int main(int argc, char **argv) {
    Fmu fmus[3] = {{NULL, NULL, "trajectory"}, {NULL, NULL, "controller"}, {NULL, NULL, "platform"}};
    Fmu *trajectory = &fmus[0], *pid = &fmus[1], *plant = &fmus[2];
    double h = 0.01, forces[6], pose[6], nan = NAN, stop, replayed[REPLAYED][12];
    unsigned char *bytes[3];
    size_t sizes[3];
    int k, steps, errors;
    CHECK(argc == 9, "usage: loop_host TRAJECTORY.so TOKEN CONTROLLER.so TOKEN PLANT.so TOKEN NUMBER STEPS");
    steps = atoi(argv[8]);
    stop = (steps + REPLAYED) * h; /* (the host's own stop is a step later: its checks step once more) */
    for (k = 0; k < 3; ++k) {
        fmus[k].library = OPEN(argv[1 + 2 * k]);
        CHECK(fmus[k].library != NULL, "loading %s: %s", argv[1 + 2 * k], OPEN_ERROR);
        CHECK(instantiate(&fmus[k], "not-the-token") == NULL, "%s: a wrong token was accepted", fmus[k].name);
        fmus[k].instance = instantiate(&fmus[k], argv[2 + 2 * k]);
        CHECK(fmus[k].instance != NULL, "%s: instantiation failed", fmus[k].name);
        CHECK(enter(&fmus[k], stop + h) == STATUS_OK, "%s: entering initialization failed", fmus[k].name);
    }
    CHECK(set_integer(trajectory, TRAJECTORY_NUMBER, atoi(argv[7])) == STATUS_OK, "trajectory_number");
#ifdef SETTING_VALUE
    {
        double value = SETTING_VALUE;
        CHECK(set(pid, &SETTING, 1, &value) == STATUS_OK, "the setting");
    }
#endif
    /* As the master: the initial values exchanged in order in initialization mode, and again after it. */
    wire_controller(trajectory, pid, plant), wire_plant(pid, plant);
    for (k = 0; k < 3; ++k) CHECK(leave(&fmus[k]) == STATUS_OK, "%s: leaving initialization failed", fmus[k].name);
    wire_controller(trajectory, pid, plant), wire_plant(pid, plant);
    for (k = 0; k < steps; ++k) {
        loop_step(fmus, k, h, forces, pose);
        printf("%d", k + 1);
        for (int j = 0; j < 6; ++j) printf(" %.17g", forces[j]);
        for (int j = 0; j < 6; ++j) printf(" %.17g", pose[j]);
        printf("\n");
    }
    /* Every FMU's state as bytes; the loop stepped on; every FMU set from its bytes: the same steps again. */
    for (k = 0; k < 3; ++k) bytes[k] = saved_bytes(&fmus[k], &sizes[k]);
    for (k = 0; k < REPLAYED; ++k) loop_step(fmus, steps + k, h, replayed[k], replayed[k] + 6);
    for (k = 0; k < 3; ++k) {
        set_from_bytes(&fmus[k], bytes[k], sizes[k]);
        free(bytes[k]);
    }
    for (k = 0; k < REPLAYED; ++k) {
        loop_step(fmus, steps + k, h, forces, pose);
        CHECK(memcmp(forces, replayed[k], sizeof forces) == 0 && memcmp(pose, replayed[k] + 6, sizeof pose) == 0,
              "the step %d after the states were set again is not the one before", steps + k);
    }
    /* A NaN reference: an error with a message, and the controller still steps. */
    errors = errors_logged;
    CHECK(set(pid, REFERENCE_IN, 1, &nan) == STATUS_OK, "set NaN");
    CHECK(step(pid, stop, h) == STATUS_ERROR && errors_logged == errors + 1, "a NaN reference was not an error");
    wire_controller(trajectory, pid, plant);
    CHECK(step(pid, stop, h) == STATUS_OK, "the controller is not usable after the error");
    CHECK(errors_logged == errors + 1, "errors were logged that should not have been");
    for (k = 0; k < 3; ++k) {
        finish(&fmus[k]);
        CLOSE(fmus[k].library);
    }
    return 0;
}
