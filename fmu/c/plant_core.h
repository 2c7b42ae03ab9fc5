/*
 * plant_core.h -- FMI-version independent part of the Co-Simulation FMUs: the variable layout
 * (value references), the instance data that makes up the FMU state, get/set and the step.
 *
 * Value references
 *   0              time (FMI 3.0 independent variable)
 *   1              u_valve  input, V
 *   100 + i        output i of h(z, u, p) (SI), i < PLANT_NY
 *   1000 + i       physical parameter i (order of models.parameters.PAPER_PARAMETERS), tunable
 *   2000 + i       start value of state i in SI (<state>_start), fixed
 *   3000, 3001     solver_rtol, solver_atol (tolerances on the scaled states), tunable
 */
#ifndef PNEUMO_PLANT_CORE_H
#define PNEUMO_PLANT_CORE_H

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

#define CORE_MAGIC 0x504e4d31u /* "PNM1" */

typedef struct {
    unsigned magic;
    unsigned size;
    double t;
    double u;
    double p[PLANT_NP];
    double x0[PLANT_NX];        /* SI start values */
    PlantSolverState sol;
    double y[PLANT_NY];
    int y_valid;
    int initialized;            /* 0 before ExitInitializationMode */
} PlantCore;

void core_defaults(PlantCore *c);
void core_start(PlantCore *c);                 /* z <- x0 / scale, reset the solver */
int core_get(PlantCore *c, PlantSolverWork *w, unsigned vr, double *value);
int core_set(PlantCore *c, unsigned vr, double value);
int core_step(PlantCore *c, PlantSolverWork *w, double h);
int core_valid(const PlantCore *c);           /* checks magic and size (for deserialisation) */

#endif
