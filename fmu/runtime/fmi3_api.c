/* The FMI 3.0 API of every smarobot FMU: the functions of fmi3Functions.h over the same
 * instance, solver and generated model as fmi2_api.c (an FMU is built with one of the two).
 *
 * Conventions (as in fmi2_api.c):
 * - A misuse (illegal call sequence, bad argument, non-finite or out-of-range value)
 *   returns fmi3Error with a log message and changes nothing.
 * - A numerical failure inside fmi3DoStep puts the instance into the Error state; a
 *   restored FMU state (fmi3SetFMUState) or fmi3Reset makes it usable again.
 * - All variables are Float64: the Float64 functions act on them, the other types report
 *   an unknown value reference. Event indicators are Float64 variables too (FMI 3 lists
 *   them in ModelStructure): value references N_REALS .. N_REALS + N_EVENTS - 1, computed
 *   on demand, never stored; then time, the independent variable (VR_TIME).
 * - Sampled blocks are time events (nextEventTime), not FMI 3 clocks: there is no
 *   ScheduledExecution and no Clock variable; docs/fmu.md says why.
 * - The instance (instance.c) speaks FMI 2 types: its logger is an adapter that passes
 *   each message on to the FMI 3 logMessage callback (FMI 3 has no memory callbacks:
 *   the instance uses calloc/free).
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "instance.h"

#define ANY_BUT_START (S_INSTANTIATED | S_INIT_MODE | S_EVENT_MODE | S_CONT_TIME_MODE | S_STEP_COMPLETE | \
                       S_STEP_IN_PROGRESS | S_STEP_FAILED | S_STEP_CANCELED | S_TERMINATED | S_ERROR)
#define AFTER_INIT (S_INIT_MODE | S_EVENT_MODE | S_CONT_TIME_MODE | S_STEP_COMPLETE | S_STEP_FAILED | \
                    S_STEP_CANCELED | S_TERMINATED | S_ERROR)
#define MASK_GET AFTER_INIT
#define MASK_SET (S_INSTANTIATED | S_INIT_MODE | S_EVENT_MODE | S_CONT_TIME_MODE | S_STEP_COMPLETE)
#define MASK_FMU_STATE (S_INSTANTIATED | S_INIT_MODE | S_EVENT_MODE | S_CONT_TIME_MODE | S_STEP_COMPLETE | \
                        S_STEP_FAILED | S_STEP_CANCELED | S_TERMINATED | S_ERROR)
#define MASK_ME_QUERY (S_INIT_MODE | S_EVENT_MODE | S_CONT_TIME_MODE | S_TERMINATED | S_ERROR)
#define EVENT_EPSILON 1e-9
#define VR_INDICATOR0 N_REALS
#define VR_TIME (N_REALS + N_EVENTS)     /* the independent variable */
#define N_FLOAT64 (N_REALS + N_EVENTS + 1)

/* --- the logger adapter ------------------------------------------------------------- */
typedef struct {
    fmi3LogMessageCallback log;
    fmi3InstanceEnvironment env;
} Fmi3Logger;

/* log_message doubles every '%' (an FMI 2 logger's message is a format): undo that. */
static void forward_log(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                        fmi2String message, ...) {
    const Fmi3Logger *l = (const Fmi3Logger *)env;
    char text[1024];
    size_t j = 0;
    (void)name;
    if (!l || !l->log) return;
    for (size_t i = 0; message[i] && j + 1 < sizeof text; i++) {
        if (message[i] == '%' && message[i + 1] == '%') i++;
        text[j++] = message[i];
    }
    text[j] = '\0';
    l->log(l->env, (fmi3Status)status, category, text);
}

#define ERR(...) (log_message(c, fmi2Error, LOG_ERROR, __VA_ARGS__), fmi3Error)
#define STATUS(failed) ((failed) ? fmi3Error : fmi3OK)   /* of a call into the instance: 0 or -1 */

static int allowed(ModelInstance *c, const char *fn, unsigned mask) {
    if (c->state & mask) return 1;
    log_message(c, fmi2Error, LOG_ERROR, "%s: illegal call sequence: not allowed in state %s", fn,
                instance_state_name(c->state));
    return 0;
}

#define BEGIN(fn, mask)                                \
    ModelInstance *c = (ModelInstance *)instance;      \
    if (!c) return fmi3Error;                          \
    if (!allowed(c, #fn, (mask))) return fmi3Error

#define NEED(cond, ...) do { if (!(cond)) return ERR(__VA_ARGS__); } while (0)

#define ONLY(fn, t)                                                                                 \
    NEED(c->type == (t), "%s: only available in %s; this instance was instantiated for %s", #fn,    \
         (t) == fmi2ModelExchange ? "ModelExchange" : "CoSimulation",                                \
         c->type == fmi2ModelExchange ? "ModelExchange" : "CoSimulation")

/* --- common functions -------------------------------------------------------------- */
const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    BEGIN(fmi3SetDebugLogging, ANY_BUT_START);
    unsigned mask = LOG_ERROR;
    NEED(nCategories == 0 || categories, "fmi3SetDebugLogging: categories is NULL but nCategories = %zu",
         nCategories);
    for (size_t i = 0; i < nCategories; i++) {
        const char *s = categories[i] ? categories[i] : "";
        if (!strcmp(s, "logEvents")) mask |= LOG_EVENTS;
        else if (!strcmp(s, "logStatusWarning")) mask |= LOG_WARNING;
        else if (!strcmp(s, "logStatusError")) mask |= LOG_ERROR;
        else if (!strcmp(s, "logAll")) mask |= LOG_ALL;
        else return ERR("fmi3SetDebugLogging: unknown log category '%s' (expected logEvents, "
                        "logStatusWarning, logStatusError or logAll)", s);
    }
    c->log_mask = !loggingOn ? LOG_ERROR : nCategories == 0 ? LOG_ALL : mask;
    return fmi3OK;
}

static fmi3Instance instantiate(const char *fn, fmi2Type type, fmi3String instanceName, fmi3String token,
                                fmi3Boolean loggingOn, fmi3InstanceEnvironment env, fmi3LogMessageCallback log,
                                const char *refusal) {
    ModelInstance probe, *c = &probe;
    Fmi3Logger local = {log, env};
    memset(&probe, 0, sizeof probe);
    probe.cb.logger = forward_log;
    probe.cb.componentEnvironment = &local;
    probe.log_mask = LOG_ERROR;
    probe.fmi3 = 1;
    snprintf(probe.name, sizeof probe.name, "%s", instanceName ? instanceName : "?");
    if (!instanceName || !*instanceName) {
        log_message(c, fmi2Error, LOG_ERROR, "%s: the instance name is missing", fn);
        return NULL;
    }
    if (!token || strcmp(token, INSTANTIATION_TOKEN) != 0) {
        log_message(c, fmi2Error, LOG_ERROR, "%s: instantiationToken '%s' does not match this FMU's %s", fn,
                    token ? token : "(null)", INSTANTIATION_TOKEN);
        return NULL;
    }
    if (refusal) {
        log_message(c, fmi2Error, LOG_ERROR, "%s: %s", fn, refusal);
        return NULL;
    }
    Fmi3Logger *kept = (Fmi3Logger *)calloc(1, sizeof *kept);
    if (!kept) {
        log_message(c, fmi2Error, LOG_ERROR, "%s: out of memory", fn);
        return NULL;
    }
    *kept = local;
    probe.cb.componentEnvironment = kept;
    probe.type = type;
    probe.log_mask = loggingOn ? LOG_ALL : LOG_ERROR;
    probe.state = S_INSTANTIATED;
    c = instance_new(&probe);
    if (!c) {
        probe.cb.componentEnvironment = &local;
        free(kept);
        log_message(&probe, fmi2Error, LOG_ERROR, "%s: out of memory", fn);
    }
    return c;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)resourcePath;
    (void)visible;
    return instantiate("fmi3InstantiateModelExchange", fmi2ModelExchange, instanceName, instantiationToken,
                       loggingOn, instanceEnvironment, logMessage, NULL);
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)resourcePath;
    (void)visible;
    (void)earlyReturnAllowed;            /* fmi3DoStep never returns early */
    (void)requiredIntermediateVariables;
    (void)intermediateUpdate;            /* no intermediate updates: nothing is asked of the importer */
    const char *refusal = eventModeUsed ? "eventModeUsed is true, but this FMU has no CoSimulation event mode "
                                          "(hasEventMode=\"false\"): its events are handled inside fmi3DoStep"
                          : nRequiredIntermediateVariables ? "requiredIntermediateVariables given, but this FMU "
                                                              "provides no intermediate updates" : NULL;
    return instantiate("fmi3InstantiateCoSimulation", fmi2CoSimulation, instanceName, instantiationToken, loggingOn,
                       instanceEnvironment, logMessage, refusal);
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)resourcePath; (void)visible; (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    return instantiate("fmi3InstantiateScheduledExecution", fmi2CoSimulation, instanceName, instantiationToken,
                       loggingOn, instanceEnvironment, logMessage,
                       "this FMU provides ModelExchange and CoSimulation, not ScheduledExecution");
}

void fmi3FreeInstance(fmi3Instance instance) {
    ModelInstance *c = (ModelInstance *)instance;
    if (!c || !allowed(c, "fmi3FreeInstance", ANY_BUT_START)) return;
    void *logger = c->cb.componentEnvironment;
    instance_free(c);
    free(logger);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    BEGIN(fmi3EnterInitializationMode, S_INSTANTIATED);
    NEED(isfinite(startTime), "fmi3EnterInitializationMode: startTime %g is not finite", startTime);
    NEED(!toleranceDefined || (isfinite(tolerance) && tolerance > 0 && tolerance < 1),
         "fmi3EnterInitializationMode: tolerance %g must lie in (0, 1)", tolerance);
    NEED(!stopTimeDefined || (isfinite(stopTime) && stopTime >= startTime),
         "fmi3EnterInitializationMode: stopTime %g must be finite and not before startTime %g", stopTime, startTime);
    fmi3Status status = fmi3OK;
    if (toleranceDefined) {   /* the integrator's declared range applies to the importer's tolerance too */
        const VarInfo *v = &MODEL_VARS[VR_RTOL];
        double used = fmin(fmax(tolerance, v->min), v->max);
        if (used != tolerance) {
            log_message(c, fmi2Warning, LOG_WARNING,
                        "fmi3EnterInitializationMode: tolerance %g is outside the range [%g, %g] of %s; using %g",
                        tolerance, v->min, v->max, v->name, used);
            status = fmi3Warning;
        }
        tolerance = used;
    }
    c->tolerance_defined = toleranceDefined ? 1 : 0;
    c->tolerance = tolerance;
    c->start_time = c->d.time = startTime;
    c->stop_time_defined = stopTimeDefined ? 1 : 0;
    c->stop_time = stopTime;
    c->state = S_INIT_MODE;
    c->dirty = 1;
    return status;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    BEGIN(fmi3ExitInitializationMode, S_INIT_MODE);
    int bad = first_non_finite(c);
    NEED(bad < 0, "fmi3ExitInitializationMode: %s is not finite (%g) at the start values", MODEL_VARS[bad].name,
         c->d.r[bad]);
    init_relations(c);
    /* The samples due at the start time are taken here, in both interfaces (as in FMI 2). */
    if (samples_start(c) || event_instant(c)) return fmi3Error;
    c->state = c->type == fmi2CoSimulation ? S_STEP_COMPLETE : S_EVENT_MODE;
    return fmi3OK;
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    BEGIN(fmi3EnterEventMode, S_EVENT_MODE | S_CONT_TIME_MODE | S_STEP_COMPLETE);
    ONLY(fmi3EnterEventMode, fmi2ModelExchange);
    c->state = S_EVENT_MODE;
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    BEGIN(fmi3Terminate, S_EVENT_MODE | S_CONT_TIME_MODE | S_STEP_COMPLETE | S_STEP_FAILED);
    log_message(c, fmi2OK, LOG_EVENTS, "terminated at t=%.17g after %lu steps (%lu rejected), %lu events",
                c->d.time, c->d.solver.n_steps, c->d.solver.n_rejected, c->d.n_events);
    c->state = S_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    BEGIN(fmi3Reset, ANY_BUT_START);
    instance_reset(c);
    c->state = S_INSTANTIATED;
    return fmi3OK;
}

/* --- getting and setting ------------------------------------------------------------ */
fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Float64 values[], size_t nValues) {
    BEGIN(fmi3GetFloat64, MASK_GET);
    const fmi3ValueReference *vr = valueReferences;
    double z[ALLOC_SIZE(N_EVENTS)];
    int need_z = 0;
    if (nValueReferences == 0) return fmi3OK;
    NEED(vr && values, "fmi3GetFloat64: valueReferences or values is NULL with nValueReferences = %zu",
         nValueReferences);
    NEED(nValues == nValueReferences, "fmi3GetFloat64: nValues = %zu for %zu scalar variables (expected equal)",
         nValues, nValueReferences);
    for (size_t i = 0; i < nValueReferences; i++) {
        NEED(vr[i] < N_FLOAT64, "fmi3GetFloat64: unknown value reference %u (this FMU has %d Float64 variables)",
             vr[i], N_FLOAT64);
        if (vr[i] >= VR_INDICATOR0 && vr[i] != VR_TIME) need_z = 1;
    }
    ensure_computed(c);
    if (need_z && instance_indicators(c, z)) return fmi3Error;
    for (size_t i = 0; i < nValueReferences; i++) {
        if (vr[i] == VR_TIME) {
            values[i] = c->d.time;
            continue;
        }
        if (vr[i] >= VR_INDICATOR0) {
            values[i] = z[vr[i] - VR_INDICATOR0];
            continue;
        }
        const VarInfo *v = &MODEL_VARS[vr[i]];
        values[i] = c->d.r[vr[i]];
        /* ME: the importer's integrator may overshoot a bounded state; report it inside its range. */
        if (v->kind == VK_STATE && values[i] < v->min) values[i] = v->min;
        if (v->kind == VK_STATE && values[i] > v->max) values[i] = v->max;
    }
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Float64 values[], size_t nValues) {
    BEGIN(fmi3SetFloat64, MASK_SET);
    NEED(nValues == nValueReferences, "fmi3SetFloat64: nValues = %zu for %zu scalar variables (expected equal)",
         nValues, nValueReferences);
    for (size_t i = 0; i < nValueReferences && valueReferences; i++) {
        fmi3ValueReference vr = valueReferences[i];
        NEED(vr != VR_TIME, "fmi3SetFloat64: %u is time, the independent variable, and cannot be set", vr);
        NEED(vr < VR_INDICATOR0 || vr >= N_FLOAT64, "fmi3SetFloat64: %u is the event indicator of %s and cannot "
             "be set", vr, EVENT_NAMES[vr < VR_TIME ? vr - VR_INDICATOR0 : 0]);
    }
    return instance_set_reals(c, "fmi3SetFloat64", "Float64", valueReferences, nValueReferences, values)
           ? fmi3Error : fmi3OK;
}

/* The other variable types: this FMU has none, so any value reference is unknown. */
#define NO_VARIABLES(fn, type, mask, ctype)                                                                   \
    fmi3Status fn(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, ctype values[],          \
                  size_t nValues) {                                                                           \
        BEGIN(fn, mask);                                                                                      \
        (void)values; (void)nValues;                                                                          \
        NEED(nvr == 0, #fn ": unknown value reference %u (this FMU has no " type " variables)", vr ? vr[0] : 0); \
        return fmi3OK;                                                                                        \
    }
NO_VARIABLES(fmi3GetFloat32, "Float32", MASK_GET, fmi3Float32)
NO_VARIABLES(fmi3GetInt8, "Int8", MASK_GET, fmi3Int8)
NO_VARIABLES(fmi3GetUInt8, "UInt8", MASK_GET, fmi3UInt8)
NO_VARIABLES(fmi3GetInt16, "Int16", MASK_GET, fmi3Int16)
NO_VARIABLES(fmi3GetUInt16, "UInt16", MASK_GET, fmi3UInt16)
NO_VARIABLES(fmi3GetInt32, "Int32", MASK_GET, fmi3Int32)
NO_VARIABLES(fmi3GetUInt32, "UInt32", MASK_GET, fmi3UInt32)
NO_VARIABLES(fmi3GetInt64, "Int64", MASK_GET, fmi3Int64)
NO_VARIABLES(fmi3GetUInt64, "UInt64", MASK_GET, fmi3UInt64)
NO_VARIABLES(fmi3GetBoolean, "Boolean", MASK_GET, fmi3Boolean)
NO_VARIABLES(fmi3GetString, "String", MASK_GET, fmi3String)
NO_VARIABLES(fmi3SetFloat32, "Float32", MASK_SET, const fmi3Float32)
NO_VARIABLES(fmi3SetInt8, "Int8", MASK_SET, const fmi3Int8)
NO_VARIABLES(fmi3SetUInt8, "UInt8", MASK_SET, const fmi3UInt8)
NO_VARIABLES(fmi3SetInt16, "Int16", MASK_SET, const fmi3Int16)
NO_VARIABLES(fmi3SetUInt16, "UInt16", MASK_SET, const fmi3UInt16)
NO_VARIABLES(fmi3SetInt32, "Int32", MASK_SET, const fmi3Int32)
NO_VARIABLES(fmi3SetUInt32, "UInt32", MASK_SET, const fmi3UInt32)
NO_VARIABLES(fmi3SetInt64, "Int64", MASK_SET, const fmi3Int64)
NO_VARIABLES(fmi3SetUInt64, "UInt64", MASK_SET, const fmi3UInt64)
NO_VARIABLES(fmi3SetBoolean, "Boolean", MASK_SET, const fmi3Boolean)
NO_VARIABLES(fmi3SetString, "String", MASK_SET, const fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, size_t valueSizes[],
                         fmi3Binary values[], size_t nValues) {
    BEGIN(fmi3GetBinary, MASK_GET);
    (void)valueSizes; (void)values; (void)nValues;
    NEED(nvr == 0, "fmi3GetBinary: unknown value reference %u (this FMU has no Binary variables)", vr ? vr[0] : 0);
    return fmi3OK;
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const size_t valueSizes[],
                         const fmi3Binary values[], size_t nValues) {
    BEGIN(fmi3SetBinary, MASK_SET);
    (void)valueSizes; (void)values; (void)nValues;
    NEED(nvr == 0, "fmi3SetBinary: unknown value reference %u (this FMU has no Binary variables)", vr ? vr[0] : 0);
    return fmi3OK;
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Clock values[]) {
    BEGIN(fmi3GetClock, MASK_GET);
    (void)values;
    NEED(nvr == 0, "fmi3GetClock: unknown value reference %u (this FMU has no clocks: sampled blocks are time "
         "events)", vr ? vr[0] : 0);
    return fmi3OK;
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Clock values[]) {
    BEGIN(fmi3SetClock, MASK_SET);
    (void)values;
    NEED(nvr == 0, "fmi3SetClock: unknown value reference %u (this FMU has no clocks: sampled blocks are time "
         "events)", vr ? vr[0] : 0);
    return fmi3OK;
}

/* --- variable dependencies: the ModelStructure says them; not available at run time ------- */
fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference,
                                               size_t *nDependencies) {
    BEGIN(fmi3GetNumberOfVariableDependencies, ANY_BUT_START);
    (void)nDependencies;
    return ERR("fmi3GetNumberOfVariableDependencies: not provided (value reference %u): the dependencies are in "
               "modelDescription.xml's ModelStructure", valueReference);
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) {
    BEGIN(fmi3GetVariableDependencies, ANY_BUT_START);
    (void)elementIndicesOfDependent; (void)independents; (void)elementIndicesOfIndependents;
    (void)dependencyKinds; (void)nDependencies;
    return ERR("fmi3GetVariableDependencies: not provided (value reference %u): the dependencies are in "
               "modelDescription.xml's ModelStructure", dependent);
}

/* --- FMU state (fmu_state.c) -------------------------------------------------------- */
fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    BEGIN(fmi3GetFMUState, MASK_FMU_STATE);
    return STATUS(fmu_state_get(c, "fmi3GetFMUState", FMUState));
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    BEGIN(fmi3SetFMUState, MASK_FMU_STATE);
    return STATUS(fmu_state_set(c, "fmi3SetFMUState", FMUState));
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    BEGIN(fmi3FreeFMUState, MASK_FMU_STATE);
    return STATUS(fmu_state_free(c, "fmi3FreeFMUState", FMUState));
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size) {
    BEGIN(fmi3SerializedFMUStateSize, MASK_FMU_STATE);
    return STATUS(fmu_state_size(c, "fmi3SerializedFMUStateSize", FMUState, size));
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                 size_t size) {
    BEGIN(fmi3SerializeFMUState, MASK_FMU_STATE);
    return STATUS(fmu_state_serialize(c, "fmi3SerializeFMUState", FMUState, (fmi2Byte *)serializedState, size));
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState) {
    BEGIN(fmi3DeserializeFMUState, MASK_FMU_STATE);
    return STATUS(fmu_state_deserialize(c, "fmi3DeserializeFMUState", (const fmi2Byte *)serializedState, size,
                                        FMUState));
}

/* --- directional derivatives (instance.c) --------------------------------------------- */
fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                        size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    BEGIN(fmi3GetDirectionalDerivative, AFTER_INIT);
    if (nUnknowns == 0) return fmi3OK;
    NEED(nSeed == nKnowns && nSensitivity == nUnknowns,
         "fmi3GetDirectionalDerivative: nSeed = %zu and nSensitivity = %zu must equal nKnowns = %zu and nUnknowns = "
         "%zu (all variables are scalars)", nSeed, nSensitivity, nKnowns, nUnknowns);
    return STATUS(instance_directional_derivative(c, "fmi3GetDirectionalDerivative", unknowns, nUnknowns, knowns,
                                                  nKnowns, seed, sensitivity));
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                    size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    BEGIN(fmi3GetAdjointDerivative, AFTER_INIT);
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity;
    (void)nSensitivity;
    return ERR("fmi3GetAdjointDerivative: not provided (providesAdjointDerivatives=\"false\"); use "
               "fmi3GetDirectionalDerivative");
}

/* --- configuration mode and clocks: not provided ----------------------------------------- */
#define NOT_PROVIDED(fn, why) return ERR(#fn ": not provided: " why)
#define CLOCKS "this FMU has no clocks (sampled blocks are time events, docs/fmu.md)"

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    BEGIN(fmi3EnterConfigurationMode, ANY_BUT_START);
    NOT_PROVIDED(fmi3EnterConfigurationMode, "this FMU has no structural parameters");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    BEGIN(fmi3ExitConfigurationMode, ANY_BUT_START);
    NOT_PROVIDED(fmi3ExitConfigurationMode, "this FMU has no structural parameters");
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                  fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[]) {
    BEGIN(fmi3GetIntervalDecimal, ANY_BUT_START);
    (void)vr; (void)nvr; (void)intervals; (void)qualifiers;
    NOT_PROVIDED(fmi3GetIntervalDecimal, CLOCKS);
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                   fmi3UInt64 counters[], fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[]) {
    BEGIN(fmi3GetIntervalFraction, ANY_BUT_START);
    (void)vr; (void)nvr; (void)counters; (void)resolutions; (void)qualifiers;
    NOT_PROVIDED(fmi3GetIntervalFraction, CLOCKS);
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                               fmi3Float64 shifts[]) {
    BEGIN(fmi3GetShiftDecimal, ANY_BUT_START);
    (void)vr; (void)nvr; (void)shifts;
    NOT_PROVIDED(fmi3GetShiftDecimal, CLOCKS);
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
    BEGIN(fmi3GetShiftFraction, ANY_BUT_START);
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    NOT_PROVIDED(fmi3GetShiftFraction, CLOCKS);
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                  const fmi3Float64 intervals[]) {
    BEGIN(fmi3SetIntervalDecimal, ANY_BUT_START);
    (void)vr; (void)nvr; (void)intervals;
    NOT_PROVIDED(fmi3SetIntervalDecimal, CLOCKS);
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                   const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    BEGIN(fmi3SetIntervalFraction, ANY_BUT_START);
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    NOT_PROVIDED(fmi3SetIntervalFraction, CLOCKS);
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                               const fmi3Float64 shifts[]) {
    BEGIN(fmi3SetShiftDecimal, ANY_BUT_START);
    (void)vr; (void)nvr; (void)shifts;
    NOT_PROVIDED(fmi3SetShiftDecimal, CLOCKS);
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    BEGIN(fmi3SetShiftFraction, ANY_BUT_START);
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    NOT_PROVIDED(fmi3SetShiftFraction, CLOCKS);
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    BEGIN(fmi3EvaluateDiscreteStates, ANY_BUT_START);
    NOT_PROVIDED(fmi3EvaluateDiscreteStates, CLOCKS);
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    BEGIN(fmi3ActivateModelPartition, ANY_BUT_START);
    (void)clockReference; (void)activationTime;
    NOT_PROVIDED(fmi3ActivateModelPartition, "this FMU provides no ScheduledExecution");
}

/* --- events (ModelExchange) -------------------------------------------------------------- */
fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    BEGIN(fmi3UpdateDiscreteStates, S_EVENT_MODE);
    ONLY(fmi3UpdateDiscreteStates, fmi2ModelExchange);
    NEED(discreteStatesNeedUpdate && terminateSimulation && nominalsOfContinuousStatesChanged &&
         valuesOfContinuousStatesChanged && nextEventTimeDefined && nextEventTime,
         "fmi3UpdateDiscreteStates: NULL output argument");
    c->states_changed = 0;
    if (event_instant(c)) return fmi3Error;
    double tn = next_sample_time(c);
    /* An importer that passed sample instants (ignoring nextEventTime) gets them one per call, late. */
    int overdue = sample_due(c);
    if (overdue)
        log_message(c, fmi2Warning, LOG_WARNING, "fmi3UpdateDiscreteStates: the sample instant t=%.17g was passed "
                    "(time is %.17g); it is taken late", tn, c->d.time);
    *discreteStatesNeedUpdate = overdue ? fmi3True : fmi3False;
    *terminateSimulation = fmi3False;
    *nominalsOfContinuousStatesChanged = fmi3False;
    *valuesOfContinuousStatesChanged = c->states_changed ? fmi3True : fmi3False;
    *nextEventTimeDefined = N_CLOCKS > 0 ? fmi3True : fmi3False;   /* the next sample instant */
    *nextEventTime = N_CLOCKS > 0 ? tn : 0.0;
    return fmi3OK;
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    BEGIN(fmi3EnterContinuousTimeMode, S_EVENT_MODE);
    ONLY(fmi3EnterContinuousTimeMode, fmi2ModelExchange);
    c->state = S_CONT_TIME_MODE;
    return fmi3OK;
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation) {
    BEGIN(fmi3CompletedIntegratorStep, S_CONT_TIME_MODE);
    ONLY(fmi3CompletedIntegratorStep, fmi2ModelExchange);
    (void)noSetFMUStatePriorToCurrentPoint;
    NEED(enterEventMode && terminateSimulation, "fmi3CompletedIntegratorStep: NULL output argument");
    /* A crossing the importer's root finder missed, or a sample instant it passed, is still caught here. */
    *enterEventMode = any_relation_changed(c) || sample_due(c) ? fmi3True : fmi3False;
    *terminateSimulation = fmi3False;
    c->d.solver.n_steps++;
    return fmi3OK;
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    BEGIN(fmi3SetTime, S_EVENT_MODE | S_CONT_TIME_MODE);
    ONLY(fmi3SetTime, fmi2ModelExchange);
    NEED(isfinite(time), "fmi3SetTime: time %g is not finite", time);
    c->d.time = time;
    c->dirty = 1;
    return fmi3OK;
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 x[], size_t nx) {
    BEGIN(fmi3SetContinuousStates, S_CONT_TIME_MODE);
    ONLY(fmi3SetContinuousStates, fmi2ModelExchange);
    NEED(nx == N_STATES, "fmi3SetContinuousStates: nContinuousStates = %zu, this FMU has %d states", nx, N_STATES);
    NEED(nx == 0 || x, "fmi3SetContinuousStates: continuousStates is NULL");
    for (size_t i = 0; i < nx; i++)
        NEED(isfinite(x[i]), "fmi3SetContinuousStates: value %g for %s is not finite", x[i],
             MODEL_VARS[VR_STATE0 + i].name);
    if (nx) memcpy(c->d.r + VR_STATE0, x, nx * sizeof(double));
    c->dirty = 1;
    return fmi3OK;
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 dx[], size_t nx) {
    BEGIN(fmi3GetContinuousStateDerivatives, MASK_ME_QUERY);
    ONLY(fmi3GetContinuousStateDerivatives, fmi2ModelExchange);
    NEED(nx == N_STATES, "fmi3GetContinuousStateDerivatives: nContinuousStates = %zu, this FMU has %d states", nx,
         N_STATES);
    NEED(nx == 0 || dx, "fmi3GetContinuousStateDerivatives: derivatives is NULL");
    ensure_computed(c);
    if (nx) memcpy(dx, c->d.r + VR_DER0, nx * sizeof(double));
    for (size_t i = 0; i < nx; i++)
        NEED(isfinite(dx[i]), "fmi3GetContinuousStateDerivatives: %s is not finite (%g) at t=%.17g",
             MODEL_VARS[VR_DER0 + i].name, dx[i], c->d.time);
    return fmi3OK;
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 z[], size_t ni) {
    BEGIN(fmi3GetEventIndicators, MASK_ME_QUERY);
    ONLY(fmi3GetEventIndicators, fmi2ModelExchange);
    NEED(ni == N_EVENTS, "fmi3GetEventIndicators: nEventIndicators = %zu, this FMU has %d event indicators", ni,
         N_EVENTS);
    NEED(ni == 0 || z, "fmi3GetEventIndicators: eventIndicators is NULL");
    if (ni == 0) return fmi3OK;
    if (instance_indicators(c, z)) return fmi3Error;
    /* Shifted away from zero on the side of the relation, as in fmi2GetEventIndicators. */
    for (size_t i = 0; i < ni; i++) z[i] += c->d.cond[i] ? EVENT_EPSILON : -EVENT_EPSILON;
    return fmi3OK;
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 x[], size_t nx) {
    BEGIN(fmi3GetContinuousStates, MASK_ME_QUERY);
    ONLY(fmi3GetContinuousStates, fmi2ModelExchange);
    NEED(nx == N_STATES, "fmi3GetContinuousStates: nContinuousStates = %zu, this FMU has %d states", nx, N_STATES);
    NEED(nx == 0 || x, "fmi3GetContinuousStates: continuousStates is NULL");
    if (nx) memcpy(x, c->d.r + VR_STATE0, nx * sizeof(double));
    return fmi3OK;
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[], size_t nx) {
    BEGIN(fmi3GetNominalsOfContinuousStates, S_INSTANTIATED | MASK_ME_QUERY);
    ONLY(fmi3GetNominalsOfContinuousStates, fmi2ModelExchange);
    NEED(nx == N_STATES, "fmi3GetNominalsOfContinuousStates: nContinuousStates = %zu, this FMU has %d states", nx,
         N_STATES);
    NEED(nx == 0 || nominals, "fmi3GetNominalsOfContinuousStates: nominals is NULL");
    for (size_t i = 0; i < nx; i++) nominals[i] = 1.0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators) {
    BEGIN(fmi3GetNumberOfEventIndicators, ANY_BUT_START);
    NEED(nEventIndicators, "fmi3GetNumberOfEventIndicators: nEventIndicators is NULL");
    *nEventIndicators = N_EVENTS;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates) {
    BEGIN(fmi3GetNumberOfContinuousStates, ANY_BUT_START);
    NEED(nContinuousStates, "fmi3GetNumberOfContinuousStates: nContinuousStates is NULL");
    *nContinuousStates = N_STATES;
    return fmi3OK;
}

/* --- Co-Simulation ------------------------------------------------------------------------ */
fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    BEGIN(fmi3EnterStepMode, S_EVENT_MODE);
    return ERR("fmi3EnterStepMode: not available: this FMU has no CoSimulation event mode (hasEventMode=\"false\")");
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                    const fmi3Int32 orders[], fmi3Float64 values[], size_t nValues) {
    BEGIN(fmi3GetOutputDerivatives, S_STEP_COMPLETE | S_STEP_FAILED | S_STEP_CANCELED | S_TERMINATED | S_ERROR);
    ONLY(fmi3GetOutputDerivatives, fmi2CoSimulation);
    (void)vr; (void)orders; (void)values; (void)nValues;
    NEED(nvr == 0, "fmi3GetOutputDerivatives: not supported (maxOutputDerivativeOrder=\"0\")");
    return fmi3OK;
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint, fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *eventHandlingNeeded,
                      fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    BEGIN(fmi3DoStep, S_STEP_COMPLETE);
    ONLY(fmi3DoStep, fmi2CoSimulation);
    (void)noSetFMUStatePriorToCurrentPoint;
    NEED(eventHandlingNeeded && terminateSimulation && earlyReturn && lastSuccessfulTime,
         "fmi3DoStep: NULL output argument");
    int failed = instance_do_step(c, currentCommunicationPoint, communicationStepSize);
    *eventHandlingNeeded = fmi3False;    /* events are handled inside the step */
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    *lastSuccessfulTime = c->d.time;
    return STATUS(failed);
}
