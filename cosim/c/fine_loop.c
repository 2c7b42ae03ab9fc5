/* Fine-rate loop of the co-simulation master, compiled: one controller period of plant steps.
 *
 * Does exactly what cosim/master.py's Python fine loop does, in the same floating-point order,
 * without the interpreter in between: for k = 0..n-1
 *     v = analog ? sat(kp * (cmd - y[i_dp]), vsat) : cmd      (eq. 8, analog pressure loop)
 *     Set(extra_vr, extra[k*n_extra ...])                      (inputs driven by time tables)
 *     Set(u_vr, v); Step(t, h); Get(y_vr) -> y; t += h
 * and stops at the first status above Warning or the first non-finite output.
 * Set/Get are the FMU's own fmi2SetReal/GetReal or fmi3SetFloat64/GetFloat64 on `inst`. Step is
 * the FMU's fmi2DoStep/fmi3DoStep on `inst` (Co-Simulation, me == 0) or, for Model Exchange
 * (me != 0), the project's integrator pneumo_me_step(ctx, t, h, 0) (fmu/c/me_driver.c), which
 * has the fmi2DoStep signature and integrates the FMU's equations with event handling.
 */
#include <math.h>
#include <stdbool.h>
#include <stddef.h>
#include <string.h>

typedef int (*set2_t)(void *, const unsigned *, size_t, const double *);
typedef int (*step2_t)(void *, double, double, int);
typedef int (*get2_t)(void *, const unsigned *, size_t, double *);
typedef int (*set3_t)(void *, const unsigned *, size_t, const double *, size_t);
typedef int (*step3_t)(void *, double, double, bool, bool *, bool *, bool *, double *);
typedef int (*get3_t)(void *, const unsigned *, size_t, double *, size_t);

/* The function addresses arrive from Python as object pointers; ISO C forbids casting those to
 * function pointers, so they are copied bytewise (POSIX: same representation), which strict C99
 * compilers accept. */
typedef void (*any_fn)(void);

static any_fn as_fn(void *p) {
    any_fn f;
    memcpy(&f, &p, sizeof f);
    return f;
}

static int set_values(int major, void *set, void *inst, const unsigned *vr, size_t n, const double *v) {
    if (major == 2) return ((set2_t)as_fn(set))(inst, vr, n, v);
    return ((set3_t)as_fn(set))(inst, vr, n, v, n);
}

/* Returns 0 on success; otherwise the failing status (or -1 for a non-finite output), with
 * *where = 1 (set), 2 (step), 3 (get), 4 (non-finite), 5 (an FMI 3 CS FMU asked to terminate,
 * return -2) and *k_done the completed steps. */
int pneumo_fine_loop(int major, void *set, void *step, void *get, void *inst, void *me_ctx, int me,
                     const unsigned *u_vr, const unsigned *y_vr, size_t ny, double *y,
                     double *t, double h, int n, int analog, double cmd, double kp, double vsat,
                     int i_dp, size_t n_extra, const unsigned *extra_vr, const double *extra,
                     double *v_out, int *k_done, int *where)
{
    double v = *v_out;
    bool ev, term = false, early;
    double last;
    int st;
    for (int k = 0; k < n; ++k) {
        if (analog) {
            v = kp * (cmd - y[i_dp]);
            if (v > vsat) v = vsat;
            else if (v < -vsat) v = -vsat;
        } else {
            v = cmd;
        }
        if (n_extra) {
            st = set_values(major, set, inst, extra_vr, n_extra, extra + (size_t)k * n_extra);
            if (st > 1) { *where = 1; *k_done = k; *v_out = v; return st; }
        }
        st = set_values(major, set, inst, u_vr, 1, &v);
        if (st > 1) { *where = 1; *k_done = k; *v_out = v; return st; }
        if (me) st = ((step2_t)as_fn(step))(me_ctx, *t, h, 0);
        else if (major == 2) st = ((step2_t)as_fn(step))(inst, *t, h, 1);
        else st = ((step3_t)as_fn(step))(inst, *t, h, true, &ev, &term, &early, &last);
        if (st > 1 || (me && st != 0)) { *where = 2; *k_done = k; *v_out = v; return st; }
        if (!me && major == 3 && term) { *where = 5; *k_done = k; *v_out = v; return -2; }
        if (major == 2) st = ((get2_t)as_fn(get))(inst, y_vr, ny, y);
        else st = ((get3_t)as_fn(get))(inst, y_vr, ny, y, ny);
        if (st > 1) { *where = 3; *k_done = k; *v_out = v; return st; }
        *t += h;
        for (size_t i = 0; i < ny; ++i) {
            if (!isfinite(y[i])) { *where = 4; *k_done = k + 1; *v_out = v; return -1; }
        }
    }
    *k_done = n;
    *v_out = v;
    return 0;
}
