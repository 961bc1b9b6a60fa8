/* Dormand-Prince 5(4) with error control (Hairer's DOPRI5 tableau, FSAL) and its
 * 4th-order continuous extension for event location; see solver.h for the contract.
 *
 * After every accepted step the relations (indicator > 0) are compared with the
 * indicators at the step end; the dense output inside the step is evaluated only where
 * the indicators' values and rates at both ends predict a crossing and return (a bounce,
 * first_event). The earliest crossing is located on the dense output with the Illinois
 * method. Cost per step: one indicator evaluation at the end and one for the rates. The
 * state at an event comes from a fresh step to it (event_state): the dense output is not
 * error controlled across the kink or jump that the event usually marks.
 *
 * No chatter: after an event the indicators whose relation changed get a hysteresis band,
 * the change of the indicator that a tolerance-sized error of the states can cause
 * (solver_set_bands). Until the indicator has left the band on its new side, it must
 * cross the band on the other side, not zero, to change back: an event whose update
 * leaves its indicator at zero, or integration error near the switching surface, cannot
 * re-fire it. The band shrinks with the tolerances, so results still converge.
 *
 * Tolerances: rtol and atol in a weighted RMS norm.
 *
 * Step-size control (next_step, rejected_step): the error-per-step rule err^-0.2 in
 * [0.2 h, 5 h], with two of Hairer's safeguards for a right-hand side that is not smooth: no
 * growth on the step accepted right after a rejection, and, when the same step is rejected a
 * second time, the reduction from the order the two errors show instead of the smooth q = 5.
 * The SoftRobot's right-hand side has kinks that mark no event (the SMA-2 stop's max(q, 0) and
 * clip, the tendon's oscillation reversing q many times a second): there the error of a step
 * grows like h or h^2 (docs/fmu.md, "Integrator"). Built with -DSMAROBOT_SOLVER_LEGACY_STEP the
 * controller is the plain rule of earlier versions, for the benchmark's comparison.
 *
 * Declared bounds hold exactly: after every accepted step (and at a located event) each
 * state with a declared min/max is projected into it, so a bounded state never reports a
 * value outside its range (the integration error itself is not changed by this).
 *
 * Work is bounded: a job allows run->max_attempts step attempts; from 1024 attempts on,
 * at every doubling, the attempts so far are extrapolated over the whole interval and the
 * job fails at once if that would exceed RATE_MARGIN times the limit (a communication step
 * of 1e308 s fails after about a thousand steps, not after the whole budget).
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "solver.h"

#define NX ALLOC_SIZE(N_STATES)
#define NZ ALLOC_SIZE(N_EVENTS)
#define RATE_MARGIN 100.0
/* The hysteresis band in units of the indicator change a tolerance-sized error of the
 * states causes. The actual integration error is mostly well below the tolerance: on the
 * SoftRobot at its loosest tolerances a tenth still suppresses every re-firing (137 events
 * in 700 s), a hundredth does not (1321), and the full change (62) costs accuracy at loose
 * tolerances (a 1.4 MPa hysteresis of the tendon's taut/slack switch at rtol 1e-3). */
#define BAND_FACTOR 0.1

/* Dormand-Prince 5(4) */
static const double C2 = 1.0 / 5, C3 = 3.0 / 10, C4 = 4.0 / 5, C5 = 8.0 / 9;
static const double A21 = 1.0 / 5;
static const double A31 = 3.0 / 40, A32 = 9.0 / 40;
static const double A41 = 44.0 / 45, A42 = -56.0 / 15, A43 = 32.0 / 9;
static const double A51 = 19372.0 / 6561, A52 = -25360.0 / 2187, A53 = 64448.0 / 6561, A54 = -212.0 / 729;
static const double A61 = 9017.0 / 3168, A62 = -355.0 / 33, A63 = 46732.0 / 5247, A64 = 49.0 / 176,
                    A65 = -5103.0 / 18656;
static const double A71 = 35.0 / 384, A73 = 500.0 / 1113, A74 = 125.0 / 192, A75 = -2187.0 / 6784,
                    A76 = 11.0 / 84;
static const double E1 = 71.0 / 57600, E3 = -71.0 / 16695, E4 = 71.0 / 1920, E5 = -17253.0 / 339200,
                    E6 = 22.0 / 525, E7 = -1.0 / 40;
static const double D1 = -12715105075.0 / 11282082432.0, D3 = 87487479700.0 / 32700410799.0,
                    D4 = -10690763975.0 / 1880347072.0, D5 = 701980252875.0 / 199316789632.0,
                    D6 = -1453857185.0 / 822651844.0, D7 = 69997945.0 / 29380423.0;

typedef struct {
    double t0, h;
    double c1[NX], c2[NX], c3[NX], c4[NX], c5[NX];
} Dense;

static void dense_eval(const Dense *dn, double t, double *y) {
    double th = dn->h > 0 ? (t - dn->t0) / dn->h : 1.0, th1 = 1.0 - th;
    for (int i = 0; i < N_STATES; i++)
        y[i] = dn->c1[i] + th * (dn->c2[i] + th1 * (dn->c3[i] + th * (dn->c4[i] + th1 * dn->c5[i])));
}

/* How the model is evaluated (model.h): the parts that read only r once per solver_advance
 * (ModelConstants; r is held while integrating), one indicator alone where one is needed. Built
 * with -DSMAROBOT_SOLVER_LEGACY_EVAL everything is evaluated in every call, as in earlier
 * versions, for the benchmark's comparison (bench/bench_loop_fmu.py); the values are the same,
 * bit for bit, either way. */
#ifdef SMAROBOT_SOLVER_LEGACY_EVAL
static void derivatives(double t, const double *x, const double *r, const ModelConstants *k, double *dx) {
    (void)k;
    model_derivatives(t, x, r, dx);
}
static void indicators(double t, const double *x, const double *r, const ModelConstants *k, double *z) {
    (void)k;
    model_indicators(t, x, r, z);
}
static double indicator(int i, double t, const double *x, const double *r, const ModelConstants *k) {
    double z[ALLOC_SIZE(N_EVENTS)];
    (void)k;
    model_indicators(t, x, r, z);
    return z[i];
}
#define READS(i, j) 1
#else
#define derivatives model_derivatives_with
#define indicators model_indicators_with
#define indicator model_indicator_with
#define READS(i, j) INDICATOR_STATES[i][j]
#endif

int solver_project(double *x) {
    int moved = 0;
    for (int i = 0; i < N_STATES; i++) {
        const VarInfo *v = &MODEL_VARS[VR_STATE0 + i];
        if (x[i] < v->min) x[i] = v->min, moved = 1;
        else if (x[i] > v->max) x[i] = v->max, moved = 1;
    }
    return moved;
}

/* The dense output at t, projected into the declared bounds: what events see. */
static void dense_state(const Dense *dn, double t, double *y) {
    dense_eval(dn, t, y);
    solver_project(y);
}

static double wrms(const double *v, const double *x0, const double *x1, double rtol, double atol) {
    double s = 0.0;
    if (N_STATES == 0) return 0.0;
    for (int i = 0; i < N_STATES; i++) {
        double sk = atol + rtol * fmax(fabs(x0[i]), fabs(x1 ? x1[i] : x0[i]));
        s += (v[i] / sk) * (v[i] / sk);
    }
    return sqrt(s / N_STATES);
}

static int all_finite(const double *v, int n) {
    for (int i = 0; i < n; i++)
        if (!isfinite(v[i])) return 0;
    return 1;
}

static int too_small(double h, double t) { return !(h > 1e-14 * fmax(1.0, fabs(t))); }

static SolverResult fail(SolverRun *run, const char *why) {
    snprintf(run->why, sizeof run->why, "%s", why);
    return SOLVER_FAILED;
}

#define SAFETY 0.9
#define ERR_TARGET 0.5            /* a step retried from the order its errors show aims at this error */

/* The next step size after an accepted step h with error err (<= 1): not larger than h right
 * after a rejection (Hairer's rule: the rejection has just shown where the error outgrows h^5). */
static double next_step(const SolverMemory *m, double h, double err) {
    double fac = SAFETY * pow(fmax(err, 1e-10), -0.2);
#ifdef SMAROBOT_SOLVER_LEGACY_STEP
    (void)m;
#else
    if (m->rejected) fac = fmin(fac, 1.0);
#endif
    return h * fmin(5.0, fmax(0.2, fac));
}

/* The step size to retry with after step h was rejected with error err (> 1); prev_h, prev_err:
 * the attempt rejected just before it from the same point, or prev_h = 0. A second rejection
 * shows the order q of the error (err ~ h^q: 1 to 2 across a kink, not 5), and the retry aims at
 * ERR_TARGET on it; the plain rule err^-0.2 would need up to nine attempts to get under a kink. */
static double rejected_step(double h, double err, double prev_h, double prev_err) {
#ifndef SMAROBOT_SOLVER_LEGACY_STEP
    if (prev_h > h && prev_err > err) {
        double q = fmin(5.0, fmax(1.0, log(prev_err / err) / log(prev_h / h)));
        return h * fmax(0.1, fmin(SAFETY, pow(ERR_TARGET / err, 1.0 / q)));
    }
#else
    (void)prev_h, (void)prev_err;
#endif
    return h * fmax(0.1, SAFETY * pow(err, -0.2));
}

#define STEP_UNDERFLOW "the step size fell below 1e-14 (stiff, discontinuous or non-finite derivatives)"

/* Hairer's starting step estimate. */
static double initial_step(double t, const double *x, const double *f0, const double *r, const ModelConstants *fixed,
                           double rtol, double atol, double hmax) {
    double y1[NX], f1[NX], diff[NX];
    double d0 = wrms(x, x, NULL, rtol, atol), d1 = wrms(f0, x, NULL, rtol, atol);
    double h0 = (d0 < 1e-5 || d1 < 1e-5) ? 1e-6 : 0.01 * d0 / d1;
    h0 = fmin(h0, hmax);
    for (int i = 0; i < N_STATES; i++) y1[i] = x[i] + h0 * f0[i];
    derivatives(t + h0, y1, r, fixed, f1);
    for (int i = 0; i < N_STATES; i++) diff[i] = f1[i] - f0[i];
    double d2 = wrms(diff, x, NULL, rtol, atol) / h0, dm = fmax(d1, d2);
    double h1 = dm <= 1e-15 ? fmax(1e-6, h0 * 1e-3) : pow(0.01 / dm, 0.2);
    double h = fmin(fmin(100 * h0, h1), hmax);
    return isfinite(h) && h > 0 ? h : 0.0;   /* 0: the estimate overflowed; the caller fails */
}

/* One Dormand-Prince step of size h from (t, x) with k1 = f(t, x): the solution y1, its
 * derivative k7 (FSAL), the dense output over [t, t + h] and the weighted error. */
static double dopri5_step(double t, double h, const double *x, const double *k1, const double *r,
                          const ModelConstants *fixed, double rtol, double atol, double *y1, double *k7, Dense *dn) {
    double k2[NX], k3[NX], k4[NX], k5[NX], k6[NX], yt[NX], err_v[NX];
    for (int i = 0; i < N_STATES; i++) yt[i] = x[i] + h * A21 * k1[i];
    derivatives(t + C2 * h, yt, r, fixed, k2);
    for (int i = 0; i < N_STATES; i++) yt[i] = x[i] + h * (A31 * k1[i] + A32 * k2[i]);
    derivatives(t + C3 * h, yt, r, fixed, k3);
    for (int i = 0; i < N_STATES; i++) yt[i] = x[i] + h * (A41 * k1[i] + A42 * k2[i] + A43 * k3[i]);
    derivatives(t + C4 * h, yt, r, fixed, k4);
    for (int i = 0; i < N_STATES; i++)
        yt[i] = x[i] + h * (A51 * k1[i] + A52 * k2[i] + A53 * k3[i] + A54 * k4[i]);
    derivatives(t + C5 * h, yt, r, fixed, k5);
    for (int i = 0; i < N_STATES; i++)
        yt[i] = x[i] + h * (A61 * k1[i] + A62 * k2[i] + A63 * k3[i] + A64 * k4[i] + A65 * k5[i]);
    derivatives(t + h, yt, r, fixed, k6);
    for (int i = 0; i < N_STATES; i++)
        y1[i] = x[i] + h * (A71 * k1[i] + A73 * k3[i] + A74 * k4[i] + A75 * k5[i] + A76 * k6[i]);
    derivatives(t + h, y1, r, fixed, k7);
    for (int i = 0; i < N_STATES; i++)
        err_v[i] = h * (E1 * k1[i] + E3 * k3[i] + E4 * k4[i] + E5 * k5[i] + E6 * k6[i] + E7 * k7[i]);
    dn->t0 = t, dn->h = h;
    for (int i = 0; i < N_STATES; i++) {
        double ydiff = y1[i] - x[i], bspl = h * k1[i] - ydiff;
        dn->c1[i] = x[i];
        dn->c2[i] = ydiff;
        dn->c3[i] = bspl;
        dn->c4[i] = ydiff - h * k7[i] - bspl;
        dn->c5[i] = h * (D1 * k1[i] + D3 * k3[i] + D4 * k4[i] + D5 * k5[i] + D6 * k6[i] + D7 * k7[i]);
    }
    double err = wrms(err_v, x, y1, rtol, atol);
    return isfinite(err) && all_finite(k7, N_STATES) ? err : 1e10;
}

/* The level indicator i must cross to change its relation during integration: 0, or
 * the hysteresis band beyond zero on the other side while the guard is set. */
static double threshold(int cond, double band) { return band > 0 ? (cond ? -band : band) : 0.0; }

int solver_relation_changed(int cond, double band, double z) { return (z - threshold(cond, band) > 0) != cond; }

/* acc[i] for every indicator i with need[i]: the largest change of indicator i when the states
 * move by their tolerance (atol + rtol |x|) one at a time, summed (finite differences at (t, x)).
 * Only the states it reads are moved (INDICATOR_STATES: the others do not change it, bit for
 * bit), and it is evaluated alone (model_indicator_with): an event usually needs one indicator of
 * a few states. The acc of an indicator not needed is 0. */
static void tolerance_change(double rtol, double atol, double t, const double *x0, const double *r,
                             const ModelConstants *fixed, const int *need, double *acc) {
    double x[NX];
    memcpy(x, x0, sizeof(double) * N_STATES);
    for (int i = 0; i < N_EVENTS; i++) {
        acc[i] = 0.0;
        if (!need[i]) continue;
        double z0 = indicator(i, t, x, r, fixed);
        for (int j = 0; j < N_STATES; j++) {
            if (!READS(i, j)) continue;
            double save = x[j], d = atol + rtol * fabs(save);
            x[j] = save + d;
            double zp = indicator(i, t, x, r, fixed);
            x[j] = save - d;
            double zm = indicator(i, t, x, r, fixed);
            x[j] = save;
            acc[i] += fmax(fabs(zp - z0), fabs(zm - z0));
        }
    }
}

void solver_set_bands(double rtol, double atol, double t, const double *r, const int *changed, double *band) {
    double acc[NZ];
    ModelConstants fixed;
    model_constants(r, &fixed);
    tolerance_change(rtol, atol, t, r + VR_STATE0, r, &fixed, changed, acc);
    for (int i = 0; i < N_EVENTS; i++)
        if (changed[i]) band[i] = isfinite(acc[i]) ? BAND_FACTOR * acc[i] : 0.0;
}

/* Earliest time in (a, b] at which indicator i has crossed its threshold (Illinois on the
 * dense output; the right end of the final bracket, so the relation has changed there). */
static double locate_crossing(const Dense *dn, const double *r, const ModelConstants *fixed, int i, int cond,
                              double thr, double a, double b, double ga, double gb) {
    double y[NX];
    double tol = 1e-13 * fmax(1.0, fabs(b));
    int side = 0;
    for (int it = 0; it < 200 && b - a > tol; it++) {
        double tm = gb != ga ? a - ga * (b - a) / (gb - ga) : 0.5 * (a + b);
        if (!(tm > a && tm < b)) tm = 0.5 * (a + b);
        dense_state(dn, tm, y);
        double g = indicator(i, tm, y, r, fixed) - thr;
        if ((g > 0) != cond) {
            b = tm, gb = g;
            if (side == 1) ga *= 0.5;
            side = 1;
        } else {
            a = tm, ga = g;
            if (side == -1) gb *= 0.5;
            side = -1;
        }
    }
    return b;
}

/* Locate every indicator whose relation changed between (ta, za) and (tb, zb); the earliest time. */
static double earliest(const Dense *dn, const double *r, const ModelConstants *fixed, const int *cond,
                       const double *band, double ta, const double *za, double tb, const double *zb) {
    double te = HUGE_VAL;
    for (int i = 0; i < N_EVENTS; i++)
        if (solver_relation_changed(cond[i], band[i], zb[i])) {
            double thr = threshold(cond[i], band[i]);
            double ti = locate_crossing(dn, r, fixed, i, cond[i], thr, ta, tb, za[i] - thr, zb[i] - thr);
            if (ti < te) te = ti;
        }
    return te;
}

/* d/dt of the indicators along the solution at (t, x) with dx/dt = f: one evaluation at
 * a point a small way along f (a secant, good enough to predict a bounce). */
static void indicator_rates(double t, const double *x, const double *f, const double *r, const ModelConstants *fixed,
                            const double *z,
                            double h, double *zdot) {
    double y[NX], zd[NZ];
    double dt = 1e-6 * h;
    for (int i = 0; i < N_STATES; i++) y[i] = x[i] + dt * f[i];
    indicators(t + dt, y, r, fixed, zd);
    for (int i = 0; i < N_EVENTS; i++) zdot[i] = (zd[i] - z[i]) / dt;
}

/* Where in (0, 1) the cubic Hermite interpolant of g (values g0, g1, slopes d0, d1 per
 * unit theta) crosses to the other side of zero and back, at its extremum; or -1. */
static double hermite_bounce(double g0, double g1, double d0, double d1) {
    double dg = g1 - g0, b = 3 * dg - 2 * d0 - d1, c = d0 + d1 - 2 * dg, roots[2];
    int n = 0;
    if (fabs(c) > 1e-12 * (fabs(b) + fabs(d0))) {         /* p'(th) = d0 + 2 b th + 3 c th^2 */
        double disc = b * b - 3 * c * d0;
        if (disc < 0) return -1;
        double q = -(b + copysign(sqrt(disc), b));
        roots[n++] = q / (3 * c);
        if (q != 0) roots[n++] = d0 / q;
    } else if (b != 0) {
        roots[n++] = -d0 / (2 * b);
    }
    double best = -1;
    for (int k = 0; k < n; k++) {
        double th = roots[k];
        if (!(th > 0 && th < 1)) continue;
        double p = g0 + th * (d0 + th * (b + th * c));
        if ((p > 0) != (g0 > 0) && (best < 0 || th < best)) best = th;
    }
    return best;
}

/* The earliest changed relation within an accepted step, or HUGE_VAL. z0/zend are the
 * indicators at the step start and end, zd0/zd1 their time derivatives. A relation that
 * changed at the end is located on [t, t + h]. One that did not is checked for a crossing
 * and return inside the step (a bounce): only if the cubic Hermite interpolant of the
 * indicator predicts one is the dense output evaluated, at the predicted extremum; if the
 * relation has changed there, the crossing is located before it. */
static double first_event(const Dense *dn, const double *r, const ModelConstants *fixed, const int *cond,
                          const double *band, const double *z0, const double *zend, const double *zd0,
                          const double *zd1) {
    double t = dn->t0, h = dn->h, th_min = 2;
    double zb[NZ], y[NX], te;
    int at_end = 0;
    for (int i = 0; i < N_EVENTS; i++) {
        double thr = threshold(cond[i], band[i]);
        if (solver_relation_changed(cond[i], band[i], zend[i])) {
            at_end = 1;
            continue;
        }
        double th = hermite_bounce(z0[i] - thr, zend[i] - thr, zd0[i] * h, zd1[i] * h);
        if (th > 0 && th < th_min) th_min = th;
    }
    te = at_end ? earliest(dn, r, fixed, cond, band, t, z0, t + h, zend) : HUGE_VAL;
    if (th_min < 1) {
        double tb = t + th_min * h;
        dense_state(dn, tb, y);
        indicators(tb, y, r, fixed, zb);
        double tm = earliest(dn, r, fixed, cond, band, t, z0, tb, zb);
        if (tm < te) te = tm;
    }
    return te;
}

/* The state at an event located at *te inside the accepted step dn from (t, x), k1 = f(t, x),
 * z0 the indicators at t.
 *
 * The dense output is not error controlled where the right-hand side has a kink or a jump
 * inside the step (the usual reason for an event): its stages straddle the switching point,
 * and so do the located time and the state there (on the SoftRobot, a tenth of the tolerance
 * in xi2 at every end of a transformation band, which set the error of the whole run). So a
 * fresh step is taken from t to *te, whose stages lie before the crossing or straddle only the
 * little of it that the location ran late. If it shows no changed relation, the crossing lies
 * a little later: returns 0 with y, k7 an ordinary step end at *te, and the crossing is located
 * again from there, on a step that starts next to it. If it does and shows the crossing
 * earlier, the crossing is located again on the fresh step's own dense output and the step
 * repeated (REFINE times at most): a repeated step that shows no change is again an ordinary
 * step end (returns 0; keeping the last state that showed the change instead left a kink's
 * event 1.9e-4 s late at rtol 1e-4), else returns 1 with the last fresh state that shows a
 * changed relation in y, *te its time.
 *
 * Returns 1 with the dense output at *te (which shows the change by construction) where a
 * fresh step fails its error test, and where the crossing is not resolved: the indicator has
 * moved over the step by less than a tolerance-sized error of the states changes it (an
 * oscillation below atol, say), so its crossing time is integration noise, and a fresh state
 * would only move the noise. */
#define REFINE 2
static int event_state(SolverRun *run, SolverMemory *m, double t, double *te, const double *x, const double *k1,
                       const double *r, const ModelConstants *fixed, const int *cond, const double *band,
                       const double *z0, const Dense *dn, double *y, double *k7) {
    double yt[NX], kt[NX], z[NZ], acc[NZ], t_try = *te;
    int resolved = 0, at_te[NZ];
    Dense d2;
    dense_state(dn, *te, y);
    indicators(*te, y, r, fixed, z);
    for (int i = 0; i < N_EVENTS; i++) at_te[i] = solver_relation_changed(cond[i], band[i], z[i]);
    tolerance_change(run->rtol, run->atol, *te, y, r, fixed, at_te, acc);
    for (int i = 0; i < N_EVENTS; i++)
        if (at_te[i] && fabs(z[i] - z0[i]) > acc[i]) resolved = 1;
    for (int pass = 0; resolved && pass <= REFINE && t_try > t && !too_small(t_try - t, t); pass++) {
        run->attempts++;
        if (dopri5_step(t, t_try - t, x, k1, r, fixed, run->rtol, run->atol, yt, kt, &d2) > 1.0) {
            m->n_rejected++;
            break;
        }
        m->n_steps++;
        if (solver_project(yt)) derivatives(t_try, yt, r, fixed, kt);
        indicators(t_try, yt, r, fixed, z);
        int changed = 0;
        for (int i = 0; i < N_EVENTS; i++) changed |= solver_relation_changed(cond[i], band[i], z[i]);
        if (!changed) {                      /* an ordinary step end just before the crossing */
            memcpy(y, yt, sizeof(double) * N_STATES);
            memcpy(k7, kt, sizeof(double) * N_STATES);
            *te = t_try;
            return 0;
        }
        memcpy(y, yt, sizeof(double) * N_STATES);
        *te = t_try;
        double earlier = earliest(&d2, r, fixed, cond, band, t, z0, t_try, z);
        if (!(earlier < t_try - 1e-9 * (t_try - t))) break;
        t_try = earlier;
    }
    return 1;
}

/* Out of budget, or on course to run out: the message says which limit and why. */
static int over_budget(SolverRun *run, double t) {
    unsigned long n = run->attempts;
    if (n >= run->max_attempts) {
        snprintf(run->why, sizeof run->why,
                 "%lu internal steps in one fmi2DoStep, the limit (the communication step of %g s from t=%.17g "
                 "is too long for the dynamics; shorten it)",
                 n, run->t_finish - run->t_begin, run->t_begin);
        return 1;
    }
    if (n >= 1024 && (n & (n - 1)) == 0) {
        double done = t - run->t_begin, need = done > 0 ? n * ((run->t_finish - run->t_begin) / done) : HUGE_VAL;
        if (need > RATE_MARGIN * (double)run->max_attempts) {
            char about[32];
            if (need < 1e300) snprintf(about, sizeof about, "about %.3g", need);
            else snprintf(about, sizeof about, "more than 1e300");
            snprintf(run->why, sizeof run->why,
                     "after %lu internal steps over %g s, the communication step of %g s would need %s; "
                     "at most %lu are allowed in one fmi2DoStep (shorten the communication step)",
                     n, done, run->t_finish - run->t_begin, about, run->max_attempts);
            return 1;
        }
    }
    return 0;
}

SolverResult solver_advance(SolverRun *run, SolverMemory *m, double *t, double t_end, double *r,
                            const int *cond, double *band) {
    double *x = r + VR_STATE0;
    double k1[NX], k7[NX], y1[NX], z0[NZ], zend[NZ], zd0[NZ], zd1[NZ];
    Dense dn;

    ModelConstants held;              /* r is held while integrating: what reads only r, computed once */
    model_constants(r, &held);
    const ModelConstants *fixed = &held;
    derivatives(*t, x, r, fixed, k1);
    for (int i = 0; i < N_STATES; i++)
        if (!isfinite(k1[i])) {
            snprintf(run->why, sizeof run->why, "%s is not finite (%g)", MODEL_VARS[VR_DER0 + i].name, k1[i]);
            return SOLVER_FAILED;
        }
    if (m->h <= 0)
        m->h = N_STATES ? initial_step(*t, x, k1, r, fixed, run->rtol, run->atol, fmin(run->hmax, t_end - *t))
                        : t_end - *t;
    if (too_small(m->h, *t)) {
        if (!(m->h > 0)) return fail(run, "no usable starting step size (derivatives too large)");
        snprintf(run->why, sizeof run->why, "the starting step of %g s is below the time resolution here (1e-14 |t|)",
                 m->h);
        return SOLVER_FAILED;
    }
    indicators(*t, x, r, fixed, z0);
    if (N_EVENTS > 0) indicator_rates(*t, x, k1, r, fixed, z0, fmin(m->h, t_end - *t), zd0);

    double prev_h = 0.0, prev_err = 0.0;          /* the last rejected attempt from the present *t */
    while (*t < t_end) {
        if (over_budget(run, *t)) return SOLVER_FAILED;
        run->attempts++;
        double h = fmin(m->h, run->hmax);
        int truncated = 0;
        if (N_STATES == 0 || *t + 1.01 * h >= t_end) { /* land exactly on the communication point */
            truncated = h > t_end - *t || N_STATES == 0;
            h = t_end - *t;
        }
        double err = dopri5_step(*t, h, x, k1, r, fixed, run->rtol, run->atol, y1, k7, &dn);
        if (err > 1.0) { /* reject */
            m->n_rejected++;
            m->h = rejected_step(h, err, prev_h, prev_err);
            m->rejected = 1;
            prev_h = h, prev_err = err;
            if (too_small(m->h, *t)) return fail(run, STEP_UNDERFLOW);
            continue;
        }
        m->n_steps++;
        prev_h = 0.0;
        if (N_STATES == 0 || !truncated) m->h = next_step(m, h, err);
        m->rejected = 0;
        if (N_STATES > 0 && too_small(m->h, *t)) return fail(run, STEP_UNDERFLOW);

        if (solver_project(y1)) derivatives(*t + h, y1, r, fixed, k7);   /* FSAL held for the unprojected y1 */
        double te = HUGE_VAL;
        if (N_EVENTS > 0) {
            indicators(*t + h, y1, r, fixed, zend);
            indicator_rates(*t + h, y1, k7, r, fixed, zend, h, zd1);
            te = first_event(&dn, r, fixed, cond, band, z0, zend, zd0, zd1);
        }
        double t_next = *t + h >= t_end ? t_end : *t + h;
        if (te < HUGE_VAL) {
            te = te > t_end ? t_end : te;
            if (event_state(run, m, *t, &te, x, k1, r, fixed, cond, band, z0, &dn, y1, k7)) {
                memcpy(x, y1, sizeof(double) * N_STATES);
                *t = te;
                return SOLVER_EVENT;
            }
            indicators(te, y1, r, fixed, zend);          /* an ordinary step to te: the crossing is just ahead */
            indicator_rates(te, y1, k7, r, fixed, zend, te - *t, zd1);
            t_next = te;
        }
        *t = t_next;
        memcpy(x, y1, sizeof(double) * N_STATES);
        memcpy(k1, k7, sizeof(double) * N_STATES);
        memcpy(z0, zend, sizeof z0);
        memcpy(zd0, zd1, sizeof zd0);
        for (int i = 0; i < N_EVENTS; i++)   /* left the band on its own side: plain zero crossings again */
            if (band[i] > 0 && (cond[i] ? zend[i] > band[i] : zend[i] < -band[i])) band[i] = 0.0;
    }
    return SOLVER_DONE;
}
