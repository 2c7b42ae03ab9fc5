/* FMI 2.0 API (ME and CS) over the model interface of model.h.
 * Compiled with -DMODEL_GUID="\"{...}\"" (the guid of modelDescription.xml). */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "model.h"

#ifndef MODEL_GUID
#error MODEL_GUID must be defined
#endif

#define C ((Instance *)c)
#define CHECK(allowed, name) do { if (!c) return fmi2Error; \
    if (fmu_check_state(C, (allowed), (name)) != OK) return fmi2Error; } while (0)

static void fmi2_logger(Instance *inst, Status s, const char *category, const char *msg) {
    fmi2CallbackLogger cb = (fmi2CallbackLogger)inst->cbLogger;
    if (cb) cb((fmi2ComponentEnvironment)inst->env, inst->name, (fmi2Status)s, category, msg);
}

static fmi2Status unsupported(fmi2Component c, const char *function) {
    if (c) log_error(C, "%s is not supported by this FMU.", function);
    return fmi2Error;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    (void)nCategories; (void)categories;
    if (!c) return fmi2Error;
    C->loggingOn = loggingOn ? true : false;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    (void)fmuResourceLocation; (void)visible;
    if (!functions || !functions->logger) return NULL;
    if (!fmuGUID || strcmp(fmuGUID, MODEL_GUID) != 0) {
        functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                          "Wrong GUID.");
        return NULL;
    }
    Instance *inst = fmu_new(instanceName, 2, fmuType == fmi2CoSimulation, loggingOn);
    if (!inst) return NULL;
    inst->env = functions->componentEnvironment;
    inst->cbLogger = (void (*)(void))functions->logger;
    inst->logger = fmi2_logger;
    return inst;
}

void fmi2FreeInstance(fmi2Component c) { fmu_free(C); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    (void)toleranceDefined; (void)tolerance;
    CHECK(Instantiated, "fmi2SetupExperiment");
    C->d.time = C->d.startTime = startTime;
    C->d.stopTimeDefined = stopTimeDefined ? true : false;
    C->d.stopTime = stopTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    CHECK(Instantiated, "fmi2EnterInitializationMode");
    C->d.state = InitializationMode;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    CHECK(InitializationMode, "fmi2ExitInitializationMode");
    if (model_exit_init(C) > Warning) return fmi2Error;
    C->d.state = C->isCS ? StepMode : EventMode;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    CHECK(EventMode | ContinuousTimeMode | StepMode, "fmi2Terminate");
    if (C->errored) {
        log_error(C, "fmi2Terminate called after an error status of doStep (FMI allows only free, reset and get).");
        return fmi2Error;
    }
    C->d.state = Terminated;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    if (!c) return fmi2Error;
    fmu_check_fatal(C);
    C->errored = false;
    memset(&C->d, 0, sizeof C->d);
    C->d.state = Instantiated;
    model_reset(C);
    return fmi2OK;
}

/* ---- get / set ---- */
fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    if (!c) return fmi2Error;
    return (fmi2Status)fmu_get(C, T_FLOAT64, vr, nvr, value, nvr, "fmi2GetReal");
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    if (!c) return fmi2Error;
    return (fmi2Status)fmu_set(C, T_FLOAT64, vr, nvr, value, nvr, "fmi2SetReal");
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    if (!c) return fmi2Error;
    return (fmi2Status)fmu_get(C, T_INT32, vr, nvr, value, nvr, "fmi2GetInteger");
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    if (!c) return fmi2Error;
    return (fmi2Status)fmu_set(C, T_INT32, vr, nvr, value, nvr, "fmi2SetInteger");
}

/* fmi2Boolean is an int: convert one value at a time */
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    if (!c) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        bool b = false;
        fmi2Status s = (fmi2Status)fmu_get(C, T_BOOLEAN, &vr[i], 1, &b, 1, "fmi2GetBoolean");
        if (s > fmi2Warning) return s;
        value[i] = b ? fmi2True : fmi2False;
    }
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    if (!c) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        bool b = value[i] ? true : false;
        fmi2Status s = (fmi2Status)fmu_set(C, T_BOOLEAN, &vr[i], 1, &b, 1, "fmi2SetBoolean");
        if (s > fmi2Warning) return s;
    }
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    (void)vr; (void)value;
    if (!c) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    log_error(C, "fmi2GetString: unknown value reference %u (the FMU has no String variables).", vr[0]);
    return fmi2Error;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    (void)vr; (void)value;
    if (!c) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    log_error(C, "fmi2SetString: unknown value reference %u (the FMU has no String variables).", vr[0]);
    return fmi2Error;
}

/* ---- FMU state ---- */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    if (!c || !FMUstate) return fmi2Error;
    void *s = fmu_copy_state(C, *FMUstate);
    if (!s) return fmi2Error;
    *FMUstate = s;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    if (!c || !FMUstate) return fmi2Error;
    fmu_restore_state(C, FMUstate);
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    if (!c || !FMUstate) return fmi2Error;
    fmu_free_state(*FMUstate);
    *FMUstate = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    (void)FMUstate; (void)size;
    return unsupported(c, "fmi2SerializedFMUstateSize");
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    (void)FMUstate; (void)serializedState; (void)size;
    return unsupported(c, "fmi2SerializeFMUstate");
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    (void)serializedState; (void)size; (void)FMUstate;
    return unsupported(c, "fmi2DeSerializeFMUstate");
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    if (!model_directional) return unsupported(c, "fmi2GetDirectionalDerivative");
    CHECK(InitializationMode | EventMode | ContinuousTimeMode | StepMode | Terminated, "fmi2GetDirectionalDerivative");
    return (fmi2Status)model_directional(C, vUnknown_ref, nUnknown, vKnown_ref, nKnown, dvKnown, dvUnknown);
}

/* ---- Model Exchange ---- */
fmi2Status fmi2EnterEventMode(fmi2Component c) {
    CHECK(EventMode | ContinuousTimeMode, "fmi2EnterEventMode");
    C->d.state = EventMode;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info) {
    CHECK(EventMode, "fmi2NewDiscreteStates");
    if (!info) return fmi2Error;
    Dyn *d = &C->d;
    d->newDiscreteStatesNeeded = d->terminateSimulation = d->nominalsChanged = d->valuesChanged = false;
    model_event_update(C);
    info->newDiscreteStatesNeeded = d->newDiscreteStatesNeeded;
    info->terminateSimulation = d->terminateSimulation;
    info->nominalsOfContinuousStatesChanged = d->nominalsChanged;
    info->valuesOfContinuousStatesChanged = d->valuesChanged;
    info->nextEventTimeDefined = d->nextEventTimeDefined;
    info->nextEventTime = d->nextEventTime;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    CHECK(EventMode, "fmi2EnterContinuousTimeMode");
    C->d.state = ContinuousTimeMode;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint;
    CHECK(ContinuousTimeMode, "fmi2CompletedIntegratorStep");
    if (!enterEventMode || !terminateSimulation) return fmi2Error;
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    CHECK(EventMode | ContinuousTimeMode, "fmi2SetTime");
    if (isnan(time)) {
        log_error(C, "fmi2SetTime: time is NaN.");
        return fmi2Error;
    }
    C->d.time = time;
    return fmi2OK;
}

static fmi2Status check_nx(fmi2Component c, size_t nx, size_t expected, const void *p, const char *f) {
    if (!p && nx > 0) {
        log_error(C, "%s: NULL argument.", f);
        return fmi2Error;
    }
    if (nx != expected) {
        log_error(C, "%s: Expected %zu values but was %zu.", f, expected, nx);
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    CHECK(EventMode | ContinuousTimeMode, "fmi2SetContinuousStates");
    if (check_nx(c, nx, model_n_states(C), x, "fmi2SetContinuousStates") != fmi2OK) return fmi2Error;
    for (size_t i = 0; i < nx; i++)
        if (!isfinite(x[i])) {
            log_error(C, "fmi2SetContinuousStates: state %zu is not finite.", i);
            return fmi2Error;
        }
    model_set_states(C, x);
    return fmi2OK;
}

#define AFTER_INIT (InitializationMode | EventMode | ContinuousTimeMode | Terminated)

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    CHECK(AFTER_INIT, "fmi2GetContinuousStates");
    if (check_nx(c, nx, model_n_states(C), x, "fmi2GetContinuousStates") != fmi2OK) return fmi2Error;
    model_get_states(C, x);
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t nx) {
    CHECK(AFTER_INIT, "fmi2GetDerivatives");
    if (check_nx(c, nx, model_n_states(C), dx, "fmi2GetDerivatives") != fmi2OK) return fmi2Error;
    model_get_derivatives(C, dx);
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t nz) {
    CHECK(AFTER_INIT, "fmi2GetEventIndicators");
    if (check_nx(c, nz, model_n_events(C), z, "fmi2GetEventIndicators") != fmi2OK) return fmi2Error;
    model_get_event_indicators(C, z);
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    CHECK(~(int)StartAndEnd, "fmi2GetNominalsOfContinuousStates");
    if (check_nx(c, nx, model_n_states(C), x_nominal, "fmi2GetNominalsOfContinuousStates") != fmi2OK)
        return fmi2Error;
    for (size_t i = 0; i < nx; i++) x_nominal[i] = 1.0;
    return fmi2OK;
}

/* ---- Co-Simulation ---- */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    return unsupported(c, "fmi2SetRealInputDerivatives");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    return unsupported(c, "fmi2GetRealOutputDerivatives");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentCommunicationPoint) {
    (void)noSetFMUStatePriorToCurrentCommunicationPoint;
    CHECK(StepMode, "fmi2DoStep");
    if (!(communicationStepSize >= 0) || !isfinite(currentCommunicationPoint)) {
        log_error(C, "fmi2DoStep: illegal step size %g or communication point %g.", communicationStepSize,
                  currentCommunicationPoint);
        return fmi2Error;
    }
    if (fabs(currentCommunicationPoint - C->d.time) > 1e-9 * (1.0 + fabs(C->d.time))) {
        log_error(C, "fmi2DoStep: currentCommunicationPoint = %.17g but the FMU is at %.17g.",
                  currentCommunicationPoint, C->d.time);
        return fmi2Error;
    }
    Status s = model_do_step(C, currentCommunicationPoint, communicationStepSize);
    if (s == Fatal) C->fatal = true;
    if (s == Error) C->errored = true;
    if (s > Warning) return (fmi2Status)s;
    C->d.time = currentCommunicationPoint + communicationStepSize;
    return (fmi2Status)s;
}

fmi2Status fmi2CancelStep(fmi2Component c) { return unsupported(c, "fmi2CancelStep"); }

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)s; (void)value;
    return unsupported(c, "fmi2GetStatus");
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    (void)s; (void)value;
    return unsupported(c, "fmi2GetRealStatus");
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s; (void)value;
    return unsupported(c, "fmi2GetIntegerStatus");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    (void)s; (void)value;
    return unsupported(c, "fmi2GetBooleanStatus");
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)s; (void)value;
    return unsupported(c, "fmi2GetStringStatus");
}
