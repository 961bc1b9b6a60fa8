/* The shared FMI 2.0 layer of every smarobot FMU.
 *
 * A generated model is a `config.h` (sizes, value references, the model token) and a
 * `model.c` (the variable table and the equations); everything FMI-facing lives in
 * this runtime: the call-sequence state machine and argument checks (fmi2_api.c), and
 * the co-simulation integrator with event location (solver.c).
 *
 * All real variables of an instance live in one array r[] indexed by value reference,
 * so get/set are table driven and cannot drift from modelDescription.xml, which is
 * rendered from the same spec as config.h and model.c.
 */
#ifndef SMAROBOT_FMU_H
#define SMAROBOT_FMU_H

#include <stddef.h>
#include "glibc_compat.h"
#include "config.h"
#include "fmi2Functions.h"

#define ALLOC_SIZE(n) ((n) > 0 ? (n) : 1)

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
} VarInfo;

/* What the generator provides (model.c). ------------------------------------------ */
extern const VarInfo MODEL_VARS[N_REALS];
extern const char *const EVENT_NAMES[ALLOC_SIZE(N_EVENTS)];
extern const int EVENT_DIRECTION[ALLOC_SIZE(N_EVENTS)];
extern const int JAC_ROW_VR[ALLOC_SIZE(N_JAC_ROWS)];   /* der(x)..., outputs... */
extern const int JAC_COL_VR[ALLOC_SIZE(N_JAC_COLS)];   /* x..., inputs... */

/* x are the continuous states, r all reals by value reference (parameters, inputs, memories). */
void model_derivatives(double time, const double *x, const double *r, double *dx);
void model_indicators(double time, const double *x, const double *r, double *z);
void model_computed(double time, const double *x, double *r);          /* outputs and locals into r */
int model_event_update(double time, double *x, double *r, const int *fired); /* 1 if a state was re-initialised */
void model_jacobian(double time, const double *x, const double *r, double *J); /* row-major */

/* The instance. ----------------------------------------------------------------------- */
typedef enum {
    S_START_END = 1 << 0, S_INSTANTIATED = 1 << 1, S_INIT_MODE = 1 << 2, S_EVENT_MODE = 1 << 3,
    S_CONT_TIME_MODE = 1 << 4, S_STEP_COMPLETE = 1 << 5, S_STEP_IN_PROGRESS = 1 << 6,
    S_STEP_FAILED = 1 << 7, S_STEP_CANCELED = 1 << 8, S_TERMINATED = 1 << 9, S_ERROR = 1 << 10,
    S_FATAL = 1 << 11
} ModelState;

enum { LOG_EVENTS = 1 << 0, LOG_WARNING = 1 << 1, LOG_ERROR = 1 << 2, LOG_ALL = 0x7 };

/* Everything an FMU state snapshot holds: plain values, no pointers, so a snapshot can
 * be serialised byte for byte and restored in another process running the same binary. */
typedef struct {
    double time;
    double r[N_REALS];
    int cond[ALLOC_SIZE(N_EVENTS)];   /* the relation indicator > 0, changed only at events */
    double h;                         /* last internal step size of the CS integrator */
    int failed;                       /* a numerical failure: only reset or a restored state helps */
    unsigned long n_steps, n_rejected, n_events;
} ModelData;

typedef struct {
    ModelData d;
    ModelState state;
    fmi2Type type;
    char name[128];
    fmi2CallbackFunctions cb;
    int logging_on;
    unsigned log_mask;
    int dirty;                        /* computed values (derivatives, outputs) are stale */
    int states_changed;               /* ME: an event re-initialised a continuous state */
    double start_time, stop_time;
    int stop_time_defined;
    double tolerance;                 /* from fmi2SetupExperiment, else solver.rtol */
    int tolerance_defined;
} ModelInstance;

/* Runtime services shared by fmi2_api.c and solver.c. */
void log_message(ModelInstance *c, fmi2Status status, unsigned category, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 4, 5)))
#endif
    ;
void ensure_computed(ModelInstance *c);
int event_iteration(ModelInstance *c, int *fired_any);     /* 0 on success */
int any_relation_changed(ModelInstance *c);
int cs_integrate(ModelInstance *c, double t_end);          /* 0 on success */

#endif
