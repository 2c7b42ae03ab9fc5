/*
 * static_fmi_model.h -- shipped as fmi_model.h in the static test FMU's build (tests/c_fmus.py):
 * the model file the project's framework fmu/c/fmi_instance.c drives is static.c, a plant without
 * states, one binary for Co-Simulation and Model Exchange.
 */
#ifndef STATIC_FMI_MODEL_H
#define STATIC_FMI_MODEL_H

#include <stddef.h>

#include "model_vars.h"

typedef struct {
    unsigned magic;
    double t;
    int initialized;                   /* 0 before ExitInitializationMode */
    double u, ud, k, c;
} StaticCore;

typedef struct { int unused; } StaticWork;

/* Model Exchange without states; partial derivatives: rows y, yd; columns u, ud */
#define CORE_NROW 2
#define CORE_NCOL 2

typedef StaticCore FiCore;
typedef StaticWork FiWork;
#include "test_core.h"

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
