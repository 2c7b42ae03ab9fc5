/*
 * cs_instance.h -- the Co-Simulation instance and its state machine, shared by the FMI 2.0 and
 * FMI 3.0 shims (fmi2_cs.c, fmi3_cs.c), after the layout of the Modelica Association's Reference
 * FMUs: the shims only translate arguments and status codes; everything that decides (modes,
 * checks, error messages, the error state, FMU state) lives here, the model in plant_core.c.
 */
#ifndef PNEUMO_CS_INSTANCE_H
#define PNEUMO_CS_INSTANCE_H

#include <stddef.h>

#include "plant_core.h"

/* Same numbers as fmi2Status and fmi3Status (OK, Warning, Discard, Error, Fatal). */
typedef enum { CS_OK = 0, CS_WARNING = 1, CS_DISCARD = 2, CS_ERROR = 3, CS_FATAL = 4 } CsStatus;

typedef enum { CS_INSTANTIATED, CS_INIT, CS_STEP, CS_TERMINATED, CS_ERROR_STATE } CsMode;

/* A function pointer of no particular type: the shim keeps its FMI logger here (ISO C allows
 * casts between function pointer types, not to void *). */
typedef void (*cs_any_fn)(void);

struct CsInstance;
/* The shim's logger: forwards one finished message to its FMI callback. */
typedef void (*CsLogFn)(const struct CsInstance *in, CsStatus status, const char *category,
                        const char *message);

typedef struct CsInstance {
    PlantCore core;              /* the FMU state (copied by Get/SetFMUState) */
    PlantSolverWork work;        /* scratch */
    CsLogFn log;
    cs_any_fn logger;            /* the FMI callback, for the shim's CsLogFn */
    void *env;                   /* componentEnvironment / instanceEnvironment */
    char name[128];
    CsMode mode;
    char error[480];             /* in CS_ERROR_STATE: what failed */
} CsInstance;

/* Checks the instantiation token (GUID); NULL (with a logged message) on a mismatch. Only errors
 * are logged, always: there are no debug messages, hence no loggingOn flag. */
CsInstance *cs_instantiate(const char *func, const char *name, const char *token, CsLogFn log,
                           cs_any_fn logger, void *env);
void cs_free(CsInstance *in);
CsStatus cs_fail(CsInstance *in, const char *func, const char *fmt, ...);
CsStatus cs_setup(CsInstance *in, const char *func, int tol_defined, double tol, double t0);
CsStatus cs_enter_init(CsInstance *in, const char *func);
CsStatus cs_exit_init(CsInstance *in, const char *func);
CsStatus cs_terminate(CsInstance *in, const char *func);
CsStatus cs_reset(CsInstance *in, const char *func);
CsStatus cs_get(CsInstance *in, const char *func, const unsigned vr[], size_t n, double value[]);
CsStatus cs_set(CsInstance *in, const char *func, const unsigned vr[], size_t n, const double value[]);
CsStatus cs_no_type(CsInstance *in, const char *func, size_t n);
CsStatus cs_do_step(CsInstance *in, const char *func, double t, double h);
CsStatus cs_get_state(CsInstance *in, const char *func, void **state);
CsStatus cs_set_state(CsInstance *in, const char *func, const void *state);
CsStatus cs_free_state(void **state);
CsStatus cs_state_size(size_t *size);
CsStatus cs_serialize(CsInstance *in, const char *func, const void *state, unsigned char *bytes, size_t size);
CsStatus cs_deserialize(CsInstance *in, const char *func, const unsigned char *bytes, size_t size, void **state);
CsStatus cs_not_provided(CsInstance *in, const char *func, const char *why);

#endif
