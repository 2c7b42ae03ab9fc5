/*
 * plant_core.h -- the model file of the plant FMUs (Co-Simulation and Model Exchange), independent
 * of the FMI version: the variable layout (value references), the data that makes up the FMU
 * state, checked get/set, the Co-Simulation step and the Model Exchange states, derivatives and
 * partial derivatives. fmi_instance.c drives it through the FMI state machine; fmi2_functions.c
 * and fmi3_functions.c are thin shims over fmi_instance.c.
 *
 * Value references (the internal ones; the Co-Simulation FMUs use them as they are, the Model
 * Exchange FMU has its own, translated by core_vr through PLANT_ME_VR of plant_config.h)
 *   0              time (FMI 3.0 independent variable)
 *   1              u_valve  input, V
 *   100 + i        output i of h(z, u, p) (SI), i < PLANT_NY
 *   1000 + i       plant parameter i (order of models.parameters.PLANT_PARAMETERS); tunable except
 *                  where PLANT_P_FIXED[i] (settable only before initialisation)
 *   2000 + i       start value of state i in SI (<state>_start), fixed
 *   3000, 3001     solver_rtol, solver_atol (tolerances on the scaled states), tunable
 *   4000 + i       der(<state i>) in SI (Model Exchange only)
 *   5000 + i       state i in SI (Model Exchange only: its state variables)
 */
#ifndef PNEUMO_PLANT_CORE_H
#define PNEUMO_PLANT_CORE_H

#include <math.h>
#include <stddef.h>

#include "plant_solver.h"

#define VR_TIME 0u
#define VR_U 1u
#define VR_Y0 100u
#define VR_P0 1000u
#define VR_X0 2000u
#define VR_RTOL 3000u
#define VR_ATOL 3001u
#define VR_DX0 4000u
#define VR_XS0 5000u
#define VR_NONE 0xffffffffu

#define CORE_OK 0
#define CORE_UNKNOWN_VR 1
#define CORE_EVAL_ERROR 2
#define CORE_NOT_SETTABLE 3
#define CORE_BAD_VALUE 4

#define CORE_MAGIC 0x504e4d34u /* "PNM4": bump when the layout changes */

typedef struct {
    unsigned magic;
    unsigned size;
    double t;
    double u;
    double p[PLANT_NP];
    /* changed by every write that changes a value of p (core_set): the key of the p-only terms
     * the work keeps (plant_solver.h); a restored state or a reset makes the instance forget
     * them (FI_CORE_REPLACED), since its generation may repeat one the work has seen */
    unsigned long p_gen;
    double x0[PLANT_NX];        /* SI start values */
    PlantSolverState sol;
    double y[PLANT_NY];
    unsigned y_valid;           /* bit i: y[i] is up to date */
    int initialized;            /* 0 before ExitInitializationMode */
} PlantCore;

void core_defaults(PlantCore *c);
void core_start(PlantCore *c);                 /* z <- x0 / scale, reset the solver */
int core_get(PlantCore *c, PlantSolverWork *w, unsigned vr, double *value);
/* core_get of the n scalar values of vr[] into value[]; CORE_OK, or the code of vr[*bad] (the values
 * before it written). */
int core_get_scalars(PlantCore *c, PlantSolverWork *w, const unsigned vr[], size_t n, double value[],
                     size_t *bad);
/* All outputs at once (CORE_EVAL_ERROR if one is not finite). */
int core_outputs(PlantCore *c, PlantSolverWork *w);
/* On failure msg (size n) says what is wrong and what is allowed. */
int core_set(PlantCore *c, unsigned vr, double value, char *msg, size_t n);
/* core_set with the input of the Co-Simulation FMUs inlined (a master sets it at every fine step):
 * the same checks and effects */
static inline int core_set_value(PlantCore *c, unsigned vr, double value, char *msg, size_t n) {
#if !PLANT_INTERFACE_ME   /* the ME FMU's value references are translated first (core_vr) */
    if (vr == VR_U && isfinite(value)) { c->u = value; c->y_valid = 0; return CORE_OK; }
#endif
    return core_set(c, vr, value, msg, n);
}
/* Cross-parameter constraints (p_supply > p_atm); 0 when they hold, else a message in msg. */
int core_check(const PlantCore *c, char *msg, size_t n);
int core_step(PlantCore *c, PlantSolverWork *w, double h);
int core_valid(const PlantCore *c);           /* checks magic and size (for deserialisation) */

/* The internal value reference of the FMU's value reference vr (VR_NONE: no such variable). */
unsigned core_vr(unsigned vr);

/* Model Exchange: the states in SI (x = z * scale), their nominals (the scales) and derivatives. */
void core_get_x(const PlantCore *c, double x[PLANT_NX]);
void core_set_x(PlantCore *c, const double x[PLANT_NX]);
const double *core_nominals(void);
/* Non-zero only when the generated code fails; non-finite derivatives are returned as they are
 * (an importer's error control rejects the step that produced them). */
int core_derivatives(PlantCore *c, PlantSolverWork *w, double dx[PLANT_NX]);
/* Partial derivatives in SI: row of an unknown (derivatives 0..NX-1, states NX..2NX-1, outputs
 * 2NX..2NX+NY-1) and column of a known (states 0..NX-1, the input NX) of the FMU's value
 * reference, -1 if it is none. */
#define CORE_NROW (2 * PLANT_NX + PLANT_NY)
#define CORE_NCOL (PLANT_NX + 1)
int core_row(unsigned vr);
int core_col(unsigned vr);
/* J (column-major, CORE_NROW x CORE_NCOL) at the current state, input and parameters. */
int core_jacobian(PlantCore *c, PlantSolverWork *w, double J[CORE_NROW * CORE_NCOL]);

#endif
