/*
 * linear_fmi_model.h -- shipped as fmi_model.h in the linear test FMU's build (tests/c_fmus.py): the
 * model file the project's framework fmu/c/fmi_instance.c drives is linear.c, a state-space model
 * with arrays sized by the structural parameter n (FI_STRUCTURAL, FI_SIZE) and Float32, Int32,
 * UInt64 and Boolean variables (FI_TYPED), FMI 3, one binary for Co-Simulation and Model Exchange.
 */
#ifndef LINEAR_FMI_MODEL_H
#define LINEAR_FMI_MODEL_H

#include <stddef.h>

#include "model_vars.h"

#define LINEAR_NMAX 8

typedef struct {
    unsigned magic;
    double t;
    int initialized;                   /* 0 before ExitInitializationMode */
    size_t n;
    double A[LINEAR_NMAX * LINEAR_NMAX], B[LINEAR_NMAX], C[LINEAR_NMAX], D, x0[LINEAR_NMAX], x[LINEAR_NMAX];
    double u, k32, mode, flag;         /* k32: a float's value; mode, flag: an Int32's and a Boolean's */
} LinearCore;

typedef struct { int unused; } LinearWork;

#define CORE_NROW 1                    /* no partial derivatives (FI_PARTIALS 0) */
#define CORE_NCOL 1

typedef LinearCore FiCore;
typedef LinearWork FiWork;
#include "test_core.h"

size_t linear_size(const LinearCore *c, unsigned vr);
int linear_type(unsigned vr);
int linear_set(LinearCore *c, unsigned vr, const double v[], char *msg, size_t n);

#define FI_GUID MODEL_GUID
#define FI_DEFAULT_NAME "linear"
#define FI_BOTH_INTERFACES 1
#define FI_INTERFACE_ME 0
#define FI_HAS_ME 1
#define FI_NX LINEAR_NMAX
#define FI_NSTATES(core) ((core)->n)
#define FI_STRUCTURAL(vr) ((vr) == VR_n)
#define FI_SIZE(core, vr) linear_size((core), (vr))
#define FI_SET_VALUES(core, vr, v, msg, n) linear_set((core), (vr), (v), (msg), (n))
#define FI_TYPED 1
#define FI_TYPE(vr) linear_type(vr)
#define FI_MAX_VALUES 64
#define FI_PARTIALS 0
#define FI_HAS_TOLERANCE 0         /* fixed RK4 substeps: SetupExperiment's tolerance does not apply */
#define FI_TOL_MIN 0.0
#define FI_TOL_MAX 0.0
#define FI_SET_RTOL(core, tol) ((void)(core), (void)(tol))
#define FI_INIT_FAILED "the outputs are not finite: check A, B, C, D, x0, k32 and u"
#define FI_STEP_OK CORE_OK
#define FI_STEP_FAILED "the step failed"
#define FI_FAIL_DT(work) ((void)(work), 0.0)
#define FI_STEP_ERROR_TEXT(rc) ((void)(rc), "the states are not finite")

#endif
