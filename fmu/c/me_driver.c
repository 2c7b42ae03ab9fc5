/*
 * me_driver.c -- Model Exchange integrator for FMI 2.0 and FMI 3.0 FMUs, called from Python
 * (fmu/me.py, ctypes) or from compiled code through pneumo_me_step (a doStep look-alike).
 *
 * Methods: the Rosenbrock core of rosenbrock.h (shared with the CS FMUs' solver, plant_solver.c):
 * RODAS4 (Hairer & Wanner, "Solving ODEs II", 2nd ed., 1996, sec. IV.7; stiffly accurate,
 * L-stable, order 4(3), a new Jacobian at every step), ROS34PW2 (Rang & Angermann 2005; a W-method
 * of order 3(2) whose order holds for any Jacobian approximation, so df/dx is kept for up to
 * max_age steps), and the CS solver's ROS4 L-stable (order 4(3), three f per step) and ROS3PW; in
 * the form
 *     (I/(h gamma) - J) k_i = f(t0 + alpha_i h, x0 + sum_{j<i} a_ij k_j) + sum_{j<i} (c_ij/h) k_j
 *                             + gamma_i h f_t,
 *     x1 = x0 + sum_j m_j k_j,   err = sum_j e_j k_j.
 * f_t (explicit time dependence) by a forward difference, skipped when the caller declares the
 * FMU autonomous (its derivatives do not depend on time); such an FMU is also left at the time
 * of the step's start for the stage evaluations (no SetTime per stage, the same derivatives). J = df/dx by forward differences with
 * increments sqrt(eps) * max(|x_j|, nominal_j), or by fmiGetDirectionalDerivative (one call per
 * column) when the caller passes the value references of states and derivatives.
 * The step and the LU come from me_kernels.h: instances for each state dimension up to 8 (loops
 * unrolled at compile time), the same arithmetic as the run-time-size one for larger systems.
 * Error weights: atol * nominal_i + rtol * max(|x0_i|, |x1_i|) (RMS norm), nominals from
 * fmiGetNominalsOfContinuousStates. The step size is kept across calls: an input change between
 * calls costs nothing beyond the new evaluations (one-step method, no history to restart).
 *
 * The FMU's functions come as a table of pointers in the order of pneumo_me_function_name (the
 * caller looks them up in the library it loaded; fmu/me.py takes them from FMPy's ctypes library).
 *
 * Events (FMI 2.0 sec. 3.1 / FMI 3.0 sec. 3.1):
 *   - state events: domain change of an event indicator, z > 0 versus z <= 0 (either way),
 *     checked at the start of every call (inputs may have changed) and after every accepted step;
 *     located by the core's Illinois-modified regula falsi on re-taken steps of reduced size from
 *     the saved start of the step (same Jacobian, f(x0), f_t; only the LU is redone) until the
 *     bracket [t_lo, t_hi] is no wider than event_tol * max(1, |t|) (default 1e-12). The driver
 *     then moves to t_hi -- just past the crossing, the indicator is already in its new domain --
 *     and enters event mode there;
 *   - time events: internal steps are clipped at nextEventTime; a remaining distance below the
 *     time tolerance is bridged by an explicit Euler step so that the FMU sees the exact time;
 *   - step events: fmiCompletedIntegratorStep asking for event mode (called after every accepted
 *     step unless the FMU declares that it needs no call: pneumo_me_set_completed_step).
 *   Event mode: fmi2EnterEventMode / fmi3EnterEventMode, then NewDiscreteStates /
 *   UpdateDiscreteStates until no further update, then EnterContinuousTimeMode, re-read states
 *   (valuesOfContinuousStatesChanged), nominals (nominalsOfContinuousStatesChanged) and event
 *   indicators; the step size is re-estimated. terminateSimulation -> PNEUMO_ME_TERMINATE.
 */
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2FunctionTypes.h"
#include "fmi3FunctionTypes.h"
#include "me_driver.h"
#include "rosenbrock.h"
#include "me_kernels.h"

static const int MAX_EVENT_ITER = 1000;   /* discrete-state updates per event */
static const int MAX_ROOT_ITER = 200;

/* max(|a|, b) for finite b: what fmax gives (also when a is NaN) without libm's call, which
 * the compiler cannot inline as fmax must order NaNs */
static inline double max_abs(double a, double b) { double m = fabs(a); return m > b ? m : b; }

/* the methods of pneumo_me_set_method, by number */
static const RbMethod *const METHODS[] = {&RB_RODAS4, &RB_RA34PW2, &RB_ROS4L, &RB_RA3PW};
#define N_METHODS ((int)(sizeof METHODS / sizeof METHODS[0]))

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
    fmi2SetRealTYPE *SetReal2;
    fmi2GetRealTYPE *GetReal2;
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
    fmi3SetFloat64TYPE *SetF3;
    fmi3GetFloat64TYPE *GetF3;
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
    int completed_step;   /* call fmiCompletedIntegratorStep after each accepted step (the FMU needs it) */
    const RbMethod *m;    /* the method (METHODS) */
    int fixed_kernels;    /* use the fixed-size instances of me_kernels.h where there is one */
    me_step_fn kstep;     /* the step and the factorisation for nx (choose_kernels) */
    me_factor_fn kfactor;
    me_finite_fn kfinite; /* the finiteness check of nx values (one per derivative evaluation) */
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
    double *x0, *f0, *ft, *k[RB_MAX_STAGES], *y, *f, *xn, *xe, *e, *J, *M, *zn, *zlo, *zhi, *xhi, *seed,
        *lu_tmp;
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
static ME_ALWAYS_INLINE int fmi_set_x(MeDriver *d, const double *x) {
    int s = d->major == 2 ? (int)d->fn.SetX2(d->inst, x, d->nx) : (int)d->fn.SetX3(d->inst, x, d->nx);
    d->x_synced = x == d->x && s <= 1;
    return s;
}
static int fmi_get_x(MeDriver *d, double *x) {
    return d->major == 2 ? (int)d->fn.GetX2(d->inst, x, d->nx) : (int)d->fn.GetX3(d->inst, x, d->nx);
}
static ME_ALWAYS_INLINE int fmi_get_dx(MeDriver *d, double *dx) {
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

/* The FMU functions the driver calls, in the order of the table pneumo_me_create takes; the
 * last column: required (2: only with event indicators). */
typedef struct { const char *name2, *name3; int required; } FnName;
static const FnName FN_NAMES[] = {
    {"fmi2SetTime", "fmi3SetTime", 1},
    {"fmi2SetContinuousStates", "fmi3SetContinuousStates", 1},
    {"fmi2GetContinuousStates", "fmi3GetContinuousStates", 1},
    {"fmi2GetDerivatives", "fmi3GetContinuousStateDerivatives", 1},
    {"fmi2GetEventIndicators", "fmi3GetEventIndicators", 2},
    {"fmi2GetNominalsOfContinuousStates", "fmi3GetNominalsOfContinuousStates", 1},
    {"fmi2CompletedIntegratorStep", "fmi3CompletedIntegratorStep", 1},
    {"fmi2EnterEventMode", "fmi3EnterEventMode", 1},
    {"fmi2NewDiscreteStates", "fmi3UpdateDiscreteStates", 1},
    {"fmi2EnterContinuousTimeMode", "fmi3EnterContinuousTimeMode", 1},
    {"fmi2GetDirectionalDerivative", "fmi3GetDirectionalDerivative", 0},
    {"fmi2SetReal", "fmi3SetFloat64", 0},
    {"fmi2GetReal", "fmi3GetFloat64", 0},
};
#define N_FNS ((int)(sizeof FN_NAMES / sizeof FN_NAMES[0]))

const char *pneumo_me_function_name(int major, int i) {
    if (i < 0 || i >= N_FNS || (major != 2 && major != 3)) return NULL;
    return major == 2 ? FN_NAMES[i].name2 : FN_NAMES[i].name3;
}

/* Function pointer i of the table into *dst (a function pointer of any type): ISO C allows no
 * cast from an object pointer to a function pointer, so the address is copied bytewise (POSIX
 * guarantees that both have the same representation) and strict C99 compilers accept the file. */
static int take_fn(void *dst, const void *const *fns, int i, int major, int nz, char *err, size_t errlen) {
    const void *p = fns[i];
    int required = FN_NAMES[i].required == 1 || (FN_NAMES[i].required == 2 && nz > 0);
    if (!p && required) {
        if (err) snprintf(err, errlen, "the FMU's library does not export %s", pneumo_me_function_name(major, i));
        return 0;
    }
    memcpy(dst, &p, sizeof p);
    return 1;
}

/* the table's pointers into d->fn; 0 (message in err) when a required one is missing */
static int take_functions(MeDriver *d, const void *const *fns, char *err, size_t errlen) {
    FmiFuncs *f = &d->fn;
    int M = d->major, nz = d->nz, ok = 1;
    if (M == 2) {
        void *dst[N_FNS] = {&f->SetTime2, &f->SetX2, &f->GetX2, &f->GetDx2, &f->GetZ2, &f->GetNom2, &f->Completed2,
                            &f->EnterEvent2, &f->NewDiscrete2, &f->EnterCont2, &f->DirDer2, &f->SetReal2, &f->GetReal2};
        for (int i = 0; i < N_FNS && ok; ++i) ok = take_fn(dst[i], fns, i, M, nz, err, errlen);
    } else {
        void *dst[N_FNS] = {&f->SetTime3, &f->SetX3, &f->GetX3, &f->GetDx3, &f->GetZ3, &f->GetNom3, &f->Completed3,
                            &f->EnterEvent3, &f->Update3, &f->EnterCont3, &f->DirDer3, &f->SetF3, &f->GetF3};
        for (int i = 0; i < N_FNS && ok; ++i) ok = take_fn(dst[i], fns, i, M, nz, err, errlen);
    }
    return ok;
}

/* the work vectors, in one block */
static int allocate(MeDriver *d) {
    size_t n = (size_t)(d->nx > 0 ? d->nx : 1), m = (size_t)(d->nz > 0 ? d->nz : 1);
    size_t total = n * (14 + RB_MAX_STAGES) + 2 * n * n + 4 * m;
    double *b = (double *)calloc(total, sizeof(double)), *p = b;
    int i;
    d->piv = (int *)calloc(n, sizeof(int));
    d->x_vr = (unsigned *)calloc(n, sizeof(unsigned));
    d->dx_vr = (unsigned *)calloc(n, sizeof(unsigned));
    if (!b || !d->piv || !d->x_vr || !d->dx_vr) {
        free(b); free(d->piv); free(d->x_vr); free(d->dx_vr);
        return 0;
    }
    d->x = p; p += n; d->nom = p; p += n; d->x0 = p; p += n;
    d->f0 = p; p += n; d->ft = p; p += n; d->y = p; p += n;
    for (i = 0; i < RB_MAX_STAGES; ++i) { d->k[i] = p; p += n; }
    d->f = p; p += n; d->xn = p; p += n; d->xe = p; p += n; d->e = p; p += n;
    d->xhi = p; p += n; d->seed = p; p += n; d->lu_tmp = p; p += n;
    d->J = p; p += n * n; d->M = p; p += n * n;
    d->z = p; p += m; d->zn = p; p += m; d->zlo = p; p += m; d->zhi = p; p += m;
    return 1;
}

/* the step and factorisation of me_kernels.h for d's size: a fixed-size instance where there is
 * one (and d->fixed_kernels), else the generic one (the same arithmetic either way) */
static void choose_kernels(MeDriver *d) {
    int fixed = d->fixed_kernels && d->nx >= 1 && d->nx <= ME_FIXED_MAX_N;
    d->kstep = !fixed ? me_step_generic : d->m == &ME_W_METHOD ? ME_FIXED_W_STEPS[d->nx - 1]
                                                               : ME_FIXED_STEPS[d->nx - 1];
    d->kfactor = fixed ? ME_FIXED_FACTORS[d->nx - 1] : me_factor_generic;
    d->kfinite = fixed ? ME_FIXED_FINITE[d->nx - 1] : me_finite_generic;
}

MeDriver *pneumo_me_create(int major, const void *const *fns, void *instance, int nx, int nz, char *err,
                           size_t errlen) {
    MeDriver *d;
    int i;
    if (err && errlen) err[0] = 0;
    if (major != 2 && major != 3) {
        if (err) snprintf(err, errlen, "FMI major version %d: use 2 or 3", major);
        return NULL;
    }
    if (nx < 0 || nz < 0 || !fns || !instance) {
        if (err) snprintf(err, errlen, "bad arguments (nx = %d, nz = %d, functions %p, instance %p)", nx, nz,
                          (const void *)fns, instance);
        return NULL;
    }
    d = (MeDriver *)calloc(1, sizeof *d);
    if (!d) { if (err) snprintf(err, errlen, "out of memory"); return NULL; }
    d->major = major; d->nx = nx; d->nz = nz; d->inst = instance;
    if (!take_functions(d, fns, err, errlen)) { free(d); return NULL; }
    if (!allocate(d)) {
        free(d);
        if (err) snprintf(err, errlen, "out of memory");
        return NULL;
    }
    for (i = 0; i < nx; ++i) d->nom[i] = 1.0;
    d->rtol = 1e-8; d->atol = 1e-8; d->event_tol = 1e-12; d->h_max = INFINITY;
    d->max_steps = 100000; d->autonomous = 0; d->use_dd = 0; d->no_set_prior = 1;
    d->completed_step = 1;
    d->m = &RB_RODAS4;
    d->fixed_kernels = 1;
    choose_kernels(d);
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
    if (method < 0 || method >= N_METHODS)
        return fail(d, PNEUMO_ME_E_USAGE, PNEUMO_ME_ERROR,
                    "method %d: use 0 (RODAS4), 1 (ROS34PW2), 2 (ROS4 L-stable) or 3 (ROS3PW)", method);
    d->m = METHODS[method];
    choose_kernels(d);
    d->jac_reuse = max_age > 0 ? max_age : 0;
    d->jac_age = -1;
    d->lu_key = NAN;
    return PNEUMO_ME_OK;
}

int pneumo_me_set_completed_step(MeDriver *d, int on) {
    d->completed_step = on != 0;
    return PNEUMO_ME_OK;
}

int pneumo_me_set_fixed_kernels(MeDriver *d, int on) {
    d->fixed_kernels = on != 0;
    choose_kernels(d);
    return d->kstep != me_step_generic;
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

#define finite_vec rb_finite

/* f(t, x) -> out. Returns 0 ok, 1 "reject the step" (Discard or non-finite), or an error code
 * (>= PNEUMO_ME_ERROR, message set). */
static int eval_f(MeDriver *d, double t, const double *x, double *out) {
    int s;
    /* An autonomous FMU (declared: no derivative depends on time) is left at the time it holds for
     * the stages of a step, which gives the same derivatives without a SetTime per stage; the
     * FMU's time is set where it is seen: at the ends of steps, events and calls. */
    if (t != d->t_fmu && !d->autonomous) {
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
    if (!d->kfinite(out, d->nx)) {
        fail(d, PNEUMO_ME_E_NONFINITE, PNEUMO_ME_ERROR,
             "non-finite derivatives at t = %.17g s", t);
        return 1;
    }
    return 0;
}

/* J = df/dx at the FMU's point by fmiGetDirectionalDerivative, one call per column. Returns 0,
 * 1 (Discard, non-finite) or an error code. */
static int jacobian_directional(MeDriver *d, double t0) {
    int nx = d->nx, j, s;
    double *J = d->J;
    for (j = 0; j < nx; ++j) d->seed[j] = 0.0;
    for (j = 0; j < nx; ++j) {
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
    return 0;
}

/* J = df/dx at (t0, x0) by forward differences from f0, increments sqrt(eps) * max(|x_j|, nom_j). */
static int jacobian_differences(MeDriver *d, double t0, const double *x0) {
    int nx = d->nx, i, j, r;
    double *xp = d->y;
    memcpy(xp, x0, (size_t)nx * sizeof(double));
    for (j = 0; j < nx; ++j) {
        double xj = x0[j];
        double del = 1.4901161193847656e-08 * max_abs(xj, d->nom[j]);
        double *cj = d->J + (size_t)j * nx;
        if (xj < 0) del = -del;
        xp[j] = xj + del;
        del = xp[j] - xj;   /* exactly representable increment */
        r = eval_f(d, t0, xp, cj);
        xp[j] = xj;
        if (r) return r;
        for (i = 0; i < nx; ++i) cj[i] = (cj[i] - d->f0[i]) / del;
    }
    return 0;
}

/* ft = df/dt at (t0, x0) by a forward difference from f0; 0 for an autonomous FMU. */
static int time_derivative(MeDriver *d, double t0, const double *x0) {
    double dt = 1.4901161193847656e-08 * max_abs(t0, 1.0), t1 = t0 + dt;
    int i, r;
    if (d->autonomous) {
        for (i = 0; i < d->nx; ++i) d->ft[i] = 0.0;
        return 0;
    }
    dt = t1 - t0;
    if ((r = eval_f(d, t1, x0, d->ft))) return r;
    for (i = 0; i < d->nx; ++i) d->ft[i] = (d->ft[i] - d->f0[i]) / dt;
    return 0;
}

/* f0 = f(t0, x0), and with need_jac J = df/dx and ft = df/dt at (t0, x0). The FMU is left at
 * (t0, x0) with the derivatives evaluated there (except after the f_t difference). */
static int prepare_step(MeDriver *d, double t0, const double *x0, int need_jac) {
    int r = eval_f(d, t0, x0, d->f0);
    if (r || !need_jac) return r;
    d->jac_age = 0;
    d->lu_key = NAN;
    d->st[S_JAC]++;
    r = d->use_dd ? jacobian_directional(d, t0) : jacobian_differences(d, t0, x0);
    return r ? r : time_derivative(d, t0, x0);
}

/* M = I/(h gamma) - J, LU-factorised in place (M, piv). M depends on h and gamma only through
 * hg = h * gamma, so a step with the same Jacobian and step size (the usual case: one step per
 * communication interval of constant length) reuses the factorisation. "The same" is to 1e-8
 * relative for a W-method, since t + H - t varies by ulps of t from call to call: the matrix of
 * a step of h' is I/(h gamma) - A with A = J + (1/(h gamma) - 1/(h' gamma)) I, which a W-method
 * allows for any A (its order does not depend on A = J), and the shift is far below the size of
 * J; a Rosenbrock method needs the exact matrix.
 * Returns 1 if M is singular. */
static int factor_matrix(MeDriver *d, double hg) {
    if (hg == d->lu_key || (d->m->w_method && fabs(hg - d->lu_key) <= 1e-8 * hg))
        return 0;   /* false for lu_key = NAN */
    d->lu_key = NAN;
    if (d->kfactor(d->nx, d->J, 1.0 / hg, d->M, d->piv)) return 1;
    d->lu_key = hg;
    return 0;
}

/* the core's callback f(t, x): 0, 1 reject, or an error code */
static int stage_rhs(void *ctx, double t, const double *x, double *out) { return eval_f((MeDriver *)ctx, t, x, out); }

/* One step of the method of size h from (t0, x0) using f0, J, ft of prepare_step(). On success
 * xn holds the solution and *err the scaled RMS error estimate. Returns 0, 1 (reject: singular
 * matrix, Discard, non-finite), or an error code. */
static int method_step(MeDriver *d, double t0, const double *x0, double h, double *xn, double *err) {
    MeStepArgs a;
    int i;
    if (factor_matrix(d, h * d->m->gamma)) return 1;
    a.m = d->m; a.n = d->nx;
    a.ctx = d; a.f = stage_rhs;
    a.M = d->M; a.piv = d->piv;
    a.f0 = d->f0; a.ft = d->autonomous ? NULL : d->ft;
    a.nom = d->nom; a.rtol = d->rtol; a.atol = d->atol;
    a.lu_tmp = d->lu_tmp;
    for (i = 0; i < RB_MAX_STAGES; ++i) a.w.k[i] = d->k[i];
    a.w.y = d->y;
    a.w.f = d->f;
    a.e = d->e;
    return d->kstep(&a, t0, x0, h, xn, err);
}

/* ------------------------------------------------------------------------------------------ */
/* events */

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

/* after an accepted step to (t1, x1): FMU at (t1, x1); indicators into zn */
static int after_step(MeDriver *d, double t1, const double *x1) {
    CHECK(fmi_set_time(d, t1), "SetTime", t1);
    CHECK(fmi_set_x(d, x1), nm_set_x(d), t1);
    CHECK(fmi_get_z(d, d->zn), "GetEventIndicators", t1);
    return 0;
}

/* State event in (t0, t1]: x0 at t0 (indicators d->z), x1 = d->xn at t1 (indicators d->zn).
 * The core's Illinois regula falsi (rb_root_trial) on re-taken steps; on return d->xhi, d->zhi hold
 * the point just past the first crossing and *t_ev its time. */
static int locate_event(MeDriver *d, double t0, const double *x0, double t1, double *t_ev) {
    int nx = d->nx, nz = d->nz, it, sideprev = -1, r;
    double tlo = t0, thi = t1, alpha = 1.0, err;
    double ttol = d->event_tol * max_abs(t1, 1.0);
    memcpy(d->zlo, d->z, (size_t)nz * sizeof(double));
    memcpy(d->zhi, d->zn, (size_t)nz * sizeof(double));
    memcpy(d->xhi, d->xn, (size_t)nx * sizeof(double));
    for (it = 0; it < MAX_ROOT_ITER && thi - tlo > ttol; ++it) {
        double tm = rb_root_trial(nz, d->zlo, d->zhi, tlo, thi, alpha, ttol);
        int side;
        if (isnan(tm)) break;
        d->st[S_ROOT]++;
        r = method_step(d, t0, x0, tm - t0, d->xe, &err);
        if (r == 1) return fail(d, PNEUMO_ME_E_NONFINITE, PNEUMO_ME_ERROR,
                                "cannot evaluate the FMU while locating a state event at t = %.17g s", tm);
        if (r) return r;
        CHECK(fmi_set_time(d, tm), "SetTime", tm);
        CHECK(fmi_set_x(d, d->xe), nm_set_x(d), tm);
        CHECK(fmi_get_z(d, d->zn), "GetEventIndicators", tm);
        if (rb_any_crossing(nz, d->zlo, d->zn)) {
            thi = tm;
            memcpy(d->zhi, d->zn, (size_t)nz * sizeof(double));
            memcpy(d->xhi, d->xe, (size_t)nx * sizeof(double));
            side = 1;
        } else {
            tlo = tm;
            memcpy(d->zlo, d->zn, (size_t)nz * sizeof(double));
            side = 2;
        }
        alpha = rb_root_weight(alpha, side, &sideprev);
    }
    *t_ev = thi;
    return 0;
}

static int take_step_events(MeDriver *d, double t1, int *had_event) {
    int ev = 0, term = 0, s;
    *had_event = 0;
    if (!d->completed_step) return 0;   /* the FMU declares that it needs no call: no step events */
    s = fmi_completed(d, &ev, &term);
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

/* What one pneumo_me_step call carries from internal step to internal step. */
typedef struct {
    double t, H;          /* the call's start and length */
    double h;             /* proposed internal step size */
    long steps;           /* internal steps and attempts counted against max_steps */
    RbControl ctl;
} MeCall;

static int usage_check(MeDriver *d, double t, double H) {
    if (!d->c.started)
        return fail(d, PNEUMO_ME_E_USAGE, PNEUMO_ME_ERROR, "step() called before start()");
    if (d->c.terminated)
        return fail(d, PNEUMO_ME_E_USAGE, PNEUMO_ME_TERMINATE,
                    "the FMU requested termination at t = %.17g s; no further steps", d->c.t);
    if (!(H >= 0) || !isfinite(t) || !isfinite(H))
        return fail(d, PNEUMO_ME_E_USAGE, PNEUMO_ME_ERROR, "bad step: t = %g, h = %g", t, H);
    return 0;
}

/* The start of a call: the inputs may have changed since the last call, so the FMU is set to
 * (t, x) and a changed domain of an indicator is a state event at t. */
static int begin_call(MeDriver *d, double t) {
    d->err_kind = 0;
    d->c.t = t;
    if (t != d->t_fmu) CHECK(fmi_set_time(d, t), "SetTime", t);
    if (!d->x_synced) CHECK(fmi_set_x(d, d->x), nm_set_x(d), t);
    if (d->nz) {
        CHECK(fmi_get_z(d, d->zn), "GetEventIndicators", t);
        if (rb_any_crossing(d->nz, d->z, d->zn)) {
            d->st[S_SEV]++;
            return handle_event(d, t);
        }
    }
    return 0;
}

/* From (tc, x) to tnew, closer than the time tolerance, by one explicit Euler step, so that the
 * FMU sees the exact time (a time event, the end of the call); the indicators are read there when
 * no event follows. */
static int bridge(MeDriver *d, double tc, double tnew, int read_indicators) {
    double dt = tnew - tc;
    int r, i;
    if ((r = eval_f(d, tc, d->x, d->f))) return r == 1 ? PNEUMO_ME_ERROR : r;
    d->x_synced = 0;
    for (i = 0; i < d->nx; ++i) d->x[i] += dt * d->f[i];
    d->c.t = tnew;
    CHECK(fmi_set_time(d, tnew), "SetTime", tnew);
    CHECK(fmi_set_x(d, d->x), nm_set_x(d), tnew);
    if (read_indicators && d->nz) CHECK(fmi_get_z(d, d->z), "GetEventIndicators", tnew);
    return 0;
}

/* The time event due at tc (up to the time tolerance): bridged to its exact time, handled. */
static int time_event(MeDriver *d, double tc) {
    int r;
    if (d->c.t_next > tc) {
        if ((r = bridge(d, tc, d->c.t_next, 0))) return r;
        tc = d->c.t;
    }
    d->st[S_TEV]++;
    return handle_event(d, tc);
}

/* f, J (when due: rb_need_jacobian), f_t at the start (tc, x) of an internal step, x saved in x0;
 * an old Jacobian that cannot be kept is renewed. */
static int start_point(MeDriver *d, double tc) {
    int need = rb_need_jacobian(d->jac_age, d->jac_reuse);
    int r = prepare_step(d, tc, d->x, need);
    if (r == 1 && !need) { d->jac_age = -1; r = prepare_step(d, tc, d->x, 1); }
    if (r > 1) return r;
    if (r == 1)
        return fail(d, PNEUMO_ME_E_NONFINITE, PNEUMO_ME_ERROR,
                    "the FMU cannot evaluate its derivatives (non-finite or Discard) at t = %.17g s", tc);
    memcpy(d->x0, d->x, (size_t)d->nx * sizeof(double));
    return 0;
}

/* one more attempt counted against max_steps */
static int count_attempt(MeDriver *d, MeCall *c) {
    if (++c->steps > d->max_steps)
        return fail(d, PNEUMO_ME_E_MAXSTEPS, PNEUMO_ME_ERROR,
                    "more than %ld internal steps in one step from t = %.17g s", d->max_steps, c->t);
    return 0;
}

/* Attempts from (tc, x0) towards tstop with the step-size control of the core until one is
 * accepted: its size in *hs, whether it reached tstop in *clipped, the solution in xn. */
static int attempt_steps(MeDriver *d, MeCall *c, double tc, double tstop, double *hs, int *clipped) {
    double rest = tstop - tc, err;
    int r;
    while (1) {
        *hs = rb_trial_step(c->h, rest, clipped);
        if (*hs < 1e-14 * max_abs(tc, 1.0) || *hs < 1e-300)
            return fail(d, PNEUMO_ME_E_STEPSIZE, PNEUMO_ME_ERROR,
                        "step size underflow (h = %.3g s) at t = %.17g s%s%s", *hs, tc,
                        d->err_kind == PNEUMO_ME_E_NONFINITE ? ": " : "",
                        d->err_kind == PNEUMO_ME_E_NONFINITE ? "non-finite derivatives" : "");
        r = method_step(d, tc, d->x0, *hs, d->xn, &err);
        if (r > 1) return r;
        if (r == 1) {                       /* not evaluable or singular: shrink hard */
            d->st[S_REJ]++;
            c->h = rb_failed(&c->ctl, *hs);
            if ((r = count_attempt(d, c))) return r;
            continue;
        }
        if (err <= 1.0) break;
        d->st[S_REJ]++;
        if (rb_renew_after_reject(d->jac_age)) {   /* rejected with an old Jacobian: a fresh one, same h */
            c->ctl.last_failed = 1;
            r = prepare_step(d, tc, d->x0, 1);
            if (r > 1) return r;
            if (r == 1) return fail(d, PNEUMO_ME_E_NONFINITE, PNEUMO_ME_ERROR,
                                    "the FMU cannot evaluate its derivatives at t = %.17g s", tc);
            continue;
        }
        c->h = rb_rejected(&c->ctl, d->m, *hs, err);
        if ((r = count_attempt(d, c))) return r;
    }
    d->st[S_ACC]++;
    d->jac_age++;
    c->h = rb_accepted(&c->ctl, d->m, c->h, *hs, *clipped, err);
    return 0;
}

/* After the accepted step (tc, x0) -> (t1, xn): a state event in between is located and handled,
 * else the step is taken and the FMU told (step events). An event re-estimates the step size. */
static int finish_step(MeDriver *d, MeCall *c, double tc, double t1) {
    int r, ev;
    if ((r = after_step(d, t1, d->xn))) return r;
    if (d->nz && rb_any_crossing(d->nz, d->z, d->zn)) {
        double tev = t1;
        d->st[S_SEV]++;
        if ((r = locate_event(d, tc, d->x0, t1, &tev))) return r;
        d->x_synced = 0;
        memcpy(d->x, d->xhi, (size_t)d->nx * sizeof(double));
        d->c.t = tev;
        CHECK(fmi_set_time(d, tev), "SetTime", tev);
        CHECK(fmi_set_x(d, d->x), nm_set_x(d), tev);
        if ((r = take_step_events(d, tev, &ev))) return r;
        if (!ev && (r = handle_event(d, tev))) return r;
        c->h = d->c.h;
        return 0;
    }
    memcpy(d->x, d->xn, (size_t)d->nx * sizeof(double));
    d->x_synced = 1;   /* after_step set the FMU to these states */
    memcpy(d->z, d->zn, (size_t)d->nz * sizeof(double));
    d->c.t = t1;
    if ((r = take_step_events(d, t1, &ev))) return r;
    if (ev) c->h = d->c.h;
    return 0;   /* a time event at t1 is handled by the caller's next round */
}

/* One internal step from (tc, x) towards tstop (the end of the call or the next time event). */
static int internal_step(MeDriver *d, MeCall *c, double tc, double tstop) {
    double hs;
    int r, clipped;
    if (++c->steps > d->max_steps)
        return fail(d, PNEUMO_ME_E_MAXSTEPS, PNEUMO_ME_ERROR,
                    "more than %ld internal steps in one step of %g s from t = %.17g s (now t = %.17g s)",
                    d->max_steps, c->H, c->t, tc);
    if ((r = start_point(d, tc))) return r;
    if (!(c->h > 0)) c->h = rb_initial_step(d->nx, d->x0, d->f0, d->rtol, d->atol, d->nom, tstop - tc, d->h_max);
    if (c->h > d->h_max) c->h = d->h_max;
    if ((r = attempt_steps(d, c, tc, tstop, &hs, &clipped))) return r;
    return finish_step(d, c, tc, clipped ? tstop : tc + hs);
}

int pneumo_me_step(void *driver, double t, double H, int unused) {
    MeDriver *d = (MeDriver *)driver;
    MeCall c;
    double tend = t + H;
    int r;
    (void)unused;
    d->st[S_CALLS]++;
    if ((r = usage_check(d, t, H)) || (r = begin_call(d, t))) return r;
    c.t = t; c.H = H; c.h = d->c.h; c.steps = 0;
    c.ctl.last_failed = 0; c.ctl.keep_after_clip = 1;
    while (1) {
        double tc = d->c.t, ttol = 1e-13 * max_abs(tc, 1.0), tstop = tend;
        if (d->c.next_defined && d->c.t_next <= tc + ttol) {   /* a time event now */
            if ((r = time_event(d, tc))) return r;
            c.h = d->c.h;
            continue;
        }
        if (tc >= tend) break;
        if (d->c.next_defined && d->c.t_next < tend) tstop = d->c.t_next;
        if (tstop - tc <= ttol) r = bridge(d, tc, tstop, 1);   /* the stop reached up to rounding */
        else r = internal_step(d, &c, tc, tstop);
        if (r) return r;
    }
    d->c.h = c.h;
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
/* fmi2SetReal / fmi3SetFloat64 and the Get counterparts of n values (-1: not exported) */
static int fmi_set_values(MeDriver *d, const unsigned *vr, size_t n, const double *v) {
    if (d->major == 2) return d->fn.SetReal2 ? (int)d->fn.SetReal2(d->inst, vr, n, v) : -1;
    return d->fn.SetF3 ? (int)d->fn.SetF3(d->inst, vr, n, v, n) : -1;
}
static int fmi_get_values(MeDriver *d, const unsigned *vr, size_t n, double *v) {
    if (d->major == 2) return d->fn.GetReal2 ? (int)d->fn.GetReal2(d->inst, vr, n, v) : -1;
    return d->fn.GetF3 ? (int)d->fn.GetF3(d->inst, vr, n, v, n) : -1;
}

int pneumo_me_run(MeDriver *d, const unsigned *u_vr, size_t nu, const double *u, const unsigned *y_vr, size_t ny,
                  double *y, double t0, double h, long n, long *k_done) {
    const char *set_name = d->major == 2 ? "SetReal" : "SetFloat64", *get_name = d->major == 2 ? "GetReal" : "GetFloat64";
    long k;
    int s;
    *k_done = 0;
    for (k = 0; k < n; ++k) {
        double t = t0 + (double)k * h;
        if (nu && (s = fmi_set_values(d, u_vr, nu, u + (size_t)k * nu)) != 0 && s != 1) {
            if (s < 0) return fail(d, PNEUMO_ME_E_USAGE, PNEUMO_ME_ERROR, "the FMU's library does not export fmi%d%s",
                                   d->major, set_name);
            return fmi_fail(d, set_name, s, t);
        }
        if ((s = pneumo_me_step(d, t, h, 0))) return s;
        if (ny && (s = fmi_get_values(d, y_vr, ny, y + (size_t)k * ny)) != 0 && s != 1) {
            if (s < 0) return fail(d, PNEUMO_ME_E_USAGE, PNEUMO_ME_ERROR, "the FMU's library does not export fmi%d%s",
                                   d->major, get_name);
            return fmi_fail(d, get_name, s, t + h);
        }
        *k_done = k + 1;
    }
    return PNEUMO_ME_OK;
}
