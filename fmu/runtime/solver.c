/* Dormand-Prince 5(4) with error control (Hairer's DOPRI5 tableau, FSAL) and its
 * 4th-order continuous extension for event location; see solver.h for the contract.
 *
 * After every accepted step the relations (indicator > 0) are compared with the
 * indicators at the step end. If any changed, the earliest crossing is located on the
 * dense output with the Illinois method. The relations are also checked at the quarter
 * points of each step, so a crossing that reverts within the step (a bounce) is still
 * seen; one that reverts within a quarter step is not: solver.max_step bounds the step there.
 *
 * Tolerances: rtol and atol in a weighted RMS norm.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "solver.h"

#define NX ALLOC_SIZE(N_STATES)
#define NZ ALLOC_SIZE(N_EVENTS)
#define SAMPLES 4   /* relations are checked at the quarter points of every step */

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

#define STEP_UNDERFLOW "the step size fell below 1e-14 (stiff, discontinuous or non-finite derivatives)"

/* Hairer's starting step estimate. */
static double initial_step(double t, const double *x, const double *f0, const double *r, double rtol,
                           double atol, double hmax) {
    double y1[NX], f1[NX], diff[NX];
    double d0 = wrms(x, x, NULL, rtol, atol), d1 = wrms(f0, x, NULL, rtol, atol);
    double h0 = (d0 < 1e-5 || d1 < 1e-5) ? 1e-6 : 0.01 * d0 / d1;
    h0 = fmin(h0, hmax);
    for (int i = 0; i < N_STATES; i++) y1[i] = x[i] + h0 * f0[i];
    model_derivatives(t + h0, y1, r, f1);
    for (int i = 0; i < N_STATES; i++) diff[i] = f1[i] - f0[i];
    double d2 = wrms(diff, x, NULL, rtol, atol) / h0, dm = fmax(d1, d2);
    double h1 = dm <= 1e-15 ? fmax(1e-6, h0 * 1e-3) : pow(0.01 / dm, 0.2);
    double h = fmin(fmin(100 * h0, h1), hmax);
    return isfinite(h) && h > 0 ? h : 0.0;   /* 0: the estimate overflowed; the caller fails */
}

/* One Dormand-Prince step of size h from (t, x) with k1 = f(t, x): the solution y1, its
 * derivative k7 (FSAL), the dense output over [t, t + h] and the weighted error. */
static double dopri5_step(double t, double h, const double *x, const double *k1, const double *r, double rtol,
                          double atol, double *y1, double *k7, Dense *dn) {
    double k2[NX], k3[NX], k4[NX], k5[NX], k6[NX], yt[NX], err_v[NX];
    for (int i = 0; i < N_STATES; i++) yt[i] = x[i] + h * A21 * k1[i];
    model_derivatives(t + C2 * h, yt, r, k2);
    for (int i = 0; i < N_STATES; i++) yt[i] = x[i] + h * (A31 * k1[i] + A32 * k2[i]);
    model_derivatives(t + C3 * h, yt, r, k3);
    for (int i = 0; i < N_STATES; i++) yt[i] = x[i] + h * (A41 * k1[i] + A42 * k2[i] + A43 * k3[i]);
    model_derivatives(t + C4 * h, yt, r, k4);
    for (int i = 0; i < N_STATES; i++)
        yt[i] = x[i] + h * (A51 * k1[i] + A52 * k2[i] + A53 * k3[i] + A54 * k4[i]);
    model_derivatives(t + C5 * h, yt, r, k5);
    for (int i = 0; i < N_STATES; i++)
        yt[i] = x[i] + h * (A61 * k1[i] + A62 * k2[i] + A63 * k3[i] + A64 * k4[i] + A65 * k5[i]);
    model_derivatives(t + h, yt, r, k6);
    for (int i = 0; i < N_STATES; i++)
        y1[i] = x[i] + h * (A71 * k1[i] + A73 * k3[i] + A74 * k4[i] + A75 * k5[i] + A76 * k6[i]);
    model_derivatives(t + h, y1, r, k7);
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

/* Earliest time in (a, b] at which indicator i has left the side recorded in cond. */
static double locate_crossing(const Dense *dn, const double *r, int i, int cond, double a, double b, double ga,
                              double gb) {
    double y[NX], z[NZ];
    double tol = 1e-13 * fmax(1.0, fabs(b));
    int side = 0;
    for (int it = 0; it < 200 && b - a > tol; it++) {
        double tm = gb != ga ? a - ga * (b - a) / (gb - ga) : 0.5 * (a + b);
        if (!(tm > a && tm < b)) tm = 0.5 * (a + b);
        dense_eval(dn, tm, y);
        model_indicators(tm, y, r, z);
        if ((z[i] > 0) != cond) {
            b = tm, gb = z[i];
            if (side == 1) ga *= 0.5;
            side = 1;
        } else {
            a = tm, ga = z[i];
            if (side == -1) gb *= 0.5;
            side = -1;
        }
    }
    return b;
}

/* The earliest changed relation within an accepted step, or HUGE_VAL. z0 are the
 * indicators at the step start, zend at its end. */
static double first_event(const Dense *dn, const double *r, const int *cond, const double *z0in,
                          const double *zend) {
    double z0[NZ], z1[NZ], y[NX];
    double t = dn->t0, h = dn->h, ta = t, tb = t + h, te;
    int crossed = 0;
    memcpy(z0, z0in, sizeof z0);
    for (int j = 1; j <= SAMPLES && !crossed; j++) {
        tb = j == SAMPLES ? t + h : t + h * j / SAMPLES;
        if (j == SAMPLES) {
            memcpy(z1, zend, sizeof z1);
        } else {
            dense_eval(dn, tb, y);
            model_indicators(tb, y, r, z1);
        }
        for (int i = 0; i < N_EVENTS; i++) crossed |= (z1[i] > 0) != cond[i];
        if (!crossed) {
            ta = tb;
            memcpy(z0, z1, sizeof z0);
        }
    }
    if (!crossed) return HUGE_VAL;
    te = tb;
    for (int i = 0; i < N_EVENTS; i++)
        if ((z1[i] > 0) != cond[i]) {
            double ti = locate_crossing(dn, r, i, cond[i], ta, tb, z0[i], z1[i]);
            if (ti < te) te = ti;
        }
    return te;
}

SolverResult solver_advance(SolverRun *run, SolverMemory *m, double *t, double t_end, double *r,
                            const int *cond) {
    double *x = r + VR_STATE0;
    double k1[NX], k7[NX], y1[NX], z0[NZ], zend[NZ];
    Dense dn;

    model_derivatives(*t, x, r, k1);
    for (int i = 0; i < N_STATES; i++)
        if (!isfinite(k1[i])) {
            snprintf(run->why, sizeof run->why, "%s is not finite (%g)", MODEL_VARS[VR_DER0 + i].name, k1[i]);
            return SOLVER_FAILED;
        }
    if (m->h <= 0)
        m->h = N_STATES ? initial_step(*t, x, k1, r, run->rtol, run->atol, fmin(run->hmax, t_end - *t)) : t_end - *t;
    if (too_small(m->h, *t)) return fail(run, "no usable starting step size (derivatives too large)");
    model_indicators(*t, x, r, z0);

    while (*t < t_end) {
        if (run->budget == 0) return fail(run, "too many internal steps in one communication step");
        run->budget--;
        double h = fmin(m->h, run->hmax);
        int truncated = 0;
        if (N_STATES == 0 || *t + 1.01 * h >= t_end) { /* land exactly on the communication point */
            truncated = h > t_end - *t || N_STATES == 0;
            h = t_end - *t;
        }
        double err = dopri5_step(*t, h, x, k1, r, run->rtol, run->atol, y1, k7, &dn);
        if (err > 1.0) { /* reject */
            m->n_rejected++;
            m->h = h * fmax(0.1, 0.9 * pow(err, -0.2));
            if (too_small(m->h, *t)) return fail(run, STEP_UNDERFLOW);
            continue;
        }
        m->n_steps++;
        if (N_STATES == 0 || !truncated) m->h = h * fmin(5.0, fmax(0.2, 0.9 * pow(fmax(err, 1e-10), -0.2)));
        if (N_STATES > 0 && too_small(m->h, *t)) return fail(run, STEP_UNDERFLOW);

        double te = HUGE_VAL;
        if (N_EVENTS > 0) {
            model_indicators(*t + h, y1, r, zend);
            te = first_event(&dn, r, cond, z0, zend);
        }
        if (te < HUGE_VAL) {
            *t = te > t_end ? t_end : te;
            dense_eval(&dn, *t, x);
            return SOLVER_EVENT;
        }
        *t = *t + h >= t_end ? t_end : *t + h;
        memcpy(x, y1, sizeof(double) * N_STATES);
        memcpy(k1, k7, sizeof(double) * N_STATES);
        memcpy(z0, zend, sizeof z0);
    }
    return SOLVER_DONE;
}
