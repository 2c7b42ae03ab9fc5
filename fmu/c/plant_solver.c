/*
 * plant_solver.c -- the CS FMUs' integrator (see plant_solver.h): the plant's evaluations, its
 * block factorisation of the Newton matrix and the communication step, on the Rosenbrock core of
 * rosenbrock.h (tableaus, LU, stages, error norm, step-size control), compiled here with the
 * plant's state dimension as a compile-time constant.
 */
#include <float.h>
#include <math.h>
#include <string.h>

#include "glibc_compat.h"

#include "plant_model.h"
#include "plant_solver.h"

#define RB_FIXED_N PLANT_NX
#include "rosenbrock.h"

#define NX PLANT_NX

#if defined(__GNUC__)
#define PLANT_NOINLINE __attribute__((noinline))
#define PLANT_ALWAYS_INLINE __attribute__((always_inline))
#else
#define PLANT_NOINLINE
#define PLANT_ALWAYS_INLINE
#endif
#define UNROLL RB_UNROLL

/* -DPLANT_PRE_CACHE=0: plant_pre at every eval_pre (tests/test_fmu_solver.py: the same trajectory) */
#ifndef PLANT_PRE_CACHE
#define PLANT_PRE_CACHE 1
#endif

/* the method (PLANT_SOLVER) and how long its df/dz is kept: a new one at every step for the
 * Rosenbrock methods; the W-methods keep it for JAC_MAX_AGE steps (a rejected step with an older
 * Jacobian also gets a new one) and keep the inverse of the Newton matrix with it */
#if PLANT_SOLVER == PLANT_SOLVER_RODAS4
#define METHOD RB_RODAS4
#define METHOD_W 0
#elif PLANT_SOLVER == PLANT_SOLVER_RA3PW
#define METHOD RB_RA3PW
#define METHOD_W 1
#elif PLANT_SOLVER == PLANT_SOLVER_LSTAB
#define METHOD RB_ROS4L
#define METHOD_W 0
#else
#define METHOD RB_RA34PW2
#define METHOD_W 1
#endif
#ifndef JAC_MAX_AGE
#define JAC_MAX_AGE (METHOD_W ? 20 : 1)
#endif

const char *plant_solver_name(void) { return METHOD.name; }

void plant_solver_init(PlantSolverState *s, const double *z0) {
    memcpy(s->z, z0, sizeof(s->z));
    s->h_next = 0.0;
    s->n_steps = s->n_rejected = s->n_f = s->n_jac = s->n_fact = 0;
    plant_solver_invalidate(s);
}

void plant_solver_invalidate(PlantSolverState *s) {
    s->jac_age = -1;
    s->h_w = 0.0;
}

const char *plant_error_text(int code) {
    switch (code) {
    case PLANT_OK: return "ok";
    case PLANT_ERR_EVAL: return "model evaluation failed or gave NaN/Inf (the state or a parameter "
                                "left the model's domain) even with the smallest internal step";
    case PLANT_ERR_MAXSTEPS: return "too many internal steps in one communication step (raise "
                                    "solver_rtol/solver_atol or shorten the communication step)";
    case PLANT_ERR_STEPSIZE: return "internal step size underflow: the error control could not "
                                    "meet solver_rtol/solver_atol";
    case PLANT_ERR_SINGULAR: return "the Newton matrix I/(h gamma) - df/dz is singular even with "
                                    "the smallest internal step";
    default: return "unknown error";
    }
}

/* rb_finite's test with its loop unrolled for the compile-time sizes here (the 49 (u, p) terms of
 * every fine step, the 36 of df/dz): which entries are finite does not depend on the order of the
 * partial sums, so the answer is rb_finite's */
static inline int finite_vec(const double *v, int n) {
    double s0 = 0.0, s1 = 0.0, s2 = 0.0, s3 = 0.0;
    int i, ok = 1;
    UNROLL for (i = 0; i + 3 < n; i += 4) { s0 += v[i]; s1 += v[i + 1]; s2 += v[i + 2]; s3 += v[i + 3]; }
    for (; i < n; ++i) s0 += v[i];
    if (fabs((s0 + s1) + (s2 + s3)) <= DBL_MAX) return 1;
    for (i = 0; i < n; ++i) ok &= fabs(v[i]) <= DBL_MAX;
    return ok;
}

void plant_work_forget(PlantSolverWork *w) {
    w->d_valid = 0;
    w->c_valid = 0;
#if PLANT_INTERFACE_ME
    w->lin_valid = 0;
#endif
}

/* (u, p)-only terms, recomputed only when u or the parameters' generation differs from the last
 * call's, the p-only ones only when the generation does (u is compared bit for bit: the same
 * inputs give the same terms). eval_pre is the test, inlined into each caller (one to four
 * derivative calls per internal step in the Model Exchange FMU); eval_pre_new the work (inlined as
 * well: in a co-simulation the input changes at every fine step). */
static inline PLANT_ALWAYS_INLINE int eval_pre_new(PlantSolverWork *w, double u, const double *p,
                                                    unsigned long p_gen) {
    if (!w->d_valid || w->d_gen != p_gen) {
        plant_work_forget(w);
        w->arg[0] = p;
        w->res[0] = w->d;
        if (plant_ppre(w->arg, w->res, w->iw, w->w, 0)) return 1;
        if (!finite_vec(w->d, PLANT_ND)) return 1;
        w->d_gen = p_gen;
        w->d_valid = 1;
    }
    w->c_valid = 0;
    w->arg[0] = &u; w->arg[1] = w->d; w->arg[2] = p;
    w->res[0] = w->c;
    if (plant_pre(w->arg, w->res, w->iw, w->w, 0)) return 1;
    if (!finite_vec(w->c, PLANT_NC)) return 1;
    w->c_u = u;
    w->c_valid = 1;
    return 0;
}

/* the (u, p) terms kept in w are those of u and p_gen */
static inline int pre_kept(const PlantSolverWork *w, double u, unsigned long p_gen) {
#if PLANT_PRE_CACHE
    /* c_valid implies d_valid (d's recomputation clears c_valid) */
    return w->c_valid && w->d_gen == p_gen && memcmp(&w->c_u, &u, sizeof u) == 0;
#else
    (void)w; (void)u; (void)p_gen;
    return 0;
#endif
}

static inline int eval_pre(PlantSolverWork *w, double u, const double *p, unsigned long p_gen) {
    return pre_kept(w, u, p_gen) ? 0 : eval_pre_new(w, u, p, p_gen);
}

static int eval_f(PlantSolverWork *w, const double *z, double u, const double *p, double *out) {
    w->arg[0] = z; w->arg[1] = w->c; w->arg[2] = &u; w->arg[3] = p;
    w->res[0] = out;
    if (plant_f(w->arg, w->res, w->iw, w->w, 0)) return 1;
    return !finite_vec(out, NX);
}

static int eval_fj(PlantSolverWork *w, const double *z, double u, const double *p, double *f, double *J) {
    w->arg[0] = z; w->arg[1] = w->c; w->arg[2] = &u; w->arg[3] = p;
    w->res[0] = f; w->res[1] = J;
    if (plant_fj(w->arg, w->res, w->iw, w->w, 0)) return 1;
    return !(finite_vec(f, NX) && finite_vec(J, NX * NX));
}

int plant_rhs(PlantSolverWork *w, const double *z, double u, const double *p, unsigned long p_gen, double *zdot) {
    if (eval_pre(w, u, p, p_gen)) return PLANT_ERR_EVAL;
    return eval_f(w, z, u, p, zdot) ? PLANT_ERR_EVAL : PLANT_OK;
}

/* plant_f with the kept (u, p) terms; the input through the kept copy (w->c_u: u bit for bit
 * after eval_pre), so that nothing of the caller's frame is needed after the call */
static int rhs_kept_pre(PlantSolverWork *w, const double *z, const double *p, double *zdot) {
    w->arg[0] = z; w->arg[1] = w->c; w->arg[2] = &w->c_u; w->arg[3] = p;
    w->res[0] = zdot;
    return plant_f(w->arg, w->res, w->iw, w->w, 0);
}


/* plant_rhs_unchecked when the (u, p) terms are to be evaluated first (once per input change) */
static PLANT_NOINLINE int rhs_new_pre(PlantSolverWork *w, const double *z, double u, const double *p,
                                      unsigned long p_gen, double *zdot) {
    int i;
    if (eval_pre_new(w, u, p, p_gen)) {   /* a non-finite (u, p) term: the derivatives are not finite either */
        for (i = 0; i < NX; ++i) zdot[i] = NAN;
        return PLANT_OK;
    }
    return rhs_kept_pre(w, z, p, zdot);
}

int plant_rhs_unchecked(PlantSolverWork *w, const double *z, double u, const double *p, unsigned long p_gen,
                        double *zdot) {
    /* once per derivative call of the Model Exchange FMU: the usual case (the terms kept) in a
     * frame of its own that ends in plant_f (a tail call), the rest out of line */
    return pre_kept(w, u, p_gen) ? rhs_kept_pre(w, z, p, zdot) : rhs_new_pre(w, z, u, p, p_gen, zdot);
}

int plant_outputs(PlantSolverWork *w, const double *z, double u, const double *p, double *y) {
    w->arg[0] = z; w->arg[1] = &u; w->arg[2] = p;
    w->res[0] = y;
    if (plant_h(w->arg, w->res, w->iw, w->w, 0)) return PLANT_ERR_EVAL;
    return finite_vec(y, PLANT_NY) ? PLANT_OK : PLANT_ERR_EVAL;
}

/* ---- Block factorisation of M = I/(h gamma) - J for the arm and two chambers ---------------
 * PLANT_BLOCK_LU (set by fmu/ccode.py when the Jacobian's structure allows it): states
 * 0 beta, 1 omega, 2 p_a, 3 p_b, 4 T_a, 5 T_b, where chamber A (2, 4) and chamber B (3, 5) do not
 * depend on each other, so the chamber part of M is block diagonal. M is eliminated block-wise:
 * the two 2x2 chamber blocks, then the 2x2 Schur complement on (beta, omega); 60 % of the
 * operations of the pivoted 6x6 LU (issue 15). A 2x2 block whose determinant cancels (more than 8
 * digits) sends the factorisation to lu_factor, so nothing is lost in accuracy or robustness. */
#if PLANT_BLOCK_LU
/* entry (i, j) of M = I dg - J as rb_newton_matrix forms it ((-J) + dg on the diagonal): the
 * blocks are read from J itself, so that M is formed (36 negations and stores a step) only for
 * the pivoted LU */
#define MM(i, j) ((i) == (j) ? -J[(i) + (j) * NX] + dg : -J[(i) + (j) * NX])

/* [[a, b], [c, d]]^-1 into o (row-major); 1 if the determinant cancels or is not finite */
static int inv2(double a, double b, double c, double d, double *o) {
    double ad = a * d, bc = b * c, det = ad - bc, r;
    if (!(fabs(det) > 1e-8 * (fabs(ad) + fabs(bc))) || !(fabs(det) <= DBL_MAX)) return 1;
    r = 1.0 / det;
    o[0] = d * r; o[1] = -b * r; o[2] = -c * r; o[3] = a * r;
    return 0;
}

/* o = P [[q00, q01], [q10, q11]] (P, o row-major 2x2) */
static void mul2(const double *P, double q00, double q01, double q10, double q11, double *o) {
    o[0] = P[0] * q00 + P[1] * q10; o[1] = P[0] * q01 + P[1] * q11;
    o[2] = P[2] * q00 + P[3] * q10; o[3] = P[2] * q01 + P[3] * q11;
}

static int block_factor(PlantSolverWork *w, const double *J, double dg) {
    double s00, s01, s10, s11;
    if (inv2(MM(2, 2), MM(2, 4), MM(4, 2), MM(4, 4), w->bia)) return 1;
    if (inv2(MM(3, 3), MM(3, 5), MM(5, 3), MM(5, 5), w->bib)) return 1;
    /* G = (chamber block)^-1 (its coupling to beta, omega) */
    mul2(w->bia, MM(2, 0), MM(2, 1), MM(4, 0), MM(4, 1), w->bga);
    mul2(w->bib, MM(3, 0), MM(3, 1), MM(5, 0), MM(5, 1), w->bgb);
    /* the (beta, omega) rows' coupling to each chamber */
    w->bma[0] = MM(0, 2); w->bma[1] = MM(0, 4); w->bma[2] = MM(1, 2); w->bma[3] = MM(1, 4);
    w->bmb[0] = MM(0, 3); w->bmb[1] = MM(0, 5); w->bmb[2] = MM(1, 3); w->bmb[3] = MM(1, 5);
    /* Schur complement S = M_ss - M_sa G_a - M_sb G_b */
    s00 = MM(0, 0) - (w->bma[0] * w->bga[0] + w->bma[1] * w->bga[2]) - (w->bmb[0] * w->bgb[0] + w->bmb[1] * w->bgb[2]);
    s01 = MM(0, 1) - (w->bma[0] * w->bga[1] + w->bma[1] * w->bga[3]) - (w->bmb[0] * w->bgb[1] + w->bmb[1] * w->bgb[3]);
    s10 = MM(1, 0) - (w->bma[2] * w->bga[0] + w->bma[3] * w->bga[2]) - (w->bmb[2] * w->bgb[0] + w->bmb[3] * w->bgb[2]);
    s11 = MM(1, 1) - (w->bma[2] * w->bga[1] + w->bma[3] * w->bga[3]) - (w->bmb[2] * w->bgb[1] + w->bmb[3] * w->bgb[3]);
    return inv2(s00, s01, s10, s11, w->bsi);
}

/* inlined into the stages' solve (four a step): the call cost a tenth of the solve */
static inline PLANT_ALWAYS_INLINE void block_solve(const PlantSolverWork *w, double *b) {
    const double *ia = w->bia, *ib = w->bib, *ga = w->bga, *gb = w->bgb, *ma = w->bma, *mb = w->bmb,
                 *si = w->bsi;
    double ya0 = ia[0] * b[2] + ia[1] * b[4], ya1 = ia[2] * b[2] + ia[3] * b[4];
    double yb0 = ib[0] * b[3] + ib[1] * b[5], yb1 = ib[2] * b[3] + ib[3] * b[5];
    double r0 = b[0] - (ma[0] * ya0 + ma[1] * ya1) - (mb[0] * yb0 + mb[1] * yb1);
    double r1 = b[1] - (ma[2] * ya0 + ma[3] * ya1) - (mb[2] * yb0 + mb[3] * yb1);
    double x0 = si[0] * r0 + si[1] * r1, x1 = si[2] * r0 + si[3] * r1;
    b[0] = x0;
    b[1] = x1;
    b[2] = ya0 - (ga[0] * x0 + ga[1] * x1);
    b[4] = ya1 - (ga[2] * x0 + ga[3] * x1);
    b[3] = yb0 - (gb[0] * x0 + gb[1] * x1);
    b[5] = yb1 - (gb[2] * x0 + gb[3] * x1);
}
#endif

/* Factorise M = I dg - J (block-wise when the structure allows and the blocks are sound, else
 * the pivoted LU of M formed in w->M); 1 if singular. */
static int mat_factor(PlantSolverWork *w, const double *J, double dg) {
#if PLANT_BLOCK_LU
    w->blk_ok = !block_factor(w, J, dg);
    if (w->blk_ok) return 0;
#endif
    rb_newton_matrix(NX, J, dg, w->M);
    return rb_lu_factor(NX, w->M, w->piv);
}

/* b <- M^-1 b with the factorisation of mat_factor */
static void mat_solve(const PlantSolverWork *w, double *b) {
    double x[NX];
#if PLANT_BLOCK_LU
    if (w->blk_ok) { block_solve(w, b); return; }
#endif
    rb_lu_solve(NX, w->M, w->piv, b, x);
}

#define STEP_EVAL 1
#define STEP_SINGULAR 2

/* What the core's callbacks need: the solver, the input and the parameters of this step. */
typedef struct {
    PlantSolverState *s;
    PlantSolverWork *w;
    double u;
    const double *p;
} StepCtx;

/* f at a stage (the input is held over the communication step: f does not depend on t) */
static inline PLANT_ALWAYS_INLINE int stage_rhs(void *ctx, double t, const double *z, double *out) {
    StepCtx *c = (StepCtx *)ctx;
    (void)t;
    if (eval_f(c->w, z, c->u, c->p, out)) return STEP_EVAL;
    c->s->n_f++;
    return 0;
}

/* A Rosenbrock method: the LU (or block) factorisation of this step's Newton matrix. */
static void stage_solve_lu(void *ctx, double *b) { mat_solve(((StepCtx *)ctx)->w, b); }

/* b <- Winv b (column-major): the W-methods' kept inverse of the Newton matrix */
static void stage_solve_inverse(void *ctx, double *b) {
    const double *Winv = ((StepCtx *)ctx)->s->Winv;
    double x[NX];
    int i, j;
    UNROLL for (i = 0; i < NX; ++i) x[i] = 0.0;
    UNROLL for (j = 0; j < NX; ++j) {
        const double *col = Winv + j * NX;
        double bj = b[j];
        UNROLL for (i = 0; i < NX; ++i) x[i] += col[i] * bj;
    }
    UNROLL for (i = 0; i < NX; ++i) b[i] = x[i];
}

/* The Newton matrix I/(h gamma) - s->J factorised (mat_factor); for a W-method also its
 * inverse s->Winv, kept with J while the step size stays h (s->h_w). 1 if singular. */
static int factor_w(PlantSolverState *s, PlantSolverWork *w, double h) {
    int i, j;
    s->h_w = 0.0;
    if (mat_factor(w, s->J, 1.0 / (h * METHOD.gamma))) return 1;
    if (JAC_MAX_AGE == 1) { s->n_fact++; return 0; }   /* h_w stays 0: not kept */
    for (j = 0; j < NX; ++j) {
        double *col = s->Winv + j * NX;
        UNROLL for (i = 0; i < NX; ++i) col[i] = i == j ? 1.0 : 0.0;
        mat_solve(w, col);
    }
    if (!finite_vec(s->Winv, NX * NX)) return 1;
    s->h_w = h;
    s->n_fact++;
    return 0;
}

/* f(z0) into w->k[5], with a new Jacobian when the kept one is too old or missing. */
static int begin_step(PlantSolverState *s, PlantSolverWork *w, double u, const double *p) {
    double *f0 = w->k[5];
    if (rb_need_jacobian(s->jac_age, JAC_MAX_AGE)) {
        s->h_w = 0.0;
        s->jac_age = -1;
        if (eval_fj(w, s->z, u, p, f0, s->J)) return STEP_EVAL;
        s->n_f++; s->n_jac++;
        s->jac_age = 0;
    } else {
        if (eval_f(w, s->z, u, p, f0)) return STEP_EVAL;
        s->n_f++;
    }
    return 0;
}

/* One step of size h from s->z with f(z0) in w->k[5] (the core's rb_step; RODAS4, which needs
 * all six k, saves f(z0) before its last stage overwrites k[5]). On success w->znew holds the
 * solution and *err the scaled RMS error estimate. Returns STEP_EVAL when the model cannot be
 * evaluated (or the new state is not finite) and STEP_SINGULAR when the matrix is singular; the
 * caller then reduces h and, if that does not help, reports which of the two it was. */
static int method_step(PlantSolverState *s, PlantSolverWork *w, double u, const double *p, double h,
                       double *err) {
    StepCtx ctx;
    RbStepWork sw;
    const double *f0 = w->k[5];
    double f0_kept[NX], e[NX];
    int i, r;
    if (h != s->h_w && factor_w(s, w, h)) return STEP_SINGULAR;
    ctx.s = s; ctx.w = w; ctx.u = u; ctx.p = p;
    if (METHOD.stages == RB_MAX_STAGES) { memcpy(f0_kept, w->k[5], sizeof f0_kept); f0 = f0_kept; }
    for (i = 0; i < RB_MAX_STAGES; ++i) sw.k[i] = w->k[i];
    sw.y = w->y;
    sw.f = w->f;
    r = rb_step(&METHOD, NX, &ctx, stage_rhs, JAC_MAX_AGE == 1 ? stage_solve_lu : stage_solve_inverse, 0.0,
                s->z, f0, NULL, h, &sw, w->znew, e);
    if (METHOD.stages == RB_MAX_STAGES) memcpy(w->k[5], f0_kept, sizeof f0_kept);
    if (r) return r;
    *err = rb_err_norm(NX, e, s->z, w->znew, s->rtol, s->atol, NULL);
    if (!isfinite(*err) || !finite_vec(w->znew, NX)) return STEP_EVAL;
    return 0;
}

int plant_integrate(PlantSolverState *s, PlantSolverWork *w, double u, const double *p, unsigned long p_gen,
                    double H) {
    double t = 0.0, h, err;
    long steps = 0;
    int last_bad = 0;      /* why the last attempt failed (STEP_*) */
    int need_begin = 1;    /* f(z0) (and J) still to be evaluated at this z0 */
    RbControl ctl = {0, 0};

    if (!(H > 0.0)) return PLANT_OK;
    w->fail_dt = 0.0;
    if (eval_pre(w, u, p, p_gen)) return PLANT_ERR_EVAL;
    h = s->h_next > 0.0 ? s->h_next : H;
    while (t < H) {
        int clipped, bad;
        double hs = rb_trial_step(h, H - t, &clipped);
        if (hs < 1e-14 * (H > 1.0 ? H : 1.0) || hs < 1e-15) {
            w->fail_dt = t;
            /* report what made the steps shrink, not the underflow it led to */
            return last_bad == STEP_EVAL ? PLANT_ERR_EVAL
                 : last_bad == STEP_SINGULAR ? PLANT_ERR_SINGULAR : PLANT_ERR_STEPSIZE;
        }
        if (++steps > s->max_steps) { w->fail_dt = t; return PLANT_ERR_MAXSTEPS; }

        bad = need_begin ? begin_step(s, w, u, p) : 0;
        if (!bad) {
            need_begin = 0;
            bad = method_step(s, w, u, p, hs, &err);
        }
        if (bad) {             /* evaluation failed or singular: shrink hard and retry */
            s->n_rejected++;
            h = rb_failed(&ctl, hs);
            last_bad = bad;
            if (rb_renew_after_reject(s->jac_age)) { s->jac_age = JAC_MAX_AGE; need_begin = 1; }
            if (h < 1e-15) {
                w->fail_dt = t;
                return bad == STEP_EVAL ? PLANT_ERR_EVAL : PLANT_ERR_SINGULAR;
            }
            continue;
        }
        last_bad = 0;
        if (err <= 1.0) {
            memcpy(s->z, w->znew, sizeof(s->z));
            t = (clipped ? H : t + hs);
            s->n_steps++;
            s->jac_age++;
            need_begin = 1;
            h = rb_accepted(&ctl, &METHOD, h, hs, clipped, err);
        } else {
            s->n_rejected++;
            if (rb_renew_after_reject(s->jac_age)) {   /* same h, new J */
                ctl.last_failed = 1;
                s->jac_age = JAC_MAX_AGE;
                need_begin = 1;
                h = hs;
                continue;
            }
            h = rb_rejected(&ctl, &METHOD, hs, err);
        }
    }
    s->h_next = h;
    return PLANT_OK;
}
