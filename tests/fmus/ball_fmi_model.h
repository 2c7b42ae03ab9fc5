/*
 * ball_fmi_model.h -- shipped as fmi_model.h in the ball test FMU's build (tests/c_fmus.py): the
 * model file the project's framework fmu/c/fmi_instance.c drives is ball.c, the bouncing ball with
 * a state event (FI_NZ), a time event and a terminate request (FI_EVENTS), one binary for
 * Co-Simulation and Model Exchange.
 */
#ifndef BALL_FMI_MODEL_H
#define BALL_FMI_MODEL_H

#include <stddef.h>

#include "model_vars.h"

typedef struct {
    unsigned magic;
    double t;
    int initialized;                   /* 0 before ExitInitializationMode */
    double h, v, bounces;
    double a_in, g, e, h0, v0, t_kick, dv_kick, max_bounces;
    int resting, kicked;
} BallCore;

typedef struct { int unused; } BallWork;

#define CORE_NROW 1                    /* no partial derivatives (FI_PARTIALS 0) */
#define CORE_NCOL 1

typedef BallCore FiCore;
typedef BallWork FiWork;
#include "test_core.h"

#define FI_GUID MODEL_GUID
#define FI_DEFAULT_NAME "ball"
#define FI_BOTH_INTERFACES 1
#define FI_INTERFACE_ME 0
#define FI_HAS_ME 1
#define FI_NX 2
#define FI_NZ 1
#define FI_EVENTS 1
#define FI_PARTIALS 0
#define FI_SERIALIZE 0
#define FI_HAS_TOLERANCE 0         /* exact steps: SetupExperiment's tolerance does not apply */
#define FI_TOL_MIN 0.0
#define FI_TOL_MAX 0.0
#define FI_SET_RTOL(core, tol) ((void)(core), (void)(tol))
#define FI_INIT_FAILED "the states are not finite: check h0, v0, g and a_in"
#define FI_STEP_OK CORE_OK
#define FI_STEP_FAILED "the step failed"
#define FI_FAIL_DT(work) ((void)(work), 0.0)
#define FI_STEP_ERROR_TEXT(rc) ((void)(rc), "too many events in the step")

#endif
