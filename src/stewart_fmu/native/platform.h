/* The platform's parameters in a native FMU that has them (the plant, the PID): the parameter
 * vector of the generated functions and the checks of PlatformParameters and the platform model.
 */
#ifndef NATIVE_PLATFORM_H
#define NATIVE_PLATFORM_H

#include "model.h"

/* The model's parameter vector: the defaults, with every variable that is a parameter written in. */
void platform_parameters(const double *values, double *p);
/* The parameters' ranges and relations, and no leg vertical at home (`home_legs`: p -> 3x6 leg vectors; NULL
   for a model that does not check it, as the NMPC's Python twin does not). */
int platform_check(Core *core, const char *call, ModelFunction home_legs);
/* The first leg (0 .. 5) whose length (m) is outside the stroke [L_min, L_max], or -1. */
int platform_outside_stroke(const double *values, const double *lengths);

#define STROKE_MESSAGE "leg %d (L%d) length %.6g m is outside the stroke [%g, %g] m%s"

#endif
