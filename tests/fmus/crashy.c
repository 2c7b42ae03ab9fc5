/* The arm3 plant (arm3.c) with a fault of the kind third-party FMUs have: at the first doStep
 * that reaches crash_time, crash_mode 1 dereferences NULL (SIGSEGV), 2 calls abort() (SIGABRT),
 * 3 blocks in C for ever (sleep loop: no Python signal handler ever runs), 4 calls _exit(3);
 * 0 is the healthy plant. Built by tests/c_fmus.py for the isolation tests (tests/test_reliability.py). */
#define _POSIX_C_SOURCE 200809L
#include <stdlib.h>
#include <unistd.h>
#include <math.h>

#include "model.h"
#include "model_vars.h"

typedef struct {
    double beta, omega, P;
    double u, tau, J_hat, gain, beta0, omega0, P0;
    double crash_mode, crash_time;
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
    d->crash_mode = START_crash_mode;
    d->crash_time = START_crash_time;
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
    case VR_crash_mode: *x = d->crash_mode; break;
    case VR_crash_time: *x = d->crash_time; break;
    default: return Error;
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
    case VR_crash_mode: d->crash_mode = x; break;
    case VR_crash_time: d->crash_time = x; break;
    default: return Error;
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

static void crash(int mode) {
    volatile int *null = NULL;
    switch (mode) {
    case 1: *null = 1; break;
    case 2: abort();
    case 3: for (;;) sleep(1);
    case 4: _exit(3);
    default: break;
    }
}

Status model_do_step(Instance *c, double t, double dt) {
    Data *d = D;
    if (d->crash_mode > 0 && t + dt > d->crash_time) crash((int)d->crash_mode);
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
