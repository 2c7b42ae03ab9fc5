/* The master's fine loop (see fine_loop.h): what cosim/fine_stepping.py's Python loop does, in the
 * same floating-point order, without the interpreter between the plant steps.
 *
 * set/get are the FMU's own fmi2SetReal/GetReal or fmi3SetFloat64/GetFloat64 on inst. step is the
 * FMU's fmi2DoStep/fmi3DoStep on inst (Co-Simulation, me = 0) or, for Model Exchange (me = 1), the
 * project's integrator pneumo_me_step(ctx, t, h, 0) (fmu/c/me_driver.c), which has the fmi2DoStep
 * signature and integrates the FMU's equations with event handling.
 */
#include <math.h>
#include <stdbool.h>
#include <stddef.h>
#include <string.h>

#include "fine_loop.h"

typedef int (*set2_t)(void *, const unsigned *, size_t, const double *);
typedef int (*step2_t)(void *, double, double, int);
typedef int (*get2_t)(void *, const unsigned *, size_t, double *);
typedef int (*set3_t)(void *, const unsigned *, size_t, const double *, size_t);
typedef int (*step3_t)(void *, double, double, bool, bool *, bool *, bool *, double *);
typedef int (*get3_t)(void *, const unsigned *, size_t, double *, size_t);

/* The function addresses arrive as object pointers; ISO C forbids casting those to function
 * pointers, so they are copied bytewise (POSIX: same representation), which strict C99 compilers
 * accept. */
typedef void (*any_fn)(void);

static any_fn as_fn(void *p) {
    any_fn f;
    memcpy(&f, &p, sizeof f);
    return f;
}

static int set_values(const pn_fine_loop *c, const unsigned *vr, size_t n, const double *v) {
    if (c->major == 2) return ((set2_t)as_fn(c->set_fn))(c->inst, vr, n, v);
    return ((set3_t)as_fn(c->set_fn))(c->inst, vr, n, v, n);
}

static int stop(pn_fine_loop *c, int where, int k, double v, int st) {
    c->where = where;
    c->k_done = k;
    c->v = v;
    return st;
}

int pn_fine_loop_run(pn_fine_loop *c, int n, double cmd, const double *extra) {
    double v = c->v, last, *y = c->y;
    size_t ny = (size_t)c->ny, n_extra = (size_t)c->n_extra;
    bool ev, term = false, early;
    int st;
    c->where = 0;
    for (int k = 0; k < n; ++k) {
        if (c->analog) {
            v = c->kp * (cmd - y[c->i_dp]);
            if (v > c->vsat) v = c->vsat;
            else if (v < -c->vsat) v = -c->vsat;
        } else {
            v = cmd;
        }
        if (n_extra) {
            st = set_values(c, c->extra_vr, n_extra, extra + (size_t)k * n_extra);
            if (st > 1) return stop(c, PN_FINE_AT_SET, k, v, st);
        }
        st = set_values(c, &c->u_vr, 1, &v);
        if (st > 1) return stop(c, PN_FINE_AT_SET, k, v, st);
        if (c->me) st = ((step2_t)as_fn(c->step_fn))(c->step_ctx, c->t, c->h, 0);
        else if (c->major == 2) st = ((step2_t)as_fn(c->step_fn))(c->inst, c->t, c->h, 1);
        else st = ((step3_t)as_fn(c->step_fn))(c->inst, c->t, c->h, true, &ev, &term, &early, &last);
        if (st > 1 || (c->me && st != 0)) return stop(c, PN_FINE_AT_STEP, k, v, st);
        if (!c->me && c->major == 3 && term) return stop(c, PN_FINE_AT_TERMINATE, k, v, -2);
        if (c->major == 2) st = ((get2_t)as_fn(c->get_fn))(c->inst, c->y_vr, ny, y);
        else st = ((get3_t)as_fn(c->get_fn))(c->inst, c->y_vr, ny, y, ny);
        if (st > 1) return stop(c, PN_FINE_AT_GET, k, v, st);
        c->t += c->h;
        for (size_t i = 0; i < ny; ++i)
            if (!isfinite(y[i])) return stop(c, PN_FINE_AT_NONFINITE, k + 1, v, -1);
    }
    c->k_done = n;
    c->v = v;
    return 0;
}
