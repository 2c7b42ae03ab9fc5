/* The model file of the arm3 test FMU (arm3_fmi_model.h) on the project's FMI framework: the plant
 * of arm3_plant.h, ME and CS, FMI 2 and 3. CS: doStep uses the exact solution for u held over the
 * step. crashy.c includes this file with extra parameters and ARM3_BEFORE_STEP(extra, t, h), called
 * first in every doStep. */
#include <math.h>
#include <string.h>

#include "fmi_model.h"

#ifndef ARM3_BEFORE_STEP
#define ARM3_BEFORE_STEP(extra, t, h) ((void)(extra), (void)(t), (void)(h))
#endif
#define ARM3_MAGIC (0x41524d30u + ARM3_NEXTRA) /* "ARM0" + the number of extra parameters */

/* index of an extra parameter of a variant, -1 for arm3's own variables */
static int extra_index(unsigned vr) {
    int i = (int)vr - (int)ARM3_EXTRA_VR0;
    return i >= 0 && i < ARM3_NEXTRA ? i : -1;
}

void core_defaults(Arm3Core *c) {
    static const double extra_start[] = ARM3_EXTRA_START;
    int i;
    memset(c, 0, sizeof *c);
    c->magic = ARM3_MAGIC;
    arm3_reset(&c->arm);
    for (i = 0; i < ARM3_NEXTRA; i++) c->extra[i] = extra_start[i];
}

void core_start(Arm3Core *c) { arm3_start(&c->arm); }

int core_check(const Arm3Core *c, char *msg, size_t n) { return arm3_check(&c->arm, msg, n); }

int core_valid(const Arm3Core *c) { return c->magic == ARM3_MAGIC; }

int core_get(Arm3Core *c, Arm3Work *w, unsigned vr, double *value) {
    (void)w;
    if (vr == VR_time) *value = c->t;
    else if (extra_index(vr) >= 0) *value = c->extra[extra_index(vr)];
    else if (arm3_get(&c->arm, vr, value) != ARM3_OK) return CORE_UNKNOWN_VR;
    return CORE_OK;
}

int core_outputs(Arm3Core *c, Arm3Work *w) {
    double dx[3];
    return core_derivatives(c, w, dx);
}

int core_set(Arm3Core *c, unsigned vr, double value, char *msg, size_t n) {
    int rc;
    if (!isfinite(value)) {
        snprintf(msg, n, "value %g for value reference %u is not finite", value, vr);
        return CORE_BAD_VALUE;
    }
    /* the initial states only before initialisation (FMI variability "fixed") */
    if (c->initialized && (vr == VR_beta0 || vr == VR_omega0 || vr == VR_P0)) {
        snprintf(msg, n, "value reference %u is a fixed parameter: set it before ExitInitializationMode", vr);
        return CORE_NOT_SETTABLE;
    }
    if (extra_index(vr) >= 0) {
        c->extra[extra_index(vr)] = value;
        return CORE_OK;
    }
    rc = arm3_set(&c->arm, vr, value, msg, n);
    if (rc != ARM3_UNKNOWN_VR) return rc == ARM3_OK ? CORE_OK : CORE_BAD_VALUE;
    if (vr == VR_time || arm3_get(&c->arm, vr, &value) == ARM3_OK) {
        snprintf(msg, n, "value reference %u is not settable (time, an output or a derivative)", vr);
        return CORE_NOT_SETTABLE;
    }
    snprintf(msg, n, "unknown value reference %u", vr);
    return CORE_UNKNOWN_VR;
}

int core_step(Arm3Core *c, Arm3Work *w, double h) {
    ARM3_BEFORE_STEP(c->extra, c->t, h);
    arm3_step(&c->arm, h);
    if (core_outputs(c, w) != CORE_OK) return CORE_EVAL_ERROR;
    c->t += h;
    return CORE_OK;
}

/* ---- Model Exchange ------------------------------------------------------------------------ */
void core_get_x(const Arm3Core *c, double x[]) {
    x[0] = c->arm.beta;
    x[1] = c->arm.omega;
    x[2] = c->arm.P;
}

void core_set_x(Arm3Core *c, const double x[]) {
    c->arm.beta = x[0];
    c->arm.omega = x[1];
    c->arm.P = x[2];
}

const double *core_nominals(void) {
    static const double nominal[3] = {1.0, 1.0, 1.0};
    return nominal;
}

int core_derivatives(Arm3Core *c, Arm3Work *w, double dx[]) {
    (void)w;
    arm3_derivatives(&c->arm, dx);
    return isfinite(dx[0]) && isfinite(dx[1]) && isfinite(dx[2]) && isfinite(c->arm.beta) ? CORE_OK
                                                                                         : CORE_EVAL_ERROR;
}

int core_row(unsigned vr) {
    switch (vr) {
    case VR_der_beta: return 0;
    case VR_der_omega: return 1;
    case VR_der_P: return 2;
    case VR_beta: return 3;
    case VR_omega: return 4;
    case VR_P: return 5;
    default: return -1;
    }
}

int core_col(unsigned vr) {
    switch (vr) {
    case VR_beta: return 0;
    case VR_omega: return 1;
    case VR_P: return 2;
    case VR_u: return 3;
    default: return -1;
    }
}

/* the plant is linear: J is constant but for J_hat, tau, gain */
int core_jacobian(Arm3Core *c, Arm3Work *w, double J[]) {
    (void)w;
    memset(J, 0, sizeof(double) * CORE_NROW * CORE_NCOL);
    J[1 * CORE_NROW + 0] = 1.0;                       /* der(beta) = omega */
    J[2 * CORE_NROW + 1] = 1.0 / c->arm.J_hat;        /* der(omega) = P / J_hat */
    J[2 * CORE_NROW + 2] = -1.0 / c->arm.tau;         /* der(P) = (gain u - P) / tau */
    J[3 * CORE_NROW + 2] = c->arm.gain / c->arm.tau;
    J[0 * CORE_NROW + 3] = J[1 * CORE_NROW + 4] = J[2 * CORE_NROW + 5] = 1.0;   /* the outputs are the states */
    return CORE_OK;
}
