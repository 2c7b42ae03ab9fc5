/* Per-sample kernels of the adaptive controller, compiled: the RLS update (eq. 16-17) and the
 * Diophantine solve (eq. 19-20), each one call from Python instead of six to ten numpy/LAPACK
 * calls whose per-call overhead dominates at 2n <= 16.
 *
 * They do what controller/rls.py and controller/diophantine.py do in Python, in the same order of
 * operations. The Diophantine kernel calls the very LAPACK routines scipy.linalg.lapack calls
 * (dgetrf, dgecon, dgetrs, passed in from scipy.linalg.cython_lapack), so it is bit-identical;
 * the RLS kernel sums its two dot products left to right, where numpy's BLAS may block or fuse,
 * so it agrees to the last few bits (tested to 1e-12 relative).
 */
#include <math.h>
#include <stddef.h>

typedef void (*dgetrf_t)(int *, int *, double *, int *, int *, int *);
typedef void (*dgecon_t)(char *, int *, double *, int *, double *, double *, double *, int *, int *);
typedef void (*dgetrs_t)(char *, int *, int *, double *, int *, int *, double *, int *, int *);

/* ---------------------------------------------------------------------------------------- RLS */

typedef struct {
    int m;                 /* 2n */
    double *Z;             /* (m+1) x m row-major: [P; theta^T] */
    double *g;             /* m+1 scratch: [P phi; theta^T phi], then [P phi; -e] */
    double lam, dead_zone;
    double cov_max;        /* <= 0: none */
    double reset_min;      /* <= 0: none */
    double P0;
    /* out */
    double e;
    long n_updates, n_skipped, n_resets;
} RlsCtx;

/* Eq. 16-17 as one rank-one update of Z (see RLS.update). Returns 1 when skipped (dead zone). */
int pneumo_rls_update(RlsCtx *c, const double *phi, double y) {
    int m = c->m, i, j;
    double *Z = c->Z, *g = c->g, denom, inv, e;
    for (i = 0; i <= m; ++i) {
        double s = 0.0;
        const double *row = Z + (size_t)i * m;
        for (j = 0; j < m; ++j) s += row[j] * phi[j];
        g[i] = s;
    }
    e = y - g[m];
    c->e = e;
    if (fabs(e) < c->dead_zone) { c->n_skipped++; return 1; }
    denom = 0.0;
    for (j = 0; j < m; ++j) denom += phi[j] * g[j];
    denom = c->lam + denom;
    g[m] = -e;
    inv = 1.0 / denom;
    for (i = 0; i <= m; ++i) {
        double gi = g[i];
        double *row = Z + (size_t)i * m;
        for (j = 0; j < m; ++j) row[j] -= (gi * g[j]) * inv;
    }
    if (c->lam != 1.0) {
        double il = 1.0 / c->lam;
        for (i = 0; i < m * m; ++i) Z[i] *= il;
    }
    c->n_updates++;
    if (c->cov_max > 0.0 || c->reset_min > 0.0) {
        double tr = 0.0;
        for (i = 0; i < m; ++i) tr += Z[(size_t)i * m + i];
        if (c->cov_max > 0.0 && tr > c->cov_max) {
            double f = c->cov_max / tr;
            for (i = 0; i < m * m; ++i) Z[i] *= f;
        } else if (c->reset_min > 0.0 && tr < c->reset_min) {
            for (i = 0; i < m * m; ++i) Z[i] = 0.0;
            for (i = 0; i < m; ++i) Z[(size_t)i * m + i] = c->P0;
            c->n_resets++;
        }
    }
    return 0;
}

/* --------------------------------------------------------------------------------- Diophantine */

typedef struct {
    int n;
    double *M;             /* 2n x 2n column-major scratch */
    int *ipiv;             /* 2n */
    double *work;          /* 8n (dgecon needs 4 * 2n) */
    int *iwork;            /* 2n */
    double *x;             /* 2n: the solution [l; p / s] */
    dgetrf_t getrf;
    dgecon_t gecon;
    dgetrs_t getrs;
    /* out */
    double s, cond;
} DiophCtx;

/* Eq. 20 for theta = [a1..an, b1..bn] with the B columns equilibrated by s (see
 * DiophantineSolver.solve_coefficients). Returns 0 (x = [l0..l_{n-1}, p0/s..p_{n-1}/s], cond),
 * 1 for B = 0 or non-finite, 2 for an exactly singular matrix, 3 for cond > cond_max. */
int pneumo_dioph_solve(DiophCtx *c, const double *theta, const double *a_star, double cond_max) {
    int n = c->n, m = 2 * n, i, j, info = 0, one = 1;
    double norm_a, norm_b, s, rcond = 0.0;
    char norm = '1', trans = 'N';
    double sa = 0.0, sb = 0.0;
    for (i = 0; i < n; ++i) sa += fabs(theta[i]);
    for (i = 0; i < n; ++i) sb += fabs(theta[n + i]);
    norm_a = 1.0 + sa;
    norm_b = sb;
    if (!(norm_b > 0.0) || !isfinite(norm_a + norm_b)) { c->cond = INFINITY; return 1; }
    s = norm_a / norm_b;
    c->s = s;
    for (i = 0; i < m * m; ++i) c->M[i] = 0.0;
    for (j = 0; j < n; ++j) {
        double *colA = c->M + (size_t)j * m + j, *colB = c->M + (size_t)(n + j) * m + j;
        colA[0] = 1.0;
        for (i = 1; i <= n; ++i) {
            colA[i] = theta[i - 1];
            colB[i] = s * theta[n + i - 1];
        }
    }
    c->getrf(&m, &m, c->M, &m, c->ipiv, &info);
    if (info != 0) { c->cond = INFINITY; return 2; }
    c->gecon(&norm, &m, c->M, &m, &norm_a, &rcond, c->work, c->iwork, &info);
    c->cond = rcond > 0.0 ? 1.0 / rcond : INFINITY;
    if (!(c->cond <= cond_max)) return 3;
    for (i = 0; i < m; ++i) c->x[i] = a_star[i];
    c->getrs(&trans, &m, &one, c->M, &m, c->ipiv, c->x, &m, &info);
    return 0;
}

/* ------------------------------------------------------------------------------- adaptive step */

#define PN_MAXN 8

typedef struct {
    RlsCtx *rls;
    DiophCtx *dio;
    int n;
    double *phi;           /* 2n: the regressor buffer of the controller's ArmaRegressor */
    double *a_star;        /* 2n */
    double cond_max, u_limit;
    double good[2 * PN_MAXN];          /* last finite estimate */
    double l[PN_MAXN], p[PN_MAXN];     /* compensator in use (eq. 12) */
    int nl, np;
    double lead_l[PN_MAXN], lead_p[PN_MAXN];
    int nl0, np0;
    double eh[PN_MAXN], uh[PN_MAXN];   /* e(k-1).., u(k-1).. */
    int H;
    long n_updates, n_fallbacks, n_nonfinite;
    double last_cond;
} AdaptCtx;

/* Python's max(a, b) and min(a, b): NaN in the first argument passes through (unlike fmax). */
static double py_max(double a, double b) { return (b > a) ? b : a; }
static double py_min(double a, double b) { return (b < a) ? b : a; }

/* One sample of AdaptivePolePlacement.step with the paper's RLS, in the same order and arithmetic
 * as the Python method: RLS update (eq. 16-17) unless do_rls = 0; eq. 20 when adapting; the
 * compensator output (eq. 12), clipped; the lead again and 0 V for a non-finite output; commit;
 * the regressor push. Returns u through *u_out; the result code has bit 0 set when the estimate
 * was not finite (RLS restarted from the last finite one, as RLS.reset does). */
int pneumo_adaptive_step(AdaptCtx *c, double y, double e, int do_rls, int adapting, double *u_out) {
    int n = c->n, m = 2 * n, i, j, flags = 0;
    double u, acc;
    if (do_rls) {
        RlsCtx *r = c->rls;
        double *th = r->Z + (size_t)m * m, s = 0.0;
        pneumo_rls_update(r, c->phi, y);
        for (i = 0; i < m; ++i) s += th[i];
        if (!isfinite(s)) {
            for (i = 0; i < m * m; ++i) r->Z[i] = 0.0;
            for (i = 0; i < m; ++i) r->Z[(size_t)i * m + i] = r->P0;
            for (i = 0; i < m; ++i) th[i] = c->good[i];
            r->e = 0.0;
            r->n_updates = r->n_skipped = r->n_resets = 0;
            c->n_nonfinite++;
            flags |= 1;
        } else {
            for (i = 0; i < m; ++i) c->good[i] = th[i];
        }
    }
    if (adapting) {
        int res = pneumo_dioph_solve(c->dio, c->good, c->a_star, c->cond_max);
        if (res == 0) {
            double sl = 0.0, sp = 0.0, nl[PN_MAXN], np_[PN_MAXN], s = c->dio->s;
            for (i = 0; i < n; ++i) { nl[i] = c->dio->x[i]; np_[i] = s * c->dio->x[n + i]; }
            for (i = 0; i < n; ++i) sl += nl[i];
            for (i = 0; i < n; ++i) sp += np_[i];
            if (isfinite(sl + sp)) {
                for (i = 0; i < n; ++i) { c->l[i] = nl[i]; c->p[i] = np_[i]; }
                c->nl = c->np = n;
                c->n_updates++;
            } else {
                c->n_fallbacks++;
            }
        } else {
            c->n_fallbacks++;
        }
        c->last_cond = c->dio->cond;
    }
    acc = -c->p[0] * e;
    for (j = 1; j < c->np; ++j) acc -= c->p[j] * c->eh[j - 1];
    for (i = 1; i < c->nl; ++i) acc -= c->l[i] * c->uh[i - 1];
    u = acc / c->l[0];
    u = py_min(py_max(u, -c->u_limit), c->u_limit);
    if (!isfinite(u)) {
        for (i = 0; i < c->H; ++i) c->eh[i] = c->uh[i] = 0.0;
        for (i = 0; i < c->nl0; ++i) c->l[i] = c->lead_l[i];
        for (i = 0; i < c->np0; ++i) c->p[i] = c->lead_p[i];
        c->nl = c->nl0;
        c->np = c->np0;
        c->n_nonfinite++;
        u = 0.0;
    }
    for (i = c->H - 1; i > 0; --i) { c->eh[i] = c->eh[i - 1]; c->uh[i] = c->uh[i - 1]; }
    c->eh[0] = e;
    c->uh[0] = u;
    for (i = n - 1; i > 0; --i) c->phi[i] = c->phi[i - 1];
    c->phi[0] = -y;
    for (i = 2 * n - 1; i > n; --i) c->phi[i] = c->phi[i - 1];
    c->phi[n] = u;
    *u_out = u;
    return flags;
}
