/* The native disturbance's state between steps (model.h). */
#ifndef DISTURBANCE_MODEL_H
#define DISTURBANCE_MODEL_H

#include "noise.h"

struct ModelState {
    NoiseGenerator generator; /* the random profile's white noise */
    double filtered[6];       /* its low-pass state (unit variance once settled) */
};

#endif
