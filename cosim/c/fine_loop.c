/* Fine-rate loop of the co-simulation master, compiled: one controller period of FMU steps.
 *
 * Does exactly what cosim/master.py's Python fine loop does, in the same floating-point order,
 * without the interpreter in between: for k = 0..n-1
 *     v = analog ? sat(kp * (cmd - y[i_dp]), vsat) : cmd      (eq. 8, analog pressure loop)
 *     SetReal/SetFloat64(u_vr, v); DoStep(t, h); GetReal/GetFloat64(y_vr) -> y; t += h
 * and stops at the first FMI status above Warning or the first non-finite output.
 * The FMU is called through its own exported functions (pointers resolved by the loader), so any
 * FMI 2.0 or 3.0 Co-Simulation FMU works.
 */
#include <math.h>
#include <stdbool.h>
#include <stddef.h>

typedef int (*set2_t)(void *, const unsigned *, size_t, const double *);
typedef int (*step2_t)(void *, double, double, int);
typedef int (*get2_t)(void *, const unsigned *, size_t, double *);
typedef int (*set3_t)(void *, const unsigned *, size_t, const double *, size_t);
typedef int (*step3_t)(void *, double, double, bool, bool *, bool *, bool *, double *);
typedef int (*get3_t)(void *, const unsigned *, size_t, double *, size_t);

/* Returns 0 on success; otherwise the failing FMI status (or -1 for a non-finite output), with
 * *where = 1 (set), 2 (step), 3 (get), 4 (non-finite) and *k_done the completed steps. */
int pneumo_fine_loop(int major, void *set, void *step, void *get, void *inst,
                     const unsigned *u_vr, const unsigned *y_vr, size_t ny, double *y,
                     double *t, double h, int n, int analog, double cmd, double kp, double vsat,
                     int i_dp, double *v_out, int *k_done, int *where)
{
    double v = *v_out;
    bool ev, term, early;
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
        if (major == 2) {
            st = ((set2_t)set)(inst, u_vr, 1, &v);
            if (st > 1) { *where = 1; *k_done = k; *v_out = v; return st; }
            st = ((step2_t)step)(inst, *t, h, 1);
            if (st > 1) { *where = 2; *k_done = k; *v_out = v; return st; }
            st = ((get2_t)get)(inst, y_vr, ny, y);
            if (st > 1) { *where = 3; *k_done = k; *v_out = v; return st; }
        } else {
            st = ((set3_t)set)(inst, u_vr, 1, &v, 1);
            if (st > 1) { *where = 1; *k_done = k; *v_out = v; return st; }
            st = ((step3_t)step)(inst, *t, h, true, &ev, &term, &early, &last);
            if (st > 1) { *where = 2; *k_done = k; *v_out = v; return st; }
            st = ((get3_t)get)(inst, y_vr, ny, y, ny);
            if (st > 1) { *where = 3; *k_done = k; *v_out = v; return st; }
        }
        *t += h;
        for (size_t i = 0; i < ny; ++i) {
            if (!isfinite(y[i])) { *where = 4; *k_done = k + 1; *v_out = v; return -1; }
        }
    }
    *k_done = n;
    *v_out = v;
    return 0;
}
