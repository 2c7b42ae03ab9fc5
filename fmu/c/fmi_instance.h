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

/* Same numbers as fmi2Status and fmi3Status (OK, Warning, Discard, Error, Fatal). */
typedef enum { FI_OK = 0, FI_WARNING = 1, FI_DISCARD = 2, FI_ERROR = 3, FI_FATAL = 4 } FiStatus;

/* FI_STEP: Co-Simulation step mode; FI_EVENT, FI_CONT: Model Exchange event and continuous-time mode */
typedef enum { FI_INSTANTIATED, FI_INIT, FI_STEP, FI_EVENT, FI_CONT, FI_TERMINATED, FI_ERROR_STATE } FiMode;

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
    int me;                      /* instantiated for Model Exchange */
    char error[480];             /* in FI_ERROR_STATE: what failed */
} FmiInstance;

/* Checks the instantiation token (GUID); NULL (with a logged message) on a mismatch. Only errors
 * are logged, always: there are no debug messages, hence no loggingOn flag. */
FmiInstance *fi_instantiate(const char *func, const char *name, const char *token, int me, FiLogFn log,
                           fi_any_fn logger, void *env);
/* 1 when this build has the interface: Model Exchange (me = 1) or Co-Simulation (me = 0) */
int fi_has_interface(int me);
void fi_free(FmiInstance *in);
FiStatus fi_fail(FmiInstance *in, const char *func, const char *fmt, ...);
FiStatus fi_setup(FmiInstance *in, const char *func, int tol_defined, double tol, double t0);
FiStatus fi_enter_init(FmiInstance *in, const char *func);
FiStatus fi_exit_init(FmiInstance *in, const char *func);
FiStatus fi_terminate(FmiInstance *in, const char *func);
FiStatus fi_reset(FmiInstance *in, const char *func);
FiStatus fi_get(FmiInstance *in, const char *func, const unsigned vr[], size_t n, double value[]);
FiStatus fi_set(FmiInstance *in, const char *func, const unsigned vr[], size_t n, const double value[]);
FiStatus fi_no_type(FmiInstance *in, const char *func, size_t n);
FiStatus fi_do_step(FmiInstance *in, const char *func, double t, double h);
FiStatus fi_get_state(FmiInstance *in, const char *func, void **state);
FiStatus fi_set_state(FmiInstance *in, const char *func, const void *state);
FiStatus fi_free_state(void **state);
FiStatus fi_state_size(size_t *size);
FiStatus fi_serialize(FmiInstance *in, const char *func, const void *state, unsigned char *bytes, size_t size);
FiStatus fi_deserialize(FmiInstance *in, const char *func, const unsigned char *bytes, size_t size, void **state);
FiStatus fi_not_provided(FmiInstance *in, const char *func, const char *why);

/* Model Exchange (FMI 3.0 sec. 3). */
FiStatus fi_enter_event(FmiInstance *in, const char *func);
FiStatus fi_enter_cont(FmiInstance *in, const char *func);
FiStatus fi_update_discrete(FmiInstance *in, const char *func);
FiStatus fi_completed_step(FmiInstance *in, const char *func);
FiStatus fi_set_time(FmiInstance *in, const char *func, double t);
FiStatus fi_set_states(FmiInstance *in, const char *func, const double x[], size_t n);
FiStatus fi_get_states(FmiInstance *in, const char *func, double x[], size_t n);
FiStatus fi_get_derivatives(FmiInstance *in, const char *func, double dx[], size_t n);
FiStatus fi_get_nominals(FmiInstance *in, const char *func, double nom[], size_t n);
FiStatus fi_get_event_indicators(FmiInstance *in, const char *func, size_t n);
/* sens = J seed (adjoint = 0) or sens = J^T seed (adjoint = 1), J = d unknowns / d knowns */
FiStatus fi_partials(FmiInstance *in, const char *func, int adjoint, const unsigned unknowns[], size_t nu,
                     const unsigned knowns[], size_t nk, const double seed[], size_t ns, double sens[], size_t nsens);

#endif
