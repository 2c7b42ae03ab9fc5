/*
 * crashy_fmi_model.h -- shipped as fmi_model.h in the crashy test FMU's build (tests/c_fmus.py):
 * arm3's model file (arm3_fmi_model.h, arm3.c) with two extra parameters, crash_mode and
 * crash_time, Co-Simulation only.
 */
#ifndef CRASHY_FMI_MODEL_H
#define CRASHY_FMI_MODEL_H

#include "model_vars.h"

#define ARM3_NEXTRA 2              /* extra[0] = crash_mode, extra[1] = crash_time */
#define ARM3_EXTRA_VR0 VR_crash_mode
#define ARM3_EXTRA_START {START_crash_mode, START_crash_time}
#define FI_BOTH_INTERFACES 0

#if VR_crash_time != VR_crash_mode + 1
#error crash_mode and crash_time must have consecutive value references (the extra parameters of arm3.c)
#endif

#include "arm3_fmi_model.h"

#endif
