/* numpy's default generator and its standard normal deviates (see noise.h). */
#include <math.h>

#include "noise.h"
#include "ziggurat_tables.h"

/* -- SeedSequence (numpy.random.bit_generator): a 4-word pool hashed from the seed's words ------ */
#define POOL_SIZE 4
#define INIT_A 0x43b0d7e5u
#define MULT_A 0x931e8875u
#define INIT_B 0x8b51f9ddu
#define MULT_B 0x58f38dedu
#define MIX_MULT_L 0xca01f9ddu
#define MIX_MULT_R 0x4973f715u
#define XSHIFT 16

static uint32_t hashmix(uint32_t value, uint32_t *hash_const) {
    value ^= *hash_const;
    *hash_const *= MULT_A;
    value *= *hash_const;
    return value ^ (value >> XSHIFT);
}

static uint32_t mix(uint32_t x, uint32_t y) {
    uint32_t result = MIX_MULT_L * x - MIX_MULT_R * y;
    return result ^ (result >> XSHIFT);
}

/* The first four 64-bit words of SeedSequence(seed).generate_state, for a seed of one 32-bit word. */
static void seed_words(uint32_t seed, uint64_t words[4]) {
    uint32_t pool[POOL_SIZE], hash_const = INIT_A, state[8];
    int i, j;
    for (i = 0; i < POOL_SIZE; ++i) pool[i] = hashmix(i == 0 ? seed : 0u, &hash_const);
    for (i = 0; i < POOL_SIZE; ++i)
        for (j = 0; j < POOL_SIZE; ++j)
            if (i != j) pool[j] = mix(pool[j], hashmix(pool[i], &hash_const));
    hash_const = INIT_B;
    for (i = 0; i < 8; ++i) {
        uint32_t value = pool[i % POOL_SIZE] ^ hash_const;
        hash_const *= MULT_B;
        value *= hash_const;
        state[i] = value ^ (value >> XSHIFT);
    }
    for (i = 0; i < 4; ++i) words[i] = (uint64_t)state[2 * i] | (uint64_t)state[2 * i + 1] << 32;
}

/* -- 128-bit arithmetic in 64-bit words (portable C99: no __int128) ------------------------------ */
#define MULTIPLIER_HIGH 2549297995355413924ull
#define MULTIPLIER_LOW 4865540595714422341ull

/* The high word of the 128-bit product a * b. */
static uint64_t multiply_high(uint64_t a, uint64_t b) {
    uint64_t a_low = a & 0xffffffffu, a_high = a >> 32, b_low = b & 0xffffffffu, b_high = b >> 32;
    uint64_t low = a_low * b_low, middle1 = a_high * b_low, middle2 = a_low * b_high;
    uint64_t carry = ((low >> 32) + (middle1 & 0xffffffffu) + (middle2 & 0xffffffffu)) >> 32;
    return a_high * b_high + (middle1 >> 32) + (middle2 >> 32) + carry;
}

/* state = state * multiplier + increment (mod 2^128). */
static void step(NoiseGenerator *g) {
    uint64_t high = multiply_high(g->state_low, MULTIPLIER_LOW) + g->state_high * MULTIPLIER_LOW +
                    g->state_low * MULTIPLIER_HIGH;
    uint64_t low = g->state_low * MULTIPLIER_LOW;
    g->state_low = low + g->increment_low;
    g->state_high = high + g->increment_high + (g->state_low < low);
}

void noise_seed(NoiseGenerator *g, uint32_t seed) {
    uint64_t words[4], low;
    seed_words(seed, words);
    /* PCG's seeding: increment = (sequence << 1) | 1; state = 0, step, add the initial state, step. */
    g->increment_high = words[2] << 1 | words[3] >> 63;
    g->increment_low = words[3] << 1 | 1u;
    g->state_high = g->state_low = 0;
    step(g);
    low = g->state_low + words[1];
    g->state_high += words[0] + (low < words[1]);
    g->state_low = low;
    step(g);
}

static uint64_t next64(NoiseGenerator *g) {
    uint64_t x;
    unsigned rotation;
    step(g);
    x = g->state_high ^ g->state_low;
    rotation = (unsigned)(g->state_high >> 58);
    return (x >> rotation) | (x << ((64u - rotation) & 63u));
}

static double next_double(NoiseGenerator *g) { return (double)(next64(g) >> 11) * (1.0 / 9007199254740992.0); }

/* -- numpy's ziggurat (random_standard_normal) ---------------------------------------------------- */
double noise_standard_normal(NoiseGenerator *g) {
    for (;;) {
        uint64_t r = next64(g), rabs;
        int index = (int)(r & 0xff), negative;
        double x;
        r >>= 8;
        negative = (int)(r & 1u);
        rabs = (r >> 1) & 0x000fffffffffffffull;
        x = (double)rabs * ZIGGURAT_W[index];
        if (negative) x = -x;
        if (rabs < ZIGGURAT_K[index]) return x; /* inside the rectangle: most draws end here */
        if (index == 0) {                       /* the tail beyond R */
            for (;;) {
                double xx = -ZIGGURAT_INVERSE_R * log1p(-next_double(g)), yy = -log1p(-next_double(g));
                if (yy + yy > xx * xx) return ((rabs >> 8) & 1u) ? -(ZIGGURAT_R + xx) : ZIGGURAT_R + xx;
            }
        }
        if ((ZIGGURAT_F[index - 1] - ZIGGURAT_F[index]) * next_double(g) + ZIGGURAT_F[index] < exp(-0.5 * x * x))
            return x;
    }
}
