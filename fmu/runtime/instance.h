/* The instance of an FMU: its values, logging, event iteration, the CoSimulation step
 * and FMU state snapshots. fmi2_api.c (or fmi3_api.c, through these FMI 2 types) calls
 * it; it calls the solver and the model (see model.h for the direction of the dependencies).
 */
#ifndef SMAROBOT_INSTANCE_H
#define SMAROBOT_INSTANCE_H

#include "fmi2Functions.h"
#include "solver.h"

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
    double band[ALLOC_SIZE(N_EVENTS)];/* CS: hysteresis after an event (solver.h); 0: none */
    SolverMemory solver;              /* CS: step size and step counts */
    int failed;                       /* a numerical failure: only reset or a restored state helps */
    unsigned long n_events;
} ModelData;

typedef struct StateBox StateBox;   /* an FMU state made by an instance (instance.c) */

typedef struct {
    ModelData d;
    StateBox *states;                 /* the FMU states this instance made, to check a handle before using it */
    unsigned long long token;         /* this instance's token, carried by each of its states */
    ModelState state;
    fmi2Type type;
    char name[128];
    fmi2CallbackFunctions cb;
    unsigned log_mask;
    int dirty;                        /* computed values (derivatives, outputs) are stale */
    int states_changed;               /* ME: an event re-initialised a continuous state */
    double start_time, stop_time;
    int stop_time_defined;
    double tolerance;                 /* from fmi2SetupExperiment, else solver.rtol */
    int tolerance_defined;
    int fmi3;                         /* made by fmi3Instantiate* (messages name the FMI 3 functions) */
} ModelInstance;

/* Lifecycle. instance_new copies the callbacks and name of the probe; NULL: out of memory. */
SMAROBOT_INTERNAL ModelInstance *instance_new(const ModelInstance *probe);
SMAROBOT_INTERNAL void instance_free(ModelInstance *c);
SMAROBOT_INTERNAL void instance_reset(ModelInstance *c);            /* start values, time 0 */

/* Logging: to the importer's logger if the category is enabled (errors always are). */
SMAROBOT_INTERNAL void log_message(ModelInstance *c, fmi2Status status, unsigned category, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 4, 5)))
#endif
    ;

/* Values. */
SMAROBOT_INTERNAL const char *instance_state_name(ModelState s);
/* The checks and the assignment of fmi2SetReal / fmi3SetFloat64 (`fn` and `type` name them in messages):
 * 0, or -1 with a log message and nothing changed. */
SMAROBOT_INTERNAL int instance_set_reals(ModelInstance *c, const char *fn, const char *type, const unsigned int *vr,
                                         size_t nvr, const double *value);
SMAROBOT_INTERNAL void ensure_computed(ModelInstance *c);   /* derivatives, outputs, locals of the current state */
SMAROBOT_INTERNAL int first_non_finite(ModelInstance *c);   /* first computed variable that is not finite, or -1 */

/* fmi2GetDirectionalDerivative / fmi3GetDirectionalDerivative (`fn` names it): out = J seed for the
 * unknowns (state derivatives, outputs) and knowns (states, inputs) at the current values; 0, or -1
 * with a log message and nothing written. */
SMAROBOT_INTERNAL int instance_directional_derivative(ModelInstance *c, const char *fn, const unsigned int *unknowns,
                                                      size_t n_unknowns, const unsigned int *knowns, size_t n_knowns,
                                                      const double *seed, double *out);

/* Events. */
/* 0, or -1 with a log message if one is not finite */
SMAROBOT_INTERNAL int instance_indicators(ModelInstance *c, double *z);
SMAROBOT_INTERNAL void init_relations(ModelInstance *c);
SMAROBOT_INTERNAL int any_relation_changed(ModelInstance *c);
SMAROBOT_INTERNAL int event_iteration(ModelInstance *c);            /* 0 on success, -1 with a log message */

/* Time events of sampled blocks (Modelica's sample(offset, period)). An event instant is:
 * the event iteration (pending state events), then every clock whose instant is due takes
 * its sample (all updates from pre() values, at once), then the event iteration again. */
#define SAMPLE_TOL 1e-9                           /* relative: an instant this close to time is due */
SMAROBOT_INTERNAL int samples_start(ModelInstance *c);              /* at initialisation: check periods, first sample at/after d.time */
SMAROBOT_INTERNAL double next_sample_time(const ModelInstance *c);  /* earliest next sample instant; HUGE_VAL without clocks */
SMAROBOT_INTERNAL int sample_due(const ModelInstance *c);           /* 1 if a sample instant is due at d.time (or was passed) */
SMAROBOT_INTERNAL int event_instant(ModelInstance *c);              /* 0 on success, -1 with a log message */

/* fmi2DoStep / fmi3DoStep after the call-sequence check: the step of h from the communication point
 * (which must be the FMU's time); 0, or -1 with a log message: a misuse changes nothing, a failure of
 * the integration rolls back to the communication point and puts the instance in the Error state. */
SMAROBOT_INTERNAL int instance_do_step(ModelInstance *c, double point, double h);

/* FMU state snapshots (fmu_state.c): a ModelData in memory, behind the instance's token, listed by the
 * instance that made it; a handle is looked up in that list (by address, nothing read through it) before
 * it is used, so a state of another instance or FMU, freed or made up, is refused. Serialised: the
 * ModelData behind a header with a hash of the instantiation token; a deserialized state whose time or
 * values are not finite, or whose parameters and inputs leave their declared ranges, is refused.
 * The FMU-state functions of either API after its call-sequence check, `fn` naming it in messages:
 * 0, or -1 with a log message and nothing changed. */
SMAROBOT_INTERNAL int fmu_state_get(ModelInstance *c, const char *fn, void **state);   /* *state NULL: a new one */
SMAROBOT_INTERNAL int fmu_state_set(ModelInstance *c, const char *fn, void *state);
SMAROBOT_INTERNAL int fmu_state_free(ModelInstance *c, const char *fn, void **state);
SMAROBOT_INTERNAL int fmu_state_size(ModelInstance *c, const char *fn, void *state, size_t *size);
SMAROBOT_INTERNAL int fmu_state_serialize(ModelInstance *c, const char *fn, void *state, fmi2Byte *out, size_t size);
SMAROBOT_INTERNAL int fmu_state_deserialize(ModelInstance *c, const char *fn, const fmi2Byte *in, size_t size,
                                            void **state);
SMAROBOT_INTERNAL void instance_states_free(ModelInstance *c);   /* all of an instance's (fmi2FreeInstance) */

#endif
