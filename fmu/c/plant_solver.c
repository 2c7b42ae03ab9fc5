/*
 * plant_solver.c -- Rosenbrock integrators with step-size control (see plant_solver.h).
 *
 * All methods are written in the form of Hairer's rodas.f (and of fmu/c/me_driver.c):
 *   (I/(h*gamma) - W) k_i = f(z0 + sum_{j<i} a_ij k_j) + sum_{j<i} (c_ij / h) k_j,
 *   z1 = z0 + sum_j m_j k_j,   err = sum_j e_j k_j,
 * with W = df/dz(z0) for RODAS4 and W = a kept df/dz for the W-methods. The W-methods'
 * coefficients were converted from the (alpha, Gamma, b, b_hat) form of Rang & Angermann / PETSc:
 * a = alpha Gamma^-1, c = diag(1/gamma) - Gamma^-1, m = b Gamma^-1, e = (b - b_hat) Gamma^-1
 * (tests/test_fmu_solver.py repeats the conversion).
 */
#include <float.h>
#include <math.h>
#include <string.h>

#include "glibc_compat.h"

#include "plant_model.h"
#include "plant_solver.h"

#define NX PLANT_NX

/* PLANT_NX and the stage count are compile-time constants: have GCC unroll the small loops of
 * the linear algebra and the stages completely (-O2 does not; measured in issue 15). Other
 * compilers ignore the pragma. */
#if defined(__GNUC__) && !defined(__clang__) && (__GNUC__ >= 8)
#define UNROLL _Pragma("GCC unroll 8")
#else
#define UNROLL
#endif

static const double FAC_MIN = 0.2, FAC_MAX = 6.0, SAFETY = 0.9;

#if PLANT_SOLVER == PLANT_SOLVER_RODAS4
/* ---- RODAS4: Hairer & Wanner (1996), sec. IV.7, as in rodas.f and KPP (Sandu et al.) ---- */
#include "rodas4.h"
#define ERR_ORDER 4
#define METHOD_NAME "rodas4"
#else
#if PLANT_SOLVER == PLANT_SOLVER_RA3PW
/* ---- ROS3PW (Rang & Angermann 2005; PETSc TSROSWRA3PW): 3 stages, order 3(2) ------------ */
#define W_S 3
static const double W_G = 7.8867513459481287e-01;          /* (3 + sqrt(3)) / 6 */
static const double W_A[W_S][W_S] = {{0, 0, 0},
                                     {2.0, 0, 0},
                                     {6.3397459621556140e-01, 0, 0}};
static const double W_C[W_S][W_S] = {{0, 0, 0},
                                     {-2.5358983848622456e+00, 0, 0},
                                     {-1.6274047358083552e+00, -2.7451905283832906e-01, 0}};
static const double W_M[W_S] = {1.6339745962155614e+00, 2.9422863405994787e-01, 1.0717967697244908e+00};
static const double W_E[W_S] = {-3.6047190431930370e-01, -3.6047190431930370e-01, 0.0};
#define METHOD_NAME "ra3pw"
#elif PLANT_SOLVER == PLANT_SOLVER_LSTAB
/* ---- ROS4 L-stable (Hairer & Wanner 1996, sec. IV.7, Table 7.2, "L-stable method";
 * coefficients of Hairer's ros4.f, METH = 5): a Rosenbrock method (exact df/dz at every step) of
 * order 4 with an embedded order-3 solution, L-stable, 4 stages of which the last two share their
 * argument (a_4j = a_3j): three evaluations of f per step, four solves ---------------------- */
#define W_S 4
#define W_EXACT 1
static const double W_G = 0.57282;
static const double W_A[W_S][W_S] = {{0, 0, 0, 0},
                                     {2.0, 0, 0, 0},
                                     {1.867943637803922, 0.2344449711399156, 0, 0},
                                     {1.867943637803922, 0.2344449711399156, 0, 0}};
static const double W_C[W_S][W_S] = {{0, 0, 0, 0},
                                     {-7.137615036412310, 0, 0, 0},
                                     {2.580708087951457, 0.6515950076447975, 0, 0},
                                     {-2.137148994382534, -0.3214669691237626, -0.6949742501781779, 0}};
static const double W_M[W_S] = {2.255570073418735, 0.2870493262186792, 0.4353179431840180, 1.093502252409163};
static const double W_E[W_S] = {-0.2815431932141155, -0.07276199124938920, -0.1082196201495311, -1.093502252409163};
static const int W_SAME[W_S] = {0, 0, 0, 1};
#define METHOD_NAME "ros4l"
#else
/* ---- ROS34PW2 (Rang & Angermann 2005; PETSc TSROSWRA34PW2): 4 stages, order 3(2) -------- */
#define W_S 4
static const double W_G = 4.3586652150845900e-01;
static const double W_A[W_S][W_S] = {{0, 0, 0, 0},
                                     {2.0000000000000004e+00, 0, 0, 0},
                                     {1.4192173174557652e+00, -2.5923221167296980e-01, 0, 0},
                                     {4.1847604823191610e+00, -2.8519201735549600e-01, 2.2942803602790423e+00, 0}};
static const double W_C[W_S][W_S] = {{0, 0, 0, 0},
                                     {-4.5885607205580840e+00, 0, 0, 0},
                                     {-4.1847604823191610e+00, 2.8519201735549600e-01, 0, 0},
                                     {-6.3681792001283600e+00, -6.7956209444668370e+00, 2.8700986043310550e+00, 0}};
static const double W_M[W_S] = {4.1847604823191630e+00, -2.8519201735549543e-01, 2.2942803602790423e+00, 1.0};
static const double W_E[W_S] = {2.7774994764796860e-01, -1.4032398951759992e+00, 1.7726301276675510e+00, 0.5};
#define METHOD_NAME "ra34pw2"
#endif
#ifndef W_EXACT
#define W_EXACT 0
static const int W_SAME[W_S] = {0};
#endif
#if W_EXACT
/* order 4 with an order-3 estimate: err ~ h^4; a new df/dz at every step */
#define ERR_ORDER 4
#ifndef JAC_MAX_AGE
#define JAC_MAX_AGE 1
#endif
#else
/* order 3 with an order-2 estimate: err ~ h^3 */
#define ERR_ORDER 3
/* Steps with one Jacobian before a new one is evaluated (a rejected step with an older Jacobian
 * also gets a new one). */
#ifndef JAC_MAX_AGE
#define JAC_MAX_AGE 20
#endif
#endif
#endif

const char *plant_solver_name(void) { return METHOD_NAME; }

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

/* 1 if every v[i] is finite: |v| <= DBL_MAX is false for an infinite v and for NaN (branch-free).
 * Not the sum of v * 0.0, which a compiler may fold away under relaxed FP flags (it did with
 * -fno-signed-zeros, issue 15): this one holds under any flags short of -ffinite-math-only. */
static int finite_vec_exact(const double *v, int n) {
    int ok = 1, i;
    for (i = 0; i < n; ++i) ok &= fabs(v[i]) <= DBL_MAX;
    return ok;
}

/* The fast test first: a sum with an Inf or NaN term is not finite, so a finite sum (four
 * independent partial sums, no long dependency chain) proves every term finite; only a sum that
 * overflowed is checked term by term. */
static int finite_vec(const double *v, int n) {
    double s0 = 0.0, s1 = 0.0, s2 = 0.0, s3 = 0.0;
    int i;
    for (i = 0; i + 3 < n; i += 4) { s0 += v[i]; s1 += v[i + 1]; s2 += v[i + 2]; s3 += v[i + 3]; }
    for (; i < n; ++i) s0 += v[i];
    if (fabs((s0 + s1) + (s2 + s3)) <= DBL_MAX) return 1;
    return finite_vec_exact(v, n);
}

/* (u, p)-only terms; the p-only ones are recomputed only when p differs from the last call's. */
static int eval_pre(PlantSolverWork *w, double u, const double *p) {
    if (!w->d_valid || memcmp(w->d_p, p, sizeof w->d_p) != 0) {
        w->d_valid = 0;
        w->arg[0] = p;
        w->res[0] = w->d;
        if (plant_ppre(w->arg, w->res, w->iw, w->w, 0)) return 1;
        if (!finite_vec(w->d, PLANT_ND)) return 1;
        memcpy(w->d_p, p, sizeof w->d_p);
        w->d_valid = 1;
    }
    w->arg[0] = &u; w->arg[1] = w->d; w->arg[2] = p;
    w->res[0] = w->c;
    if (plant_pre(w->arg, w->res, w->iw, w->w, 0)) return 1;
    return !finite_vec(w->c, PLANT_NC);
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

int plant_rhs(PlantSolverWork *w, const double *z, double u, const double *p, double *zdot) {
    if (eval_pre(w, u, p)) return PLANT_ERR_EVAL;
    return eval_f(w, z, u, p, zdot) ? PLANT_ERR_EVAL : PLANT_OK;
}

int plant_rhs_unchecked(PlantSolverWork *w, const double *z, double u, const double *p, double *zdot) {
    int i;
    if (eval_pre(w, u, p)) {   /* a non-finite (u, p) term: the derivatives are not finite either */
        for (i = 0; i < NX; ++i) zdot[i] = NAN;
        return PLANT_OK;
    }
    w->arg[0] = z; w->arg[1] = w->c; w->arg[2] = &u; w->arg[3] = p;
    w->res[0] = zdot;
    return plant_f(w->arg, w->res, w->iw, w->w, 0) ? PLANT_ERR_EVAL : PLANT_OK;
}

int plant_outputs(PlantSolverWork *w, const double *z, double u, const double *p, double *y) {
    w->arg[0] = z; w->arg[1] = &u; w->arg[2] = p;
    w->res[0] = y;
    if (plant_h(w->arg, w->res, w->iw, w->w, 0)) return PLANT_ERR_EVAL;
    return finite_vec(y, PLANT_NY) ? PLANT_OK : PLANT_ERR_EVAL;
}

/* LU factorisation with partial pivoting of the column-major NX x NX matrix M, in place, with the
 * reciprocals of the pivots on the diagonal; perm[i] is the row of the original matrix that ends
 * up in row i (the row swaps applied in order). */
static int lu_factor(double *M, int *perm) {
    int i, j, k, p;
    UNROLL for (i = 0; i < NX; ++i) perm[i] = i;
    UNROLL for (k = 0; k < NX; ++k) {
        double amax = fabs(M[k + k * NX]);
        p = k;
        UNROLL for (i = k + 1; i < NX; ++i) {
            double a = fabs(M[i + k * NX]);
            if (a > amax) { amax = a; p = i; }
        }
        if (amax == 0.0 || !isfinite(amax)) return 1;
        if (p != k) {
            int q = perm[k]; perm[k] = perm[p]; perm[p] = q;
            UNROLL for (j = 0; j < NX; ++j) {
                double t = M[k + j * NX]; M[k + j * NX] = M[p + j * NX]; M[p + j * NX] = t;
            }
        }
        {
            double inv = 1.0 / M[k + k * NX];
            UNROLL for (i = k + 1; i < NX; ++i) M[i + k * NX] *= inv;
            M[k + k * NX] = inv;   /* lu_solve multiplies by the reciprocal */
        }
        UNROLL for (j = k + 1; j < NX; ++j) {
            double mkj = M[k + j * NX];
            UNROLL for (i = k + 1; i < NX; ++i) M[i + j * NX] -= M[i + k * NX] * mkj;
        }
    }
    return 0;
}

/* b <- M^-1 b with the factorisation of lu_factor; the right-hand side is worked on in a local
 * copy, which the compiler keeps in registers. */
static void lu_solve(const double *M, const int *perm, double *b) {
    double x[NX];
    int i, k;
    UNROLL for (i = 0; i < NX; ++i) x[i] = b[perm[i]];
    UNROLL for (k = 0; k < NX; ++k) {            /* L y = P b (unit diagonal) */
        double bk = x[k];
        UNROLL for (i = k + 1; i < NX; ++i) x[i] -= M[i + k * NX] * bk;
    }
    UNROLL for (k = NX - 1; k >= 0; --k) {       /* U x = y */
        double bk = x[k] * M[k + k * NX];
        x[k] = bk;
        UNROLL for (i = 0; i < k; ++i) x[i] -= M[i + k * NX] * bk;
    }
    UNROLL for (i = 0; i < NX; ++i) b[i] = x[i];
}

/* ---- Block factorisation of M = I/(h gamma) - J for the arm and two chambers ---------------
 * PLANT_BLOCK_LU (set by fmu/ccode.py when the Jacobian's structure allows it): states
 * 0 beta, 1 omega, 2 p_a, 3 p_b, 4 T_a, 5 T_b, where chamber A (2, 4) and chamber B (3, 5) do not
 * depend on each other, so the chamber part of M is block diagonal. M is eliminated block-wise:
 * the two 2x2 chamber blocks, then the 2x2 Schur complement on (beta, omega); 60 % of the
 * operations of the pivoted 6x6 LU (issue 15). A 2x2 block whose determinant cancels (more than 8
 * digits) sends the factorisation to lu_factor, so nothing is lost in accuracy or robustness. */
#if PLANT_BLOCK_LU
#define MM(i, j) M[(i) + (j) * NX]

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

static int block_factor(PlantSolverWork *w) {
    const double *M = w->M;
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

static void block_solve(const PlantSolverWork *w, double *b) {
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

/* Factorise w->M (block-wise when the structure allows and the blocks are sound, else the
 * pivoted LU in place); 1 if singular. */
static int mat_factor(PlantSolverWork *w) {
#if PLANT_BLOCK_LU
    w->blk_ok = !block_factor(w);
    if (w->blk_ok) return 0;
#endif
    return lu_factor(w->M, w->piv);
}

/* b <- M^-1 b with the factorisation of mat_factor */
static void mat_solve(const PlantSolverWork *w, double *b) {
#if PLANT_BLOCK_LU
    if (w->blk_ok) { block_solve(w, b); return; }
#endif
    lu_solve(w->M, w->piv, b);
}

#define STEP_EVAL 1
#define STEP_SINGULAR 2

/* scaled RMS norm of the error estimate e against z0 and the new solution zn */
static double err_norm(const PlantSolverState *s, const double *z0, const double *zn, const double *e) {
    double e2 = 0.0;
    int i;
    UNROLL for (i = 0; i < NX; ++i) {
        double sc = s->atol + s->rtol * fmax(fabs(z0[i]), fabs(zn[i]));
        double r = e[i] / sc;
        e2 += r * r;
    }
    return sqrt(e2 / NX);
}

#if PLANT_SOLVER == PLANT_SOLVER_RODAS4
/* One RODAS4 step of size h from s->z; on success w->znew holds the solution and *err the
 * scaled RMS error estimate. Returns STEP_EVAL when the model cannot be evaluated (or the new
 * state is not finite) and STEP_SINGULAR when the matrix is singular; the caller then reduces h
 * and, if that does not help, reports which of the two it was. */
static int method_step(PlantSolverState *s, PlantSolverWork *w, double u, const double *p, double h,
                       double *err) {
    const double *z0 = s->z;
    double *k1 = w->k[0], *k2 = w->k[1], *k3 = w->k[2], *k4 = w->k[3], *k5 = w->k[4], *k6 = w->k[5];
    double *y = w->y, *f = w->f;
    double ih = 1.0 / h, d = 1.0 / (h * GAMMA);
    int i;

    if (eval_fj(w, z0, u, p, k1, w->J)) return STEP_EVAL;   /* k1 <- f(z0) */
    s->n_f++; s->n_jac++; s->n_fact++;
    UNROLL for (i = 0; i < NX * NX; ++i) w->M[i] = -w->J[i];
    UNROLL for (i = 0; i < NX; ++i) w->M[i + i * NX] += d;
    if (mat_factor(w)) return STEP_SINGULAR;

    /* stage 1 */
    mat_solve(w, k1);
    /* stage 2 */
    UNROLL for (i = 0; i < NX; ++i) y[i] = z0[i] + A21 * k1[i];
    if (eval_f(w, y, u, p, f)) return STEP_EVAL;
    UNROLL for (i = 0; i < NX; ++i) k2[i] = f[i] + ih * (C21 * k1[i]);
    mat_solve(w, k2);
    /* stage 3 */
    UNROLL for (i = 0; i < NX; ++i) y[i] = z0[i] + A31 * k1[i] + A32 * k2[i];
    if (eval_f(w, y, u, p, f)) return STEP_EVAL;
    UNROLL for (i = 0; i < NX; ++i) k3[i] = f[i] + ih * (C31 * k1[i] + C32 * k2[i]);
    mat_solve(w, k3);
    /* stage 4 */
    UNROLL for (i = 0; i < NX; ++i) y[i] = z0[i] + A41 * k1[i] + A42 * k2[i] + A43 * k3[i];
    if (eval_f(w, y, u, p, f)) return STEP_EVAL;
    UNROLL for (i = 0; i < NX; ++i) k4[i] = f[i] + ih * (C41 * k1[i] + C42 * k2[i] + C43 * k3[i]);
    mat_solve(w, k4);
    /* stage 5 */
    UNROLL for (i = 0; i < NX; ++i) y[i] = z0[i] + A51 * k1[i] + A52 * k2[i] + A53 * k3[i] + A54 * k4[i];
    if (eval_f(w, y, u, p, f)) return STEP_EVAL;
    UNROLL for (i = 0; i < NX; ++i) k5[i] = f[i] + ih * (C51 * k1[i] + C52 * k2[i] + C53 * k3[i] + C54 * k4[i]);
    mat_solve(w, k5);
    /* stage 6: y6 = y5 + k5 (= embedded order-3 solution) */
    UNROLL for (i = 0; i < NX; ++i) y[i] += k5[i];
    if (eval_f(w, y, u, p, f)) return STEP_EVAL;
    UNROLL for (i = 0; i < NX; ++i)
        k6[i] = f[i] + ih * (C61 * k1[i] + C62 * k2[i] + C63 * k3[i] + C64 * k4[i] + C65 * k5[i]);
    mat_solve(w, k6);
    s->n_f += 5;

    UNROLL for (i = 0; i < NX; ++i) w->znew[i] = y[i] + k6[i];
    *err = err_norm(s, z0, w->znew, k6);
    if (!isfinite(*err) || !finite_vec(w->znew, NX)) return STEP_EVAL;
    return 0;
}

static int begin_step(PlantSolverState *s, PlantSolverWork *w, double u, const double *p) {
    (void)s; (void)w; (void)u; (void)p;
    return 0;
}

static int refresh_after_reject(PlantSolverState *s) { (void)s; return 0; }
#else
/* s->Winv <- (I/(h gamma) - s->J)^-1 (through the LU factorisation of w->M); for a method with
 * a new Jacobian at every step only the LU factorisation (w->M, w->piv). */
static int factor_w(PlantSolverState *s, PlantSolverWork *w, double h) {
    double d = 1.0 / (h * W_G);
    int i, j;
    UNROLL for (i = 0; i < NX * NX; ++i) w->M[i] = -s->J[i];
    UNROLL for (i = 0; i < NX; ++i) w->M[i + i * NX] += d;
    s->h_w = 0.0;
    if (mat_factor(w)) return 1;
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

/* b <- Winv b (column-major) */
static void w_solve(const double *Winv, double *b) {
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

/* f(z0) into w->f0 (= w->k[5]), with a new Jacobian when the kept one is too old or missing. */
static int begin_step(PlantSolverState *s, PlantSolverWork *w, double u, const double *p) {
    double *f0 = w->k[5];
    if (s->jac_age < 0 || s->jac_age >= JAC_MAX_AGE) {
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

/* After a rejected step: a new Jacobian at the same z0 if the kept one is an old one (1), else 0. */
static int refresh_after_reject(PlantSolverState *s) {
    if (s->jac_age > 0) { s->jac_age = JAC_MAX_AGE; return 1; }
    return 0;
}

/* One W-method step of size h from s->z with f(z0) in w->k[5] (same contract as RODAS4's). */
static int method_step(PlantSolverState *s, PlantSolverWork *w, double u, const double *p, double h,
                       double *err) {
    const double *z0 = s->z, *f0 = w->k[5];
    double ih = 1.0 / h, e[NX];
    int i, j, st;

    if (h != s->h_w && factor_w(s, w, h)) return STEP_SINGULAR;
    UNROLL for (st = 0; st < W_S; ++st) {
        double *ks = w->k[st];
        const double *fs = f0;
        if (st > 0 && W_SAME[st]) fs = w->f;
        else if (st > 0) {
            UNROLL for (i = 0; i < NX; ++i) {
                double y = z0[i];
                UNROLL for (j = 0; j < st; ++j) y += W_A[st][j] * w->k[j][i];
                w->y[i] = y;
            }
            if (eval_f(w, w->y, u, p, w->f)) return STEP_EVAL;
            s->n_f++;
            fs = w->f;
        }
        UNROLL for (i = 0; i < NX; ++i) {
            double c = 0.0;
            UNROLL for (j = 0; j < st; ++j) c += W_C[st][j] * w->k[j][i];
            ks[i] = fs[i] + ih * c;
        }
        if (JAC_MAX_AGE == 1) mat_solve(w, ks); else w_solve(s->Winv, ks);
    }
    UNROLL for (i = 0; i < NX; ++i) {
        double z1 = z0[i], ei = 0.0;
        UNROLL for (j = 0; j < W_S; ++j) { z1 += W_M[j] * w->k[j][i]; ei += W_E[j] * w->k[j][i]; }
        w->znew[i] = z1;
        e[i] = ei;
    }
    *err = err_norm(s, z0, w->znew, e);
    if (!isfinite(*err) || !finite_vec(w->znew, NX)) return STEP_EVAL;
    return 0;
}
#endif

int plant_integrate(PlantSolverState *s, PlantSolverWork *w, double u, const double *p, double H) {
    double t = 0.0, h, err;
    long steps = 0;
    int last_failed = 0, last_bad = 0;   /* last_bad: why the last attempt failed (STEP_*) */
    int need_begin = 1;                  /* f(z0) (and J) still to be evaluated at this z0 */

    if (!(H > 0.0)) return PLANT_OK;
    w->fail_dt = 0.0;
    if (eval_pre(w, u, p)) return PLANT_ERR_EVAL;
    h = s->h_next > 0.0 ? s->h_next : H;
    while (t < H) {
        double rest = H - t, hs, fac;
        int clipped = 0, bad;
        if (h >= rest * (1.0 - 1e-12)) { hs = rest; clipped = 1; } else hs = h;
        /* avoid a tiny last step: split the rest evenly instead */
        if (!clipped && hs > 0.5 * rest) hs = 0.5 * rest;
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
            h = 0.1 * hs;
            last_failed = 1;
            last_bad = bad;
            if (refresh_after_reject(s)) need_begin = 1;
            if (h < 1e-15) {
                w->fail_dt = t;
                return bad == STEP_EVAL ? PLANT_ERR_EVAL : PLANT_ERR_SINGULAR;
            }
            continue;
        }
#if ERR_ORDER == 4
        fac = err > 0.0 ? SAFETY / sqrt(sqrt(err)) : FAC_MAX;
#else
        fac = err > 0.0 ? SAFETY / cbrt(err) : FAC_MAX;
#endif
        if (fac > FAC_MAX) fac = FAC_MAX;
        if (fac < FAC_MIN) fac = FAC_MIN;
        last_bad = 0;
        if (err <= 1.0) {
            memcpy(s->z, w->znew, sizeof(s->z));
            t = (clipped ? H : t + hs);
            s->n_steps++;
#if PLANT_SOLVER != PLANT_SOLVER_RODAS4
            s->jac_age++;
#endif
            need_begin = 1;
            if (last_failed && fac > 1.0) fac = 1.0;   /* no growth right after a rejection */
            last_failed = 0;
            h = hs * fac;
        } else {
            s->n_rejected++;
            last_failed = 1;
            if (refresh_after_reject(s)) { need_begin = 1; h = hs; continue; }  /* same h, new J */
            h = hs * fac;
        }
    }
    s->h_next = h;
    return PLANT_OK;
}
