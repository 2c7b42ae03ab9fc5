/*
 * static_fmi_model.h -- shipped as fmi_model.h in the static test FMU's build (tests/c_fmus.py):
 * the model file the project's framework fmu/c/fmi_instance.c drives is static.c, a plant without
 * states, one binary for Co-Simulation and Model Exchange.
 */
#ifndef STATIC_FMI_MODEL_H
#define STATIC_FMI_MODEL_H

#include <stddef.h>

#include "model_vars.h"

#define CORE_OK 0
#define CORE_UNKNOWN_VR 1
#define CORE_EVAL_ERROR 2
#define CORE_NOT_SETTABLE 3

typedef struct {
    unsigned magic;
    double t;
    int initialized;                   /* 0 before ExitInitializationMode */
    double u, ud, k, c;
} StaticCore;

typedef struct { int unused; } StaticWork;

void core_defaults(StaticCore *c);
void core_start(StaticCore *c);
int core_get(StaticCore *c, StaticWork *w, unsigned vr, double *value);
int core_outputs(StaticCore *c, StaticWork *w);
int core_set(StaticCore *c, unsigned vr, double value, char *msg, size_t n);
int core_check(const StaticCore *c, char *msg, size_t n);
int core_step(StaticCore *c, StaticWork *w, double h);
int core_valid(const StaticCore *c);
/* Model Exchange without states; partial derivatives: rows y, yd; columns u, ud */
void core_get_x(const StaticCore *c, double x[]);
void core_set_x(StaticCore *c, const double x[]);
const double *core_nominals(void);
int core_derivatives(StaticCore *c, StaticWork *w, double dx[]);
#define CORE_NROW 2
#define CORE_NCOL 2
int core_row(unsigned vr);
int core_col(unsigned vr);
int core_jacobian(StaticCore *c, StaticWork *w, double J[CORE_NROW * CORE_NCOL]);

typedef StaticCore FiCore;
typedef StaticWork FiWork;
#define FI_GUID MODEL_GUID
#define FI_DEFAULT_NAME "static"
#define FI_BOTH_INTERFACES 1
#define FI_INTERFACE_ME 0
#define FI_HAS_ME 1
#define FI_NX 0
#define FI_DISCRETE_INPUT(vr) ((vr) == VR_ud)
#define FI_HAS_TOLERANCE 0         /* no states: SetupExperiment's tolerance does not apply */
#define FI_TOL_MIN 0.0
#define FI_TOL_MAX 0.0
#define FI_SET_RTOL(core, tol) ((void)(core), (void)(tol))
#define FI_INIT_FAILED "the outputs are not finite: check k, c and the inputs"
#define FI_STEP_OK CORE_OK
#define FI_STEP_FAILED "the step failed"
#define FI_FAIL_DT(work) ((void)(work), 0.0)
#define FI_STEP_ERROR_TEXT(rc) ((void)(rc), "the outputs are not finite")

#endif
