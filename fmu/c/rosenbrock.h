/*
 * rosenbrock.h -- the one Rosenbrock integrator core of the Co-Simulation FMUs' solver
 * (plant_solver.c) and of the Model Exchange driver (me_driver.c): the tableaus (each method once),
 * the LU factorisation, the Newton matrix, the stage loop, the error norm, the step-size
 * controller, the Jacobian-age rule and the root finder of the state-event location.
 *
 * All methods are written in the form of Hairer's rodas.f / ros4.f (Hairer & Wanner, "Solving
 * Ordinary Differential Equations II", 2nd ed., 1996, sec. IV.7):
 *   (I/(h gamma) - W) k_i = f(t0 + alpha_i h, x0 + sum_{j<i} a_ij k_j) + sum_{j<i} (c_ij / h) k_j
 *                           + h gamma_i f_t,
 *   x1 = x0 + sum_j m_j k_j,   err = sum_j e_j k_j,
 * with W = df/dx(x0) for the Rosenbrock methods and any matrix (a kept df/dx) for the W-methods;
 * f_t (explicit time dependence) is left out for autonomous systems (the CS plant, ME FMUs that
 * declare it). The W-methods' coefficients were converted from the (alpha, Gamma, b, b_hat) form of
 * Rang & Angermann / PETSc: a = alpha Gamma^-1, c = diag(1/gamma) - Gamma^-1, m = b Gamma^-1,
 * e = (b - b_hat) Gamma^-1; alpha_i and gamma_i are the row sums of alpha and Gamma
 * (tests/test_rosenbrock.py repeats the conversions and checks the order conditions).
 *
 * A header of static functions, so that each user compiles the core with its own sizes: define
 * RB_FIXED_N (the CS FMU: PLANT_NX) before including it to make the state dimension a compile-time
 * constant, which lets GCC unroll the small loops of the linear algebra and the stages completely
 * (-O2 does not; measured in issue 15); without it the dimension is the run-time argument n (the
 * ME driver). The model enters through two callbacks (rb_step): f(t, x) and the solve with the
 * caller's factorisation of the Newton matrix (the core's LU, the CS plant's block factorisation
 * or a kept inverse).
 */
#ifndef PNEUMO_ROSENBROCK_H
#define PNEUMO_ROSENBROCK_H

#include <float.h>
#include <math.h>

#ifdef RB_FIXED_N
#define RB_N(n) ((void)(n), RB_FIXED_N)   /* n is then only checked for its type */
#else
#define RB_N(n) (n)
#endif

#if defined(__GNUC__) && !defined(__clang__) && (__GNUC__ >= 8)
#define RB_UNROLL _Pragma("GCC unroll 8")
#else
#define RB_UNROLL
#endif

#define RB_MAX_STAGES 6

/* A Rosenbrock(-W) method in the form above. */
typedef struct {
    const char *name;
    int stages;
    int err_order;        /* err = O(h^err_order): the step factor is err^(-1/err_order) */
    int w_method;         /* order kept for any matrix in place of df/dx: J may be kept over steps */
    double gamma;
    double a[RB_MAX_STAGES][RB_MAX_STAGES];   /* a_ij, j < i */
    double c[RB_MAX_STAGES][RB_MAX_STAGES];   /* c_ij, j < i */
    double m[RB_MAX_STAGES];
    double e[RB_MAX_STAGES];
    double alpha[RB_MAX_STAGES];              /* stage times t0 + alpha_i h */
    double gam[RB_MAX_STAGES];                /* gamma_i of the h gamma_i f_t terms */
    int same_arg[RB_MAX_STAGES];              /* stage i has stage i-1's argument: f is reused */
    /* rodas.f's arithmetic for a stiffly accurate method with err = k_s: the last stage's
     * argument is the one before plus k_{s-1}, x1 = that argument + k_s (a, m and e above hold
     * the same numbers; this flag keeps the rounding of rodas.f) */
    int rodas_form;
} RbMethod;

/* RODAS4 (Hairer & Wanner 1996, sec. IV.7; rodas.f METH = 1, as in KPP's Rosenbrock integrator):
 * 6 stages, L-stable, stiffly accurate, order 4 with an embedded order-3 solution (err = k_6);
 * alpha_i, gamma_i: rodas.f's C2..C4, D1..D4 (alpha_5 = alpha_6 = 1, gamma_5 = gamma_6 = 0). */
static const RbMethod RB_RODAS4 = {
    "rodas4", 6, 4, 0, 0.25,
    {{0, 0, 0, 0, 0, 0},
     {1.544, 0, 0, 0, 0, 0},
     {0.9466785280815826, 0.2557011698983284, 0, 0, 0, 0},
     {3.314825187068521, 2.896124015972201, 0.9986419139977817, 0, 0, 0},
     {1.221224509226641, 6.019134481288629, 12.53708332932087, -0.6878860361058950, 0, 0},
     {1.221224509226641, 6.019134481288629, 12.53708332932087, -0.6878860361058950, 1.0, 0}},
    {{0, 0, 0, 0, 0, 0},
     {-5.6688, 0, 0, 0, 0, 0},
     {-2.430093356833875, -0.2063599157091915, 0, 0, 0, 0},
     {-0.1073529058151375, -9.594562251023355, -20.47028614809616, 0, 0, 0},
     {7.496443313967647, -10.24680431464352, -33.99990352819905, 11.70890893206160, 0, 0},
     {8.083246795921522, -7.981132988064893, -31.52159432874371, 16.31930543123136, -6.058818238834054, 0}},
    {1.221224509226641, 6.019134481288629, 12.53708332932087, -0.6878860361058950, 1.0, 1.0},
    {0, 0, 0, 0, 0, 1.0},
    {0, 0.386, 0.21, 0.63, 1.0, 1.0},
    {0.25, -0.1043, 0.1035, -0.3620000000000023e-01, 0, 0},
    {0, 0, 0, 0, 0, 0},
    1};

/* ROS4 L-stable (Hairer & Wanner 1996, sec. IV.7, Table 7.2, "L-stable method"; Hairer's ros4.f,
 * METH = 5): order 4 with an embedded order-3 solution, 4 stages of which the last two share
 * their argument (a_4j = a_3j): three evaluations of f per step, four solves. alpha_i, gamma_i:
 * ros4.f's A2X, A3X, C1X..C4X. */
static const RbMethod RB_ROS4L = {
    "ros4l", 4, 4, 0, 0.57282,
    {{0, 0, 0, 0},
     {2.0, 0, 0, 0},
     {1.867943637803922, 0.2344449711399156, 0, 0},
     {1.867943637803922, 0.2344449711399156, 0, 0}},
    {{0, 0, 0, 0},
     {-7.137615036412310, 0, 0, 0},
     {2.580708087951457, 0.6515950076447975, 0, 0},
     {-2.137148994382534, -0.3214669691237626, -0.6949742501781779, 0}},
    {2.255570073418735, 0.2870493262186792, 0.4353179431840180, 1.093502252409163},
    {-0.2815431932141155, -0.07276199124938920, -0.1082196201495311, -1.093502252409163},
    {0, 1.14564, 0.65521686381559, 0.65521686381559},
    {0.57282, -1.769193891319233, 0.7592633437920482, -0.1049021087100450},
    {0, 0, 0, 1},
    0};

/* ROS3PW (Rang & Angermann, BIT 45:761-787, 2005; PETSc TSROSWRA3PW): 3 stages, W-method of
 * order 3 with an embedded order-2 solution. */
static const RbMethod RB_RA3PW = {
    "ra3pw", 3, 3, 1, 7.8867513459481287e-01,   /* (3 + sqrt(3)) / 6 */
    {{0, 0, 0},
     {2.0, 0, 0},
     {6.3397459621556140e-01, 0, 0}},
    {{0, 0, 0},
     {-2.5358983848622456e+00, 0, 0},
     {-1.6274047358083552e+00, -2.7451905283832906e-01, 0}},
    {1.6339745962155614e+00, 2.9422863405994787e-01, 1.0717967697244908e+00},
    {-3.6047190431930370e-01, -3.6047190431930370e-01, 0.0},
    {0, 1.5773502691896257e+00, 5.0000000000000000e-01},
    {7.8867513459481287e-01, -7.8867513459481287e-01, -5.2831216351296883e-02},
    {0, 0, 0},
    0};

/* ROS34PW2 (Rang & Angermann 2005; PETSc TSROSWRA34PW2): 4 stages, stiffly accurate, L-stable
 * W-method of order 3 with an embedded order-2 solution. */
static const RbMethod RB_RA34PW2 = {
    "ra34pw2", 4, 3, 1, 4.3586652150845900e-01,
    {{0, 0, 0, 0},
     {2.0000000000000004e+00, 0, 0, 0},
     {1.4192173174557652e+00, -2.5923221167296980e-01, 0, 0},
     {4.1847604823191610e+00, -2.8519201735549600e-01, 2.2942803602790423e+00, 0}},
    {{0, 0, 0, 0},
     {-4.5885607205580840e+00, 0, 0, 0},
     {-4.1847604823191610e+00, 2.8519201735549600e-01, 0, 0},
     {-6.3681792001283600e+00, -6.7956209444668370e+00, 2.8700986043310550e+00, 0}},
    {4.1847604823191630e+00, -2.8519201735549543e-01, 2.2942803602790423e+00, 1.0},
    {2.7774994764796860e-01, -1.4032398951759992e+00, 1.7726301276675510e+00, 0.5},
    {0, 8.7173304301691801e-01, 7.3157995778885240e-01, 1.0},
    {4.3586652150845900e-01, -4.3586652150845900e-01, -4.1333337623388650e-01, 0.0},
    {0, 0, 0, 0},
    0};

/* ---- step-size control (the same for every method and user) ------------------------------ */

#define RB_FAC_MIN 0.2
#define RB_FAC_MAX 6.0
#define RB_SAFETY 0.9

/* Step factor SAFETY * err^(-1/q), limited to [FAC_MIN, FAC_MAX]. */
static inline double rb_step_factor(const RbMethod *m, double err) {
    double fac;
    if (!(err > 0.0)) return RB_FAC_MAX;
    fac = m->err_order == 4 ? RB_SAFETY / sqrt(sqrt(err)) : RB_SAFETY / cbrt(err);
    if (fac > RB_FAC_MAX) fac = RB_FAC_MAX;
    if (fac < RB_FAC_MIN) fac = RB_FAC_MIN;
    return fac;
}

/* The step to try with the proposed h and `rest` to go to the next stop: the rest when h reaches
 * it (*clipped = 1), else h, but at most half the rest, so that no tiny last step remains. */
static inline double rb_trial_step(double h, double rest, int *clipped) {
    if (h >= rest * (1.0 - 1e-12)) { *clipped = 1; return rest; }
    *clipped = 0;
    return h > 0.5 * rest ? 0.5 * rest : h;
}

/* Step-size controller state (the proposed step size is the caller's). */
typedef struct {
    int last_failed;      /* the last attempt was rejected or failed */
    int keep_after_clip;  /* a step clipped at a stop does not lower the proposed h (ME driver) */
} RbControl;

/* The next proposed step size after an accepted step hs (h: the proposal it was tried with):
 * no growth right after a rejection. */
static inline double rb_accepted(RbControl *ctl, const RbMethod *m, double h, double hs, int clipped,
                                 double err) {
    double fac = rb_step_factor(m, err), hn;
    if (ctl->last_failed && fac > 1.0) fac = 1.0;
    ctl->last_failed = 0;
    hn = hs * fac;
    if (ctl->keep_after_clip && clipped && hn < h) hn = h;   /* a clipped step says nothing against h */
    return hn;
}

/* The step size to retry with after the error test rejected hs. */
static inline double rb_rejected(RbControl *ctl, const RbMethod *m, double hs, double err) {
    ctl->last_failed = 1;
    return hs * rb_step_factor(m, err);
}

/* The step size to retry with after hs failed (model not evaluable, singular matrix). */
static inline double rb_failed(RbControl *ctl, double hs) {
    ctl->last_failed = 1;
    return 0.1 * hs;
}

/* ---- the Jacobian's age (W-methods keep it for max_age steps) ------------------------------ */

/* A new df/dx before the next step: none yet (age < 0) or the kept one used max_age times
 * (max_age <= 1: a new one at every step). */
static inline int rb_need_jacobian(long age, long max_age) { return age < 0 || age >= max_age; }

/* After a rejected step: 1 if it was taken with an old Jacobian, which then is to be renewed at the
 * same start point and the same h is to be retried. */
static inline int rb_renew_after_reject(long age) { return age > 0; }

/* ---- linear algebra ------------------------------------------------------------------------ */

/* M = I * dg - J (column-major n x n), dg = 1/(h gamma): the Newton matrix of the stages. */
static inline void rb_newton_matrix(int n, const double *J, double dg, double *M) {
    int i;
    RB_UNROLL for (i = 0; i < RB_N(n) * RB_N(n); ++i) M[i] = -J[i];
    RB_UNROLL for (i = 0; i < RB_N(n); ++i) M[i + i * RB_N(n)] += dg;
}

/* LU factorisation with partial pivoting of the column-major n x n matrix M, in place, with the
 * reciprocals of the pivots on the diagonal (the solves, several per factorisation, multiply
 * instead of divide); perm[i] is the row of the original matrix that ends up in row i. Returns 1
 * if M is singular (or not finite). */
static inline int rb_lu_factor(int n, double *M, int *perm) {
    int i, j, k, p;
    const int N = RB_N(n);
    RB_UNROLL for (i = 0; i < N; ++i) perm[i] = i;
    RB_UNROLL for (k = 0; k < N; ++k) {
        double amax = fabs(M[k + k * N]);
        p = k;
        RB_UNROLL for (i = k + 1; i < N; ++i) {
            double a = fabs(M[i + k * N]);
            if (a > amax) { amax = a; p = i; }
        }
        if (amax == 0.0 || !isfinite(amax)) return 1;
        if (p != k) {
            int q = perm[k]; perm[k] = perm[p]; perm[p] = q;
            RB_UNROLL for (j = 0; j < N; ++j) {
                double t = M[k + j * N]; M[k + j * N] = M[p + j * N]; M[p + j * N] = t;
            }
        }
        {
            double inv = 1.0 / M[k + k * N];
            RB_UNROLL for (i = k + 1; i < N; ++i) M[i + k * N] *= inv;
            M[k + k * N] = inv;
        }
        RB_UNROLL for (j = k + 1; j < N; ++j) {
            double mkj = M[k + j * N];
            RB_UNROLL for (i = k + 1; i < N; ++i) M[i + j * N] -= M[i + k * N] * mkj;
        }
    }
    return 0;
}

/* b <- M^-1 b with the factorisation of rb_lu_factor; x: scratch of n values (the CS solver's
 * fixed-size one stays in registers). */
static inline void rb_lu_solve(int n, const double *M, const int *perm, double *b, double *x) {
    int i, k;
    const int N = RB_N(n);
    RB_UNROLL for (i = 0; i < N; ++i) x[i] = b[perm[i]];
    RB_UNROLL for (k = 0; k < N; ++k) {            /* L y = P b (unit diagonal) */
        double bk = x[k];
        RB_UNROLL for (i = k + 1; i < N; ++i) x[i] -= M[i + k * N] * bk;
    }
    RB_UNROLL for (k = N - 1; k >= 0; --k) {       /* U x = y */
        double bk = x[k] * M[k + k * N];
        x[k] = bk;
        RB_UNROLL for (i = 0; i < k; ++i) x[i] -= M[i + k * N] * bk;
    }
    RB_UNROLL for (i = 0; i < N; ++i) b[i] = x[i];
}

/* ---- one step -------------------------------------------------------------------------------- */

/* The model: dx/dt = f(t, x) into out. Returns 0, or a non-zero code that ends the step (passed
 * on by rb_step: the caller tells failures that a smaller step may cure from errors). */
typedef int (*rb_rhs_fn)(void *ctx, double t, const double *x, double *out);
/* b <- (I/(h gamma) - W)^-1 b with the caller's factorisation for this step's h. */
typedef void (*rb_solve_fn)(void *ctx, double *b);

/* 1 if every v[i] is finite. The fast test first: a sum with an Inf or NaN term is not finite, so
 * a finite sum (four independent partial sums, no long dependency chain) proves every term finite;
 * only a sum that overflowed is checked term by term, by fabs(v) <= DBL_MAX, which holds under any
 * floating-point flags short of -ffinite-math-only (a sum of v * 0.0 was folded away under
 * -fno-signed-zeros, issue 15). */
static inline int rb_finite(const double *v, int n) {
    double s0 = 0.0, s1 = 0.0, s2 = 0.0, s3 = 0.0;
    int i, ok = 1;
    for (i = 0; i + 3 < n; i += 4) { s0 += v[i]; s1 += v[i + 1]; s2 += v[i + 2]; s3 += v[i + 3]; }
    for (; i < n; ++i) s0 += v[i];
    if (fabs((s0 + s1) + (s2 + s3)) <= DBL_MAX) return 1;
    for (i = 0; i < n; ++i) ok &= fabs(v[i]) <= DBL_MAX;
    return ok;
}

/* Scaled RMS norm of the error estimate e: weights atol * nom_i + rtol * max(|x0_i|, |x1_i|)
 * (nom = NULL: nominals 1). */
static inline double rb_err_norm(int n, const double *e, const double *x0, const double *x1, double rtol,
                                 double atol, const double *nom) {
    double e2 = 0.0;
    int i;
    const int N = RB_N(n);
    if (N <= 0) return 0.0;
    RB_UNROLL for (i = 0; i < N; ++i) {
        double a0 = fabs(x0[i]), a1 = fabs(x1[i]);
        double sc = (nom ? atol * nom[i] : atol) + rtol * (a1 > a0 ? a1 : a0);
        double r = e[i] / sc;
        e2 += r * r;
    }
    return sqrt(e2 / N);
}

/* Initial step size (Hairer, Norsett & Wanner, "Solving ODEs I", sec. II.4, the first part of
 * the estimate): 0.01 |x0| / |f0| in the error norm (x1 = x0), 1e-6 when either is tiny (below
 * 1e-5); at most rest and h_max. */
static inline double rb_initial_step(int n, const double *x0, const double *f0, double rtol, double atol,
                                     const double *nom, double rest, double h_max) {
    double d0 = rb_err_norm(n, x0, x0, x0, rtol, atol, nom), d1 = rb_err_norm(n, f0, x0, x0, rtol, atol, nom);
    double h = (d0 < 1e-5 || d1 < 1e-5) ? 1e-6 : 0.01 * d0 / d1;
    if (h > rest) h = rest;
    if (h > h_max) h = h_max;
    return h;
}

/* Work vectors of one step, n values each. */
typedef struct {
    double *k[RB_MAX_STAGES];
    double *y;    /* stage argument */
    double *f;    /* f at the stage argument */
} RbStepWork;

/* One step of method m of size h from (t0, x0) with f0 = f(t0, x0) and ft = df/dt (NULL:
 * autonomous), the Newton matrix for this h factorised by the caller (solve). x1 gets the
 * solution, e the error estimate (not scaled: rb_err_norm). Returns 0 or the first non-zero code
 * of f. */
static inline int rb_step(const RbMethod *m, int n, void *ctx, rb_rhs_fn f, rb_solve_fn solve, double t0,
                          const double *x0, const double *f0, const double *ft, double h, RbStepWork *w,
                          double *x1, double *e) {
    const int N = RB_N(n), S = m->stages;
    double ih = 1.0 / h;
    int i, j, st, r;
    RB_UNROLL for (st = 0; st < S; ++st) {
        double *ks = w->k[st];
        const double *fs = f0;
        if (st > 0 && m->same_arg[st]) fs = w->f;
        else if (st > 0) {
            if (m->rodas_form && st == S - 1) {
                RB_UNROLL for (i = 0; i < N; ++i) w->y[i] += w->k[st - 1][i];
            } else {
                RB_UNROLL for (i = 0; i < N; ++i) {
                    double y = x0[i];
                    RB_UNROLL for (j = 0; j < st; ++j) y += m->a[st][j] * w->k[j][i];
                    w->y[i] = y;
                }
            }
            if ((r = f(ctx, t0 + m->alpha[st] * h, w->y, w->f))) return r;
            fs = w->f;
        }
        if (ft) {
            double hg = h * m->gam[st];
            RB_UNROLL for (i = 0; i < N; ++i) {
                double c = 0.0;
                RB_UNROLL for (j = 0; j < st; ++j) c += m->c[st][j] * w->k[j][i];
                ks[i] = (fs[i] + hg * ft[i]) + ih * c;
            }
        } else {
            RB_UNROLL for (i = 0; i < N; ++i) {
                double c = 0.0;
                RB_UNROLL for (j = 0; j < st; ++j) c += m->c[st][j] * w->k[j][i];
                ks[i] = fs[i] + ih * c;
            }
        }
        solve(ctx, ks);
    }
    if (m->rodas_form) {
        const double *ks = w->k[S - 1];
        RB_UNROLL for (i = 0; i < N; ++i) { x1[i] = w->y[i] + ks[i]; e[i] = ks[i]; }
    } else {
        RB_UNROLL for (i = 0; i < N; ++i) {
            double z1 = x0[i], ei = 0.0;
            RB_UNROLL for (j = 0; j < S; ++j) { z1 += m->m[j] * w->k[j][i]; ei += m->e[j] * w->k[j][i]; }
            x1[i] = z1;
            e[i] = ei;
        }
    }
    return 0;
}

/* ---- state events: Illinois-modified regula falsi ------------------------------------------- */

/* Indicator z changed its domain (z > 0 against z <= 0, either way). */
static inline int rb_domain_changed(double zold, double znew) { return (zold > 0) != (znew > 0); }

static inline int rb_any_crossing(int nz, const double *za, const double *zb) {
    int i;
    for (i = 0; i < nz; ++i) if (rb_domain_changed(za[i], zb[i])) return 1;
    return 0;
}

/* The next trial time in the bracket [tlo, thi] of the first crossing among the nz indicators
 * (zlo at tlo, zhi at thi): the regula falsi point of the indicator that crosses earliest, with the
 * Illinois weight alpha on the retained end, kept at least ttol / 2 from both ends. NAN when no
 * indicator changes its domain in the bracket. */
static inline double rb_root_trial(int nz, const double *zlo, const double *zhi, double tlo, double thi,
                                   double alpha, double ttol) {
    double best = -1.0, tm, fi;
    int i;
    for (i = 0; i < nz; ++i) {
        if (rb_domain_changed(zlo[i], zhi[i])) {
            double den = zhi[i] - alpha * zlo[i];
            double fr = den != 0.0 ? fabs(zhi[i] / den) : 0.5;
            if (zhi[i] == 0.0) fr = 0.0;   /* crossing reached exactly at thi */
            if (fr > best) best = fr;
        }
    }
    if (best < 0.0) return NAN;
    tm = thi - (thi - tlo) * (best > 1.0 ? 0.5 : best);
    fi = (thi - tlo) / ttol;
    if (!(tm - tlo >= 0.5 * ttol)) tm = tlo + (fi > 5.0 ? 0.1 : 0.5 / fi) * (thi - tlo);
    if (!(thi - tm >= 0.5 * ttol)) tm = thi - (fi > 5.0 ? 0.1 : 0.5 / fi) * (thi - tlo);
    return tm;
}

/* Illinois weight after a trial that replaced the bracket's upper (side 1) or lower (side 2) end:
 * the retained end's indicator is halved in effect when the same end is replaced twice in a row. */
static inline double rb_root_weight(double alpha, int side, int *sideprev) {
    double a = side == *sideprev ? (side == 2 ? 2.0 * alpha : 0.5 * alpha) : 1.0;
    *sideprev = side;
    return a;
}

#endif
