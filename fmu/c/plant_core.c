/* plant_core.c -- see plant_core.h */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "plant_core.h"
#include "plant_model.h"

/* plant_model.c (fmu/build.py): plant_y<i> computes output i alone */
typedef int (*plant_y_fn)(const double **, double **, long long *, double *, int);
extern const plant_y_fn plant_y_table[PLANT_NY];

#define Y_ALL ((1u << PLANT_NY) - 1u)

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

int core_outputs(PlantCore *c, PlantSolverWork *w) {
    if (plant_outputs(w, c->sol.z, c->u, c->p, c->y)) { c->y_valid = 0; return CORE_EVAL_ERROR; }
    c->y_valid = Y_ALL;
    return CORE_OK;
}

int core_valid(const PlantCore *c) {
    return c->magic == CORE_MAGIC && c->size == (unsigned)sizeof(PlantCore);
}

int core_get(PlantCore *c, PlantSolverWork *w, unsigned vr, double *value) {
    if (vr == VR_TIME) { *value = c->t; return CORE_OK; }
    if (vr == VR_U) { *value = c->u; return CORE_OK; }
    if (vr >= VR_Y0 && vr < VR_Y0 + PLANT_NY) {
        /* outputs are evaluated one by one, when read, and kept until the state, the input or a
         * parameter changes: a master that reads two outputs pays for those two */
        unsigned i = vr - VR_Y0;
        if (!(c->y_valid & (1u << i))) {
            w->arg[0] = c->sol.z; w->arg[1] = &c->u; w->arg[2] = c->p;
            w->res[0] = &c->y[i];
            if (plant_y_table[i](w->arg, w->res, w->iw, w->w, 0) || !isfinite(c->y[i])) return CORE_EVAL_ERROR;
            c->y_valid |= 1u << i;
        }
        *value = c->y[i];
        return CORE_OK;
    }
    if (vr >= VR_P0 && vr < VR_P0 + PLANT_NP) { *value = c->p[vr - VR_P0]; return CORE_OK; }
    if (vr >= VR_X0 && vr < VR_X0 + PLANT_NX) { *value = c->x0[vr - VR_X0]; return CORE_OK; }
    if (vr == VR_RTOL) { *value = c->sol.rtol; return CORE_OK; }
    if (vr == VR_ATOL) { *value = c->sol.atol; return CORE_OK; }
    return CORE_UNKNOWN_VR;
}

/* The declared [min, max] of modelDescription.xml (strict bounds already moved inside). */
static int in_range(double v, double lo, double hi) { return isfinite(v) && v >= lo && v <= hi; }

int core_check(const PlantCore *c, char *msg, size_t n) {
    if (!(c->p[PLANT_I_P_SUPPLY] > c->p[PLANT_I_P_ATM])) {
        snprintf(msg, n, "p_supply = %g Pa must be above p_atm = %g Pa", c->p[PLANT_I_P_SUPPLY],
                 c->p[PLANT_I_P_ATM]);
        return 1;
    }
    return 0;
}

int core_set(PlantCore *c, unsigned vr, double value, char *msg, size_t n) {
    if (vr == VR_U) {
        if (!isfinite(value)) {
            snprintf(msg, n, "input u_valve = %g V: must be a finite number", value);
            return CORE_BAD_VALUE;
        }
        c->u = value; c->y_valid = 0; return CORE_OK;
    }
    if (vr >= VR_P0 && vr < VR_P0 + PLANT_NP) {
        unsigned i = vr - VR_P0;
        if (PLANT_P_FIXED[i] && c->initialized) {
            snprintf(msg, n, "parameter %s is fixed (it places the cylinder); set it before "
                     "ExitInitializationMode or Reset the FMU", PLANT_P_NAME[i]);
            return CORE_NOT_SETTABLE;
        }
        if (!in_range(value, PLANT_P_MIN[i], PLANT_P_MAX[i])) {
            snprintf(msg, n, "parameter %s = %g %s is outside its declared range [%.17g, %.17g]",
                     PLANT_P_NAME[i], value, PLANT_P_UNIT[i], PLANT_P_MIN[i], PLANT_P_MAX[i]);
            return CORE_BAD_VALUE;
        }
        if (c->initialized) {   /* after initialisation every change must leave a valid set */
            double old = c->p[i];
            c->p[i] = value;
            if (core_check(c, msg, n)) { c->p[i] = old; return CORE_BAD_VALUE; }
        }
        if (c->p[i] != value) plant_solver_invalidate(&c->sol);   /* the kept df/dz is stale */
        c->p[i] = value; c->y_valid = 0; return CORE_OK;
    }
    if (vr >= VR_X0 && vr < VR_X0 + PLANT_NX) {
        unsigned i = vr - VR_X0;
        if (c->initialized) {
            snprintf(msg, n, "start value %s_start is fixed: set it before ExitInitializationMode "
                     "or Reset the FMU", PLANT_X_NAME[i]);
            return CORE_NOT_SETTABLE;
        }
        if (!in_range(value, PLANT_X0_MIN[i], PLANT_X0_MAX[i])) {
            snprintf(msg, n, "start value %s_start = %g is outside its declared range [%.17g, %.17g]",
                     PLANT_X_NAME[i], value, PLANT_X0_MIN[i], PLANT_X0_MAX[i]);
            return CORE_BAD_VALUE;
        }
        c->x0[i] = value;
        core_start(c);
        return CORE_OK;
    }
    if (vr == VR_RTOL || vr == VR_ATOL) {
        if (!(value >= PLANT_TOL_MIN && value <= PLANT_TOL_MAX)) {
            snprintf(msg, n, "%s = %g is outside its declared range [%g, %g]",
                     vr == VR_RTOL ? "solver_rtol" : "solver_atol", value, PLANT_TOL_MIN, PLANT_TOL_MAX);
            return CORE_BAD_VALUE;
        }
        if (vr == VR_RTOL) c->sol.rtol = value; else c->sol.atol = value;
        return CORE_OK;
    }
    if (vr == VR_TIME || (vr >= VR_Y0 && vr < VR_Y0 + PLANT_NY)) {
        snprintf(msg, n, "value reference %u is %s and cannot be set", vr,
                 vr == VR_TIME ? "the time" : "an output");
        return CORE_NOT_SETTABLE;
    }
    snprintf(msg, n, "unknown value reference %u", vr);
    return CORE_UNKNOWN_VR;
}

int core_step(PlantCore *c, PlantSolverWork *w, double h) {
    int rc = plant_integrate(&c->sol, w, c->u, c->p, h);
    c->y_valid = 0;
    if (rc == PLANT_OK) c->t += h;
    return rc;
}
