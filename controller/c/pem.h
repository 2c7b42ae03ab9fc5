/* The prediction-error estimator of section 5's model (controller/pem.py has the derivation and
 * the Python oracle this code is tested against): plain C99 + libm, no globals, no allocation.
 *
 * The caller owns one PemState (fixed maximum sizes, 163 kB), fills a PemSettings, calls
 * pem_init once and pem_update every sample. The header is also the declaration cffi reads
 * (common/native.py): typedef structs, prototypes and integer #defines only.
 */
#ifndef PNEUMO_PEM_H
#define PNEUMO_PEM_H

/* grid sizes: tau points, damping values, and their product */
#define PEM_MAX_TAU 256
#define PEM_MAX_DAMP 16
#define PEM_MAX_GRID 2048

/* pem_init's results: 0 or one of these */
#define PEM_OK 0
#define PEM_E_TS -1
#define PEM_E_FORGETTING -2
#define PEM_E_P0 -3
#define PEM_E_PRIOR -4
#define PEM_E_TAU_BOUNDS -5
#define PEM_E_GRID -6
#define PEM_E_F_C -7
#define PEM_E_DAMPING -8

typedef struct {
    double Ts;              /* sampling interval [s] */
    double forgetting;      /* lambda of eq. 15, in (0, 1] */
    double P0;              /* prior relative variance of tau and J_hat, > 0 */
    double tau0, J0;        /* prior tau [s] and J_hat [V s^2 / count], > 0 */
    double tau_lo, tau_hi;  /* search range of tau [s], 0 < lo < hi */
    int grid;               /* tau grid points (log-spaced), 5 .. PEM_MAX_TAU */
    double f_c;             /* noise model corner [Hz], in (0, 0.25 / Ts) */
    int n_damp;             /* 1: section 5's model (damp[0] = 0); > 1: the damping grid */
    double damp[PEM_MAX_DAMP]; /* damping rates a [1/s], >= 0 */
    int warmup;             /* samples skipped while the filters settle; < 0: round(4 / (1 - f)) */
    double min_samples;     /* effective samples before the estimate leaves the prior; < 0: default */
} PemSettings;

typedef struct {
    /* settings, fixed by pem_init */
    int nx, na, G;          /* tau points, damping values, nx * na (index j * nx + i) */
    int warmup;
    double Ts, lam, P0, f, min_samples, tau0, J0;
    double xs[PEM_MAX_TAU]; /* ln tau */
    double ad[PEM_MAX_DAMP];/* damping rates a [1/s] */
    double dg[PEM_MAX_DAMP];/* exp(-a Ts) */
    double c[3][PEM_MAX_TAU];     /* 1 / (F (1 - p q^-1)) recursion per tau */
    double beta[3][PEM_MAX_GRID]; /* B for J_hat = 1 per grid point */
    /* state */
    double s[3][PEM_MAX_TAU];     /* filtered input per tau, a ring: s[rs[0]] = s(k-1), s[rs[1]], s[rs[2]] */
    int rs[3];
    int has_ym;
    double ym[2];                 /* y_m(k), y_m(k-1) */
    double fy[2][PEM_MAX_DAMP];   /* F y(k), F y(k-1): they depend on the damping only */
    double Syy[PEM_MAX_DAMP], Sy[PEM_MAX_DAMP];
    double Syu[PEM_MAX_GRID], Suu[PEM_MAX_GRID], Su[PEM_MAX_GRID];
    double S1;
    double V[2][PEM_MAX_GRID];    /* V[v_cur]: the criterion of the last estimate (nan before) */
    int v_cur;
    double g[PEM_MAX_GRID];       /* scratch: 1 / J_hat per grid point */
    long i, n_updates;
    /* results */
    double theta[6];              /* [a1, a2, a3, b1, b2, b3] of the estimate */
    double tau, J_hat, damping_rate;
    double P[2];                  /* relative variances of ln tau and ln J_hat */
    int at_bound;
    int grid_index;               /* j * nx + i of the last estimate's grid minimum; -1 before */
    double prediction_error;
} PemState;

/* Check the settings and start from the prior: PEM_OK or a PEM_E_* code (the state untouched). */
int pem_init(PemState *st, const PemSettings *cfg);

/* Back to the prior, settings kept. */
void pem_reset(PemState *st);

/* Add (phi(k), y(k+1)), phi = [-y(k), -y(k-1), -y(k-2), u(k), u(k-1), u(k-2)] (eq. 14's
 * regressor), forget with lambda (eq. 15) and re-estimate; 1 when theta changed (a new
 * estimate), else 0. */
int pem_update(PemState *st, const double *phi, double y_next);

/* theta = [a1, a2, a3, b1, b2, b3]: the ZOH of 1 / (J_hat s (s + a) (tau s + 1)) (eq. 18 for a = 0). */
void pem_model(double Ts, double tau, double J_hat, double a, double *theta);

#endif
