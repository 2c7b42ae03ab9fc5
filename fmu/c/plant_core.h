/*
 * plant_core.h -- the model of the Co-Simulation FMUs, independent of the FMI version: the
 * variable layout (value references), the data that makes up the FMU state, checked get/set and
 * the step. cs_instance.c drives it through the FMI state machine; fmi2_cs.c and fmi3_cs.c are
 * thin shims over cs_instance.c.
 *
 * Value references
 *   0              time (FMI 3.0 independent variable)
 *   1              u_valve  input, V
 *   100 + i        output i of h(z, u, p) (SI), i < PLANT_NY
 *   1000 + i       plant parameter i (order of models.parameters.PLANT_PARAMETERS); tunable except
 *                  where PLANT_P_FIXED[i] (settable only before initialisation)
 *   2000 + i       start value of state i in SI (<state>_start), fixed
 *   3000, 3001     solver_rtol, solver_atol (tolerances on the scaled states), tunable
 */
#ifndef PNEUMO_PLANT_CORE_H
#define PNEUMO_PLANT_CORE_H

#include <stddef.h>

#include "plant_solver.h"

#define VR_TIME 0u
#define VR_U 1u
#define VR_Y0 100u
#define VR_P0 1000u
#define VR_X0 2000u
#define VR_RTOL 3000u
#define VR_ATOL 3001u

#define CORE_OK 0
#define CORE_UNKNOWN_VR 1
#define CORE_EVAL_ERROR 2
#define CORE_NOT_SETTABLE 3
#define CORE_BAD_VALUE 4

#define CORE_MAGIC 0x504e4d33u /* "PNM3": bump when the layout changes */

typedef struct {
    unsigned magic;
    unsigned size;
    double t;
    double u;
    double p[PLANT_NP];
    double x0[PLANT_NX];        /* SI start values */
    PlantSolverState sol;
    double y[PLANT_NY];
    unsigned y_valid;           /* bit i: y[i] is up to date */
    int initialized;            /* 0 before ExitInitializationMode */
} PlantCore;

void core_defaults(PlantCore *c);
void core_start(PlantCore *c);                 /* z <- x0 / scale, reset the solver */
int core_get(PlantCore *c, PlantSolverWork *w, unsigned vr, double *value);
/* All outputs at once (CORE_EVAL_ERROR if one is not finite). */
int core_outputs(PlantCore *c, PlantSolverWork *w);
/* On failure msg (size n) says what is wrong and what is allowed. */
int core_set(PlantCore *c, unsigned vr, double value, char *msg, size_t n);
/* Cross-parameter constraints (p_supply > p_atm); 0 when they hold, else a message in msg. */
int core_check(const PlantCore *c, char *msg, size_t n);
int core_step(PlantCore *c, PlantSolverWork *w, double h);
int core_valid(const PlantCore *c);           /* checks magic and size (for deserialisation) */

#endif
