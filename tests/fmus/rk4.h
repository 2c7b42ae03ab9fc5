/*
 * rk4.h -- the Co-Simulation step of the test FMUs osc, linear and ss: classical Runge-Kutta over a
 * communication step in RK4_SUBSTEPS substeps, the inputs held, x' = f(model, x).
 */
#ifndef TEST_RK4_H
#define TEST_RK4_H

#include <stddef.h>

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

#endif
