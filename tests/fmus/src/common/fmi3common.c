/* FMI 3.0 (Model Exchange and Co-Simulation) over the shared FMI 2.0 implementation.
 *
 * For test FMUs only.  This translation unit includes fmus/src/common/fmi2common.c, so that the
 * FMI 3 functions below are thin adapters over the very same instance, FMU-state and
 * Dormand-Prince code as the bundled FMI 2.0 FMUs: an FMI 3 build of a model gives the same
 * numbers as its FMI 2 build.  The model supplies its equations through model.h, as for FMI 2
 * (a separate source file of the build).  The binary also exports the fmi2* functions; FMI 3
 * importers ignore them.
 *
 * Value references are those of model.h (index into v[]); one more, M->nv, is the independent
 * variable "time" (read only).  Only Float64 variables exist.  C99.
 */
#include "fmi3Functions.h"

#include "fmi2common.c"

/* What the FMI 2 logger callback needs to forward a message to the FMI 3 one. */
typedef struct {
    fmi3InstanceEnvironment environment;
    fmi3LogMessageCallback logMessage;
} Env3;

/* fmi2common.c hands its logger a message with '%' doubled and no format arguments (printf-like
 * loggers); FMI 3's logMessage takes the message verbatim. */
static void forward_log(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                        fmi2String category, fmi2String message, ...) {
    Env3 *e = (Env3 *)env;
    char out[2048];
    size_t i, j = 0;
    (void)name;
    if (!e || !e->logMessage) return;
    for (i = 0; message && message[i] && j + 1 < sizeof out; i++) {
        if (message[i] == '%' && message[i + 1] == '%') i++;
        out[j++] = message[i];
    }
    out[j] = 0;
    e->logMessage(e->environment, (fmi3Status)status, category, out);
}

static void *alloc_memory(size_t n, size_t size) { return calloc(n, size); }
static void free_memory(void *p) { free(p); }

static fmi3Instance instantiate3(fmi3String instanceName, fmi3String token, fmi2Type type,
                                 fmi3Boolean loggingOn, fmi3InstanceEnvironment environment,
                                 fmi3LogMessageCallback logMessage) {
    fmi2CallbackFunctions cb;
    Env3 *e = (Env3 *)calloc(1, sizeof(Env3));
    Instance *c;
    if (!e) return NULL;
    e->environment = environment;
    e->logMessage = logMessage;
    cb.logger = forward_log;
    cb.allocateMemory = alloc_memory;
    cb.freeMemory = free_memory;
    cb.stepFinished = NULL;
    cb.componentEnvironment = e;
    c = (Instance *)fmi2Instantiate(instanceName, type, token, "", &cb, fmi2False,
                                    loggingOn ? fmi2True : fmi2False);
    if (!c) free(e);
    return c;
}

static fmi3Status st(fmi2Status s) { return (fmi3Status)s; }

#define FAIL3(c, ...) do { logmsg((c), fmi2Error, "logStatusError", __VA_ARGS__); return fmi3Error; } while (0)

/* ------------------------------------------------------------------ common functions */

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    return st(fmi2SetDebugLogging(instance, loggingOn ? fmi2True : fmi2False, nCategories, categories));
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)resourcePath; (void)visible;
    return instantiate3(instanceName, instantiationToken, fmi2ModelExchange, loggingOn,
                        instanceEnvironment, logMessage);
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible,
                                         fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
                                         fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)resourcePath; (void)visible; (void)earlyReturnAllowed;
    (void)requiredIntermediateVariables; (void)nRequiredIntermediateVariables; (void)intermediateUpdate;
    if (eventModeUsed) {
        if (logMessage)
            logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                       "fmi3InstantiateCoSimulation: event mode is not supported (hasEventMode=false)");
        return NULL;
    }
    return instantiate3(instanceName, instantiationToken, fmi2CoSimulation, loggingOn,
                        instanceEnvironment, logMessage);
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible,
                                               fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage,
                                               fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible;
    (void)loggingOn; (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateScheduledExecution: Scheduled Execution is not supported");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) {
    Instance *c = (Instance *)instance;
    void *env;
    if (!c) return;
    env = c->cb.componentEnvironment;
    fmi2FreeInstance(c);
    free(env);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    fmi2Status s = fmi2SetupExperiment(instance, toleranceDefined ? fmi2True : fmi2False, tolerance,
                                       startTime, stopTimeDefined ? fmi2True : fmi2False, stopTime);
    if (s != fmi2OK) return st(s);
    return st(fmi2EnterInitializationMode(instance));
}

/* Co-Simulation continues in Step Mode, Model Exchange in Event Mode: both are the FMI 2 core's
 * run mode. */
fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) { return st(fmi2ExitInitializationMode(instance)); }
fmi3Status fmi3EnterEventMode(fmi3Instance instance) { return st(fmi2EnterEventMode(instance)); }
fmi3Status fmi3Terminate(fmi3Instance instance) { return st(fmi2Terminate(instance)); }
fmi3Status fmi3Reset(fmi3Instance instance) { return st(fmi2Reset(instance)); }

/* ------------------------------------------------------------------ get / set */

#define TIME_VR ((fmi3ValueReference)M->nv)

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Float64 values[], size_t nValues) {
    Instance *c = (Instance *)instance;
    size_t i;
    int has_time = 0;
    if (!c) return fmi3Error;
    if (nValues != nvr) FAIL3(c, "fmi3GetFloat64: %u values for %u scalar variables", (unsigned)nValues, (unsigned)nvr);
    for (i = 0; i < nvr; i++) has_time |= vr[i] == TIME_VR;
    if (!has_time) return st(fmi2GetReal(c, vr, nvr, values));
    for (i = 0; i < nvr; i++) {
        if (vr[i] == TIME_VR) {
            values[i] = c->time;
        } else {
            fmi2Status s = fmi2GetReal(c, &vr[i], 1, &values[i]);
            if (s != fmi2OK) return st(s);
        }
    }
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Float64 values[], size_t nValues) {
    Instance *c = (Instance *)instance;
    size_t i;
    if (!c) return fmi3Error;
    if (nValues != nvr) FAIL3(c, "fmi3SetFloat64: %u values for %u scalar variables", (unsigned)nValues, (unsigned)nvr);
    for (i = 0; i < nvr; i++)
        if (vr[i] == TIME_VR) FAIL3(c, "fmi3SetFloat64: the independent variable time cannot be set");
    return st(fmi2SetReal(c, vr, nvr, values));
}

static fmi3Status none3(fmi3Instance instance, const char *fn, size_t nvr) {
    return st(no_vars((Instance *)instance, fn, nvr));
}

#define NO_VARIABLES(T, CT)                                                                       \
    fmi3Status fmi3Get##T(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,      \
                          CT values[], size_t nValues) {                                         \
        (void)vr; (void)values; (void)nValues; return none3(instance, "fmi3Get" #T, nvr);        \
    }                                                                                            \
    fmi3Status fmi3Set##T(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,      \
                          const CT values[], size_t nValues) {                                   \
        (void)vr; (void)values; (void)nValues; return none3(instance, "fmi3Set" #T, nvr);        \
    }

NO_VARIABLES(Float32, fmi3Float32)
NO_VARIABLES(Int8, fmi3Int8)
NO_VARIABLES(UInt8, fmi3UInt8)
NO_VARIABLES(Int16, fmi3Int16)
NO_VARIABLES(UInt16, fmi3UInt16)
NO_VARIABLES(Int32, fmi3Int32)
NO_VARIABLES(UInt32, fmi3UInt32)
NO_VARIABLES(Int64, fmi3Int64)
NO_VARIABLES(UInt64, fmi3UInt64)
NO_VARIABLES(Boolean, fmi3Boolean)
NO_VARIABLES(String, fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues) {
    (void)vr; (void)valueSizes; (void)values; (void)nValues;
    return none3(instance, "fmi3GetBinary", nvr);
}
fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues) {
    (void)vr; (void)valueSizes; (void)values; (void)nValues;
    return none3(instance, "fmi3SetBinary", nvr);
}
fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Clock values[]) {
    (void)vr; (void)values; return none3(instance, "fmi3GetClock", nvr);
}
fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Clock values[]) {
    (void)vr; (void)values; return none3(instance, "fmi3SetClock", nvr);
}

/* ------------------------------------------------------------------ not provided */

static fmi3Status unsupported(fmi3Instance instance, const char *fn) {
    Instance *c = (Instance *)instance;
    if (!c) return fmi3Error;
    FAIL3(c, "%s: not supported by this FMU", fn);
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference vr,
                                               size_t *nDependencies) {
    (void)vr; (void)nDependencies; return unsupported(instance, "fmi3GetNumberOfVariableDependencies");
}
fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[],
                                       fmi3DependencyKind dependencyKinds[], size_t nDependencies) {
    (void)dependent; (void)elementIndicesOfDependent; (void)independents;
    (void)elementIndicesOfIndependents; (void)dependencyKinds; (void)nDependencies;
    return unsupported(instance, "fmi3GetVariableDependencies");
}
fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                    size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns,
                                    const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[],
                                    size_t nSensitivity) {
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed;
    (void)sensitivity; (void)nSensitivity;
    return unsupported(instance, "fmi3GetAdjointDerivative");
}
fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    return unsupported(instance, "fmi3EnterConfigurationMode");
}
fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    return unsupported(instance, "fmi3ExitConfigurationMode");
}
fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                  fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[]) {
    (void)vr; (void)intervals; (void)qualifiers; return none3(instance, "fmi3GetIntervalDecimal", nvr);
}
fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                   fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[]) {
    (void)vr; (void)counters; (void)resolutions; (void)qualifiers;
    return none3(instance, "fmi3GetIntervalFraction", nvr);
}
fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                               fmi3Float64 shifts[]) {
    (void)vr; (void)shifts; return none3(instance, "fmi3GetShiftDecimal", nvr);
}
fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
    (void)vr; (void)counters; (void)resolutions; return none3(instance, "fmi3GetShiftFraction", nvr);
}
fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                  const fmi3Float64 intervals[]) {
    (void)vr; (void)intervals; return none3(instance, "fmi3SetIntervalDecimal", nvr);
}
fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                   const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)vr; (void)counters; (void)resolutions; return none3(instance, "fmi3SetIntervalFraction", nvr);
}
fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                               const fmi3Float64 shifts[]) {
    (void)vr; (void)shifts; return none3(instance, "fmi3SetShiftDecimal", nvr);
}
fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)vr; (void)counters; (void)resolutions; return none3(instance, "fmi3SetShiftFraction", nvr);
}
fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    return unsupported(instance, "fmi3EvaluateDiscreteStates");
}
fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    (void)clockReference; (void)activationTime;
    return unsupported(instance, "fmi3ActivateModelPartition");
}

/* ------------------------------------------------------------------ FMU state */

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    return st(fmi2GetFMUstate(instance, (fmi2FMUstate *)FMUState));
}
fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    return st(fmi2SetFMUstate(instance, (fmi2FMUstate)FMUState));
}
fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    return st(fmi2FreeFMUstate(instance, (fmi2FMUstate *)FMUState));
}
fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size) {
    return st(fmi2SerializedFMUstateSize(instance, (fmi2FMUstate)FMUState, size));
}
fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState,
                                 fmi3Byte serializedState[], size_t size) {
    return st(fmi2SerializeFMUstate(instance, (fmi2FMUstate)FMUState, (fmi2Byte *)serializedState, size));
}
fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[],
                                   size_t size, fmi3FMUState *FMUState) {
    return st(fmi2DeSerializeFMUstate(instance, (const fmi2Byte *)serializedState, size,
                                      (fmi2FMUstate *)FMUState));
}

/* ------------------------------------------------------------------ derivatives */

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                        size_t nUnknowns, const fmi3ValueReference knowns[],
                                        size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                        fmi3Float64 sensitivity[], size_t nSensitivity) {
    Instance *c = (Instance *)instance;
    if (!c) return fmi3Error;
    if (nSeed != nKnowns || nSensitivity != nUnknowns)
        FAIL3(c, "fmi3GetDirectionalDerivative: seed or sensitivity sizes do not match the scalar knowns and unknowns");
    return st(fmi2GetDirectionalDerivative(c, unknowns, nUnknowns, knowns, nKnowns, seed, sensitivity));
}

/* ------------------------------------------------------------------ events, Model Exchange */

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged,
                                    fmi3Boolean *nextEventTimeDefined, fmi3Float64 *nextEventTime) {
    fmi2EventInfo info;
    fmi2Status s = fmi2NewDiscreteStates(instance, &info);
    if (s != fmi2OK) return st(s);
    if (discreteStatesNeedUpdate) *discreteStatesNeedUpdate = info.newDiscreteStatesNeeded != 0;
    if (terminateSimulation) *terminateSimulation = info.terminateSimulation != 0;
    if (nominalsOfContinuousStatesChanged) *nominalsOfContinuousStatesChanged = info.nominalsOfContinuousStatesChanged != 0;
    if (valuesOfContinuousStatesChanged) *valuesOfContinuousStatesChanged = info.valuesOfContinuousStatesChanged != 0;
    if (nextEventTimeDefined) *nextEventTimeDefined = info.nextEventTimeDefined != 0;
    if (nextEventTime) *nextEventTime = info.nextEventTime;
    return fmi3OK;
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    return st(fmi2EnterContinuousTimeMode(instance));
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation) {
    fmi2Boolean event = fmi2False, terminate = fmi2False;
    fmi2Status s = fmi2CompletedIntegratorStep(instance, noSetFMUStatePriorToCurrentPoint ? fmi2True : fmi2False,
                                               &event, &terminate);
    if (enterEventMode) *enterEventMode = event != 0;
    if (terminateSimulation) *terminateSimulation = terminate != 0;
    return st(s);
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) { return st(fmi2SetTime(instance, time)); }

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 x[], size_t nx) {
    return st(fmi2SetContinuousStates(instance, x, nx));
}
fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 dx[], size_t nx) {
    return st(fmi2GetDerivatives(instance, dx, nx));
}
fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 z[], size_t nz) {
    return st(fmi2GetEventIndicators(instance, z, nz));
}
fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 x[], size_t nx) {
    return st(fmi2GetContinuousStates(instance, x, nx));
}
fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[], size_t nx) {
    return st(fmi2GetNominalsOfContinuousStates(instance, nominals, nx));
}
fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nz) {
    if (!instance || !nz) return fmi3Error;
    *nz = 0;
    return fmi3OK;
}
fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nx) {
    if (!instance || !nx) return fmi3Error;
    *nx = (size_t)M->nx;
    return fmi3OK;
}

/* ------------------------------------------------------------------ Co-Simulation */

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    return st(require((Instance *)instance, "fmi3EnterStepMode", RUN));
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                    const fmi3Int32 orders[], fmi3Float64 values[], size_t nValues) {
    (void)nValues;
    return st(fmi2GetRealOutputDerivatives(instance, vr, nvr, orders, values));
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    Instance *c = (Instance *)instance;
    fmi2Status s = fmi2DoStep(c, currentCommunicationPoint, communicationStepSize,
                              noSetFMUStatePriorToCurrentPoint ? fmi2True : fmi2False);
    if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (earlyReturn) *earlyReturn = fmi3False;
    if (lastSuccessfulTime && c) *lastSuccessfulTime = c->time;
    return st(s);
}
