/* C twins of the functions in models/functions.py; the same numbers as the Python side. */
#ifndef SMAROBOT_FUNCTIONS_H
#define SMAROBOT_FUNCTIONS_H
#include <math.h>
#include <stdint.h>

static inline uint64_t smarobot_splitmix64(uint64_t x) {
    x += 0x9E3779B97F4A7C15ULL;
    x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ULL;
    x = (x ^ (x >> 27)) * 0x94D049BB133111EBULL;
    return x ^ (x >> 31);
}

/* Standard-normal pseudo-random number for (seed, k): splitmix64 + Box-Muller. */
static inline double smarobot_gauss_noise(double seed, double k) {
    uint64_t base = (((uint64_t)(int64_t)seed & 0xFFFFFFFFULL) << 32) ^ (uint64_t)(int64_t)k;
    double u1 = (double)((smarobot_splitmix64(base) >> 11) + 1) * 0x1p-53;
    double u2 = (double)(smarobot_splitmix64(base ^ 0xD1B54A32D192ED03ULL) >> 11) * 0x1p-53;
    return sqrt(-2.0 * log(u1)) * cos(2.0 * M_PI * u2);
}

/* 1 for x >= 0, else 0: the derivative of maximum/minimum. */
static inline double smarobot_step(double x) { return x >= 0 ? 1.0 : 0.0; }
#endif
