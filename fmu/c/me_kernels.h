/*
 * me_kernels.h -- the Model Exchange driver's step on the Rosenbrock core (rosenbrock.h: rb_step,
 * rb_lu_solve, rb_err_norm; rb_newton_matrix and rb_lu_factor for the Newton matrix), compiled
 * once for a state dimension known at run time only and once for each dimension 1..ME_FIXED_MAX_N.
 *
 * Why: with the dimension a compile-time constant GCC unrolls the loops over the states and the
 * triangular solves completely and keeps the solve's scratch in registers (the CS solver gets the
 * same from RB_FIXED_N, issue 15). Measured on the built-in plant (nx = 6, ROS34PW2 with Jacobian
 * reuse 20, bench/bench_me.py's input held over 100 fine steps; callgrind, instructions per fine
 * step): the driver's own 4215 -> 2290 (the stage solves, 2070, now inlined into the step), the
 * whole pneumo_me_step 11120 -> 9180, the FMU's derivative evaluations (6350) unchanged.
 * Alternatives measured: only the solve of fixed size, the step generic: 9550, compiled in a third
 * of the time; the method a constant as well (4 x 8 instances): 9030, 2.5 times the compile time.
 * The price: the library takes about 4.5 s of CPU to compile instead of 1.2 s (once: cached, and
 * prebuilt at install).
 *
 * Every instance does the operations of the generic one in the same order: the constant changes
 * the loop structure, not the arithmetic (no -ffast-math; fmu/me.py builds with
 * -ffp-contract=off, so that no instance fuses a multiply-add that another does not on targets
 * with FMA), so the fixed-size instances repeat the generic one bit for bit
 * (tests/test_me_driver.py runs both).
 *
 * Included once, by me_driver.c, after rosenbrock.h.
 */
#ifndef PNEUMO_ME_KERNELS_H
#define PNEUMO_ME_KERNELS_H

#include <math.h>

#include "rosenbrock.h"

/* the largest state dimension with a fixed-size instance */
#define ME_FIXED_MAX_N 8

#if defined(__GNUC__)
#define ME_FLATTEN __attribute__((flatten))
#define ME_ALWAYS_INLINE __attribute__((always_inline)) inline
#else
#define ME_FLATTEN
#define ME_ALWAYS_INLINE inline
#endif

/* What one step needs besides the method, the size and the start point. */
typedef struct {
    const RbMethod *m;      /* the method */
    int n;                  /* the size (read by the generic instance only) */
    void *ctx;              /* the model's context (the driver) */
    rb_rhs_fn f;            /* f(t, x): 0, or a code that ends the step */
    const double *M;        /* LU of the Newton matrix I/(h gamma) - J (rb_lu_factor) */
    const int *piv;
    const double *f0, *ft;  /* f(t0, x0); df/dt (NULL: autonomous) */
    const double *nom;      /* nominals of the error weights */
    double rtol, atol;
    double *lu_tmp;         /* n values: the generic solve's scratch */
    RbStepWork w;           /* stage work vectors */
    double *e;              /* n values: the error estimate */
} MeStepArgs;

/* One step of size h from (t0, x0) into x1 with the scaled RMS error in *err; 0, the first
 * non-zero code of f, or 1 when the solution or its error is not finite. */
typedef int (*me_step_fn)(MeStepArgs *a, double t0, const double *x0, double h, double *x1, double *err);
/* M = I * dg - J and its LU factorisation (rb_lu_factor) in place; 1 if singular. */
typedef int (*me_factor_fn)(int n, const double *J, double dg, double *M, int *piv);
/* 1 if the n values are all finite (rb_finite; a yes/no answer, so every instance agrees) */
typedef int (*me_finite_fn)(const double *v, int n);

static int me_rhs(void *ctx, double t, const double *x, double *out) {
    const MeStepArgs *a = (const MeStepArgs *)ctx;
    return a->f(a->ctx, t, x, out);
}

static ME_ALWAYS_INLINE int me_step_body(const RbMethod *m, int n, rb_solve_fn solve, MeStepArgs *a, double t0,
                                         const double *x0, double h, double *x1, double *err) {
    int r = rb_step(m, n, a, me_rhs, solve, t0, x0, a->f0, a->ft, h, &a->w, x1, a->e);
    if (r) return r;
    *err = rb_err_norm(n, a->e, x0, x1, a->rtol, a->atol, a->nom);
    if (!isfinite(*err) || !rb_finite(x1, n)) return 1;
    return 0;
}

static ME_ALWAYS_INLINE int me_factor_body(int n, const double *J, double dg, double *M, int *piv) {
    rb_newton_matrix(n, J, dg, M);
    return rb_lu_factor(n, M, piv);
}

/* ---- the generic instance: method and size at run time (a->m, a->n) -------------------------- */

static void me_solve_generic(void *ctx, double *b) {
    const MeStepArgs *a = (const MeStepArgs *)ctx;
    rb_lu_solve(a->n, a->M, a->piv, b, a->lu_tmp);
}

static int me_step_generic(MeStepArgs *a, double t0, const double *x0, double h, double *x1, double *err) {
    return me_step_body(a->m, a->n, me_solve_generic, a, t0, x0, h, x1, err);
}

static int me_factor_generic(int n, const double *J, double dg, double *M, int *piv) {
    return me_factor_body(n, J, dg, M, piv);
}

static int me_finite_generic(const double *v, int n) { return rb_finite(v, n); }

/* ---- the fixed-size instances ------------------------------------------------------------------ */

/* The method of the Model Exchange importer (fmu/loader.py ME_METHOD) also has instances with its
 * tableau a compile-time constant (me_step_w_N): the stage loop unrolled with the coefficients
 * and the stage flags known. Same arithmetic, the coefficients taken from the constant instead
 * of memory. Callgrind, the built-in plant in the master's compiled fine loop (ROS34PW2, Jacobian
 * reuse 20, input held over 100 fine steps): 8921 -> 8752 instructions per fine step; the
 * library compiles in 5.3 s of CPU instead of 3.5 s (once: cached, and prebuilt at install). The
 * other methods keep the instances above (a constant tableau for all four: 2.5 times the time). */
#define ME_W_METHOD RB_RA34PW2

/* the solve's scratch is a local array (it stays in registers); flatten: rb_step, the solve, the
 * error norm inlined into one function per size */
#define ME_DEF_SIZE(N)                                                                                    \
    static void me_solve_##N(void *ctx, double *b) {                                                      \
        const MeStepArgs *a = (const MeStepArgs *)ctx;                                                    \
        double x[N];                                                                                      \
        rb_lu_solve(N, a->M, a->piv, b, x);                                                               \
    }                                                                                                     \
    static ME_FLATTEN int me_factor_##N(int n, const double *J, double dg, double *M, int *piv) {        \
        (void)n;                                                                                          \
        return me_factor_body(N, J, dg, M, piv);                                                          \
    }                                                                                                     \
    static ME_FLATTEN int me_step_##N(MeStepArgs *a, double t0, const double *x0, double h, double *x1,   \
                                      double *err) {                                                      \
        return me_step_body(a->m, N, me_solve_##N, a, t0, x0, h, x1, err);                                \
    }                                                                                                     \
    static int me_finite_##N(const double *v, int n) {                                                    \
        (void)n;                                                                                          \
        return rb_finite(v, N);                                                                           \
    }                                                                                                     \
    static ME_FLATTEN int me_step_w_##N(MeStepArgs *a, double t0, const double *x0, double h, double *x1, \
                                        double *err) {                                                    \
        return me_step_body(&ME_W_METHOD, N, me_solve_##N, a, t0, x0, h, x1, err);                        \
    }

ME_DEF_SIZE(1)
ME_DEF_SIZE(2)
ME_DEF_SIZE(3)
ME_DEF_SIZE(4)
ME_DEF_SIZE(5)
ME_DEF_SIZE(6)
ME_DEF_SIZE(7)
ME_DEF_SIZE(8)

/* by n - 1 */
static const me_step_fn ME_FIXED_STEPS[ME_FIXED_MAX_N] = {me_step_1, me_step_2, me_step_3, me_step_4,
                                                          me_step_5, me_step_6, me_step_7, me_step_8};
static const me_factor_fn ME_FIXED_FACTORS[ME_FIXED_MAX_N] = {me_factor_1, me_factor_2, me_factor_3, me_factor_4,
                                                              me_factor_5, me_factor_6, me_factor_7, me_factor_8};
static const me_step_fn ME_FIXED_W_STEPS[ME_FIXED_MAX_N] = {me_step_w_1, me_step_w_2, me_step_w_3, me_step_w_4,
                                                            me_step_w_5, me_step_w_6, me_step_w_7, me_step_w_8};
static const me_finite_fn ME_FIXED_FINITE[ME_FIXED_MAX_N] = {me_finite_1, me_finite_2, me_finite_3, me_finite_4,
                                                              me_finite_5, me_finite_6, me_finite_7, me_finite_8};

#endif
