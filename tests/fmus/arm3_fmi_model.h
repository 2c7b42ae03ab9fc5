/*
 * arm3_fmi_model.h -- shipped as fmi_model.h in the arm3 test FMU's build (tests/c_fmus.py): the
 * model file the project's framework fmu/c/fmi_instance.c drives is arm3.c (the plant of
 * arm3_plant.h), one binary for Co-Simulation and Model Exchange (FI_BOTH_INTERFACES).
 *
 * A variant (crashy_fmi_model.h) defines first ARM3_NEXTRA extra Float64 parameters (value
 * references ARM3_EXTRA_VR0 + i, start values ARM3_EXTRA_START) and its interfaces.
 */
#ifndef ARM3_FMI_MODEL_H
#define ARM3_FMI_MODEL_H

#include <stddef.h>

#include "arm3_plant.h"

#ifndef ARM3_NEXTRA
#define ARM3_NEXTRA 0
#define ARM3_EXTRA_VR0 0u
#define ARM3_EXTRA_START {0.0}
#endif

typedef struct {
    unsigned magic;
    double t;
    int initialized;                   /* 0 before ExitInitializationMode */
    Arm3 arm;
    double extra[ARM3_NEXTRA + 1];     /* + 1: C99 has no empty arrays */
} Arm3Core;

typedef struct { int unused; } Arm3Work;

/* partial derivatives: rows der(beta), der(omega), der(P), beta, omega, P; columns beta, omega, P, u */
#define CORE_NROW 6
#define CORE_NCOL 4

typedef Arm3Core FiCore;
typedef Arm3Work FiWork;
#include "test_core.h"

#define FI_GUID MODEL_GUID
#define FI_DEFAULT_NAME "arm3"
#ifndef FI_BOTH_INTERFACES
#define FI_BOTH_INTERFACES 1
#endif
#define FI_INTERFACE_ME 0          /* with FI_BOTH_INTERFACES 0: Co-Simulation only */
#define FI_HAS_ME 1
#define FI_NX 3
#define FI_HAS_TOLERANCE 0         /* exact steps: SetupExperiment's tolerance does not apply */
#define FI_TOL_MIN 0.0
#define FI_TOL_MAX 0.0
#define FI_SET_RTOL(core, tol) ((void)(core), (void)(tol))
#define FI_INIT_FAILED "the outputs are not finite at the start: check beta0, omega0, P0 and the parameters"
#define FI_STEP_OK CORE_OK
#define FI_STEP_FAILED "the step failed"
#define FI_FAIL_DT(work) ((void)(work), 0.0)
#define FI_STEP_ERROR_TEXT(rc) ((void)(rc), "the states are not finite")

#endif
