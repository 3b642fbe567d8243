/* A plain C host for the native plant FMU: dlopen, two instances, a bad input, a state round trip.
 *
 * Usage: native_host BINARY GUID. Holds the static forces for 1 s on instance a and a
 *  0.2 N push on instance b, checks that a NaN force is fmi2Error and leaves the instance usable,
 * restores a saved and serialized state, and prints the final states (%.17g) for the test to
 * compare with the PythonFMU plant. Exits 0 only when every check held.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#include "dynamic_library.h"
#include "host_logger.h"

#define LOAD(name) name##TYPE *name = (name##TYPE *)SYMBOL(library, #name)
#define CHECK(condition, ...)                 \
    do {                                      \
        if (!(condition)) {                   \
            fprintf(stderr, __VA_ARGS__);     \
            fprintf(stderr, "\n");            \
            return 1;                         \
        }                                     \
    } while (0)

int main(int argc, char **argv) {
    const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    const fmi2ValueReference forces[6] = {0, 1, 2, 3, 4, 5}, push = 6, state[12] = {12, 13, 14, 15, 16, 17,
                                                                                     18, 19, 20, 21, 22, 23};
    double hold[6], values[12], saved_values[12], nan = NAN, one = 0.2;
    void *library;
    fmi2Component a, b;
    fmi2FMUstate saved = NULL, restored = NULL;
    fmi2Byte *bytes;
    size_t size;
    int k, errors;
    CHECK(argc == 3, "usage: native_host BINARY GUID");
    library = OPEN(argv[1]);
    CHECK(library != NULL, "loading %s: %s", argv[1], OPEN_ERROR);
    {
        LOAD(fmi2Instantiate);
        LOAD(fmi2SetupExperiment);
        LOAD(fmi2EnterInitializationMode);
        LOAD(fmi2ExitInitializationMode);
        LOAD(fmi2SetReal);
        LOAD(fmi2GetReal);
        LOAD(fmi2DoStep);
        LOAD(fmi2GetFMUstate);
        LOAD(fmi2SetFMUstate);
        LOAD(fmi2FreeFMUstate);
        LOAD(fmi2SerializedFMUstateSize);
        LOAD(fmi2SerializeFMUstate);
        LOAD(fmi2DeSerializeFMUstate);
        LOAD(fmi2Terminate);
        LOAD(fmi2FreeInstance);
        a = fmi2Instantiate("a", fmi2CoSimulation, argv[2], "", &callbacks, fmi2False, fmi2False);
        b = fmi2Instantiate("b", fmi2CoSimulation, argv[2], "", &callbacks, fmi2False, fmi2False);
        CHECK(a != NULL && b != NULL, "fmi2Instantiate failed");
        CHECK(fmi2Instantiate("c", fmi2CoSimulation, "not-the-guid", "", &callbacks, fmi2False, fmi2False) == NULL,
              "a wrong GUID was accepted");
        for (k = 0; k < 6; ++k) hold[k] = 3.8662107;
        CHECK(fmi2SetupExperiment(a, fmi2False, 0, 0, fmi2False, 0) == fmi2OK, "setup a");
        CHECK(fmi2SetupExperiment(b, fmi2False, 0, 0, fmi2False, 0) == fmi2OK, "setup b");
        CHECK(fmi2EnterInitializationMode(a) == fmi2OK && fmi2EnterInitializationMode(b) == fmi2OK, "enter");
        CHECK(fmi2ExitInitializationMode(a) == fmi2OK && fmi2ExitInitializationMode(b) == fmi2OK, "exit");
        CHECK(fmi2SetReal(a, forces, 6, hold) == fmi2OK && fmi2SetReal(b, forces, 6, hold) == fmi2OK, "forces");
        CHECK(fmi2SetReal(b, &push, 1, &one) == fmi2OK, "push");
        for (k = 0; k < 100; ++k) {
            CHECK(fmi2DoStep(a, k * 0.01, 0.01, fmi2True) == fmi2OK, "step a %d", k);
            CHECK(fmi2DoStep(b, k * 0.01, 0.01, fmi2True) == fmi2OK, "step b %d", k);
            if (k == 49) {
                CHECK(fmi2GetFMUstate(a, &saved) == fmi2OK, "get state");
                CHECK(fmi2GetReal(a, state, 12, saved_values) == fmi2OK, "get saved values");
            }
        }
        /* A NaN force: fmi2Error with a message, and the instance still steps. */
        errors = errors_logged;
        CHECK(fmi2SetReal(a, forces, 1, &nan) == fmi2OK, "set NaN");
        CHECK(fmi2DoStep(a, 1.0, 0.01, fmi2True) == fmi2Error && errors_logged == errors + 1, "NaN force not an error");
        CHECK(fmi2SetReal(a, forces, 6, hold) == fmi2OK, "forces again");
        CHECK(fmi2GetReal(a, state, 12, values) == fmi2OK, "get a");
        printf("a");
        for (k = 0; k < 12; ++k) printf(" %.17g", values[k]);
        printf("\n");
        CHECK(fmi2GetReal(b, state, 12, values) == fmi2OK, "get b");
        printf("b");
        for (k = 0; k < 12; ++k) printf(" %.17g", values[k]);
        printf("\n");
        /* The state of 0.5 s, serialized and back, restores the values of then. */
        CHECK(fmi2SerializedFMUstateSize(a, saved, &size) == fmi2OK, "state size");
        bytes = malloc(size);
        CHECK(fmi2SerializeFMUstate(a, saved, bytes, size) == fmi2OK, "serialize");
        CHECK(fmi2DeSerializeFMUstate(b, bytes, size, &restored) == fmi2OK, "deserialize");
        CHECK(fmi2SetFMUstate(a, restored) == fmi2OK, "set state");
        CHECK(fmi2GetReal(a, state, 12, values) == fmi2OK, "get restored");
        CHECK(memcmp(values, saved_values, sizeof values) == 0, "the restored state differs");
        bytes[0] ^= 1;
        CHECK(fmi2DeSerializeFMUstate(a, bytes, size, &restored) == fmi2Error, "corrupt bytes accepted");
        free(bytes);
        fmi2FreeFMUstate(a, &saved);
        fmi2FreeFMUstate(a, &restored);
        fmi2Terminate(a), fmi2Terminate(b);
        fmi2FreeInstance(a), fmi2FreeInstance(b);
    }
    CLOSE(library);
    return 0;
}
