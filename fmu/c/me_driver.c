/*
 * me_driver.c -- Model Exchange integrator for FMI 2.0 and FMI 3.0 FMUs, called from Python
 * (fmu/me.py, ctypes) or from compiled code through pneumo_me_step (a doStep look-alike).
 *
 * Method: RODAS4 (Hairer & Wanner, "Solving ODEs II", 2nd ed., 1996, sec. IV.7; coefficients of
 * Hairer's rodas.f, as in fmu/c/plant_solver.c), stiffly accurate, L-stable, order 4 with an
 * embedded order-3 solution for step-size control, in the form
 *     (I/(h gamma) - J) k_i = f(t0 + alpha_i h, x0 + sum_{j<i} a_ij k_j) + sum_{j<i} (c_ij/h) k_j
 *                             + gamma_i h f_t,
 *     x1 = x0 + sum_j m_j k_j (= stage 6 point + k_6),   err = k_6.
 * f_t (explicit time dependence) by a forward difference, skipped when the caller declares the
 * FMU autonomous (its derivatives do not depend on time). J = df/dx by forward differences with
 * increments sqrt(eps) * max(|x_j|, nominal_j), or by fmiGetDirectionalDerivative (one call per
 * column) when the caller passes the value references of states and derivatives.
 * Error weights: atol * nominal_i + rtol * max(|x0_i|, |x1_i|) (RMS norm), nominals from
 * fmiGetNominalsOfContinuousStates. The step size is kept across calls: an input change between
 * calls costs nothing beyond the new evaluations (one-step method, no history to restart).
 *
 * Events (FMI 2.0 sec. 3.1 / FMI 3.0 sec. 3.1):
 *   - state events: domain change of an event indicator, z > 0 versus z <= 0 (either way),
 *     checked at the start of every call (inputs may have changed) and after every accepted step;
 *     located by an Illinois-modified regula falsi on re-taken RODAS steps of reduced size from
 *     the saved start of the step (same Jacobian, f(x0), f_t; only the LU is redone) until the
 *     bracket [t_lo, t_hi] is no wider than event_tol * max(1, |t|) (default 1e-12). The driver
 *     then moves to t_hi -- just past the crossing, the indicator is already in its new domain --
 *     and enters event mode there;
 *   - time events: internal steps are clipped at nextEventTime; a remaining distance below the
 *     time tolerance is bridged by an explicit Euler step so that the FMU sees the exact time;
 *   - step events: fmiCompletedIntegratorStep asking for event mode.
 *   Event mode: fmi2EnterEventMode / fmi3EnterEventMode, then NewDiscreteStates /
 *   UpdateDiscreteStates until no further update, then EnterContinuousTimeMode, re-read states
 *   (valuesOfContinuousStatesChanged), nominals (nominalsOfContinuousStatesChanged) and event
 *   indicators; the step size is re-estimated. terminateSimulation -> PNEUMO_ME_TERMINATE.
 */
#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2FunctionTypes.h"
#include "fmi3FunctionTypes.h"
#include "me_driver.h"

/* ------------------------------------------------------------------------------------------ */
/* RODAS4 coefficients (rodas.f, METH = 1) */
#include "rodas4.h"
/* stage times alpha_i and gamma_i = sum_j gamma_ij (rodas.f C2..C4, D1..D4; alpha_5 = alpha_6 = 1,
 * gamma_5 = gamma_6 = 0) */
static const double AL2 = 0.386, AL3 = 0.21, AL4 = 0.63;
static const double D1 = 0.25, D2 = -0.1043, D3 = 0.1035, D4 = -0.3620000000000023e-01;

static const double FAC_MIN = 0.2, FAC_MAX = 6.0, SAFETY = 0.9;
static const int MAX_EVENT_ITER = 1000;   /* discrete-state updates per event */
static const int MAX_ROOT_ITER = 200;

/* max(|a|, b) for finite b: what fmax gives (also when a is NaN) without libm's call, which
 * the compiler cannot inline as fmax must order NaNs */
static inline double max_abs(double a, double b) { double m = fabs(a); return m > b ? m : b; }

/* ------------------------------------------------------------------------------------------ */

typedef struct {
    /* FMI 2 */
    fmi2SetTimeTYPE *SetTime2;
    fmi2SetContinuousStatesTYPE *SetX2;
    fmi2GetContinuousStatesTYPE *GetX2;
    fmi2GetDerivativesTYPE *GetDx2;
    fmi2GetEventIndicatorsTYPE *GetZ2;
    fmi2GetNominalsOfContinuousStatesTYPE *GetNom2;
    fmi2CompletedIntegratorStepTYPE *Completed2;
    fmi2EnterEventModeTYPE *EnterEvent2;
    fmi2NewDiscreteStatesTYPE *NewDiscrete2;
    fmi2EnterContinuousTimeModeTYPE *EnterCont2;
    fmi2GetDirectionalDerivativeTYPE *DirDer2;
    /* FMI 3 */
    fmi3SetTimeTYPE *SetTime3;
    fmi3SetContinuousStatesTYPE *SetX3;
    fmi3GetContinuousStatesTYPE *GetX3;
    fmi3GetContinuousStateDerivativesTYPE *GetDx3;
    fmi3GetEventIndicatorsTYPE *GetZ3;
    fmi3GetNominalsOfContinuousStatesTYPE *GetNom3;
    fmi3CompletedIntegratorStepTYPE *Completed3;
    fmi3EnterEventModeTYPE *EnterEvent3;
    fmi3UpdateDiscreteStatesTYPE *Update3;
    fmi3EnterContinuousTimeModeTYPE *EnterCont3;
    fmi3GetDirectionalDerivativeTYPE *DirDer3;
} FmiFuncs;

/* the part of the driver that get_state/set_state copy (followed by x, nominal, z and the
 * Jacobian kept by the W-method, so that a restored run repeats the original bit for bit) */
typedef struct {
    uint32_t magic, nx, nz, started;
    int32_t terminated, next_defined, jac_age, pad1;
    double t, h, t_next;
    double lu_key;   /* the factorisation's h * gamma, rebuilt from J on restore */
} DriverCore;

#define STATE_MAGIC 0x4d454452u  /* "MEDR" */

struct MeDriver {
    int major, nx, nz;
    void *inst;
    FmiFuncs fn;
    /* options */
    double rtol, atol, event_tol, h_max;
    long max_steps;
    int autonomous, use_dd, no_set_prior;
    int method;           /* 0 RODAS4, 1 ROS34PW2 (W-method) */
    int jac_reuse;        /* reuse J for up to this many further steps (0: new J every step) */
    int jac_age;          /* steps taken with the current J; -1: no valid J */
    double lu_key;        /* h * gamma of the factorisation held in M, piv (NAN: none); a W-method
                           * step with the same J and step size reuses it */
    int x_synced;         /* the FMU holds the states d->x (cleared whenever d->x changes) */
    unsigned *x_vr, *dx_vr;
    /* state */
    DriverCore c;
    double *x, *z, *nom;
    /* work */
    double *x0, *f0, *ft, *k[6], *y, *f, *xn, *xe, *J, *M, *sc, *zn, *zlo, *zhi, *zm, *xlo, *xhi,
        *seed, *col, *dinv;
    int *piv;
    double t_fmu;         /* time last passed to SetTime (NAN: unknown) */
    double t_last_event;  /* time of the last event (NAN: none yet) */
    /* diagnostics */
    long long st[PNEUMO_ME_NSTATS];
    int err_kind;
    char msg[600];
};

enum { S_ACC, S_REJ, S_F, S_JAC, S_SEV, S_TEV, S_STEPEV, S_ROOT, S_UPD, S_CALLS, S_DD };

/* ------------------------------------------------------------------------------------------ */
/* messages */

static const char *status_text(int s) {
    static const char *names[] = {"OK", "Warning", "Discard", "Error", "Fatal", "Pending"};
    return (s >= 0 && s <= 5) ? names[s] : "illegal status";
}

static int fail(MeDriver *d, int kind, int code, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(d->msg, sizeof d->msg, fmt, ap);
    va_end(ap);
    d->err_kind = kind;
    return code;
}

/* an FMI call returned status s > Warning */
static int fmi_fail(MeDriver *d, const char *fname, int s, double t) {
    return fail(d, PNEUMO_ME_E_FMI, s >= 4 ? PNEUMO_ME_FATAL : PNEUMO_ME_ERROR,
                "fmi%d%s returned %s at t = %.17g s", d->major, fname, status_text(s), t);
}

#define CHECK(call, name, t)                                     \
    do {                                                         \
        int s_ = (call);                                         \
        if (s_ > 1) return fmi_fail(d, (name), s_, (t));         \
    } while (0)

/* ------------------------------------------------------------------------------------------ */
/* thin FMI wrappers (status as int) */

static int fmi_set_time(MeDriver *d, double t) {
    d->t_fmu = t;
    return d->major == 2 ? (int)d->fn.SetTime2(d->inst, t) : (int)d->fn.SetTime3(d->inst, t);
}
static int fmi_set_x(MeDriver *d, const double *x) {
    int s = d->major == 2 ? (int)d->fn.SetX2(d->inst, x, d->nx) : (int)d->fn.SetX3(d->inst, x, d->nx);
    d->x_synced = x == d->x && s <= 1;
    return s;
}
static int fmi_get_x(MeDriver *d, double *x) {
    return d->major == 2 ? (int)d->fn.GetX2(d->inst, x, d->nx) : (int)d->fn.GetX3(d->inst, x, d->nx);
}
static int fmi_get_dx(MeDriver *d, double *dx) {
    return d->major == 2 ? (int)d->fn.GetDx2(d->inst, dx, d->nx) : (int)d->fn.GetDx3(d->inst, dx, d->nx);
}
static int fmi_get_z(MeDriver *d, double *z) {
    if (d->nz == 0) return 0;
    return d->major == 2 ? (int)d->fn.GetZ2(d->inst, z, d->nz) : (int)d->fn.GetZ3(d->inst, z, d->nz);
}
static int fmi_get_nom(MeDriver *d, double *nom) {
    return d->major == 2 ? (int)d->fn.GetNom2(d->inst, nom, d->nx) : (int)d->fn.GetNom3(d->inst, nom, d->nx);
}
static int fmi_completed(MeDriver *d, int *enter_event, int *terminate) {
    int s;
    if (d->major == 2) {
        fmi2Boolean ev = fmi2False, term = fmi2False;
        s = d->fn.Completed2(d->inst, d->no_set_prior ? fmi2True : fmi2False, &ev, &term);
        *enter_event = ev != fmi2False; *terminate = term != fmi2False;
    } else {
        fmi3Boolean ev = fmi3False, term = fmi3False;   /* some FMUs leave them unset */
        s = d->fn.Completed3(d->inst, d->no_set_prior ? fmi3True : fmi3False, &ev, &term);
        *enter_event = ev; *terminate = term;
    }
    return s;
}
static int fmi_enter_event(MeDriver *d) {
    return d->major == 2 ? (int)d->fn.EnterEvent2(d->inst) : (int)d->fn.EnterEvent3(d->inst);
}
static int fmi_enter_cont(MeDriver *d) {
    return d->major == 2 ? (int)d->fn.EnterCont2(d->inst) : (int)d->fn.EnterCont3(d->inst);
}

static const char *nm_set_x(const MeDriver *d) { (void)d; return "SetContinuousStates"; }
static const char *nm_get_dx(const MeDriver *d) {
    return d->major == 2 ? "GetDerivatives" : "GetContinuousStateDerivatives";
}

/* ------------------------------------------------------------------------------------------ */
/* creation */

/* A function pointer of no particular type: ISO C allows casts between function pointer types
 * but not from dlsym's object pointer, so the address is copied bytewise (POSIX guarantees that
 * both have the same representation) and strict C99 compilers accept the file. */
typedef void (*me_any_fn)(void);

static me_any_fn sym(void *h, const char *name, int required, char *err, size_t errlen, int *ok) {
    void *p = dlsym(h, name);
    me_any_fn f = NULL;
    if (!p && required) {
        if (*ok) snprintf(err, errlen, "the FMU's library does not export %s", name);
        *ok = 0;
    }
    if (p) memcpy(&f, &p, sizeof f);
    return f;
}

MeDriver *pneumo_me_create(int major, void *dl_handle, void *instance, int nx, int nz, char *err,
                           size_t errlen) {
    MeDriver *d;
    int ok = 1, i;
    size_t n, m;
    if (err && errlen) err[0] = 0;
    if (major != 2 && major != 3) {
        if (err) snprintf(err, errlen, "FMI major version %d: use 2 or 3", major);
        return NULL;
    }
    if (nx < 0 || nz < 0 || !dl_handle || !instance) {
        if (err) snprintf(err, errlen, "bad arguments (nx = %d, nz = %d, handle %p, instance %p)", nx, nz,
                          dl_handle, instance);
        return NULL;
    }
    d = (MeDriver *)calloc(1, sizeof *d);
    if (!d) { if (err) snprintf(err, errlen, "out of memory"); return NULL; }
    d->major = major; d->nx = nx; d->nz = nz; d->inst = instance;
    if (major == 2) {
        d->fn.SetTime2 = (fmi2SetTimeTYPE *)sym(dl_handle, "fmi2SetTime", 1, err, errlen, &ok);
        d->fn.SetX2 = (fmi2SetContinuousStatesTYPE *)sym(dl_handle, "fmi2SetContinuousStates", 1, err, errlen, &ok);
        d->fn.GetX2 = (fmi2GetContinuousStatesTYPE *)sym(dl_handle, "fmi2GetContinuousStates", 1, err, errlen, &ok);
        d->fn.GetDx2 = (fmi2GetDerivativesTYPE *)sym(dl_handle, "fmi2GetDerivatives", 1, err, errlen, &ok);
        d->fn.GetZ2 = (fmi2GetEventIndicatorsTYPE *)sym(dl_handle, "fmi2GetEventIndicators", nz > 0, err, errlen, &ok);
        d->fn.GetNom2 = (fmi2GetNominalsOfContinuousStatesTYPE *)sym(dl_handle, "fmi2GetNominalsOfContinuousStates", 1, err, errlen, &ok);
        d->fn.Completed2 = (fmi2CompletedIntegratorStepTYPE *)sym(dl_handle, "fmi2CompletedIntegratorStep", 1, err, errlen, &ok);
        d->fn.EnterEvent2 = (fmi2EnterEventModeTYPE *)sym(dl_handle, "fmi2EnterEventMode", 1, err, errlen, &ok);
        d->fn.NewDiscrete2 = (fmi2NewDiscreteStatesTYPE *)sym(dl_handle, "fmi2NewDiscreteStates", 1, err, errlen, &ok);
        d->fn.EnterCont2 = (fmi2EnterContinuousTimeModeTYPE *)sym(dl_handle, "fmi2EnterContinuousTimeMode", 1, err, errlen, &ok);
        d->fn.DirDer2 = (fmi2GetDirectionalDerivativeTYPE *)sym(dl_handle, "fmi2GetDirectionalDerivative", 0, err, errlen, &ok);
    } else {
        d->fn.SetTime3 = (fmi3SetTimeTYPE *)sym(dl_handle, "fmi3SetTime", 1, err, errlen, &ok);
        d->fn.SetX3 = (fmi3SetContinuousStatesTYPE *)sym(dl_handle, "fmi3SetContinuousStates", 1, err, errlen, &ok);
        d->fn.GetX3 = (fmi3GetContinuousStatesTYPE *)sym(dl_handle, "fmi3GetContinuousStates", 1, err, errlen, &ok);
        d->fn.GetDx3 = (fmi3GetContinuousStateDerivativesTYPE *)sym(dl_handle, "fmi3GetContinuousStateDerivatives", 1, err, errlen, &ok);
        d->fn.GetZ3 = (fmi3GetEventIndicatorsTYPE *)sym(dl_handle, "fmi3GetEventIndicators", nz > 0, err, errlen, &ok);
        d->fn.GetNom3 = (fmi3GetNominalsOfContinuousStatesTYPE *)sym(dl_handle, "fmi3GetNominalsOfContinuousStates", 1, err, errlen, &ok);
        d->fn.Completed3 = (fmi3CompletedIntegratorStepTYPE *)sym(dl_handle, "fmi3CompletedIntegratorStep", 1, err, errlen, &ok);
        d->fn.EnterEvent3 = (fmi3EnterEventModeTYPE *)sym(dl_handle, "fmi3EnterEventMode", 1, err, errlen, &ok);
        d->fn.Update3 = (fmi3UpdateDiscreteStatesTYPE *)sym(dl_handle, "fmi3UpdateDiscreteStates", 1, err, errlen, &ok);
        d->fn.EnterCont3 = (fmi3EnterContinuousTimeModeTYPE *)sym(dl_handle, "fmi3EnterContinuousTimeMode", 1, err, errlen, &ok);
        d->fn.DirDer3 = (fmi3GetDirectionalDerivativeTYPE *)sym(dl_handle, "fmi3GetDirectionalDerivative", 0, err, errlen, &ok);
    }
    if (!ok) { free(d); return NULL; }
    /* one block for all vectors */
    n = (size_t)(nx > 0 ? nx : 1);
    m = (size_t)(nz > 0 ? nz : 1);
    {
        size_t total = n * (3 + 3 + 6 + 9 + 2) + 2 * n * n + 4 * m;
        double *b = (double *)calloc(total, sizeof(double));
        double *p = b;
        d->piv = (int *)calloc(n, sizeof(int));
        d->x_vr = (unsigned *)calloc(n, sizeof(unsigned));
        d->dx_vr = (unsigned *)calloc(n, sizeof(unsigned));
        if (!b || !d->piv || !d->x_vr || !d->dx_vr) {
            free(b); free(d->piv); free(d->x_vr); free(d->dx_vr); free(d);
            if (err) snprintf(err, errlen, "out of memory");
            return NULL;
        }
        d->x = p; p += n; d->nom = p; p += n; d->x0 = p; p += n;
        d->f0 = p; p += n; d->ft = p; p += n; d->y = p; p += n;
        for (i = 0; i < 6; ++i) { d->k[i] = p; p += n; }
        d->f = p; p += n; d->xn = p; p += n; d->xe = p; p += n; d->sc = p; p += n;
        d->xlo = p; p += n; d->xhi = p; p += n; d->seed = p; p += n; d->col = p; p += n;
        d->dinv = p; p += n;
        d->J = p; p += n * n; d->M = p; p += n * n;
        d->z = p; p += m; d->zn = p; p += m; d->zlo = p; p += m; d->zhi = p; p += m;
        d->zm = d->zn;  /* alias: trial indicators of the root finder */
        (void)d->zm;
    }
    for (i = 0; i < nx; ++i) d->nom[i] = 1.0;
    d->rtol = 1e-8; d->atol = 1e-8; d->event_tol = 1e-12; d->h_max = INFINITY;
    d->max_steps = 100000; d->autonomous = 0; d->use_dd = 0; d->no_set_prior = 1;
    d->jac_reuse = 0; d->jac_age = -1;
    d->lu_key = NAN;
    d->c.magic = STATE_MAGIC; d->c.nx = (uint32_t)nx; d->c.nz = (uint32_t)nz;
    d->t_fmu = NAN;
    d->t_last_event = NAN;
    strcpy(d->msg, "ok");
    return d;
}

void pneumo_me_free(MeDriver *d) {
    if (!d) return;
    free(d->x);   /* start of the vector block */
    free(d->piv); free(d->x_vr); free(d->dx_vr);
    free(d);
}

int pneumo_me_set_options(MeDriver *d, double rtol, double atol, double event_tol, long max_steps,
                          int autonomous, double h_max, int no_set_prior) {
    if (!(rtol >= 0) || !(atol >= 0) || !(rtol > 0 || atol > 0) || !(event_tol > 0) || max_steps <= 0 ||
        !(h_max > 0))
        return fail(d, PNEUMO_ME_E_USAGE, PNEUMO_ME_ERROR,
                    "bad options: rtol = %g, atol = %g (>= 0, not both 0), event_tol = %g (> 0), "
                    "max_steps = %ld (> 0), h_max = %g (> 0)", rtol, atol, event_tol, max_steps, h_max);
    d->rtol = rtol; d->atol = atol; d->event_tol = event_tol; d->max_steps = max_steps;
    d->autonomous = autonomous != 0; d->h_max = h_max; d->no_set_prior = no_set_prior != 0;
    return PNEUMO_ME_OK;
}

int pneumo_me_set_method(MeDriver *d, int method, int max_age) {
    if (method != 0 && method != 1)
        return fail(d, PNEUMO_ME_E_USAGE, PNEUMO_ME_ERROR, "method %d: use 0 (RODAS4) or 1 (ROS34PW2)", method);
    d->method = method;
    d->jac_reuse = max_age > 0 ? max_age : 0;
    d->jac_age = -1;
    d->lu_key = NAN;
    return PNEUMO_ME_OK;
}

int pneumo_me_set_directional(MeDriver *d, const unsigned *state_vrs, const unsigned *derivative_vrs) {
    if (!state_vrs || !derivative_vrs) { d->use_dd = 0; return PNEUMO_ME_OK; }
    if ((d->major == 2 && !d->fn.DirDer2) || (d->major == 3 && !d->fn.DirDer3))
        return fail(d, PNEUMO_ME_E_USAGE, PNEUMO_ME_ERROR,
                    "the FMU's library does not export fmi%dGetDirectionalDerivative", d->major);
    memcpy(d->x_vr, state_vrs, (size_t)d->nx * sizeof(unsigned));
    memcpy(d->dx_vr, derivative_vrs, (size_t)d->nx * sizeof(unsigned));
    d->use_dd = 1;
    return PNEUMO_ME_OK;
}

/* ------------------------------------------------------------------------------------------ */
/* evaluations */

static int finite_vec(const double *v, int n) {
    int i;
    for (i = 0; i < n; ++i) if (!isfinite(v[i])) return 0;
    return 1;
}

/* f(t, x) -> out. Returns 0 ok, 1 "reject the step" (Discard or non-finite), or an error code
 * (>= PNEUMO_ME_ERROR, message set). */
static int eval_f(MeDriver *d, double t, const double *x, double *out) {
    int s;
    if (t != d->t_fmu) {
        s = fmi_set_time(d, t);
        if (s > 1) return fmi_fail(d, "SetTime", s, t);
    }
    if (x != d->x || !d->x_synced) {   /* the FMU holds d->x already after a step or an event */
        s = fmi_set_x(d, x);
        if (s == 2) return 1;
        if (s > 1) return fmi_fail(d, nm_set_x(d), s, t);
    }
    s = fmi_get_dx(d, out);
    d->st[S_F]++;
    if (s == 2) return 1;
    if (s > 1) return fmi_fail(d, nm_get_dx(d), s, t);
    if (!finite_vec(out, d->nx)) {
        fail(d, PNEUMO_ME_E_NONFINITE, PNEUMO_ME_ERROR,
             "non-finite derivatives at t = %.17g s", t);
        return 1;
    }
    return 0;
}

/* LU factorisation with partial pivoting, column-major n x n, in place; dinv = 1 / diag(U), so
 * that the solves, done 4-6 times per factorisation, multiply instead of divide. */
static int lu_factor(double *M, int *piv, double *dinv, int n) {
    int i, j, k, p;
    for (k = 0; k < n; ++k) {
        double amax = fabs(M[k + k * n]);
        p = k;
        for (i = k + 1; i < n; ++i) {
            double a = fabs(M[i + k * n]);
            if (a > amax) { amax = a; p = i; }
        }
        piv[k] = p;
        if (amax == 0.0 || !isfinite(amax)) return 1;
        if (p != k)
            for (j = 0; j < n; ++j) { double t = M[k + j * n]; M[k + j * n] = M[p + j * n]; M[p + j * n] = t; }
        {
            double inv = 1.0 / M[k + k * n];
            dinv[k] = inv;
            for (i = k + 1; i < n; ++i) M[i + k * n] *= inv;
        }
        for (j = k + 1; j < n; ++j) {
            double mkj = M[k + j * n];
            if (mkj != 0.0)
                for (i = k + 1; i < n; ++i) M[i + j * n] -= M[i + k * n] * mkj;
        }
    }
    return 0;
}

static void lu_solve(const double *M, const int *piv, const double *dinv, double *b, int n) {
    int i, k;
    for (k = 0; k < n; ++k) {
        int p = piv[k];
        if (p != k) { double t = b[k]; b[k] = b[p]; b[p] = t; }
    }
    for (k = 0; k < n; ++k) {
        double bk = b[k];
        for (i = k + 1; i < n; ++i) b[i] -= M[i + k * n] * bk;
    }
    for (k = n - 1; k >= 0; --k) {
        double bk;
        bk = b[k] * dinv[k];
        b[k] = bk;
        for (i = 0; i < k; ++i) b[i] -= M[i + k * n] * bk;
    }
}

/* f0 = f(t0, x0), J = df/dx at (t0, x0), ft = df/dt (0 if autonomous). The FMU is left at
 * (t0, x0) with the derivatives evaluated there (except after the f_t difference). */
static int prepare_step(MeDriver *d, double t0, const double *x0, int need_jac) {
    int nx = d->nx, i, j, r;
    double *J = d->J;
    r = eval_f(d, t0, x0, d->f0);
    if (r) return r;
    if (!need_jac) return 0;
    d->jac_age = 0;
    d->lu_key = NAN;
    d->st[S_JAC]++;
    if (d->use_dd) {
        for (j = 0; j < nx; ++j) d->seed[j] = 0.0;
        for (j = 0; j < nx; ++j) {
            int s;
            d->seed[j] = 1.0;
            if (d->major == 2)
                s = d->fn.DirDer2(d->inst, d->dx_vr, nx, d->x_vr, nx, d->seed, J + (size_t)j * nx);
            else
                s = d->fn.DirDer3(d->inst, d->dx_vr, nx, d->x_vr, nx, d->seed, nx, J + (size_t)j * nx, nx);
            d->seed[j] = 0.0;
            d->st[S_DD]++;
            if (s == 2) return 1;
            if (s > 1) return fmi_fail(d, "GetDirectionalDerivative", s, t0);
        }
        if (!finite_vec(J, nx * nx)) {
            fail(d, PNEUMO_ME_E_NONFINITE, PNEUMO_ME_ERROR, "non-finite Jacobian at t = %.17g s", t0);
            return 1;
        }
    } else {
        double *xp = d->y;
        memcpy(xp, x0, (size_t)nx * sizeof(double));
        for (j = 0; j < nx; ++j) {
            double xj = x0[j];
            double del = 1.4901161193847656e-08 * max_abs(xj, d->nom[j]);
            double *cj = J + (size_t)j * nx;
            if (xj < 0) del = -del;
            xp[j] = xj + del;
            del = xp[j] - xj;   /* exactly representable increment */
            r = eval_f(d, t0, xp, cj);
            xp[j] = xj;
            if (r) return r;
            for (i = 0; i < nx; ++i) cj[i] = (cj[i] - d->f0[i]) / del;
        }
    }
    if (d->autonomous) {
        for (i = 0; i < nx; ++i) d->ft[i] = 0.0;
    } else {
        double dt = 1.4901161193847656e-08 * max_abs(t0, 1.0);
        double t1 = t0 + dt;
        dt = t1 - t0;
        r = eval_f(d, t1, x0, d->ft);
        if (r) return r;
        for (i = 0; i < nx; ++i) d->ft[i] = (d->ft[i] - d->f0[i]) / dt;
    }
    return 0;
}

/* M = I/(h gamma) - J, LU-factorised in place (M, piv, dinv). M depends on h and gamma only
 * through hg = h * gamma, so a step with the same Jacobian and step size (the usual case: one
 * step per communication interval of constant length) reuses the factorisation. "The same" is to
 * 1e-8 relative, since t + H - t varies by ulps of t from call to call: the matrix of a step of h'
 * is I/(h gamma) - A with A = J + (1/(h gamma) - 1/(h' gamma)) I, which a W-method (ROS34PW2) allows
 * for any A (its order does not depend on A = J), and the shift is far below the size of J;
 * RODAS4 needs the exact matrix.
 * Returns 1 if M is singular. */
static int factor_matrix(MeDriver *d, double hg) {
    int nx = d->nx, i;
    double *M = d->M, dg;
    if (hg == d->lu_key || (d->method == 1 && fabs(hg - d->lu_key) <= 1e-8 * hg))
        return 0;   /* false for lu_key = NAN */
    d->lu_key = NAN;
    dg = 1.0 / hg;
    for (i = 0; i < nx * nx; ++i) M[i] = -d->J[i];
    for (i = 0; i < nx; ++i) M[i + i * nx] += dg;
    if (lu_factor(M, d->piv, d->dinv, nx)) return 1;
    d->lu_key = hg;
    return 0;
}

/* One RODAS4 step of size h from (t0, x0) using f0, J, ft of prepare_step(). On success xn holds
 * the solution and *err the scaled RMS error estimate. Returns 0, 1 (reject: singular matrix,
 * Discard, non-finite), or an error code. */
static int rodas_step(MeDriver *d, double t0, const double *x0, double h, double *xn, double *err) {
    int nx = d->nx, i, r;
    double *k1 = d->k[0], *k2 = d->k[1], *k3 = d->k[2], *k4 = d->k[3], *k5 = d->k[4], *k6 = d->k[5];
    double *y = d->y, *f = d->f, *ft = d->ft, *M = d->M;
    double ih = 1.0 / h, e2 = 0.0;
    if (factor_matrix(d, h * GAMMA)) return 1;
    /* stage 1 */
    for (i = 0; i < nx; ++i) k1[i] = d->f0[i] + h * D1 * ft[i];
    lu_solve(M, d->piv, d->dinv, k1, nx);
    /* stage 2 */
    for (i = 0; i < nx; ++i) y[i] = x0[i] + A21 * k1[i];
    if ((r = eval_f(d, t0 + AL2 * h, y, f))) return r;
    for (i = 0; i < nx; ++i) k2[i] = f[i] + ih * (C21 * k1[i]) + h * D2 * ft[i];
    lu_solve(M, d->piv, d->dinv, k2, nx);
    /* stage 3 */
    for (i = 0; i < nx; ++i) y[i] = x0[i] + A31 * k1[i] + A32 * k2[i];
    if ((r = eval_f(d, t0 + AL3 * h, y, f))) return r;
    for (i = 0; i < nx; ++i) k3[i] = f[i] + ih * (C31 * k1[i] + C32 * k2[i]) + h * D3 * ft[i];
    lu_solve(M, d->piv, d->dinv, k3, nx);
    /* stage 4 */
    for (i = 0; i < nx; ++i) y[i] = x0[i] + A41 * k1[i] + A42 * k2[i] + A43 * k3[i];
    if ((r = eval_f(d, t0 + AL4 * h, y, f))) return r;
    for (i = 0; i < nx; ++i) k4[i] = f[i] + ih * (C41 * k1[i] + C42 * k2[i] + C43 * k3[i]) + h * D4 * ft[i];
    lu_solve(M, d->piv, d->dinv, k4, nx);
    /* stage 5 (alpha_5 = 1, gamma_5 = 0) */
    for (i = 0; i < nx; ++i) y[i] = x0[i] + A51 * k1[i] + A52 * k2[i] + A53 * k3[i] + A54 * k4[i];
    if ((r = eval_f(d, t0 + h, y, f))) return r;
    for (i = 0; i < nx; ++i) k5[i] = f[i] + ih * (C51 * k1[i] + C52 * k2[i] + C53 * k3[i] + C54 * k4[i]);
    lu_solve(M, d->piv, d->dinv, k5, nx);
    /* stage 6: y6 = y5 + k5 (the embedded order-3 solution) */
    for (i = 0; i < nx; ++i) y[i] += k5[i];
    if ((r = eval_f(d, t0 + h, y, f))) return r;
    for (i = 0; i < nx; ++i)
        k6[i] = f[i] + ih * (C61 * k1[i] + C62 * k2[i] + C63 * k3[i] + C64 * k4[i] + C65 * k5[i]);
    lu_solve(M, d->piv, d->dinv, k6, nx);
    for (i = 0; i < nx; ++i) {
        double x1 = y[i] + k6[i];
        double sc = d->atol * d->nom[i] + d->rtol * max_abs(x1, fabs(x0[i]));
        double q = k6[i] / sc;
        xn[i] = x1;
        e2 += q * q;
    }
    *err = nx > 0 ? sqrt(e2 / nx) : 0.0;
    if (!isfinite(*err) || !finite_vec(xn, nx)) return 1;
    return 0;
}


/* ROS34PW2 (Rang & Angermann, BIT 45:761-787, 2005): 4-stage Rosenbrock-W method of order 3 with
 * an embedded order-2 solution, stiffly accurate, L-stable; order 3 for ANY matrix in place of
 * df/dx, so the Jacobian may be reused over steps. Coefficients in the (alpha, Gamma, b, b_hat)
 * form (as tabulated e.g. in PETSc's TSROSWRA34PW2); transformed at first use to the form of the
 * RODAS4 code above: a~ = alpha Gamma^-1, c~ = diag(1/gamma) - Gamma^-1, m = b Gamma^-1. */
#define W_S 4
static const double W_G = 4.3586652150845900e-01;
static const double W_ALPHA[W_S][W_S] = {{0, 0, 0, 0},
                                         {8.7173304301691801e-01, 0, 0, 0},
                                         {8.4457060015369423e-01, -1.1299064236484185e-01, 0, 0},
                                         {0, 0, 1.0, 0}};
static const double W_GAMMA[W_S][W_S] = {{4.3586652150845900e-01, 0, 0, 0},
                                         {-8.7173304301691801e-01, 4.3586652150845900e-01, 0, 0},
                                         {-9.0338057013044082e-01, 5.4180672388095326e-02, 4.3586652150845900e-01, 0},
                                         {2.4212380706095346e-01, -1.2232505839045147e+00, 5.4526025533510214e-01,
                                          4.3586652150845900e-01}};
static const double W_B[W_S] = {2.4212380706095346e-01, -1.2232505839045147e+00, 1.5452602553351020e+00,
                                4.3586652150845900e-01};
static const double W_BH[W_S] = {3.7810903145819369e-01, -9.6042292212423178e-02, 5.0000000000000000e-01,
                                 2.1793326075422950e-01};
static double W_A[W_S][W_S], W_C[W_S][W_S], W_M[W_S], W_E[W_S], W_AL[W_S], W_GS[W_S];
static int w_ready = 0;

static void w_init(void) {
    double Gi[W_S][W_S];
    int i, j, k;
    if (w_ready) return;
    memset(Gi, 0, sizeof Gi);
    for (i = 0; i < W_S; ++i) {          /* inverse of the lower-triangular Gamma */
        Gi[i][i] = 1.0 / W_GAMMA[i][i];
        for (j = 0; j < i; ++j) {
            double sum = 0.0;
            for (k = j; k < i; ++k) sum += W_GAMMA[i][k] * Gi[k][j];
            Gi[i][j] = -sum / W_GAMMA[i][i];
        }
    }
    for (i = 0; i < W_S; ++i) {
        W_AL[i] = 0.0; W_GS[i] = 0.0;
        for (j = 0; j < W_S; ++j) { W_AL[i] += W_ALPHA[i][j]; W_GS[i] += W_GAMMA[i][j]; }
        for (j = 0; j < W_S; ++j) {
            double a = 0.0;
            for (k = 0; k < W_S; ++k) a += W_ALPHA[i][k] * Gi[k][j];
            W_A[i][j] = j < i ? a : 0.0;
            W_C[i][j] = j < i ? -Gi[i][j] : 0.0;
        }
    }
    for (j = 0; j < W_S; ++j) {
        double m = 0.0, mh = 0.0;
        for (k = 0; k < W_S; ++k) { m += W_B[k] * Gi[k][j]; mh += W_BH[k] * Gi[k][j]; }
        W_M[j] = m; W_E[j] = m - mh;
    }
    w_ready = 1;
}

/* One ROS34PW2 step (same contract as rodas_step). */
static int rosw_step(MeDriver *d, double t0, const double *x0, double h, double *xn, double *err) {
    int nx = d->nx, i, j, st, r;
    double *M = d->M, ih = 1.0 / h, e2 = 0.0;
    w_init();
    if (factor_matrix(d, h * W_G)) return 1;
    for (st = 0; st < W_S; ++st) {
        double *ks = d->k[st];
        const double *fs;
        if (st == 0) fs = d->f0;
        else {
            for (i = 0; i < nx; ++i) {
                double y = x0[i];
                for (j = 0; j < st; ++j) y += W_A[st][j] * d->k[j][i];
                d->y[i] = y;
            }
            if ((r = eval_f(d, t0 + W_AL[st] * h, d->y, d->f))) return r;
            fs = d->f;
        }
        for (i = 0; i < nx; ++i) {
            double v = fs[i] + h * W_GS[st] * d->ft[i], c = 0.0;
            for (j = 0; j < st; ++j) c += W_C[st][j] * d->k[j][i];
            ks[i] = v + ih * c;
        }
        lu_solve(M, d->piv, d->dinv, ks, nx);
    }
    for (i = 0; i < nx; ++i) {
        double x1 = x0[i], e = 0.0, sc, q;
        for (j = 0; j < W_S; ++j) { x1 += W_M[j] * d->k[j][i]; e += W_E[j] * d->k[j][i]; }
        sc = d->atol * d->nom[i] + d->rtol * max_abs(x1, fabs(x0[i]));
        q = e / sc;
        xn[i] = x1;
        e2 += q * q;
    }
    *err = nx > 0 ? sqrt(e2 / nx) : 0.0;
    if (!isfinite(*err) || !finite_vec(xn, nx)) return 1;
    return 0;
}

static int method_step(MeDriver *d, double t0, const double *x0, double h, double *xn, double *err) {
    return d->method == 1 ? rosw_step(d, t0, x0, h, xn, err) : rodas_step(d, t0, x0, h, xn, err);
}

/* ------------------------------------------------------------------------------------------ */
/* events */

static int domain_changed(double zold, double znew) { return (zold > 0) != (znew > 0); }

static int any_crossing(const MeDriver *d, const double *za, const double *zb) {
    int i;
    for (i = 0; i < d->nz; ++i) if (domain_changed(za[i], zb[i])) return 1;
    return 0;
}

static void sanitize_nominals(MeDriver *d) {
    int i;
    for (i = 0; i < d->nx; ++i)
        if (!(d->nom[i] > 0) || !isfinite(d->nom[i])) d->nom[i] = fabs(d->nom[i]) > 0 && isfinite(d->nom[i])
                                                                  ? fabs(d->nom[i]) : 1.0;
}

/* FMU in event mode at time t: iterate the discrete-state updates, enter continuous-time mode,
 * re-read what changed. */
static int event_iteration(MeDriver *d, double t) {
    int it, nom_changed = 0, x_changed = 0, s;
    for (it = 0; it < MAX_EVENT_ITER; ++it) {
        int needed, term;
        d->st[S_UPD]++;
        if (d->major == 2) {
            fmi2EventInfo ei;
            memset(&ei, 0, sizeof ei);
            ei.newDiscreteStatesNeeded = fmi2False;
            s = d->fn.NewDiscrete2(d->inst, &ei);
            CHECK(s, "NewDiscreteStates", t);
            needed = ei.newDiscreteStatesNeeded != fmi2False;
            term = ei.terminateSimulation != fmi2False;
            nom_changed |= ei.nominalsOfContinuousStatesChanged != fmi2False;
            x_changed |= ei.valuesOfContinuousStatesChanged != fmi2False;
            d->c.next_defined = ei.nextEventTimeDefined != fmi2False;
            d->c.t_next = ei.nextEventTime;
        } else {
            fmi3Boolean upd = fmi3False, tm = fmi3False, nc = fmi3False, vc = fmi3False, ntd = fmi3False;
            fmi3Float64 nt = 0.0;
            s = d->fn.Update3(d->inst, &upd, &tm, &nc, &vc, &ntd, &nt);
            CHECK(s, "UpdateDiscreteStates", t);
            needed = upd; term = tm;
            nom_changed |= nc; x_changed |= vc;
            d->c.next_defined = ntd; d->c.t_next = nt;
        }
        if (term) {
            d->c.terminated = 1;
            d->c.t = t;
            fail(d, PNEUMO_ME_E_NONE, PNEUMO_ME_TERMINATE, "the FMU requested termination at t = %.17g s", t);
            return PNEUMO_ME_TERMINATE;
        }
        if (!needed) break;
    }
    if (it >= MAX_EVENT_ITER)
        return fail(d, PNEUMO_ME_E_EVENTS, PNEUMO_ME_ERROR,
                    "event iteration did not converge in %d discrete-state updates at t = %.17g s",
                    MAX_EVENT_ITER, t);
    if (d->c.next_defined && !isfinite(d->c.t_next)) d->c.next_defined = 0;
    CHECK(fmi_enter_cont(d), "EnterContinuousTimeMode", t);
    if (x_changed || !d->c.started) {
        d->x_synced = 0;
        CHECK(fmi_get_x(d, d->x), "GetContinuousStates", t);
        if (!finite_vec(d->x, d->nx))
            return fail(d, PNEUMO_ME_E_NONFINITE, PNEUMO_ME_ERROR,
                        "non-finite continuous states after the event at t = %.17g s", t);
    }
    if (nom_changed || !d->c.started) {
        CHECK(fmi_get_nom(d, d->nom), "GetNominalsOfContinuousStates", t);
        sanitize_nominals(d);
    }
    /* indicators in the new continuous-time mode: the reference for the next crossings */
    CHECK(fmi_set_time(d, t), "SetTime", t);
    CHECK(fmi_set_x(d, d->x), nm_set_x(d), t);
    CHECK(fmi_get_z(d, d->z), "GetEventIndicators", t);
    d->c.t = t;
    d->c.h = 0.0;   /* re-estimate the step size */
    d->jac_age = -1;
    return PNEUMO_ME_OK;
}

static int handle_event(MeDriver *d, double t) {
    d->t_last_event = t;
    CHECK(fmi_enter_event(d), "EnterEventMode", t);
    return event_iteration(d, t);
}

int pneumo_me_start(MeDriver *d, double t0) {
    int r;
    d->c.started = 0;
    d->c.terminated = 0;
    d->c.next_defined = 0;
    d->err_kind = 0;
    strcpy(d->msg, "ok");
    d->t_fmu = NAN;
    d->x_synced = 0;
    r = event_iteration(d, t0);
    if (r == PNEUMO_ME_OK) d->c.started = 1;
    return r;
}

/* ------------------------------------------------------------------------------------------ */
/* stepping */

static double wnorm(const MeDriver *d, const double *v, const double *x) {
    int i;
    double s = 0.0;
    for (i = 0; i < d->nx; ++i) {
        double sc = d->atol * d->nom[i] + d->rtol * fabs(x[i]);
        double q = v[i] / sc;
        s += q * q;
    }
    return d->nx ? sqrt(s / d->nx) : 0.0;
}

/* after an accepted step to (t1, x1): FMU at (t1, x1); indicators into zn; completed step. */
static int after_step(MeDriver *d, double t1, const double *x1, int *step_event, int *terminate) {
    CHECK(fmi_set_time(d, t1), "SetTime", t1);
    CHECK(fmi_set_x(d, x1), nm_set_x(d), t1);
    CHECK(fmi_get_z(d, d->zn), "GetEventIndicators", t1);
    (void)step_event; (void)terminate;
    return 0;
}

/* State event in (t0, t1]: x0 at t0 (indicators d->z), x1 = d->xn at t1 (indicators d->zn).
 * Illinois regula falsi on re-taken RODAS steps; on return d->xhi, d->zhi hold the point just past
 * the first crossing and *t_ev its time. */
static int locate_event(MeDriver *d, double t0, const double *x0, double t1, double *t_ev) {
    int nx = d->nx, nz = d->nz, i, it, side = 0, sideprev = -1, r;
    double tlo = t0, thi = t1, alpha = 1.0, err;
    double ttol = d->event_tol * max_abs(t1, 1.0);
    memcpy(d->zlo, d->z, (size_t)nz * sizeof(double));
    memcpy(d->zhi, d->zn, (size_t)nz * sizeof(double));
    memcpy(d->xhi, d->xn, (size_t)nx * sizeof(double));
    for (it = 0; it < MAX_ROOT_ITER && thi - tlo > ttol; ++it) {
        double best = -1.0, tm;
        int imax = -1;
        for (i = 0; i < nz; ++i) {
            if (domain_changed(d->zlo[i], d->zhi[i])) {
                double den = d->zhi[i] - alpha * d->zlo[i];
                double fr = den != 0.0 ? fabs(d->zhi[i] / den) : 0.5;
                if (d->zhi[i] == 0.0) fr = 0.0;   /* crossing reached exactly at thi */
                if (fr > best) { best = fr; imax = i; }
            }
        }
        if (imax < 0) break;
        tm = thi - (thi - tlo) * (best > 1.0 ? 0.5 : best);
        if (!(tm - tlo >= 0.5 * ttol)) {
            double fi = (thi - tlo) / ttol;
            tm = tlo + (fi > 5.0 ? 0.1 : 0.5 / fi) * (thi - tlo);
        }
        if (!(thi - tm >= 0.5 * ttol)) {
            double fi = (thi - tlo) / ttol;
            tm = thi - (fi > 5.0 ? 0.1 : 0.5 / fi) * (thi - tlo);
        }
        d->st[S_ROOT]++;
        r = method_step(d, t0, x0, tm - t0, d->xe, &err);
        if (r == 1) return fail(d, PNEUMO_ME_E_NONFINITE, PNEUMO_ME_ERROR,
                                "cannot evaluate the FMU while locating a state event at t = %.17g s", tm);
        if (r) return r;
        CHECK(fmi_set_time(d, tm), "SetTime", tm);
        CHECK(fmi_set_x(d, d->xe), nm_set_x(d), tm);
        CHECK(fmi_get_z(d, d->zn), "GetEventIndicators", tm);
        if (any_crossing(d, d->zlo, d->zn)) {
            thi = tm;
            memcpy(d->zhi, d->zn, (size_t)nz * sizeof(double));
            memcpy(d->xhi, d->xe, (size_t)nx * sizeof(double));
            side = 1;
        } else {
            tlo = tm;
            memcpy(d->zlo, d->zn, (size_t)nz * sizeof(double));
            side = 2;
        }
        if (side == sideprev) alpha = side == 2 ? 2.0 * alpha : 0.5 * alpha;
        else alpha = 1.0;
        sideprev = side;
    }
    *t_ev = thi;
    return 0;
}

static int take_step_events(MeDriver *d, double t1, int *had_event) {
    int ev = 0, term = 0, s = fmi_completed(d, &ev, &term);
    *had_event = 0;
    if (s > 1) return fmi_fail(d, "CompletedIntegratorStep", s, t1);
    if (term) {
        d->c.terminated = 1;
        d->c.t = t1;
        fail(d, PNEUMO_ME_E_NONE, PNEUMO_ME_TERMINATE, "the FMU requested termination at t = %.17g s", t1);
        return PNEUMO_ME_TERMINATE;
    }
    if (ev) {
        int r;
        d->st[S_STEPEV]++;
        *had_event = 1;
        r = handle_event(d, t1);
        if (r) return r;
    }
    return 0;
}

/* initial step size (Hairer & Wanner I, sec. II.4, first part of the estimate) */
static double initial_h(MeDriver *d, const double *x, const double *f, double rest) {
    double d0 = wnorm(d, x, x), d1 = wnorm(d, f, x), h;
    h = (d0 < 1e-5 || d1 < 1e-5) ? 1e-6 : 0.01 * d0 / d1;
    if (h > rest) h = rest;
    if (h > d->h_max) h = d->h_max;
    return h;
}

int pneumo_me_step(void *driver, double t, double H, int unused) {
    MeDriver *d = (MeDriver *)driver;
    int nx = d->nx, r, failed_last = 0;
    long steps = 0;
    double tend = t + H, h, err;
    (void)unused;
    d->st[S_CALLS]++;
    if (!d->c.started)
        return fail(d, PNEUMO_ME_E_USAGE, PNEUMO_ME_ERROR, "step() called before start()");
    if (d->c.terminated)
        return fail(d, PNEUMO_ME_E_USAGE, PNEUMO_ME_TERMINATE,
                    "the FMU requested termination at t = %.17g s; no further steps", d->c.t);
    if (!(H >= 0) || !isfinite(t) || !isfinite(H))
        return fail(d, PNEUMO_ME_E_USAGE, PNEUMO_ME_ERROR, "bad step: t = %g, h = %g", t, H);
    d->err_kind = 0;
    d->c.t = t;
    /* the inputs may have changed since the last call: the FMU at (t, x), check the indicators */
    if (t != d->t_fmu) CHECK(fmi_set_time(d, t), "SetTime", t);
    if (!d->x_synced) CHECK(fmi_set_x(d, d->x), nm_set_x(d), t);
    if (d->nz) {
        CHECK(fmi_get_z(d, d->zn), "GetEventIndicators", t);
        if (any_crossing(d, d->z, d->zn)) {
            d->st[S_SEV]++;
            if ((r = handle_event(d, t))) return r;
        }
    }
    h = d->c.h;
    while (1) {
        double tc = d->c.t, tstop = tend, rest, hs, ttol = 1e-13 * max_abs(tc, 1.0);
        int clipped = 0, time_ev = 0, ev;
        /* time event now? */
        if (d->c.next_defined && d->c.t_next <= tc + ttol) {
            if (d->c.t_next > tc) {   /* bridge a tiny gap exactly (explicit Euler) */
                double dt = d->c.t_next - tc;
                if ((r = eval_f(d, tc, d->x, d->f))) return r == 1 ? PNEUMO_ME_ERROR : r;
                d->x_synced = 0;
                for (int i = 0; i < nx; ++i) d->x[i] += dt * d->f[i];
                tc = d->c.t = d->c.t_next;
                CHECK(fmi_set_time(d, tc), "SetTime", tc);
                CHECK(fmi_set_x(d, d->x), nm_set_x(d), tc);
            }
            d->st[S_TEV]++;
            if ((r = handle_event(d, tc))) return r;
            h = d->c.h;
            continue;
        }
        if (tc >= tend) break;
        if (d->c.next_defined && d->c.t_next < tend) { tstop = d->c.t_next; time_ev = 1; }
        rest = tstop - tc;
        if (rest <= ttol) {   /* end of the call reached up to rounding: bridge exactly */
            if ((r = eval_f(d, tc, d->x, d->f))) return r == 1 ? PNEUMO_ME_ERROR : r;
            d->x_synced = 0;
            for (int i = 0; i < nx; ++i) d->x[i] += rest * d->f[i];
            d->c.t = tstop;
            CHECK(fmi_set_time(d, tstop), "SetTime", tstop);
            CHECK(fmi_set_x(d, d->x), nm_set_x(d), tstop);
            if (d->nz) CHECK(fmi_get_z(d, d->z), "GetEventIndicators", tstop);
            continue;
        }
        if (++steps > d->max_steps)
            return fail(d, PNEUMO_ME_E_MAXSTEPS, PNEUMO_ME_ERROR,
                        "more than %ld internal steps in one step of %g s from t = %.17g s (now t = %.17g s)",
                        d->max_steps, H, t, tc);
        /* f, J, f_t at the start of the step */
        {
            int need = d->jac_age < 0 || d->jac_age >= d->jac_reuse;
            r = prepare_step(d, tc, d->x, need);
            if (r == 1 && !need) { d->jac_age = -1; r = prepare_step(d, tc, d->x, 1); }
        }
        if (r > 1) return r;
        if (r == 1)
            return fail(d, PNEUMO_ME_E_NONFINITE, PNEUMO_ME_ERROR,
                        "the FMU cannot evaluate its derivatives (non-finite or Discard) at t = %.17g s", tc);
        memcpy(d->x0, d->x, (size_t)nx * sizeof(double));
        if (!(h > 0)) h = initial_h(d, d->x0, d->f0, rest);
        if (h > d->h_max) h = d->h_max;
        /* step attempts from (tc, x0) with the same Jacobian */
        while (1) {
            double fac, t1;
            if (h >= rest * (1.0 - 1e-12)) { hs = rest; clipped = 1; }
            else {
                hs = h; clipped = 0;
                if (hs > 0.5 * rest) hs = 0.5 * rest;   /* avoid a tiny last step */
            }
            if (hs < 1e-14 * max_abs(tc, 1.0) || hs < 1e-300)
                return fail(d, PNEUMO_ME_E_STEPSIZE, PNEUMO_ME_ERROR,
                            "step size underflow (h = %.3g s) at t = %.17g s%s%s", hs, tc,
                            d->err_kind == PNEUMO_ME_E_NONFINITE ? ": " : "",
                            d->err_kind == PNEUMO_ME_E_NONFINITE ? "non-finite derivatives" : "");
            r = method_step(d, tc, d->x0, hs, d->xn, &err);
            if (r > 1) return r;
            if (r == 1) {
                d->st[S_REJ]++;
                failed_last = 1;
                h = 0.1 * hs;
                if (++steps > d->max_steps)
                    return fail(d, PNEUMO_ME_E_MAXSTEPS, PNEUMO_ME_ERROR,
                                "more than %ld internal steps in one step from t = %.17g s", d->max_steps, t);
                continue;
            }
            fac = err > 0.0 ? SAFETY * pow(err, d->method == 1 ? -1.0 / 3.0 : -0.25) : FAC_MAX;
            if (fac > FAC_MAX) fac = FAC_MAX;
            if (fac < FAC_MIN) fac = FAC_MIN;
            if (err > 1.0) {
                d->st[S_REJ]++;
                failed_last = 1;
                if (d->jac_age > 0) {   /* rejected with an old Jacobian: a fresh one, same h */
                    r = prepare_step(d, tc, d->x0, 1);
                    if (r > 1) return r;
                    if (r == 1) return fail(d, PNEUMO_ME_E_NONFINITE, PNEUMO_ME_ERROR,
                                            "the FMU cannot evaluate its derivatives at t = %.17g s", tc);
                    continue;
                }
                h = hs * fac;
                if (++steps > d->max_steps)
                    return fail(d, PNEUMO_ME_E_MAXSTEPS, PNEUMO_ME_ERROR,
                                "more than %ld internal steps in one step from t = %.17g s", d->max_steps, t);
                continue;
            }
            /* accepted */
            d->st[S_ACC]++;
            d->jac_age++;
            if (failed_last && fac > 1.0) fac = 1.0;
            failed_last = 0;
            {
                double hn = hs * fac;
                if (clipped && hn < h) hn = h;   /* a clipped step says nothing against h */
                h = hn;
            }
            t1 = clipped ? tstop : tc + hs;
            if ((r = after_step(d, t1, d->xn, NULL, NULL))) return r;
            if (d->nz && any_crossing(d, d->z, d->zn)) {
                double tev = t1;
                d->st[S_SEV]++;
                if ((r = locate_event(d, tc, d->x0, t1, &tev))) return r;
                d->x_synced = 0;
                memcpy(d->x, d->xhi, (size_t)nx * sizeof(double));
                d->c.t = tev;
                CHECK(fmi_set_time(d, tev), "SetTime", tev);
                CHECK(fmi_set_x(d, d->x), nm_set_x(d), tev);
                if ((r = take_step_events(d, tev, &ev))) return r;
                if (!ev && (r = handle_event(d, tev))) return r;
                h = d->c.h;
                break;
            }
            memcpy(d->x, d->xn, (size_t)nx * sizeof(double));
            d->x_synced = 1;   /* after_step set the FMU to these states */
            memcpy(d->z, d->zn, (size_t)d->nz * sizeof(double));
            d->c.t = t1;
            if ((r = take_step_events(d, t1, &ev))) return r;
            if (ev) { h = d->c.h; break; }
            (void)time_ev;   /* a time event at t1 is handled at the top of the loop */
            break;
        }
    }
    d->c.h = h;
    /* the FMU holds (tend, x) unless an event at tend re-set it, which also leaves it there */
    return PNEUMO_ME_OK;
}

/* ------------------------------------------------------------------------------------------ */
/* accessors, state */

const char *pneumo_me_message(const MeDriver *d) { return d->msg; }
int pneumo_me_error_kind(const MeDriver *d) { return d->err_kind; }
int pneumo_me_terminated(const MeDriver *d) { return d->c.terminated; }
double pneumo_me_time(const MeDriver *d) { return d->c.t; }
double pneumo_me_step_size(const MeDriver *d) { return d->c.h; }
double pneumo_me_last_event_time(const MeDriver *d) { return d->t_last_event; }
void pneumo_me_get_x(const MeDriver *d, double *x) { memcpy(x, d->x, (size_t)d->nx * sizeof(double)); }
void pneumo_me_get_nominals(const MeDriver *d, double *nom) { memcpy(nom, d->nom, (size_t)d->nx * sizeof(double)); }
int pneumo_me_next_event(const MeDriver *d, double *t_next) {
    if (t_next) *t_next = d->c.t_next;
    return d->c.next_defined;
}
void pneumo_me_stats(const MeDriver *d, long long *out) { memcpy(out, d->st, sizeof d->st); }
void pneumo_me_reset_stats(MeDriver *d) { memset(d->st, 0, sizeof d->st); }

size_t pneumo_me_state_size(const MeDriver *d) {
    return sizeof(DriverCore) + (size_t)(2 * d->nx + d->nz + d->nx * d->nx) * sizeof(double);
}

int pneumo_me_get_state(const MeDriver *d, void *buf, size_t size) {
    char *p = (char *)buf;
    DriverCore c = d->c;
    if (size < pneumo_me_state_size(d)) return PNEUMO_ME_ERROR;
    c.jac_age = d->jac_age;
    c.lu_key = d->lu_key;
    memcpy(p, &c, sizeof c); p += sizeof c;
    memcpy(p, d->x, (size_t)d->nx * sizeof(double)); p += (size_t)d->nx * sizeof(double);
    memcpy(p, d->nom, (size_t)d->nx * sizeof(double)); p += (size_t)d->nx * sizeof(double);
    memcpy(p, d->z, (size_t)d->nz * sizeof(double)); p += (size_t)d->nz * sizeof(double);
    memcpy(p, d->J, (size_t)d->nx * (size_t)d->nx * sizeof(double));
    return PNEUMO_ME_OK;
}

int pneumo_me_set_state(MeDriver *d, const void *buf, size_t size) {
    const char *p = (const char *)buf;
    DriverCore c;
    if (size != pneumo_me_state_size(d))
        return fail(d, PNEUMO_ME_E_USAGE, PNEUMO_ME_ERROR, "driver state of %zu bytes, expected %zu",
                    size, pneumo_me_state_size(d));
    memcpy(&c, p, sizeof c); p += sizeof c;
    if (c.magic != STATE_MAGIC || c.nx != (uint32_t)d->nx || c.nz != (uint32_t)d->nz)
        return fail(d, PNEUMO_ME_E_USAGE, PNEUMO_ME_ERROR,
                    "driver state is not from a driver of this FMU (nx = %u, nz = %u)", c.nx, c.nz);
    d->c = c;
    memcpy(d->x, p, (size_t)d->nx * sizeof(double)); p += (size_t)d->nx * sizeof(double);
    memcpy(d->nom, p, (size_t)d->nx * sizeof(double)); p += (size_t)d->nx * sizeof(double);
    memcpy(d->z, p, (size_t)d->nz * sizeof(double)); p += (size_t)d->nz * sizeof(double);
    memcpy(d->J, p, (size_t)d->nx * (size_t)d->nx * sizeof(double));
    d->jac_age = c.jac_age;
    d->t_fmu = NAN;
    d->lu_key = NAN;
    d->x_synced = 0;
    /* the same factorisation as when the state was saved (it may have been built for a step size
     * a few ulps from the next one), so that a restored run repeats the original bit for bit */
    if (d->jac_age >= 0 && isfinite(c.lu_key)) factor_matrix(d, c.lu_key);
    return PNEUMO_ME_OK;
}

/* ------------------------------------------------------------------------------------------ */
/* n fine steps from t0 with the input sequence u (nu values per step, set on u_vr before each
 * step with fmi2SetReal / fmi3SetFloat64) and the outputs y_vr read after each step into
 * y[k * ny ...] (y may be NULL when ny = 0): the master's fine loop in its simplest form, for
 * benchmarks, tests and batch runs. Returns the first non-zero code of pneumo_me_step (or
 * PNEUMO_ME_ERROR for a failed Set/Get) with *k_done the completed steps. */
int pneumo_me_run(MeDriver *d, void *dl_handle, const unsigned *u_vr, size_t nu, const double *u,
                  const unsigned *y_vr, size_t ny, double *y, double t0, double h, long n, long *k_done) {
    long k;
    int s;
    int ok = 1;
    char err[8];
    me_any_fn setf = sym(dl_handle, d->major == 2 ? "fmi2SetReal" : "fmi3SetFloat64", 0, err, sizeof err, &ok);
    me_any_fn getf = sym(dl_handle, d->major == 2 ? "fmi2GetReal" : "fmi3GetFloat64", 0, err, sizeof err, &ok);
    *k_done = 0;
    if (!setf || !getf)
        return fail(d, PNEUMO_ME_E_USAGE, PNEUMO_ME_ERROR, "the FMU's library does not export %s",
                    !setf ? (d->major == 2 ? "fmi2SetReal" : "fmi3SetFloat64")
                          : (d->major == 2 ? "fmi2GetReal" : "fmi3GetFloat64"));
    for (k = 0; k < n; ++k) {
        double t = t0 + (double)k * h;
        if (nu) {
            s = d->major == 2 ? (int)((fmi2SetRealTYPE *)setf)(d->inst, u_vr, nu, u + (size_t)k * nu)
                              : (int)((fmi3SetFloat64TYPE *)setf)(d->inst, u_vr, nu, u + (size_t)k * nu, nu);
            if (s > 1) return fmi_fail(d, d->major == 2 ? "SetReal" : "SetFloat64", s, t);
        }
        s = pneumo_me_step(d, t, h, 0);
        if (s) return s;
        if (ny) {
            s = d->major == 2 ? (int)((fmi2GetRealTYPE *)getf)(d->inst, y_vr, ny, y + (size_t)k * ny)
                              : (int)((fmi3GetFloat64TYPE *)getf)(d->inst, y_vr, ny, y + (size_t)k * ny, ny);
            if (s > 1) return fmi_fail(d, d->major == 2 ? "GetReal" : "GetFloat64", s, t + h);
        }
        *k_done = k + 1;
    }
    return PNEUMO_ME_OK;
}
