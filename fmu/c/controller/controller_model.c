/* controller_model.c -- see controller_model.h. Every operation is the one cosim/master.py and the
 * controller package do, in the same order, so that a run with this FMU gives the master's numbers
 * bit for bit (tests/test_controller_fmu.py); compiled without contraction (-ffp-contract=off), as
 * the project's controller kernels are. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "controller_model.h"

#define N_FINE ((long long)CTRL_FINE_RATIO)

/* math.pi */
static const double CTRL_PI = 3.141592653589793;

/* Python's max(a, b) and min(a, b): NaN in the first argument passes through (unlike fmax). */
static double py_max(double a, double b) { return (b > a) ? b : a; }
static double py_min(double a, double b) { return (b < a) ? b : a; }

const char *ctrl_error_text(int rc) {
    switch (rc) {
    case CTRL_BAD_STEP:
        return "the communication step is not a whole number of fine steps 1/(control_rate x fine ratio) "
               "(the default experiment's step size)";
    case CTRL_CROSSES_INSTANT:
        return "the communication step passes over a controller instant: stop at every instant "
               "t_j = j / control_rate and set beta(t_j) first";
    case CTRL_NONFINITE:
        return "the input beta or the controller output is not finite";
    case CTRL_NOISE_END:
        return "the sensor-noise table (the scenario's noise_counts, drawn for its duration) has ended: "
               "rebuild the FMU for a longer run";
    case CTRL_BAD_CONFIG:
        return "the adaptive controller's settings are out of range (forgetting in (0, 1], P0 > 0, dead_zone >= 0)";
    default:
        return "unknown error";
    }
}

void core_defaults(CtrlCore *c) {
    memset(c, 0, sizeof(*c));
    c->magic = CTRL_MAGIC;
    c->size = (unsigned)sizeof(CtrlCore);
    c->beta = CTRL_BETA_DEFAULT;
    c->dp = 0.0;
    memcpy(c->p, CTRL_P_DEFAULT, sizeof(c->p));
    core_start(c);
}

#if CTRL_ESTIMATOR == 1
/* The prediction-error estimator's settings (controller.pem.settings, filled in at build time). */
static int pem_start(const CtrlCore *c, PemState *st) {
    static const double damp[CTRL_PEM_NDAMP] = CTRL_PEM_DAMP;
    PemSettings ps;
    int i;
    memset(&ps, 0, sizeof ps);
    ps.Ts = 1.0 / c->p[CTRL_P_RATE];
    ps.forgetting = c->p[CTRL_P_FORGETTING];
    ps.P0 = CTRL_PEM_P0;
    ps.tau0 = CTRL_PEM_TAU0;
    ps.J0 = CTRL_PEM_J0;
    ps.tau_lo = CTRL_PEM_TAU_LO;
    ps.tau_hi = CTRL_PEM_TAU_HI;
    ps.grid = CTRL_PEM_GRID;
    ps.f_c = CTRL_PEM_F_C;
    ps.n_damp = CTRL_PEM_NDAMP;
    for (i = 0; i < CTRL_PEM_NDAMP; ++i) ps.damp[i] = damp[i];
    ps.warmup = CTRL_PEM_WARMUP;
    ps.min_samples = CTRL_PEM_MIN_SAMPLES;
    return pem_init(st, &ps) == PEM_OK ? CTRL_OK : CTRL_BAD_CONFIG;
}
#endif

/* The adaptive controller from the parameters (controller.adaptive.AdaptivePolePlacement.setup);
 * pem: its estimator, already started (its prior is the first estimate), or NULL for the RLS. */
static int adaptive_init(const CtrlCore *c, pn_adaptive *ad, const void *pem_state) {
#if CTRL_ESTIMATOR == 1
    const PemState *pem = (const PemState *)pem_state;
#else
    const void *pem = pem_state;
#endif
#if CTRL_KIND == 1
    pn_adaptive_config cfg;
    int i;
    memset(&cfg, 0, sizeof cfg);
    cfg.n = CTRL_ORDER;
    cfg.history = CTRL_ORDER;
#if CTRL_ESTIMATOR == 1
    /* the core's own RLS stays unused: any valid settings (controller.adaptive) */
    cfg.forgetting = 1.0;
    cfg.P0 = 1.0;
    for (i = 0; i < 2 * CTRL_ORDER; ++i) cfg.theta0[i] = pem->theta[i];   /* the estimator's prior */
#else
    (void)pem;
    cfg.forgetting = c->p[CTRL_P_FORGETTING];
    cfg.P0 = c->p[CTRL_P_P0];
    cfg.dead_zone = c->p[CTRL_P_DEAD_ZONE];
    cfg.cov_max = c->p[CTRL_P_COV_MAX];
#endif
    cfg.reset_trace_min = 0.0;
    for (i = 0; i < 2 * CTRL_ORDER; ++i) cfg.a_star[i] = CTRL_A_STAR[i];
    cfg.cond_max = CTRL_COND_MAX;
    cfg.u_limit = c->p[CTRL_P_U_LIMIT];
    cfg.lead_l[0] = 1.0;
    cfg.lead_l[1] = -c->p[CTRL_P_LEAD_P0];
    cfg.lead_p[0] = c->p[CTRL_P_LEAD_K];
    cfg.lead_p[1] = -c->p[CTRL_P_LEAD_K] * c->p[CTRL_P_LEAD_Z0];
    cfg.lead_nl = cfg.lead_np = 2;
    return pn_adaptive_init(ad, &cfg) == PN_OK ? CTRL_OK : CTRL_BAD_CONFIG;
#else
    (void)c; (void)ad; (void)pem;
    return CTRL_OK;
#endif
}

/* Estimator and controller from the parameters into s. */
static int controller_start(const CtrlCore *c, CtrlSample *s) {
#if CTRL_ESTIMATOR == 1
    if (pem_start(c, &s->pem) != CTRL_OK) return CTRL_BAD_CONFIG;
    return adaptive_init(c, &s->ad, &s->pem);
#else
    return adaptive_init(c, &s->ad, NULL);
#endif
}

void core_start(CtrlCore *c) {
    memset(&c->s, 0, sizeof c->s);
    c->s.kp = c->p[CTRL_P_KP];
    c->s.G = c->p[CTRL_P_DP_GAIN];
    c->s.estimating = 1;
    (void)controller_start(c, &c->s);   /* checked by core_check */
    c->k = 0;
    c->pending = 0;
}

int core_valid(const CtrlCore *c) {
    return c->magic == CTRL_MAGIC && c->size == (unsigned)sizeof(CtrlCore);
}

/* Encoder: controller.quantizers.Encoder.counts. */
static double encoder(double beta) {
    double q = 2.0 * CTRL_PI / (double)CTRL_COUNTS_PER_REV;
    double x = beta / q;
#if CTRL_ENCODER_ROUND
    return floor(x + 0.5);
#else
    /* the encoder's slack for exact multiples of q */
    return floor(x + 1e-12 * py_max(1.0, fabs(x)));
#endif
}

/* D/A converter: controller.quantizers.DAC.quantize (offset binary, saturating). */
static double dac(double v, double range) {
    double v_min = -range, v_max = range;
    double levels = (double)(1LL << CTRL_DAC_BITS);
    double step = (v_max - v_min) / levels;
    double code = floor((v - v_min) / step + 0.5);
    if (code < 0.0) code = 0.0;
    if (code > levels - 1.0) code = levels - 1.0;
    return v_min + code * step;
}

/* y_d(t) [counts]: cosim.master.Master.reference, the components added in order. */
static double reference(const CtrlCore *c, const CtrlSample *s, double t) {
    double y = c->p[CTRL_P_NOMINAL], prev = c->p[CTRL_P_NOMINAL];
    int i;
    for (i = 0; i < CTRL_NREF; ++i) {
        double a = CTRL_REF_A[i], f = CTRL_REF_F[i], t0 = CTRL_REF_START[i];
        switch (CTRL_REF_KIND[i]) {
        case 0: /* sine */
            y += t >= t0 ? a * sin(2.0 * CTRL_PI * f * (t - t0) + CTRL_REF_PHASE[i]) : 0.0;
            break;
        case 1: { /* square: numpy's sign of sin + 1e-300 */
            double sv = sin(2.0 * CTRL_PI * f * (t - t0)) + 1e-300;
            double sg = sv > 0.0 ? 1.0 : (sv < 0.0 ? -1.0 : 0.0);
            y += t >= t0 ? a * sg : 0.0;
            break;
        }
        case 2: /* step at t0 */
            y += t >= t0 ? a : 0.0;
            break;
        default: { /* ramp: slope a from t0 to CTRL_REF_STOP */
            double tc = t < t0 ? t0 : (t > CTRL_REF_STOP[i] ? CTRL_REF_STOP[i] : t);
            y += a * (tc - t0);
            break;
        }
        }
    }
    /* reference.nominal events: y_d += value - previous nominal, from their instant on */
    for (i = 0; i < s->next_event; ++i) {
        if (CTRL_EV_KEY[i] == CTRL_EV_NOMINAL) {
            y += CTRL_EV_VALUE[i] - prev;
            prev = CTRL_EV_VALUE[i];
        }
    }
    return y;
}

/* The lead compensator u = -C(q) e with C = K (1 - z0 q^-1) / (1 - p0 q^-1) in the form of eq. 12
 * (controller.compensator.PolynomialCompensator with l = [1, -p0], p = [K, -K z0]). */
static double lead_step(const CtrlCore *c, CtrlSample *s, double e) {
    double K = c->p[CTRL_P_LEAD_K], ul = c->p[CTRL_P_U_LIMIT];
    double l1 = -c->p[CTRL_P_LEAD_P0], p1 = -K * c->p[CTRL_P_LEAD_Z0];
    double acc = -K * e, u;
    int i;
    acc -= p1 * s->eh[0];
    acc -= l1 * s->uh[0];
    u = acc / 1.0;
    u = py_min(py_max(u, -ul), ul);
    for (i = CTRL_MAXH - 1; i > 0; --i) { s->eh[i] = s->eh[i - 1]; s->uh[i] = s->uh[i - 1]; }
    s->eh[0] = e;
    s->uh[0] = u;
    return u;
}

/* The sample of instant s->j with the encoder reading of beta, into *o. */
static int sample(const CtrlCore *c, const CtrlSample *s, double beta, CtrlSample *o) {
    double Ts = 1.0 / c->p[CTRL_P_RATE];
    double t, counts, yref, u, u_out;
    *o = *s;
    t = (double)s->j * Ts;
    if (!isfinite(beta)) return CTRL_NONFINITE;
#if CTRL_NNOISE > 0
    if (s->j >= CTRL_NNOISE) return CTRL_NOISE_END;
    beta = beta + CTRL_NOISE[s->j];
#endif
    counts = encoder(beta);
    while (o->next_event < CTRL_NEV && CTRL_EV_J[o->next_event] <= s->j) {
        int i = o->next_event++;
        if (CTRL_EV_KEY[i] == CTRL_EV_KP) o->kp = CTRL_EV_VALUE[i];
        else if (CTRL_EV_KEY[i] == CTRL_EV_DP_GAIN) o->G = CTRL_EV_VALUE[i];
#if CTRL_ESTIMATOR == 0
        else if (CTRL_EV_KEY[i] == CTRL_EV_FORGETTING) o->ad.rls.lam = CTRL_EV_VALUE[i];
#endif
        else if (CTRL_EV_KEY[i] == CTRL_EV_ESTIMATION) o->estimating = CTRL_EV_VALUE[i] != 0.0;
#if CTRL_KIND == 1
        else if (CTRL_EV_KEY[i] == CTRL_EV_POLES) pn_adaptive_set_poles(&o->ad, CTRL_EV_ASTAR[(int)CTRL_EV_VALUE[i]]);
#endif
    }
    yref = reference(c, o, t);
#if CTRL_KIND == 1 && CTRL_ESTIMATOR == 1
    /* AdaptivePolePlacement.step with an external estimator: its update with the core's regressor,
     * the estimate offered to the design (a non-finite one restarts the estimator), the rest */
    if (o->ad.k > 0 && o->estimating) {
        pem_update(&o->pem, o->ad.phi, counts);
        if (pn_adaptive_offer(&o->ad, o->pem.theta)) pem_reset(&o->pem);
    }
    u = pn_adaptive_control(&o->ad, counts, counts - yref, t >= c->p[CTRL_P_SWITCH]);
#elif CTRL_KIND == 1
    /* AdaptivePolePlacement.step: the lead until switch_time, the RLS learning from the start */
    u = pn_adaptive_step(&o->ad, counts, counts - yref, o->estimating, t >= c->p[CTRL_P_SWITCH]);
#else
    u = lead_step(c, o, counts - yref);
#endif
    if (!isfinite(u)) return CTRL_NONFINITE;
#if CTRL_DELAY > 0
    u_out = o->dbuf[o->dpos];
    o->dbuf[o->dpos] = u;
    o->dpos = (o->dpos + 1) % CTRL_DELAY;
#else
    u_out = u;
#endif
    o->u_dac = dac(u_out, c->p[CTRL_P_DAC_RANGE]);
    o->dp_d = o->G * o->u_dac;
    o->counts = counts;
    o->yref = yref;
    o->u = u;
    o->j = s->j + 1;
    return CTRL_OK;
}

static int at_instant(const CtrlCore *c) { return c->k % N_FINE == 0; }

int core_outputs(CtrlCore *c, CtrlWork *w) {
    (void)w;
    if (at_instant(c) && !c->pending) {
        if (sample(c, &c->s, c->beta, &c->next) != CTRL_OK) return CORE_EVAL_ERROR;
        c->pending = 1;
    }
    return CORE_OK;
}

int core_get(CtrlCore *c, CtrlWork *w, unsigned vr, double *value) {
    const CtrlSample *o;
    if (vr == VR_TIME) { *value = c->t; return CORE_OK; }
    if (vr == VR_BETA) { *value = c->beta; return CORE_OK; }
    if (vr == VR_DP) { *value = c->dp; return CORE_OK; }
    if (vr >= VR_P0 && vr < VR_P0 + CTRL_NP) { *value = c->p[vr - VR_P0]; return CORE_OK; }
    if (vr < VR_U_VALVE || vr > VR_U_CTRL) return CORE_UNKNOWN_VR;
    if (core_outputs(c, w) != CORE_OK) return CORE_EVAL_ERROR;
    o = at_instant(c) ? &c->next : &c->s;
    switch (vr) {
    case VR_U_VALVE: {
        /* eq. 8 on the pressure difference at this communication point */
        double v = o->kp * (o->dp_d - c->dp), vs = c->p[CTRL_P_V_SAT];
        if (v > vs) v = vs;
        else if (v < -vs) v = -vs;
        *value = v;
        break;
    }
    case VR_U_DAC: *value = o->u_dac; break;
    case VR_COUNTS: *value = o->counts; break;
    case VR_REF: *value = o->yref; break;
    default: *value = o->u; break;
    }
    return CORE_OK;
}

int core_set(CtrlCore *c, unsigned vr, double value, char *msg, size_t n) {
    unsigned i;
    if (vr == VR_BETA || vr == VR_DP) {
        if (!isfinite(value)) {
            snprintf(msg, n, "%s = %g is not finite", vr == VR_BETA ? "beta" : "dp", value);
            return CORE_BAD_VALUE;
        }
        if (vr == VR_BETA) { c->beta = value; c->pending = 0; }
        else c->dp = value;   /* u_valve reads it; the sample does not */
        return CORE_OK;
    }
    if (vr < VR_P0 || vr >= VR_P0 + CTRL_NP) {
        snprintf(msg, n, "value reference %u is not an input or a parameter of this FMU", vr);
        return CORE_UNKNOWN_VR;
    }
    i = vr - VR_P0;
    if (c->initialized && CTRL_P_FIXED[i]) {
        snprintf(msg, n, "parameter %s is fixed: set it before initialisation (ExitInitializationMode)",
                 CTRL_P_NAME[i]);
        return CORE_NOT_SETTABLE;
    }
    if (!(value >= CTRL_P_MIN[i] && value <= CTRL_P_MAX[i])) {
        snprintf(msg, n, "%s = %g [%s] is outside [%g, %g]", CTRL_P_NAME[i], value, CTRL_P_UNIT[i],
                 CTRL_P_MIN[i], CTRL_P_MAX[i]);
        return CORE_BAD_VALUE;
    }
    c->p[i] = value;
    if (!c->initialized) core_start(c);
    else if (i == CTRL_P_KP) c->s.kp = c->next.kp = value;   /* tunable: from now on */
    else if (i == CTRL_P_DP_GAIN) { c->s.G = value; c->pending = 0; }
#if CTRL_KIND == 1 && CTRL_ESTIMATOR == 0
    else if (i == CTRL_P_FORGETTING) { c->s.ad.rls.lam = value; c->pending = 0; }
#endif
    return CORE_OK;
}

int core_check(const CtrlCore *c, char *msg, size_t n) {
    double p0 = c->p[CTRL_P_LEAD_P0];
    CtrlSample *scratch;
    int rc;
    if (!(p0 > -1.0 && p0 < 1.0)) {
        snprintf(msg, n, "lead_p0 = %g must lie in (-1, 1) for a stable compensator", p0);
        return 1;
    }
    /* on the heap: with the prediction-error estimator a sample's state is 250 kB */
    scratch = (CtrlSample *)malloc(sizeof *scratch);
    if (!scratch) {
        snprintf(msg, n, "out of memory");
        return 1;
    }
    rc = controller_start(c, scratch);
    free(scratch);
    if (rc != CTRL_OK) {
        snprintf(msg, n, "%s", ctrl_error_text(CTRL_BAD_CONFIG));
        return 1;
    }
    return 0;
}

int core_step(CtrlCore *c, CtrlWork *w, double h) {
    double hf = 1.0 / c->p[CTRL_P_RATE] / (double)CTRL_FINE_RATIO;
    double m = floor(h / hf + 0.5);
    if (!(fabs(m * hf - h) <= 1e-9 * hf)) return CTRL_BAD_STEP;
    if (m == 0.0) return CTRL_OK;
    if ((double)(c->k % N_FINE) + m > (double)N_FINE) return CTRL_CROSSES_INSTANT;
    if (at_instant(c)) {
        if (core_outputs(c, w) != CORE_OK) return CTRL_NONFINITE;
        c->s = c->next;
    }
    c->k += (long long)m;
    c->t += h;
    c->pending = 0;
    return CTRL_OK;
}
