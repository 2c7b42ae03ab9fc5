/*
 * fmi_instance.h -- the Co-Simulation instance and its state machine, shared by the FMI 2.0 and
 * FMI 3.0 shims (fmi2_functions.c, fmi3_functions.c), after the layout of the Modelica Association's Reference
 * FMUs: the shims only translate arguments and status codes; everything that decides (modes,
 * checks, error messages, the error state, FMU state) lives here, the model in plant_core.c (the
 * plant FMUs), controller_model.c (the controller FMU) or a test FMU's model file (tests/fmus).
 */
#ifndef PNEUMO_FMI_INSTANCE_H
#define PNEUMO_FMI_INSTANCE_H

#include <stddef.h>

/* The model file the instance drives (FiCore, FiWork, the core_* functions, the FI_* settings):
 * fmi_model.h, the plant's (this folder's) or, in the controller FMU's sources, the controller's
 * (controller_fmi_model.h, shipped under that name). */
#include "fmi_model.h"

/* FI_BOTH_INTERFACES 1 in a model file: one binary is Co-Simulation and Model Exchange, chosen per
 * instance at instantiation (the test FMUs of tests/c_fmus.py); otherwise FI_INTERFACE_ME says which. */
#ifndef FI_BOTH_INTERFACES
#define FI_BOTH_INTERFACES 0
#endif
/* FI_DISCRETE_INPUT(vr) nonzero in a model file: vr is a discrete input, which FMI does not let an
 * importer set in continuous-time mode (FMI 2.0 sec. 3.2.3, FMI 3.0 sec. 3.2.2) */
#ifndef FI_DISCRETE_INPUT
#define FI_DISCRETE_INPUT(vr) ((void)(vr), 0)
#endif
/* FI_APPROX(vr) nonzero: vr has initial="approx", an iteration start that FMI lets an importer set
 * only before EnterInitializationMode (FMI 2.0 sec. 3.2.3, FMI 3.0 sec. 2.4.7.5) */
#ifndef FI_APPROX
#define FI_APPROX(vr) ((void)(vr), 0)
#endif

/* The settings below serve the test FMUs of tests/c_fmus.py (tests/fmus/<model>_fmi_model.h); a model
 * file that leaves them undefined (the plant, the controller) gets defaults that change nothing for it:
 * scalar Float64 variables, a fixed number of states, no events, no configuration mode. */
/* FI_NSTATES(core): the number of continuous states when it depends on a structural parameter */
#ifndef FI_NSTATES
#define FI_NSTATES(core) ((void)(core), (size_t)FI_NX)
#endif
/* FI_NZ > 0: that many event indicators, core_event_indicators(core, work, z) */
#ifndef FI_NZ
#define FI_NZ 0
#endif
/* FI_EVENTS 1: discrete-state updates in event mode, core_update_discrete(core, work, FiEvents *) */
#ifndef FI_EVENTS
#define FI_EVENTS 0
#endif
/* FI_STRUCTURAL(vr) defined: vr is a structural parameter, set in configuration mode only (FMI 3.0
 * sec. 2.3.3), the only kind settable there; FI_SIZE(core, vr) the number of values of vr (arrays,
 * row-major, sized by the structural parameters), set through FI_SET_VALUES(core, vr, v, msg, n) */
#ifdef FI_STRUCTURAL
#define FI_CONFIGURABLE 1
#else
#define FI_CONFIGURABLE 0
#define FI_STRUCTURAL(vr) ((void)(vr), 0)
#endif
#ifndef FI_SIZE
#define FI_SIZE(core, vr) ((void)(core), (void)(vr), (size_t)1)
#define FI_SCALAR_VRS 1           /* every value reference has one value */
#else
#define FI_SCALAR_VRS 0
#endif
#ifndef FI_SET_VALUES             /* a scalar model's (its own: the plant's inlined input) */
#define FI_SET_VALUES(core, vr, v, msg, n) core_set((core), (vr), *(v), (msg), (n))
#endif
/* FI_TYPE(vr): the FMI 3 type of vr (FI_FLOAT64, ...; -1 for none) in an FMI 3 model with other types
 * than Float64 (FI_TYPED 1), whose values pass through the model as doubles, FI_MAX_VALUES a call */
#ifndef FI_TYPED
#define FI_TYPED 0
#define FI_TYPE(vr) ((void)(vr), FI_FLOAT64)
#endif
/* FI_GET_SCALARS(core, work, vr, nvr, value, bad) defined: the model's own Get of nvr scalar Float64
 * values in one call (a model without FI_TYPED and FI_SIZE), which returns CORE_OK or the code of
 * core_get for vr[*bad]; fi_get then calls it once per GetReal instead of core_get per value
 * reference (the plant: its outputs kept from the last evaluation served without a call each) */
#if defined(FI_GET_SCALARS) && (FI_TYPED || !FI_SCALAR_VRS)
#error "FI_GET_SCALARS is for a model of scalar Float64 variables only (no FI_TYPED, no FI_SIZE)"
#endif
/* FI_STEP_STATUS(rc): the status of a failed step (FI_FATAL for a model that cannot go on);
 * FI_STEP_MESSAGE(work, rc): why it failed */
#ifndef FI_STEP_STATUS
#define FI_STEP_STATUS(rc) ((void)(rc), FI_ERROR)
#endif
#ifndef FI_STEP_MESSAGE
#define FI_STEP_MESSAGE(work, rc) ((void)(work), FI_STEP_ERROR_TEXT(rc))
#endif
/* FI_ON_CALL(instance): called first by every FMI function that takes an instance */
#ifndef FI_ON_CALL
#define FI_ON_CALL(c) ((void)(c))
#endif
/* 0: Terminate is refused after a failed step, as FMI says (FMI 3.0 sec. 2.2.4); 1: accepted, as
 * masters call it on the way out whatever happened before */
#ifndef FI_TERMINATE_AFTER_ERROR
#define FI_TERMINATE_AFTER_ERROR 1
#endif
/* FI_CORE_REPLACED(core, work): called after the core was replaced as a whole (SetFMUState, Reset),
 * for a model whose work keeps values derived from the core */
#ifndef FI_CORE_REPLACED
#define FI_CORE_REPLACED(core, work) ((void)(core), (void)(work))
#endif
#ifndef FI_SERIALIZE              /* 0: no serialised FMU states (canSerializeFMUstate=false) */
#define FI_SERIALIZE 1
#endif
#ifndef FI_PARTIALS               /* 0: no directional derivatives (providesDirectionalDerivative=false) */
#define FI_PARTIALS 1
#endif

typedef enum { FI_FLOAT64, FI_FLOAT32, FI_INT32, FI_UINT64, FI_BOOLEAN } FiType;

/* what an event-mode update found (FMI 3.0 fmi3UpdateDiscreteStates, FMI 2.0 fmi2EventInfo); note:
 * a message the FMU logs (status OK, category logEvents) when logging is on */
typedef struct {
    int values_changed, terminate, next_defined;
    double next_time;
    char note[160];
} FiEvents;
#if FI_NZ > 0
int core_event_indicators(FiCore *c, FiWork *w, double z[]);
#endif
#if FI_EVENTS
void core_update_discrete(FiCore *c, FiWork *w, FiEvents *ev);
#endif

/* Same numbers as fmi2Status and fmi3Status (OK, Warning, Discard, Error, Fatal). */
typedef enum { FI_OK = 0, FI_WARNING = 1, FI_DISCARD = 2, FI_ERROR = 3, FI_FATAL = 4 } FiStatus;

/* FI_STEP: Co-Simulation step mode; FI_EVENT, FI_CONT: Model Exchange event and continuous-time mode */
/* FI_CONFIG: configuration mode (before initialisation) or reconfiguration (from event or step mode) */
typedef enum { FI_INSTANTIATED, FI_CONFIG, FI_INIT, FI_STEP, FI_EVENT, FI_CONT, FI_TERMINATED, FI_ERROR_STATE } FiMode;

/* A function pointer of no particular type: the shim keeps its FMI logger here (ISO C allows
 * casts between function pointer types, not to void *). */
typedef void (*fi_any_fn)(void);

struct FmiInstance;
/* The shim's logger: forwards one finished message to its FMI callback. */
typedef void (*FiLogFn)(const struct FmiInstance *in, FiStatus status, const char *category,
                        const char *message);

typedef struct FmiInstance {
    FiCore core;                 /* the FMU state (copied by Get/SetFMUState) */
    FiWork work;                 /* scratch */
    FiLogFn log;
    fi_any_fn logger;            /* the FMI callback, for the shim's FiLogFn */
    void *env;                   /* componentEnvironment / instanceEnvironment */
    char name[128];
    FiMode mode;
    FiMode config_from;          /* the mode configuration mode returns to */
    int logging_on;              /* loggingOn / SetDebugLogging: log the FiEvents notes */
    int me;                      /* instantiated for Model Exchange */
    char error[480];             /* in FI_ERROR_STATE: what failed */
} FmiInstance;

/* Checks the instantiation token (GUID); NULL (with a logged message) on a mismatch. Errors are
 * logged always; logging_on (loggingOn) adds a model's event notes (FiEvents). */
FmiInstance *fi_instantiate(const char *func, const char *name, const char *token, int me, int logging_on,
                           FiLogFn log, fi_any_fn logger, void *env);
/* 1 when this build has the interface: Model Exchange (me = 1) or Co-Simulation (me = 0) */
int fi_has_interface(int me);
void fi_free(FmiInstance *in);
FiStatus fi_fail(FmiInstance *in, const char *func, const char *fmt, ...);
FiStatus fi_setup(FmiInstance *in, const char *func, int tol_defined, double tol, double t0);
FiStatus fi_enter_init(FmiInstance *in, const char *func);
FiStatus fi_exit_init(FmiInstance *in, const char *func);
FiStatus fi_terminate(FmiInstance *in, const char *func);
FiStatus fi_reset(FmiInstance *in, const char *func);
/* nvr value references of the type, nv values (FI_SIZE of each value reference) */
FiStatus fi_get(FmiInstance *in, const char *func, FiType type, const unsigned vr[], size_t nvr, double value[],
                size_t nv);
FiStatus fi_set(FmiInstance *in, const char *func, FiType type, const unsigned vr[], size_t nvr,
                const double value[], size_t nv);
FiStatus fi_no_type(FmiInstance *in, const char *func, size_t n);
FiStatus fi_do_step(FmiInstance *in, const char *func, double t, double h);
FiStatus fi_get_state(FmiInstance *in, const char *func, void **state);
FiStatus fi_set_state(FmiInstance *in, const char *func, const void *state);
FiStatus fi_free_state(void **state);
FiStatus fi_state_size(size_t *size);
FiStatus fi_serialize(FmiInstance *in, const char *func, const void *state, unsigned char *bytes, size_t size);
FiStatus fi_deserialize(FmiInstance *in, const char *func, const unsigned char *bytes, size_t size, void **state);
FiStatus fi_not_provided(FmiInstance *in, const char *func, const char *why);
FiStatus fi_enter_config(FmiInstance *in, const char *func);
FiStatus fi_exit_config(FmiInstance *in, const char *func);

/* Model Exchange (FMI 3.0 sec. 3). */
FiStatus fi_enter_event(FmiInstance *in, const char *func);
FiStatus fi_enter_cont(FmiInstance *in, const char *func);
FiStatus fi_update_discrete(FmiInstance *in, const char *func, FiEvents *ev);
FiStatus fi_completed_step(FmiInstance *in, const char *func);
FiStatus fi_set_time(FmiInstance *in, const char *func, double t);
FiStatus fi_set_states(FmiInstance *in, const char *func, const double x[], size_t n);
FiStatus fi_get_states(FmiInstance *in, const char *func, double x[], size_t n);
FiStatus fi_get_derivatives(FmiInstance *in, const char *func, double dx[], size_t n);
FiStatus fi_get_nominals(FmiInstance *in, const char *func, double nom[], size_t n);
FiStatus fi_get_event_indicators(FmiInstance *in, const char *func, double z[], size_t n);
/* sens = J seed (adjoint = 0) or sens = J^T seed (adjoint = 1), J = d unknowns / d knowns */
FiStatus fi_partials(FmiInstance *in, const char *func, int adjoint, const unsigned unknowns[], size_t nu,
                     const unsigned knowns[], size_t nk, const double seed[], size_t ns, double sens[], size_t nsens);

#endif
