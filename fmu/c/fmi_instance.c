/* fmi_instance.c -- see fmi_instance.h */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi_instance.h"

static const char *mode_name(FiMode m) {
    switch (m) {
    case FI_INSTANTIATED: return "instantiated";
    case FI_CONFIG: return "configuration mode";
    case FI_INIT: return "initialization mode";
    case FI_STEP: return "step mode";
    case FI_EVENT: return "event mode";
    case FI_CONT: return "continuous-time mode";
    case FI_TERMINATED: return "terminated";
    default: return "error state";
    }
}

/* Errors are always logged (FMI 2.0 sec. 2.1.5, FMI 3.0 sec. 2.3.1); the only other messages are a
 * model's event notes (FiEvents), logged when loggingOn / SetDebugLogging switched logging on. */
static void emit(const FmiInstance *in, FiStatus st, const char *cat, const char *msg) {
    if (!in || !in->log) return;
    in->log(in, st, cat, msg);
}

FiStatus fi_fail(FmiInstance *in, const char *func, const char *fmt, ...) {
    char buf[400], msg[560];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    snprintf(msg, sizeof msg, "%s: %s (t = %.17g)", func, buf, in ? in->core.t : 0.0);
    emit(in, FI_ERROR, "logStatusError", msg);
    return FI_ERROR;
}

/* After a failed step only Get*, Get/SetFMUState, Reset and FreeInstance are allowed (FMI 2.0
 * sec. 4.2.4, FMI 3.0 sec. 4.2.1); every other call repeats what failed. */
static FiStatus in_error(FmiInstance *in, const char *func) {
    return fi_fail(in, func, "the FMU is in the error state after: %s; call Reset or SetFMUState "
                   "to continue", in->error);
}

static FiStatus wrong_mode(FmiInstance *in, const char *func, const char *allowed) {
    if (in->mode == FI_ERROR_STATE) return in_error(in, func);
    return fi_fail(in, func, "not allowed in %s (allowed: %s)", mode_name(in->mode), allowed);
}

FmiInstance *fi_instantiate(const char *func, const char *name, const char *token, int me, int logging_on,
                           FiLogFn log, fi_any_fn logger, void *env) {
    /* on the heap from the start: a model's state may be too large for a thread's stack (the
     * controller FMU with the prediction-error estimator: 0.5 MB) */
    FmiInstance *in = (FmiInstance *)calloc(1, sizeof *in);
    if (!in) return NULL;   /* out of memory: nothing to log with */
    in->log = log; in->logger = logger; in->env = env; in->me = me; in->logging_on = logging_on;
    snprintf(in->name, sizeof in->name, "%s", name ? name : FI_DEFAULT_NAME);
    if (!token || strcmp(token, FI_GUID) != 0) {
        fi_fail(in, func, "instantiation token (GUID) '%s' does not match this FMU's %s: use the "
                "modelDescription.xml of the same archive", token ? token : "(null)", FI_GUID);
        free(in);
        return NULL;
    }
    core_defaults(&in->core);
    in->mode = FI_INSTANTIATED;
    return in;
}

void fi_free(FmiInstance *in) { free(in); }

int fi_has_interface(int me) { return FI_BOTH_INTERFACES || (me ? FI_INTERFACE_ME : !FI_INTERFACE_ME); }

/* Model Exchange: after initialisation the FMU is in event or continuous-time mode. */
static int me_running(const FmiInstance *in) { return in->mode == FI_EVENT || in->mode == FI_CONT; }

FiStatus fi_setup(FmiInstance *in, const char *func, int tol_defined, double tol, double t0) {
    if (!in) return FI_ERROR;
    if (in->mode != FI_INSTANTIATED) return wrong_mode(in, func, "instantiated");
    if (!isfinite(t0)) return fi_fail(in, func, "start time %g is not finite", t0);
    /* Model Exchange: the tolerance is the importer's integrator's; a model without a solver
     * (FI_HAS_TOLERANCE 0) ignores it */
    if (tol_defined && FI_HAS_TOLERANCE && !in->me) {
        if (!(tol >= FI_TOL_MIN && tol <= FI_TOL_MAX))
            return fi_fail(in, func, "tolerance %g outside [%g, %g]", tol, FI_TOL_MIN, FI_TOL_MAX);
        FI_SET_RTOL(&in->core, tol);
    }
    in->core.t = t0;
    return FI_OK;
}

FiStatus fi_enter_init(FmiInstance *in, const char *func) {
    if (!in) return FI_ERROR;
    if (in->mode != FI_INSTANTIATED) return wrong_mode(in, func, "instantiated");
    in->mode = FI_INIT;
    return FI_OK;
}

FiStatus fi_exit_init(FmiInstance *in, const char *func) {
    char msg[300];
    if (!in) return FI_ERROR;
    if (in->mode != FI_INIT) return wrong_mode(in, func, "initialization mode");
    if (core_check(&in->core, msg, sizeof msg)) return fi_fail(in, func, "%s", msg);
    core_start(&in->core);
    in->core.initialized = 1;
    if (core_outputs(&in->core, &in->work) != CORE_OK) {
        in->core.initialized = 0;
        return fi_fail(in, func, "%s", FI_INIT_FAILED);
    }
    in->mode = in->me ? FI_EVENT : FI_STEP;   /* FMI 3.0: ME leaves initialisation in event mode */
    return FI_OK;
}

FiStatus fi_terminate(FmiInstance *in, const char *func) {
    if (!in) return FI_ERROR;
    /* accepted in every mode but by a strict model (FI_TERMINATE_AFTER_ERROR 0): masters call it on
     * the way out whatever happened before */
    if (!FI_TERMINATE_AFTER_ERROR && in->mode == FI_ERROR_STATE)
        return fi_fail(in, func, "Terminate called after a failed step (FMI allows only Get*, "
                       "Get/SetFMUState, Reset and FreeInstance): %s", in->error);
    in->mode = FI_TERMINATED;
    return FI_OK;
}

FiStatus fi_reset(FmiInstance *in, const char *func) {
    (void)func;
    if (!in) return FI_ERROR;
    core_defaults(&in->core);
    FI_CORE_REPLACED(&in->core, &in->work);
    in->error[0] = 0;
    in->mode = FI_INSTANTIATED;
    return FI_OK;
}

/* the value references are of the type and have nv values together (arrays: FI_SIZE each) */
static FiStatus check_values(FmiInstance *in, const char *func, FiType type, const unsigned vr[], size_t nvr,
                             size_t nv) {
    static const char *names[] = {"Float64", "Float32", "Int32", "UInt64", "Boolean"};
    size_t i, total = 0;
    /* scalar Float64 variables only (the plant, the controller): the loop below adds up nvr ones;
     * GetReal/SetReal are called at every fine step, this test saves the loop */
    if (!FI_TYPED && FI_SCALAR_VRS && type == FI_FLOAT64 && nv == nvr) return FI_OK;
    for (i = 0; i < nvr; ++i) {
        if ((int)FI_TYPE(vr[i]) != (int)type)
            return fi_fail(in, func, "unknown value reference %u (no %s variable has it)", vr[i], names[type]);
        total += FI_SIZE(&in->core, vr[i]);
    }
    if (nv != total)
        return fi_fail(in, func, "Expected nValues %s %lu but was %lu (one value per scalar, an array's "
                       "size per array)", nv < total ? ">=" : "=", (unsigned long)total, (unsigned long)nv);
    return FI_OK;
}

/* why core_get failed for vr */
static FiStatus get_failed(FmiInstance *in, const char *func, int rc, unsigned vr) {
    if (rc == CORE_UNKNOWN_VR) return fi_fail(in, func, "unknown value reference %u", vr);
    return fi_fail(in, func, "evaluating the outputs failed (non-finite) at the current state: check "
                   "the parameters");
}

FiStatus fi_get(FmiInstance *in, const char *func, FiType type, const unsigned vr[], size_t nvr, double value[],
                size_t nv) {
    size_t i;
    if (!in) return FI_ERROR;
    if (check_values(in, func, type, vr, nvr, nv) != FI_OK) return FI_ERROR;
#ifdef FI_GET_SCALARS
    {
        int rc = FI_GET_SCALARS(&in->core, &in->work, vr, nvr, value, &i);
        return rc == CORE_OK ? FI_OK : get_failed(in, func, rc, vr[i]);
    }
#else
    size_t k = 0;
    for (i = 0; i < nvr; k += FI_SIZE(&in->core, vr[i]), ++i) {
        int rc = core_get(&in->core, &in->work, vr[i], &value[k]);
        if (rc != CORE_OK) return get_failed(in, func, rc, vr[i]);
    }
    return FI_OK;
#endif
}

FiStatus fi_set(FmiInstance *in, const char *func, FiType type, const unsigned vr[], size_t nvr,
                const double value[], size_t nv) {
    char msg[300];
    size_t i, k = 0;
    if (!in) return FI_ERROR;
    if (in->mode == FI_ERROR_STATE) return in_error(in, func);
    if (in->mode == FI_TERMINATED) return wrong_mode(in, func, "instantiated, initialization or step mode");
    if (check_values(in, func, type, vr, nvr, nv) != FI_OK) return FI_ERROR;
    for (i = 0; i < nvr; k += FI_SIZE(&in->core, vr[i]), ++i) {
        if (FI_STRUCTURAL(vr[i]) && in->mode != FI_CONFIG)   /* "Instantiated": FMI 3.0's name of the state */
            return fi_fail(in, func, "value reference %u is a structural parameter: it cannot be set in state "
                           "%s, only in configuration mode", vr[i],
                           in->mode == FI_INSTANTIATED ? "Instantiated" : mode_name(in->mode));
        if (in->mode == FI_CONFIG && !FI_STRUCTURAL(vr[i]))
            return fi_fail(in, func, "value reference %u is not a structural parameter: set it after "
                           "ExitConfigurationMode", vr[i]);
        if (in->mode != FI_INSTANTIATED && FI_APPROX(vr[i]))
            return fi_fail(in, func, "value reference %u has initial=\"approx\": set it before "
                           "EnterInitializationMode", vr[i]);
        if (in->mode == FI_CONT && FI_DISCRETE_INPUT(vr[i]))
            return fi_fail(in, func, "value reference %u is a discrete input: set it in event mode, not in "
                           "continuous-time mode", vr[i]);
        if (FI_SET_VALUES(&in->core, vr[i], &value[k], msg, sizeof msg) != CORE_OK)
            return fi_fail(in, func, "%s", msg);
    }
    return FI_OK;
}

FiStatus fi_no_type(FmiInstance *in, const char *func, size_t n) {
    if (n == 0) return FI_OK;
    return fi_fail(in, func, "this FMU has no variables of this type (all are Float64/Real)");
}

FiStatus fi_do_step(FmiInstance *in, const char *func, double t, double h) {
    int rc;
    if (!in) return FI_ERROR;
    if (in->mode != FI_STEP) return wrong_mode(in, func, "step mode (after ExitInitializationMode)");
    if (!(h >= 0.0) || !isfinite(h)) return fi_fail(in, func, "communication step %g must be finite and >= 0", h);
    if (fabs(t - in->core.t) > 1e-9 * (1.0 + fabs(t)))
        return fi_fail(in, func, "currentCommunicationPoint = %.17g but the FMU is at %.17g: the communication "
                       "point does not match the FMU time", t, in->core.t);
    in->core.t = t;
    rc = core_step(&in->core, &in->work, h);
    if (rc != FI_STEP_OK) {
        snprintf(in->error, sizeof in->error, "%s failed in the step from t = %.17g at t = %.17g: %s",
                 func, t, t + FI_FAIL_DT(&in->work), FI_STEP_MESSAGE(&in->work, rc));
        in->mode = FI_ERROR_STATE;
        fi_fail(in, func, FI_STEP_FAILED " at t = %.17g: %s", t + FI_FAIL_DT(&in->work),
                FI_STEP_MESSAGE(&in->work, rc));
        return FI_STEP_STATUS(rc);
    }
    return FI_OK;
}

FiStatus fi_get_state(FmiInstance *in, const char *func, void **state) {
    FiCore *s;
    if (!in || !state) return FI_ERROR;
    s = (FiCore *)(*state ? *state : malloc(sizeof(FiCore)));
    if (!s) return fi_fail(in, func, "out of memory");
    *s = in->core;
    *state = s;
    return FI_OK;
}

FiStatus fi_set_state(FmiInstance *in, const char *func, const void *state) {
    if (!in || !state) return FI_ERROR;
    if (!core_valid((const FiCore *)state)) return fi_fail(in, func, "not a state of this FMU");
    in->core = *(const FiCore *)state;
    FI_CORE_REPLACED(&in->core, &in->work);
    /* a state saved before the failure is a good one: leave the error state */
    if (!in->core.initialized) in->mode = FI_INSTANTIATED;
    else if (!in->me) in->mode = FI_STEP;
    else if (!me_running(in)) in->mode = FI_EVENT;
    in->error[0] = 0;
    return FI_OK;
}

FiStatus fi_free_state(void **state) {
    if (state && *state) { free(*state); *state = NULL; }
    return FI_OK;
}

FiStatus fi_state_size(size_t *size) {
    *size = sizeof(FiCore);
    return FI_OK;
}

FiStatus fi_serialize(FmiInstance *in, const char *func, const void *state, unsigned char *bytes, size_t size) {
    if (!FI_SERIALIZE) return fi_fail(in, func, "not supported (canSerializeFMUstate=false)");
    if (!state) return fi_fail(in, func, "no FMU state given");
    if (size < sizeof(FiCore))
        return fi_fail(in, func, "buffer of %lu bytes is too small (need %lu)", (unsigned long)size,
                       (unsigned long)sizeof(FiCore));
    memcpy(bytes, state, sizeof(FiCore));
    return FI_OK;
}

FiStatus fi_deserialize(FmiInstance *in, const char *func, const unsigned char *bytes, size_t size, void **state) {
    FiCore *s;
    if (!FI_SERIALIZE) return fi_fail(in, func, "not supported (canSerializeFMUstate=false)");
    if (size != sizeof(FiCore))
        return fi_fail(in, func, "%lu bytes given, a state of this FMU has %lu", (unsigned long)size,
                       (unsigned long)sizeof(FiCore));
    s = (FiCore *)malloc(sizeof(FiCore));
    if (!s) return fi_fail(in, func, "out of memory");
    memcpy(s, bytes, sizeof(FiCore));
    if (!core_valid(s)) { free(s); return fi_fail(in, func, "not a state of this FMU (or of another build)"); }
    *state = s;
    return FI_OK;
}

FiStatus fi_not_provided(FmiInstance *in, const char *func, const char *why) {
    return fi_fail(in, func, "%s", why);
}

/* FMI 3.0 sec. 2.3.3: from Instantiated (configuration) or, for tunable structural parameters, from
 * event or step mode (reconfiguration) */
FiStatus fi_enter_config(FmiInstance *in, const char *func) {
    if (!in) return FI_ERROR;
    if (!FI_CONFIGURABLE) return fi_fail(in, func, "no structural parameters");
    if (in->mode != FI_INSTANTIATED && in->mode != FI_EVENT && in->mode != FI_STEP)
        return wrong_mode(in, func, "instantiated, event or step mode");
    in->config_from = in->mode;
    in->mode = FI_CONFIG;
    return FI_OK;
}

FiStatus fi_exit_config(FmiInstance *in, const char *func) {
    if (!in) return FI_ERROR;
    if (!FI_CONFIGURABLE) return fi_fail(in, func, "no structural parameters");
    if (in->mode != FI_CONFIG) return wrong_mode(in, func, "configuration mode");
    in->mode = in->config_from;
    return FI_OK;
}

#if FI_HAS_ME
/* ---- Model Exchange ------------------------------------------------------------------------ */
static FiStatus not_me(FmiInstance *in, const char *func) {
    if (!fi_has_interface(1)) return fi_fail(in, func, "this FMU supports Co-Simulation only");
    return fi_fail(in, func, "not allowed for an instance of Co-Simulation (instantiate for Model Exchange)");
}

FiStatus fi_enter_event(FmiInstance *in, const char *func) {
    if (!in) return FI_ERROR;
    if (!in->me) return not_me(in, func);
    if (!me_running(in)) return wrong_mode(in, func, "continuous-time or event mode");
    in->mode = FI_EVENT;
    return FI_OK;
}

FiStatus fi_enter_cont(FmiInstance *in, const char *func) {
    if (!in) return FI_ERROR;
    if (!in->me) return not_me(in, func);
    if (in->mode != FI_EVENT) return wrong_mode(in, func, "event mode");
    in->mode = FI_CONT;
    return FI_OK;
}

FiStatus fi_update_discrete(FmiInstance *in, const char *func, FiEvents *ev) {
    if (!in) return FI_ERROR;
    memset(ev, 0, sizeof *ev);
    if (!in->me) return not_me(in, func);
    if (in->mode != FI_EVENT) return wrong_mode(in, func, "event mode");
#if FI_EVENTS
    core_update_discrete(&in->core, &in->work, ev);
    if (ev->note[0] && in->logging_on) emit(in, FI_OK, "logEvents", ev->note);
#endif
    return FI_OK;
}

FiStatus fi_completed_step(FmiInstance *in, const char *func) {
    if (!in) return FI_ERROR;
    if (!in->me) return not_me(in, func);
    if (in->mode != FI_CONT) return wrong_mode(in, func, "continuous-time mode");
    return FI_OK;
}

FiStatus fi_set_time(FmiInstance *in, const char *func, double t) {
    if (!in) return FI_ERROR;
    if (!in->me) return not_me(in, func);
    if (!me_running(in)) return wrong_mode(in, func, "continuous-time or event mode");
    if (!isfinite(t)) return fi_fail(in, func, "time %g is not finite", t);
    in->core.t = t;
    return FI_OK;
}

static FiStatus check_nx(FmiInstance *in, const char *func, size_t n) {
    if (n == FI_NSTATES(&in->core)) return FI_OK;
    return fi_fail(in, func, "Expected %lu values but was %lu (the number of continuous states)",
                   (unsigned long)FI_NSTATES(&in->core), (unsigned long)n);
}

FiStatus fi_set_states(FmiInstance *in, const char *func, const double x[], size_t n) {
    if (!in) return FI_ERROR;
    if (!in->me) return not_me(in, func);
    if (!me_running(in)) return wrong_mode(in, func, "continuous-time or event mode");
    if (check_nx(in, func, n) != FI_OK) return FI_ERROR;
    core_set_x(&in->core, x);
    return FI_OK;
}

FiStatus fi_get_states(FmiInstance *in, const char *func, double x[], size_t n) {
    if (!in) return FI_ERROR;
    if (!in->me) return not_me(in, func);
    if (check_nx(in, func, n) != FI_OK) return FI_ERROR;
    core_get_x(&in->core, x);
    return FI_OK;
}

FiStatus fi_get_derivatives(FmiInstance *in, const char *func, double dx[], size_t n) {
    if (!in) return FI_ERROR;
    if (!in->me) return not_me(in, func);
    if (check_nx(in, func, n) != FI_OK) return FI_ERROR;
    if (core_derivatives(&in->core, &in->work, dx) != CORE_OK)
        return fi_fail(in, func, "model evaluation failed at the current states, inputs and parameters");
    return FI_OK;
}

FiStatus fi_get_nominals(FmiInstance *in, const char *func, double nom[], size_t n) {
    if (!in) return FI_ERROR;
    if (!in->me) return not_me(in, func);
    if (check_nx(in, func, n) != FI_OK) return FI_ERROR;
    memcpy(nom, core_nominals(), sizeof(double) * n);
    return FI_OK;
}

FiStatus fi_get_event_indicators(FmiInstance *in, const char *func, double z[], size_t n) {
    if (!in) return FI_ERROR;
    if (!in->me) return not_me(in, func);
    if (n != FI_NZ)
        return fi_fail(in, func, "Expected %d values but was %lu (the number of event indicators)", FI_NZ,
                       (unsigned long)n);
#if FI_NZ > 0
    if (core_event_indicators(&in->core, &in->work, z) != CORE_OK)
        return fi_fail(in, func, "evaluating the event indicators failed at the current state");
#endif
    (void)z;
    return FI_OK;
}

#if !FI_PARTIALS
FiStatus fi_partials(FmiInstance *in, const char *func, int adjoint, const unsigned unknowns[], size_t nu,
                     const unsigned knowns[], size_t nk, const double seed[], size_t ns, double sens[],
                     size_t nsens) {
    (void)adjoint; (void)unknowns; (void)nu; (void)knowns; (void)nk; (void)seed; (void)ns; (void)sens; (void)nsens;
    return fi_fail(in, func, "not supported (providesDirectionalDerivatives=false)");
}
#else
FiStatus fi_partials(FmiInstance *in, const char *func, int adjoint, const unsigned unknowns[], size_t nu,
                     const unsigned knowns[], size_t nk, const double seed[], size_t ns, double sens[],
                     size_t nsens) {
    double J[CORE_NROW * CORE_NCOL];
    size_t i, j;
    if (!in) return FI_ERROR;
    if (!in->me) return not_me(in, func);
    if (ns != (adjoint ? nu : nk) || nsens != (adjoint ? nk : nu))
        return fi_fail(in, func, "nSeed (%lu) and nSensitivity (%lu) must be the numbers of %s (%lu) and %s (%lu)",
                       (unsigned long)ns, (unsigned long)nsens, adjoint ? "unknowns" : "knowns",
                       (unsigned long)(adjoint ? nu : nk), adjoint ? "knowns" : "unknowns",
                       (unsigned long)(adjoint ? nk : nu));
    for (i = 0; i < nu; ++i)
        if (core_row(unknowns[i]) < 0)
            return fi_fail(in, func, "value reference %u is not an unknown (a state derivative or an output)", unknowns[i]);
    for (j = 0; j < nk; ++j)
        if (core_col(knowns[j]) < 0)
            return fi_fail(in, func, "value reference %u is not a known (a state or the input)", knowns[j]);
    if (core_jacobian(&in->core, &in->work, J) != CORE_OK)
        return fi_fail(in, func, "evaluating the partial derivatives failed at the current state");
    for (i = 0; i < nsens; ++i) sens[i] = 0.0;
    for (i = 0; i < nu; ++i) {
        int r = core_row(unknowns[i]);
        for (j = 0; j < nk; ++j) {
            double d = J[core_col(knowns[j]) * CORE_NROW + r];
            if (adjoint) sens[j] += d * seed[i];
            else sens[i] += d * seed[j];
        }
    }
    return FI_OK;
}
#endif

#else /* a model without Model Exchange (the controller FMU): every ME call is refused */
static FiStatus cs_only(FmiInstance *in, const char *func) {
    if (!in) return FI_ERROR;
    return fi_fail(in, func, "this FMU supports Co-Simulation only");
}
FiStatus fi_enter_event(FmiInstance *in, const char *func) { return cs_only(in, func); }
FiStatus fi_enter_cont(FmiInstance *in, const char *func) { return cs_only(in, func); }
FiStatus fi_update_discrete(FmiInstance *in, const char *func, FiEvents *ev) {
    memset(ev, 0, sizeof *ev); return cs_only(in, func);
}
FiStatus fi_completed_step(FmiInstance *in, const char *func) { return cs_only(in, func); }
FiStatus fi_set_time(FmiInstance *in, const char *func, double t) { (void)t; return cs_only(in, func); }
FiStatus fi_set_states(FmiInstance *in, const char *func, const double x[], size_t n) {
    (void)x; (void)n; return cs_only(in, func);
}
FiStatus fi_get_states(FmiInstance *in, const char *func, double x[], size_t n) {
    (void)x; (void)n; return cs_only(in, func);
}
FiStatus fi_get_derivatives(FmiInstance *in, const char *func, double dx[], size_t n) {
    (void)dx; (void)n; return cs_only(in, func);
}
FiStatus fi_get_nominals(FmiInstance *in, const char *func, double nom[], size_t n) {
    (void)nom; (void)n; return cs_only(in, func);
}
FiStatus fi_get_event_indicators(FmiInstance *in, const char *func, double z[], size_t n) {
    (void)z; (void)n; return cs_only(in, func);
}
FiStatus fi_partials(FmiInstance *in, const char *func, int adjoint, const unsigned unknowns[], size_t nu,
                     const unsigned knowns[], size_t nk, const double seed[], size_t ns, double sens[],
                     size_t nsens) {
    (void)adjoint; (void)unknowns; (void)nu; (void)knowns; (void)nk; (void)seed; (void)ns; (void)sens; (void)nsens;
    return cs_only(in, func);
}
#endif
