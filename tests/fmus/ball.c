/* Bouncing ball with a state event (impact), a time event (kick at t_kick) and an input a_in.
 *
 *   h' = v,  v' = a_in - g                          (v' = 0 while resting and a_in - g <= 0)
 *   impact (h crosses 0 downwards): v := -e v, bounces += 1; if then |v| < V_MIN and a_in - g <= 0
 *       the ball rests (h = v = 0) -- this makes the model Zeno-safe
 *   t = t_kick: v := v + dv_kick (time event announced through nextEventTime)
 *   event indicator z = h (flying) or a_in - g (resting: lift-off when it becomes positive)
 *
 * CS: doStep is exact for an input held over the step (piecewise constant acceleration: impact times
 * from the quadratic, the kick inside the step), so CS results are the reference for ME results. */
#include <math.h>

#include "model.h"
#include "model_vars.h"

#define V_MIN 1e-3        /* [m/s] below this rebound speed the ball rests */
#define H_EVENT 1e-10     /* [m] impact tolerance of the ME event update (root found slightly above 0) */
#define KICK_EPS 1e-10    /* [s] time tolerance of the kick */

typedef struct {
    double h, v, bounces;
    double a_in, g, e, h0, v0, t_kick, dv_kick, max_bounces;
    int resting, kicked;
} Data;

const size_t MODEL_DATA_SIZE = sizeof(Data);
#define D ((Data *)c->data)

void model_reset(Instance *c) {
    Data *d = D;
    d->a_in = START_a_in;
    d->g = START_g;
    d->e = START_e;
    d->h0 = START_h0;
    d->v0 = START_v0;
    d->t_kick = START_t_kick;
    d->dv_kick = START_dv_kick;
    d->max_bounces = START_max_bounces;
    d->h = d->h0;
    d->v = d->v0;
    d->bounces = 0;
    d->resting = d->kicked = 0;
}

static double accel(const Data *d) { return d->a_in - d->g; }

static void kick(Data *d) {
    d->v += d->dv_kick;
    d->kicked = 1;
    if (d->resting) {
        if (d->v > 0) d->resting = 0;
        else d->v = 0;
    }
}

static void bounce(Data *d) {
    d->h = 0;
    d->v = -d->e * d->v;
    d->bounces += 1;
    if (fabs(d->v) < V_MIN && accel(d) <= 0) {
        d->v = 0;
        d->resting = 1;
    }
}

Status model_exit_config(Instance *c) { (void)c; return OK; }

Status model_exit_init(Instance *c) {
    Data *d = D;
    d->h = d->h0;
    d->v = d->v0;
    d->bounces = 0;
    d->resting = 0;
    d->kicked = d->t_kick < c->d.time - KICK_EPS;   /* a kick before the start time never happens */
    if (d->h <= 0 && fabs(d->v) < V_MIN && accel(d) <= 0) {
        d->h = 0;
        d->v = 0;
        d->resting = 1;
    }
    return OK;
}

size_t model_var_size(Instance *c, const VarEntry *e) { (void)c; (void)e; return 1; }

Status model_get(Instance *c, const VarEntry *e, void *dst) {
    Data *d = D;
    double *x = dst;
    int rest = d->resting && accel(d) <= 0;
    switch (e->vr) {
    case VR_h: *x = d->h; break;
    case VR_v: *x = d->v; break;
    case VR_bounces: *x = d->bounces; break;
    case VR_der_h: *x = rest ? 0 : d->v; break;
    case VR_der_v: *x = rest ? 0 : accel(d); break;
    case VR_z: model_get_event_indicators(c, x); break;
    case VR_a_in: *x = d->a_in; break;
    case VR_g: *x = d->g; break;
    case VR_e: *x = d->e; break;
    case VR_h0: *x = d->h0; break;
    case VR_v0: *x = d->v0; break;
    case VR_t_kick: *x = d->t_kick; break;
    case VR_dv_kick: *x = d->dv_kick; break;
    case VR_max_bounces: *x = d->max_bounces; break;
    default: return Error;
    }
    return OK;
}

Status model_set(Instance *c, const VarEntry *e, const void *src) {
    Data *d = D;
    double x = *(const double *)src;
    switch (e->vr) {
    case VR_a_in: d->a_in = x; break;
    case VR_g: d->g = x; break;
    case VR_e: d->e = x; break;
    case VR_h0: d->h0 = x; d->h = x; break;
    case VR_v0: d->v0 = x; d->v = x; break;
    case VR_t_kick: d->t_kick = x; break;
    case VR_dv_kick: d->dv_kick = x; break;
    case VR_max_bounces: d->max_bounces = x; break;
    default: return Error;
    }
    return OK;
}

size_t model_n_states(Instance *c) { (void)c; return 2; }
size_t model_n_events(Instance *c) { (void)c; return 1; }

void model_get_states(Instance *c, double x[]) {
    x[0] = D->h;
    x[1] = D->v;
}

void model_set_states(Instance *c, const double x[]) {
    D->h = x[0];
    D->v = x[1];
}

void model_get_derivatives(Instance *c, double dx[]) {
    Data *d = D;
    int rest = d->resting && accel(d) <= 0;
    dx[0] = rest ? 0 : d->v;
    dx[1] = rest ? 0 : accel(d);
}

void model_get_event_indicators(Instance *c, double z[]) {
    Data *d = D;
    z[0] = d->resting ? accel(d) : d->h;
}

void model_event_update(Instance *c) {
    Data *d = D;
    if (!d->kicked && c->d.time >= d->t_kick - KICK_EPS) {
        kick(d);
        c->d.valuesChanged = true;
    }
    if (!d->resting && d->h <= H_EVENT && d->v < 0) {
        bounce(d);
        c->d.valuesChanged = true;
    } else if (!d->resting && d->h < 0) {
        d->h = 0;
        c->d.valuesChanged = true;
    }
    if (d->resting && accel(d) > 0) d->resting = 0;   /* lift-off */
    if (d->max_bounces > 0 && d->bounces >= d->max_bounces) {
        fmu_log(c, OK, "impact %g of max_bounces = %g: terminating", d->bounces, d->max_bounces);
        c->d.terminateSimulation = true;
    }
    c->d.newDiscreteStatesNeeded = false;
    c->d.nextEventTimeDefined = !d->kicked;
    c->d.nextEventTime = d->t_kick;
}

/* smallest s >= 0 at which h + v s + a s^2 / 2 = 0 with the ball moving down, or INFINITY */
static double impact_time(double h, double v, double a) {
    if (a == 0) return v < 0 ? -h / v : INFINITY;
    double disc = v * v - 2 * a * h;
    if (disc < 0) return INFINITY;
    double q = -0.5 * (v + copysign(sqrt(disc), v));
    double roots[2] = {2 * q / a, q != 0 ? h / q : INFINITY};
    double best = INFINITY;
    for (int i = 0; i < 2; i++) {
        double s = roots[i];
        if (s >= 0 && v + a * s < 0 && s < best) best = s;
    }
    return best;
}

Status model_do_step(Instance *c, double t, double H) {
    Data *d = D;
    const double t_end = t + H;
    const double a = accel(d);
    for (long guard = 0;; guard++) {
        if (guard > 1000000) {
            log_error(c, "doStep: too many events in the step from %g to %g.", t_end - H, t_end);
            return Error;
        }
        if (!d->kicked && d->t_kick <= t + KICK_EPS) kick(d);
        if (t >= t_end) break;
        double seg_end = t_end;
        if (!d->kicked && d->t_kick < seg_end) seg_end = d->t_kick;
        double dt = seg_end - t;
        if (d->resting) {
            if (a <= 0) {
                t = seg_end;
                continue;
            }
            d->resting = 0;
        }
        double s = impact_time(d->h, d->v, a);
        if (s < dt) {
            d->v += a * s;
            t += s;
            bounce(d);
        } else {
            d->h += d->v * dt + 0.5 * a * dt * dt;
            d->v += a * dt;
            if (s == dt) bounce(d);
            else if (d->h < 0) d->h = 0;
            t = seg_end;
        }
    }
    return OK;
}
