/* State-space model with array inputs and outputs sized by three structural parameters (FMI 3 only),
 * after the StateSpace model of the Modelica Reference FMUs:
 *
 *   x' = A x + B u,   y = C x + D u,   A: n x n, B: n x m, C: r x n, D: r x m (row-major)
 *
 * x is a local state with initial="exact" (settable before initialisation). The XML start values
 * are those of the default sizes (n = m = r = 2); a change of a size resets A, B, C, D, x and u to
 * zero, and the importer sets them with the new sizes.
 * t_fatal: doStep returns fmi3Fatal for a step that would end after t_fatal (the framework then
 * aborts the process on any further call, as FMI forbids them); t_error: fmi3Error likewise (the
 * framework then logs an error if fmi3Terminate is called, which FMI does not allow after it).
 * CS: classical RK4, 20 substeps per communication step, u held over the step. */
#include <math.h>
#include <string.h>

#include "model.h"
#include "model_vars.h"

#define NMAX 8
#define SUBSTEPS 20

typedef struct {
    uint64_t n, m, r;
    double A[NMAX * NMAX], B[NMAX * NMAX], C[NMAX * NMAX], D[NMAX * NMAX], x[NMAX], u[NMAX];
    double t_fatal, t_error;
} Data;

const size_t MODEL_DATA_SIZE = sizeof(Data);
#define DD ((Data *)c->data)

static const double A_start[] = START_A, B_start[] = START_B, C_start[] = START_C, D_start[] = START_D,
                    x_start[] = START_x, u_start[] = START_u;

static void set_array_defaults(Data *d) {
    memset(d->A, 0, sizeof d->A);
    memset(d->B, 0, sizeof d->B);
    memset(d->C, 0, sizeof d->C);
    memset(d->D, 0, sizeof d->D);
    memset(d->x, 0, sizeof d->x);
    memset(d->u, 0, sizeof d->u);
    if (d->n == START_n && d->m == START_m && d->r == START_r) {
        memcpy(d->A, A_start, sizeof A_start);
        memcpy(d->B, B_start, sizeof B_start);
        memcpy(d->C, C_start, sizeof C_start);
        memcpy(d->D, D_start, sizeof D_start);
        memcpy(d->x, x_start, sizeof x_start);
        memcpy(d->u, u_start, sizeof u_start);
    }
}

void model_reset(Instance *c) {
    Data *d = DD;
    d->n = START_n;
    d->m = START_m;
    d->r = START_r;
    set_array_defaults(d);
    d->t_fatal = START_t_fatal;
    d->t_error = START_t_error;
}

Status model_exit_config(Instance *c) { (void)c; return OK; }
Status model_exit_init(Instance *c) { (void)c; return OK; }

size_t model_var_size(Instance *c, const VarEntry *e) {
    Data *d = DD;
    switch (e->vr) {
    case VR_A: return d->n * d->n;
    case VR_B: return d->n * d->m;
    case VR_C: return d->r * d->n;
    case VR_D: return d->r * d->m;
    case VR_x: case VR_der_x: return d->n;
    case VR_u: return d->m;
    case VR_y: return d->r;
    default: return 1;
    }
}

static void derivatives(const Data *d, const double x[], double dx[]) {
    size_t n = d->n, m = d->m;
    for (size_t i = 0; i < n; i++) {
        double s = 0;
        for (size_t j = 0; j < n; j++) s += d->A[i * n + j] * x[j];
        for (size_t j = 0; j < m; j++) s += d->B[i * m + j] * d->u[j];
        dx[i] = s;
    }
}

static void outputs(const Data *d, double y[]) {
    size_t n = d->n, m = d->m, r = d->r;
    for (size_t i = 0; i < r; i++) {
        double s = 0;
        for (size_t j = 0; j < n; j++) s += d->C[i * n + j] * d->x[j];
        for (size_t j = 0; j < m; j++) s += d->D[i * m + j] * d->u[j];
        y[i] = s;
    }
}

static Status set_size(Instance *c, uint64_t *dst, uint64_t v, const char *name) {
    if (v < 1 || v > NMAX) {
        log_error(c, "%s must be in 1..%d but was %llu.", name, NMAX, (unsigned long long)v);
        return Error;
    }
    if (v != *dst) {
        *dst = v;
        set_array_defaults(DD);
    }
    return OK;
}

Status model_get(Instance *c, const VarEntry *e, void *dst) {
    Data *d = DD;
    double *x = dst;
    size_t sz = model_var_size(c, e) * sizeof(double);
    switch (e->vr) {
    case VR_n: *(uint64_t *)dst = d->n; break;
    case VR_m: *(uint64_t *)dst = d->m; break;
    case VR_r: *(uint64_t *)dst = d->r; break;
    case VR_A: memcpy(x, d->A, sz); break;
    case VR_B: memcpy(x, d->B, sz); break;
    case VR_C: memcpy(x, d->C, sz); break;
    case VR_D: memcpy(x, d->D, sz); break;
    case VR_x: memcpy(x, d->x, sz); break;
    case VR_u: memcpy(x, d->u, sz); break;
    case VR_der_x: derivatives(d, d->x, x); break;
    case VR_y: outputs(d, x); break;
    case VR_t_fatal: *x = d->t_fatal; break;
    case VR_t_error: *x = d->t_error; break;
    default: return Error;
    }
    return OK;
}

Status model_set(Instance *c, const VarEntry *e, const void *src) {
    Data *d = DD;
    const double *x = src;
    size_t sz = model_var_size(c, e) * sizeof(double);
    switch (e->vr) {
    case VR_n: return set_size(c, &d->n, *(const uint64_t *)src, "n");
    case VR_m: return set_size(c, &d->m, *(const uint64_t *)src, "m");
    case VR_r: return set_size(c, &d->r, *(const uint64_t *)src, "r");
    case VR_A: memcpy(d->A, x, sz); break;
    case VR_B: memcpy(d->B, x, sz); break;
    case VR_C: memcpy(d->C, x, sz); break;
    case VR_D: memcpy(d->D, x, sz); break;
    case VR_x: memcpy(d->x, x, sz); break;
    case VR_u: memcpy(d->u, x, sz); break;
    case VR_t_fatal: d->t_fatal = *x; break;
    case VR_t_error: d->t_error = *x; break;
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
    Data *d = DD;
    if (t + H > d->t_fatal * (1 + 1e-12)) {
        log_error(c, "doStep from t = %g s: the model fails irrecoverably after t_fatal = %g s.", t, d->t_fatal);
        return Fatal;
    }
    if (t + H > d->t_error * (1 + 1e-12)) {
        log_error(c, "doStep from t = %g s: the model fails after t_error = %g s.", t, d->t_error);
        return Error;
    }
    size_t n = d->n;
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
