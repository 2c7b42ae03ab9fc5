/* State-space model with array inputs and outputs sized by three structural parameters (FMI 3 only),
 * after the StateSpace model of the Modelica Reference FMUs, on the project's FMI framework
 * (ss_fmi_model.h):
 *
 *   x' = A x + B u,   y = C x + D u,   A: n x n, B: n x m, C: r x n, D: r x m (row-major)
 *
 * x is a local state with initial="exact" (settable before initialisation). The XML start values
 * are those of the default sizes (n = m = r = 2); a change of a size resets A, B, C, D, x and u to
 * zero, and the importer sets them with the new sizes.
 * t_fatal: doStep returns fmi3Fatal for a step that would end after t_fatal (the FMU then aborts the
 * process on any further call, as FMI forbids them: ss_on_call); t_error: fmi3Error likewise (the
 * FMU then refuses fmi3Terminate, which FMI does not allow after it).
 * CS: classical RK4 (rk4.h), 20 substeps per communication step, u held over the step. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi_instance.h"
#include "rk4.h"

#define SS_MAGIC 0x53533030u /* "SS00" */

static const double A_start[] = START_A, B_start[] = START_B, C_start[] = START_C, D_start[] = START_D,
                    x_start[] = START_x, u_start[] = START_u;

void ss_on_call(const void *instance) {
    const FmiInstance *in = (const FmiInstance *)instance;
    if (in && in->core.fatal) {
        fprintf(stderr, "test FMU %s: a function was called after fmiFatal; aborting\n", in->name);
        abort();
    }
}

static void set_array_defaults(SsCore *c) {
    memset(c->A, 0, sizeof c->A);
    memset(c->B, 0, sizeof c->B);
    memset(c->C, 0, sizeof c->C);
    memset(c->D, 0, sizeof c->D);
    memset(c->x, 0, sizeof c->x);
    memset(c->u, 0, sizeof c->u);
    if (c->n == START_n && c->m == START_m && c->r == START_r) {
        memcpy(c->A, A_start, sizeof A_start);
        memcpy(c->B, B_start, sizeof B_start);
        memcpy(c->C, C_start, sizeof C_start);
        memcpy(c->D, D_start, sizeof D_start);
        memcpy(c->x, x_start, sizeof x_start);
        memcpy(c->u, u_start, sizeof u_start);
    }
}

void core_defaults(SsCore *c) {
    memset(c, 0, sizeof *c);
    c->magic = SS_MAGIC;
    c->n = START_n;
    c->m = START_m;
    c->r = START_r;
    set_array_defaults(c);
    c->t_fatal = START_t_fatal;
    c->t_error = START_t_error;
}

void core_start(SsCore *c) { (void)c; }
int core_check(const SsCore *c, char *msg, size_t n) { (void)c; (void)msg; (void)n; return 0; }
int core_valid(const SsCore *c) { return c->magic == SS_MAGIC; }

size_t ss_size(const SsCore *c, unsigned vr) {
    switch (vr) {
    case VR_A: return c->n * c->n;
    case VR_B: return c->n * c->m;
    case VR_C: return c->r * c->n;
    case VR_D: return c->r * c->m;
    case VR_x: case VR_der_x: return c->n;
    case VR_u: return c->m;
    case VR_y: return c->r;
    default: return 1;
    }
}

static void derivatives(const void *model, const double x[], double dx[]) {
    const SsCore *c = (const SsCore *)model;
    size_t i, j, n = c->n, m = c->m;
    for (i = 0; i < n; i++) {
        double s = 0;
        for (j = 0; j < n; j++) s += c->A[i * n + j] * x[j];
        for (j = 0; j < m; j++) s += c->B[i * m + j] * c->u[j];
        dx[i] = s;
    }
}

static void outputs(const SsCore *c, double y[]) {
    size_t i, j, n = c->n, m = c->m;
    for (i = 0; i < c->r; i++) {
        double s = 0;
        for (j = 0; j < n; j++) s += c->C[i * n + j] * c->x[j];
        for (j = 0; j < m; j++) s += c->D[i * m + j] * c->u[j];
        y[i] = s;
    }
}

int core_get(SsCore *c, SsWork *w, unsigned vr, double *value) {
    size_t sz = ss_size(c, vr) * sizeof(double);
    (void)w;
    switch (vr) {
    case VR_time: *value = c->t; break;
    case VR_n: *value = (double)c->n; break;
    case VR_m: *value = (double)c->m; break;
    case VR_r: *value = (double)c->r; break;
    case VR_A: memcpy(value, c->A, sz); break;
    case VR_B: memcpy(value, c->B, sz); break;
    case VR_C: memcpy(value, c->C, sz); break;
    case VR_D: memcpy(value, c->D, sz); break;
    case VR_x: memcpy(value, c->x, sz); break;
    case VR_u: memcpy(value, c->u, sz); break;
    case VR_der_x: derivatives(c, c->x, value); break;
    case VR_y: outputs(c, value); break;
    case VR_t_fatal: *value = c->t_fatal; break;
    case VR_t_error: *value = c->t_error; break;
    default: return CORE_UNKNOWN_VR;
    }
    return CORE_OK;
}

int core_outputs(SsCore *c, SsWork *w) {
    double y[SS_NMAX];
    size_t i;
    (void)w;
    outputs(c, y);
    for (i = 0; i < c->r; i++)
        if (!isfinite(y[i])) return CORE_EVAL_ERROR;
    return CORE_OK;
}

static int set_size(SsCore *c, size_t *dst, double v, const char *name, char *msg, size_t n) {
    if (!(v >= 1 && v <= SS_NMAX)) {
        snprintf(msg, n, "%s must be in 1..%d but was %g", name, SS_NMAX, v);
        return CORE_BAD_VALUE;
    }
    if ((size_t)v != *dst) {
        *dst = (size_t)v;
        set_array_defaults(c);
    }
    return CORE_OK;
}

int ss_set(SsCore *c, unsigned vr, const double v[], char *msg, size_t n) {
    size_t k, sz = ss_size(c, vr) * sizeof(double);
    for (k = 0; k < ss_size(c, vr); k++)
        if (!isfinite(v[k])) {
            snprintf(msg, n, "value %lu of value reference %u is not finite", (unsigned long)k, vr);
            return CORE_BAD_VALUE;
        }
    if (c->initialized && vr == VR_x) {
        snprintf(msg, n, "value reference %u (x, initial=\"exact\") is set before ExitInitializationMode", vr);
        return CORE_NOT_SETTABLE;
    }
    switch (vr) {
    case VR_n: return set_size(c, &c->n, v[0], "n", msg, n);
    case VR_m: return set_size(c, &c->m, v[0], "m", msg, n);
    case VR_r: return set_size(c, &c->r, v[0], "r", msg, n);
    case VR_A: memcpy(c->A, v, sz); break;
    case VR_B: memcpy(c->B, v, sz); break;
    case VR_C: memcpy(c->C, v, sz); break;
    case VR_D: memcpy(c->D, v, sz); break;
    case VR_x: memcpy(c->x, v, sz); break;
    case VR_u: memcpy(c->u, v, sz); break;
    case VR_t_fatal: c->t_fatal = v[0]; break;
    case VR_t_error: c->t_error = v[0]; break;
    case VR_time: case VR_y: case VR_der_x:
        snprintf(msg, n, "value reference %u is not settable (time, an output or a derivative)", vr);
        return CORE_NOT_SETTABLE;
    default:
        snprintf(msg, n, "unknown value reference %u", vr);
        return CORE_UNKNOWN_VR;
    }
    return CORE_OK;
}

int core_step(SsCore *c, SsWork *w, double H) {
    if (c->t + H > c->t_fatal * (1 + 1e-12)) {
        snprintf(w->msg, sizeof w->msg, "doStep from t = %g s: the model fails irrecoverably after t_fatal = %g s",
                 c->t, c->t_fatal);
        c->fatal = 1;
        return SS_FATAL;
    }
    if (c->t + H > c->t_error * (1 + 1e-12)) {
        snprintf(w->msg, sizeof w->msg, "doStep from t = %g s: the model fails after t_error = %g s", c->t,
                 c->t_error);
        return SS_ERROR;
    }
    rk4_step(derivatives, c, c->x, c->n, H);
    c->t += H;
    return CORE_OK;
}

/* ---- Model Exchange: n states ---------------------------------------------------------------- */
RK4_ME_STATES(SsCore, SsWork)
