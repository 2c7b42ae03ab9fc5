/* Static plant without states (FMI 2 and 3): direct feedthrough y = k u + c, and a discrete input
 * ud copied to the discrete output yd (FMI: a discrete input may not be set in continuous-time mode;
 * this FMU refuses it there). */
#include "model.h"
#include "model_vars.h"

typedef struct { double u, ud, k, c; } Data;

const size_t MODEL_DATA_SIZE = sizeof(Data);
#define DD ((Data *)c->data)

void model_reset(Instance *c) {
    DD->u = START_u;
    DD->ud = START_ud;
    DD->k = START_k;
    DD->c = START_c;
}

Status model_exit_config(Instance *c) { (void)c; return OK; }
Status model_exit_init(Instance *c) { (void)c; return OK; }
size_t model_var_size(Instance *c, const VarEntry *e) { (void)c; (void)e; return 1; }

Status model_get(Instance *c, const VarEntry *e, void *dst) {
    Data *d = DD;
    double *x = dst;
    switch (e->vr) {
    case VR_u: *x = d->u; break;
    case VR_ud: *x = d->ud; break;
    case VR_k: *x = d->k; break;
    case VR_c: *x = d->c; break;
    case VR_y: *x = d->k * d->u + d->c; break;
    case VR_yd: *x = d->ud; break;
    default: return Error;
    }
    return OK;
}

Status model_set(Instance *c, const VarEntry *e, const void *src) {
    Data *d = DD;
    double x = *(const double *)src;
    switch (e->vr) {
    case VR_u: d->u = x; break;
    case VR_ud: d->ud = x; break;
    case VR_k: d->k = x; break;
    case VR_c: d->c = x; break;
    default: return Error;
    }
    return OK;
}

size_t model_n_states(Instance *c) { (void)c; return 0; }
size_t model_n_events(Instance *c) { (void)c; return 0; }
void model_get_states(Instance *c, double x[]) { (void)c; (void)x; }
void model_set_states(Instance *c, const double x[]) { (void)c; (void)x; }
void model_get_derivatives(Instance *c, double dx[]) { (void)c; (void)dx; }
void model_get_event_indicators(Instance *c, double z[]) { (void)c; (void)z; }

void model_event_update(Instance *c) {
    c->d.newDiscreteStatesNeeded = false;
    c->d.nextEventTimeDefined = false;
}

Status model_do_step(Instance *c, double t, double H) { (void)c; (void)t; (void)H; return OK; }
