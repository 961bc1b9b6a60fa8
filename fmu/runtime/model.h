/* The generated model, as the runtime sees it.
 *
 * A generated model is a `config.h` (sizes, value references, the model token) and a
 * `model.c` (the variable table and the equations). The runtime depends one way:
 *
 *     fmi2_api.c  (FMI functions: call sequence, argument checks)       fmi2_api.h is fmi2Functions.h
 *     or fmi3_api.c (the same for FMI 3.0, over the same instance)     fmi3Functions.h
 *       -> instance.c (instance, logging, values, events, FMU state)    instance.h
 *         -> solver.c (Dormand-Prince 5(4), event location)            solver.h
 *           -> model.c (generated equations)                            model.h (this file)
 *
 * All real variables of an instance live in one array r[] indexed by value reference,
 * so get/set are table driven and cannot drift from modelDescription.xml, which is
 * rendered from the same spec as config.h and model.c.
 */
#ifndef SMAROBOT_MODEL_H
#define SMAROBOT_MODEL_H

#include <stddef.h>
#include "glibc_compat.h"
#include "config.h"

#define ALLOC_SIZE(n) ((n) > 0 ? (n) : 1)

/* Everything of the runtime and the model is internal to the binary: only the fmi2*
 * functions (declared FMI2_Export by fmi2Functions.h) are exported. Marked here in the
 * sources, not by a compiler flag, so that any build of sources/ (fmpy compile, CMake, a
 * plain cc) gives the same 44 exported symbols (an FMI 3.0 build: the 75 fmi3* functions). */
#if defined(__GNUC__) && !defined(_WIN32)
#define SMAROBOT_INTERNAL __attribute__((visibility("hidden")))
#else
#define SMAROBOT_INTERNAL
#endif

/* Strict C99 has no M_PI & co.; SymPy's C printer uses them. */
#ifndef M_PI
#define M_E        2.7182818284590452354
#define M_LOG2E    1.4426950408889634074
#define M_LOG10E   0.43429448190325182765
#define M_LN2      0.69314718055994530942
#define M_LN10     2.30258509299404568402
#define M_PI       3.14159265358979323846
#define M_PI_2     1.57079632679489661923
#define M_PI_4     0.78539816339744830962
#define M_1_PI     0.31830988618379067154
#define M_2_PI     0.63661977236758134308
#define M_2_SQRTPI 1.12837916709551257390
#define M_SQRT2    1.41421356237309504880
#define M_SQRT1_2  0.70710678118654752440
#endif

typedef enum {
    VK_PARAMETER, VK_INPUT, VK_STATE, VK_DERIVATIVE, VK_MEMORY, VK_OUTPUT, VK_LOCAL
} VarKind;

typedef struct {
    const char *name;
    const char *unit;
    VarKind kind;
    double start;
    double min;   /* -HUGE_VAL when unbounded */
    double max;   /* +HUGE_VAL when unbounded */
    int tunable;  /* parameters: settable after initialisation (CS between steps, ME in event mode) */
} VarInfo;

SMAROBOT_INTERNAL extern const VarInfo MODEL_VARS[N_REALS];
SMAROBOT_INTERNAL extern const char *const EVENT_NAMES[ALLOC_SIZE(N_EVENTS)];
SMAROBOT_INTERNAL extern const int EVENT_DIRECTION[ALLOC_SIZE(N_EVENTS)];
/* 1 where event indicator i reads continuous state j (its expression holds the symbol): a state
 * it does not read cannot change its value, bit for bit (the solver skips such perturbations). */
SMAROBOT_INTERNAL extern const unsigned char INDICATOR_STATES[ALLOC_SIZE(N_EVENTS)][ALLOC_SIZE(N_STATES)];
SMAROBOT_INTERNAL extern const int JAC_ROW_VR[ALLOC_SIZE(N_JAC_ROWS)];   /* der(x)..., outputs... */
SMAROBOT_INTERNAL extern const int JAC_COL_VR[ALLOC_SIZE(N_JAC_COLS)];   /* x..., inputs... */

/* x are the continuous states, r all reals by value reference (parameters, inputs, memories). */
SMAROBOT_INTERNAL void model_derivatives(double time, const double *x, const double *r, double *dx);
/* The subexpressions of the derivatives and of the indicators that read only parameters, inputs
 * and memories: constant while the solver integrates (it holds them), so it computes them once
 * per call (model_constants) and evaluates the rest at every stage (the *_with functions). The
 * values are those of model_derivatives and model_indicators, bit for bit. */
typedef struct {
    double der[ALLOC_SIZE(N_DERIVATIVE_CONSTANTS)];
    double ind[ALLOC_SIZE(N_INDICATOR_CONSTANTS)];
} ModelConstants;
SMAROBOT_INTERNAL void model_constants(const double *r, ModelConstants *k);
SMAROBOT_INTERNAL void model_derivatives_with(double time, const double *x, const double *r, const ModelConstants *k,
                                              double *dx);
SMAROBOT_INTERNAL void model_indicators_with(double time, const double *x, const double *r, const ModelConstants *k,
                                             double *z);
SMAROBOT_INTERNAL void model_indicators(double time, const double *x, const double *r, double *z);
/* Indicator i alone, the same value as model_indicators' z[i], bit for bit (its own share of the
 * common subexpressions): what locating one crossing needs. */
SMAROBOT_INTERNAL double model_indicator_with(int i, double time, const double *x, const double *r,
                                             const ModelConstants *k);
SMAROBOT_INTERNAL void model_computed(double time, const double *x, double *r);   /* outputs and locals into r */
/* 1 if a state was re-initialised */
SMAROBOT_INTERNAL int model_event_update(double time, double *x, double *r, const int *fired);
SMAROBOT_INTERNAL void model_jacobian(double time, const double *x, const double *r, double *J); /* row-major */
SMAROBOT_INTERNAL extern const char *const CLOCK_NAMES[ALLOC_SIZE(N_CLOCKS)];   /* the sampled blocks */
SMAROBOT_INTERNAL extern const int CLOCK_COUNTER_VR[ALLOC_SIZE(N_CLOCKS)];      /* memory: samples taken so far */
/* Sampled blocks: clock j ticks at offset[j] + k period[j]; the updates of the clocks with due[j]
 * (counters included) are evaluated from pre() values and assigned at once. */
SMAROBOT_INTERNAL void model_clock_timing(const double *r, double *period, double *offset);
/* 1 if a state was re-initialised */
SMAROBOT_INTERNAL int model_sample_update(double time, double *x, double *r, const int *due);

#endif
