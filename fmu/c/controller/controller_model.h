/*
 * controller_model.h -- the model file of the controller FMU: the digital position controller of a
 * scenario at the controller rate, the encoder and D/A quantisers, the scenario's reference and its
 * controller events, and the analog pressure loop (eq. 8) at every communication step.
 *
 * Timing (the master's, cosim/master.py): the FMU steps by the fine step hf = 1 / (control_rate x
 * CTRL_FINE_RATIO); every CTRL_FINE_RATIO-th communication point t_j = j / control_rate is a
 * controller instant. There the inputs beta(t_j), dp(t_j) give the controller sample: encoder
 * counts, due events, the controller output u (eq. 12), the sensor delay, the D/A voltage u_dac and
 * the pressure command dp_d = dp_gain u_dac, held until t_{j+1}. At every communication point
 * u_valve = sat(kp (dp_d - dp), v_sat) (eq. 8). A sample is computed when an output is read (or at
 * doStep) from the state before it, and committed by the doStep that leaves t_j: setting beta again
 * before that step recomputes it.
 *
 * Value references
 *   0          time (FMI 3.0 independent variable)
 *   1, 2       inputs beta [rad], dp [Pa]
 *   100..104   outputs u_valve [V], u_dac [V], counts, reference_counts, u_controller [V]
 *   1000 + i   parameter i (CTRL_P_* below; tunable where CTRL_P_FIXED[i] is 0)
 *
 * CTRL_KIND 0 is the fixed lead (cosim.controllers.LeadOnly); 1 the adaptive pole placement of
 * section 6 (controller.adaptive.AdaptivePolePlacement with the paper's RLS) through the controller's
 * compiled core controller_core.c, the code `pneumo run` runs. CTRL_ESTIMATOR 0 is the paper's RLS
 * (eq. 16-17) inside that core, 1 the prediction-error estimator of controller/c/pem.c ("pem",
 * "pem-damped", "robust") handing its estimate to the core's design.
 */
#ifndef PNEUMO_CONTROLLER_MODEL_H
#define PNEUMO_CONTROLLER_MODEL_H

#include <stddef.h>

#include "controller_config.h"
#include "controller_core.h"
#if CTRL_ESTIMATOR == 1
#include "pem.h"
#endif

#define VR_TIME 0u
#define VR_BETA 1u
#define VR_DP 2u
#define VR_U_VALVE 100u
#define VR_U_DAC 101u
#define VR_COUNTS 102u
#define VR_REF 103u
#define VR_U_CTRL 104u
#define VR_P0 1000u

#define CORE_OK 0
#define CORE_UNKNOWN_VR 1
#define CORE_EVAL_ERROR 2
#define CORE_NOT_SETTABLE 3
#define CORE_BAD_VALUE 4

/* results of core_step */
#define CTRL_OK 0
#define CTRL_BAD_STEP 1        /* not a whole number of fine steps */
#define CTRL_CROSSES_INSTANT 2 /* passes over a controller instant */
#define CTRL_NONFINITE 3       /* beta not finite or the controller output not finite */
#define CTRL_BAD_CONFIG 4      /* the adaptive controller refused its settings */
#define CTRL_NOISE_END 5       /* past the end of the sensor-noise table */

/* parameters (order of CTRL_P_NAME in controller_config.h) */
#define CTRL_P_KP 0
#define CTRL_P_DP_GAIN 1
#define CTRL_P_V_SAT 2
#define CTRL_P_U_LIMIT 3
#define CTRL_P_SWITCH 4
#define CTRL_P_LEAD_K 5
#define CTRL_P_LEAD_Z0 6
#define CTRL_P_LEAD_P0 7
#define CTRL_P_NOMINAL 8
#define CTRL_P_RATE 9
#define CTRL_P_DAC_RANGE 10
/* the adaptive controller's (CTRL_KIND 1) */
#define CTRL_P_FORGETTING 11
#define CTRL_P_P0 12
#define CTRL_P_DEAD_ZONE 13
#define CTRL_P_COV_MAX 14

/* event keys (controller_config.h CTRL_EV_KEY) */
#define CTRL_EV_KP 0
#define CTRL_EV_DP_GAIN 1
#define CTRL_EV_NOMINAL 2
#define CTRL_EV_FORGETTING 3
#define CTRL_EV_ESTIMATION 4
#define CTRL_EV_POLES 5          /* value: the row of CTRL_EV_ASTAR */

#define CTRL_MAXH 8            /* compensator history */
#define CTRL_MAXDELAY 5        /* sensor.delay <= 5 samples */

#define CTRL_MAGIC 0x43544c31u /* "CTL1": bump when the layout changes */

/* What a controller sample changes, and the values it outputs (held until the next one). */
typedef struct {
    long long j;                       /* samples done */
    double eh[CTRL_MAXH], uh[CTRL_MAXH];   /* e(k-1).., u(k-1).. of eq. 12 */
    double dbuf[CTRL_MAXDELAY];        /* the sensor delay line */
    int dpos;
    int next_event;                    /* first event of CTRL_EV_* not applied */
    double kp, G;                      /* analog-loop gain and pressure command scale in use */
    int estimating;                    /* the adaptive controller's estimator runs (an event may stop it) */
    pn_adaptive ad;                    /* the adaptive controller (CTRL_KIND 1): controller_core.h */
#if CTRL_ESTIMATOR == 1
    PemState pem;                      /* its estimator, the prediction-error one of controller/c/pem.h */
#endif
    double counts, yref, u, u_dac, dp_d;
} CtrlSample;

typedef struct {
    unsigned magic;
    unsigned size;
    double t;
    long long k;                       /* fine steps since the start */
    double beta, dp;                   /* inputs */
    double p[CTRL_NP];
    CtrlSample s;                      /* before the sample of the current instant (k % N == 0) */
    CtrlSample next;                   /* after it, valid when pending */
    int pending;
    int initialized;                   /* 0 before ExitInitializationMode */
} CtrlCore;

typedef struct { int unused; } CtrlWork;

void core_defaults(CtrlCore *c);
void core_start(CtrlCore *c);                 /* the controller state from the parameters */
int core_get(CtrlCore *c, CtrlWork *w, unsigned vr, double *value);
int core_outputs(CtrlCore *c, CtrlWork *w);   /* the sample of the current instant, if one */
int core_set(CtrlCore *c, unsigned vr, double value, char *msg, size_t n);
int core_check(const CtrlCore *c, char *msg, size_t n);
int core_step(CtrlCore *c, CtrlWork *w, double h);
int core_valid(const CtrlCore *c);
const char *ctrl_error_text(int rc);

#endif
