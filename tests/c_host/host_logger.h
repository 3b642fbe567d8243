/* The C hosts' logger: every message to stderr, the errors counted (a host checks a call logged one). */
#ifndef HOST_LOGGER_H
#define HOST_LOGGER_H

#include <stdarg.h>
#include <stdio.h>

static int errors_logged = 0;

#ifdef fmi2Functions_h
static void logger(fmi2ComponentEnvironment environment, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    va_list args;
    (void)environment, (void)category;
    if (status >= fmi2Error) ++errors_logged;
    va_start(args, message);
    fprintf(stderr, "[%s %d] ", name, status);
    vfprintf(stderr, message, args);
    fprintf(stderr, "\n");
    va_end(args);
}
#else
static void logger(fmi3InstanceEnvironment environment, fmi3Status status, fmi3String category, fmi3String message) {
    (void)category;
    if (status >= fmi3Error) ++errors_logged;
    fprintf(stderr, "[%s %d] %s\n", (const char *)environment, status, message);
}
#endif

#endif
