/* The co-simulation master's fine loop, compiled: one controller period of plant steps on an FMU.
 *
 * Python calls it through cffi (cosim/fine_loop.py reads THIS header). One struct describes the
 * FMU binding (set once), the analog pressure loop and the loop's state; pn_fine_loop_run does
 * n fine steps. Read by cffi's cdef: plain typedef structs, prototypes and integer #define
 * constants only.
 */
#ifndef PN_FINE_LOOP_H
#define PN_FINE_LOOP_H

#define PN_FINE_MAXY 32
#define PN_FINE_MAXEXTRA 32

/* where a failed run stopped (pn_fine_loop.where) */
#define PN_FINE_AT_SET 1
#define PN_FINE_AT_STEP 2
#define PN_FINE_AT_GET 3
#define PN_FINE_AT_NONFINITE 4
#define PN_FINE_AT_TERMINATE 5

typedef struct {
    /* the FMU binding (set once) */
    int major;                          /* FMI version: 2 or 3 */
    int me;                             /* 0: step_fn is fmi2DoStep/fmi3DoStep on inst;
                                           1: the integrator pneumo_me_step on step_ctx */
    void *set_fn, *step_fn, *get_fn;    /* fmi2SetReal/fmi3SetFloat64, doStep, fmi2GetReal/fmi3GetFloat64 */
    void *inst, *step_ctx;              /* the FMU instance; the integrator's context (me = 1) */
    unsigned u_vr;                      /* the input the loop drives (the valve voltage or the D/A's) */
    unsigned y_vr[PN_FINE_MAXY];        /* the outputs read after every step */
    int ny;
    double *y;                          /* ny outputs, the binding's buffer (written after every step) */
    unsigned extra_vr[PN_FINE_MAXEXTRA];/* further inputs driven by time tables */
    int n_extra;
    /* the fine step and the analog pressure loop (eq. 8) */
    double h;                           /* fine step [s] */
    int analog;                         /* 1: v = sat(kp (cmd - y[i_dp]), vsat); 0: v = cmd */
    double kp, vsat;                    /* [V/Pa], [V] */
    int i_dp;                           /* index of the pressure difference in y */
    /* state and result */
    double t;                           /* the FMU's time [s] */
    double v;                           /* input of the last step [V] */
    int k_done;                         /* steps completed by the last run */
    int where;                          /* PN_FINE_AT_* of a failed run, else 0 */
} pn_fine_loop;

/* n fine steps from c->t, for k = 0..n-1:
 *     v = analog ? sat(kp (cmd - y[i_dp]), vsat) : cmd          (eq. 8)
 *     set(extra_vr, extra[k n_extra ..]); set(u_vr, v); step(t, h); get(y_vr) -> y; t += h
 * stopping at the first status above Warning or the first non-finite output. Returns 0; or the
 * failing status (-1: a non-finite output, -2: an FMI 3 FMU asked to terminate) with c->where and
 * c->k_done set. extra: n x n_extra values (NULL when n_extra = 0). */
int pn_fine_loop_run(pn_fine_loop *c, int n, double cmd, const double *extra);

#endif
