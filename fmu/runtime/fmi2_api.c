/* The FMI 2.0 API of every smarobot FMU: the functions of fmi2Functions.h with their
 * call-sequence state machine and argument checks. What they act on is the instance
 * (instance.c); model specifics come from config.h and model.c only.
 *
 * Conventions:
 * - A misuse (illegal call sequence, bad argument, non-finite or out-of-range value)
 *   returns fmi2Error with a log message and changes nothing.
 * - A numerical failure inside fmi2DoStep puts the instance into the Error state; a
 *   restored FMU state (fmi2SetFMUstate) or fmi2Reset makes it usable again.
 * - Messages that accompany fmi2Error are always passed to the logger; loggingOn and
 *   the categories switch the debug categories (logEvents, logStatusWarning).
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "instance.h"

#define ANY_BUT_START (S_INSTANTIATED | S_INIT_MODE | S_EVENT_MODE | S_CONT_TIME_MODE | S_STEP_COMPLETE | \
                       S_STEP_IN_PROGRESS | S_STEP_FAILED | S_STEP_CANCELED | S_TERMINATED | S_ERROR)
#define AFTER_INIT (S_INIT_MODE | S_EVENT_MODE | S_CONT_TIME_MODE | S_STEP_COMPLETE | S_STEP_FAILED | \
                    S_STEP_CANCELED | S_TERMINATED | S_ERROR)
#define MASK_GET_REAL AFTER_INIT
#define MASK_SET_REAL (S_INSTANTIATED | S_INIT_MODE | S_EVENT_MODE | S_CONT_TIME_MODE | S_STEP_COMPLETE)
#define MASK_FMU_STATE (S_INSTANTIATED | S_INIT_MODE | S_EVENT_MODE | S_CONT_TIME_MODE | S_STEP_COMPLETE | \
                        S_STEP_FAILED | S_STEP_CANCELED | S_TERMINATED | S_ERROR)
#define MASK_CS_STATUS (S_STEP_COMPLETE | S_STEP_IN_PROGRESS | S_STEP_FAILED | S_TERMINATED | S_ERROR)
#define MASK_ME_QUERY (S_INIT_MODE | S_EVENT_MODE | S_CONT_TIME_MODE | S_TERMINATED | S_ERROR)
#define EVENT_EPSILON 1e-9

#define ERR(...) (log_message(c, fmi2Error, LOG_ERROR, __VA_ARGS__), fmi2Error)
#define STATUS(failed) ((failed) ? fmi2Error : fmi2OK)   /* of a call into the instance: 0 or -1 */

static int allowed(ModelInstance *c, const char *fn, unsigned mask) {
    if (c->state & mask) return 1;
    log_message(c, fmi2Error, LOG_ERROR, "%s: illegal call sequence: not allowed in state %s", fn,
                instance_state_name(c->state));
    return 0;
}

#define BEGIN(fn, mask)                                \
    ModelInstance *c = (ModelInstance *)comp;          \
    if (!c) return fmi2Error;                          \
    if (!allowed(c, #fn, (mask))) return fmi2Error

#define NEED(cond, ...) do { if (!(cond)) return ERR(__VA_ARGS__); } while (0)

#define ONLY(fn, t)                                                                                 \
    NEED(c->type == (t), "%s: only available in %s; this instance was instantiated for %s", #fn,    \
         (t) == fmi2ModelExchange ? "ModelExchange" : "CoSimulation",                                \
         c->type == fmi2ModelExchange ? "ModelExchange" : "CoSimulation")

/* --- common functions -------------------------------------------------------------- */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    BEGIN(fmi2SetDebugLogging, ANY_BUT_START);
    unsigned mask = LOG_ERROR;
    NEED(nCategories == 0 || categories, "fmi2SetDebugLogging: categories is NULL but nCategories = %zu",
         nCategories);
    for (size_t i = 0; i < nCategories; i++) {
        const char *s = categories[i] ? categories[i] : "";
        if (!strcmp(s, "logEvents")) mask |= LOG_EVENTS;
        else if (!strcmp(s, "logStatusWarning")) mask |= LOG_WARNING;
        else if (!strcmp(s, "logStatusError")) mask |= LOG_ERROR;
        else if (!strcmp(s, "logAll")) mask |= LOG_ALL;
        else return ERR("fmi2SetDebugLogging: unknown log category '%s' (expected logEvents, "
                        "logStatusWarning, logStatusError or logAll)", s);
    }
    c->log_mask = !loggingOn ? LOG_ERROR : nCategories == 0 ? LOG_ALL : mask;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    ModelInstance probe, *c = &probe;
    (void)fmuResourceLocation;
    (void)visible;
    if (!functions) return NULL;
    memset(&probe, 0, sizeof probe);
    probe.cb = *functions;
    probe.log_mask = LOG_ERROR;
    snprintf(probe.name, sizeof probe.name, "%s", instanceName ? instanceName : "?");
    if (!instanceName || !*instanceName) {
        log_message(c, fmi2Error, LOG_ERROR, "fmi2Instantiate: the instance name is missing");
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, INSTANTIATION_TOKEN) != 0) {
        log_message(c, fmi2Error, LOG_ERROR, "fmi2Instantiate: GUID '%s' does not match this FMU's %s",
                    fmuGUID ? fmuGUID : "(null)", INSTANTIATION_TOKEN);
        return NULL;
    }
    if (fmuType != fmi2ModelExchange && fmuType != fmi2CoSimulation) {
        log_message(c, fmi2Error, LOG_ERROR, "fmi2Instantiate: unknown fmuType %d", (int)fmuType);
        return NULL;
    }
    probe.type = fmuType;
    probe.log_mask = loggingOn ? LOG_ALL : LOG_ERROR;
    probe.state = S_INSTANTIATED;
    c = instance_new(&probe);
    if (!c) log_message(&probe, fmi2Error, LOG_ERROR, "fmi2Instantiate: out of memory");
    return c;
}

void fmi2FreeInstance(fmi2Component comp) {
    ModelInstance *c = (ModelInstance *)comp;
    if (!c || !allowed(c, "fmi2FreeInstance", ANY_BUT_START)) return;
    instance_free(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    BEGIN(fmi2SetupExperiment, S_INSTANTIATED);
    NEED(isfinite(startTime), "fmi2SetupExperiment: startTime %g is not finite", startTime);
    NEED(!toleranceDefined || (isfinite(tolerance) && tolerance > 0 && tolerance < 1),
         "fmi2SetupExperiment: tolerance %g must lie in (0, 1)", tolerance);
    NEED(!stopTimeDefined || (isfinite(stopTime) && stopTime >= startTime),
         "fmi2SetupExperiment: stopTime %g must be finite and not before startTime %g", stopTime, startTime);
    fmi2Status status = fmi2OK;
    if (toleranceDefined) {   /* the integrator's declared range applies to the importer's tolerance too */
        const VarInfo *v = &MODEL_VARS[VR_RTOL];
        double used = fmin(fmax(tolerance, v->min), v->max);
        if (used != tolerance) {
            log_message(c, fmi2Warning, LOG_WARNING,
                        "fmi2SetupExperiment: tolerance %g is outside the range [%g, %g] of %s; using %g", tolerance,
                        v->min, v->max, v->name, used);
            status = fmi2Warning;
        }
        tolerance = used;
    }
    c->tolerance_defined = toleranceDefined ? 1 : 0;
    c->tolerance = tolerance;
    c->start_time = c->d.time = startTime;
    c->stop_time_defined = stopTimeDefined ? 1 : 0;
    c->stop_time = stopTime;
    c->dirty = 1;
    return status;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp) {
    BEGIN(fmi2EnterInitializationMode, S_INSTANTIATED);
    c->state = S_INIT_MODE;
    c->dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp) {
    BEGIN(fmi2ExitInitializationMode, S_INIT_MODE);
    int bad = first_non_finite(c);
    NEED(bad < 0, "fmi2ExitInitializationMode: %s is not finite (%g) at the start values",
         MODEL_VARS[bad].name, c->d.r[bad]);
    init_relations(c);
    /* The samples due at the start time are taken here, in both interfaces, so the first
     * outputs already show them (ME: fmi2NewDiscreteStates then reports the next instant). */
    if (samples_start(c) || event_instant(c)) return fmi2Error;
    c->state = c->type == fmi2CoSimulation ? S_STEP_COMPLETE : S_EVENT_MODE;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component comp) {
    BEGIN(fmi2Terminate, S_EVENT_MODE | S_CONT_TIME_MODE | S_STEP_COMPLETE | S_STEP_FAILED);
    log_message(c, fmi2OK, LOG_EVENTS, "terminated at t=%.17g after %lu steps (%lu rejected), %lu events",
                c->d.time, c->d.solver.n_steps, c->d.solver.n_rejected, c->d.n_events);
    c->state = S_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component comp) {
    BEGIN(fmi2Reset, ANY_BUT_START);
    instance_reset(c);
    c->state = S_INSTANTIATED;
    return fmi2OK;
}

/* --- getting and setting ------------------------------------------------------------ */
fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    BEGIN(fmi2GetReal, MASK_GET_REAL);
    if (nvr == 0) return fmi2OK;
    NEED(vr && value, "fmi2GetReal: vr or value is NULL with nvr = %zu", nvr);
    for (size_t i = 0; i < nvr; i++)
        NEED(vr[i] < N_REALS, "fmi2GetReal: unknown value reference %u (this FMU has %d Real variables)",
             vr[i], N_REALS);
    ensure_computed(c);
    for (size_t i = 0; i < nvr; i++) {
        const VarInfo *v = &MODEL_VARS[vr[i]];
        value[i] = c->d.r[vr[i]];
        /* ME: the importer's integrator may overshoot a bounded state; report it inside its
         * declared range (CS projects after every step, so there this changes nothing). */
        if (v->kind == VK_STATE && value[i] < v->min) value[i] = v->min;
        if (v->kind == VK_STATE && value[i] > v->max) value[i] = v->max;
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    BEGIN(fmi2SetReal, MASK_SET_REAL);
    return instance_set_reals(c, "fmi2SetReal", "Real", vr, nvr, value) ? fmi2Error : fmi2OK;
}

#define NO_VARIABLES(fn, type, mask, ctype)                                                                \
    fmi2Status fn(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, ctype value[]) {         \
        BEGIN(fn, mask);                                                                                   \
        (void)value;                                                                                       \
        NEED(nvr == 0, #fn ": unknown value reference %u (this FMU has no " type " variables)", vr ? vr[0] : 0); \
        return fmi2OK;                                                                                     \
    }
NO_VARIABLES(fmi2GetInteger, "Integer", MASK_GET_REAL, fmi2Integer)
NO_VARIABLES(fmi2GetBoolean, "Boolean", MASK_GET_REAL, fmi2Boolean)
NO_VARIABLES(fmi2GetString, "String", MASK_GET_REAL, fmi2String)
NO_VARIABLES(fmi2SetInteger, "Integer", MASK_SET_REAL, const fmi2Integer)
NO_VARIABLES(fmi2SetBoolean, "Boolean", MASK_SET_REAL, const fmi2Boolean)
NO_VARIABLES(fmi2SetString, "String", MASK_SET_REAL, const fmi2String)

/* --- FMU state (fmu_state.c) -------------------------------------------------------- */
fmi2Status fmi2GetFMUstate(fmi2Component comp, fmi2FMUstate *FMUstate) {
    BEGIN(fmi2GetFMUstate, MASK_FMU_STATE);
    return STATUS(fmu_state_get(c, "fmi2GetFMUstate", FMUstate));
}

fmi2Status fmi2SetFMUstate(fmi2Component comp, fmi2FMUstate FMUstate) {
    BEGIN(fmi2SetFMUstate, MASK_FMU_STATE);
    return STATUS(fmu_state_set(c, "fmi2SetFMUstate", FMUstate));
}

fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate *FMUstate) {
    BEGIN(fmi2FreeFMUstate, MASK_FMU_STATE);
    return STATUS(fmu_state_free(c, "fmi2FreeFMUstate", FMUstate));
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component comp, fmi2FMUstate FMUstate, size_t *size) {
    BEGIN(fmi2SerializedFMUstateSize, MASK_FMU_STATE);
    return STATUS(fmu_state_size(c, "fmi2SerializedFMUstateSize", FMUstate, size));
}

fmi2Status fmi2SerializeFMUstate(fmi2Component comp, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                 size_t size) {
    BEGIN(fmi2SerializeFMUstate, MASK_FMU_STATE);
    return STATUS(fmu_state_serialize(c, "fmi2SerializeFMUstate", FMUstate, serializedState, size));
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component comp, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    BEGIN(fmi2DeSerializeFMUstate, MASK_FMU_STATE);
    return STATUS(fmu_state_deserialize(c, "fmi2DeSerializeFMUstate", serializedState, size, FMUstate));
}

/* --- directional derivatives (instance.c) --------------------------------------------- */
fmi2Status fmi2GetDirectionalDerivative(fmi2Component comp, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    BEGIN(fmi2GetDirectionalDerivative, AFTER_INIT);
    return STATUS(instance_directional_derivative(c, "fmi2GetDirectionalDerivative", vUnknown_ref, nUnknown,
                                                  vKnown_ref, nKnown, dvKnown, dvUnknown));
}

/* --- Model Exchange -------------------------------------------------------------------- */
fmi2Status fmi2EnterEventMode(fmi2Component comp) {
    BEGIN(fmi2EnterEventMode, S_EVENT_MODE | S_CONT_TIME_MODE);
    ONLY(fmi2EnterEventMode, fmi2ModelExchange);
    c->state = S_EVENT_MODE;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component comp, fmi2EventInfo *info) {
    BEGIN(fmi2NewDiscreteStates, S_EVENT_MODE);
    ONLY(fmi2NewDiscreteStates, fmi2ModelExchange);
    NEED(info, "fmi2NewDiscreteStates: fmi2EventInfo is NULL");
    c->states_changed = 0;
    if (event_instant(c)) return fmi2Error;
    double tn = next_sample_time(c);
    /* An importer that passed sample instants (ignoring nextEventTime) gets them one per call, late. */
    int overdue = sample_due(c);
    if (overdue)
        log_message(c, fmi2Warning, LOG_WARNING, "fmi2NewDiscreteStates: the sample instant t=%.17g was passed "
                    "(time is %.17g); it is taken late", tn, c->d.time);
    info->newDiscreteStatesNeeded = overdue ? fmi2True : fmi2False;
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = c->states_changed ? fmi2True : fmi2False;
    info->nextEventTimeDefined = N_CLOCKS > 0 ? fmi2True : fmi2False;   /* the next sample instant */
    info->nextEventTime = N_CLOCKS > 0 ? tn : 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component comp) {
    BEGIN(fmi2EnterContinuousTimeMode, S_EVENT_MODE);
    ONLY(fmi2EnterContinuousTimeMode, fmi2ModelExchange);
    c->state = S_CONT_TIME_MODE;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component comp, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation) {
    BEGIN(fmi2CompletedIntegratorStep, S_CONT_TIME_MODE);
    ONLY(fmi2CompletedIntegratorStep, fmi2ModelExchange);
    (void)noSetFMUStatePriorToCurrentPoint;
    NEED(enterEventMode && terminateSimulation, "fmi2CompletedIntegratorStep: NULL output argument");
    /* A crossing the importer's root finder missed, or a sample instant it passed, is still caught here. */
    *enterEventMode = any_relation_changed(c) || sample_due(c) ? fmi2True : fmi2False;
    *terminateSimulation = fmi2False;
    c->d.solver.n_steps++;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component comp, fmi2Real time) {
    BEGIN(fmi2SetTime, S_EVENT_MODE | S_CONT_TIME_MODE);
    ONLY(fmi2SetTime, fmi2ModelExchange);
    NEED(isfinite(time), "fmi2SetTime: time %g is not finite", time);
    c->d.time = time;
    c->dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component comp, const fmi2Real x[], size_t nx) {
    BEGIN(fmi2SetContinuousStates, S_CONT_TIME_MODE);
    ONLY(fmi2SetContinuousStates, fmi2ModelExchange);
    NEED(nx == N_STATES, "fmi2SetContinuousStates: nx = %zu, this FMU has %d states", nx, N_STATES);
    NEED(nx == 0 || x, "fmi2SetContinuousStates: x is NULL");
    for (size_t i = 0; i < nx; i++)
        NEED(isfinite(x[i]), "fmi2SetContinuousStates: value %g for %s is not finite", x[i],
             MODEL_VARS[VR_STATE0 + i].name);
    memcpy(c->d.r + VR_STATE0, x, nx * sizeof(double));
    c->dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component comp, fmi2Real dx[], size_t nx) {
    BEGIN(fmi2GetDerivatives, MASK_ME_QUERY);
    ONLY(fmi2GetDerivatives, fmi2ModelExchange);
    NEED(nx == N_STATES, "fmi2GetDerivatives: nx = %zu, this FMU has %d states", nx, N_STATES);
    NEED(nx == 0 || dx, "fmi2GetDerivatives: dx is NULL");
    ensure_computed(c);
    memcpy(dx, c->d.r + VR_DER0, nx * sizeof(double));
    for (size_t i = 0; i < nx; i++)
        NEED(isfinite(dx[i]), "fmi2GetDerivatives: %s is not finite (%g) at t=%.17g", MODEL_VARS[VR_DER0 + i].name,
             dx[i], c->d.time);
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component comp, fmi2Real z[], size_t ni) {
    BEGIN(fmi2GetEventIndicators, MASK_ME_QUERY);
    ONLY(fmi2GetEventIndicators, fmi2ModelExchange);
    NEED(ni == N_EVENTS, "fmi2GetEventIndicators: ni = %zu, this FMU has %d event indicators", ni, N_EVENTS);
    NEED(ni == 0 || z, "fmi2GetEventIndicators: z is NULL");
    if (ni == 0) return fmi2OK;
    if (instance_indicators(c, z)) return fmi2Error;
    /* Shift each indicator away from zero on the side of its relation, as the standard
     * recommends: the importer's root then lies just past the true crossing (so the
     * relation has surely changed in fmi2NewDiscreteStates) and z != 0 at a restart. */
    for (size_t i = 0; i < ni; i++) z[i] += c->d.cond[i] ? EVENT_EPSILON : -EVENT_EPSILON;
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component comp, fmi2Real x[], size_t nx) {
    BEGIN(fmi2GetContinuousStates, MASK_ME_QUERY);
    ONLY(fmi2GetContinuousStates, fmi2ModelExchange);
    NEED(nx == N_STATES, "fmi2GetContinuousStates: nx = %zu, this FMU has %d states", nx, N_STATES);
    NEED(nx == 0 || x, "fmi2GetContinuousStates: x is NULL");
    memcpy(x, c->d.r + VR_STATE0, nx * sizeof(double));
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component comp, fmi2Real x_nominal[], size_t nx) {
    BEGIN(fmi2GetNominalsOfContinuousStates, S_INSTANTIATED | MASK_ME_QUERY);
    ONLY(fmi2GetNominalsOfContinuousStates, fmi2ModelExchange);
    NEED(nx == N_STATES, "fmi2GetNominalsOfContinuousStates: nx = %zu, this FMU has %d states", nx, N_STATES);
    NEED(nx == 0 || x_nominal, "fmi2GetNominalsOfContinuousStates: x_nominal is NULL");
    for (size_t i = 0; i < nx; i++) x_nominal[i] = 1.0;
    return fmi2OK;
}

/* --- Co-Simulation ------------------------------------------------------------------------ */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    BEGIN(fmi2SetRealInputDerivatives, S_INSTANTIATED | S_INIT_MODE | S_STEP_COMPLETE);
    ONLY(fmi2SetRealInputDerivatives, fmi2CoSimulation);
    (void)vr; (void)order; (void)value;
    NEED(nvr == 0, "fmi2SetRealInputDerivatives: not supported (canInterpolateInputs=\"false\"): inputs are held constant over a step");
    return fmi2OK;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    BEGIN(fmi2GetRealOutputDerivatives, S_STEP_COMPLETE | S_STEP_FAILED | S_STEP_CANCELED | S_TERMINATED | S_ERROR);
    ONLY(fmi2GetRealOutputDerivatives, fmi2CoSimulation);
    (void)vr; (void)order; (void)value;
    NEED(nvr == 0, "fmi2GetRealOutputDerivatives: not supported (maxOutputDerivativeOrder=\"0\")");
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentCommunicationPoint) {
    BEGIN(fmi2DoStep, S_STEP_COMPLETE);
    ONLY(fmi2DoStep, fmi2CoSimulation);
    (void)noSetFMUStatePriorToCurrentCommunicationPoint;
    return STATUS(instance_do_step(c, currentCommunicationPoint, communicationStepSize));
}

fmi2Status fmi2CancelStep(fmi2Component comp) {
    BEGIN(fmi2CancelStep, S_STEP_IN_PROGRESS);
    return fmi2OK;
}

fmi2Status fmi2GetStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Status *value) {
    BEGIN(fmi2GetStatus, MASK_CS_STATUS);
    ONLY(fmi2GetStatus, fmi2CoSimulation);
    (void)value;
    return ERR("fmi2GetStatus: status kind %d is not available (fmi2DoStep never returns fmi2Pending)", (int)s);
}

fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Real *value) {
    BEGIN(fmi2GetRealStatus, MASK_CS_STATUS);
    ONLY(fmi2GetRealStatus, fmi2CoSimulation);
    NEED(value, "fmi2GetRealStatus: value is NULL");
    NEED(s == fmi2LastSuccessfulTime, "fmi2GetRealStatus: only fmi2LastSuccessfulTime is available, not %d", (int)s);
    *value = c->d.time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Integer *value) {
    BEGIN(fmi2GetIntegerStatus, MASK_CS_STATUS);
    ONLY(fmi2GetIntegerStatus, fmi2CoSimulation);
    (void)value;
    return ERR("fmi2GetIntegerStatus: status kind %d is not available", (int)s);
}

fmi2Status fmi2GetBooleanStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Boolean *value) {
    BEGIN(fmi2GetBooleanStatus, MASK_CS_STATUS);
    ONLY(fmi2GetBooleanStatus, fmi2CoSimulation);
    NEED(value, "fmi2GetBooleanStatus: value is NULL");
    NEED(s == fmi2Terminated, "fmi2GetBooleanStatus: only fmi2Terminated is available, not %d", (int)s);
    *value = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component comp, const fmi2StatusKind s, fmi2String *value) {
    BEGIN(fmi2GetStringStatus, MASK_CS_STATUS);
    ONLY(fmi2GetStringStatus, fmi2CoSimulation);
    (void)value;
    return ERR("fmi2GetStringStatus: status kind %d is not available (fmi2DoStep never returns fmi2Pending)", (int)s);
}
