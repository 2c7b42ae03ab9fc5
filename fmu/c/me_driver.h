/*
 * me_driver.h -- generic Model Exchange integrator for FMI 2.0 / 3.0 FMUs (see me_driver.c).
 *
 * Life cycle:
 *   fns[i] = the FMU's function pneumo_me_function_name(major, i) (NULL if the library lacks it),
 *            i = 0, 1, ... until the name is NULL;
 *   d = pneumo_me_create(major, fns, instance, nx, nz, err, sizeof err);
 *   pneumo_me_set_options(d, rtol, atol, event_tol, max_steps, autonomous, h_max, no_set_prior);
 *   pneumo_me_set_directional(d, state_vrs, derivative_vrs);   (optional)
 *   ... fmiExitInitializationMode (FMU in event mode) ...
 *   pneumo_me_start(d, t0);
 *   loop: set inputs on the instance; pneumo_me_step(d, t, h, 0); read outputs from the instance
 *   pneumo_me_free(d);
 *
 * Return codes of start/step (the FMI status numbering of doStep, so that "code > 1" is failure):
 */
#ifndef PNEUMO_ME_DRIVER_H
#define PNEUMO_ME_DRIVER_H

#include <stddef.h>

#define PNEUMO_ME_OK 0
#define PNEUMO_ME_TERMINATE 2  /* the FMU asked to terminate (terminateSimulation); like fmi2Discard */
#define PNEUMO_ME_ERROR 3      /* see pneumo_me_message() and pneumo_me_error_kind() */
#define PNEUMO_ME_FATAL 4      /* an FMI function returned fmiFatal */

/* error kinds (pneumo_me_error_kind) */
#define PNEUMO_ME_E_NONE 0
#define PNEUMO_ME_E_FMI 1        /* an FMI function returned Error/Fatal (or Discard outside a step) */
#define PNEUMO_ME_E_STEPSIZE 2   /* step size underflow */
#define PNEUMO_ME_E_MAXSTEPS 3   /* more than max_steps internal steps in one call */
#define PNEUMO_ME_E_NONFINITE 4  /* non-finite derivatives / states that no step reduction cures */
#define PNEUMO_ME_E_USAGE 5      /* called before start(), after termination, bad argument */
#define PNEUMO_ME_E_EVENTS 6     /* event iteration did not converge / too many events */

/* statistics (pneumo_me_stats, in this order) */
#define PNEUMO_ME_NSTATS 11
/* 0 accepted steps, 1 rejected steps, 2 derivative evaluations, 3 Jacobians,
 * 4 state events, 5 time events, 6 step events, 7 root-finder iterations,
 * 8 event-iteration calls (NewDiscreteStates/UpdateDiscreteStates), 9 calls of step(),
 * 10 directional-derivative calls */

typedef struct MeDriver MeDriver;

/* name of the FMU function the driver takes at position i of pneumo_me_create's table; NULL
 * after the last */
const char *pneumo_me_function_name(int major, int i);
MeDriver *pneumo_me_create(int major, const void *const *fns, void *instance, int nx, int nz,
                           char *err, size_t errlen);
void pneumo_me_free(MeDriver *d);
int pneumo_me_set_options(MeDriver *d, double rtol, double atol, double event_tol, long max_steps,
                          int autonomous, double h_max, int no_set_prior);
/* method (fmu/c/rosenbrock.h): 0 RODAS4, 2 ROS4 L-stable (Rosenbrock methods: an exact Jacobian
 * at every step unless max_age > 0), 1 ROS34PW2, 3 ROS3PW (W-methods: the Jacobian reused for up
 * to max_age steps; a fresh one after a rejection with an old one or an event) */
int pneumo_me_set_method(MeDriver *d, int method, int max_age);
/* on = 1 (the default): the fixed-size instances of me_kernels.h (nx <= 8); 0: the run-time-size
 * code (the same arithmetic; for checks that the two agree). Returns 1 if a fixed-size one is used. */
int pneumo_me_set_fixed_kernels(MeDriver *d, int on);
/* on = 1 (the default): fmiCompletedIntegratorStep after every accepted step; 0: never (an FMU
 * that declares needsCompletedIntegratorStep = false, FMI 3.0, or completedIntegratorStepNotNeeded
 * = true, FMI 2.0, has no step events) */
int pneumo_me_set_completed_step(MeDriver *d, int on);
int pneumo_me_set_directional(MeDriver *d, const unsigned *state_vrs, const unsigned *derivative_vrs);
int pneumo_me_start(MeDriver *d, double t0);
int pneumo_me_step(void *driver, double t, double h, int unused);
const char *pneumo_me_message(const MeDriver *d);
int pneumo_me_error_kind(const MeDriver *d);
int pneumo_me_terminated(const MeDriver *d);
double pneumo_me_time(const MeDriver *d);
double pneumo_me_step_size(const MeDriver *d);
double pneumo_me_last_event_time(const MeDriver *d);  /* NAN: no event handled yet */
void pneumo_me_get_x(const MeDriver *d, double *x);
void pneumo_me_get_nominals(const MeDriver *d, double *nom);
int pneumo_me_next_event(const MeDriver *d, double *t_next);
void pneumo_me_stats(const MeDriver *d, long long *out);
void pneumo_me_reset_stats(MeDriver *d);
size_t pneumo_me_state_size(const MeDriver *d);
int pneumo_me_get_state(const MeDriver *d, void *buf, size_t size);
int pneumo_me_set_state(MeDriver *d, const void *buf, size_t size);

/* n fine steps with an input sequence, outputs after each step (see me_driver.c) */
int pneumo_me_run(MeDriver *d, const unsigned *u_vr, size_t nu, const double *u, const unsigned *y_vr,
                  size_t ny, double *y, double t0, double h, long n, long *k_done);
#endif
