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
 * Logging: the inner library drops every message while the host's logging is off (and those
 * outside the host's categories), and the shim learns of an error only from its message. So
 * the inner instance always logs everything to the shim, which decides what the host gets:
 * warnings, errors and fatal messages always (as the FMI Reference FMUs do), the others only
 * while the host's logging is on and in its categories. The status of a call thus comes from
 * the call, whatever the host's logging.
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
 * A host may still call an instance after that: OMSimulator, left with a live model at exit,
 * terminates it from its own static destructors, after the interpreter is gone (or, in a
 * Python host, after Python has finalized itself), and PythonFMU would then crash in
 * PyGILState_Ensure. So every call first asks the interpreter whether it is still there; if
 * not, the call is refused with fmi2Error and a message, and fmi2FreeInstance frees only the
 * shim (the Python object went with the interpreter).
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
#ifndef MODEL_IDENTIFIER
#error "MODEL_IDENTIFIER (the FMU's model identifier, its adapter class) must be defined"
#endif

/* How every state this FMU serializes begins (stewart_fmu.fmu.state.capture writes it first). */
static const char STATE_PREFIX[] = "{\"fmu\": \"" MODEL_IDENTIFIER "\"";

typedef struct {
    fmi2Component inner;
    fmi2CallbackFunctions host;    /* the host's callbacks */
    fmi2CallbackFunctions wrapped; /* given to the inner FMU: our logger, the host's memory */
    int error_logged;
    int broken;                    /* the inner library returned fmi2Fatal: it may not be called again */
    char* name;                    /* the instance name, for the shim's own messages */
    int host_logging;              /* the host's loggingOn / fmi2SetDebugLogging */
    size_t n_categories;           /* the host's categories (none: all) */
    char** categories;
    fmi2FreeInstanceTYPE* freeInstance;
    int (*python_initialized)(void); /* Py_IsInitialized of the process's interpreter */
#define SHIM_SLOT(name) name##TYPE* name;
#include "status_shim_functions.h"
#undef SHIM_SLOT
} Shim;

static int shim_host_wants(const Shim* shim, fmi2Status status, fmi2String category)
{
    if (status >= fmi2Warning) return 1;
    if (!shim->host_logging) return 0;
    if (shim->n_categories == 0) return 1;
    for (size_t i = 0; i < shim->n_categories; i++)
        if (category && strcmp(shim->categories[i], category) == 0) return 1;
    return 0;
}

static void shim_forget_categories(Shim* shim)
{
    for (size_t i = 0; i < shim->n_categories; i++) free(shim->categories[i]);
    free(shim->categories);
    shim->categories = NULL;
    shim->n_categories = 0;
}

static void shim_logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                        fmi2String category, fmi2String message, ...)
{
    Shim* shim = (Shim*)env;
    char buffer[8192];
    va_list args;
    va_start(args, message);
    vsnprintf(buffer, sizeof buffer, message ? message : "", args);
    va_end(args);
    if (status >= fmi2Error) shim->error_logged = 1;
    if (shim->host.logger && shim_host_wants(shim, status, category))
        shim->host.logger(shim->host.componentEnvironment, name, status, category, "%s", buffer);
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
    if (status == fmi2Fatal) shim->broken = 1;
    if (shim->error_logged && status < fmi2Error) return fmi2Error;
    return status;
}

static void shim_log_error(Shim* shim, const char* format, const char* detail)
{
    if (shim->host.logger)
        shim->host.logger(shim->host.componentEnvironment, shim->name ? shim->name : MODEL_IDENTIFIER, fmi2Error,
                          "logStatusError", format, detail);
}

static int shim_python_gone(const Shim* shim)
{
    return shim->python_initialized && !shim->python_initialized();
}

/* fmi2OK if the instance may be called; else why not, logged, as the status to return. After
 * fmi2Fatal PythonFMU has dropped its Python object (fmi2Fatal again); after the interpreter's
 * finalization there is no Python at all (fmi2Error: the call, not the instance, is wrong). */
static fmi2Status shim_refusal(Shim* shim, const char* call)
{
    if (shim_python_gone(shim)) {
        shim_log_error(shim, "%s: refused, the process's Python interpreter has been finalized (the host called "
                             "after its exit began); free the instance before the process exits", call);
        return fmi2Error;
    }
    if (!shim->broken) return fmi2OK;
    shim_log_error(shim, "%s: the instance failed fatally before; free it and instantiate a new one", call);
    return fmi2Fatal;
}

const char* fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char* fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions* functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    if (!functions || !functions->logger) return NULL;
    if (fmuType != fmi2CoSimulation || !fmuGUID || strcmp(fmuGUID, MODEL_GUID) != 0) {
        functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                          "fmi2Instantiate: this is a co-simulation FMU with GUID %s; the host asked for %s with GUID "
                          "%s (its modelDescription.xml is another FMU's)", MODEL_GUID,
                          fmuType == fmi2CoSimulation ? "co-simulation" : "model exchange", fmuGUID ? fmuGUID : "none");
        return NULL;
    }
    if (!ensure_python(functions, instanceName)) return NULL;
    void* library = open_inner(functions, instanceName);
    if (!library) return NULL;
    guard_process_exit(library);
    Shim* shim = (Shim*)calloc(1, sizeof(Shim));
    if (!shim) return NULL;
    shim->freeInstance = (fmi2FreeInstanceTYPE*)dlsym(library, "fmi2FreeInstance");
    shim->python_initialized = (int (*)(void))dlsym(RTLD_DEFAULT, "Py_IsInitialized");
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
    shim->host_logging = loggingOn ? 1 : 0;
    shim->name = strdup(instanceName ? instanceName : MODEL_IDENTIFIER);
    shim->inner = instantiate(instanceName, fmuType, fmuGUID, fmuResourceLocation, &shim->wrapped, visible,
                              fmi2True); /* the inner always logs to the shim (see the top) */
    if (!shim->inner) {
        free(shim->name);
        free(shim);
        return NULL;
    }
    return shim;
}

void fmi2FreeInstance(fmi2Component c)
{
    Shim* shim = (Shim*)c;
    if (!shim) return;
    if (!shim_python_gone(shim)) shim->freeInstance(shim->inner);
    shim_forget_categories(shim);
    free(shim->name);
    free(shim);
}

/* The host's logging choice is the shim's filter; the inner instance keeps logging everything. */
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[])
{
    Shim* shim = (Shim*)c;
    shim_forget_categories(shim);
    shim->host_logging = on ? 1 : 0;
    if (on && n > 0 && cats) {
        shim->categories = (char**)calloc(n, sizeof(char*));
        if (!shim->categories) return fmi2Error;
        for (size_t i = 0; i < n; i++) shim->categories[i] = strdup(cats[i] ? cats[i] : "");
        shim->n_categories = n;
    }
    if (!shim->fmi2SetDebugLogging) return fmi2OK;
    fmi2Status refusal = shim_refusal(shim, "fmi2SetDebugLogging");
    if (refusal != fmi2OK) return refusal;
    shim->error_logged = 0;
    return shim_status(shim, shim->fmi2SetDebugLogging(shim->inner, fmi2True, 0, NULL));
}

/* Deserialization, checked: the bytes must begin as this FMU's states do, and what PythonFMU
 * made of them must be such a state again (a failed parse gives a state that says why). A
 * state that fails is freed here: the host gets none, with fmi2Error. */
static int shim_state_is_ours(Shim* shim, fmi2FMUstate state, char* why, size_t why_size)
{
    size_t size = 0;
    snprintf(why, why_size, "unreadable");
    if (!shim->fmi2SerializedFMUstateSize || !shim->fmi2SerializeFMUstate) return 1;
    if (shim->fmi2SerializedFMUstateSize(shim->inner, state, &size) > fmi2Warning) return 0;
    char* bytes = (char*)malloc(size + 1);
    if (!bytes) return 0;
    int ours = 0;
    if (shim->fmi2SerializeFMUstate(shim->inner, state, (fmi2Byte*)bytes, size) <= fmi2Warning) {
        bytes[size] = '\0';
        ours = size >= sizeof STATE_PREFIX - 1 && memcmp(bytes, STATE_PREFIX, sizeof STATE_PREFIX - 1) == 0;
        snprintf(why, why_size, "%s", bytes);
    }
    free(bytes);
    return ours;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate* s)
{
    Shim* shim = (Shim*)c;
    if (!shim->fmi2DeSerializeFMUstate) return fmi2Error;
    fmi2Status refusal = shim_refusal(shim, "fmi2DeSerializeFMUstate");
    if (refusal != fmi2OK) return refusal;
    if (!b || n < sizeof STATE_PREFIX - 1 || memcmp(b, STATE_PREFIX, sizeof STATE_PREFIX - 1) != 0) {
        shim_log_error(shim, "fmi2DeSerializeFMUstate: %s", "the bytes are not a state saved by " MODEL_IDENTIFIER);
        return fmi2Error;
    }
    shim->error_logged = 0;
    fmi2Status status = shim_status(shim, shim->fmi2DeSerializeFMUstate(shim->inner, b, n, s));
    if (status > fmi2Warning || !s || !*s) return status > fmi2Warning ? status : fmi2Error;
    char why[400];
    if (!shim_state_is_ours(shim, *s, why, sizeof why)) {
        shim_log_error(shim, "fmi2DeSerializeFMUstate: the bytes are not a state saved by " MODEL_IDENTIFIER " (%s)",
                       why);
        if (shim->fmi2FreeFMUstate) shim->fmi2FreeFMUstate(shim->inner, s);
        *s = NULL;
        return fmi2Error;
    }
    return status;
}

/* Every other function: forward, then report fmi2Error if the call logged an error. */
#define SHIM_FORWARD(name, params, args)                                   \
    fmi2Status name params                                                 \
    {                                                                      \
        Shim* shim = (Shim*)c;                                             \
        if (!shim || !shim->name) return fmi2Error;                        \
        fmi2Status refusal = shim_refusal(shim, #name);                    \
        if (refusal != fmi2OK) return refusal;                             \
        shim->error_logged = 0;                                            \
        return shim_status(shim, shim->name args);                         \
    }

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

/* The byte offset of the first invalid UTF-8 sequence in text, or -1 where it is all valid. */
static long shim_bad_utf8(const unsigned char* text)
{
    const unsigned char* p = text;
    while (*p) {
        int extra = *p < 0x80 ? 0 : (*p & 0xE0) == 0xC0 ? 1 : (*p & 0xF0) == 0xE0 ? 2 : (*p & 0xF8) == 0xF0 ? 3 : -1;
        if (extra < 0 || (extra == 1 && *p < 0xC2) || (extra == 3 && *p > 0xF4)) return (long)(p - text);
        unsigned long code = extra == 0 ? *p : *p & (0x3F >> extra);
        for (int k = 1; k <= extra; k++) {
            if ((p[k] & 0xC0) != 0x80) return (long)(p - text);
            code = (code << 6) | (p[k] & 0x3F);
        }
        if ((extra == 2 && (code < 0x800 || (code >= 0xD800 && code <= 0xDFFF))) ||
            (extra == 3 && (code < 0x10000 || code > 0x10FFFF)))
            return (long)(p - text); /* overlong, a surrogate, or beyond Unicode */
        p += extra + 1;
    }
    return -1;
}

/* PythonFMU decodes the strings as UTF-8 and turns a failure into fmi2Fatal: checked here first. */
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[])
{
    Shim* shim = (Shim*)c;
    if (!shim || !shim->fmi2SetString) return fmi2Error;
    fmi2Status refusal = shim_refusal(shim, "fmi2SetString");
    if (refusal != fmi2OK) return refusal;
    char why[256];
    for (size_t i = 0; i < n; i++) {
        if (!v || !v[i]) {
            snprintf(why, sizeof why, "value %zu (value reference %u) is NULL", i, vr ? vr[i] : 0u);
            shim_log_error(shim, "fmi2SetString: %s; allowed: a UTF-8 string", why);
            return fmi2Error;
        }
        long at = shim_bad_utf8((const unsigned char*)v[i]);
        if (at >= 0) {
            snprintf(why, sizeof why, "the string for value reference %u is not UTF-8 (byte 0x%02x at offset %ld)",
                     vr ? vr[i] : 0u, ((const unsigned char*)v[i])[at], at);
            shim_log_error(shim, "fmi2SetString: %s; allowed: a UTF-8 string", why);
            return fmi2Error;
        }
    }
    shim->error_logged = 0;
    return shim_status(shim, shim->fmi2SetString(shim->inner, vr, n, v));
}
SHIM_FORWARD(fmi2GetFMUstate, (fmi2Component c, fmi2FMUstate* s), (shim->inner, s))
SHIM_FORWARD(fmi2SetFMUstate, (fmi2Component c, fmi2FMUstate s), (shim->inner, s))
SHIM_FORWARD(fmi2FreeFMUstate, (fmi2Component c, fmi2FMUstate* s), (shim->inner, s))
SHIM_FORWARD(fmi2SerializedFMUstateSize, (fmi2Component c, fmi2FMUstate s, size_t* n), (shim->inner, s, n))
SHIM_FORWARD(fmi2SerializeFMUstate, (fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n),
             (shim->inner, s, b, n))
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
