/* plant_core.c -- see plant_core.h */
#include <math.h>
#include <string.h>

#include "plant_core.h"

void core_defaults(PlantCore *c) {
    memset(c, 0, sizeof(*c));
    c->magic = CORE_MAGIC;
    c->size = (unsigned)sizeof(PlantCore);
    c->u = PLANT_U_DEFAULT;
    memcpy(c->p, PLANT_P_DEFAULT, sizeof(c->p));
    memcpy(c->x0, PLANT_X0_DEFAULT, sizeof(c->x0));
    c->sol.rtol = PLANT_RTOL_DEFAULT;
    c->sol.atol = PLANT_ATOL_DEFAULT;
    c->sol.max_steps = PLANT_MAX_STEPS_DEFAULT;
    core_start(c);
}

void core_start(PlantCore *c) {
    double z0[PLANT_NX];
    int i;
    for (i = 0; i < PLANT_NX; ++i) z0[i] = c->x0[i] / PLANT_SCALE[i];
    plant_solver_init(&c->sol, z0);
    c->y_valid = 0;
}

int core_valid(const PlantCore *c) {
    return c->magic == CORE_MAGIC && c->size == (unsigned)sizeof(PlantCore);
}

int core_get(PlantCore *c, PlantSolverWork *w, unsigned vr, double *value) {
    if (vr == VR_TIME) { *value = c->t; return CORE_OK; }
    if (vr == VR_U) { *value = c->u; return CORE_OK; }
    if (vr >= VR_Y0 && vr < VR_Y0 + PLANT_NY) {
        if (!c->y_valid) {
            if (plant_outputs(w, c->sol.z, c->u, c->p, c->y)) return CORE_EVAL_ERROR;
            c->y_valid = 1;
        }
        *value = c->y[vr - VR_Y0];
        return CORE_OK;
    }
    if (vr >= VR_P0 && vr < VR_P0 + PLANT_NP) { *value = c->p[vr - VR_P0]; return CORE_OK; }
    if (vr >= VR_X0 && vr < VR_X0 + PLANT_NX) { *value = c->x0[vr - VR_X0]; return CORE_OK; }
    if (vr == VR_RTOL) { *value = c->sol.rtol; return CORE_OK; }
    if (vr == VR_ATOL) { *value = c->sol.atol; return CORE_OK; }
    return CORE_UNKNOWN_VR;
}

int core_set(PlantCore *c, unsigned vr, double value) {
    if (vr == VR_U) {
        if (!isfinite(value)) return CORE_BAD_VALUE;
        c->u = value; c->y_valid = 0; return CORE_OK;
    }
    if (vr >= VR_P0 && vr < VR_P0 + PLANT_NP) {
        if (!isfinite(value)) return CORE_BAD_VALUE;
        c->p[vr - VR_P0] = value; c->y_valid = 0; return CORE_OK;
    }
    if (vr >= VR_X0 && vr < VR_X0 + PLANT_NX) {
        if (c->initialized) return CORE_NOT_SETTABLE;
        if (!isfinite(value)) return CORE_BAD_VALUE;
        c->x0[vr - VR_X0] = value;
        core_start(c);
        return CORE_OK;
    }
    if (vr == VR_RTOL || vr == VR_ATOL) {
        if (!(value > 0.0 && value < 1.0)) return CORE_BAD_VALUE;
        if (vr == VR_RTOL) c->sol.rtol = value; else c->sol.atol = value;
        return CORE_OK;
    }
    if (vr == VR_TIME || (vr >= VR_Y0 && vr < VR_Y0 + PLANT_NY)) return CORE_NOT_SETTABLE;
    return CORE_UNKNOWN_VR;
}

int core_step(PlantCore *c, PlantSolverWork *w, double h) {
    int rc = plant_integrate(&c->sol, w, c->u, c->p, h);
    c->y_valid = 0;
    if (rc == PLANT_OK) c->t += h;
    return rc;
}
