/* Bouncing ball with a state event (impact), a time event (kick at t_kick) and an input a_in, on the
 * project's FMI framework (ball_fmi_model.h).
 *
 *   h' = v,  v' = a_in - g                          (v' = 0 while resting and a_in - g <= 0)
 *   impact (h crosses 0 downwards): v := -e v, bounces += 1; if then |v| < V_MIN and a_in - g <= 0
 *       the ball rests (h = v = 0) -- this makes the model Zeno-safe
 *   t = t_kick: v := v + dv_kick (time event announced through nextEventTime)
 *   event indicator z = h (flying) or a_in - g (resting: lift-off when it becomes positive)
 *   ME: at the impact number max_bounces (> 0) the ball asks the importer to terminate
 *
 * CS: doStep is exact for an input held over the step (piecewise constant acceleration: impact times
 * from the quadratic, the kick inside the step), so CS results are the reference for ME results. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "fmi_instance.h"

#define V_MIN 1e-3        /* [m/s] below this rebound speed the ball rests */
#define H_EVENT 1e-10     /* [m] impact tolerance of the ME event update (root found slightly above 0) */
#define KICK_EPS 1e-10    /* [s] time tolerance of the kick */
#define BALL_MAGIC 0x42414c30u /* "BAL0" */

void core_defaults(BallCore *c) {
    memset(c, 0, sizeof *c);
    c->magic = BALL_MAGIC;
    c->a_in = START_a_in;
    c->g = START_g;
    c->e = START_e;
    c->h0 = START_h0;
    c->v0 = START_v0;
    c->t_kick = START_t_kick;
    c->dv_kick = START_dv_kick;
    c->max_bounces = START_max_bounces;
    c->h = c->h0;
    c->v = c->v0;
}

static double accel(const BallCore *c) { return c->a_in - c->g; }
static int rests(const BallCore *c) { return c->resting && accel(c) <= 0; }

static void kick(BallCore *c) {
    c->v += c->dv_kick;
    c->kicked = 1;
    if (c->resting) {
        if (c->v > 0) c->resting = 0;
        else c->v = 0;
    }
}

static void bounce(BallCore *c) {
    c->h = 0;
    c->v = -c->e * c->v;
    c->bounces += 1;
    if (fabs(c->v) < V_MIN && accel(c) <= 0) {
        c->v = 0;
        c->resting = 1;
    }
}

void core_start(BallCore *c) {
    c->h = c->h0;
    c->v = c->v0;
    c->bounces = 0;
    c->resting = 0;
    c->kicked = c->t_kick < c->t - KICK_EPS;   /* a kick before the start time never happens */
    if (c->h <= 0 && fabs(c->v) < V_MIN && accel(c) <= 0) {
        c->h = 0;
        c->v = 0;
        c->resting = 1;
    }
}

int core_check(const BallCore *c, char *msg, size_t n) { (void)c; (void)msg; (void)n; return 0; }
int core_valid(const BallCore *c) { return c->magic == BALL_MAGIC; }

int core_event_indicators(BallCore *c, BallWork *w, double z[]) {
    (void)w;
    z[0] = c->resting ? accel(c) : c->h;
    return isfinite(z[0]) ? CORE_OK : CORE_EVAL_ERROR;
}

int core_get(BallCore *c, BallWork *w, unsigned vr, double *value) {
    switch (vr) {
    case VR_time: *value = c->t; break;
    case VR_h: *value = c->h; break;
    case VR_v: *value = c->v; break;
    case VR_bounces: *value = c->bounces; break;
    case VR_der_h: *value = rests(c) ? 0 : c->v; break;
    case VR_der_v: *value = rests(c) ? 0 : accel(c); break;
    case VR_z: return core_event_indicators(c, w, value);
    case VR_a_in: *value = c->a_in; break;
    case VR_g: *value = c->g; break;
    case VR_e: *value = c->e; break;
    case VR_h0: *value = c->h0; break;
    case VR_v0: *value = c->v0; break;
    case VR_t_kick: *value = c->t_kick; break;
    case VR_dv_kick: *value = c->dv_kick; break;
    case VR_max_bounces: *value = c->max_bounces; break;
    default: return CORE_UNKNOWN_VR;
    }
    return CORE_OK;
}

int core_outputs(BallCore *c, BallWork *w) {
    (void)w;
    return isfinite(c->h) && isfinite(c->v) ? CORE_OK : CORE_EVAL_ERROR;
}

int core_set(BallCore *c, unsigned vr, double value, char *msg, size_t n) {
    if (!isfinite(value)) {
        snprintf(msg, n, "value %g for value reference %u is not finite", value, vr);
        return CORE_BAD_VALUE;
    }
    if (c->initialized && (vr == VR_h0 || vr == VR_v0)) {
        snprintf(msg, n, "value reference %u is a fixed parameter: set it before ExitInitializationMode", vr);
        return CORE_NOT_SETTABLE;
    }
    switch (vr) {
    case VR_a_in: c->a_in = value; break;
    case VR_g: c->g = value; break;
    case VR_e: c->e = value; break;
    case VR_h0: c->h0 = c->h = value; break;
    case VR_v0: c->v0 = c->v = value; break;
    case VR_t_kick: c->t_kick = value; break;
    case VR_dv_kick: c->dv_kick = value; break;
    case VR_max_bounces: c->max_bounces = value; break;
    case VR_time: case VR_h: case VR_v: case VR_bounces: case VR_der_h: case VR_der_v: case VR_z:
        snprintf(msg, n, "value reference %u is not settable (time, an output, a derivative or the event "
                 "indicator)", vr);
        return CORE_NOT_SETTABLE;
    default:
        snprintf(msg, n, "unknown value reference %u", vr);
        return CORE_UNKNOWN_VR;
    }
    return CORE_OK;
}

/* smallest s >= 0 at which h + v s + a s^2 / 2 = 0 with the ball moving down, or INFINITY */
static double impact_time(double h, double v, double a) {
    double disc, q, roots[2], best = INFINITY;
    int i;
    if (a == 0) return v < 0 ? -h / v : INFINITY;
    disc = v * v - 2 * a * h;
    if (disc < 0) return INFINITY;
    q = -0.5 * (v + copysign(sqrt(disc), v));
    roots[0] = 2 * q / a;
    roots[1] = q != 0 ? h / q : INFINITY;
    for (i = 0; i < 2; i++)
        if (roots[i] >= 0 && v + a * roots[i] < 0 && roots[i] < best) best = roots[i];
    return best;
}

int core_step(BallCore *c, BallWork *w, double H) {
    const double a = accel(c), t_end = c->t + H;
    double t = c->t;
    long guard;
    (void)w;
    for (guard = 0;; guard++) {
        double seg_end = t_end, dt, s;
        if (guard > 1000000) return CORE_EVAL_ERROR;
        if (!c->kicked && c->t_kick <= t + KICK_EPS) kick(c);
        if (t >= t_end) break;
        if (!c->kicked && c->t_kick < seg_end) seg_end = c->t_kick;
        dt = seg_end - t;
        if (c->resting) {
            if (a <= 0) {
                t = seg_end;
                continue;
            }
            c->resting = 0;
        }
        s = impact_time(c->h, c->v, a);
        if (s < dt) {
            c->v += a * s;
            t += s;
            bounce(c);
        } else {
            c->h += c->v * dt + 0.5 * a * dt * dt;
            c->v += a * dt;
            if (s == dt) bounce(c);
            else if (c->h < 0) c->h = 0;
            t = seg_end;
        }
    }
    c->t = t_end;
    return CORE_OK;
}

/* ---- Model Exchange ------------------------------------------------------------------------ */
void core_get_x(const BallCore *c, double x[]) {
    x[0] = c->h;
    x[1] = c->v;
}

void core_set_x(BallCore *c, const double x[]) {
    c->h = x[0];
    c->v = x[1];
}

const double *core_nominals(void) {
    static const double nominal[2] = {1.0, 1.0};
    return nominal;
}

int core_derivatives(BallCore *c, BallWork *w, double dx[]) {
    (void)w;
    dx[0] = rests(c) ? 0 : c->v;
    dx[1] = rests(c) ? 0 : accel(c);
    return isfinite(dx[0]) && isfinite(dx[1]) ? CORE_OK : CORE_EVAL_ERROR;
}

void core_update_discrete(BallCore *c, BallWork *w, FiEvents *ev) {
    (void)w;
    if (!c->kicked && c->t >= c->t_kick - KICK_EPS) {
        kick(c);
        ev->values_changed = 1;
    }
    if (!c->resting && c->h <= H_EVENT && c->v < 0) {
        bounce(c);
        ev->values_changed = 1;
    } else if (!c->resting && c->h < 0) {
        c->h = 0;
        ev->values_changed = 1;
    }
    if (c->resting && accel(c) > 0) c->resting = 0;   /* lift-off */
    if (c->max_bounces > 0 && c->bounces >= c->max_bounces) {
        snprintf(ev->note, sizeof ev->note, "impact %g of max_bounces = %g: terminating", c->bounces,
                 c->max_bounces);
        ev->terminate = 1;
    }
    ev->next_defined = !c->kicked;
    ev->next_time = c->t_kick;
}
