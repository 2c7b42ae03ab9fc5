/*
 * fmi3_cs.c -- FMI 3.0 Co-Simulation wrapper of the pneumatic plant (same core as fmi2_cs.c).
 * Build (see sources/buildDescription.xml):
 *   gcc -O2 -fPIC -shared -I<fmi3 headers> fmi3_cs.c plant_core.c plant_solver.c plant_model.c -lm
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "plant_core.h"

typedef enum { M_INSTANTIATED, M_INIT, M_STEP, M_TERMINATED, M_ERROR } Mode;

typedef struct {
    PlantCore core;              /* the FMU state */
    PlantSolverWork work;        /* scratch */
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
    char name[128];
    int logging;
    Mode mode;
} Instance;

static fmi3Status fail(Instance *c, const char *func, const char *fmt, ...) {
    char buf[400], msg[600];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    if (c && c->log) {
        snprintf(msg, sizeof msg, "[%s] %s: %s (t = %.17g)", c->name, func, buf, c->core.t);
        c->log(c->env, fmi3Error, "logStatusError", msg);
    }
    return fmi3Error;
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean on, size_t n, const fmi3String cats[]) {
    (void)n; (void)cats;
    if (!c) return fmi3Error;
    ((Instance *)c)->logging = on ? 1 : 0;
    return fmi3OK;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String name, fmi3String token, fmi3String res,
                                          fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment env, fmi3LogMessageCallback log) {
    (void)name; (void)token; (void)res; (void)visible; (void)loggingOn;
    if (log) log(env, fmi3Error, "logStatusError", "this FMU supports Co-Simulation only");
    return NULL;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String res,
                                         fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference req[], size_t nreq,
                                         fmi3InstanceEnvironment env, fmi3LogMessageCallback log,
                                         fmi3IntermediateUpdateCallback upd) {
    Instance *c;
    (void)res; (void)visible; (void)eventModeUsed; (void)earlyReturnAllowed; (void)req; (void)nreq;
    (void)upd;
    if (!token || strcmp(token, PLANT_GUID) != 0) {
        if (log) log(env, fmi3Error, "logStatusError", "fmi3InstantiateCoSimulation: instantiation token mismatch");
        return NULL;
    }
    c = (Instance *)calloc(1, sizeof(Instance));
    if (!c) return NULL;
    c->env = env;
    c->log = log;
    snprintf(c->name, sizeof c->name, "%s", name ? name : "plant");
    c->logging = loggingOn ? 1 : 0;
    core_defaults(&c->core);
    c->mode = M_INSTANTIATED;
    return c;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String name, fmi3String token, fmi3String res,
                                               fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment env, fmi3LogMessageCallback log,
                                               fmi3ClockUpdateCallback cu, fmi3LockPreemptionCallback lp,
                                               fmi3UnlockPreemptionCallback up) {
    (void)name; (void)token; (void)res; (void)visible; (void)loggingOn; (void)cu; (void)lp; (void)up;
    if (log) log(env, fmi3Error, "logStatusError", "this FMU supports Co-Simulation only");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance c) { free(c); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean tolDef, fmi3Float64 tol,
                                       fmi3Float64 t0, fmi3Boolean stopDef, fmi3Float64 tStop) {
    Instance *in = (Instance *)c;
    (void)stopDef; (void)tStop;
    if (!in) return fmi3Error;
    if (in->mode != M_INSTANTIATED) return fail(in, "fmi3EnterInitializationMode", "wrong state");
    in->core.t = t0;
    if (tolDef && tol > 0.0 && tol < 1.0) in->core.sol.rtol = tol;
    in->mode = M_INIT;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance c) {
    Instance *in = (Instance *)c;
    double y;
    if (!in) return fmi3Error;
    if (in->mode != M_INIT) return fail(in, "fmi3ExitInitializationMode", "not in initialization mode");
    core_start(&in->core);
    in->core.initialized = 1;
    if (core_get(&in->core, &in->work, VR_Y0, &y) != CORE_OK)
        return fail(in, "fmi3ExitInitializationMode", "outputs are not finite at the start state");
    in->mode = M_STEP;
    return fmi3OK;
}

fmi3Status fmi3EnterEventMode(fmi3Instance c) { (void)c; return fmi3OK; }

fmi3Status fmi3Terminate(fmi3Instance c) {
    if (!c) return fmi3Error;
    ((Instance *)c)->mode = M_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance c) {
    Instance *in = (Instance *)c;
    if (!in) return fmi3Error;
    core_defaults(&in->core);
    in->mode = M_INSTANTIATED;
    return fmi3OK;
}

fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Float64 values[], size_t nv) {
    Instance *in = (Instance *)c;
    size_t i;
    if (!in) return fmi3Error;
    if (nv != nvr) return fail(in, "fmi3GetFloat64", "nValues (%zu) != nValueReferences (%zu)", nv, nvr);
    for (i = 0; i < nvr; ++i) {
        int rc = core_get(&in->core, &in->work, vr[i], &values[i]);
        if (rc == CORE_UNKNOWN_VR) return fail(in, "fmi3GetFloat64", "unknown value reference %u", vr[i]);
        if (rc != CORE_OK) return fail(in, "fmi3GetFloat64", "output evaluation failed (non-finite)");
    }
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Float64 values[], size_t nv) {
    Instance *in = (Instance *)c;
    size_t i;
    if (!in) return fmi3Error;
    if (nv != nvr) return fail(in, "fmi3SetFloat64", "nValues (%zu) != nValueReferences (%zu)", nv, nvr);
    if (in->mode == M_ERROR || in->mode == M_TERMINATED) return fail(in, "fmi3SetFloat64", "wrong state");
    for (i = 0; i < nvr; ++i) {
        int rc = core_set(&in->core, vr[i], values[i]);
        if (rc == CORE_UNKNOWN_VR) return fail(in, "fmi3SetFloat64", "unknown value reference %u", vr[i]);
        if (rc == CORE_NOT_SETTABLE)
            return fail(in, "fmi3SetFloat64", "value reference %u cannot be set now", vr[i]);
        if (rc == CORE_BAD_VALUE)
            return fail(in, "fmi3SetFloat64", "invalid value %g for value reference %u", values[i], vr[i]);
    }
    return fmi3OK;
}

/* ---- types this FMU does not have ---------------------------------------------------------- */
#define NO_GET(fn, T)                                                                              \
    fmi3Status fn(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, T values[], size_t nv) { \
        (void)vr; (void)values; (void)nv;                                                          \
        if (nvr == 0) return fmi3OK;                                                               \
        return fail((Instance *)c, #fn, "this FMU has no variables of this type");                 \
    }
#define NO_SET(fn, T) NO_GET(fn, const T)
NO_GET(fmi3GetFloat32, fmi3Float32)
NO_GET(fmi3GetInt8, fmi3Int8)
NO_GET(fmi3GetUInt8, fmi3UInt8)
NO_GET(fmi3GetInt16, fmi3Int16)
NO_GET(fmi3GetUInt16, fmi3UInt16)
NO_GET(fmi3GetInt32, fmi3Int32)
NO_GET(fmi3GetUInt32, fmi3UInt32)
NO_GET(fmi3GetInt64, fmi3Int64)
NO_GET(fmi3GetUInt64, fmi3UInt64)
NO_GET(fmi3GetBoolean, fmi3Boolean)
NO_GET(fmi3GetString, fmi3String)
NO_SET(fmi3SetFloat32, fmi3Float32)
NO_SET(fmi3SetInt8, fmi3Int8)
NO_SET(fmi3SetUInt8, fmi3UInt8)
NO_SET(fmi3SetInt16, fmi3Int16)
NO_SET(fmi3SetUInt16, fmi3UInt16)
NO_SET(fmi3SetInt32, fmi3Int32)
NO_SET(fmi3SetUInt32, fmi3UInt32)
NO_SET(fmi3SetInt64, fmi3Int64)
NO_SET(fmi3SetUInt64, fmi3UInt64)
NO_SET(fmi3SetBoolean, fmi3Boolean)
NO_SET(fmi3SetString, fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, size_t sizes[],
                         fmi3Binary values[], size_t nv) {
    (void)vr; (void)sizes; (void)values; (void)nv;
    return nvr ? fail((Instance *)c, "fmi3GetBinary", "no Binary variables") : fmi3OK;
}
fmi3Status fmi3SetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const size_t sizes[],
                         const fmi3Binary values[], size_t nv) {
    (void)vr; (void)sizes; (void)values; (void)nv;
    return nvr ? fail((Instance *)c, "fmi3SetBinary", "no Binary variables") : fmi3OK;
}
fmi3Status fmi3GetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Clock values[]) {
    (void)vr; (void)values;
    return nvr ? fail((Instance *)c, "fmi3GetClock", "no clocks") : fmi3OK;
}
fmi3Status fmi3SetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Clock values[]) {
    (void)vr; (void)values;
    return nvr ? fail((Instance *)c, "fmi3SetClock", "no clocks") : fmi3OK;
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance c, fmi3ValueReference vr, size_t *n) {
    (void)vr; (void)n;
    return fail((Instance *)c, "fmi3GetNumberOfVariableDependencies", "not provided");
}
fmi3Status fmi3GetVariableDependencies(fmi3Instance c, fmi3ValueReference dep, size_t ed[],
                                       fmi3ValueReference ind[], size_t ei[], fmi3DependencyKind k[],
                                       size_t n) {
    (void)dep; (void)ed; (void)ind; (void)ei; (void)k; (void)n;
    return fail((Instance *)c, "fmi3GetVariableDependencies", "not provided");
}

/* ---- FMU state ---------------------------------------------------------------------------- */
fmi3Status fmi3GetFMUState(fmi3Instance c, fmi3FMUState *state) {
    Instance *in = (Instance *)c;
    PlantCore *s;
    if (!in || !state) return fmi3Error;
    s = (PlantCore *)(*state ? *state : malloc(sizeof(PlantCore)));
    if (!s) return fail(in, "fmi3GetFMUState", "out of memory");
    *s = in->core;
    *state = s;
    return fmi3OK;
}
fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState state) {
    Instance *in = (Instance *)c;
    if (!in || !state) return fmi3Error;
    if (!core_valid((PlantCore *)state)) return fail(in, "fmi3SetFMUState", "not a state of this FMU");
    in->core = *(PlantCore *)state;
    if (in->core.initialized) in->mode = M_STEP;
    return fmi3OK;
}
fmi3Status fmi3FreeFMUState(fmi3Instance c, fmi3FMUState *state) {
    (void)c;
    if (state && *state) { free(*state); *state = NULL; }
    return fmi3OK;
}
fmi3Status fmi3SerializedFMUStateSize(fmi3Instance c, fmi3FMUState state, size_t *size) {
    (void)c; (void)state;
    *size = sizeof(PlantCore);
    return fmi3OK;
}
fmi3Status fmi3SerializeFMUState(fmi3Instance c, fmi3FMUState state, fmi3Byte bytes[], size_t size) {
    if (size < sizeof(PlantCore)) return fail((Instance *)c, "fmi3SerializeFMUState", "buffer too small");
    memcpy(bytes, state, sizeof(PlantCore));
    return fmi3OK;
}
fmi3Status fmi3DeserializeFMUState(fmi3Instance c, const fmi3Byte bytes[], size_t size, fmi3FMUState *state) {
    PlantCore *s;
    if (size != sizeof(PlantCore)) return fail((Instance *)c, "fmi3DeserializeFMUState", "wrong size");
    s = (PlantCore *)malloc(sizeof(PlantCore));
    if (!s) return fmi3Error;
    memcpy(s, bytes, sizeof(PlantCore));
    if (!core_valid(s)) { free(s); return fail((Instance *)c, "fmi3DeserializeFMUState", "not a state of this FMU"); }
    *state = s;
    return fmi3OK;
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance c, const fmi3ValueReference u[], size_t nu,
                                        const fmi3ValueReference k[], size_t nk, const fmi3Float64 s[],
                                        size_t ns, fmi3Float64 r[], size_t nr) {
    (void)u; (void)nu; (void)k; (void)nk; (void)s; (void)ns; (void)r; (void)nr;
    return fail((Instance *)c, "fmi3GetDirectionalDerivative", "not provided");
}
fmi3Status fmi3GetAdjointDerivative(fmi3Instance c, const fmi3ValueReference u[], size_t nu,
                                    const fmi3ValueReference k[], size_t nk, const fmi3Float64 s[],
                                    size_t ns, fmi3Float64 r[], size_t nr) {
    (void)u; (void)nu; (void)k; (void)nk; (void)s; (void)ns; (void)r; (void)nr;
    return fail((Instance *)c, "fmi3GetAdjointDerivative", "not provided");
}

/* ---- clocks / configuration / discrete states: not used by this FMU ---------------------- */
fmi3Status fmi3EnterConfigurationMode(fmi3Instance c) { return fail((Instance *)c, "fmi3EnterConfigurationMode", "no structural parameters"); }
fmi3Status fmi3ExitConfigurationMode(fmi3Instance c) { return fail((Instance *)c, "fmi3ExitConfigurationMode", "no structural parameters"); }
fmi3Status fmi3GetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Float64 iv[],
                                  fmi3IntervalQualifier q[]) {
    (void)vr; (void)n; (void)iv; (void)q; return fail((Instance *)c, "fmi3GetIntervalDecimal", "no clocks");
}
fmi3Status fmi3GetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3UInt64 ct[],
                                   fmi3UInt64 rs[], fmi3IntervalQualifier q[]) {
    (void)vr; (void)n; (void)ct; (void)rs; (void)q; return fail((Instance *)c, "fmi3GetIntervalFraction", "no clocks");
}
fmi3Status fmi3GetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Float64 sh[]) {
    (void)vr; (void)n; (void)sh; return fail((Instance *)c, "fmi3GetShiftDecimal", "no clocks");
}
fmi3Status fmi3GetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3UInt64 ct[],
                                fmi3UInt64 rs[]) {
    (void)vr; (void)n; (void)ct; (void)rs; return fail((Instance *)c, "fmi3GetShiftFraction", "no clocks");
}
fmi3Status fmi3SetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Float64 iv[]) {
    (void)vr; (void)n; (void)iv; return fail((Instance *)c, "fmi3SetIntervalDecimal", "no clocks");
}
fmi3Status fmi3SetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3UInt64 ct[],
                                   const fmi3UInt64 rs[]) {
    (void)vr; (void)n; (void)ct; (void)rs; return fail((Instance *)c, "fmi3SetIntervalFraction", "no clocks");
}
fmi3Status fmi3SetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Float64 sh[]) {
    (void)vr; (void)n; (void)sh; return fail((Instance *)c, "fmi3SetShiftDecimal", "no clocks");
}
fmi3Status fmi3SetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3UInt64 ct[],
                                const fmi3UInt64 rs[]) {
    (void)vr; (void)n; (void)ct; (void)rs; return fail((Instance *)c, "fmi3SetShiftFraction", "no clocks");
}
fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance c) { (void)c; return fmi3OK; }
fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean *needUpdate, fmi3Boolean *terminate,
                                    fmi3Boolean *nominalsChanged, fmi3Boolean *valuesChanged,
                                    fmi3Boolean *nextDefined, fmi3Float64 *next) {
    (void)c;
    if (needUpdate) *needUpdate = fmi3False;
    if (terminate) *terminate = fmi3False;
    if (nominalsChanged) *nominalsChanged = fmi3False;
    if (valuesChanged) *valuesChanged = fmi3False;
    if (nextDefined) *nextDefined = fmi3False;
    if (next) *next = 0.0;
    return fmi3OK;
}

/* ---- Model Exchange functions: not supported by this Co-Simulation FMU --------------------- */
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance c) { return fail((Instance *)c, "fmi3EnterContinuousTimeMode", "Co-Simulation only"); }
fmi3Status fmi3CompletedIntegratorStep(fmi3Instance c, fmi3Boolean nsp, fmi3Boolean *ev, fmi3Boolean *term) {
    (void)nsp; (void)ev; (void)term; return fail((Instance *)c, "fmi3CompletedIntegratorStep", "Co-Simulation only");
}
fmi3Status fmi3SetTime(fmi3Instance c, fmi3Float64 t) { (void)t; return fail((Instance *)c, "fmi3SetTime", "Co-Simulation only"); }
fmi3Status fmi3SetContinuousStates(fmi3Instance c, const fmi3Float64 x[], size_t n) {
    (void)x; (void)n; return fail((Instance *)c, "fmi3SetContinuousStates", "Co-Simulation only");
}
fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance c, fmi3Float64 d[], size_t n) {
    (void)d; (void)n; return fail((Instance *)c, "fmi3GetContinuousStateDerivatives", "Co-Simulation only");
}
fmi3Status fmi3GetEventIndicators(fmi3Instance c, fmi3Float64 z[], size_t n) {
    (void)z; (void)n; return fail((Instance *)c, "fmi3GetEventIndicators", "Co-Simulation only");
}
fmi3Status fmi3GetContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t n) {
    (void)x; (void)n; return fail((Instance *)c, "fmi3GetContinuousStates", "Co-Simulation only");
}
fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t n) {
    (void)x; (void)n; return fail((Instance *)c, "fmi3GetNominalsOfContinuousStates", "Co-Simulation only");
}
fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t *n) { (void)c; *n = 0; return fmi3OK; }
fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t *n) { (void)c; *n = 0; return fmi3OK; }

/* ---- Co-Simulation ------------------------------------------------------------------------- */
fmi3Status fmi3EnterStepMode(fmi3Instance c) {
    Instance *in = (Instance *)c;
    if (!in) return fmi3Error;
    return in->mode == M_STEP ? fmi3OK : fail(in, "fmi3EnterStepMode", "wrong state");
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                    const fmi3Int32 orders[], fmi3Float64 values[], size_t nv) {
    (void)vr; (void)nvr; (void)orders; (void)values; (void)nv;
    return fail((Instance *)c, "fmi3GetOutputDerivatives", "not provided (maxOutputDerivativeOrder=0)");
}

fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noSetPrior,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    Instance *in = (Instance *)c;
    int rc;
    (void)noSetPrior;
    if (!in) return fmi3Error;
    if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (earlyReturn) *earlyReturn = fmi3False;
    if (lastSuccessfulTime) *lastSuccessfulTime = in->core.t;
    if (in->mode != M_STEP) return fail(in, "fmi3DoStep", "not initialised (call fmi3ExitInitializationMode)");
    if (!(h >= 0.0)) return fail(in, "fmi3DoStep", "negative communication step %g", h);
    if (fabs(t - in->core.t) > 1e-9 * (1.0 + fabs(t)))
        return fail(in, "fmi3DoStep", "communication point %.17g does not match the FMU time", t);
    in->core.t = t;
    rc = core_step(&in->core, &in->work, h);
    if (rc != PLANT_OK) {
        in->mode = M_ERROR;
        return fail(in, "fmi3DoStep", "integration failed: %s", plant_error_text(rc));
    }
    if (lastSuccessfulTime) *lastSuccessfulTime = in->core.t;
    return fmi3OK;
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance c, fmi3ValueReference clk, fmi3Float64 t) {
    (void)clk; (void)t;
    return fail((Instance *)c, "fmi3ActivateModelPartition", "Scheduled Execution not supported");
}
