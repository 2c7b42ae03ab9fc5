/* The co-simulation master's controller instants, compiled: K consecutive samples and periods.
 *
 * What cosim/master.py's Master._sample and Master._advance do for the common case (the adaptive
 * controller with the compiled RLS, the compiled fine loop, no time tables), in the same
 * floating-point order, without the interpreter between the samples. The controller's step and
 * the fine loop are CALLED through function pointers (pn_adaptive_step of
 * controller/c/controller_core.c, pn_fine_loop_run of cosim/c/fine_loop.c), not copied.
 *
 * Python calls it through cffi (cosim/period_loop.py reads THIS header): plain typedef structs,
 * prototypes and integer #define constants only.
 */
#ifndef PN_PERIOD_LOOP_H
#define PN_PERIOD_LOOP_H

#define PN_PERIOD_MAXDELAY 64     /* sensor.delay handled here (longer: the Python loop) */
#define PN_PERIOD_MAXROWS 256     /* rows per call */

/* why pn_period_loop_run returned (pn_period_loop.stop) */
#define PN_PERIOD_DONE 0          /* every sample up to j_end done */
#define PN_PERIOD_AT_CHECK 1      /* sample j not started: a check of it fails (Python runs it) */
#define PN_PERIOD_NONFINITE_U 2   /* sample j: the controller output u is not finite (not recorded) */
#define PN_PERIOD_PLANT 3         /* sample j done and recorded, its period failed (fine_status) */

typedef struct {
    /* the compiled parts it calls (object pointers; cosim/period_loop.py sets them) */
    void *fine_fn, *fine;         /* pn_fine_loop_run and its pn_fine_loop (the plant binding) */
    void *ctrl_fn, *ctrl;         /* pn_adaptive_step and its pn_adaptive context */
    /* views into the controller's context (read when a row is recorded) */
    const double *theta;          /* 2n: the RLS estimate [a1..an, b1..bn] */
    const double *P;              /* 2n x 2n row-major: the RLS covariance (its diagonal) */
    const double *l, *p;          /* the compensator in use (eq. 12) */
    const int *nl, *np;           /* their lengths */
    int n;                        /* model order; the rows hold n coefficients of L and of P */
    int estimating;               /* the controller's estimating flag */
    int adapting;                 /* in: the controller's status; out: that of the last step */
    double switch_time;           /* [s] */
    /* sensors and the D/A */
    double Ts;                    /* controller period [s] */
    double beta_scale;            /* output 0 -> beta [rad] */
    double q;                     /* encoder resolution [rad/count] */
    int enc_round;                /* 0: truncate (the HCTL 2000), 1: round */
    const double *noise;          /* n_ctrl + 1 values [rad], or NULL */
    const double *yref;           /* n_ctrl + 1 values [counts] */
    double dac_vmin, dac_step, dac_top;   /* [V], [V], the highest code */
    int delay_n, delay_head;      /* sensor.delay [samples] and the ring's oldest entry */
    double delay_buf[PN_PERIOD_MAXDELAY];
    /* the command held over the period */
    int valve_input;              /* 1: cmd = dp_d = G u_dac (analog loop in the fine loop); 0: u_dac */
    double G;                     /* [Pa/V] */
    /* the checks that end a run (Python runs a sample that fails one) */
    double lo, hi;                /* stroke [counts] */
    double p_min, p_max;          /* [Pa] */
    double limit;                 /* plant.output_limit */
    int i_pa, i_pb, i_dp;         /* indices into the outputs, -1: none */
    /* periods */
    int n_fine;                   /* fine steps per period */
    int n_ctrl;                   /* the last sample (no period after it) */
    /* the recorded rows (caller-owned) */
    int decimation;
    double *rows;                 /* PN_PERIOD_MAXROWS x ncols */
    double *aux;                  /* PN_PERIOD_MAXROWS x (2 + 2n): len L, len P, diag(P) */
    int ncols;
    double n_events, at_bound, trace_limit;   /* constant columns over a call */
    /* result */
    int j;                        /* in: first sample; out: where it stopped (j_end when done) */
    int n_rows;                   /* rows written by the call */
    int stop;                     /* PN_PERIOD_* */
    int fine_status;              /* the fine loop's status (PN_PERIOD_PLANT) */
    double u;                     /* the controller output of PN_PERIOD_NONFINITE_U */
} pn_period_loop;

/* Samples c->j .. j_end - 1 (at most PN_PERIOD_MAXROWS of them), each as Master._sample (encoder,
 * controller, delay, D/A, the row when j % decimation == 0) followed, when j < n_ctrl, by the
 * period (pn_fine_loop_run). A sample whose checks would fault is not started. Returns c->stop. */
int pn_period_loop_run(pn_period_loop *c, int j_end);

#endif
