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

/* trunc(x) modulo 2^64, as Python's int(x) & (2**64 - 1), for every double: a cast of a
 * double outside the range of int64_t is undefined behaviour, so large values are
 * reduced with fmod (exact) first. Not finite: 0 (the Python twin raises there). */
static inline uint64_t smarobot_u64(double x) {
    const double two63 = 9223372036854775808.0, two64 = 18446744073709551616.0;
    if (!isfinite(x)) return 0;
    if (x > -two63 && x < two63) return (uint64_t)(int64_t)x;
    x = fmod(x, two64);                      /* |x| >= 2^63: an integer, fmod is exact */
    if (x < 0) x += two64;                   /* a multiple of 2^11 in (0, 2^64): exact */
    return x >= two64 ? 0 : (uint64_t)x;     /* [0, 2^64) converts to uint64_t */
}

/* Standard-normal pseudo-random number for (seed, k): splitmix64 + Box-Muller. */
static inline double smarobot_gauss_noise(double seed, double k) {
    uint64_t base = ((smarobot_u64(seed) & 0xFFFFFFFFULL) << 32) ^ smarobot_u64(k);
    double u1 = (double)((smarobot_splitmix64(base) >> 11) + 1) * 0x1p-53;
    double u2 = (double)(smarobot_splitmix64(base ^ 0xD1B54A32D192ED03ULL) >> 11) * 0x1p-53;
    return sqrt(-2.0 * log(u1)) * cos(2.0 * M_PI * u2);
}

/* 1 for x >= 0, else 0: the derivative of maximum/minimum. */
static inline double smarobot_step(double x) { return x >= 0 ? 1.0 : 0.0; }

/* heating where the branch memory is 1 (> 0.5), else cooling. A macro, so that only the branch
 * taken is evaluated (a function's arguments are all evaluated before the call). */
#define smarobot_on_branch(branch, heating, cooling) ((branch) > 0.5 ? (heating) : (cooling))
#endif
