/* The instance: values, logging, the event iteration, the CoSimulation step and the directional
 * derivatives (see instance.h; its FMU state snapshots: fmu_state.c). The FMI call-sequence checks,
 * and the argument checks of what one API alone has, are the caller's (fmi2_api.c, fmi3_api.c);
 * numerical integration is the solver's.
 */
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "instance.h"

#define MAX_EVENT_ITERATIONS 100
/* Internal step attempts allowed in one fmi2DoStep (docs/fmu.md): at a few microseconds
 * each, about a second of work; a longer communication step must be split by the importer. */
#define MAX_STEPS_PER_DOSTEP 1000000UL

/* --- lifecycle ------------------------------------------------------------------------ */
ModelInstance *instance_new(const ModelInstance *probe) {
    const fmi2CallbackFunctions *cb = &probe->cb;
    ModelInstance *c = cb->allocateMemory ? (ModelInstance *)cb->allocateMemory(1, sizeof *c)
                                          : (ModelInstance *)calloc(1, sizeof *c);
    static unsigned long long made = 0;
    if (!c) return NULL;
    memcpy(c, probe, sizeof *c);
    c->states = NULL;
    c->token = 0x736d726f626f7431ULL ^ ((unsigned long long)(uintptr_t)c * 0x9E3779B97F4A7C15ULL) ^ ++made;
    instance_reset(c);
    return c;
}

void instance_free(ModelInstance *c) {
    instance_states_free(c);
    c->state = S_START_END;
    if (c->cb.freeMemory) c->cb.freeMemory(c);
    else free(c);
}

void instance_reset(ModelInstance *c) {
    memset(&c->d, 0, sizeof c->d);
    for (int i = 0; i < N_REALS; i++) c->d.r[i] = MODEL_VARS[i].start;
    c->d.time = c->start_time = 0.0;
    c->stop_time_defined = c->tolerance_defined = 0;
    c->dirty = 1;
    c->states_changed = 0;
}

/* --- logging ------------------------------------------------------------------------- */
void log_message(ModelInstance *c, fmi2Status status, unsigned category, const char *fmt, ...) {
    char text[1024], escaped[2048];
    const char *cat = category == LOG_EVENTS ? "logEvents" : category == LOG_WARNING ? "logStatusWarning"
                                                                                     : "logStatusError";
    size_t j = 0;
    va_list ap;
    if (!c || !c->cb.logger || !(c->log_mask & category)) return;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    /* The message is a format string for the importer: a literal '%' must be doubled. */
    for (size_t i = 0; text[i] && j + 2 < sizeof escaped; i++) {
        if (text[i] == '%') escaped[j++] = '%';
        escaped[j++] = text[i];
    }
    escaped[j] = '\0';
    c->cb.logger(c->cb.componentEnvironment, c->name, status, cat, escaped);
}

/* --- values -------------------------------------------------------------------------- */
const char *instance_state_name(ModelState s) {
    switch (s) {
    case S_START_END: return "StartAndEnd";
    case S_INSTANTIATED: return "Instantiated";
    case S_INIT_MODE: return "InitializationMode";
    case S_EVENT_MODE: return "EventMode";
    case S_CONT_TIME_MODE: return "ContinuousTimeMode";
    case S_STEP_COMPLETE: return "StepComplete";
    case S_STEP_IN_PROGRESS: return "StepInProgress";
    case S_STEP_FAILED: return "StepFailed";
    case S_STEP_CANCELED: return "StepCanceled";
    case S_TERMINATED: return "Terminated";
    case S_ERROR: return "Error";
    default: return "Fatal";
    }
}

static const char *kind_name(VarKind k) {
    static const char *const names[] = {"a parameter", "an input",
                                        "a continuous state", "a state derivative", "a discrete state",
                                        "an output", "a calculated local variable"};
    return names[k];
}

#define REFUSE(...) do { log_message(c, fmi2Error, LOG_ERROR, __VA_ARGS__); return -1; } while (0)

int instance_set_reals(ModelInstance *c, const char *fn, const char *type, const unsigned int *vr, size_t nvr,
                       const double *value) {
    const unsigned before_init = S_INSTANTIATED | S_INIT_MODE;
    if (nvr == 0) return 0;
    if (!vr || !value) REFUSE("%s: vr or value is NULL with nvr = %zu", fn, nvr);
    /* Check everything first: a rejected call changes nothing. */
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= N_REALS)
            REFUSE("%s: unknown value reference %u (this FMU has %d %s variables)", fn, vr[i], N_REALS, type);
        const VarInfo *v = &MODEL_VARS[vr[i]];
        switch (v->kind) {
        case VK_INPUT:
            break;
        case VK_PARAMETER:
        case VK_STATE:
        case VK_MEMORY:
            if (v->tunable) {   /* CS between steps, ME in event mode (FMI 2.0 3.2.3 and 4.2.4, FMI 3.0 3.2) */
                if (!(c->state & (before_init | S_EVENT_MODE | S_STEP_COMPLETE)))
                    REFUSE("%s: %s is a tunable parameter; it can be set before initialisation ends, in event mode "
                           "(ModelExchange) or between steps (CoSimulation), not in state %s", fn, v->name,
                           instance_state_name(c->state));
                break;
            }
            if (!(c->state & before_init))
                REFUSE("%s: %s is %s; it can only be set before %sExitInitializationMode (state is %s)", fn, v->name,
                       kind_name(v->kind), c->fmi3 ? "fmi3" : "fmi2", instance_state_name(c->state));
            break;
        default:
            REFUSE("%s: %s is %s and cannot be set", fn, v->name, kind_name(v->kind));
        }
        if (!isfinite(value[i])) REFUSE("%s: value %g for %s is not finite", fn, value[i], v->name);
        if (!(value[i] >= v->min && value[i] <= v->max))
            REFUSE("%s: value %g for %s is outside its range [%g, %g]", fn, value[i], v->name, v->min, v->max);
    }
    for (size_t i = 0; i < nvr; i++) c->d.r[vr[i]] = value[i];
    c->dirty = 1;
    return 0;
}

void ensure_computed(ModelInstance *c) {
    if (!c->dirty) return;
    double *r = c->d.r;
    model_derivatives(c->d.time, r + VR_STATE0, r, r + VR_DER0);
    model_computed(c->d.time, r + VR_STATE0, r);
    c->dirty = 0;
}

int first_non_finite(ModelInstance *c) {
    ensure_computed(c);
    for (int i = 0; i < N_REALS; i++) {
        VarKind k = MODEL_VARS[i].kind;
        if ((k == VK_DERIVATIVE || k == VK_OUTPUT || k == VK_LOCAL) && !isfinite(c->d.r[i])) return i;
    }
    return -1;
}

/* --- events -------------------------------------------------------------------------- */
int instance_indicators(ModelInstance *c, double *z) {
    model_indicators(c->d.time, c->d.r + VR_STATE0, c->d.r, z);
    for (int i = 0; i < N_EVENTS; i++)
        if (!isfinite(z[i])) {
            log_message(c, fmi2Error, LOG_ERROR, "event indicator %s is not finite (%g) at t=%.17g",
                        EVENT_NAMES[i], z[i], c->d.time);
            return -1;
        }
    return 0;
}

/* The relations at the start values. In CS every indicator also gets its hysteresis band:
 * one that starts on its switching surface (a body at rest on a contact, say) then fires
 * when it has left it by more than the tolerance can resolve, not at the first rounding
 * wiggle of the integration; one that starts away from it drops the band after one step. */
void init_relations(ModelInstance *c) {
    double z[ALLOC_SIZE(N_EVENTS)];
    int all[ALLOC_SIZE(N_EVENTS)];
    model_indicators(c->d.time, c->d.r + VR_STATE0, c->d.r, z);
    for (int i = 0; i < N_EVENTS; i++) c->d.cond[i] = z[i] > 0, all[i] = 1;
    if (c->type == fmi2CoSimulation)
        solver_set_bands(c->tolerance_defined ? c->tolerance : c->d.r[VR_RTOL], c->d.r[VR_ATOL], c->d.time, c->d.r,
                         all, c->d.band);
}

int any_relation_changed(ModelInstance *c) {
    double z[ALLOC_SIZE(N_EVENTS)];
    model_indicators(c->d.time, c->d.r + VR_STATE0, c->d.r, z);
    for (int i = 0; i < N_EVENTS; i++)
        if ((z[i] > 0) != c->d.cond[i]) return 1;
    return 0;
}

/* Modelica-style event iteration: relations that changed fire their updates (if in the
 * event's direction), with pre() values, until no relation changes any more. An indicator
 * with a hysteresis band from an earlier event (CS, solver.h) changes its relation only
 * beyond the band; once changed in this instant it is the plain indicator > 0 until the
 * iteration ends (so a genuinely chattering model is reported). In CS the indicators that
 * changed get a new band for the integration that follows. */
int event_iteration(ModelInstance *c) {
    double z[ALLOC_SIZE(N_EVENTS)];
    int fired[ALLOC_SIZE(N_EVENTS)], changed[ALLOC_SIZE(N_EVENTS)] = {0}, any_changed = 0;
    for (int iter = 0; iter < MAX_EVENT_ITERATIONS; iter++) {
        int any = 0;
        if (instance_indicators(c, z)) return -1;
        for (int i = 0; i < N_EVENTS; i++) {
            double band = changed[i] ? 0.0 : c->d.band[i];
            fired[i] = 0;
            if (solver_relation_changed(c->d.cond[i], band, z[i])) {
                int now = !c->d.cond[i], dir = now ? 1 : -1;
                if (EVENT_DIRECTION[i] == 0 || EVENT_DIRECTION[i] == dir) {
                    fired[i] = any = 1;
                    log_message(c, fmi2OK, LOG_EVENTS, "event %s at t=%.17g", EVENT_NAMES[i], c->d.time);
                }
                c->d.cond[i] = now;
                changed[i] = any_changed = 1;
            }
        }
        if (!any) {
            if (any_changed && c->type == fmi2CoSimulation)
                solver_set_bands(c->tolerance_defined ? c->tolerance : c->d.r[VR_RTOL], c->d.r[VR_ATOL], c->d.time,
                                 c->d.r, changed, c->d.band);
            return 0;
        }
        c->d.n_events++;
        if (model_event_update(c->d.time, c->d.r + VR_STATE0, c->d.r, fired)) c->states_changed = 1;
        c->dirty = 1;
    }
    log_message(c, fmi2Error, LOG_ERROR,
                "event iteration did not converge after %d iterations at t=%.17g (chattering events)",
                MAX_EVENT_ITERATIONS, c->d.time);
    return -1;
}

/* --- time events: sampled blocks ----------------------------------------------------- */
static double sample_tol(double t) { return SAMPLE_TOL * fmax(1.0, fabs(t)); }

/* Instants are offset + k period with the integer k kept in the counter: no drift. */
static double sample_time(const double *r, const double *period, const double *offset, int j) {
    return offset[j] + r[CLOCK_COUNTER_VR[j]] * period[j];
}

int samples_start(ModelInstance *c) {
    double period[ALLOC_SIZE(N_CLOCKS)], offset[ALLOC_SIZE(N_CLOCKS)];
    if (N_CLOCKS == 0) return 0;
    model_clock_timing(c->d.r, period, offset);
    for (int j = 0; j < N_CLOCKS; j++) {
        if (!(isfinite(period[j]) && period[j] > 0 && isfinite(offset[j]))) {
            log_message(c, fmi2Error, LOG_ERROR, "sampled block %s: the sample period %g must be positive and "
                        "finite, the offset %g finite", CLOCK_NAMES[j], period[j], offset[j]);
            return -1;
        }
        double first = ceil((c->d.time - sample_tol(c->d.time) - offset[j]) / period[j]);
        c->d.r[CLOCK_COUNTER_VR[j]] = first > 0 ? first : 0.0;
    }
    c->dirty = 1;
    return 0;
}

double next_sample_time(const ModelInstance *c) {
    double period[ALLOC_SIZE(N_CLOCKS)], offset[ALLOC_SIZE(N_CLOCKS)], tn = HUGE_VAL;
    if (N_CLOCKS == 0) return HUGE_VAL;
    model_clock_timing(c->d.r, period, offset);
    for (int j = 0; j < N_CLOCKS; j++) tn = fmin(tn, sample_time(c->d.r, period, offset, j));
    return tn;
}

int sample_due(const ModelInstance *c) {
    return N_CLOCKS > 0 && next_sample_time(c) <= c->d.time + sample_tol(c->d.time);
}

int event_instant(ModelInstance *c) {
    double period[ALLOC_SIZE(N_CLOCKS)], offset[ALLOC_SIZE(N_CLOCKS)];
    int due[ALLOC_SIZE(N_CLOCKS)], any = 0;
    if (event_iteration(c)) return -1;
    if (N_CLOCKS == 0) return 0;
    model_clock_timing(c->d.r, period, offset);
    for (int j = 0; j < N_CLOCKS; j++) {
        due[j] = sample_time(c->d.r, period, offset, j) <= c->d.time + sample_tol(c->d.time);
        if (due[j]) {
            any = 1;
            log_message(c, fmi2OK, LOG_EVENTS, "sample %.0f of %s at t=%.17g", c->d.r[CLOCK_COUNTER_VR[j]],
                        CLOCK_NAMES[j], c->d.time);
        }
    }
    if (!any) return 0;
    if (model_sample_update(c->d.time, c->d.r + VR_STATE0, c->d.r, due)) c->states_changed = 1;
    c->dirty = 1;
    return event_iteration(c);           /* the state events the samples cause */
}

/* --- CoSimulation ---------------------------------------------------------------------- */
#define DO_STEP(c) ((c)->fmi3 ? "fmi3DoStep" : "fmi2DoStep")   /* the function the messages come from */

static int integrate_to(ModelInstance *c, double t_end) {
    double *r = c->d.r, t = c->d.time;
    SolverRun run;
    run.rtol = c->tolerance_defined ? c->tolerance : r[VR_RTOL];
    run.atol = r[VR_ATOL];
    run.hmax = r[VR_MAX_STEP] > 0 ? r[VR_MAX_STEP] : HUGE_VAL;
    run.t_begin = t;
    run.t_finish = t_end;
    run.max_attempts = MAX_STEPS_PER_DOSTEP;
    run.attempts = 0;
    run.why[0] = '\0';
    if (N_STATES > 0 && run.hmax < HUGE_VAL) {   /* a step limit that cannot work: say so before any work */
        double need = (t_end - t) / run.hmax;
        if (run.hmax <= 1e-14 * fmax(1.0, fabs(t_end))) {
            log_message(c, fmi2Error, LOG_ERROR,
                        "%s: solver.max_step = %g s is below the time resolution at t=%.17g", DO_STEP(c), run.hmax,
                        t_end);
            return -1;
        }
        if (need > (double)MAX_STEPS_PER_DOSTEP) {
            log_message(c, fmi2Error, LOG_ERROR,
                        "%s: the communication step of %g s needs at least %.3g internal steps of "
                        "solver.max_step = %g s; at most %lu are allowed in one %s (raise solver.max_step "
                        "or shorten the communication step)", DO_STEP(c), t_end - t, need, run.hmax,
                        MAX_STEPS_PER_DOSTEP, DO_STEP(c));
            return -1;
        }
    }
    /* Inputs set since the last step may have switched a relation: handle that first. */
    if (event_instant(c)) return -1;
    while (c->d.time < t_end) {
        /* One stretch per sample instant: the solver lands on it exactly. An instant within
         * SAMPLE_TOL of t_end ends the step, so the outputs at t_end are those after it; it is
         * taken at the instant's own time, not at t_end: an importer that sums its steps (fmpy's
         * simulate_ssp) ends a step some ulps off the instant, and a block evaluated there would
         * read a reference or schedule on the wrong side of its edge. */
        double t_stop = t_end, tn = next_sample_time(c);
        int ends_on_instant = N_CLOCKS > 0 && fabs(tn - t_end) <= sample_tol(t_end);
        if (tn < t_end - sample_tol(t_end) || ends_on_instant) t_stop = tn;
        while (c->d.time < t_stop) {
            SolverResult res = solver_advance(&run, &c->d.solver, &c->d.time, t_stop, r, c->d.cond, c->d.band);
            c->dirty = 1;
            if (res == SOLVER_FAILED) {
                log_message(c, fmi2Error, LOG_ERROR, "%s: integration failed at t=%.17g: %s", DO_STEP(c), c->d.time,
                            run.why);
                return -1;
            }
            if (res == SOLVER_EVENT && event_iteration(c)) return -1;
        }
        c->d.time = t_stop;
        if (N_CLOCKS > 0 && event_instant(c)) return -1;
        if (ends_on_instant) return 0;    /* the FMU's time is the instant's, within SAMPLE_TOL of t_end */
    }
    c->d.time = t_end;
    return 0;
}

int instance_do_step(ModelInstance *c, double point, double h) {
    double t = c->d.time, tol = 1e-9 * fmax(1.0, fabs(t));
    if (!(isfinite(h) && h > 0)) REFUSE("%s: communicationStepSize %g must be positive and finite", DO_STEP(c), h);
    if (!(isfinite(point) && fabs(point - t) <= tol))
        REFUSE("%s: currentCommunicationPoint %.17g does not match the FMU time %.17g (steps must be contiguous)",
               DO_STEP(c), point, t);
    double t_end = point + h;
    if (!(t_end > point && isfinite(t_end)))
        REFUSE("%s: communicationStepSize %g does not advance the time %.17g (below its resolution, or past the "
               "largest double)", DO_STEP(c), h, point);
    if (c->stop_time_defined && t_end > c->stop_time + tol)
        REFUSE("%s: the step to %.17g would pass stopTime %.17g", DO_STEP(c), t_end, c->stop_time);
    ModelData before = c->d;
    c->d.time = point;
    if (integrate_to(c, t_end)) {
        /* Roll back: every value then describes the last communication point, which is also the
         * last successful time; a restored FMU state or a reset continues. */
        c->d = before;
        c->d.failed = 1;
        c->dirty = 1;
        c->state = S_ERROR;
        return -1;
    }
    return 0;
}

/* --- directional derivatives ---------------------------------------------------------- */
static const char *vr_name(unsigned int vr) {
    return vr < N_REALS ? MODEL_VARS[vr].name : "no such variable";
}

static int index_of(const int *table, int n, unsigned int vr) {
    for (int i = 0; i < n; i++)
        if ((unsigned int)table[i] == vr) return i;
    return -1;
}

int instance_directional_derivative(ModelInstance *c, const char *fn, const unsigned int *unknowns, size_t n_unknowns,
                                    const unsigned int *knowns, size_t n_knowns, const double *seed, double *out) {
    double J[ALLOC_SIZE(N_JAC_ROWS * N_JAC_COLS)];
    int rows[ALLOC_SIZE(N_JAC_ROWS)], cols[ALLOC_SIZE(N_JAC_COLS)];
    const char *s = c->fmi3 ? "s" : "";          /* the API's argument names: nUnknown (FMI 2), nUnknowns (FMI 3) */
    if (n_unknowns == 0) return 0;
    if (!(unknowns && out && (n_knowns == 0 || (knowns && seed))))
        REFUSE("%s: a NULL array with nUnknown%s = %zu, nKnown%s = %zu", fn, s, n_unknowns, s, n_knowns);
    if (n_unknowns > N_JAC_ROWS || n_knowns > N_JAC_COLS)
        REFUSE("%s: %zu unknowns and %zu knowns exceed the %d derivatives/outputs and %d states/inputs", fn,
               n_unknowns, n_knowns, N_JAC_ROWS, N_JAC_COLS);
    for (size_t i = 0; i < n_unknowns; i++) {
        rows[i] = index_of(JAC_ROW_VR, N_JAC_ROWS, unknowns[i]);
        if (rows[i] < 0)
            REFUSE("%s: unknown %u (%s) is not a state derivative or an output", fn, unknowns[i], vr_name(unknowns[i]));
    }
    for (size_t j = 0; j < n_knowns; j++) {
        cols[j] = index_of(JAC_COL_VR, N_JAC_COLS, knowns[j]);
        if (cols[j] < 0)
            REFUSE("%s: known %u (%s) is not a continuous state or an input", fn, knowns[j], vr_name(knowns[j]));
        if (!isfinite(seed[j])) REFUSE("%s: seed %g for %s is not finite", fn, seed[j], MODEL_VARS[knowns[j]].name);
    }
    model_jacobian(c->d.time, c->d.r + VR_STATE0, c->d.r, J);
    for (size_t i = 0; i < n_unknowns; i++) {
        double sum = 0.0;
        for (size_t j = 0; j < n_knowns; j++) sum += J[rows[i] * N_JAC_COLS + cols[j]] * seed[j];
        out[i] = sum;
    }
    return 0;
}
