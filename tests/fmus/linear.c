/* Linear state-space model (FMI 3 only): arrays sized by the structural parameter n (1..8).
 *
 *   x' = A x + B (k32 u),   y = C x + D (k32 u),   y32 = (float) y,   x(0) = x0
 *
 * A is n x n (row-major), B, C, x0, x and der(x) have n elements. The XML start values are those
 * of the default n = 2. Setting n to another value (configuration mode) resets A, B, C and x0 to
 * zero (setting it back to 2 restores the XML start values); the importer then sets the arrays
 * with the new sizes. mode (Int32) and flag (Boolean) are unused parameters to exercise those types.
 * CS: doStep integrates with classical RK4, 20 substeps per communication step, u held over the step. */
#include <math.h>
#include <string.h>

#include "model.h"
#include "model_vars.h"

#define NMAX 8
#define SUBSTEPS 20

typedef struct {
    uint64_t n;
    double A[NMAX * NMAX], B[NMAX], C[NMAX], D, x0[NMAX], x[NMAX];
    double u;
    float k32;
    int32_t mode;
    bool flag;
} Data;

const size_t MODEL_DATA_SIZE = sizeof(Data);
#define DD ((Data *)c->data)

static const double A_start[] = START_A, B_start[] = START_B, C_start[] = START_C, x0_start[] = START_x0;

static void set_array_defaults(Data *d) {
    memset(d->A, 0, sizeof d->A);
    memset(d->B, 0, sizeof d->B);
    memset(d->C, 0, sizeof d->C);
    memset(d->x0, 0, sizeof d->x0);
    if (d->n == START_n) {
        memcpy(d->A, A_start, sizeof A_start);
        memcpy(d->B, B_start, sizeof B_start);
        memcpy(d->C, C_start, sizeof C_start);
        memcpy(d->x0, x0_start, sizeof x0_start);
    }
    memcpy(d->x, d->x0, sizeof d->x);
}

void model_reset(Instance *c) {
    Data *d = DD;
    d->n = START_n;
    set_array_defaults(d);
    d->D = START_D;
    d->u = START_u;
    d->k32 = (float)START_k32;
    d->mode = START_mode;
    d->flag = START_flag;
}

Status model_exit_config(Instance *c) { (void)c; return OK; }

Status model_exit_init(Instance *c) {
    Data *d = DD;
    memcpy(d->x, d->x0, sizeof d->x);
    return OK;
}

size_t model_var_size(Instance *c, const VarEntry *e) {
    size_t s = 1;
    for (int i = 0; i < e->ndims; i++) s *= (size_t)DD->n;
    return s;
}

static void derivatives(const Data *d, const double x[], double dx[]) {
    size_t n = (size_t)d->n;
    double ue = (double)d->k32 * d->u;
    for (size_t i = 0; i < n; i++) {
        double s = d->B[i] * ue;
        for (size_t j = 0; j < n; j++) s += d->A[i * n + j] * x[j];
        dx[i] = s;
    }
}

static double output(const Data *d) {
    double y = d->D * (double)d->k32 * d->u;
    for (size_t i = 0; i < (size_t)d->n; i++) y += d->C[i] * d->x[i];
    return y;
}

Status model_get(Instance *c, const VarEntry *e, void *dst) {
    Data *d = DD;
    size_t n = (size_t)d->n;
    double *x = dst;
    switch (e->vr) {
    case VR_n: *(uint64_t *)dst = d->n; break;
    case VR_A: memcpy(x, d->A, n * n * sizeof(double)); break;
    case VR_B: memcpy(x, d->B, n * sizeof(double)); break;
    case VR_C: memcpy(x, d->C, n * sizeof(double)); break;
    case VR_D: *x = d->D; break;
    case VR_x0: memcpy(x, d->x0, n * sizeof(double)); break;
    case VR_u: *x = d->u; break;
    case VR_x: memcpy(x, d->x, n * sizeof(double)); break;
    case VR_der_x: derivatives(d, d->x, x); break;
    case VR_y: *x = output(d); break;
    case VR_y32: *(float *)dst = (float)output(d); break;
    case VR_k32: *(float *)dst = d->k32; break;
    case VR_mode: *(int32_t *)dst = d->mode; break;
    case VR_flag: *(bool *)dst = d->flag; break;
    default: return Error;
    }
    return OK;
}

Status model_set(Instance *c, const VarEntry *e, const void *src) {
    Data *d = DD;
    size_t n = (size_t)d->n;
    const double *x = src;
    switch (e->vr) {
    case VR_n: {
        uint64_t m = *(const uint64_t *)src;
        if (m < 1 || m > NMAX) {
            log_error(c, "n must be in 1..%d but was %llu.", NMAX, (unsigned long long)m);
            return Error;
        }
        if (m != d->n) {
            d->n = m;
            set_array_defaults(d);
        }
        break;
    }
    case VR_A: memcpy(d->A, x, n * n * sizeof(double)); break;
    case VR_B: memcpy(d->B, x, n * sizeof(double)); break;
    case VR_C: memcpy(d->C, x, n * sizeof(double)); break;
    case VR_D: d->D = *x; break;
    case VR_x0: memcpy(d->x0, x, n * sizeof(double)); memcpy(d->x, x, n * sizeof(double)); break;
    case VR_u: d->u = *x; break;
    case VR_k32: d->k32 = *(const float *)src; break;
    case VR_mode: d->mode = *(const int32_t *)src; break;
    case VR_flag: d->flag = *(const bool *)src; break;
    default: return Error;
    }
    return OK;
}

size_t model_n_states(Instance *c) { return (size_t)DD->n; }
size_t model_n_events(Instance *c) { (void)c; return 0; }

void model_get_states(Instance *c, double x[]) { memcpy(x, DD->x, DD->n * sizeof(double)); }
void model_set_states(Instance *c, const double x[]) { memcpy(DD->x, x, DD->n * sizeof(double)); }
void model_get_derivatives(Instance *c, double dx[]) { derivatives(DD, DD->x, dx); }
void model_get_event_indicators(Instance *c, double z[]) { (void)c; (void)z; }

void model_event_update(Instance *c) {
    c->d.newDiscreteStatesNeeded = false;
    c->d.nextEventTimeDefined = false;
}

Status model_do_step(Instance *c, double t, double H) {
    (void)t;
    Data *d = DD;
    size_t n = (size_t)d->n;
    double h = H / SUBSTEPS, k1[NMAX], k2[NMAX], k3[NMAX], k4[NMAX], xt[NMAX];
    for (int s = 0; s < SUBSTEPS; s++) {
        derivatives(d, d->x, k1);
        for (size_t i = 0; i < n; i++) xt[i] = d->x[i] + 0.5 * h * k1[i];
        derivatives(d, xt, k2);
        for (size_t i = 0; i < n; i++) xt[i] = d->x[i] + 0.5 * h * k2[i];
        derivatives(d, xt, k3);
        for (size_t i = 0; i < n; i++) xt[i] = d->x[i] + h * k3[i];
        derivatives(d, xt, k4);
        for (size_t i = 0; i < n; i++) d->x[i] += h / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]);
    }
    return OK;
}
