/* The adaptive pole-placement controller's compiled core (section 6 of the paper): plain C99 + libm.
 *
 * One implementation of each per-sample algorithm on the run path: the RLS update (eq. 16-17), the
 * Diophantine solve (eq. 19-20, with its own LU and partial pivoting, no LAPACK) and the adaptive
 * step (estimate, design, the compensator of eq. 12, the lead before adaptation). Python calls it
 * through cffi (controller/kernels.py reads THIS header); a controller FMU compiles the same files.
 *
 * Rules: caller-owned structs of fixed maximum size (PN_MAXN), no globals, no malloc, no I/O.
 * Units: y and e in encoder counts, u in volts, theta = [a1..an, b1..bn] (eq. 14).
 *
 * This header is read by cffi's cdef: plain typedef structs, prototypes and integer #define
 * constants only (other preprocessor lines are dropped by common/native.py).
 */
#ifndef PN_CONTROLLER_CORE_H
#define PN_CONTROLLER_CORE_H

#define PN_MAXN 8
#define PN_MAXM 16

/* result codes of pn_dioph_solve and pn_adaptive_init */
#define PN_OK 0
#define PN_B_ZERO 1
#define PN_SINGULAR 2
#define PN_ILL_CONDITIONED 3
#define PN_BAD_CONFIG 4

/* --------------------------------------------------------------------------------------- RLS */

typedef struct {
    int m;                                  /* 2n */
    double Z[(PN_MAXM + 1) * PN_MAXM];      /* (m+1) x m row-major, row stride m: [P; theta^T] */
    double g[PN_MAXM + 1];                  /* scratch: [P phi; theta^T phi], then [P phi; -e] */
    double lam;                             /* forgetting factor in (0, 1] */
    double dead_zone;                       /* [counts]; |e| below it: no update */
    double cov_max;                         /* bound on trace(P); <= 0: none */
    double reset_min;                       /* trace(P) below it: P = P0 I; <= 0: none */
    double P0;                              /* initial covariance P0 I, > 0 */
    double e;                               /* last a-priori prediction error [counts] */
    long long n_updates, n_skipped, n_resets;
} pn_rls;

/* Set up for order n (1..PN_MAXN) and restart from theta0 (NULL: zeros). PN_BAD_CONFIG for
 * parameters out of range (then *r is unusable). */
int pn_rls_init(pn_rls *r, int n, double lam, double P0, const double *theta0, double dead_zone,
                double cov_max, double reset_min);
/* Restart: P = P0 I, theta = theta (NULL: zeros), e and the counters zero. */
void pn_rls_reset(pn_rls *r, const double *theta);
/* Eq. 16-17 with the regressor phi (2n) and the new output y; 1 when skipped (dead zone). */
int pn_rls_update(pn_rls *r, const double *phi, double y);

/* ------------------------------------------------------------------------------- Diophantine */

typedef struct {
    int n;                                  /* model order */
    double M[PN_MAXM * PN_MAXM];            /* column-major; the LU factors after a solve */
    int piv[PN_MAXM];                       /* row interchanges of the LU */
    double x[PN_MAXM];                      /* the solution [l0..l_{n-1}, p0/s..p_{n-1}/s] */
    double w[PN_MAXM];                      /* scratch */
    double s;                               /* equilibration of the B columns */
    double cond;                            /* exact 1-norm condition number ||M||_1 ||M^-1||_1 */
} pn_dioph;

/* Set up for order n (1..PN_MAXN); PN_BAD_CONFIG otherwise. */
int pn_dioph_init(pn_dioph *d, int n);
/* Eq. 20 for theta = [a1..an, b1..bn] and a_star = [1, a*1..a*_{2n-1}], the B columns scaled by
 * s = (1 + sum|a_i|) / sum|b_i|. PN_OK (x, s, cond set), PN_B_ZERO (B = 0 or non-finite),
 * PN_SINGULAR (an exactly zero pivot), PN_ILL_CONDITIONED (cond > cond_max; x not set). */
int pn_dioph_solve(pn_dioph *d, const double *theta, const double *a_star, double cond_max);

/* ------------------------------------------------------------------------------ adaptive step */

typedef struct {
    int n;                                  /* model order, 2..PN_MAXN */
    int history;                            /* past samples the compensator keeps (0: n) */
    double forgetting, P0, dead_zone;       /* the RLS settings (see pn_rls) */
    double cov_max, reset_trace_min;        /* <= 0: none */
    double theta0[PN_MAXM];                 /* initial estimate */
    double a_star[PN_MAXM];                 /* [1, a*1..a*_{2n-1}] (eq. 19) */
    double cond_max;                        /* above it the last good compensator is kept */
    double u_limit;                         /* output clip [V], > 0 */
    double lead_l[PN_MAXN], lead_p[PN_MAXN];/* the compensator before adaptation (eq. 12) */
    int lead_nl, lead_np;
} pn_adaptive_config;

typedef struct {
    int n, H;
    double a_star[PN_MAXM];
    double cond_max, u_limit;
    pn_rls rls;                             /* the paper's estimator (pn_adaptive_step) */
    pn_dioph dio;
    double phi[PN_MAXM];                    /* regressor phi(k) of eq. 14 */
    double good[PN_MAXM];                   /* last finite estimate (the design uses it) */
    double l[PN_MAXN], p[PN_MAXN];          /* compensator in use (eq. 12) */
    int nl, np;
    double lead_l[PN_MAXN], lead_p[PN_MAXN];
    int nl0, np0;
    double eh[PN_MAXN], uh[PN_MAXN];        /* e(k-1).., u(k-1).. */
    long long k;                            /* samples done */
    long long n_updates, n_fallbacks, n_nonfinite;
    double last_cond;
} pn_adaptive;

/* Set up from cfg (copied); PN_BAD_CONFIG when a setting is out of range. */
int pn_adaptive_init(pn_adaptive *c, const pn_adaptive_config *cfg);
/* One sample with the built-in RLS: the update (eq. 16-17) when estimate != 0 and k > 0, then
 * pn_adaptive_control. Returns u(k) [V]. */
double pn_adaptive_step(pn_adaptive *c, double y, double e, int estimate, int adapting);
/* An estimate from an external estimator (which read phi): 0 and taken as the design's estimate
 * if finite; 1 if not (counted in n_nonfinite: restart that estimator from good). */
int pn_adaptive_offer(pn_adaptive *c, const double *theta);
/* The rest of a sample: eq. 20 from good when adapting != 0 (a failure keeps the compensator),
 * the compensator output (eq. 12) clipped to u_limit, the lead and 0 V for a non-finite output,
 * the shift of the compensator's and the regressor's past. Returns u(k) [V]. */
double pn_adaptive_control(pn_adaptive *c, double y, double e, int adapting);
/* New desired closed-loop polynomial [1, a*1..a*_{2n-1}] (used from the next design on). */
void pn_adaptive_set_poles(pn_adaptive *c, const double *a_star);

#endif
