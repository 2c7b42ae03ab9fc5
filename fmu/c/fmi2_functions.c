/*
 * fmi2_functions.c -- FMI 2.0 Co-Simulation shim of the pneumatic plant (and Model Exchange for a
 * model file that has it: the test FMUs of tests/c_fmus.py): translates the FMI 2.0 calls to
 * fmi_instance.c (state machine, checks, FMU state) and plant_core.c (the model). The model
 * equations are CasADi-generated C code (plant_model.c) integrated over each communication step
 * by the RODAS4 solver in plant_solver.c. Build (see modelDescription.xml <SourceFiles>):
 *   gcc -std=c99 -O2 -fPIC -shared -fvisibility=hidden -I<fmi2 headers> fmi2_functions.c fmi_instance.c \
 *       plant_core.c plant_solver.c plant_model.c -lm
 */
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmi_instance.h"

#define IN(c) (FI_ON_CALL(c), (FmiInstance *)(c))

static void forward_log(const FmiInstance *in, FiStatus st, const char *cat, const char *msg) {
    fmi2CallbackLogger logger = (fmi2CallbackLogger)in->logger;
    if (logger) logger(in->env, in->name, (fmi2Status)st, cat, "%s", msg);
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[]) {
    /* errors are logged always; on: also a model's event notes (FiEvents) */
    (void)n; (void)cats;
    if (!c) return fmi2Error;
    IN(c)->logging_on = on != fmi2False;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    fi_any_fn logger = functions ? (fi_any_fn)functions->logger : NULL;
    void *env = functions ? functions->componentEnvironment : NULL;
    int me = type == fmi2ModelExchange;
    (void)resources; (void)visible;
    if (!fi_has_interface(me)) {
        if (functions && functions->logger)
            functions->logger(env, name, fmi2Error, "logStatusError", me
                              ? "fmi2Instantiate: this FMU supports Co-Simulation only (fmi2CoSimulation)"
                              : "fmi2Instantiate: this FMU supports Model Exchange only (fmi2ModelExchange)");
        return NULL;
    }
    return fi_instantiate("fmi2Instantiate", name, guid, me, loggingOn != fmi2False, forward_log, logger, env);
}

void fmi2FreeInstance(fmi2Component c) { fi_free(IN(c)); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real t0,
                               fmi2Boolean stopDef, fmi2Real tStop) {
    (void)stopDef; (void)tStop;
    return (fmi2Status)fi_setup(IN(c), "fmi2SetupExperiment", tolDef, tol, t0);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    return (fmi2Status)fi_enter_init(IN(c), "fmi2EnterInitializationMode");
}
fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    return (fmi2Status)fi_exit_init(IN(c), "fmi2ExitInitializationMode");
}
fmi2Status fmi2Terminate(fmi2Component c) { return (fmi2Status)fi_terminate(IN(c), "fmi2Terminate"); }
fmi2Status fmi2Reset(fmi2Component c) { return (fmi2Status)fi_reset(IN(c), "fmi2Reset"); }

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real value[]) {
    return (fmi2Status)fi_get(IN(c), "fmi2GetReal", FI_FLOAT64, vr, n, value, n);
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real value[]) {
    return (fmi2Status)fi_set(IN(c), "fmi2SetReal", FI_FLOAT64, vr, n, value, n);
}

#define NO_TYPE(fn, T)                                                                             \
    fmi2Status fn(fmi2Component c, const fmi2ValueReference vr[], size_t n, T value[]) {          \
        (void)vr; (void)value;                                                                     \
        return (fmi2Status)fi_no_type(IN(c), #fn, n);                                              \
    }
NO_TYPE(fmi2GetInteger, fmi2Integer)
NO_TYPE(fmi2GetBoolean, fmi2Boolean)
NO_TYPE(fmi2GetString, fmi2String)
NO_TYPE(fmi2SetInteger, const fmi2Integer)
NO_TYPE(fmi2SetBoolean, const fmi2Boolean)
NO_TYPE(fmi2SetString, const fmi2String)

/* ---- FMU state ---------------------------------------------------------------------------- */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) {
    return (fmi2Status)fi_get_state(IN(c), "fmi2GetFMUstate", state);
}
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    return (fmi2Status)fi_set_state(IN(c), "fmi2SetFMUstate", state);
}
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) {
    (void)IN(c);
    return (fmi2Status)fi_free_state(state);
}
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size) {
    (void)IN(c); (void)state;
    return (fmi2Status)fi_state_size(size);
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size) {
    return (fmi2Status)fi_serialize(IN(c), "fmi2SerializeFMUstate", state, (unsigned char *)bytes, size);
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate *state) {
    return (fmi2Status)fi_deserialize(IN(c), "fmi2DeSerializeFMUstate", (const unsigned char *)bytes, size, state);
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real dv[],
                                        fmi2Real dz[]) {
#if FI_HAS_ME && FI_PARTIALS && (FI_BOTH_INTERFACES || FI_INTERFACE_ME)
    /* u: the unknowns, z: the knowns, dv: the seed, dz: the result (FMI 2.0 sec. 2.1.9) */
    if (c && IN(c)->me)
        return (fmi2Status)fi_partials(IN(c), "fmi2GetDirectionalDerivative", 0, u, nu, z, nz, dv, nz, dz, nu);
#endif
    (void)u; (void)nu; (void)z; (void)nz; (void)dv; (void)dz;
    return (fmi2Status)fi_not_provided(IN(c), "fmi2GetDirectionalDerivative",
                                       "not supported (providesDirectionalDerivative=false)");
}

/* ---- Co-Simulation ------------------------------------------------------------------------- */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr; (void)n; (void)order; (void)value;
    return (fmi2Status)fi_not_provided(IN(c), "fmi2SetRealInputDerivatives",
                                       "not supported (canInterpolateInputs=false)");
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr; (void)n; (void)order; (void)value;
    return (fmi2Status)fi_not_provided(IN(c), "fmi2GetRealOutputDerivatives",
                                       "not supported (maxOutputDerivativeOrder=0)");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior) {
    (void)noSetPrior;
    return (fmi2Status)fi_do_step(IN(c), "fmi2DoStep", t, h);
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    return (fmi2Status)fi_not_provided(IN(c), "fmi2CancelStep", "doStep never returns fmi2Pending");
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)IN(c); (void)s; *value = fmi2OK; return fmi2Discard;
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    if (IN(c) && s == fmi2LastSuccessfulTime) { *value = IN(c)->core.t; return fmi2OK; }
    return fmi2Discard;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)IN(c); (void)s; (void)value; return fmi2Discard;
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    (void)IN(c); (void)s; *value = fmi2False; return fmi2Discard;
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)IN(c); (void)s; (void)value; return fmi2Discard;
}

#if FI_HAS_ME && (FI_BOTH_INTERFACES || FI_INTERFACE_ME)
/* ---- Model Exchange (FMI 2.0 sec. 3), for a model file that has it ------------------------- */
fmi2Status fmi2EnterEventMode(fmi2Component c) { return (fmi2Status)fi_enter_event(IN(c), "fmi2EnterEventMode"); }

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info) {
    FiEvents ev;
    FiStatus st = fi_update_discrete(IN(c), "fmi2NewDiscreteStates", &ev);
    if (st == FI_OK && info) {
        info->newDiscreteStatesNeeded = fmi2False;   /* an update finds all at once */
        info->terminateSimulation = ev.terminate ? fmi2True : fmi2False;
        info->nominalsOfContinuousStatesChanged = fmi2False;
        info->valuesOfContinuousStatesChanged = ev.values_changed ? fmi2True : fmi2False;
        info->nextEventTimeDefined = ev.next_defined ? fmi2True : fmi2False;
        info->nextEventTime = ev.next_time;
    }
    return (fmi2Status)st;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    return (fmi2Status)fi_enter_cont(IN(c), "fmi2EnterContinuousTimeMode");
}
fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean nsp, fmi2Boolean *ev, fmi2Boolean *term) {
    (void)nsp;
    if (ev) *ev = fmi2False;
    if (term) *term = fmi2False;
    return (fmi2Status)fi_completed_step(IN(c), "fmi2CompletedIntegratorStep");
}
fmi2Status fmi2SetTime(fmi2Component c, fmi2Real t) { return (fmi2Status)fi_set_time(IN(c), "fmi2SetTime", t); }
fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t n) {
    return (fmi2Status)fi_set_states(IN(c), "fmi2SetContinuousStates", x, n);
}
fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real d[], size_t n) {
    return (fmi2Status)fi_get_derivatives(IN(c), "fmi2GetDerivatives", d, n);
}
fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t n) {
    return (fmi2Status)fi_get_event_indicators(IN(c), "fmi2GetEventIndicators", z, n);
}
fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t n) {
    return (fmi2Status)fi_get_states(IN(c), "fmi2GetContinuousStates", x, n);
}
fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x[], size_t n) {
    return (fmi2Status)fi_get_nominals(IN(c), "fmi2GetNominalsOfContinuousStates", x, n);
}
#endif
