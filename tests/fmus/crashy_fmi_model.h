/*
 * crashy_fmi_model.h -- shipped as fmi_model.h in the crashy test FMU's build (tests/c_fmus.py):
 * the model file the project's framework fmu/c/fmi_instance.c drives is crashy.c, a Co-Simulation
 * model without Model Exchange or a solver (like the controller FMU's controller_fmi_model.h).
 */
#ifndef PNEUMO_FMI_MODEL_H
#define PNEUMO_FMI_MODEL_H

#include <stddef.h>

#include "arm3_plant.h"

#define CORE_OK 0
#define CORE_UNKNOWN_VR 1
#define CORE_EVAL_ERROR 2
#define CORE_NOT_SETTABLE 3
#define CORE_BAD_VALUE 4

typedef struct {
    unsigned magic;
    double t;
    int initialized;                   /* 0 before ExitInitializationMode */
    Arm3 arm;
    double crash_mode, crash_time;
} CrashyCore;

typedef struct { int unused; } CrashyWork;

void core_defaults(CrashyCore *c);
void core_start(CrashyCore *c);
int core_get(CrashyCore *c, CrashyWork *w, unsigned vr, double *value);
int core_outputs(CrashyCore *c, CrashyWork *w);
int core_set(CrashyCore *c, unsigned vr, double value, char *msg, size_t n);
int core_check(const CrashyCore *c, char *msg, size_t n);
int core_step(CrashyCore *c, CrashyWork *w, double h);
int core_valid(const CrashyCore *c);

typedef CrashyCore FiCore;
typedef CrashyWork FiWork;
#define FI_GUID MODEL_GUID
#define FI_DEFAULT_NAME "crashy"
#define FI_INTERFACE_ME 0
#define FI_HAS_ME 0
#define FI_NX 0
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
