/* The arm3 plant (equations and variables: arm3_plant.h) on the test FMUs' framework, ME and CS,
 * FMI 2 and 3. CS: doStep uses the exact solution for u held over the step. */
#include "model.h"
#include "model_vars.h"
#include "arm3_plant.h"

typedef Arm3 Data;

const size_t MODEL_DATA_SIZE = sizeof(Data);
#define D ((Data *)c->data)

void model_reset(Instance *c) { arm3_reset(D); }

Status model_exit_config(Instance *c) { (void)c; return OK; }

Status model_exit_init(Instance *c) {
    char msg[200];
    if (arm3_check(D, msg, sizeof msg)) {
        log_error(c, "%s", msg);
        return Error;
    }
    arm3_start(D);
    return OK;
}

size_t model_var_size(Instance *c, const VarEntry *e) { (void)c; (void)e; return 1; }

Status model_get(Instance *c, const VarEntry *e, void *dst) {
    return arm3_get(D, e->vr, (double *)dst) == ARM3_OK ? OK : Error;
}

Status model_set(Instance *c, const VarEntry *e, const void *src) {
    char msg[200];
    int rc = arm3_set(D, e->vr, *(const double *)src, msg, sizeof msg);
    if (rc == ARM3_BAD_VALUE) log_error(c, "%s", msg);
    return rc == ARM3_OK ? OK : Error;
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

void model_get_derivatives(Instance *c, double dx[]) { arm3_derivatives(D, dx); }

void model_get_event_indicators(Instance *c, double z[]) { (void)c; (void)z; }

void model_event_update(Instance *c) {
    c->d.newDiscreteStatesNeeded = false;
    c->d.nextEventTimeDefined = false;
}

Status model_do_step(Instance *c, double t, double dt) {
    (void)t;
    arm3_step(D, dt);
    return OK;
}
