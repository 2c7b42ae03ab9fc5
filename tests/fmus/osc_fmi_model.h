/*
 * osc_fmi_model.h -- shipped as fmi_model.h in the osc test FMU's build (tests/c_fmus.py): the
 * model file the project's framework fmu/c/fmi_instance.c drives is osc.c, the damped oscillator,
 * one binary for Co-Simulation and Model Exchange.
 */
#ifndef OSC_FMI_MODEL_H
#define OSC_FMI_MODEL_H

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
    double x[2];                       /* pos, vel */
    double w, zeta, dd_bug;
} OscCore;

typedef struct { int unused; } OscWork;

void core_defaults(OscCore *c);
void core_start(OscCore *c);
int core_get(OscCore *c, OscWork *w, unsigned vr, double *value);
int core_outputs(OscCore *c, OscWork *w);
int core_set(OscCore *c, unsigned vr, double value, char *msg, size_t n);
int core_check(const OscCore *c, char *msg, size_t n);
int core_step(OscCore *c, OscWork *w, double h);
int core_valid(const OscCore *c);
/* Model Exchange: states pos, vel; partial derivatives: rows der(pos), der(vel), pos, vel; columns pos, vel */
void core_get_x(const OscCore *c, double x[2]);
void core_set_x(OscCore *c, const double x[2]);
const double *core_nominals(void);
int core_derivatives(OscCore *c, OscWork *w, double dx[2]);
#define CORE_NROW 4
#define CORE_NCOL 2
int core_row(unsigned vr);
int core_col(unsigned vr);
int core_jacobian(OscCore *c, OscWork *w, double J[CORE_NROW * CORE_NCOL]);

typedef OscCore FiCore;
typedef OscWork FiWork;
#define FI_GUID MODEL_GUID
#define FI_DEFAULT_NAME "osc"
#define FI_BOTH_INTERFACES 1
#define FI_INTERFACE_ME 0
#define FI_HAS_ME 1
#define FI_NX 2
#define FI_APPROX(vr) ((vr) == VR_vel)
#define FI_HAS_TOLERANCE 0         /* fixed RK4 substeps: SetupExperiment's tolerance does not apply */
#define FI_TOL_MIN 0.0
#define FI_TOL_MAX 0.0
#define FI_SET_RTOL(core, tol) ((void)(core), (void)(tol))
#define FI_INIT_FAILED "the states are not finite: check pos, vel, w and zeta"
#define FI_STEP_OK CORE_OK
#define FI_STEP_FAILED "the step failed"
#define FI_FAIL_DT(work) ((void)(work), 0.0)
#define FI_STEP_ERROR_TEXT(rc) ((void)(rc), "the states are not finite")

#endif
