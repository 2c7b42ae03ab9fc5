/* The arm3 plant (arm3.c) with a fault of the kind third-party FMUs have: at the first doStep
 * that reaches crash_time, crash_mode 1 dereferences NULL (SIGSEGV), 2 calls abort() (SIGABRT),
 * 3 blocks in C for ever (sleep loop: no Python signal handler ever runs), 4 calls _exit(3);
 * 0 is the healthy plant. Built by tests/c_fmus.py for the isolation tests (tests/test_reliability.py). */
#define _POSIX_C_SOURCE 200809L
#include <stdlib.h>
#include <unistd.h>

/* extra[0] = crash_mode, extra[1] = crash_time (value references 14, 15 of CRASHY in c_fmus.py) */
static void crash_at(const double extra[], double t, double dt);
#define ARM3_NEXTRA 2
#define ARM3_EXTRA_VR0 VR_crash_mode
#define ARM3_EXTRA_START {START_crash_mode, START_crash_time}
#define ARM3_BEFORE_STEP crash_at
#include "arm3.c"

#if VR_crash_time != VR_crash_mode + 1
#error crash_mode and crash_time must have consecutive value references (the extra parameters of arm3.c)
#endif

static void crash_at(const double extra[], double t, double dt) {
    volatile int *null = NULL;
    if (!(extra[0] > 0 && t + dt > extra[1])) return;
    switch ((int)extra[0]) {
    case 1: *null = 1; break;
    case 2: abort();
    case 3: for (;;) sleep(1);
    case 4: _exit(3);
    default: break;
    }
}
