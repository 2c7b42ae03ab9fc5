/*
 * test_core.h -- the model-file functions that fmu/c/fmi_instance.c calls, declared once for the
 * test FMUs: each <model>_fmi_model.h typedefs FiCore and FiWork, defines CORE_NROW and CORE_NCOL,
 * then includes this header (the plant's plant_core.h and the controller's controller_model.h
 * declare the same functions). A model with arrays (linear, ss) sets values through its
 * FI_SET_VALUES instead of core_set, and core_get writes FI_SIZE values; one without directional
 * derivatives (FI_PARTIALS 0: ball, linear, ss) has no core_row, core_col, core_jacobian.
 */
#ifndef TEST_CORE_H
#define TEST_CORE_H

#include <stddef.h>

#define CORE_OK 0
#define CORE_UNKNOWN_VR 1
#define CORE_EVAL_ERROR 2
#define CORE_NOT_SETTABLE 3
#define CORE_BAD_VALUE 4

/* Co-Simulation */
void core_defaults(FiCore *c);
void core_start(FiCore *c);                   /* the states from their start values */
int core_get(FiCore *c, FiWork *w, unsigned vr, double *value);
int core_outputs(FiCore *c, FiWork *w);       /* CORE_OK when the outputs are finite */
int core_set(FiCore *c, unsigned vr, double value, char *msg, size_t n);
int core_check(const FiCore *c, char *msg, size_t n);
int core_step(FiCore *c, FiWork *w, double h);
int core_valid(const FiCore *c);
/* Model Exchange (FI_NX states) and the partial derivatives J (column-major, CORE_NROW x CORE_NCOL) */
void core_get_x(const FiCore *c, double x[]);
void core_set_x(FiCore *c, const double x[]);
const double *core_nominals(void);
int core_derivatives(FiCore *c, FiWork *w, double dx[]);
int core_row(unsigned vr);
int core_col(unsigned vr);
int core_jacobian(FiCore *c, FiWork *w, double J[]);

#endif
