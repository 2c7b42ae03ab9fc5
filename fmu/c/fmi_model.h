/*
 * fmi_model.h -- the model file fmi_instance.c drives, for the plant FMUs: plant_core.h under the
 * names the instance module uses. The controller FMU ships controller_fmi_model.h under this name
 * instead (fmu/controller_build.py).
 */
#ifndef PNEUMO_FMI_MODEL_H
#define PNEUMO_FMI_MODEL_H

#include "plant_core.h"

typedef PlantCore FiCore;
typedef PlantSolverWork FiWork;
#define FI_GUID PLANT_GUID
#define FI_DEFAULT_NAME "plant"
#define FI_INTERFACE_ME PLANT_INTERFACE_ME
#define FI_HAS_ME 1                /* the Model Exchange functions exist (used when FI_INTERFACE_ME) */
#define FI_NX PLANT_NX
#define FI_HAS_TOLERANCE 1         /* SetupExperiment's tolerance is the solver's rtol */
#define FI_TOL_MIN PLANT_TOL_MIN
#define FI_TOL_MAX PLANT_TOL_MAX
#define FI_SET_RTOL(core, tol) ((core)->sol.rtol = (tol))
#define FI_INIT_FAILED "the outputs are not finite at the start state: check the <state>_start values and the parameters"
#define FI_STEP_OK PLANT_OK
#define FI_STEP_FAILED "integration failed"
#define FI_FAIL_DT(work) ((work)->fail_dt)
#define FI_STEP_ERROR_TEXT(rc) plant_error_text(rc)
/* a restored FMU state or a reset: the terms kept in the work may be of other parameters */
#define FI_CORE_REPLACED(core, work) ((void)(core), plant_work_forget(work))
#define FI_SET_VALUES(core, vr, v, msg, n) core_set_value((core), (vr), *(v), (msg), (n))
#define FI_GET_SCALARS(core, work, vr, n, value, bad) core_get_scalars((core), (work), (vr), (n), (value), (bad))

#endif
