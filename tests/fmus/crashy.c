/* The arm3 plant (arm3.c) with a fault of the kind third-party FMUs have: at the first doStep
 * that reaches crash_time, crash_mode 1 dereferences NULL (SIGSEGV), 2 calls abort() (SIGABRT),
 * 3 blocks in C for ever (sleep loop: no Python signal handler ever runs), 4 calls _exit(3);
 * 0 is the healthy plant. Co-Simulation only, on the project's FMI framework (fmu/c/fmi_instance.c
 * with crashy_fmi_model.h as fmi_model.h). Built by tests/c_fmus.py for the isolation tests
 * (tests/test_reliability.py). */
#define _POSIX_C_SOURCE 200809L
#include <stdlib.h>
#include <unistd.h>

#include "fmi_model.h"

/* extra[0] = crash_mode, extra[1] = crash_time (crashy_fmi_model.h) */
static void crash_at(const double extra[], double t, double h);
#define ARM3_BEFORE_STEP crash_at
#include "arm3.c"

static void crash_at(const double extra[], double t, double h) {
    volatile int *null = NULL;
    if (!(extra[0] > 0 && t + h > extra[1])) return;
    switch ((int)extra[0]) {
    case 1: *null = 1; break;
    case 2: abort();
    case 3: for (;;) sleep(1);
    case 4: _exit(3);
    default: break;
    }
}
