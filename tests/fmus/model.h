/* Minimal model interface shared by the FMI 2 and FMI 3 frameworks of the test FMUs still on a framework
 * of their own: ball (events), linear and ss (arrays, structural parameters, several types, Fatal);
 * arm3, crashy, static and osc are built on the project's (fmu/c/fmi_instance.c, tests/fmus/test_core.h).
 *
 * An FMU binary is  <fmiN>_framework.c + fmu_common.c + <model>.c  compiled together. The model file
 * includes the header "model_vars.h" that tests/c_fmus.py generates from the model spec (value
 * references VR_<name>, start values START_<name>, the variable table MODEL_VARS), so the XML and the
 * C code share one source of truth.
 *
 * The framework owns the FMI state machine, argument checks (value references, nValues, NaN,
 * settability by causality/variability and state) and FMU-state copies; the model only moves values
 * and evaluates equations. Model data must be flat (no pointers): FMU states are memcpy copies.
 */
#ifndef TEST_FMU_MODEL_H
#define TEST_FMU_MODEL_H

#include <stddef.h>
#include <stdint.h>
#include <stdbool.h>

typedef enum { OK = 0, Warning = 1, Discard = 2, Error = 3, Fatal = 4 } Status;  /* == fmi2Status == fmi3Status */

typedef enum {
    StartAndEnd = 1 << 0, Instantiated = 1 << 1, ConfigurationMode = 1 << 2, InitializationMode = 1 << 3,
    EventMode = 1 << 4, ContinuousTimeMode = 1 << 5, StepMode = 1 << 6, Terminated = 1 << 7,
    ReconfigurationMode = 1 << 8
} ModelState;

typedef enum { T_FLOAT64, T_FLOAT32, T_INT32, T_UINT64, T_BOOLEAN } VarType;

/* how a variable may be set */
/* K_START: initial="exact" state or output (settable before and in initialization mode);
 * K_GUESS: initial="approx" (settable only before initialization mode);
 * K_DINPUT: discrete input (not settable in continuous-time mode) */
typedef enum { K_INDEPENDENT, K_INPUT, K_FIXED, K_TUNABLE, K_STRUCTURAL, K_CALCULATED, K_START, K_GUESS,
               K_DINPUT } VarKind;

typedef struct {
    unsigned vr;
    VarType type;
    VarKind kind;
    const char *name;
    int ndims;          /* 0 = scalar; otherwise every dimension is the model's size parameter */
} VarEntry;

typedef struct Instance Instance;

/* the part of an instance that an FMU state copies */
typedef struct {
    ModelState state;
    ModelState stateBeforeReconfiguration;
    double time, startTime, stopTime;
    bool stopTimeDefined;
    bool newDiscreteStatesNeeded, terminateSimulation, nominalsChanged, valuesChanged, nextEventTimeDefined;
    double nextEventTime;
} Dyn;

struct Instance {
    char *name;
    int fmiVersion;
    bool isCS;
    bool loggingOn;
    void *env;          /* framework: importer's environment pointer */
    void (*cbLogger)(void); /* framework: importer's logger callback (cast to its real type) */
    void (*logger)(Instance *c, Status s, const char *category, const char *msg);
    Dyn d;
    bool fatal;         /* a call returned Fatal: FMI forbids every further call, and this FMU aborts the
                         * process on one (as a corrupted instance may crash) */
    bool errored;       /* doStep returned Error: FMI allows only free, reset and get afterwards (this
                         * FMU logs an error on terminate) */
    void *data;         /* MODEL_DATA_SIZE bytes */
};

/* ---- provided by fmu_common.c ---- */
void fmu_log(Instance *c, Status s, const char *fmt, ...);
#define log_error(c, ...) fmu_log((c), Error, __VA_ARGS__)
const char *fmu_state_name(ModelState s);
void fmu_check_fatal(Instance *c);  /* aborts after a Fatal status */
Status fmu_check_state(Instance *c, int allowed, const char *function);
const VarEntry *fmu_find_var(VarType t, unsigned vr);
Status fmu_get(Instance *c, VarType t, const unsigned vr[], size_t nvr, void *values, size_t nValues, const char *function);
Status fmu_set(Instance *c, VarType t, const unsigned vr[], size_t nvr, const void *values, size_t nValues, const char *function);
Instance *fmu_new(const char *name, int fmiVersion, bool isCS, bool loggingOn);
void fmu_free(Instance *c);
void *fmu_copy_state(Instance *c, void *previous);   /* returns a new (or reused) opaque copy */
void fmu_restore_state(Instance *c, const void *state);
void fmu_free_state(void *state);

/* ---- provided by the model ---- */
extern const VarEntry MODEL_VARS[];
extern const size_t MODEL_NVARS;
extern const size_t MODEL_DATA_SIZE;

void   model_reset(Instance *c);                       /* start values of the XML */
Status model_exit_config(Instance *c);                 /* after configuration mode (structural parameters) */
Status model_exit_init(Instance *c);                   /* states from their parameters, at exitInitializationMode */
size_t model_var_size(Instance *c, const VarEntry *e); /* number of elements (row-major arrays) */
Status model_get(Instance *c, const VarEntry *e, void *dst);
Status model_set(Instance *c, const VarEntry *e, const void *src);
size_t model_n_states(Instance *c);
size_t model_n_events(Instance *c);
void   model_get_states(Instance *c, double x[]);
void   model_set_states(Instance *c, const double x[]);
void   model_get_derivatives(Instance *c, double dx[]);
void   model_get_event_indicators(Instance *c, double z[]);
void   model_event_update(Instance *c);               /* sets c->d.valuesChanged / nextEventTime* */
Status model_do_step(Instance *c, double t, double h); /* CS: advance the model data from t to t + h */
/* optional (weak): directional derivatives of scalar unknowns w.r.t. scalar knowns (sens = J seed) */
Status model_directional(Instance *c, const unsigned unknowns[], size_t nU, const unsigned knowns[], size_t nK,
                         const double seed[], double sens[]) __attribute__((weak));

#endif
