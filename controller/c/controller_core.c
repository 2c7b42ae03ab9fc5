/* The adaptive controller's compiled core: see controller_core.h for the interface and its rules
 * (C99 + libm, caller-owned fixed-size structs, no globals, no malloc).
 *
 * The Python oracles in controller/reference.py compute the same quantities with numpy; the tests
 * (tests/test_kernels.py) compare them. The RLS sums its dot products left to right, so it agrees
 * with numpy's BLAS to the last few bits.
 */
#include <math.h>
#include <stddef.h>

#include "controller_core.h"

/* --------------------------------------------------------------------------------------- RLS */

int pn_rls_init(pn_rls *r, int n, double lam, double P0, const double *theta0, double dead_zone,
                double cov_max, double reset_min) {
    if (n < 1 || n > PN_MAXN || !(lam > 0.0 && lam <= 1.0) || !(P0 > 0.0) || !isfinite(P0)
        || !(dead_zone >= 0.0) || !isfinite(dead_zone))
        return PN_BAD_CONFIG;
    r->m = 2 * n;
    r->lam = lam;
    r->P0 = P0;
    r->dead_zone = dead_zone;
    r->cov_max = cov_max > 0.0 ? cov_max : 0.0;
    r->reset_min = reset_min > 0.0 ? reset_min : 0.0;
    pn_rls_reset(r, theta0);
    return PN_OK;
}

static void reset_P(pn_rls *r) {
    int i, m = r->m;
    for (i = 0; i < m * m; ++i) r->Z[i] = 0.0;
    for (i = 0; i < m; ++i) r->Z[(size_t)i * m + i] = r->P0;
}

void pn_rls_reset(pn_rls *r, const double *theta) {
    int i, m = r->m;
    double *th = r->Z + (size_t)m * m;
    reset_P(r);
    for (i = 0; i < m; ++i) th[i] = theta ? theta[i] : 0.0;
    r->e = 0.0;
    r->n_updates = r->n_skipped = r->n_resets = 0;
}

/* Eq. 16-17 as one rank-one update of Z = [P; theta^T]:
 * Z <- D (Z - [P phi; -e] (P phi)^T / d), d = lambda + phi^T P phi, D = diag(1/lambda.., 1).
 * The product (P phi)_i (P phi)_j is formed before the division by d, so P stays exactly
 * symmetric without a symmetrisation pass. */
int pn_rls_update(pn_rls *r, const double *phi, double y) {
    int m = r->m, i, j;
    double *Z = r->Z, *g = r->g, denom, inv, e;
    for (i = 0; i <= m; ++i) {
        double s = 0.0;
        const double *row = Z + (size_t)i * m;
        for (j = 0; j < m; ++j) s += row[j] * phi[j];
        g[i] = s;
    }
    e = y - g[m];
    r->e = e;
    if (fabs(e) < r->dead_zone) { r->n_skipped++; return 1; }
    denom = 0.0;
    for (j = 0; j < m; ++j) denom += phi[j] * g[j];
    denom = r->lam + denom;
    g[m] = -e;
    inv = 1.0 / denom;
    for (i = 0; i <= m; ++i) {
        double gi = g[i];
        double *row = Z + (size_t)i * m;
        for (j = 0; j < m; ++j) row[j] -= (gi * g[j]) * inv;
    }
    if (r->lam != 1.0) {
        double il = 1.0 / r->lam;
        for (i = 0; i < m * m; ++i) Z[i] *= il;
    }
    r->n_updates++;
    if (r->cov_max > 0.0 || r->reset_min > 0.0) {
        double tr = 0.0;
        for (i = 0; i < m; ++i) tr += Z[(size_t)i * m + i];
        if (r->cov_max > 0.0 && tr > r->cov_max) {
            double f = r->cov_max / tr;
            for (i = 0; i < m * m; ++i) Z[i] *= f;
        } else if (r->reset_min > 0.0 && tr < r->reset_min) {
            reset_P(r);
            r->n_resets++;
        }
    }
    return 0;
}

/* ------------------------------------------------------------------------------- Diophantine */

int pn_dioph_init(pn_dioph *d, int n) {
    if (n < 1 || n > PN_MAXN) return PN_BAD_CONFIG;
    d->n = n;
    d->s = 0.0;
    d->cond = NAN;
    return PN_OK;
}

/* LU with partial pivoting of the m x m column-major A in place (row interchanges in piv, the
 * first largest |entry| of a column is the pivot, as LAPACK's dgetf2). 1 for an exactly zero pivot. */
static int lu_factor(double *A, int m, int *piv) {
    int i, j, k;
    for (k = 0; k < m; ++k) {
        double *ck = A + (size_t)k * m, big = fabs(ck[k]), pv;
        int p = k;
        for (i = k + 1; i < m; ++i)
            if (fabs(ck[i]) > big) { big = fabs(ck[i]); p = i; }
        piv[k] = p;
        if (big == 0.0) return 1;
        if (p != k)
            for (j = 0; j < m; ++j) {
                double t = A[(size_t)j * m + k];
                A[(size_t)j * m + k] = A[(size_t)j * m + p];
                A[(size_t)j * m + p] = t;
            }
        pv = ck[k];
        for (i = k + 1; i < m; ++i) ck[i] /= pv;
        for (j = k + 1; j < m; ++j) {
            double *cj = A + (size_t)j * m, f = cj[k];
            if (f != 0.0)
                for (i = k + 1; i < m; ++i) cj[i] -= ck[i] * f;
        }
    }
    return 0;
}

/* Solve A x = b in place in b with the factors of lu_factor. */
static void lu_solve(const double *LU, int m, const int *piv, double *b) {
    int i, k;
    for (k = 0; k < m; ++k)
        if (piv[k] != k) { double t = b[k]; b[k] = b[piv[k]]; b[piv[k]] = t; }
    for (k = 0; k < m; ++k) {
        const double *ck = LU + (size_t)k * m;
        double bk = b[k];
        if (bk != 0.0)
            for (i = k + 1; i < m; ++i) b[i] -= ck[i] * bk;
    }
    for (k = m - 1; k >= 0; --k) {
        const double *ck = LU + (size_t)k * m;
        b[k] /= ck[k];
        for (i = 0; i < k; ++i) b[i] -= ck[i] * b[k];
    }
}

/* Eq. 20: M [l; p/s] = a*, M the Sylvester matrix of A and s B (column j < n: q^-j A, column
 * n + j: q^-j s B; row i: the coefficient of q^-i). The equilibration makes every column's
 * 1-norm 1 + sum|a_i|, so that cond measures the closeness of a common factor rather than the
 * units of b (counts per volt). cond = ||M||_1 ||M^-1||_1 exactly: the 2n columns of M^-1 from
 * the LU (2n <= 16, so this costs about as much as the factorisation). */
int pn_dioph_solve(pn_dioph *d, const double *theta, const double *a_star, double cond_max) {
    int n = d->n, m = 2 * n, i, j;
    double sa = 0.0, sb = 0.0, norm_a, s, anorm = 0.0, inorm = 0.0;
    double *M = d->M, *w = d->w;
    for (i = 0; i < n; ++i) sa += fabs(theta[i]);
    for (i = 0; i < n; ++i) sb += fabs(theta[n + i]);
    norm_a = 1.0 + sa;
    if (!(sb > 0.0) || !isfinite(norm_a + sb)) { d->cond = INFINITY; return PN_B_ZERO; }
    s = norm_a / sb;
    d->s = s;
    for (i = 0; i < m * m; ++i) M[i] = 0.0;
    for (j = 0; j < n; ++j) {
        double *colA = M + (size_t)j * m + j, *colB = M + (size_t)(n + j) * m + j;
        colA[0] = 1.0;
        for (i = 1; i <= n; ++i) {
            colA[i] = theta[i - 1];
            colB[i] = s * theta[n + i - 1];
        }
    }
    for (j = 0; j < m; ++j) {
        double c = 0.0;
        for (i = 0; i < m; ++i) c += fabs(M[(size_t)j * m + i]);
        if (c > anorm) anorm = c;
    }
    if (lu_factor(M, m, d->piv)) { d->cond = INFINITY; return PN_SINGULAR; }
    for (j = 0; j < m; ++j) {
        double c = 0.0;
        for (i = 0; i < m; ++i) w[i] = 0.0;
        w[j] = 1.0;
        lu_solve(M, m, d->piv, w);
        for (i = 0; i < m; ++i) c += fabs(w[i]);
        if (!(c <= inorm)) inorm = c;   /* NaN propagates to cond = NaN, refused below */
    }
    d->cond = anorm * inorm;
    if (!(d->cond <= cond_max)) return PN_ILL_CONDITIONED;
    for (i = 0; i < m; ++i) d->x[i] = a_star[i];
    lu_solve(M, m, d->piv, d->x);
    return PN_OK;
}

/* ------------------------------------------------------------------------------ adaptive step */

int pn_adaptive_init(pn_adaptive *c, const pn_adaptive_config *cfg) {
    int n = cfg->n, m = 2 * n, H = cfg->history > 0 ? cfg->history : n, i;
    if (n < 2 || n > PN_MAXN || H < n || H > PN_MAXN || cfg->lead_nl < 1 || cfg->lead_np < 1
        || cfg->lead_nl > H || cfg->lead_np > H || cfg->lead_l[0] == 0.0 || !(cfg->u_limit > 0.0)
        || !(cfg->cond_max > 1.0))
        return PN_BAD_CONFIG;
    for (i = 0; i < m; ++i)
        if (!isfinite(cfg->theta0[i]) || !isfinite(cfg->a_star[i])) return PN_BAD_CONFIG;
    if (pn_rls_init(&c->rls, n, cfg->forgetting, cfg->P0, cfg->theta0, cfg->dead_zone, cfg->cov_max,
                    cfg->reset_trace_min) != PN_OK)
        return PN_BAD_CONFIG;
    pn_dioph_init(&c->dio, n);
    c->n = n;
    c->H = H;
    for (i = 0; i < m; ++i) c->a_star[i] = cfg->a_star[i];
    c->cond_max = cfg->cond_max;
    c->u_limit = cfg->u_limit;
    for (i = 0; i < m; ++i) { c->phi[i] = 0.0; c->good[i] = cfg->theta0[i]; }
    for (i = 0; i < PN_MAXN; ++i) {
        c->l[i] = c->p[i] = c->lead_l[i] = c->lead_p[i] = 0.0;
        c->eh[i] = c->uh[i] = 0.0;
    }
    for (i = 0; i < cfg->lead_nl; ++i) c->l[i] = c->lead_l[i] = cfg->lead_l[i];
    for (i = 0; i < cfg->lead_np; ++i) c->p[i] = c->lead_p[i] = cfg->lead_p[i];
    c->nl = c->nl0 = cfg->lead_nl;
    c->np = c->np0 = cfg->lead_np;
    c->k = 0;
    c->n_updates = c->n_fallbacks = c->n_nonfinite = 0;
    c->last_cond = NAN;
    return PN_OK;
}

void pn_adaptive_set_poles(pn_adaptive *c, const double *a_star) {
    int i;
    for (i = 0; i < 2 * c->n; ++i) c->a_star[i] = a_star[i];
}

int pn_adaptive_offer(pn_adaptive *c, const double *theta) {
    int i, m = 2 * c->n;
    double s = 0.0;
    for (i = 0; i < m; ++i) s += theta[i];
    if (!isfinite(s)) { c->n_nonfinite++; return 1; }
    for (i = 0; i < m; ++i) c->good[i] = theta[i];
    return 0;
}

double pn_adaptive_step(pn_adaptive *c, double y, double e, int estimate, int adapting) {
    if (estimate && c->k > 0) {
        pn_rls *r = &c->rls;
        pn_rls_update(r, c->phi, y);
        /* a non-finite estimate: restart the RLS from the last finite one */
        if (pn_adaptive_offer(c, r->Z + (size_t)r->m * r->m)) pn_rls_reset(r, c->good);
    }
    return pn_adaptive_control(c, y, e, adapting);
}

/* Python's max(a, b) and min(a, b): NaN in the first argument passes through (unlike fmax), so
 * that a non-finite output reaches the check below. */
static double py_max(double a, double b) { return (b > a) ? b : a; }
static double py_min(double a, double b) { return (b < a) ? b : a; }

double pn_adaptive_control(pn_adaptive *c, double y, double e, int adapting) {
    int n = c->n, i, j;
    double u, acc;
    if (adapting) {
        int res = pn_dioph_solve(&c->dio, c->good, c->a_star, c->cond_max);
        if (res == PN_OK) {
            double sl = 0.0, sp = 0.0, nl[PN_MAXN], np_[PN_MAXN], s = c->dio.s;
            for (i = 0; i < n; ++i) { nl[i] = c->dio.x[i]; np_[i] = s * c->dio.x[n + i]; }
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
        c->last_cond = c->dio.cond;
    }
    /* eq. 12: L(q^-1) u = -P(q^-1) e */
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
    /* phi(k) = [-y(k)..-y(k-n+1), u(k)..u(k-n+1)] (eq. 14) */
    for (i = n - 1; i > 0; --i) c->phi[i] = c->phi[i - 1];
    c->phi[0] = -y;
    for (i = 2 * n - 1; i > n; --i) c->phi[i] = c->phi[i - 1];
    c->phi[n] = u;
    c->k++;
    return u;
}
