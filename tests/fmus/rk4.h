/*
 * rk4.h -- the Co-Simulation step of the test FMUs osc, linear and ss: classical Runge-Kutta over a
 * communication step in RK4_SUBSTEPS substeps, the inputs held, x' = f(model, x).
 */
#ifndef TEST_RK4_H
#define TEST_RK4_H

#include <math.h>
#include <stddef.h>
#include <string.h>

#define RK4_SUBSTEPS 20
#define RK4_NMAX 8                     /* the most states of the models (linear, ss: n <= 8) */

typedef void (*Rk4Fn)(const void *model, const double x[], double dx[]);

static void rk4_step(Rk4Fn f, const void *model, double x[], size_t n, double H) {
    double h = H / RK4_SUBSTEPS, k1[RK4_NMAX], k2[RK4_NMAX], k3[RK4_NMAX], k4[RK4_NMAX], xt[RK4_NMAX];
    size_t i;
    int s;
    for (s = 0; s < RK4_SUBSTEPS; s++) {
        f(model, x, k1);
        for (i = 0; i < n; i++) xt[i] = x[i] + 0.5 * h * k1[i];
        f(model, xt, k2);
        for (i = 0; i < n; i++) xt[i] = x[i] + 0.5 * h * k2[i];
        f(model, xt, k3);
        for (i = 0; i < n; i++) xt[i] = x[i] + h * k3[i];
        f(model, xt, k4);
        for (i = 0; i < n; i++) x[i] += h / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]);
    }
}

/* The Model Exchange state functions of a model whose n states are c->x[0..n), x' = derivatives(c, x)
 * (linear, ss): the framework's core_get_x, core_set_x, core_nominals (all 1) and core_derivatives
 * for the core type Core and its work type Work. */
#define RK4_ME_STATES(Core, Work)                                                                  \
    void core_get_x(const Core *c, double x[]) { memcpy(x, c->x, c->n * sizeof(double)); }        \
    void core_set_x(Core *c, const double x[]) { memcpy(c->x, x, c->n * sizeof(double)); }        \
    const double *core_nominals(void) {                                                           \
        static const double nominal[RK4_NMAX] = {1, 1, 1, 1, 1, 1, 1, 1};                          \
        return nominal;                                                                           \
    }                                                                                             \
    int core_derivatives(Core *c, Work *w, double dx[]) {                                         \
        size_t i;                                                                                 \
        (void)w;                                                                                  \
        derivatives(c, c->x, dx);                                                                 \
        for (i = 0; i < c->n; i++)                                                                \
            if (!isfinite(dx[i])) return CORE_EVAL_ERROR;                                         \
        return CORE_OK;                                                                           \
    }

#endif
