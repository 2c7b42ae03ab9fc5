/* Linear state-space model (FMI 3 only) on the project's FMI framework (linear_fmi_model.h): arrays
 * sized by the structural parameter n (1..8).
 *
 *   x' = A x + B (k32 u),   y = C x + D (k32 u),   y32 = (float) y,   x(0) = x0
 *
 * A is n x n (row-major), B, C, x0, x and der(x) have n elements. The XML start values are those
 * of the default n = 2. Setting n to another value (configuration mode) resets A, B, C and x0 to
 * zero (setting it back to 2 restores the XML start values); the importer then sets the arrays
 * with the new sizes. mode (Int32) and flag (Boolean) are unused parameters to exercise those types.
 * CS: doStep integrates with classical RK4 (rk4.h), 20 substeps per communication step, u held over the step. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "fmi_instance.h"
#include "rk4.h"

#define LINEAR_MAGIC 0x4c494e30u /* "LIN0" */

static const double A_start[] = START_A, B_start[] = START_B, C_start[] = START_C, x0_start[] = START_x0;

static void set_array_defaults(LinearCore *c) {
    memset(c->A, 0, sizeof c->A);
    memset(c->B, 0, sizeof c->B);
    memset(c->C, 0, sizeof c->C);
    memset(c->x0, 0, sizeof c->x0);
    if (c->n == START_n) {
        memcpy(c->A, A_start, sizeof A_start);
        memcpy(c->B, B_start, sizeof B_start);
        memcpy(c->C, C_start, sizeof C_start);
        memcpy(c->x0, x0_start, sizeof x0_start);
    }
    memcpy(c->x, c->x0, sizeof c->x);
}

void core_defaults(LinearCore *c) {
    memset(c, 0, sizeof *c);
    c->magic = LINEAR_MAGIC;
    c->n = START_n;
    set_array_defaults(c);
    c->D = START_D;
    c->u = START_u;
    c->k32 = (float)START_k32;
    c->mode = START_mode;
    c->flag = START_flag;
}

void core_start(LinearCore *c) { memcpy(c->x, c->x0, sizeof c->x); }
int core_check(const LinearCore *c, char *msg, size_t n) { (void)c; (void)msg; (void)n; return 0; }
int core_valid(const LinearCore *c) { return c->magic == LINEAR_MAGIC && c->n >= 1 && c->n <= LINEAR_NMAX; }

int linear_type(unsigned vr) {
    switch (vr) {
    case VR_n: return FI_UINT64;
    case VR_y32: case VR_k32: return FI_FLOAT32;
    case VR_mode: return FI_INT32;
    case VR_flag: return FI_BOOLEAN;
    default: return vr <= VR_flag ? FI_FLOAT64 : -1;
    }
}

size_t linear_size(const LinearCore *c, unsigned vr) {
    switch (vr) {
    case VR_A: return c->n * c->n;
    case VR_B: case VR_C: case VR_x0: case VR_x: case VR_der_x: return c->n;
    default: return 1;
    }
}

static void derivatives(const void *model, const double x[], double dx[]) {
    const LinearCore *c = (const LinearCore *)model;
    size_t i, j, n = c->n;
    double ue = c->k32 * c->u;
    for (i = 0; i < n; i++) {
        double s = c->B[i] * ue;
        for (j = 0; j < n; j++) s += c->A[i * n + j] * x[j];
        dx[i] = s;
    }
}

static double output(const LinearCore *c) {
    double y = c->D * c->k32 * c->u;
    size_t i;
    for (i = 0; i < c->n; i++) y += c->C[i] * c->x[i];
    return y;
}

int core_get(LinearCore *c, LinearWork *w, unsigned vr, double *value) {
    size_t sz = linear_size(c, vr) * sizeof(double);
    (void)w;
    switch (vr) {
    case VR_time: *value = c->t; break;
    case VR_n: *value = (double)c->n; break;
    case VR_A: memcpy(value, c->A, sz); break;
    case VR_B: memcpy(value, c->B, sz); break;
    case VR_C: memcpy(value, c->C, sz); break;
    case VR_D: *value = c->D; break;
    case VR_x0: memcpy(value, c->x0, sz); break;
    case VR_u: *value = c->u; break;
    case VR_x: memcpy(value, c->x, sz); break;
    case VR_der_x: derivatives(c, c->x, value); break;
    case VR_y: *value = output(c); break;
    case VR_y32: *value = (float)output(c); break;
    case VR_k32: *value = c->k32; break;
    case VR_mode: *value = c->mode; break;
    case VR_flag: *value = c->flag; break;
    default: return CORE_UNKNOWN_VR;
    }
    return CORE_OK;
}

int core_outputs(LinearCore *c, LinearWork *w) {
    (void)w;
    return isfinite(output(c)) ? CORE_OK : CORE_EVAL_ERROR;
}

int linear_set(LinearCore *c, unsigned vr, const double v[], char *msg, size_t n) {
    size_t k, sz = linear_size(c, vr);
    for (k = 0; k < sz; k++)
        if (!isfinite(v[k])) {
            snprintf(msg, n, "value %lu of value reference %u is not finite", (unsigned long)k, vr);
            return CORE_BAD_VALUE;
        }
    if (c->initialized && (vr == VR_x0 || vr == VR_mode || vr == VR_flag)) {
        snprintf(msg, n, "value reference %u is a fixed parameter: set it before ExitInitializationMode", vr);
        return CORE_NOT_SETTABLE;
    }
    switch (vr) {
    case VR_n:
        if (!(v[0] >= 1 && v[0] <= LINEAR_NMAX)) {
            snprintf(msg, n, "n must be in 1..%d but was %g", LINEAR_NMAX, v[0]);
            return CORE_BAD_VALUE;
        }
        if ((size_t)v[0] != c->n) {
            c->n = (size_t)v[0];
            set_array_defaults(c);
        }
        break;
    case VR_A: memcpy(c->A, v, sz * sizeof(double)); break;
    case VR_B: memcpy(c->B, v, sz * sizeof(double)); break;
    case VR_C: memcpy(c->C, v, sz * sizeof(double)); break;
    case VR_D: c->D = v[0]; break;
    case VR_x0: memcpy(c->x0, v, sz * sizeof(double)); memcpy(c->x, v, sz * sizeof(double)); break;
    case VR_u: c->u = v[0]; break;
    case VR_k32: c->k32 = (float)v[0]; break;
    case VR_mode: c->mode = v[0]; break;
    case VR_flag: c->flag = v[0] != 0; break;
    case VR_time: case VR_x: case VR_der_x: case VR_y: case VR_y32:
        snprintf(msg, n, "value reference %u is not settable (time, an output or a derivative)", vr);
        return CORE_NOT_SETTABLE;
    default:
        snprintf(msg, n, "unknown value reference %u", vr);
        return CORE_UNKNOWN_VR;
    }
    return CORE_OK;
}

int core_step(LinearCore *c, LinearWork *w, double H) {
    rk4_step(derivatives, c, c->x, c->n, H);
    if (core_outputs(c, w) != CORE_OK) return CORE_EVAL_ERROR;
    c->t += H;
    return CORE_OK;
}

/* ---- Model Exchange: n states ---------------------------------------------------------------- */
RK4_ME_STATES(LinearCore, LinearWork)
