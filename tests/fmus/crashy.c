/* The arm3 plant (arm3_plant.h) with a fault of the kind third-party FMUs have: at the first doStep
 * that reaches crash_time, crash_mode 1 dereferences NULL (SIGSEGV), 2 calls abort() (SIGABRT),
 * 3 blocks in C for ever (sleep loop: no Python signal handler ever runs), 4 calls _exit(3);
 * 0 is the healthy plant. Co-Simulation only, on the project's FMI framework (fmu/c/fmi_instance.c
 * with crashy_fmi_model.h as fmi_model.h). Built by tests/c_fmus.py for the isolation tests
 * (tests/test_reliability.py). */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "model_vars.h"
#include "fmi_model.h"

#define CRASHY_MAGIC 0x43525931u /* "CRY1" */

void core_defaults(CrashyCore *c) {
    memset(c, 0, sizeof *c);
    c->magic = CRASHY_MAGIC;
    arm3_reset(&c->arm);
    c->crash_mode = START_crash_mode;
    c->crash_time = START_crash_time;
}

void core_start(CrashyCore *c) { arm3_start(&c->arm); }

int core_check(const CrashyCore *c, char *msg, size_t n) { return arm3_check(&c->arm, msg, n); }

int core_valid(const CrashyCore *c) { return c->magic == CRASHY_MAGIC; }

int core_get(CrashyCore *c, CrashyWork *w, unsigned vr, double *value) {
    (void)w;
    switch (vr) {
    case VR_time: *value = c->t; return CORE_OK;
    case VR_crash_mode: *value = c->crash_mode; return CORE_OK;
    case VR_crash_time: *value = c->crash_time; return CORE_OK;
    default: return arm3_get(&c->arm, vr, value) == ARM3_OK ? CORE_OK : CORE_UNKNOWN_VR;
    }
}

int core_outputs(CrashyCore *c, CrashyWork *w) {
    (void)w;
    return isfinite(c->arm.beta) && isfinite(c->arm.omega) && isfinite(c->arm.P) ? CORE_OK : CORE_EVAL_ERROR;
}

int core_set(CrashyCore *c, unsigned vr, double value, char *msg, size_t n) {
    int rc;
    if (!isfinite(value)) {
        snprintf(msg, n, "value %g for value reference %u is not finite", value, vr);
        return CORE_BAD_VALUE;
    }
    /* the fixed parameters (initial states) only before initialisation (FMI variability "fixed") */
    if (c->initialized && (vr == VR_beta0 || vr == VR_omega0 || vr == VR_P0)) {
        snprintf(msg, n, "value reference %u is a fixed parameter: set it before ExitInitializationMode", vr);
        return CORE_NOT_SETTABLE;
    }
    switch (vr) {
    case VR_crash_mode: c->crash_mode = value; return CORE_OK;
    case VR_crash_time: c->crash_time = value; return CORE_OK;
    default: break;
    }
    rc = arm3_set(&c->arm, vr, value, msg, n);
    if (rc != ARM3_UNKNOWN_VR) return rc == ARM3_OK ? CORE_OK : CORE_BAD_VALUE;
    if (vr == VR_time || arm3_get(&c->arm, vr, &value) == ARM3_OK) {
        snprintf(msg, n, "value reference %u is not settable (time, an output or a derivative)", vr);
        return CORE_NOT_SETTABLE;
    }
    snprintf(msg, n, "unknown value reference %u", vr);
    return CORE_UNKNOWN_VR;
}

static void crash(int mode) {
    volatile int *null = NULL;
    switch (mode) {
    case 1: *null = 1; break;
    case 2: abort();
    case 3: for (;;) sleep(1);
    case 4: _exit(3);
    default: break;
    }
}

int core_step(CrashyCore *c, CrashyWork *w, double h) {
    (void)w;
    if (c->crash_mode > 0 && c->t + h > c->crash_time) crash((int)c->crash_mode);
    arm3_step(&c->arm, h);
    if (core_outputs(c, w) != CORE_OK) return CORE_EVAL_ERROR;
    c->t += h;
    return CORE_OK;
}
