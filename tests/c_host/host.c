/*
 * A plain C FMI 2.0 host (no Python in it): loads the four FMUs with dlopen and runs a closed
 * loop, trajectory -> PID -> plant for 2 s, then trajectory -> NMPC -> a second plant for 0.2 s.
 * Exits 0 only when every call succeeded and the platforms followed the reference.
 *
 * With --leave-alive the host does what OMSimulator does with a model left alive: it returns
 * from main without terminating, and terminates and frees the instances from an exit handler,
 * which runs after the FMUs' own (registered earlier, so run later), when their Python
 * interpreter is gone. Each fmi2Terminate must then be refused with fmi2Error, not crash.
 *
 * The value references, GUIDs and paths come from "config.h", which the test writes from the
 * FMUs' modelDescription.xml (tests/test_c_host.py).
 */
#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "config.h"

typedef struct {
    void* library;
    fmi2Component c;
    fmi2InstantiateTYPE* instantiate;
    fmi2FreeInstanceTYPE* freeInstance;
    fmi2SetupExperimentTYPE* setupExperiment;
    fmi2EnterInitializationModeTYPE* enterInitializationMode;
    fmi2ExitInitializationModeTYPE* exitInitializationMode;
    fmi2TerminateTYPE* terminate;
    fmi2GetRealTYPE* getReal;
    fmi2SetRealTYPE* setReal;
    fmi2SetStringTYPE* setString;
    fmi2DoStepTYPE* doStep;
} Fmu;

static int failures = 0;

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...)
{
    va_list args;
    va_start(args, message);
    fprintf(stderr, "[%s status %d] ", name, (int)status);
    vfprintf(stderr, message, args);
    fprintf(stderr, "\n");
    va_end(args);
}

static const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};

#define CHECK(call)                                                          \
    do {                                                                     \
        fmi2Status status_ = (call);                                         \
        if (status_ != fmi2OK) {                                             \
            fprintf(stderr, "%s failed with status %d\n", #call, status_);   \
            failures++;                                                      \
            return 1;                                                        \
        }                                                                    \
    } while (0)

static int load(Fmu* fmu, const char* binary, const char* name, const char* guid, const char* resources)
{
    fmu->library = dlopen(binary, RTLD_NOW | RTLD_LOCAL);
    if (!fmu->library) {
        fprintf(stderr, "dlopen %s: %s\n", binary, dlerror());
        return 1;
    }
    fmu->instantiate = (fmi2InstantiateTYPE*)dlsym(fmu->library, "fmi2Instantiate");
    fmu->freeInstance = (fmi2FreeInstanceTYPE*)dlsym(fmu->library, "fmi2FreeInstance");
    fmu->setupExperiment = (fmi2SetupExperimentTYPE*)dlsym(fmu->library, "fmi2SetupExperiment");
    fmu->enterInitializationMode = (fmi2EnterInitializationModeTYPE*)dlsym(fmu->library, "fmi2EnterInitializationMode");
    fmu->exitInitializationMode = (fmi2ExitInitializationModeTYPE*)dlsym(fmu->library, "fmi2ExitInitializationMode");
    fmu->terminate = (fmi2TerminateTYPE*)dlsym(fmu->library, "fmi2Terminate");
    fmu->getReal = (fmi2GetRealTYPE*)dlsym(fmu->library, "fmi2GetReal");
    fmu->setReal = (fmi2SetRealTYPE*)dlsym(fmu->library, "fmi2SetReal");
    fmu->setString = (fmi2SetStringTYPE*)dlsym(fmu->library, "fmi2SetString");
    fmu->doStep = (fmi2DoStepTYPE*)dlsym(fmu->library, "fmi2DoStep");
    fmu->c = fmu->instantiate(name, fmi2CoSimulation, guid, resources, &callbacks, fmi2False, fmi2False);
    if (!fmu->c) {
        fprintf(stderr, "fmi2Instantiate %s failed\n", name);
        return 1;
    }
    CHECK(fmu->setupExperiment(fmu->c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    CHECK(fmu->enterInitializationMode(fmu->c));
    return 0;
}

static void copy(Fmu* from, const fmi2ValueReference* out, Fmu* to, const fmi2ValueReference* in, size_t n)
{
    fmi2Real values[24];
    if (from->getReal(from->c, out, n, values) != fmi2OK || to->setReal(to->c, in, n, values) != fmi2OK) failures++;
}

static double position_error(Fmu* trajectory, Fmu* plant)
{
    fmi2Real reference[6], pose[6];
    trajectory->getReal(trajectory->c, TRAJECTORY_POSE, 6, reference);
    plant->getReal(plant->c, PLANT_STATE, 6, pose);
    return sqrt(pow(pose[0] - reference[0], 2) + pow(pose[1] - reference[1], 2) + pow(pose[2] - reference[2], 2));
}

static Fmu* alive[6];

static void terminate_at_exit(void)
{
    int refused = 0;
    for (int i = 0; i < 6; i++) {
        refused += alive[i]->terminate(alive[i]->c) == fmi2Error;
        alive[i]->freeInstance(alive[i]->c);
    }
    printf("at exit: %d of 6 terminations refused\n", refused);
    fflush(stdout);
}

int main(int argc, char** argv)
{
    int leave_alive = argc > 1 && strcmp(argv[1], "--leave-alive") == 0;
    if (leave_alive) atexit(terminate_at_exit); /* before the FMUs register theirs */
    static Fmu trajectory, pid, plant, nmpc, plant2, trajectory2; /* static: the exit handler uses them */
    const double h = 0.01;
    if (load(&trajectory, TRAJECTORY_BINARY, "trajectory", TRAJECTORY_GUID, TRAJECTORY_RESOURCES)) return 1;
    if (load(&pid, PID_BINARY, "pid", PID_GUID, PID_RESOURCES)) return 1;
    if (load(&plant, PLANT_BINARY, "plant", PLANT_GUID, PLANT_RESOURCES)) return 1;
    fmi2String name = "eight";
    CHECK(trajectory.setString(trajectory.c, &TRAJECTORY_NAME, 1, &name));
    fmi2Real kd = PID_KD_VALUE;
    CHECK(pid.setReal(pid.c, &PID_KD, 1, &kd));
    CHECK(trajectory.exitInitializationMode(trajectory.c));
    CHECK(pid.exitInitializationMode(pid.c));
    CHECK(plant.exitInitializationMode(plant.c));
    for (int k = 0; k < 200; k++) {
        CHECK(trajectory.doStep(trajectory.c, k * h, h, fmi2True));
        copy(&trajectory, TRAJECTORY_POSE, &pid, PID_REFERENCE, 6);
        copy(&plant, PLANT_LEGS, &pid, PID_LEGS, 12);
        CHECK(pid.doStep(pid.c, k * h, h, fmi2True));
        copy(&pid, PID_FORCES, &plant, PLANT_FORCES, 6);
        CHECK(plant.doStep(plant.c, k * h, h, fmi2True));
    }
    double pid_error = position_error(&trajectory, &plant);

    if (load(&trajectory2, TRAJECTORY_BINARY, "trajectory2", TRAJECTORY_GUID, TRAJECTORY_RESOURCES)) return 1;
    if (load(&nmpc, NMPC_BINARY, "nmpc", NMPC_GUID, NMPC_RESOURCES)) return 1;
    if (load(&plant2, PLANT_BINARY, "plant2", PLANT_GUID, PLANT_RESOURCES)) return 1;
    CHECK(trajectory2.setString(trajectory2.c, &TRAJECTORY_NAME, 1, &name));
    CHECK(trajectory2.exitInitializationMode(trajectory2.c));
    CHECK(nmpc.exitInitializationMode(nmpc.c));
    CHECK(plant2.exitInitializationMode(plant2.c));
    for (int k = 0; k < 20; k++) {
        CHECK(trajectory2.doStep(trajectory2.c, k * h, h, fmi2True));
        copy(&trajectory2, TRAJECTORY_POSE, &nmpc, NMPC_REFERENCE, 12);
        copy(&plant2, PLANT_STATE, &nmpc, NMPC_STATE, 12);
        CHECK(nmpc.doStep(nmpc.c, k * h, h, fmi2True));
        copy(&nmpc, NMPC_FORCES, &plant2, PLANT_FORCES, 6);
        CHECK(plant2.doStep(plant2.c, k * h, h, fmi2True));
    }
    double nmpc_error = position_error(&trajectory2, &plant2);

    /* Misuse with logging off (as instantiated): each bad call is fmi2Error, and the plant goes on. */
    int refused = 0;
    const fmi2ValueReference unknown = 99999;
    double forces[6], saved[6], value;
    CHECK(plant2.getReal(plant2.c, PLANT_FORCES, 6, saved));
    for (int i = 0; i < 6; i++) forces[i] = saved[i];
    forces[2] = NAN;
    CHECK(plant2.setReal(plant2.c, PLANT_FORCES, 6, forces));
    refused += plant2.doStep(plant2.c, 20 * h, h, fmi2True) == fmi2Error;
    refused += plant2.getReal(plant2.c, &unknown, 1, &value) == fmi2Error;
    fmi2DeSerializeFMUstateTYPE* deserialize =
        (fmi2DeSerializeFMUstateTYPE*)dlsym(plant2.library, "fmi2DeSerializeFMUstate");
    fmi2FMUstate state = NULL;
    const char junk[] = "not a state";
    refused += deserialize && deserialize(plant2.c, junk, sizeof junk, &state) == fmi2Error && state == NULL;
    CHECK(plant2.setReal(plant2.c, PLANT_FORCES, 6, saved));
    CHECK(plant2.doStep(plant2.c, 20 * h, h, fmi2True));
    if (refused != 3) failures++;

    Fmu* all[] = {&trajectory, &pid, &plant, &trajectory2, &nmpc, &plant2};
    for (int i = 0; i < 6; i++) {
        alive[i] = all[i];
        if (leave_alive) continue;
        CHECK(all[i]->terminate(all[i]->c));
        all[i]->freeInstance(all[i]->c);
    }
    printf("PID 2 s: position error %.6g m; NMPC 0.2 s: position error %.6g m; misuse refused %d of 3; failures %d\n",
           pid_error, nmpc_error, refused, failures);
    return failures == 0 && pid_error < 0.05 && nmpc_error < 0.01 ? 0 : 2;
}
