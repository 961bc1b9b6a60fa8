/* The CoSimulation integrator: Dormand-Prince 5(4) with error control and event location.
 *
 * It knows the generated model (model.h) and nothing of FMI or of the instance: it never
 * logs and never runs an event iteration. solver_advance integrates until the end of the
 * interval or the first changed relation and returns; the caller (instance.c) handles the
 * event and calls it again.
 */
#ifndef SMAROBOT_SOLVER_H
#define SMAROBOT_SOLVER_H

#include "model.h"

/* What the integrator carries from one call to the next: plain values, part of the FMU state. */
typedef struct {
    double h;                          /* the next internal step size; 0: estimate one */
    unsigned long n_steps, n_rejected; /* accepted and rejected internal steps */
} SolverMemory;

/* One integration job (one fmi2DoStep). */
typedef struct {
    double rtol, atol;
    double hmax;                       /* largest internal step; HUGE_VAL: no limit */
    unsigned long budget;              /* step attempts left; each attempt takes one */
    char why[256];                     /* the reason when solver_advance returns SOLVER_FAILED */
} SolverRun;

typedef enum { SOLVER_FAILED = -1, SOLVER_DONE = 0, SOLVER_EVENT = 1 } SolverResult;

/* Integrate the continuous states r[VR_STATE0...] from *t towards t_end with everything
 * else in r held constant. Returns SOLVER_DONE with *t = t_end, or SOLVER_EVENT with *t
 * and the states just past the earliest time at which a relation (indicator > 0) differs
 * from cond[] (the right end of the final bracket, so the indicator has changed side), or
 * SOLVER_FAILED with run->why set (*t is where it failed; the caller rolls back). */
SolverResult solver_advance(SolverRun *run, SolverMemory *m, double *t, double t_end, double *r,
                            const int *cond);

#endif
