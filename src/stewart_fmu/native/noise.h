/* White Gaussian noise as numpy makes it: numpy.random.default_rng(seed).standard_normal(), in C.
 *
 * The generator is numpy's PCG64 (128-bit LCG, XSL-RR output) seeded through numpy's
 * SeedSequence; the normal deviates are numpy's ziggurat, with numpy's own tables
 * (ziggurat_tables.h, taken from numpy's library at build time). The same seed gives the same
 * numbers as the PythonFMU twins' numpy generator, bit for bit.
 */
#ifndef NATIVE_NOISE_H
#define NATIVE_NOISE_H

#include <stdint.h>

/* PCG64's state and increment, 128 bits each as high and low words. */
typedef struct {
    uint64_t state_high, state_low, increment_high, increment_low;
} NoiseGenerator;

/* As numpy.random.default_rng(seed) (seed < 2^32). */
void noise_seed(NoiseGenerator *generator, uint32_t seed);
/* The next deviate of numpy's Generator.standard_normal. */
double noise_standard_normal(NoiseGenerator *generator);

#endif
