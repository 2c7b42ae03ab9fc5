/* Static plant without states (FMI 2 and 3, ME and CS) on the project's FMI framework
 * (static_fmi_model.h): direct feedthrough y = k u + c, and a discrete input ud copied to the
 * discrete output yd (FMI: a discrete input may not be set in continuous-time mode; the framework
 * refuses it there, FI_DISCRETE_INPUT). */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "fmi_model.h"

#define STATIC_MAGIC 0x53544130u /* "STA0" */

void core_defaults(StaticCore *c) {
    memset(c, 0, sizeof *c);
    c->magic = STATIC_MAGIC;
    c->u = START_u;
    c->ud = START_ud;
    c->k = START_k;
    c->c = START_c;
}

void core_start(StaticCore *c) { (void)c; }
int core_check(const StaticCore *c, char *msg, size_t n) { (void)c; (void)msg; (void)n; return 0; }
int core_valid(const StaticCore *c) { return c->magic == STATIC_MAGIC; }

int core_get(StaticCore *c, StaticWork *w, unsigned vr, double *value) {
    (void)w;
    switch (vr) {
    case VR_time: *value = c->t; break;
    case VR_u: *value = c->u; break;
    case VR_ud: *value = c->ud; break;
    case VR_k: *value = c->k; break;
    case VR_c: *value = c->c; break;
    case VR_y: *value = c->k * c->u + c->c; break;
    case VR_yd: *value = c->ud; break;
    default: return CORE_UNKNOWN_VR;
    }
    return CORE_OK;
}

int core_outputs(StaticCore *c, StaticWork *w) {
    (void)w;
    return isfinite(c->k * c->u + c->c) ? CORE_OK : CORE_EVAL_ERROR;
}

int core_set(StaticCore *c, unsigned vr, double value, char *msg, size_t n) {
    if (!isfinite(value)) {
        snprintf(msg, n, "value %g for value reference %u is not finite", value, vr);
        return CORE_NOT_SETTABLE;
    }
    switch (vr) {
    case VR_u: c->u = value; break;
    case VR_ud: c->ud = value; break;
    case VR_k: c->k = value; break;
    case VR_c: c->c = value; break;
    case VR_time: case VR_y: case VR_yd:
        snprintf(msg, n, "value reference %u is not settable (time or an output)", vr);
        return CORE_NOT_SETTABLE;
    default:
        snprintf(msg, n, "unknown value reference %u", vr);
        return CORE_UNKNOWN_VR;
    }
    return CORE_OK;
}

int core_step(StaticCore *c, StaticWork *w, double h) {
    c->t += h;
    return core_outputs(c, w);
}

/* ---- Model Exchange: no states ------------------------------------------------------------- */
void core_get_x(const StaticCore *c, double x[]) { (void)c; (void)x; }
void core_set_x(StaticCore *c, const double x[]) { (void)c; (void)x; }
const double *core_nominals(void) { static const double none[1] = {1.0}; return none; }
int core_derivatives(StaticCore *c, StaticWork *w, double dx[]) { (void)dx; return core_outputs(c, w); }

int core_row(unsigned vr) { return vr == VR_y ? 0 : vr == VR_yd ? 1 : -1; }
int core_col(unsigned vr) { return vr == VR_u ? 0 : vr == VR_ud ? 1 : -1; }

int core_jacobian(StaticCore *c, StaticWork *w, double J[]) {
    (void)w;
    J[0 * CORE_NROW + 0] = c->k;       /* dy/du */
    J[0 * CORE_NROW + 1] = 0.0;
    J[1 * CORE_NROW + 0] = 0.0;
    J[1 * CORE_NROW + 1] = 1.0;        /* dyd/dud */
    return CORE_OK;
}
