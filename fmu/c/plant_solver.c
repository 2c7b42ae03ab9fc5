/*
 * plant_solver.c -- RODAS4 Rosenbrock integrator with step-size control (see plant_solver.h).
 *
 * Coefficients: Hairer & Wanner (1996), sec. IV.7, method RODAS in the formulation
 *   (I/(h*gamma) - J) k_i = f(z0 + sum_{j<i} a_ij k_j) + sum_{j<i} (c_ij / h) k_j,
 *   z1 = z0 + sum_j m_j k_j,   err = k_6,
 * as used in Hairer's rodas.f and in KPP's Rosenbrock integrator (Sandu et al.).
 */
#include <math.h>
#include <string.h>

#include "glibc_compat.h"

#include "plant_model.h"
#include "plant_solver.h"

#define NX PLANT_NX

static const double GAMMA = 0.25;
/* a_ij, i = 2..6 (row-wise, strictly lower triangle) */
static const double A21 = 1.544;
static const double A31 = 0.9466785280815826, A32 = 0.2557011698983284;
static const double A41 = 3.314825187068521, A42 = 2.896124015972201, A43 = 0.9986419139977817;
static const double A51 = 1.221224509226641, A52 = 6.019134481288629, A53 = 12.53708332932087,
                    A54 = -0.6878860361058950;
/* a_6j = a_5j, a_65 = 1; m_j = a_6j, m_6 = 1 (stiffly accurate) */
static const double C21 = -5.6688;
static const double C31 = -2.430093356833875, C32 = -0.2063599157091915;
static const double C41 = -0.1073529058151375, C42 = -9.594562251023355, C43 = -20.47028614809616;
static const double C51 = 7.496443313967647, C52 = -10.24680431464352, C53 = -33.99990352819905,
                    C54 = 11.70890893206160;
static const double C61 = 8.083246795921522, C62 = -7.981132988064893, C63 = -31.52159432874371,
                    C64 = 16.31930543123136, C65 = -6.058818238834054;

static const double FAC_MIN = 0.2, FAC_MAX = 6.0, SAFETY = 0.9;

void plant_solver_init(PlantSolverState *s, const double *z0) {
    memcpy(s->z, z0, sizeof(s->z));
    s->h_next = 0.0;
    s->n_steps = s->n_rejected = s->n_f = s->n_jac = 0;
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

static int finite_vec(const double *v, int n) {
    int i;
    for (i = 0; i < n; ++i) if (!isfinite(v[i])) return 0;
    return 1;
}

static int eval_pre(PlantSolverWork *w, double u, const double *p) {
    w->arg[0] = &u; w->arg[1] = p;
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

int plant_outputs(PlantSolverWork *w, const double *z, double u, const double *p, double *y) {
    w->arg[0] = z; w->arg[1] = &u; w->arg[2] = p;
    w->res[0] = y;
    if (plant_h(w->arg, w->res, w->iw, w->w, 0)) return PLANT_ERR_EVAL;
    return finite_vec(y, PLANT_NY) ? PLANT_OK : PLANT_ERR_EVAL;
}

/* LU factorisation with partial pivoting of the column-major NX x NX matrix M, in place. */
static int lu_factor(double *M, int *piv) {
    int i, j, k, p;
    for (k = 0; k < NX; ++k) {
        double amax = fabs(M[k + k * NX]);
        p = k;
        for (i = k + 1; i < NX; ++i) {
            double a = fabs(M[i + k * NX]);
            if (a > amax) { amax = a; p = i; }
        }
        piv[k] = p;
        if (amax == 0.0 || !isfinite(amax)) return 1;
        if (p != k) {
            for (j = 0; j < NX; ++j) {
                double t = M[k + j * NX]; M[k + j * NX] = M[p + j * NX]; M[p + j * NX] = t;
            }
        }
        {
            double inv = 1.0 / M[k + k * NX];
            for (i = k + 1; i < NX; ++i) M[i + k * NX] *= inv;
        }
        for (j = k + 1; j < NX; ++j) {
            double mkj = M[k + j * NX];
            if (mkj != 0.0)
                for (i = k + 1; i < NX; ++i) M[i + j * NX] -= M[i + k * NX] * mkj;
        }
    }
    return 0;
}

static void lu_solve(const double *M, const int *piv, double *b) {
    int i, k;
    for (k = 0; k < NX; ++k) {
        int p = piv[k];
        if (p != k) { double t = b[k]; b[k] = b[p]; b[p] = t; }
    }
    for (k = 0; k < NX; ++k) {            /* L y = b (unit diagonal) */
        double bk = b[k];
        for (i = k + 1; i < NX; ++i) b[i] -= M[i + k * NX] * bk;
    }
    for (k = NX - 1; k >= 0; --k) {       /* U x = y */
        b[k] /= M[k + k * NX];
        {
            double bk = b[k];
            for (i = 0; i < k; ++i) b[i] -= M[i + k * NX] * bk;
        }
    }
}

/* One RODAS4 step of size h from s->z; on success w->znew holds the solution and *err the
 * scaled RMS error estimate. Returns STEP_EVAL when the model cannot be evaluated (or the new
 * state is not finite) and STEP_SINGULAR when the matrix is singular; the caller then reduces h
 * and, if that does not help, reports which of the two it was. */
#define STEP_EVAL 1
#define STEP_SINGULAR 2
static int rodas_step(PlantSolverState *s, PlantSolverWork *w, double u, const double *p, double h,
                      double *err) {
    const double *z0 = s->z;
    double *k1 = w->k[0], *k2 = w->k[1], *k3 = w->k[2], *k4 = w->k[3], *k5 = w->k[4], *k6 = w->k[5];
    double *y = w->y, *f = w->f;
    double ih = 1.0 / h, d = 1.0 / (h * GAMMA), e2 = 0.0;
    int i;

    if (eval_fj(w, z0, u, p, k1, w->J)) return STEP_EVAL;   /* k1 <- f(z0) */
    s->n_f++; s->n_jac++;
    for (i = 0; i < NX * NX; ++i) w->M[i] = -w->J[i];
    for (i = 0; i < NX; ++i) w->M[i + i * NX] += d;
    if (lu_factor(w->M, w->piv)) return STEP_SINGULAR;

    /* stage 1 */
    lu_solve(w->M, w->piv, k1);
    /* stage 2 */
    for (i = 0; i < NX; ++i) y[i] = z0[i] + A21 * k1[i];
    if (eval_f(w, y, u, p, f)) return STEP_EVAL;
    for (i = 0; i < NX; ++i) k2[i] = f[i] + ih * (C21 * k1[i]);
    lu_solve(w->M, w->piv, k2);
    /* stage 3 */
    for (i = 0; i < NX; ++i) y[i] = z0[i] + A31 * k1[i] + A32 * k2[i];
    if (eval_f(w, y, u, p, f)) return STEP_EVAL;
    for (i = 0; i < NX; ++i) k3[i] = f[i] + ih * (C31 * k1[i] + C32 * k2[i]);
    lu_solve(w->M, w->piv, k3);
    /* stage 4 */
    for (i = 0; i < NX; ++i) y[i] = z0[i] + A41 * k1[i] + A42 * k2[i] + A43 * k3[i];
    if (eval_f(w, y, u, p, f)) return STEP_EVAL;
    for (i = 0; i < NX; ++i) k4[i] = f[i] + ih * (C41 * k1[i] + C42 * k2[i] + C43 * k3[i]);
    lu_solve(w->M, w->piv, k4);
    /* stage 5 */
    for (i = 0; i < NX; ++i) y[i] = z0[i] + A51 * k1[i] + A52 * k2[i] + A53 * k3[i] + A54 * k4[i];
    if (eval_f(w, y, u, p, f)) return STEP_EVAL;
    for (i = 0; i < NX; ++i) k5[i] = f[i] + ih * (C51 * k1[i] + C52 * k2[i] + C53 * k3[i] + C54 * k4[i]);
    lu_solve(w->M, w->piv, k5);
    /* stage 6: y6 = y5 + k5 (= embedded order-3 solution) */
    for (i = 0; i < NX; ++i) y[i] += k5[i];
    if (eval_f(w, y, u, p, f)) return STEP_EVAL;
    for (i = 0; i < NX; ++i)
        k6[i] = f[i] + ih * (C61 * k1[i] + C62 * k2[i] + C63 * k3[i] + C64 * k4[i] + C65 * k5[i]);
    lu_solve(w->M, w->piv, k6);
    s->n_f += 5;

    for (i = 0; i < NX; ++i) {
        double zn = y[i] + k6[i];
        double sc = s->atol + s->rtol * fmax(fabs(z0[i]), fabs(zn));
        double r = k6[i] / sc;
        w->znew[i] = zn;
        e2 += r * r;
    }
    *err = sqrt(e2 / NX);
    if (!isfinite(*err) || !finite_vec(w->znew, NX)) return STEP_EVAL;
    return 0;
}

int plant_integrate(PlantSolverState *s, PlantSolverWork *w, double u, const double *p, double H) {
    double t = 0.0, h, err;
    long steps = 0;
    int last_failed = 0, last_bad = 0;   /* last_bad: why the last attempt failed (STEP_*) */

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

        bad = rodas_step(s, w, u, p, hs, &err);
        if (bad) {             /* evaluation failed or singular: shrink hard and retry */
            s->n_rejected++;
            h = 0.1 * hs;
            last_failed = 1;
            last_bad = bad;
            if (h < 1e-15) {
                w->fail_dt = t;
                return bad == STEP_EVAL ? PLANT_ERR_EVAL : PLANT_ERR_SINGULAR;
            }
            continue;
        }
        fac = err > 0.0 ? SAFETY * pow(err, -0.25) : FAC_MAX;
        if (fac > FAC_MAX) fac = FAC_MAX;
        if (fac < FAC_MIN) fac = FAC_MIN;
        last_bad = 0;
        if (err <= 1.0) {
            memcpy(s->z, w->znew, sizeof(s->z));
            t = (clipped ? H : t + hs);
            s->n_steps++;
            if (last_failed && fac > 1.0) fac = 1.0;   /* no growth right after a rejection */
            last_failed = 0;
            h = hs * fac;
        } else {
            s->n_rejected++;
            last_failed = 1;
            h = hs * fac;
        }
    }
    s->h_next = h;
    return PLANT_OK;
}
