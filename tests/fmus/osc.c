/* Damped oscillator without inputs (FMI 2 and 3, ME and CS) on the project's FMI framework
 * (osc_fmi_model.h):  pos' = vel,  vel' = -w^2 pos - 2 zeta w vel.
 * Directional derivatives (ME): exact, unless dd_bug = 1, which returns 0 for the outputs pos and vel
 * (d pos/d pos = 0: the kind of wrong answer the Reference FMUs' VanDerPol gave an importer).
 * pos and vel are outputs and states; pos has initial="exact" (start 1), vel initial="approx"
 * (start 0, FI_APPROX): both are set before initialisation, as the Reference FMUs' BouncingBall h.
 * CS: classical RK4, 20 substeps per communication step (rk4.h). */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "fmi_model.h"
#include "rk4.h"

#define OSC_MAGIC 0x4f534330u /* "OSC0" */

void core_defaults(OscCore *c) {
    memset(c, 0, sizeof *c);
    c->magic = OSC_MAGIC;
    c->x[0] = START_pos;
    c->x[1] = START_vel;
    c->w = START_w;
    c->zeta = START_zeta;
    c->dd_bug = START_dd_bug;
}

void core_start(OscCore *c) { (void)c; }
int core_check(const OscCore *c, char *msg, size_t n) { (void)c; (void)msg; (void)n; return 0; }
int core_valid(const OscCore *c) { return c->magic == OSC_MAGIC; }

static void derivatives(const void *model, const double x[], double dx[]) {
    const OscCore *c = (const OscCore *)model;
    dx[0] = x[1];
    dx[1] = -c->w * c->w * x[0] - 2 * c->zeta * c->w * x[1];
}

int core_get(OscCore *c, OscWork *w, unsigned vr, double *value) {
    double dx[2];
    (void)w;
    derivatives(c, c->x, dx);
    switch (vr) {
    case VR_time: *value = c->t; break;
    case VR_pos: *value = c->x[0]; break;
    case VR_vel: *value = c->x[1]; break;
    case VR_der_pos: *value = dx[0]; break;
    case VR_der_vel: *value = dx[1]; break;
    case VR_w: *value = c->w; break;
    case VR_zeta: *value = c->zeta; break;
    case VR_dd_bug: *value = c->dd_bug; break;
    default: return CORE_UNKNOWN_VR;
    }
    return CORE_OK;
}

int core_outputs(OscCore *c, OscWork *w) {
    double dx[2];
    return core_derivatives(c, w, dx);
}

int core_set(OscCore *c, unsigned vr, double value, char *msg, size_t n) {
    if (!isfinite(value)) {
        snprintf(msg, n, "value %g for value reference %u is not finite", value, vr);
        return CORE_NOT_SETTABLE;
    }
    /* pos (initial="exact") is a start value: not after initialisation (vel: FI_APPROX) */
    if (c->initialized && vr == VR_pos) {
        snprintf(msg, n, "value reference %u (pos, initial=\"exact\") is set before ExitInitializationMode", vr);
        return CORE_NOT_SETTABLE;
    }
    switch (vr) {
    case VR_pos: c->x[0] = value; break;
    case VR_vel: c->x[1] = value; break;
    case VR_w: c->w = value; break;
    case VR_zeta: c->zeta = value; break;
    case VR_dd_bug: c->dd_bug = value; break;
    case VR_time: case VR_der_pos: case VR_der_vel:
        snprintf(msg, n, "value reference %u is not settable (time or a derivative)", vr);
        return CORE_NOT_SETTABLE;
    default:
        snprintf(msg, n, "unknown value reference %u", vr);
        return CORE_UNKNOWN_VR;
    }
    return CORE_OK;
}

int core_step(OscCore *c, OscWork *w, double H) {
    rk4_step(derivatives, c, c->x, 2, H);
    if (core_outputs(c, w) != CORE_OK) return CORE_EVAL_ERROR;
    c->t += H;
    return CORE_OK;
}

/* ---- Model Exchange ------------------------------------------------------------------------ */
void core_get_x(const OscCore *c, double x[]) { memcpy(x, c->x, sizeof c->x); }
void core_set_x(OscCore *c, const double x[]) { memcpy(c->x, x, sizeof c->x); }

const double *core_nominals(void) {
    static const double nominal[2] = {1.0, 1.0};
    return nominal;
}

int core_derivatives(OscCore *c, OscWork *w, double dx[]) {
    (void)w;
    derivatives(c, c->x, dx);
    return isfinite(dx[0]) && isfinite(dx[1]) ? CORE_OK : CORE_EVAL_ERROR;
}

int core_row(unsigned vr) {
    switch (vr) {
    case VR_der_pos: return 0;
    case VR_der_vel: return 1;
    case VR_pos: return 2;
    case VR_vel: return 3;
    default: return -1;
    }
}

int core_col(unsigned vr) { return vr == VR_pos ? 0 : vr == VR_vel ? 1 : -1; }

int core_jacobian(OscCore *c, OscWork *w, double J[]) {
    double out = c->dd_bug != 0 ? 0.0 : 1.0;   /* the bug: d pos/d pos = d vel/d vel = 0 */
    (void)w;
    memset(J, 0, sizeof(double) * CORE_NROW * CORE_NCOL);
    J[1 * CORE_NROW + 0] = 1.0;                         /* der(pos) = vel */
    J[0 * CORE_NROW + 1] = -c->w * c->w;                /* der(vel) */
    J[1 * CORE_NROW + 1] = -2 * c->zeta * c->w;
    J[0 * CORE_NROW + 2] = out;
    J[1 * CORE_NROW + 3] = out;
    return CORE_OK;
}
