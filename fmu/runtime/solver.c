/* The CoSimulation integrator: Dormand-Prince 5(4) with error control (Hairer's DOPRI5
 * tableau, FSAL), its 4th-order continuous extension for event location, and the same
 * event semantics as ModelExchange.
 *
 * After every accepted step the relations (indicator > 0) are compared with the
 * indicators at the step end. If any changed, the earliest crossing is located on the
 * dense output with the Illinois method, the state is set just past it (the right end
 * of the final bracket, so the indicator has changed side), the event iteration runs,
 * and integration restarts there. The relations are also checked at the quarter points
 * of each step, so a crossing that reverts within the step (a bounce) is still seen;
 * one that reverts within a quarter step is not: solver.max_step bounds the step there.
 *
 * Tolerances: solver.rtol (or the tolerance of fmi2SetupExperiment) and solver.atol,
 * in a weighted RMS norm. The step size carries over between communication steps.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "smarobot_fmu.h"

#define NX ALLOC_SIZE(N_STATES)
#define NZ ALLOC_SIZE(N_EVENTS)
#define MAX_STEPS_PER_CALL 10000000UL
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

/* Earliest time in (a, b] at which indicator i has left the side recorded in cond[i]. */
static double locate_crossing(ModelInstance *c, const Dense *dn, int i, double a, double b, double ga,
                              double gb) {
    double y[NX], z[NZ];
    double tol = 1e-13 * fmax(1.0, fabs(b));
    int cond = c->d.cond[i], side = 0;
    for (int it = 0; it < 200 && b - a > tol; it++) {
        double tm = gb != ga ? a - ga * (b - a) / (gb - ga) : 0.5 * (a + b);
        if (!(tm > a && tm < b)) tm = 0.5 * (a + b);
        dense_eval(dn, tm, y);
        model_indicators(tm, y, c->d.r, z);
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

/* fmi2DoStep rolls the instance back to the communication point. */
static int failure(ModelInstance *c, double t, const char *why) {
    log_message(c, fmi2Error, LOG_ERROR, "fmi2DoStep: integration failed at t=%.17g: %s", t, why);
    return -1;
}

int cs_integrate(ModelInstance *c, double t_end) {
    ModelData *d = &c->d;
    double *r = d->r, *x = r + VR_STATE0;
    double rtol = c->tolerance_defined ? c->tolerance : r[VR_RTOL];
    double atol = r[VR_ATOL];
    double hmax = r[VR_MAX_STEP] > 0 ? r[VR_MAX_STEP] : HUGE_VAL;
    double k1[NX], k2[NX], k3[NX], k4[NX], k5[NX], k6[NX], k7[NX], y1[NX], yt[NX], err_v[NX];
    double z0[NZ], z1[NZ], zend[NZ];
    double t = d->time;
    unsigned long steps = 0;
    Dense dn;

    model_derivatives(t, x, r, k1);
    for (int i = 0; i < N_STATES; i++)
        if (!isfinite(k1[i])) {
            char why[256];
            snprintf(why, sizeof why, "%s is not finite (%g)", MODEL_VARS[VR_DER0 + i].name, k1[i]);
            return failure(c, t, why);
        }
    double h_try = d->h > 0 ? d->h : (N_STATES ? initial_step(t, x, k1, r, rtol, atol, fmin(hmax, t_end - t))
                                             : t_end - t);
    if (!(h_try > 1e-14 * fmax(1.0, fabs(t))))
        return failure(c, t, "no usable starting step size (derivatives too large)");
    model_indicators(t, x, r, z0);

    while (t < t_end) {
        if (++steps > MAX_STEPS_PER_CALL) return failure(c, t, "too many internal steps in one communication step");
        double h = fmin(h_try, hmax);
        int truncated = 0;
        if (N_STATES == 0 || t + 1.01 * h >= t_end) { /* land exactly on the communication point */
            truncated = h > t_end - t || N_STATES == 0;
            h = t_end - t;
        }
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
        double err = wrms(err_v, x, y1, rtol, atol);
        if (!isfinite(err) || !all_finite(k7, N_STATES)) err = 1e10;

        if (err > 1.0) { /* reject */
            d->n_rejected++;
            h_try = h * fmax(0.1, 0.9 * pow(err, -0.2));
            if (h_try < 1e-14 * fmax(1.0, fabs(t)))
                return failure(c, t, "the step size fell below 1e-14 (stiff, discontinuous or non-finite derivatives)");
            continue;
        }
        d->n_steps++;
        if (N_STATES == 0 || !truncated) h_try = h * fmin(5.0, fmax(0.2, 0.9 * pow(fmax(err, 1e-10), -0.2)));
        if (N_STATES > 0 && !(h_try > 1e-14 * fmax(1.0, fabs(t))))
            return failure(c, t, "the step size fell below 1e-14 (stiff, discontinuous or non-finite derivatives)");

        model_indicators(t + h, y1, r, zend);
        if (N_EVENTS == 0) {
            t = (t + h >= t_end) ? t_end : t + h;
            memcpy(x, y1, sizeof(double) * N_STATES);
            memcpy(k1, k7, sizeof(double) * N_STATES);
            continue;
        }
        /* dense output over [t, t + h] */
        dn.t0 = t, dn.h = h;
        for (int i = 0; i < N_STATES; i++) {
            double ydiff = y1[i] - x[i], bspl = h * k1[i] - ydiff;
            dn.c1[i] = x[i];
            dn.c2[i] = ydiff;
            dn.c3[i] = bspl;
            dn.c4[i] = ydiff - h * k7[i] - bspl;
            dn.c5[i] = h * (D1 * k1[i] + D3 * k3[i] + D4 * k4[i] + D5 * k5[i] + D6 * k6[i] + D7 * k7[i]);
        }
        /* Look for a changed relation at the quarter points too, so that a crossing and its
         * return within one step (a bounce) are not missed. */
        double ta = t, tb = t + h;
        int crossed = 0;
        for (int j = 1; j <= SAMPLES && !crossed; j++) {
            tb = j == SAMPLES ? t + h : t + h * j / SAMPLES;
            if (j == SAMPLES) {
                memcpy(z1, zend, sizeof z1);
            } else {
                dense_eval(&dn, tb, yt);
                model_indicators(tb, yt, r, z1);
            }
            for (int i = 0; i < N_EVENTS; i++) crossed |= (z1[i] > 0) != d->cond[i];
            if (!crossed) {
                ta = tb;
                memcpy(z0, z1, sizeof z0);
            }
        }
        if (!crossed) {
            t = (t + h >= t_end) ? t_end : t + h;
            memcpy(x, y1, sizeof(double) * N_STATES);
            memcpy(k1, k7, sizeof(double) * N_STATES);
            memcpy(z0, zend, sizeof z0);
            continue;
        }
        double te = tb;
        for (int i = 0; i < N_EVENTS; i++)
            if ((z1[i] > 0) != d->cond[i]) {
                double ti = locate_crossing(c, &dn, i, ta, tb, z0[i], z1[i]);
                if (ti < te) te = ti;
            }
        if (te > t_end) te = t_end;
        dense_eval(&dn, te, yt);
        memcpy(x, yt, sizeof(double) * N_STATES);
        t = d->time = te;
        c->dirty = 1;
        if (event_iteration(c, NULL)) return -1;
        model_derivatives(t, x, r, k1);
        model_indicators(t, x, r, z0);
    }
    d->h = h_try;
    d->time = t_end;
    c->dirty = 1;
    return 0;
}
