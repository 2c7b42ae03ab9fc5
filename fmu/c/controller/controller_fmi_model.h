/*
 * controller_fmi_model.h -- shipped as fmi_model.h in the controller FMU's sources: the model file
 * fmi_instance.c drives is controller_model.h (the digital position controller, its quantisers and
 * the analog pressure loop), a Co-Simulation model without Model Exchange or a solver.
 */
#ifndef PNEUMO_FMI_MODEL_H
#define PNEUMO_FMI_MODEL_H

#include "controller_model.h"

typedef CtrlCore FiCore;
typedef CtrlWork FiWork;
#define FI_GUID CTRL_GUID
#define FI_DEFAULT_NAME "ctrl"
#define FI_INTERFACE_ME 0
#define FI_HAS_ME 0
#define FI_NX 0
#define FI_HAS_TOLERANCE 0         /* no solver: SetupExperiment's tolerance does not apply */
#define FI_TOL_MIN 0.0
#define FI_TOL_MAX 0.0
#define FI_SET_RTOL(core, tol) ((void)(core), (void)(tol))
#define FI_INIT_FAILED "the controller output is not finite at the start: check the start value of beta and the parameters"
#define FI_STEP_OK CTRL_OK
#define FI_STEP_FAILED "the controller step failed"
#define FI_FAIL_DT(work) ((void)(work), 0.0)
#define FI_STEP_ERROR_TEXT(rc) ctrl_error_text(rc)

#endif
