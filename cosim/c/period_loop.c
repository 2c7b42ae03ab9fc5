/* The master's controller instants (see period_loop.h): Master._sample and Master._advance of
 * cosim/master.py for the common case, in the same floating-point order (the Python code is the
 * oracle, tests/test_period_loop.py compares every recorded column).
 *
 * A sample is started only when none of the checks that end a run in Python would fire (beta not
 * finite, counts outside the stroke, a pressure outside its limits, an output over the limit):
 * they depend on the outputs alone, so they are made before the controller steps, and Python then
 * runs that sample itself, raising the same fault with the same message and the same row.
 */
#include <math.h>
#include <stddef.h>
#include <string.h>

#include "fine_loop.h"
#include "period_loop.h"

typedef double (*ctrl_step_t)(void *, double, double, int, int);
typedef int (*fine_run_t)(pn_fine_loop *, int, double, const double *);

/* object pointers to functions bytewise (see fine_loop.c) */
typedef void (*any_fn)(void);

static any_fn as_fn(void *p) {
    any_fn f;
    memcpy(&f, &p, sizeof f);
    return f;
}

/* Encoder.counts of controller/quantizers.py: 0 when x / q is not finite (Python raises there) */
static int encoder_counts(const pn_period_loop *c, double x, double *counts) {
    double r = x / c->q, slack;
    if (!isfinite(r)) return 0;
    if (c->enc_round) {
        *counts = floor(r + 0.5);
    } else {
        /* Python's max(1.0, abs(r)) */
        slack = fabs(r) > 1.0 ? fabs(r) : 1.0;
        *counts = floor(r + 1e-12 * slack);
    }
    return 1;
}

/* the checks of Master._sample that depend on the outputs y only: 1 when all pass */
static int checks_pass(const pn_period_loop *c, const double *y, int ny, double counts) {
    if (!(c->lo <= counts && counts <= c->hi)) return 0;
    if (c->i_pa >= 0 && !(c->p_min <= y[c->i_pa] && y[c->i_pa] <= c->p_max)) return 0;
    if (c->i_pb >= 0 && !(c->p_min <= y[c->i_pb] && y[c->i_pb] <= c->p_max)) return 0;
    for (int i = 0; i < ny; ++i)
        if (!(fabs(y[i]) <= c->limit)) return 0;   /* NaN included */
    return 1;
}

/* DAC.quantize: saturate, then the nearest of the 2^bits levels */
static double dac(const pn_period_loop *c, double v) {
    double code = floor((v - c->dac_vmin) / c->dac_step + 0.5);
    if (code < 0.0) code = 0.0;
    if (code > c->dac_top) code = c->dac_top;
    return c->dac_vmin + code * c->dac_step;
}

/* RunRecorder._record_parts: the row as Python builds it, NaN where it is filled later (P_trace
 * from the diagonal terms in aux, the three radii) */
static void record(pn_period_loop *c, const double *y, const double *head, double adapting) {
    int n = c->n, m = 2 * n, i;
    int nl = *c->nl < n ? *c->nl : n, np_ = *c->np < n ? *c->np : n;
    double *row = c->rows + (size_t)c->n_rows * (size_t)c->ncols, *aux = c->aux + (size_t)c->n_rows * (size_t)(2 + m);
    double pa = c->i_pa >= 0 ? y[c->i_pa] : NAN, pb = c->i_pb >= 0 ? y[c->i_pb] : NAN;
    memcpy(row, head, 7 * sizeof(double));   /* t, y_ref, counts, beta, u, u_dac, dp_d */
    row[7] = c->i_dp >= 0 ? y[c->i_dp] : pa - pb;
    row[8] = pa;
    row[9] = pb;
    row[10] = ((const pn_fine_loop *)c->fine)->v;
    row += 11;
    for (i = 0; i < m; ++i) *row++ = c->theta[i];
    for (i = 0; i < n; ++i) *row++ = i < nl ? c->l[i] : NAN;
    for (i = 0; i < n; ++i) *row++ = i < np_ ? c->p[i] : NAN;
    *row++ = NAN;
    *row++ = adapting;
    *row++ = c->n_events;
    *row++ = c->at_bound;
    *row++ = c->trace_limit;
    *row++ = NAN;
    *row++ = NAN;
    *row = NAN;
    aux[0] = nl;
    aux[1] = np_;
    for (i = 0; i < m; ++i) aux[2 + i] = c->P[(size_t)i * (size_t)m + (size_t)i];
    c->n_rows++;
}

int pn_period_loop_run(pn_period_loop *c, int j_end) {
    pn_fine_loop *fine = (pn_fine_loop *)c->fine;
    ctrl_step_t ctrl_step = (ctrl_step_t)as_fn(c->ctrl_fn);
    fine_run_t fine_run = (fine_run_t)as_fn(c->fine_fn);
    const double *y = fine->y;
    int ny = fine->ny, j = c->j;
    c->n_rows = 0;
    c->stop = PN_PERIOD_DONE;
    if (j_end - j > PN_PERIOD_MAXROWS) j_end = j + PN_PERIOD_MAXROWS;
    for (; j < j_end; ++j) {
        double t = (double)j * c->Ts, beta = y[0] * c->beta_scale, counts, y_ref, e, u, u_out, u_dac, dp_d;
        double head[7];
        int adapting;
        if (!isfinite(beta)) break;
        if (!encoder_counts(c, c->noise ? beta + c->noise[j] : beta, &counts)) break;
        y_ref = c->yref[j];
        e = counts - y_ref;
        if (!isfinite(e) || !checks_pass(c, y, ny, counts)) break;
        adapting = t >= c->switch_time;
        c->adapting = adapting;
        u = ctrl_step(c->ctrl, counts, e, c->estimating, adapting);
        if (!isfinite(u)) {
            c->u = u;
            c->j = j;
            return c->stop = PN_PERIOD_NONFINITE_U;
        }
        u_out = u;
        if (c->delay_n > 0) {   /* Delay.step: the value of delay_n samples ago */
            u_out = c->delay_buf[c->delay_head];
            c->delay_buf[c->delay_head] = u;
            c->delay_head = (c->delay_head + 1) % c->delay_n;
        }
        u_dac = dac(c, u_out);
        dp_d = c->valve_input ? c->G * u_dac : 0.0;
        if (j % c->decimation == 0) {
            head[0] = t; head[1] = y_ref; head[2] = counts; head[3] = beta;
            head[4] = u; head[5] = u_dac; head[6] = dp_d;
            record(c, y, head, (double)adapting);
        }
        if (j < c->n_ctrl) {
            int st = fine_run(fine, c->n_fine, c->valve_input ? dp_d : u_dac, NULL);
            if (st != 0) {
                c->fine_status = st;
                c->j = j;
                return c->stop = PN_PERIOD_PLANT;
            }
        }
    }
    c->j = j;
    if (j < j_end) c->stop = PN_PERIOD_AT_CHECK;
    return c->stop;
}
