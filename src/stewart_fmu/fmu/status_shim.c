/*
 * FMI 2.0 status shim around a PythonFMU binary.
 *
 * Why: PythonFMU 0.7.0 turns every Python exception into fmi2Fatal and then destroys the
 * Python instance, so a host cannot go on after bad input; and the Python side has no other
 * way to return fmi2Error. Our adapters therefore never raise: they log the reason with
 * status fmi2Error and return normally. This shim forwards every FMI call to the PythonFMU
 * library (loaded from the same folder under the name INNER_LIBRARY), watches the log
 * messages the call emits, and returns fmi2Error when one of them had status fmi2Error,
 * so that the host sees the status the FMI standard asks for, with the message.
 *
 * Non-Python hosts: PythonFMU's library leaves the Python symbols unresolved. Before loading
 * it, the shim loads libpython globally (so that C extensions such as CasADi's find the symbols)
 * when the host has not, and sets PYTHONHOME and PYTHONPATH where the host set none. The
 * defaults (PYTHON_LIBRARY, PYTHON_HOME, PYTHON_PATH) are the build environment's;
 * STEWART_FMU_LIBPYTHON, PYTHONHOME and PYTHONPATH in the host's environment override them.
 *
 * Process exit: PythonFMU 0.7.0's library keeps its Python state in a global std::shared_ptr
 * and resets it again in an __attribute__((destructor)). At exit the C++ static destructors
 * (exit handlers) run before the libraries' destructors, so that reset writes into the
 * shared_ptr's freed control block; glibc then sometimes aborts the finished process with
 * "corrupted double-linked list" (exit status 134, in any host that instantiated the FMU).
 * The shim registers an exit handler that calls the library's own reset first (exit handlers
 * run last registered first), which leaves the later destructors an empty pointer. The shim
 * is linked with -z nodelete, so that the handler stays loaded until exit (and runs then,
 * not when a host unloads the FMU, where a C host's Python would be finalized too early).
 *
 * Built by `make fmus` (stewart_fmu.fmu.build) with gcc; compiled as the FMU's
 * binaries/linux64/<modelIdentifier>.so.
 */
#define _GNU_SOURCE /* dladdr */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#ifndef INNER_LIBRARY
#error "INNER_LIBRARY (file name of the PythonFMU library beside this one) must be defined"
#endif

typedef struct {
    fmi2Component inner;
    fmi2CallbackFunctions host;    /* the host's callbacks */
    fmi2CallbackFunctions wrapped; /* given to the inner FMU: our logger, the host's memory */
    int error_logged;
    fmi2FreeInstanceTYPE* freeInstance;
#define SHIM_SLOT(name) name##TYPE* name;
#include "status_shim_functions.h"
#undef SHIM_SLOT
} Shim;

static void shim_logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                        fmi2String category, fmi2String message, ...)
{
    Shim* shim = (Shim*)env;
    char buffer[8192];
    va_list args;
    va_start(args, message);
    vsnprintf(buffer, sizeof buffer, message ? message : "", args);
    va_end(args);
    if (status == fmi2Error) shim->error_logged = 1;
    if (shim->host.logger) shim->host.logger(shim->host.componentEnvironment, name, status, category, "%s", buffer);
}

static int ensure_python(const fmi2CallbackFunctions* functions, fmi2String instanceName)
{
    if (dlsym(RTLD_DEFAULT, "Py_IsInitialized")) return 1; /* a Python host, or loaded already */
#ifdef PYTHON_LIBRARY
    const char* library = getenv("STEWART_FMU_LIBPYTHON");
    if (!library || !*library) library = PYTHON_LIBRARY;
    setenv("PYTHONHOME", PYTHON_HOME, 0); /* 0: only where the host set none */
    setenv("PYTHONPATH", PYTHON_PATH, 0);
    if (*library && dlopen(library, RTLD_NOW | RTLD_GLOBAL)) return 1;
    if (functions && functions->logger)
        functions->logger(functions->componentEnvironment, instanceName, fmi2Fatal, "logStatusFatal",
                          "cannot load libpython '%s': %s (set STEWART_FMU_LIBPYTHON; `stewart-fmu env` prints it)",
                          library, *library ? dlerror() : "not known at build time");
    return 0;
#else
    return 1; /* built without the defaults: the host must provide libpython */
#endif
}

static void* open_inner(const fmi2CallbackFunctions* functions, fmi2String instanceName)
{
    Dl_info info;
    char path[4096];
    if (!dladdr((void*)&open_inner, &info) || !info.dli_fname) return NULL;
    const char* slash = strrchr(info.dli_fname, '/');
    size_t folder = slash ? (size_t)(slash - info.dli_fname + 1) : 0;
    if (folder + strlen(INNER_LIBRARY) + 1 > sizeof path) return NULL;
    memcpy(path, info.dli_fname, folder);
    strcpy(path + folder, INNER_LIBRARY);
    void* library = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!library && functions && functions->logger)
        functions->logger(functions->componentEnvironment, instanceName, fmi2Fatal, "logStatusFatal",
                          "cannot load %s: %s", path, dlerror());
    return library;
}

/* PythonFMU's reset of its Python state (finalizePythonInterpreter), once the library is loaded. */
static void (*reset_inner_python_state)(void);

static void reset_before_static_destructors(void)
{
    if (reset_inner_python_state) reset_inner_python_state();
}

static void guard_process_exit(void* library)
{
    if (reset_inner_python_state) return; /* registered already */
    reset_inner_python_state = (void (*)(void))dlsym(library, "finalizePythonInterpreter");
    if (reset_inner_python_state) atexit(reset_before_static_destructors);
}

static fmi2Status shim_status(Shim* shim, fmi2Status status)
{
    if (shim->error_logged && status < fmi2Error) return fmi2Error;
    return status;
}

const char* fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char* fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions* functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    if (!ensure_python(functions, instanceName)) return NULL;
    void* library = open_inner(functions, instanceName);
    if (!library) return NULL;
    guard_process_exit(library);
    Shim* shim = (Shim*)calloc(1, sizeof(Shim));
    if (!shim) return NULL;
    shim->freeInstance = (fmi2FreeInstanceTYPE*)dlsym(library, "fmi2FreeInstance");
#define SHIM_SLOT(name) shim->name = (name##TYPE*)dlsym(library, #name);
#include "status_shim_functions.h"
#undef SHIM_SLOT
    fmi2InstantiateTYPE* instantiate = (fmi2InstantiateTYPE*)dlsym(library, "fmi2Instantiate");
    if (!instantiate || !shim->freeInstance) {
        free(shim);
        return NULL;
    }
    shim->host = *functions;
    shim->wrapped = *functions;
    shim->wrapped.logger = shim_logger;
    shim->wrapped.componentEnvironment = shim;
    shim->inner = instantiate(instanceName, fmuType, fmuGUID, fmuResourceLocation, &shim->wrapped, visible,
                              loggingOn);
    if (!shim->inner) {
        free(shim);
        return NULL;
    }
    return shim;
}

void fmi2FreeInstance(fmi2Component c)
{
    Shim* shim = (Shim*)c;
    if (!shim) return;
    shim->freeInstance(shim->inner);
    free(shim);
}

/* Every other function: forward, then report fmi2Error if the call logged an error. */
#define SHIM_FORWARD(name, params, args)                                   \
    fmi2Status name params                                                 \
    {                                                                      \
        Shim* shim = (Shim*)c;                                             \
        if (!shim->name) return fmi2Error;                                 \
        shim->error_logged = 0;                                            \
        return shim_status(shim, shim->name args);                         \
    }

SHIM_FORWARD(fmi2SetDebugLogging, (fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[]),
             (shim->inner, on, n, cats))
SHIM_FORWARD(fmi2SetupExperiment, (fmi2Component c, fmi2Boolean td, fmi2Real tol, fmi2Real t0, fmi2Boolean sd,
                                   fmi2Real t1), (shim->inner, td, tol, t0, sd, t1))
SHIM_FORWARD(fmi2EnterInitializationMode, (fmi2Component c), (shim->inner))
SHIM_FORWARD(fmi2ExitInitializationMode, (fmi2Component c), (shim->inner))
SHIM_FORWARD(fmi2Terminate, (fmi2Component c), (shim->inner))
SHIM_FORWARD(fmi2Reset, (fmi2Component c), (shim->inner))
SHIM_FORWARD(fmi2GetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]),
             (shim->inner, vr, n, v))
SHIM_FORWARD(fmi2GetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]),
             (shim->inner, vr, n, v))
SHIM_FORWARD(fmi2GetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]),
             (shim->inner, vr, n, v))
SHIM_FORWARD(fmi2GetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]),
             (shim->inner, vr, n, v))
SHIM_FORWARD(fmi2SetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]),
             (shim->inner, vr, n, v))
SHIM_FORWARD(fmi2SetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]),
             (shim->inner, vr, n, v))
SHIM_FORWARD(fmi2SetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]),
             (shim->inner, vr, n, v))
SHIM_FORWARD(fmi2SetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]),
             (shim->inner, vr, n, v))
SHIM_FORWARD(fmi2GetFMUstate, (fmi2Component c, fmi2FMUstate* s), (shim->inner, s))
SHIM_FORWARD(fmi2SetFMUstate, (fmi2Component c, fmi2FMUstate s), (shim->inner, s))
SHIM_FORWARD(fmi2FreeFMUstate, (fmi2Component c, fmi2FMUstate* s), (shim->inner, s))
SHIM_FORWARD(fmi2SerializedFMUstateSize, (fmi2Component c, fmi2FMUstate s, size_t* n), (shim->inner, s, n))
SHIM_FORWARD(fmi2SerializeFMUstate, (fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n),
             (shim->inner, s, b, n))
SHIM_FORWARD(fmi2DeSerializeFMUstate, (fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate* s),
             (shim->inner, b, n, s))
SHIM_FORWARD(fmi2GetDirectionalDerivative, (fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                            const fmi2ValueReference z[], size_t nz, const fmi2Real dz[],
                                            fmi2Real dv[]), (shim->inner, u, nu, z, nz, dz, dv))
SHIM_FORWARD(fmi2SetRealInputDerivatives, (fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                           const fmi2Integer order[], const fmi2Real v[]),
             (shim->inner, vr, n, order, v))
SHIM_FORWARD(fmi2GetRealOutputDerivatives, (fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                            const fmi2Integer order[], fmi2Real v[]),
             (shim->inner, vr, n, order, v))
SHIM_FORWARD(fmi2DoStep, (fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_prior), (shim->inner, t, h, no_prior))
SHIM_FORWARD(fmi2CancelStep, (fmi2Component c), (shim->inner))
SHIM_FORWARD(fmi2GetStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Status* v), (shim->inner, k, v))
SHIM_FORWARD(fmi2GetRealStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Real* v), (shim->inner, k, v))
SHIM_FORWARD(fmi2GetIntegerStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Integer* v), (shim->inner, k, v))
SHIM_FORWARD(fmi2GetBooleanStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Boolean* v), (shim->inner, k, v))
SHIM_FORWARD(fmi2GetStringStatus, (fmi2Component c, const fmi2StatusKind k, fmi2String* v), (shim->inner, k, v))
