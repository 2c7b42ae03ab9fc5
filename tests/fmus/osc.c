/* Damped oscillator without inputs (FMI 2 and 3):  pos' = vel,  vel' = -w^2 pos - 2 zeta w vel.
 * Directional derivatives (ME): exact, unless dd_bug = 1, which returns 0 for the outputs pos and vel
 * (d pos/d pos = 0: the kind of wrong answer the Reference FMUs' VanDerPol gave an importer).
 * pos and vel are outputs and states; pos has initial="exact" (start 1), vel initial="approx"
 * (start 0): both are set before initialisation, as the Reference FMUs' BouncingBall h.
 * CS: classical RK4, 20 substeps per communication step. */
#include <string.h>

#include "model.h"
#include "model_vars.h"

#define SUBSTEPS 20

typedef struct { double x[2], w, zeta, dd_bug; } Data;

const size_t MODEL_DATA_SIZE = sizeof(Data);
#define DD ((Data *)c->data)

void model_reset(Instance *c) {
    DD->x[0] = START_pos;
    DD->x[1] = START_vel;
    DD->w = START_w;
    DD->zeta = START_zeta;
    DD->dd_bug = START_dd_bug;
}

Status model_exit_config(Instance *c) { (void)c; return OK; }
Status model_exit_init(Instance *c) { (void)c; return OK; }
size_t model_var_size(Instance *c, const VarEntry *e) { (void)c; (void)e; return 1; }

static void derivatives(const Data *d, const double x[], double dx[]) {
    dx[0] = x[1];
    dx[1] = -d->w * d->w * x[0] - 2 * d->zeta * d->w * x[1];
}

Status model_get(Instance *c, const VarEntry *e, void *dst) {
    Data *d = DD;
    double *x = dst, dx[2];
    derivatives(d, d->x, dx);
    switch (e->vr) {
    case VR_pos: *x = d->x[0]; break;
    case VR_vel: *x = d->x[1]; break;
    case VR_der_pos: *x = dx[0]; break;
    case VR_der_vel: *x = dx[1]; break;
    case VR_w: *x = d->w; break;
    case VR_zeta: *x = d->zeta; break;
    case VR_dd_bug: *x = d->dd_bug; break;
    default: return Error;
    }
    return OK;
}

Status model_set(Instance *c, const VarEntry *e, const void *src) {
    Data *d = DD;
    double x = *(const double *)src;
    switch (e->vr) {
    case VR_pos: d->x[0] = x; break;
    case VR_vel: d->x[1] = x; break;
    case VR_w: d->w = x; break;
    case VR_zeta: d->zeta = x; break;
    case VR_dd_bug: d->dd_bug = x; break;
    default: return Error;
    }
    return OK;
}

size_t model_n_states(Instance *c) { (void)c; return 2; }
size_t model_n_events(Instance *c) { (void)c; return 0; }
void model_get_states(Instance *c, double x[]) { memcpy(x, DD->x, sizeof DD->x); }
void model_set_states(Instance *c, const double x[]) { memcpy(DD->x, x, sizeof DD->x); }
void model_get_derivatives(Instance *c, double dx[]) { derivatives(DD, DD->x, dx); }
void model_get_event_indicators(Instance *c, double z[]) { (void)c; (void)z; }

void model_event_update(Instance *c) {
    c->d.newDiscreteStatesNeeded = false;
    c->d.nextEventTimeDefined = false;
}

Status model_do_step(Instance *c, double t, double H) {
    (void)t;
    Data *d = DD;
    double h = H / SUBSTEPS, k1[2], k2[2], k3[2], k4[2], xt[2];
    for (int s = 0; s < SUBSTEPS; s++) {
        derivatives(d, d->x, k1);
        for (int i = 0; i < 2; i++) xt[i] = d->x[i] + 0.5 * h * k1[i];
        derivatives(d, xt, k2);
        for (int i = 0; i < 2; i++) xt[i] = d->x[i] + 0.5 * h * k2[i];
        derivatives(d, xt, k3);
        for (int i = 0; i < 2; i++) xt[i] = d->x[i] + h * k3[i];
        derivatives(d, xt, k4);
        for (int i = 0; i < 2; i++) d->x[i] += h / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]);
    }
    return OK;
}

/* d(unknown)/d(known) of the scalar variables */
static double partial(const Data *d, unsigned u, unsigned k) {
    int kp = k == VR_pos, kv = k == VR_vel;
    switch (u) {
    case VR_pos: return d->dd_bug != 0 ? 0.0 : kp;
    case VR_vel: return d->dd_bug != 0 ? 0.0 : kv;
    case VR_der_pos: return kv;
    case VR_der_vel: return kp ? -d->w * d->w : kv ? -2 * d->zeta * d->w : 0.0;
    default: return 0.0;
    }
}

Status model_directional(Instance *c, const unsigned unknowns[], size_t nU, const unsigned knowns[], size_t nK,
                         const double seed[], double sens[]) {
    for (size_t i = 0; i < nU; i++) {
        sens[i] = 0;
        for (size_t j = 0; j < nK; j++) sens[i] += partial(DD, unknowns[i], knowns[j]) * seed[j];
    }
    return OK;
}
