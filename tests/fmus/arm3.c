/* Third-order linear plant (C counterpart of tests/resources/third_party/linear_plant.py):
 *
 *   tau P' = gain u - P,   J_hat omega' = P,   beta' = omega
 *
 * states (beta, omega, P) start at the fixed parameters beta0, omega0, P0; no direct feedthrough.
 * CS: doStep uses the exact solution for u held over the step.
 *
 * A variant of the plant (crashy.c) includes this file after defining ARM3_NEXTRA extra Float64
 * parameters (value references ARM3_EXTRA_VR0, ARM3_EXTRA_VR0 + 1, ...; start values
 * ARM3_EXTRA_START) and ARM3_BEFORE_STEP(extra, t, dt), called first in every doStep: one plant,
 * so that the variant's numbers are arm3's. */
#include <math.h>

#include "model.h"
#include "model_vars.h"

#ifndef ARM3_NEXTRA
#define ARM3_NEXTRA 0
#define ARM3_EXTRA_VR0 0u
#define ARM3_EXTRA_START {0.0}
#define ARM3_BEFORE_STEP(extra, t, dt) ((void)(extra), (void)(t), (void)(dt))
#endif

typedef struct {
    double beta, omega, P;
    double u, tau, J_hat, gain, beta0, omega0, P0;
    double extra[ARM3_NEXTRA + 1];   /* + 1: C99 has no empty arrays */
} Data;

const size_t MODEL_DATA_SIZE = sizeof(Data);
#define D ((Data *)c->data)

void model_reset(Instance *c) {
    Data *d = D;
    d->u = START_u;
    d->tau = START_tau;
    d->J_hat = START_J_hat;
    d->gain = START_gain;
    d->beta = d->beta0 = START_beta0;
    d->omega = d->omega0 = START_omega0;
    d->P = d->P0 = START_P0;
    {
        static const double extra_start[] = ARM3_EXTRA_START;
        int i;
        for (i = 0; i < ARM3_NEXTRA; i++) d->extra[i] = extra_start[i];
    }
}

/* index of an extra parameter of a variant, -1 for arm3's own variables */
static int extra_index(unsigned vr) {
    int i = (int)vr - (int)ARM3_EXTRA_VR0;
    return i >= 0 && i < ARM3_NEXTRA ? i : -1;
}

Status model_exit_config(Instance *c) { (void)c; return OK; }

Status model_exit_init(Instance *c) {
    Data *d = D;
    if (!(d->tau > 0) || d->J_hat == 0) {
        log_error(c, "tau must be > 0 and J_hat != 0 (tau = %g, J_hat = %g).", d->tau, d->J_hat);
        return Error;
    }
    d->beta = d->beta0;
    d->omega = d->omega0;
    d->P = d->P0;
    return OK;
}

size_t model_var_size(Instance *c, const VarEntry *e) { (void)c; (void)e; return 1; }

Status model_get(Instance *c, const VarEntry *e, void *dst) {
    Data *d = D;
    double *x = dst;
    switch (e->vr) {
    case VR_beta: *x = d->beta; break;
    case VR_omega: *x = d->omega; break;
    case VR_P: *x = d->P; break;
    case VR_der_beta: *x = d->omega; break;
    case VR_der_omega: *x = d->P / d->J_hat; break;
    case VR_der_P: *x = (d->gain * d->u - d->P) / d->tau; break;
    case VR_u: *x = d->u; break;
    case VR_tau: *x = d->tau; break;
    case VR_J_hat: *x = d->J_hat; break;
    case VR_gain: *x = d->gain; break;
    case VR_beta0: *x = d->beta0; break;
    case VR_omega0: *x = d->omega0; break;
    case VR_P0: *x = d->P0; break;
    default:
        if (extra_index(e->vr) < 0) return Error;
        *x = d->extra[extra_index(e->vr)];
    }
    return OK;
}

Status model_set(Instance *c, const VarEntry *e, const void *src) {
    Data *d = D;
    double x = *(const double *)src;
    switch (e->vr) {
    case VR_u: d->u = x; break;
    case VR_tau:
        if (!(x > 0)) {
            log_error(c, "tau must be > 0 but was %g.", x);
            return Error;
        }
        d->tau = x;
        break;
    case VR_J_hat:
        if (x == 0) {
            log_error(c, "J_hat must not be 0.");
            return Error;
        }
        d->J_hat = x;
        break;
    case VR_gain: d->gain = x; break;
    case VR_beta0: d->beta0 = d->beta = x; break;
    case VR_omega0: d->omega0 = d->omega = x; break;
    case VR_P0: d->P0 = d->P = x; break;
    default:
        if (extra_index(e->vr) < 0) return Error;
        d->extra[extra_index(e->vr)] = x;
    }
    return OK;
}

size_t model_n_states(Instance *c) { (void)c; return 3; }
size_t model_n_events(Instance *c) { (void)c; return 0; }

void model_get_states(Instance *c, double x[]) {
    x[0] = D->beta;
    x[1] = D->omega;
    x[2] = D->P;
}

void model_set_states(Instance *c, const double x[]) {
    D->beta = x[0];
    D->omega = x[1];
    D->P = x[2];
}

void model_get_derivatives(Instance *c, double dx[]) {
    Data *d = D;
    dx[0] = d->omega;
    dx[1] = d->P / d->J_hat;
    dx[2] = (d->gain * d->u - d->P) / d->tau;
}

void model_get_event_indicators(Instance *c, double z[]) { (void)c; (void)z; }

void model_event_update(Instance *c) {
    c->d.newDiscreteStatesNeeded = false;
    c->d.nextEventTimeDefined = false;
}

Status model_do_step(Instance *c, double t, double dt) {
    Data *d = D;
    ARM3_BEFORE_STEP(d->extra, t, dt);
    double p_ss = d->gain * d->u;
    double x = dt / d->tau;
    double ex = exp(-x);
    double one_minus = -expm1(-x);                                 /* 1 - e^{-dt/tau}, accurate for small dt */
    /* dt - tau (1 - e^{-dt/tau}) = tau (x - 1 + e^{-x}), by series for small x (cancellation) */
    double r = x < 1e-3 ? d->tau * x * x * (0.5 - x / 6 + x * x / 24 - x * x * x / 120) : d->tau * (x - one_minus);
    double dP = d->P - p_ss;
    d->beta += d->omega * dt + (p_ss * dt * dt / 2 + dP * d->tau * r) / d->J_hat;
    d->omega += (p_ss * dt + dP * d->tau * one_minus) / d->J_hat;
    d->P = p_ss + dP * ex;
    return OK;
}
