/* Times fmi2DoStep of the native plant FMU from C, with no host around it (benchmarks/bench_plant.py).
 *
 * Usage: native_step BINARY GUID F1 ... F6 STEPS. Holds the forces F (N; the static forces keep
 * the platform near home) over STEPS steps of 0.01 s, five times from home, and prints the
 * fastest round's time per step in microseconds. Exits non-zero when a call fails.
 */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...)
{
    va_list args;
    (void)env, (void)status, (void)category;
    va_start(args, message);
    fprintf(stderr, "[%s] ", name);
    vfprintf(stderr, message, args);
    fprintf(stderr, "\n");
    va_end(args);
}

#define LOAD(name) name##TYPE* name = (name##TYPE*)dlsym(library, #name)

int main(int argc, char** argv)
{
    if (argc != 10) {
        fprintf(stderr, "usage: native_step BINARY GUID F1 F2 F3 F4 F5 F6 STEPS\n");
        return 2;
    }
    void* library = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!library) {
        fprintf(stderr, "%s\n", dlerror());
        return 1;
    }
    LOAD(fmi2Instantiate);
    LOAD(fmi2SetupExperiment);
    LOAD(fmi2EnterInitializationMode);
    LOAD(fmi2ExitInitializationMode);
    LOAD(fmi2SetReal);
    LOAD(fmi2DoStep);
    LOAD(fmi2FreeInstance);
    const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    const fmi2ValueReference forces[6] = {0, 1, 2, 3, 4, 5};
    double hold[6];
    for (int i = 0; i < 6; i++) hold[i] = atof(argv[3 + i]);
    int steps = atoi(argv[9]);
    double best = 1e300;
    for (int round = 0; round < 5; round++) { /* a new instance each round: held forces drift off home in time */
        fmi2Component c = fmi2Instantiate("timing", fmi2CoSimulation, argv[2], "", &callbacks, fmi2False, fmi2False);
        if (!c || fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) != fmi2OK ||
            fmi2EnterInitializationMode(c) != fmi2OK || fmi2SetReal(c, forces, 6, hold) != fmi2OK ||
            fmi2ExitInitializationMode(c) != fmi2OK)
            return 1;
        struct timespec start, end;
        clock_gettime(CLOCK_MONOTONIC, &start);
        for (int k = 0; k < steps; k++)
            if (fmi2DoStep(c, k * 0.01, 0.01, fmi2True) != fmi2OK) return 1;
        clock_gettime(CLOCK_MONOTONIC, &end);
        double per_step = ((double)(end.tv_sec - start.tv_sec) + 1e-9 * (double)(end.tv_nsec - start.tv_nsec)) / steps;
        if (per_step < best) best = per_step;
        fmi2FreeInstance(c);
    }
    printf("%.3f\n", best * 1e6);
    return 0;
}
