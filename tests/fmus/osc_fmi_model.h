/*
 * osc_fmi_model.h -- shipped as fmi_model.h in the osc test FMU's build (tests/c_fmus.py): the
 * model file the project's framework fmu/c/fmi_instance.c drives is osc.c, the damped oscillator,
 * one binary for Co-Simulation and Model Exchange.
 */
#ifndef OSC_FMI_MODEL_H
#define OSC_FMI_MODEL_H

#include <stddef.h>

#include "model_vars.h"

typedef struct {
    unsigned magic;
    double t;
    int initialized;                   /* 0 before ExitInitializationMode */
    double x[2];                       /* pos, vel */
    double w, zeta, dd_bug;
} OscCore;

typedef struct { int unused; } OscWork;

/* Model Exchange: states pos, vel; partial derivatives: rows der(pos), der(vel), pos, vel; columns pos, vel */
#define CORE_NROW 4
#define CORE_NCOL 2

typedef OscCore FiCore;
typedef OscWork FiWork;
#include "test_core.h"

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
