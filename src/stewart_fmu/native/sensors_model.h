/* The native sensors' state between steps (model.h): the noise, the last lengths, the delay line. */
#ifndef SENSORS_MODEL_H
#define SENSORS_MODEL_H

#include "noise.h"

struct ModelState {
    NoiseGenerator generator;
    double previous_lengths[6]; /* the last measured leg lengths (m), for the rates from the lengths */
    int have_previous;
    int filled, newest;                       /* the delay line has its first measurement; where its newest is */
    double queue[MAX_DELAY + 1][N_CHANNELS]; /* a ring of the last delay_samples + 1 measurements */
};

#endif
