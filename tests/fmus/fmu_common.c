/* Helpers shared by fmi2_framework.c and fmi3_framework.c: logging, state checks, get/set dispatch. */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "model.h"

void fmu_log(Instance *c, Status s, const char *fmt, ...) {
    if (!c || !c->logger) return;
    if (s == OK && !c->loggingOn) return;
    char buf[1024];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    for (char *p = buf; *p; p++) if (*p == '%') *p = ' ';   /* FMI 2 loggers treat the message as a format */
    c->logger(c, s, s >= Error ? "logStatusError" : (s == Warning ? "logStatusWarning" : "logEvents"), buf);
}

void fmu_check_fatal(Instance *c) {
    if (c && c->fatal) {
        fprintf(stderr, "test FMU %s: a function was called after fmiFatal; aborting\n", c->name);
        abort();
    }
}

const char *fmu_state_name(ModelState s) {
    switch (s) {
    case StartAndEnd: return "StartAndEnd";
    case Instantiated: return "Instantiated";
    case ConfigurationMode: return "ConfigurationMode";
    case InitializationMode: return "InitializationMode";
    case EventMode: return "EventMode";
    case ContinuousTimeMode: return "ContinuousTimeMode";
    case StepMode: return "StepMode";
    case Terminated: return "Terminated";
    case ReconfigurationMode: return "ReconfigurationMode";
    }
    return "?";
}

Status fmu_check_state(Instance *c, int allowed, const char *function) {
    if (!c) return Error;
    fmu_check_fatal(c);
    if (!(c->d.state & allowed)) {
        log_error(c, "%s must not be called in state %s.", function, fmu_state_name(c->d.state));
        return Error;
    }
    return OK;
}

static const char *type_name(VarType t) {
    switch (t) {
    case T_FLOAT64: return "Float64";
    case T_FLOAT32: return "Float32";
    case T_INT32: return "Int32";
    case T_UINT64: return "UInt64";
    case T_BOOLEAN: return "Boolean";
    }
    return "?";
}

static size_t type_size(VarType t) {
    switch (t) {
    case T_FLOAT64: return sizeof(double);
    case T_FLOAT32: return sizeof(float);
    case T_INT32: return sizeof(int32_t);
    case T_UINT64: return sizeof(uint64_t);
    case T_BOOLEAN: return sizeof(bool);
    }
    return 0;
}

const VarEntry *fmu_find_var(VarType t, unsigned vr) {
    for (size_t i = 0; i < MODEL_NVARS; i++)
        if (MODEL_VARS[i].vr == vr && MODEL_VARS[i].type == t) return &MODEL_VARS[i];
    return NULL;
}

static size_t var_size(Instance *c, const VarEntry *e) {
    return e->kind == K_INDEPENDENT ? 1 : model_var_size(c, e);
}

/* checks the value references and that nValues is the total number of elements */
static Status check_vrs(Instance *c, VarType t, const unsigned vr[], size_t nvr, const void *values,
                        size_t nValues, const char *function) {
    if (nvr > 0 && (!vr || !values)) {
        log_error(c, "%s: NULL argument.", function);
        return Error;
    }
    size_t total = 0;
    for (size_t i = 0; i < nvr; i++) {
        const VarEntry *e = fmu_find_var(t, vr[i]);
        if (!e) {
            log_error(c, "%s: unknown value reference %u (no %s variable has it).", function, vr[i], type_name(t));
            return Error;
        }
        total += var_size(c, e);
    }
    if (nValues < total) {
        log_error(c, "%s: Expected nValues >= %zu but was %zu.", function, total, nValues);
        return Error;
    }
    if (nValues > total) {
        log_error(c, "%s: Expected nValues = %zu but was %zu.", function, total, nValues);
        return Error;
    }
    return OK;
}

Status fmu_get(Instance *c, VarType t, const unsigned vr[], size_t nvr, void *values, size_t nValues,
               const char *function) {
    if (fmu_check_state(c, ~(int)StartAndEnd, function) != OK) return Error;
    if (check_vrs(c, t, vr, nvr, values, nValues, function) != OK) return Error;
    char *p = values;
    for (size_t i = 0; i < nvr; i++) {
        const VarEntry *e = fmu_find_var(t, vr[i]);
        if (e->kind == K_INDEPENDENT) {
            *(double *)p = c->d.time;
        } else {
            Status s = model_get(c, e, p);
            if (s > Warning) return s;
        }
        p += var_size(c, e) * type_size(t);
    }
    return OK;
}

static int settable_states(const VarEntry *e) {
    switch (e->kind) {
    case K_INPUT:
        return Instantiated | InitializationMode | EventMode | ContinuousTimeMode | StepMode;
    case K_FIXED:
        return Instantiated | InitializationMode;
    case K_TUNABLE:
        return Instantiated | InitializationMode | EventMode | StepMode | ReconfigurationMode;
    case K_STRUCTURAL:
        return ConfigurationMode | ReconfigurationMode;
    case K_START:
        return Instantiated | InitializationMode;
    case K_GUESS:
        return Instantiated;
    case K_DINPUT:
        return Instantiated | InitializationMode | EventMode | StepMode;
    default:
        return 0;
    }
}

Status fmu_set(Instance *c, VarType t, const unsigned vr[], size_t nvr, const void *values, size_t nValues,
               const char *function) {
    if (fmu_check_state(c, ~(int)StartAndEnd, function) != OK) return Error;
    if (check_vrs(c, t, vr, nvr, values, nValues, function) != OK) return Error;
    /* check everything first: a failing call changes nothing */
    const char *p = values;
    for (size_t i = 0; i < nvr; i++) {
        const VarEntry *e = fmu_find_var(t, vr[i]);
        size_t n = var_size(c, e);
        if (!(settable_states(e) & c->d.state)) {
            if (e->kind == K_INDEPENDENT || e->kind == K_CALCULATED)
                log_error(c, "%s: variable %s (value reference %u) is not settable.", function, e->name, e->vr);
            else
                log_error(c, "%s: variable %s (value reference %u, %s) cannot be set in state %s.", function,
                          e->name, e->vr,
                          e->kind == K_INPUT ? "input" : e->kind == K_FIXED ? "fixed parameter"
                          : e->kind == K_TUNABLE ? "tunable parameter" : e->kind == K_START ? "initial=exact"
                          : e->kind == K_GUESS ? "initial=approx" : e->kind == K_DINPUT ? "discrete input"
                          : "structural parameter",
                          fmu_state_name(c->d.state));
            return Error;
        }
        for (size_t k = 0; k < n; k++) {
            double v = t == T_FLOAT64 ? ((const double *)p)[k] : t == T_FLOAT32 ? ((const float *)p)[k] : 0.0;
            if (isnan(v) || isinf(v)) {
                log_error(c, "%s: value %zu of %s (value reference %u) is not finite.", function, k, e->name, e->vr);
                return Error;
            }
        }
        p += n * type_size(t);
    }
    p = values;
    for (size_t i = 0; i < nvr; i++) {
        const VarEntry *e = fmu_find_var(t, vr[i]);
        size_t n = var_size(c, e);   /* before the set: a structural parameter may change the sizes */
        Status s = model_set(c, e, p);
        if (s > Warning) return s;
        p += n * type_size(t);
    }
    return OK;
}

Instance *fmu_new(const char *name, int fmiVersion, bool isCS, bool loggingOn) {
    Instance *c = calloc(1, sizeof(Instance));
    if (!c) return NULL;
    c->data = calloc(1, MODEL_DATA_SIZE ? MODEL_DATA_SIZE : 1);
    const char *nm = name ? name : "instance";
    c->name = malloc(strlen(nm) + 1);
    if (c->name) memcpy(c->name, nm, strlen(nm) + 1);
    if (!c->data || !c->name) {
        fmu_free(c);
        return NULL;
    }
    c->fmiVersion = fmiVersion;
    c->isCS = isCS;
    c->loggingOn = loggingOn;
    c->d.state = Instantiated;
    model_reset(c);
    return c;
}

void fmu_free(Instance *c) {
    if (!c) return;
    fmu_check_fatal(c);
    free(c->data);
    free(c->name);
    free(c);
}

typedef struct { Dyn d; unsigned char data[]; } StateCopy;

void *fmu_copy_state(Instance *c, void *previous) {
    StateCopy *s = previous ? previous : malloc(sizeof(StateCopy) + MODEL_DATA_SIZE);
    if (!s) return NULL;
    s->d = c->d;
    memcpy(s->data, c->data, MODEL_DATA_SIZE);
    return s;
}

void fmu_restore_state(Instance *c, const void *state) {
    const StateCopy *s = state;
    c->d = s->d;
    memcpy(c->data, s->data, MODEL_DATA_SIZE);
}

void fmu_free_state(void *state) { free(state); }
