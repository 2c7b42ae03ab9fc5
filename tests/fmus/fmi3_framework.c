/* FMI 3.0 API (ME and CS) over the model interface of model.h.
 * Compiled with -DMODEL_GUID="\"{...}\"" (the instantiationToken of modelDescription.xml). */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "model.h"

#ifndef MODEL_GUID
#error MODEL_GUID must be defined
#endif

#define C ((Instance *)instance)
#define CHECK(allowed, name) do { if (!instance) return fmi3Error; \
    if (fmu_check_state(C, (allowed), (name)) != OK) return fmi3Error; } while (0)

static void fmi3_logger(Instance *inst, Status s, const char *category, const char *msg) {
    fmi3LogMessageCallback cb = (fmi3LogMessageCallback)inst->cbLogger;
    if (cb) cb((fmi3InstanceEnvironment)inst->env, (fmi3Status)s, category, msg);
}

static fmi3Status unsupported(fmi3Instance instance, const char *function) {
    if (instance) log_error(C, "%s is not supported by this FMU.", function);
    return fmi3Error;
}

static fmi3Instance instantiate(fmi3String instanceName, fmi3String token, bool isCS, fmi3Boolean loggingOn,
                                fmi3InstanceEnvironment env, fmi3LogMessageCallback logMessage) {
    if (!token || strcmp(token, MODEL_GUID) != 0) {
        if (logMessage) logMessage(env, fmi3Error, "logStatusError", "Wrong instantiationToken.");
        return NULL;
    }
    Instance *inst = fmu_new(instanceName, 3, isCS, loggingOn);
    if (!inst) return NULL;
    inst->env = env;
    inst->cbLogger = (void (*)(void))logMessage;
    inst->logger = fmi3_logger;
    return inst;
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    (void)nCategories; (void)categories;
    if (!instance) return fmi3Error;
    C->loggingOn = loggingOn;
    return fmi3OK;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)resourcePath; (void)visible;
    return instantiate(instanceName, instantiationToken, false, loggingOn, instanceEnvironment, logMessage);
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)resourcePath; (void)visible; (void)earlyReturnAllowed; (void)requiredIntermediateVariables;
    (void)nRequiredIntermediateVariables; (void)intermediateUpdate;
    if (eventModeUsed) {
        if (logMessage)
            logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                       "Event mode is not supported in Co-Simulation (hasEventMode=\"false\").");
        return NULL;
    }
    return instantiate(instanceName, instantiationToken, true, loggingOn, instanceEnvironment, logMessage);
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible,
                                               fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError", "Scheduled Execution is not supported.");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) { fmu_free(C); }

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    CHECK(Instantiated | EventMode | StepMode, "fmi3EnterConfigurationMode");
    if (C->d.state == Instantiated) {
        C->d.state = ConfigurationMode;
    } else {
        C->d.stateBeforeReconfiguration = C->d.state;
        C->d.state = ReconfigurationMode;
    }
    return fmi3OK;
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    CHECK(ConfigurationMode | ReconfigurationMode, "fmi3ExitConfigurationMode");
    if (model_exit_config(C) > Warning) return fmi3Error;
    C->d.state = C->d.state == ConfigurationMode ? Instantiated : C->d.stateBeforeReconfiguration;
    return fmi3OK;
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    (void)toleranceDefined; (void)tolerance;
    CHECK(Instantiated, "fmi3EnterInitializationMode");
    C->d.time = C->d.startTime = startTime;
    C->d.stopTimeDefined = stopTimeDefined;
    C->d.stopTime = stopTime;
    C->d.state = InitializationMode;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    CHECK(InitializationMode, "fmi3ExitInitializationMode");
    if (model_exit_init(C) > Warning) return fmi3Error;
    C->d.state = C->isCS ? StepMode : EventMode;
    return fmi3OK;
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    CHECK(EventMode | ContinuousTimeMode, "fmi3EnterEventMode");
    C->d.state = EventMode;
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    CHECK(EventMode | ContinuousTimeMode | StepMode, "fmi3Terminate");
    if (C->errored) {
        log_error(C, "fmi3Terminate called after an error status of doStep (FMI allows only free, reset and get).");
        return fmi3Error;
    }
    C->d.state = Terminated;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    if (!instance) return fmi3Error;
    fmu_check_fatal(C);
    C->errored = false;
    memset(&C->d, 0, sizeof C->d);
    C->d.state = Instantiated;
    model_reset(C);
    return fmi3OK;
}

/* ---- get / set ---- */
#define GETSET(T, CT, TAG)                                                                                  \
    fmi3Status fmi3Get##T(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, CT values[],     \
                          size_t nValues) {                                                                  \
        if (!instance) return fmi3Error;                                                                     \
        return (fmi3Status)fmu_get(C, TAG, vr, nvr, values, nValues, "fmi3Get" #T);                          \
    }                                                                                                        \
    fmi3Status fmi3Set##T(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const CT values[], \
                          size_t nValues) {                                                                  \
        if (!instance) return fmi3Error;                                                                     \
        return (fmi3Status)fmu_set(C, TAG, vr, nvr, values, nValues, "fmi3Set" #T);                          \
    }

GETSET(Float64, fmi3Float64, T_FLOAT64)
GETSET(Float32, fmi3Float32, T_FLOAT32)
GETSET(Int32, fmi3Int32, T_INT32)
GETSET(UInt64, fmi3UInt64, T_UINT64)
GETSET(Boolean, fmi3Boolean, T_BOOLEAN)

/* types without variables in these models: only empty calls succeed */
static fmi3Status no_variables(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const char *f) {
    if (!instance) return fmi3Error;
    if (nvr == 0) return fmi3OK;
    log_error(C, "%s: unknown value reference %u (the FMU has no variables of this type).", f, vr ? vr[0] : 0u);
    return fmi3Error;
}

#define NOVARS(T, CT)                                                                                        \
    fmi3Status fmi3Get##T(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, CT values[],     \
                          size_t nValues) {                                                                  \
        (void)values; (void)nValues;                                                                         \
        return no_variables(instance, vr, nvr, "fmi3Get" #T);                                                \
    }                                                                                                        \
    fmi3Status fmi3Set##T(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const CT values[], \
                          size_t nValues) {                                                                  \
        (void)values; (void)nValues;                                                                         \
        return no_variables(instance, vr, nvr, "fmi3Set" #T);                                                \
    }

NOVARS(Int8, fmi3Int8)
NOVARS(UInt8, fmi3UInt8)
NOVARS(Int16, fmi3Int16)
NOVARS(UInt16, fmi3UInt16)
NOVARS(UInt32, fmi3UInt32)
NOVARS(Int64, fmi3Int64)
NOVARS(String, fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, size_t valueSizes[],
                         fmi3Binary values[], size_t nValues) {
    (void)valueSizes; (void)values; (void)nValues;
    return no_variables(instance, vr, nvr, "fmi3GetBinary");
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues) {
    (void)valueSizes; (void)values; (void)nValues;
    return no_variables(instance, vr, nvr, "fmi3SetBinary");
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Clock values[]) {
    (void)values;
    return no_variables(instance, vr, nvr, "fmi3GetClock");
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Clock values[]) {
    (void)values;
    return no_variables(instance, vr, nvr, "fmi3SetClock");
}

/* ---- dependencies, states, derivatives ---- */
fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference,
                                               size_t *nDependencies) {
    (void)valueReference; (void)nDependencies;
    return unsupported(instance, "fmi3GetNumberOfVariableDependencies");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) {
    (void)dependent; (void)elementIndicesOfDependent; (void)independents; (void)elementIndicesOfIndependents;
    (void)dependencyKinds; (void)nDependencies;
    return unsupported(instance, "fmi3GetVariableDependencies");
}

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    if (!instance || !FMUState) return fmi3Error;
    void *s = fmu_copy_state(C, *FMUState);
    if (!s) return fmi3Error;
    *FMUState = s;
    return fmi3OK;
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    if (!instance || !FMUState) return fmi3Error;
    fmu_restore_state(C, FMUState);
    return fmi3OK;
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    if (!instance || !FMUState) return fmi3Error;
    fmu_free_state(*FMUState);
    *FMUState = NULL;
    return fmi3OK;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size) {
    (void)FMUState; (void)size;
    return unsupported(instance, "fmi3SerializedFMUStateSize");
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                 size_t size) {
    (void)FMUState; (void)serializedState; (void)size;
    return unsupported(instance, "fmi3SerializeFMUState");
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState) {
    (void)serializedState; (void)size; (void)FMUState;
    return unsupported(instance, "fmi3DeserializeFMUState");
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                        size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    if (!model_directional) return unsupported(instance, "fmi3GetDirectionalDerivative");
    CHECK(InitializationMode | EventMode | ContinuousTimeMode | StepMode | Terminated, "fmi3GetDirectionalDerivative");
    if (nSeed != nKnowns || nSensitivity != nUnknowns) {
        log_error(C, "fmi3GetDirectionalDerivative: nSeed and nSensitivity must equal nKnowns and nUnknowns "
                  "(this FMU has scalar variables only).");
        return fmi3Error;
    }
    return (fmi3Status)model_directional(C, unknowns, nUnknowns, knowns, nKnowns, seed, sensitivity);
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                    size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity;
    (void)nSensitivity;
    return unsupported(instance, "fmi3GetAdjointDerivative");
}

/* ---- clocks (not supported) ---- */
fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                  fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[]) {
    (void)vr; (void)nvr; (void)intervals; (void)qualifiers;
    return unsupported(instance, "fmi3GetIntervalDecimal");
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                   fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions; (void)qualifiers;
    return unsupported(instance, "fmi3GetIntervalFraction");
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                               fmi3Float64 shifts[]) {
    (void)vr; (void)nvr; (void)shifts;
    return unsupported(instance, "fmi3GetShiftDecimal");
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return unsupported(instance, "fmi3GetShiftFraction");
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                  const fmi3Float64 intervals[]) {
    (void)vr; (void)nvr; (void)intervals;
    return unsupported(instance, "fmi3SetIntervalDecimal");
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                   const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return unsupported(instance, "fmi3SetIntervalFraction");
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                               const fmi3Float64 shifts[]) {
    (void)vr; (void)nvr; (void)shifts;
    return unsupported(instance, "fmi3SetShiftDecimal");
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return unsupported(instance, "fmi3SetShiftFraction");
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    return unsupported(instance, "fmi3EvaluateDiscreteStates");
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    (void)clockReference; (void)activationTime;
    return unsupported(instance, "fmi3ActivateModelPartition");
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    CHECK(EventMode, "fmi3UpdateDiscreteStates");
    Dyn *d = &C->d;
    d->newDiscreteStatesNeeded = d->terminateSimulation = d->nominalsChanged = d->valuesChanged = false;
    model_event_update(C);
    if (discreteStatesNeedUpdate) *discreteStatesNeedUpdate = d->newDiscreteStatesNeeded;
    if (terminateSimulation) *terminateSimulation = d->terminateSimulation;
    if (nominalsOfContinuousStatesChanged) *nominalsOfContinuousStatesChanged = d->nominalsChanged;
    if (valuesOfContinuousStatesChanged) *valuesOfContinuousStatesChanged = d->valuesChanged;
    if (nextEventTimeDefined) *nextEventTimeDefined = d->nextEventTimeDefined;
    if (nextEventTime) *nextEventTime = d->nextEventTimeDefined ? d->nextEventTime : 0.0;
    return fmi3OK;
}

/* ---- Model Exchange ---- */
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    CHECK(EventMode, "fmi3EnterContinuousTimeMode");
    if (C->isCS) return unsupported(instance, "fmi3EnterContinuousTimeMode in Co-Simulation");
    C->d.state = ContinuousTimeMode;
    return fmi3OK;
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint;
    CHECK(ContinuousTimeMode, "fmi3CompletedIntegratorStep");
    if (!enterEventMode || !terminateSimulation) return fmi3Error;
    *enterEventMode = fmi3False;
    *terminateSimulation = fmi3False;
    return fmi3OK;
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    CHECK(EventMode | ContinuousTimeMode, "fmi3SetTime");
    if (isnan(time)) {
        log_error(C, "fmi3SetTime: time is NaN.");
        return fmi3Error;
    }
    C->d.time = time;
    return fmi3OK;
}

static fmi3Status check_nx(fmi3Instance instance, size_t nx, size_t expected, const void *p, const char *f) {
    if (!p && nx > 0) {
        log_error(C, "%s: NULL argument.", f);
        return fmi3Error;
    }
    if (nx != expected) {
        log_error(C, "%s: Expected %zu values but was %zu.", f, expected, nx);
        return fmi3Error;
    }
    return fmi3OK;
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 x[], size_t nx) {
    CHECK(EventMode | ContinuousTimeMode, "fmi3SetContinuousStates");
    if (check_nx(instance, nx, model_n_states(C), x, "fmi3SetContinuousStates") != fmi3OK) return fmi3Error;
    for (size_t i = 0; i < nx; i++)
        if (!isfinite(x[i])) {
            log_error(C, "fmi3SetContinuousStates: state %zu is not finite.", i);
            return fmi3Error;
        }
    model_set_states(C, x);
    return fmi3OK;
}

#define AFTER_INIT (InitializationMode | EventMode | ContinuousTimeMode | Terminated)

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 x[], size_t nx) {
    CHECK(AFTER_INIT, "fmi3GetContinuousStates");
    if (check_nx(instance, nx, model_n_states(C), x, "fmi3GetContinuousStates") != fmi3OK) return fmi3Error;
    model_get_states(C, x);
    return fmi3OK;
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 dx[], size_t nx) {
    CHECK(AFTER_INIT, "fmi3GetContinuousStateDerivatives");
    if (check_nx(instance, nx, model_n_states(C), dx, "fmi3GetContinuousStateDerivatives") != fmi3OK)
        return fmi3Error;
    model_get_derivatives(C, dx);
    return fmi3OK;
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 z[], size_t nz) {
    CHECK(AFTER_INIT, "fmi3GetEventIndicators");
    if (check_nx(instance, nz, model_n_events(C), z, "fmi3GetEventIndicators") != fmi3OK) return fmi3Error;
    model_get_event_indicators(C, z);
    return fmi3OK;
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[], size_t nx) {
    CHECK(~(int)StartAndEnd, "fmi3GetNominalsOfContinuousStates");
    if (check_nx(instance, nx, model_n_states(C), nominals, "fmi3GetNominalsOfContinuousStates") != fmi3OK)
        return fmi3Error;
    for (size_t i = 0; i < nx; i++) nominals[i] = 1.0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators) {
    CHECK(~(int)StartAndEnd, "fmi3GetNumberOfEventIndicators");
    if (!nEventIndicators) return fmi3Error;
    *nEventIndicators = model_n_events(C);
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates) {
    CHECK(~(int)StartAndEnd, "fmi3GetNumberOfContinuousStates");
    if (!nContinuousStates) return fmi3Error;
    *nContinuousStates = model_n_states(C);
    return fmi3OK;
}

/* ---- Co-Simulation ---- */
fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    CHECK(EventMode, "fmi3EnterStepMode");
    if (!C->isCS) return unsupported(instance, "fmi3EnterStepMode in Model Exchange");
    C->d.state = StepMode;
    return fmi3OK;
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                    const fmi3Int32 orders[], fmi3Float64 values[], size_t nValues) {
    (void)vr; (void)nvr; (void)orders; (void)values; (void)nValues;
    return unsupported(instance, "fmi3GetOutputDerivatives");
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime) {
    (void)noSetFMUStatePriorToCurrentPoint;
    CHECK(StepMode, "fmi3DoStep");
    if (!(communicationStepSize >= 0) || !isfinite(currentCommunicationPoint)) {
        log_error(C, "fmi3DoStep: illegal step size %g or communication point %g.", communicationStepSize,
                  currentCommunicationPoint);
        return fmi3Error;
    }
    if (fabs(currentCommunicationPoint - C->d.time) > 1e-9 * (1.0 + fabs(C->d.time))) {
        log_error(C, "fmi3DoStep: currentCommunicationPoint = %.17g but the FMU is at %.17g.",
                  currentCommunicationPoint, C->d.time);
        return fmi3Error;
    }
    Status s = model_do_step(C, currentCommunicationPoint, communicationStepSize);
    if (s == Fatal) C->fatal = true;
    if (s == Error) C->errored = true;
    if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (earlyReturn) *earlyReturn = fmi3False;
    if (s > Warning) {
        if (lastSuccessfulTime) *lastSuccessfulTime = currentCommunicationPoint;
        return (fmi3Status)s;
    }
    C->d.time = currentCommunicationPoint + communicationStepSize;
    if (lastSuccessfulTime) *lastSuccessfulTime = C->d.time;
    return (fmi3Status)s;
}
