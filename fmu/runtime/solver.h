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
    int rejected;                      /* the last attempt was rejected: the next accepted one may not grow h */
    unsigned long n_steps, n_rejected; /* accepted and rejected internal steps */
} SolverMemory;

/* One integration job (one fmi2DoStep), over [t_begin, t_finish]. */
typedef struct {
    double rtol, atol;
    double hmax;                       /* largest internal step; HUGE_VAL: no limit */
    double t_begin, t_finish;
    unsigned long max_attempts;        /* internal step attempts allowed in the whole job */
    unsigned long attempts;            /* made so far (accepted and rejected) */
    char why[256];                     /* the reason when solver_advance returns SOLVER_FAILED */
} SolverRun;

typedef enum { SOLVER_FAILED = -1, SOLVER_DONE = 0, SOLVER_EVENT = 1 } SolverResult;

/* Integrate the continuous states r[VR_STATE0...] from *t towards t_end with everything
 * else in r held constant. Returns SOLVER_DONE with *t = t_end, or SOLVER_EVENT with *t
 * and the states just past the earliest time at which a relation (indicator > 0) differs
 * from cond[] (see solver_relation_changed; the states are normally those of a fresh step
 * to that time, see event_state in solver.c, and the indicator has changed side in them), or
 * SOLVER_FAILED with run->why set (*t is where it failed; the caller rolls back). */
SMAROBOT_INTERNAL SolverResult solver_advance(SolverRun *run, SolverMemory *m, double *t, double t_end, double *r,
                            const int *cond, double *band);

/* Relations during integration. band[i] > 0 is the hysteresis of indicator i after an
 * event (solver.c): its relation changes back only when it crosses -band (if cond) or
 * +band (if not); solver_advance clears the band once the indicator has left it on its
 * own side. band[i] = 0: the plain relation indicator > 0. */
SMAROBOT_INTERNAL int solver_relation_changed(int cond, double band, double z);

/* After an event at t: band[i] for every changed[i], BAND_FACTOR (0.1) times the largest
 * change of indicator i when the states move by their tolerance (atol + rtol |x|) one at
 * a time, summed. */
SMAROBOT_INTERNAL void solver_set_bands(double rtol, double atol, double t, const double *r, const int *changed,
                                         double *band);

/* Put every continuous state with declared bounds into [min, max]; 1 if one moved. */
SMAROBOT_INTERNAL int solver_project(double *x);

#endif
