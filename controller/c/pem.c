/* The prediction-error estimator of section 5's model ("pem", "pem-damped"), compiled.
 *
 * The same arithmetic as controller/pem.py's Python oracle (ReferencePEM), in the same order of
 * operations (the same libm exp and expm1 for the grid), so that the two agree to the last bit on
 * one machine; the tests allow 1e-9 relative and ask for the same grid point. What does not
 * depend on the whole grid is computed once, with the same values the oracle repeats: the
 * filtered input s once per tau (not per damping value), the filtered output F y and its sums
 * once per damping value (not per tau); and the criterion V is formed in the pass that updates
 * the sums, instead of a second pass over them.
 *
 * Plain C99 + libm, no globals, no allocation: the caller owns the PemState (pem.h).
 */
#include <math.h>

#include "pem.h"

#ifndef M_PI  /* POSIX, not C99: the double nearest pi, as Python's math.pi */
#define M_PI 3.14159265358979323846
#endif

/* ------------------------------------------------------------------------------- the model */

/* (e^z - 1 - z) / z^2, accurate near 0 */
static double phi2(double z) {
    if (fabs(z) < 1e-4) return 0.5 + z / 6.0 + z * z / 24.0;
    return (expm1(z) - z) / (z * z);
}

/* int_0^t exp(-c (t - s)) ds = (1 - exp(-c t)) / c */
static double psi1(double c, double t) {
    return c * t == 0.0 ? t : -expm1(-c * t) / c;
}

/* unit-step response at t of y'' = f - a y', f' = b (u - f) from rest (pem.py's _step_position) */
static double step_position(double a, double b, double t) {
    double p1 = t * t * phi2(-a * t), p2, d = a - b;
    double fa = fabs(a), fb = fabs(b);
    if (fabs(d) > 1e-6 * (fb > fa ? fb : fa)) {
        p2 = (psi1(b, t) - psi1(a, t)) / d;
    } else {  /* a -> b: minus the derivative of psi1 in c */
        double c = 0.5 * (a + b);
        p2 = -(t * exp(-c * t) - psi1(c, t)) / c;
    }
    return p1 - p2;
}

/* eq. 18 (controller/arma.py's reduced_arma) */
static void reduced_arma(double J, double t, double T, double *th) {
    double E = exp(-T / t), omE = -expm1(-T / t);
    th[0] = -2.0 - E;
    th[1] = 1.0 + 2.0 * E;
    th[2] = -E;
    th[3] = (t * t * omE - T * t + 0.5 * T * T) / J;
    th[4] = (-2.0 * t * t * omE + T * t * (1.0 + E) + 0.5 * T * T * omE) / J;
    th[5] = (t * t * omE - T * t * E - 0.5 * T * T * E) / J;
}

void pem_model(double Ts, double tau, double J_hat, double a, double *th) {
    double b, y[4], h1, h2, h3, d, p, a1, a2;
    int k;
    if (a == 0.0) {
        reduced_arma(J_hat, tau, Ts, th);
        return;
    }
    b = 1.0 / tau;
    for (k = 0; k < 4; ++k) y[k] = step_position(a, b, (double)k * Ts);
    h1 = y[1] - y[0];
    h2 = y[2] - y[1];
    h3 = y[3] - y[2];
    d = exp(-a * Ts);
    p = exp(-Ts / tau);
    a1 = -(1.0 + d + p);
    a2 = d + p + d * p;
    th[0] = a1;
    th[1] = a2;
    th[2] = -d * p;
    th[3] = h1 / J_hat;
    th[4] = (h2 + a1 * h1) / J_hat;
    th[5] = (h3 + a1 * h2 + a2 * h1) / J_hat;
}

/* -------------------------------------------------------------------------------- settings */

int pem_init(PemState *st, const PemSettings *cfg) {
    double lam = cfg->forgetting, Ts = cfg->Ts, lo = cfg->tau_lo, hi = cfg->tau_hi, f, step;
    int nx = cfg->grid, na = cfg->n_damp, i, j;
    if (!(lam > 0.0 && lam <= 1.0)) return PEM_E_FORGETTING;
    if (!(Ts > 0.0 && isfinite(Ts))) return PEM_E_TS;
    if (!(cfg->P0 > 0.0 && isfinite(cfg->P0))) return PEM_E_P0;
    if (!(cfg->tau0 > 0.0 && isfinite(cfg->tau0) && cfg->J0 > 0.0 && isfinite(cfg->J0))) return PEM_E_PRIOR;
    if (!(nx >= 5 && nx <= PEM_MAX_TAU)) return PEM_E_GRID;
    if (!(cfg->f_c > 0.0 && cfg->f_c < 0.25 / Ts)) return PEM_E_F_C;
    if (!(lo > 0.0 && lo < hi && isfinite(hi))) return PEM_E_TAU_BOUNDS;
    if (!(na >= 1 && na <= PEM_MAX_DAMP && nx * na <= PEM_MAX_GRID)) return PEM_E_DAMPING;
    for (j = 0; j < na; ++j)
        if (!(cfg->damp[j] >= 0.0 && isfinite(cfg->damp[j]))) return PEM_E_DAMPING;
    st->nx = nx;
    st->na = na;
    st->G = nx * na;
    st->Ts = Ts;
    st->lam = lam;
    st->P0 = cfg->P0;
    st->tau0 = cfg->tau0;
    st->J0 = cfg->J0;
    /* numpy.linspace's arithmetic: i * step + start, the last point exactly the end */
    {
        double x0 = log(lo), x1 = log(hi);
        step = (x1 - x0) / (double)(nx - 1);
        for (i = 0; i < nx; ++i) st->xs[i] = (double)i * step + x0;
        st->xs[nx - 1] = x1;
    }
    for (j = 0; j < na; ++j) {
        st->ad[j] = cfg->damp[j];
        st->dg[j] = exp(-st->ad[j] * Ts);
    }
    st->f = f = exp(-2.0 * M_PI * cfg->f_c * Ts);
    for (i = 0; i < nx; ++i) {
        double tau = exp(st->xs[i]), p = exp(-Ts / tau);
        /* 1 / (F (1 - p q^-1)): s(k) = c1 s(k-1) + c2 s(k-2) + c3 s(k-3) + u(k) */
        st->c[0][i] = 2 * f + p;
        st->c[1][i] = -(f * f + 2 * f * p);
        st->c[2][i] = f * f * p;
        for (j = 0; j < na; ++j) {
            int k = j * nx + i;
            double th[6];
            pem_model(Ts, tau, 1.0, st->ad[j], th);
            st->beta[0][k] = th[3];
            st->beta[1][k] = th[4];
            st->beta[2][k] = th[5];
        }
    }
    st->warmup = cfg->warmup >= 0 ? cfg->warmup : (int)nearbyint(4.0 / (1.0 - f));
    if (cfg->min_samples >= 0.0) {
        st->min_samples = cfg->min_samples;
    } else if (lam < 1.0) {
        double m = 0.5 / (1.0 - lam);
        st->min_samples = m < 200.0 ? m : 200.0;
    } else {
        st->min_samples = 200.0;
    }
    pem_reset(st);
    return PEM_OK;
}

void pem_reset(PemState *st) {
    int G = st->G, na = st->na, k, r;
    st->tau = st->tau0;
    st->J_hat = st->J0;
    st->damping_rate = 0.0;
    pem_model(st->Ts, st->tau, st->J_hat, 0.0, st->theta);
    for (r = 0; r < 3; ++r) {
        st->rs[r] = r;
        for (k = 0; k < st->nx; ++k) st->s[r][k] = 0.0;
    }
    st->has_ym = 0;
    st->ym[0] = st->ym[1] = 0.0;
    for (k = 0; k < na; ++k) st->fy[0][k] = st->fy[1][k] = st->Syy[k] = st->Sy[k] = 0.0;
    for (k = 0; k < G; ++k) {
        st->Syu[k] = st->Suu[k] = st->Su[k] = 0.0;
        st->V[0][k] = st->V[1][k] = NAN;
    }
    st->v_cur = 0;
    st->S1 = 0.0;
    st->P[0] = st->P[1] = st->P0;
    st->i = 0;
    st->n_updates = 0;
    st->at_bound = 0;
    st->grid_index = -1;
    st->prediction_error = 0.0;
}

/* ------------------------------------------------------------------------------ the update */

/* Parabolic refinement of the grid minimum i of V(x) (x possibly non-uniform; V with a stride):
 * x*, the signed fraction of the step moved and d2V/dx2, the move clipped to half a step.
 * pem.py's _refine, including Python's min/max on the clip. */
static void refine(const double *x, const double *V, int stride, int n, int i,
                   double *xs, double *frac, double *curv) {
    double vm, v0, vp, h0, h1, d0, d1, d2, slope, dx, hi_, lo_;
    *xs = x[i];
    *frac = 0.0;
    *curv = NAN;
    if (!(i > 0 && i < n - 1)) return;
    vm = V[(i - 1) * stride];
    v0 = V[i * stride];
    vp = V[(i + 1) * stride];
    if (!(isfinite(vm) && isfinite(vp))) return;
    h0 = x[i] - x[i - 1];
    h1 = x[i + 1] - x[i];
    d0 = (v0 - vm) / h0;
    d1 = (vp - v0) / h1;
    d2 = 2.0 * (d1 - d0) / (h0 + h1);
    if (!(d2 > 0.0)) return;
    slope = (d0 * h1 + d1 * h0) / (h0 + h1);  /* slope at x[i] of the parabola through the 3 */
    hi_ = 0.5 * h1;
    dx = -slope / d2;
    dx = dx < hi_ ? dx : hi_;                /* Python's min(0.5 h1, dx) */
    lo_ = -0.5 * h0;
    dx = dx > lo_ ? dx : lo_;                /* Python's max(-0.5 h0, .) */
    *xs = x[i] + dx;
    *frac = dx / (dx > 0.0 ? h1 : h0);
    *curv = d2;
}

/* The grid minimum of V (computed by pem_update) and its refinement: 1 when a new estimate was
 * made (nothing changes when no grid point gives a finite criterion). */
static int estimate(PemState *st) {
    int nx = st->nx, na = st->na, G = st->G, j, i, k, kmin = -1;
    double S1 = st->S1, *V = st->V[1 - st->v_cur], *g = st->g, vmin = INFINITY;
    double xs, dxi, curv, as_, dai, dummy, gs, tau, sig2, Vk, suuk;
    /* numpy.argmin: the first minimum, or the first nan (then no estimate) */
    for (k = 0; k < G; ++k) {
        if (isnan(V[k])) return 0;
        if (kmin < 0 || V[k] < vmin) { vmin = V[k]; kmin = k; }
    }
    if (!isfinite(vmin)) return 0;
    st->v_cur = 1 - st->v_cur;
    j = kmin / nx;
    i = kmin % nx;
    /* a = 0 (the grid's start) is section 5's model, a physical bound, not a search bound */
    st->at_bound = i == 0 || i == nx - 1 || (na > 1 && j == na - 1);
    st->grid_index = kmin;
    refine(st->xs, V + j * nx, 1, nx, i, &xs, &dxi, &curv);
    if (na > 1) {
        refine(st->ad, V + i, nx, na, j, &as_, &dai, &dummy);
    } else {
        as_ = 0.0;
        dai = 0.0;
    }
    /* g at the refined point: linear in each direction from the grid minimum */
    gs = g[kmin];
    if (dxi != 0.0) gs += (g[kmin + (dxi > 0.0 ? 1 : -1)] - g[kmin]) * fabs(dxi);
    if (dai != 0.0) gs += (g[kmin + (dai > 0.0 ? nx : -nx)] - g[kmin]) * fabs(dai);
    if (!(gs > 0.0)) gs = g[kmin];
    tau = exp(xs);
    st->tau = tau;
    st->J_hat = 1.0 / gs;
    st->damping_rate = as_;
    pem_model(st->Ts, tau, st->J_hat, as_, st->theta);
    /* relative covariance of (ln tau, ln J_hat): sigma^2 (S^T S)^-1 with the residual variance */
    Vk = V[kmin];
    sig2 = (0.0 > Vk ? 0.0 : Vk) / S1;
    suuk = st->Suu[kmin] - st->Su[kmin] * st->Su[kmin] / S1;
    st->P[0] = curv > 0.0 ? 2.0 * sig2 / curv : st->P0;
    st->P[1] = suuk > 0.0 ? sig2 / (suuk * gs * gs) : st->P0;
    return 1;
}

int pem_update(PemState *st, const double *phi, double y) {
    int nx = st->nx, na = st->na, j, i, r0 = st->rs[0], r1 = st->rs[1], r2 = st->rs[2], warm, est;
    double u = phi[3], f = st->f, y1, y2, pred = 0.0, lam = st->lam, S1;
    const double *c0 = st->c[0], *c1 = st->c[1], *c2 = st->c[2];
    const double *sa = st->s[r0], *sb = st->s[r1];   /* s(k-1), s(k-2) */
    double *sn = st->s[r2];                           /* s(k-3), overwritten by s(k) */
    for (i = 0; i < 6; ++i) pred += st->theta[i] * phi[i];
    st->prediction_error = y - pred;
    if (!st->has_ym) {  /* no pre-windowing: the past equals the first reading */
        st->ym[0] = st->ym[1] = -phi[0];
        st->has_ym = 1;
    }
    y1 = st->ym[0];
    y2 = st->ym[1];
    st->ym[0] = y;
    st->ym[1] = y1;
    st->i += 1;
    st->n_updates += 1;
    warm = st->i <= st->warmup;
    if (!warm) st->S1 = lam * st->S1 + 1.0;
    S1 = st->S1;
    est = !warm && S1 >= st->min_samples;
    /* the filtered input: 1 / (F (1 - p q^-1)) u depends on tau only, the same for every a */
    for (i = 0; i < nx; ++i) sn[i] = c0[i] * sa[i] + c1[i] * sb[i] + c2[i] * sn[i] + u;
    st->rs[0] = r2;
    st->rs[1] = r0;
    st->rs[2] = r1;
    for (j = 0; j < na; ++j) {
        /* (1 - q^-1)(1 - d q^-1) y_m = (y - y1) - d (y1 - y2), then 1 / F */
        double fy = 2.0 * f * st->fy[0][j] - f * f * st->fy[1][j] + ((y - y1) - st->dg[j] * (y1 - y2));
        const int k0 = j * nx;
        const double *b0 = st->beta[0] + k0, *b1 = st->beta[1] + k0, *b2 = st->beta[2] + k0;
        double *Syu = st->Syu + k0, *Suu = st->Suu + k0, *Su = st->Su + k0;
        double Sy, syy, *V = st->V[1 - st->v_cur] + k0, *g = st->g + k0;
        st->fy[1][j] = st->fy[0][j];
        st->fy[0][j] = fy;
        if (warm) continue;
        st->Syy[j] = st->Syy[j] * lam + fy * fy;
        st->Sy[j] = Sy = st->Sy[j] * lam + fy;
        if (!est) {
            for (i = 0; i < nx; ++i) {
                double fu = b0[i] * sn[i] + b1[i] * sa[i] + b2[i] * sb[i];   /* F u(k+1) */
                Syu[i] = Syu[i] * lam + fy * fu;
                Suu[i] = Suu[i] * lam + fu * fu;
                Su[i] = Su[i] * lam + fu;
            }
            continue;
        }
        /* the same sums, then V(tau, a) and g(tau, a) in closed form (variable projection) */
        syy = st->Syy[j] - Sy * Sy / S1;
        for (i = 0; i < nx; ++i) {
            double fu = b0[i] * sn[i] + b1[i] * sa[i] + b2[i] * sb[i];
            double syu, suu, gi, su;
            Syu[i] = Syu[i] * lam + fy * fu;
            Suu[i] = Suu[i] * lam + fu * fu;
            Su[i] = su = Su[i] * lam + fu;
            syu = Syu[i] - Sy * su / S1;
            suu = Suu[i] - su * su / S1;
            g[i] = gi = syu / suu;
            V[i] = (suu > 0.0 && gi > 0.0) ? syy - syu * gi : INFINITY;
        }
    }
    return est ? estimate(st) : 0;
}
