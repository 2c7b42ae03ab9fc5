/*
 * ss_fmi_model.h -- shipped as fmi_model.h in the ss test FMU's build (tests/c_fmus.py): the model
 * file the project's framework fmu/c/fmi_instance.c drives is ss.c, the state space of the Reference
 * FMUs' StateSpace with arrays sized by the structural parameters m, n, r (FI_STRUCTURAL, FI_SIZE),
 * FMI 3, one binary for Co-Simulation and Model Exchange. Its doStep fails with fmi3Fatal or
 * fmi3Error on request (FI_STEP_STATUS), after which it is stricter than FMI-conforming importers
 * need: it refuses Terminate after the error, and aborts the process on any call after the Fatal
 * (FI_ON_CALL), for the reliability tests.
 */
#ifndef SS_FMI_MODEL_H
#define SS_FMI_MODEL_H

#include <stddef.h>

#include "model_vars.h"

#define SS_NMAX 8
#define SS_FATAL 5                     /* core_step: the model fails irrecoverably (fmi3Fatal) */
#define SS_ERROR 6                     /* core_step: the step fails (fmi3Error) */

typedef struct {
    unsigned magic;
    double t;
    int initialized;                   /* 0 before ExitInitializationMode */
    int fatal;                         /* a step returned fmi3Fatal */
    size_t n, m, r;
    double A[SS_NMAX * SS_NMAX], B[SS_NMAX * SS_NMAX], C[SS_NMAX * SS_NMAX], D[SS_NMAX * SS_NMAX];
    double x[SS_NMAX], u[SS_NMAX];
    double t_fatal, t_error;
} SsCore;

typedef struct { char msg[200]; } SsWork;   /* why the last step failed */

#define CORE_NROW 1                    /* no partial derivatives (FI_PARTIALS 0) */
#define CORE_NCOL 1

typedef SsCore FiCore;
typedef SsWork FiWork;
#include "test_core.h"

size_t ss_size(const SsCore *c, unsigned vr);
int ss_set(SsCore *c, unsigned vr, const double v[], char *msg, size_t n);
void ss_on_call(const void *instance);

#define FI_GUID MODEL_GUID
#define FI_DEFAULT_NAME "ss"
#define FI_BOTH_INTERFACES 1
#define FI_INTERFACE_ME 0
#define FI_HAS_ME 1
#define FI_NX SS_NMAX
#define FI_NSTATES(core) ((core)->n)
#define FI_STRUCTURAL(vr) ((vr) == VR_m || (vr) == VR_n || (vr) == VR_r)
#define FI_SIZE(core, vr) ss_size((core), (vr))
#define FI_SET_VALUES(core, vr, v, msg, n) ss_set((core), (vr), (v), (msg), (n))
#define FI_TYPED 1
#define FI_TYPE(vr) ((vr) >= VR_m && (vr) <= VR_r ? FI_UINT64 : (vr) <= VR_t_error ? FI_FLOAT64 : -1)
#define FI_MAX_VALUES 64
#define FI_PARTIALS 0
#define FI_ON_CALL(c) ss_on_call(c)
#define FI_TERMINATE_AFTER_ERROR 0
#define FI_STEP_STATUS(rc) ((rc) == SS_FATAL ? FI_FATAL : FI_ERROR)
#define FI_STEP_MESSAGE(work, rc) ((void)(rc), (work)->msg)
#define FI_HAS_TOLERANCE 0         /* fixed RK4 substeps: SetupExperiment's tolerance does not apply */
#define FI_TOL_MIN 0.0
#define FI_TOL_MAX 0.0
#define FI_SET_RTOL(core, tol) ((void)(core), (void)(tol))
#define FI_INIT_FAILED "the outputs are not finite: check A, B, C, D, x and u"
#define FI_STEP_OK CORE_OK
#define FI_STEP_FAILED "the step failed"
#define FI_FAIL_DT(work) ((void)(work), 0.0)
#define FI_STEP_ERROR_TEXT(rc) ((void)(rc), "the states are not finite")

#endif
