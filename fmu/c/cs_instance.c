/* cs_instance.c -- see cs_instance.h */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cs_instance.h"

static const char *mode_name(CsMode m) {
    switch (m) {
    case CS_INSTANTIATED: return "instantiated";
    case CS_INIT: return "initialization mode";
    case CS_STEP: return "step mode";
    case CS_TERMINATED: return "terminated";
    default: return "error state";
    }
}

/* Errors are always logged (FMI 2.0 sec. 2.1.5, FMI 3.0 sec. 2.3.1); the FMU writes no debug
 * messages, so loggingOn / SetDebugLogging have nothing to switch. */
static void emit(const CsInstance *in, CsStatus st, const char *cat, const char *msg) {
    if (!in || !in->log) return;
    in->log(in, st, cat, msg);
}

CsStatus cs_fail(CsInstance *in, const char *func, const char *fmt, ...) {
    char buf[400], msg[560];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    snprintf(msg, sizeof msg, "%s: %s (t = %.17g)", func, buf, in ? in->core.t : 0.0);
    emit(in, CS_ERROR, "logStatusError", msg);
    return CS_ERROR;
}

/* After a failed step only Get*, Get/SetFMUState, Reset and FreeInstance are allowed (FMI 2.0
 * sec. 4.2.4, FMI 3.0 sec. 4.2.1); every other call repeats what failed. */
static CsStatus in_error(CsInstance *in, const char *func) {
    return cs_fail(in, func, "the FMU is in the error state after: %s; call Reset or SetFMUState "
                   "to continue", in->error);
}

static CsStatus wrong_mode(CsInstance *in, const char *func, const char *allowed) {
    if (in->mode == CS_ERROR_STATE) return in_error(in, func);
    return cs_fail(in, func, "not allowed in %s (allowed: %s)", mode_name(in->mode), allowed);
}

CsInstance *cs_instantiate(const char *func, const char *name, const char *token, CsLogFn log,
                           cs_any_fn logger, void *env) {
    CsInstance tmp, *in;
    memset(&tmp, 0, sizeof tmp);
    tmp.log = log; tmp.logger = logger; tmp.env = env;
    snprintf(tmp.name, sizeof tmp.name, "%s", name ? name : "plant");
    if (!token || strcmp(token, PLANT_GUID) != 0) {
        cs_fail(&tmp, func, "instantiation token (GUID) '%s' does not match this FMU's %s: use the "
                "modelDescription.xml of the same archive", token ? token : "(null)", PLANT_GUID);
        return NULL;
    }
    in = (CsInstance *)calloc(1, sizeof *in);
    if (!in) { cs_fail(&tmp, func, "out of memory"); return NULL; }
    *in = tmp;
    core_defaults(&in->core);
    in->mode = CS_INSTANTIATED;
    return in;
}

void cs_free(CsInstance *in) { free(in); }

CsStatus cs_setup(CsInstance *in, const char *func, int tol_defined, double tol, double t0) {
    if (!in) return CS_ERROR;
    if (in->mode != CS_INSTANTIATED) return wrong_mode(in, func, "instantiated");
    if (!isfinite(t0)) return cs_fail(in, func, "start time %g is not finite", t0);
    if (tol_defined) {
        if (!(tol >= PLANT_TOL_MIN && tol <= PLANT_TOL_MAX))
            return cs_fail(in, func, "tolerance %g outside [%g, %g]", tol, PLANT_TOL_MIN, PLANT_TOL_MAX);
        in->core.sol.rtol = tol;
    }
    in->core.t = t0;
    return CS_OK;
}

CsStatus cs_enter_init(CsInstance *in, const char *func) {
    if (!in) return CS_ERROR;
    if (in->mode != CS_INSTANTIATED) return wrong_mode(in, func, "instantiated");
    in->mode = CS_INIT;
    return CS_OK;
}

CsStatus cs_exit_init(CsInstance *in, const char *func) {
    char msg[300];
    if (!in) return CS_ERROR;
    if (in->mode != CS_INIT) return wrong_mode(in, func, "initialization mode");
    if (core_check(&in->core, msg, sizeof msg)) return cs_fail(in, func, "%s", msg);
    core_start(&in->core);
    in->core.initialized = 1;
    if (core_outputs(&in->core, &in->work) != CORE_OK) {
        in->core.initialized = 0;
        return cs_fail(in, func, "the outputs are not finite at the start state: check the "
                       "<state>_start values and the parameters");
    }
    in->mode = CS_STEP;
    return CS_OK;
}

CsStatus cs_terminate(CsInstance *in, const char *func) {
    (void)func;
    if (!in) return CS_ERROR;
    /* accepted in every mode: masters call it on the way out whatever happened before */
    in->mode = CS_TERMINATED;
    return CS_OK;
}

CsStatus cs_reset(CsInstance *in, const char *func) {
    (void)func;
    if (!in) return CS_ERROR;
    core_defaults(&in->core);
    in->error[0] = 0;
    in->mode = CS_INSTANTIATED;
    return CS_OK;
}

CsStatus cs_get(CsInstance *in, const char *func, const unsigned vr[], size_t n, double value[]) {
    size_t i;
    if (!in) return CS_ERROR;
    for (i = 0; i < n; ++i) {
        int rc = core_get(&in->core, &in->work, vr[i], &value[i]);
        if (rc == CORE_UNKNOWN_VR) return cs_fail(in, func, "unknown value reference %u", vr[i]);
        if (rc != CORE_OK)
            return cs_fail(in, func, "evaluating the outputs failed (non-finite) at the current "
                           "state: check the parameters");
    }
    return CS_OK;
}

CsStatus cs_set(CsInstance *in, const char *func, const unsigned vr[], size_t n, const double value[]) {
    char msg[300];
    size_t i;
    if (!in) return CS_ERROR;
    if (in->mode == CS_ERROR_STATE) return in_error(in, func);
    if (in->mode == CS_TERMINATED) return wrong_mode(in, func, "instantiated, initialization or step mode");
    for (i = 0; i < n; ++i)
        if (core_set(&in->core, vr[i], value[i], msg, sizeof msg) != CORE_OK) return cs_fail(in, func, "%s", msg);
    return CS_OK;
}

CsStatus cs_no_type(CsInstance *in, const char *func, size_t n) {
    if (n == 0) return CS_OK;
    return cs_fail(in, func, "this FMU has no variables of this type (all are Float64/Real)");
}

CsStatus cs_do_step(CsInstance *in, const char *func, double t, double h) {
    int rc;
    if (!in) return CS_ERROR;
    if (in->mode != CS_STEP) return wrong_mode(in, func, "step mode (after ExitInitializationMode)");
    if (!(h >= 0.0) || !isfinite(h)) return cs_fail(in, func, "communication step %g must be finite and >= 0", h);
    if (fabs(t - in->core.t) > 1e-9 * (1.0 + fabs(t)))
        return cs_fail(in, func, "communication point %.17g does not match the FMU time", t);
    in->core.t = t;
    rc = core_step(&in->core, &in->work, h);
    if (rc != PLANT_OK) {
        snprintf(in->error, sizeof in->error, "%s failed in the step from t = %.17g at t = %.17g: %s",
                 func, t, t + in->work.fail_dt, plant_error_text(rc));
        in->mode = CS_ERROR_STATE;
        return cs_fail(in, func, "integration failed at t = %.17g: %s", t + in->work.fail_dt,
                       plant_error_text(rc));
    }
    return CS_OK;
}

CsStatus cs_get_state(CsInstance *in, const char *func, void **state) {
    PlantCore *s;
    if (!in || !state) return CS_ERROR;
    s = (PlantCore *)(*state ? *state : malloc(sizeof(PlantCore)));
    if (!s) return cs_fail(in, func, "out of memory");
    *s = in->core;
    *state = s;
    return CS_OK;
}

CsStatus cs_set_state(CsInstance *in, const char *func, const void *state) {
    if (!in || !state) return CS_ERROR;
    if (!core_valid((const PlantCore *)state)) return cs_fail(in, func, "not a state of this FMU");
    in->core = *(const PlantCore *)state;
    /* a state saved before the failure is a good one: leave the error state */
    in->mode = in->core.initialized ? CS_STEP : CS_INSTANTIATED;
    in->error[0] = 0;
    return CS_OK;
}

CsStatus cs_free_state(void **state) {
    if (state && *state) { free(*state); *state = NULL; }
    return CS_OK;
}

CsStatus cs_state_size(size_t *size) {
    *size = sizeof(PlantCore);
    return CS_OK;
}

CsStatus cs_serialize(CsInstance *in, const char *func, const void *state, unsigned char *bytes, size_t size) {
    if (!state) return cs_fail(in, func, "no FMU state given");
    if (size < sizeof(PlantCore))
        return cs_fail(in, func, "buffer of %lu bytes is too small (need %lu)", (unsigned long)size,
                       (unsigned long)sizeof(PlantCore));
    memcpy(bytes, state, sizeof(PlantCore));
    return CS_OK;
}

CsStatus cs_deserialize(CsInstance *in, const char *func, const unsigned char *bytes, size_t size, void **state) {
    PlantCore *s;
    if (size != sizeof(PlantCore))
        return cs_fail(in, func, "%lu bytes given, a state of this FMU has %lu", (unsigned long)size,
                       (unsigned long)sizeof(PlantCore));
    s = (PlantCore *)malloc(sizeof(PlantCore));
    if (!s) return cs_fail(in, func, "out of memory");
    memcpy(s, bytes, sizeof(PlantCore));
    if (!core_valid(s)) { free(s); return cs_fail(in, func, "not a state of this FMU (or of another build)"); }
    *state = s;
    return CS_OK;
}

CsStatus cs_not_provided(CsInstance *in, const char *func, const char *why) {
    return cs_fail(in, func, "%s", why);
}
