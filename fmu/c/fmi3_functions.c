/*
 * fmi3_functions.c -- FMI 3.0 shim of the pneumatic plant, Co-Simulation or Model Exchange (as
 * built: PLANT_INTERFACE_ME; both, chosen per instance, with FI_BOTH_INTERFACES): translates the FMI 3.0 calls to fmi_instance.c (state machine,
 * checks, FMU state) and plant_core.c (the model), like fmi2_functions.c. Build (see
 * sources/buildDescription.xml):
 *   gcc -std=c99 -O2 -fPIC -shared -fvisibility=hidden -I<fmi3 headers> fmi3_functions.c fmi_instance.c \
 *       plant_core.c plant_solver.c plant_model.c -lm
 */
#include <stdio.h>
#include <string.h>

#include "fmi3Functions.h"
#include "fmi_instance.h"

#define IN(c) (FI_ON_CALL(c), (FmiInstance *)(c))
#define fail(c, func, ...) ((fmi3Status)fi_fail((c), (func), __VA_ARGS__))

static void forward_log(const FmiInstance *in, FiStatus st, const char *cat, const char *msg) {
    fmi3LogMessageCallback logger = (fmi3LogMessageCallback)in->logger;
    char buf[720];
    if (!logger) return;
    /* FMI 3 loggers get no instance name: prefix it so that messages of several FMUs can be told apart */
    snprintf(buf, sizeof buf, "[%s] %s", in->name, msg);
    logger(in->env, (fmi3Status)st, cat, buf);
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean on, size_t n, const fmi3String cats[]) {
    /* errors are logged always; on: also a model's event notes (FiEvents) */
    (void)n; (void)cats;
    if (!c) return fmi3Error;
    IN(c)->logging_on = on;
    return fmi3OK;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String name, fmi3String token, fmi3String res,
                                          fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment env, fmi3LogMessageCallback log) {
    (void)res; (void)visible;
    if (!fi_has_interface(1)) {
        if (log) log(env, fmi3Error, "logStatusError",
                     "fmi3InstantiateModelExchange: this FMU supports Co-Simulation only");
        return NULL;
    }
    return fi_instantiate("fmi3InstantiateModelExchange", name, token, 1, loggingOn, forward_log, (fi_any_fn)log,
                          env);
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String res,
                                         fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference req[], size_t nreq,
                                         fmi3InstanceEnvironment env, fmi3LogMessageCallback log,
                                         fmi3IntermediateUpdateCallback upd) {
    (void)res; (void)visible; (void)eventModeUsed; (void)earlyReturnAllowed; (void)req;
    (void)nreq; (void)upd;
    if (!fi_has_interface(0)) {
        if (log) log(env, fmi3Error, "logStatusError",
                     "fmi3InstantiateCoSimulation: this FMU supports Model Exchange only");
        return NULL;
    }
    return fi_instantiate("fmi3InstantiateCoSimulation", name, token, 0, loggingOn, forward_log, (fi_any_fn)log,
                          env);
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String name, fmi3String token, fmi3String res,
                                               fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment env, fmi3LogMessageCallback log,
                                               fmi3ClockUpdateCallback cu, fmi3LockPreemptionCallback lp,
                                               fmi3UnlockPreemptionCallback up) {
    (void)name; (void)token; (void)res; (void)visible; (void)loggingOn; (void)cu; (void)lp; (void)up;
    if (log) log(env, fmi3Error, "logStatusError",
                 "fmi3InstantiateScheduledExecution: this FMU supports Co-Simulation only");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance c) { fi_free(IN(c)); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean tolDef, fmi3Float64 tol,
                                       fmi3Float64 t0, fmi3Boolean stopDef, fmi3Float64 tStop) {
    fmi3Status st;
    (void)stopDef; (void)tStop;
    st = (fmi3Status)fi_setup(IN(c), "fmi3EnterInitializationMode", tolDef, tol, t0);
    return st != fmi3OK ? st : (fmi3Status)fi_enter_init(IN(c), "fmi3EnterInitializationMode");
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance c) {
    return (fmi3Status)fi_exit_init(IN(c), "fmi3ExitInitializationMode");
}

fmi3Status fmi3EnterEventMode(fmi3Instance c) {
    if (!c) return fmi3Error;
    if (!IN(c)->me) return fail(IN(c), "fmi3EnterEventMode", "no event mode (hasEventMode=false)");
    return (fmi3Status)fi_enter_event(IN(c), "fmi3EnterEventMode");
}
fmi3Status fmi3Terminate(fmi3Instance c) { return (fmi3Status)fi_terminate(IN(c), "fmi3Terminate"); }
fmi3Status fmi3Reset(fmi3Instance c) { return (fmi3Status)fi_reset(IN(c), "fmi3Reset"); }

fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Float64 values[], size_t nv) {
    return (fmi3Status)fi_get(IN(c), "fmi3GetFloat64", FI_FLOAT64, vr, nvr, values, nv);
}

fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Float64 values[], size_t nv) {
    return (fmi3Status)fi_set(IN(c), "fmi3SetFloat64", FI_FLOAT64, vr, nvr, values, nv);
}

#if FI_TYPED
/* the other types pass through the model as doubles (exact for these: Float32, Int32, Boolean and
 * the small UInt64 sizes) */
#define TYPED(T, CT, TYPE)                                                                           \
    fmi3Status fmi3Get##T(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, CT values[], size_t nv) { \
        double buf[FI_MAX_VALUES];                                                                   \
        size_t i;                                                                                    \
        FiStatus st;                                                                                 \
        if (!c) return fmi3Error;                                                                    \
        if (nv > FI_MAX_VALUES) return fail(IN(c), "fmi3Get" #T, "more than %d values in one call: split it", FI_MAX_VALUES); \
        st = fi_get(IN(c), "fmi3Get" #T, TYPE, vr, nvr, buf, nv);                                    \
        for (i = 0; st == FI_OK && i < nv; ++i) values[i] = (CT)buf[i];                              \
        return (fmi3Status)st;                                                                       \
    }                                                                                                \
    fmi3Status fmi3Set##T(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const CT values[], \
                          size_t nv) {                                                               \
        double buf[FI_MAX_VALUES];                                                                   \
        size_t i;                                                                                    \
        if (!c) return fmi3Error;                                                                    \
        if (nv > FI_MAX_VALUES) return fail(IN(c), "fmi3Set" #T, "more than %d values in one call: split it", FI_MAX_VALUES); \
        for (i = 0; i < nv; ++i) buf[i] = (double)values[i];                                         \
        return (fmi3Status)fi_set(IN(c), "fmi3Set" #T, TYPE, vr, nvr, buf, nv);                      \
    }
TYPED(Float32, fmi3Float32, FI_FLOAT32)
TYPED(Int32, fmi3Int32, FI_INT32)
TYPED(UInt64, fmi3UInt64, FI_UINT64)
TYPED(Boolean, fmi3Boolean, FI_BOOLEAN)
#endif

/* ---- types this FMU does not have ---------------------------------------------------------- */
#define NO_GET(fn, T)                                                                              \
    fmi3Status fn(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, T values[], size_t nv) { \
        (void)vr; (void)values; (void)nv;                                                          \
        return (fmi3Status)fi_no_type(IN(c), #fn, nvr);                                            \
    }
#define NO_SET(fn, T) NO_GET(fn, const T)
#if !FI_TYPED
NO_GET(fmi3GetFloat32, fmi3Float32)
NO_GET(fmi3GetInt32, fmi3Int32)
NO_GET(fmi3GetUInt64, fmi3UInt64)
NO_GET(fmi3GetBoolean, fmi3Boolean)
NO_SET(fmi3SetFloat32, fmi3Float32)
NO_SET(fmi3SetInt32, fmi3Int32)
NO_SET(fmi3SetUInt64, fmi3UInt64)
NO_SET(fmi3SetBoolean, fmi3Boolean)
#endif
NO_GET(fmi3GetInt8, fmi3Int8)
NO_GET(fmi3GetUInt8, fmi3UInt8)
NO_GET(fmi3GetInt16, fmi3Int16)
NO_GET(fmi3GetUInt16, fmi3UInt16)
NO_GET(fmi3GetUInt32, fmi3UInt32)
NO_GET(fmi3GetInt64, fmi3Int64)
NO_GET(fmi3GetString, fmi3String)
NO_SET(fmi3SetInt8, fmi3Int8)
NO_SET(fmi3SetUInt8, fmi3UInt8)
NO_SET(fmi3SetInt16, fmi3Int16)
NO_SET(fmi3SetUInt16, fmi3UInt16)
NO_SET(fmi3SetUInt32, fmi3UInt32)
NO_SET(fmi3SetInt64, fmi3Int64)
NO_SET(fmi3SetString, fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, size_t sizes[],
                         fmi3Binary values[], size_t nv) {
    (void)vr; (void)sizes; (void)values; (void)nv;
    return nvr ? fail(IN(c), "fmi3GetBinary", "no Binary variables") : fmi3OK;
}
fmi3Status fmi3SetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const size_t sizes[],
                         const fmi3Binary values[], size_t nv) {
    (void)vr; (void)sizes; (void)values; (void)nv;
    return nvr ? fail(IN(c), "fmi3SetBinary", "no Binary variables") : fmi3OK;
}
fmi3Status fmi3GetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Clock values[]) {
    (void)vr; (void)values;
    return nvr ? fail(IN(c), "fmi3GetClock", "no clocks") : fmi3OK;
}
fmi3Status fmi3SetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Clock values[]) {
    (void)vr; (void)values;
    return nvr ? fail(IN(c), "fmi3SetClock", "no clocks") : fmi3OK;
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance c, fmi3ValueReference vr, size_t *n) {
    (void)vr; (void)n;
    return fail(IN(c), "fmi3GetNumberOfVariableDependencies", "not provided");
}
fmi3Status fmi3GetVariableDependencies(fmi3Instance c, fmi3ValueReference dep, size_t ed[],
                                       fmi3ValueReference ind[], size_t ei[], fmi3DependencyKind k[],
                                       size_t n) {
    (void)dep; (void)ed; (void)ind; (void)ei; (void)k; (void)n;
    return fail(IN(c), "fmi3GetVariableDependencies", "not provided");
}

/* ---- FMU state ---------------------------------------------------------------------------- */
fmi3Status fmi3GetFMUState(fmi3Instance c, fmi3FMUState *state) {
    return (fmi3Status)fi_get_state(IN(c), "fmi3GetFMUState", state);
}
fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState state) {
    return (fmi3Status)fi_set_state(IN(c), "fmi3SetFMUState", state);
}
fmi3Status fmi3FreeFMUState(fmi3Instance c, fmi3FMUState *state) {
    (void)IN(c);
    return (fmi3Status)fi_free_state(state);
}
fmi3Status fmi3SerializedFMUStateSize(fmi3Instance c, fmi3FMUState state, size_t *size) {
    (void)IN(c); (void)state;
    return (fmi3Status)fi_state_size(size);
}
fmi3Status fmi3SerializeFMUState(fmi3Instance c, fmi3FMUState state, fmi3Byte bytes[], size_t size) {
    return (fmi3Status)fi_serialize(IN(c), "fmi3SerializeFMUState", state, bytes, size);
}
fmi3Status fmi3DeserializeFMUState(fmi3Instance c, const fmi3Byte bytes[], size_t size, fmi3FMUState *state) {
    return (fmi3Status)fi_deserialize(IN(c), "fmi3DeserializeFMUState", bytes, size, state);
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance c, const fmi3ValueReference u[], size_t nu,
                                        const fmi3ValueReference k[], size_t nk, const fmi3Float64 s[],
                                        size_t ns, fmi3Float64 r[], size_t nr) {
    if (!c) return fmi3Error;
    if (!IN(c)->me)
        return fail(IN(c), "fmi3GetDirectionalDerivative", "not supported (providesDirectionalDerivatives=false)");
    return (fmi3Status)fi_partials(IN(c), "fmi3GetDirectionalDerivative", 0, u, nu, k, nk, s, ns, r, nr);
}
fmi3Status fmi3GetAdjointDerivative(fmi3Instance c, const fmi3ValueReference u[], size_t nu,
                                    const fmi3ValueReference k[], size_t nk, const fmi3Float64 s[],
                                    size_t ns, fmi3Float64 r[], size_t nr) {
    if (!c) return fmi3Error;
    if (!IN(c)->me)
        return fail(IN(c), "fmi3GetAdjointDerivative", "not supported (providesAdjointDerivatives=false)");
    return (fmi3Status)fi_partials(IN(c), "fmi3GetAdjointDerivative", 1, u, nu, k, nk, s, ns, r, nr);
}

/* ---- configuration (a model with structural parameters); clocks: not used -------------------- */
fmi3Status fmi3EnterConfigurationMode(fmi3Instance c) {
    return (fmi3Status)fi_enter_config(IN(c), "fmi3EnterConfigurationMode");
}
fmi3Status fmi3ExitConfigurationMode(fmi3Instance c) {
    return (fmi3Status)fi_exit_config(IN(c), "fmi3ExitConfigurationMode");
}
fmi3Status fmi3GetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Float64 iv[],
                                  fmi3IntervalQualifier q[]) {
    (void)vr; (void)n; (void)iv; (void)q; return fail(IN(c), "fmi3GetIntervalDecimal", "no clocks");
}
fmi3Status fmi3GetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3UInt64 ct[],
                                   fmi3UInt64 rs[], fmi3IntervalQualifier q[]) {
    (void)vr; (void)n; (void)ct; (void)rs; (void)q; return fail(IN(c), "fmi3GetIntervalFraction", "no clocks");
}
fmi3Status fmi3GetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Float64 sh[]) {
    (void)vr; (void)n; (void)sh; return fail(IN(c), "fmi3GetShiftDecimal", "no clocks");
}
fmi3Status fmi3GetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3UInt64 ct[],
                                fmi3UInt64 rs[]) {
    (void)vr; (void)n; (void)ct; (void)rs; return fail(IN(c), "fmi3GetShiftFraction", "no clocks");
}
fmi3Status fmi3SetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Float64 iv[]) {
    (void)vr; (void)n; (void)iv; return fail(IN(c), "fmi3SetIntervalDecimal", "no clocks");
}
fmi3Status fmi3SetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3UInt64 ct[],
                                   const fmi3UInt64 rs[]) {
    (void)vr; (void)n; (void)ct; (void)rs; return fail(IN(c), "fmi3SetIntervalFraction", "no clocks");
}
fmi3Status fmi3SetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Float64 sh[]) {
    (void)vr; (void)n; (void)sh; return fail(IN(c), "fmi3SetShiftDecimal", "no clocks");
}
fmi3Status fmi3SetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3UInt64 ct[],
                                const fmi3UInt64 rs[]) {
    (void)vr; (void)n; (void)ct; (void)rs; return fail(IN(c), "fmi3SetShiftFraction", "no clocks");
}
fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance c) { (void)IN(c); return fmi3OK; }
fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean *needUpdate, fmi3Boolean *terminate,
                                    fmi3Boolean *nominalsChanged, fmi3Boolean *valuesChanged,
                                    fmi3Boolean *nextDefined, fmi3Float64 *next) {
    FiEvents ev;
    if (!c) return fmi3Error;
    memset(&ev, 0, sizeof ev);
    if (IN(c)->me && fi_update_discrete(IN(c), "fmi3UpdateDiscreteStates", &ev) != FI_OK) return fmi3Error;
    if (needUpdate) *needUpdate = fmi3False;   /* an update finds all at once */
    if (terminate) *terminate = ev.terminate != 0;
    if (nominalsChanged) *nominalsChanged = fmi3False;
    if (valuesChanged) *valuesChanged = ev.values_changed != 0;
    if (nextDefined) *nextDefined = ev.next_defined != 0;
    if (next) *next = ev.next_time;
    return fmi3OK;
}

/* ---- Model Exchange (refused by the Co-Simulation build in fmi_instance.c's mode checks) ------ */
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance c) {
    return (fmi3Status)fi_enter_cont(IN(c), "fmi3EnterContinuousTimeMode");
}
fmi3Status fmi3CompletedIntegratorStep(fmi3Instance c, fmi3Boolean nsp, fmi3Boolean *ev, fmi3Boolean *term) {
    (void)nsp;
    if (ev) *ev = fmi3False;
    if (term) *term = fmi3False;
    return (fmi3Status)fi_completed_step(IN(c), "fmi3CompletedIntegratorStep");
}
fmi3Status fmi3SetTime(fmi3Instance c, fmi3Float64 t) { return (fmi3Status)fi_set_time(IN(c), "fmi3SetTime", t); }
fmi3Status fmi3SetContinuousStates(fmi3Instance c, const fmi3Float64 x[], size_t n) {
    return (fmi3Status)fi_set_states(IN(c), "fmi3SetContinuousStates", x, n);
}
fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance c, fmi3Float64 d[], size_t n) {
    return (fmi3Status)fi_get_derivatives(IN(c), "fmi3GetContinuousStateDerivatives", d, n);
}
fmi3Status fmi3GetEventIndicators(fmi3Instance c, fmi3Float64 z[], size_t n) {
    return (fmi3Status)fi_get_event_indicators(IN(c), "fmi3GetEventIndicators", z, n);
}
fmi3Status fmi3GetContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t n) {
    return (fmi3Status)fi_get_states(IN(c), "fmi3GetContinuousStates", x, n);
}
fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t n) {
    return (fmi3Status)fi_get_nominals(IN(c), "fmi3GetNominalsOfContinuousStates", x, n);
}
fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t *n) {
    *n = c && IN(c)->me ? FI_NZ : 0; return fmi3OK;
}
fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t *n) {
    *n = c && IN(c)->me ? FI_NSTATES(&IN(c)->core) : 0; return fmi3OK;
}

/* ---- Co-Simulation ------------------------------------------------------------------------- */
fmi3Status fmi3EnterStepMode(fmi3Instance c) {
    if (!c) return fmi3Error;
    return IN(c)->mode == FI_STEP ? fmi3OK
        : fail(IN(c), "fmi3EnterStepMode", "only after fmi3ExitInitializationMode (no event mode)");
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                    const fmi3Int32 orders[], fmi3Float64 values[], size_t nv) {
    (void)vr; (void)nvr; (void)orders; (void)values; (void)nv;
    return fail(IN(c), "fmi3GetOutputDerivatives", "not provided (maxOutputDerivativeOrder=0)");
}

fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noSetPrior,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    FmiInstance *in = IN(c);   /* once: a step that fails for good may end the FMU's calls (FI_ON_CALL) */
    fmi3Status st;
    (void)noSetPrior;
    if (!in) return fmi3Error;
    if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (earlyReturn) *earlyReturn = fmi3False;
    st = (fmi3Status)fi_do_step(in, "fmi3DoStep", t, h);
    if (lastSuccessfulTime) *lastSuccessfulTime = in->core.t;
    return st;
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance c, fmi3ValueReference clk, fmi3Float64 t) {
    (void)clk; (void)t;
    return fail(IN(c), "fmi3ActivateModelPartition", "Scheduled Execution not supported");
}
