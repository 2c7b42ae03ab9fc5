/*
 * fmi2_cs.c -- FMI 2.0 Co-Simulation wrapper of the pneumatic plant.
 *
 * The model equations come from CasADi-generated C code (plant_model.c), integrated over each
 * communication step by the RODAS4 solver in plant_solver.c; plant_core.c holds the variable
 * layout. Build (see modelDescription.xml <SourceFiles>):
 *   gcc -O2 -fPIC -shared -I<fmi2 headers> fmi2_cs.c plant_core.c plant_solver.c plant_model.c -lm
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "plant_core.h"

typedef enum { M_INSTANTIATED, M_INIT, M_STEP, M_TERMINATED, M_ERROR } Mode;

typedef struct {
    PlantCore core;              /* the FMU state */
    PlantSolverWork work;        /* scratch */
    fmi2CallbackFunctions cb;
    char name[128];
    int logging;
    Mode mode;
} Instance;

static void logmsg(Instance *c, fmi2Status st, const char *cat, const char *fmt, ...) {
    char buf[512];
    va_list ap;
    if (!c || !c->cb.logger) return;
    if (st == fmi2OK && !c->logging) return;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    c->cb.logger(c->cb.componentEnvironment, c->name, st, cat, "%s", buf);
}

static fmi2Status fail(Instance *c, const char *func, const char *fmt, ...) {
    char buf[400];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    logmsg(c, fmi2Error, "logStatusError", "%s: %s (t = %.17g)", func, buf, c ? c->core.t : 0.0);
    return fmi2Error;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[]) {
    (void)n; (void)cats;
    if (!c) return fmi2Error;
    ((Instance *)c)->logging = on ? 1 : 0;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    Instance *c;
    (void)resources; (void)visible;
    if (type != fmi2CoSimulation) {
        if (functions && functions->logger)
            functions->logger(functions->componentEnvironment, name, fmi2Error, "logStatusError",
                              "fmi2Instantiate: this FMU supports Co-Simulation only");
        return NULL;
    }
    if (!guid || strcmp(guid, PLANT_GUID) != 0) {
        if (functions && functions->logger)
            functions->logger(functions->componentEnvironment, name, fmi2Error, "logStatusError",
                              "fmi2Instantiate: GUID mismatch (expected %s)", PLANT_GUID);
        return NULL;
    }
    c = (Instance *)calloc(1, sizeof(Instance));
    if (!c) return NULL;
    if (functions) c->cb = *functions;
    snprintf(c->name, sizeof c->name, "%s", name ? name : "plant");
    c->logging = loggingOn ? 1 : 0;
    core_defaults(&c->core);
    c->mode = M_INSTANTIATED;
    return c;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real t0,
                               fmi2Boolean stopDef, fmi2Real tStop) {
    Instance *in = (Instance *)c;
    (void)stopDef; (void)tStop;
    if (!in) return fmi2Error;
    if (in->mode != M_INSTANTIATED) return fail(in, "fmi2SetupExperiment", "only allowed after instantiation");
    in->core.t = t0;
    if (tolDef && tol > 0.0 && tol < 1.0) in->core.sol.rtol = tol;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    Instance *in = (Instance *)c;
    if (!in) return fmi2Error;
    if (in->mode != M_INSTANTIATED) return fail(in, "fmi2EnterInitializationMode", "wrong state");
    in->mode = M_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Instance *in = (Instance *)c;
    double y;
    if (!in) return fmi2Error;
    if (in->mode != M_INIT) return fail(in, "fmi2ExitInitializationMode", "not in initialization mode");
    core_start(&in->core);
    in->core.initialized = 1;
    if (core_get(&in->core, &in->work, VR_Y0, &y) != CORE_OK)
        return fail(in, "fmi2ExitInitializationMode", "outputs are not finite at the start state");
    in->mode = M_STEP;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    Instance *in = (Instance *)c;
    if (!in) return fmi2Error;
    in->mode = M_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    Instance *in = (Instance *)c;
    if (!in) return fmi2Error;
    core_defaults(&in->core);
    in->mode = M_INSTANTIATED;
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real value[]) {
    Instance *in = (Instance *)c;
    size_t i;
    if (!in) return fmi2Error;
    for (i = 0; i < n; ++i) {
        int rc = core_get(&in->core, &in->work, vr[i], &value[i]);
        if (rc == CORE_UNKNOWN_VR) return fail(in, "fmi2GetReal", "unknown value reference %u", vr[i]);
        if (rc != CORE_OK) return fail(in, "fmi2GetReal", "output evaluation failed (non-finite)");
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real value[]) {
    Instance *in = (Instance *)c;
    size_t i;
    if (!in) return fmi2Error;
    if (in->mode == M_ERROR || in->mode == M_TERMINATED) return fail(in, "fmi2SetReal", "wrong state");
    for (i = 0; i < n; ++i) {
        int rc = core_set(&in->core, vr[i], value[i]);
        if (rc == CORE_UNKNOWN_VR) return fail(in, "fmi2SetReal", "unknown value reference %u", vr[i]);
        if (rc == CORE_NOT_SETTABLE)
            return fail(in, "fmi2SetReal", "value reference %u cannot be set now", vr[i]);
        if (rc == CORE_BAD_VALUE)
            return fail(in, "fmi2SetReal", "invalid value %g for value reference %u", value[i], vr[i]);
    }
    return fmi2OK;
}

#define NO_TYPE(fn, T)                                                                             \
    fmi2Status fn(fmi2Component c, const fmi2ValueReference vr[], size_t n, T value[]) {          \
        (void)vr; (void)value;                                                                     \
        if (n == 0) return fmi2OK;                                                                 \
        return fail((Instance *)c, #fn, "this FMU has no variables of this type");                 \
    }
NO_TYPE(fmi2GetInteger, fmi2Integer)
NO_TYPE(fmi2GetBoolean, fmi2Boolean)
NO_TYPE(fmi2GetString, fmi2String)
NO_TYPE(fmi2SetInteger, const fmi2Integer)
NO_TYPE(fmi2SetBoolean, const fmi2Boolean)
NO_TYPE(fmi2SetString, const fmi2String)

/* ---- FMU state ---------------------------------------------------------------------------- */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) {
    Instance *in = (Instance *)c;
    PlantCore *s;
    if (!in || !state) return fmi2Error;
    s = (PlantCore *)(*state ? *state : malloc(sizeof(PlantCore)));
    if (!s) return fail(in, "fmi2GetFMUstate", "out of memory");
    *s = in->core;
    *state = s;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    Instance *in = (Instance *)c;
    if (!in || !state) return fmi2Error;
    if (!core_valid((PlantCore *)state)) return fail(in, "fmi2SetFMUstate", "not a state of this FMU");
    in->core = *(PlantCore *)state;
    if (in->core.initialized) in->mode = M_STEP;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) {
    (void)c;
    if (state && *state) { free(*state); *state = NULL; }
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size) {
    (void)c; (void)state;
    *size = sizeof(PlantCore);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size) {
    if (size < sizeof(PlantCore)) return fail((Instance *)c, "fmi2SerializeFMUstate", "buffer too small");
    memcpy(bytes, state, sizeof(PlantCore));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate *state) {
    PlantCore *s;
    if (size != sizeof(PlantCore)) return fail((Instance *)c, "fmi2DeSerializeFMUstate", "wrong size");
    s = (PlantCore *)malloc(sizeof(PlantCore));
    if (!s) return fmi2Error;
    memcpy(s, bytes, sizeof(PlantCore));
    if (!core_valid(s)) { free(s); return fail((Instance *)c, "fmi2DeSerializeFMUstate", "not a state of this FMU"); }
    *state = s;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real dv[],
                                        fmi2Real dz[]) {
    (void)u; (void)nu; (void)z; (void)nz; (void)dv; (void)dz;
    return fail((Instance *)c, "fmi2GetDirectionalDerivative", "not provided");
}

/* ---- Co-Simulation ------------------------------------------------------------------------- */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr; (void)n; (void)order; (void)value;
    return fail((Instance *)c, "fmi2SetRealInputDerivatives", "not supported (canInterpolateInputs=false)");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr; (void)n; (void)order; (void)value;
    return fail((Instance *)c, "fmi2GetRealOutputDerivatives", "not supported (maxOutputDerivativeOrder=0)");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior) {
    Instance *in = (Instance *)c;
    int rc;
    (void)noSetPrior;
    if (!in) return fmi2Error;
    if (in->mode != M_STEP) return fail(in, "fmi2DoStep", "not initialised (call fmi2ExitInitializationMode)");
    if (!(h >= 0.0)) return fail(in, "fmi2DoStep", "negative communication step %g", h);
    if (fabs(t - in->core.t) > 1e-9 * (1.0 + fabs(t)))
        return fail(in, "fmi2DoStep", "communication point %.17g does not match the FMU time", t);
    in->core.t = t;
    rc = core_step(&in->core, &in->work, h);
    if (rc != PLANT_OK) {
        in->mode = M_ERROR;
        return fail(in, "fmi2DoStep", "integration failed: %s", plant_error_text(rc));
    }
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) { (void)c; return fmi2Error; }

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)c; (void)s; *value = fmi2OK; return fmi2Discard;
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    Instance *in = (Instance *)c;
    if (in && s == fmi2LastSuccessfulTime) { *value = in->core.t; return fmi2OK; }
    return fmi2Discard;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)c; (void)s; (void)value; return fmi2Discard;
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    (void)c; (void)s; *value = fmi2False; return fmi2Discard;
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)c; (void)s; (void)value; return fmi2Discard;
}
