/* driveline.c: the Driveline FMU's model, the C twin of
 * hm440/models/driveline.py and hm440/physics/driveline.py.
 *
 * The vehicle side of the output shaft: vehicle inertia I_V = m r^2 and road
 * load (eqs. 2.3.1, 2.3.2, 2.3.4), driven by the shaft torque T_S (an input,
 * ramped over a step with its rate dT_S when one is given, held when it is
 * 0).  State: w_V, the road-load work W_L and the work received through the
 * shaft, int T_S w_V dt.  At rest the road load is static friction: the car
 * stays at rest ("stuck") while |T_S| is within it plus the brake.
 */
#include "common.h"

#include <string.h>

#include "hybrid.h"
#include "interface.h"
#include "model.h"

#define MPH 0.44704 /* m/s per mph (params.MPH) */
#define EPS 1e-12   /* rad/s: numerical rest (DrivelinePhysics.eps) */

typedef struct {
    /* parameters */
    double I_V, T_L0, r, load_c0, load_c2;
    /* state */
    double t, x[3];
    int stuck;        /* the mode: at rest, held by the static road load */
    double direction; /* sign of motion, frozen per step (select_mode) */
    /* held inputs */
    double T_S, dT_S, brake, t_in;
} Driveline;

const size_t MODEL_STATE_SIZE = sizeof(Driveline);
const size_t MODEL_CACHE_SIZE = 0;
const int MODEL_USES_INPUT_AGE = 0;

/* ---- physics (DrivelinePhysics) ------------------------------------------ */
static double load_magnitude(const Driveline *d, double w_V)
{
    double v_kph = fabs(w_V) * d->r * 3.6;
    return (d->load_c0 + d->load_c2 * v_kph * v_kph) * d->r; /* eq. 2.3.2 */
}

static double stop_guard(double w_V, double T_S)
{
    if (fabs(w_V) <= EPS)
        return copysign(EPS, T_S);
    return w_V;
}

static int is_stuck(const Driveline *d, double w_V, double T_S, double brake)
{
    return fabs(w_V) <= EPS && fabs(T_S) <= d->T_L0 + brake;
}

static double load_torque(const Driveline *d, double w_V, double T_S, int stuck, double brake)
{
    if (stuck)
        return T_S; /* static: balances the shaft exactly */
    if (fabs(w_V) <= EPS)
        return copysign(d->T_L0 + brake, T_S); /* breakaway from rest */
    return copysign(load_magnitude(d, w_V) + brake, w_V);
}

/* (dw_V/dt, T_L) of eq. 2.3.4, I_V dw_V/dt = T_S - T_L; direction 0: none given */
static int vehicle_derivatives(const Driveline *d, double T_S, double w_V, int stuck,
                               double direction, double brake, double *dw, double *T_L,
                               ModelError *e)
{
    char r[32];
    if (!isfinite(T_S))
        return model_fail(e, "shaft torque T_S must be finite, got %s", repr_double(T_S, r));
    if (!isfinite(w_V))
        return model_fail(e, "vehicle wheel speed w_V must be finite, got %s",
                          repr_double(w_V, r));
    if (direction != 0.0 && !stuck && fabs(w_V) > EPS)
        *T_L = copysign(load_magnitude(d, w_V) + brake, direction);
    else
        *T_L = load_torque(d, w_V, T_S, stuck, brake);
    *dw = stuck ? 0.0 : (T_S - *T_L) / d->I_V; /* eq. 2.3.4 */
    return 0;
}

static double shaft_torque(const Driveline *d, double t)
{
    return d->T_S + d->dT_S * (t - d->t_in);
}

/* ---- the hybrid system ---------------------------------------------------- */
static int derivatives(void *ctx, double t, const double *x, const void *mode, double *dx,
                       ModelError *e)
{
    Driveline *d = ctx;
    double T_S = shaft_torque(d, t), dw, T_L;
    if (vehicle_derivatives(d, T_S, x[0], *(const int *)mode, d->direction, d->brake, &dw, &T_L,
                            e))
        return 1;
    dx[0] = dw;
    dx[1] = T_L * x[0];
    dx[2] = T_S * x[0];
    return 0;
}

static int select_mode(void *ctx, double t, const double *x, void *mode, ModelError *e)
{
    (void)e;
    Driveline *d = ctx;
    double T_S = shaft_torque(d, t);
    d->direction = sign_of(x[0] != 0.0 ? x[0] : T_S);
    *(int *)mode = is_stuck(d, x[0], T_S, d->brake);
    return 0;
}

static unsigned guards(void *ctx, double t, const double *x, const void *mode, double *g)
{
    Driveline *d = ctx;
    if (*(const int *)mode)
        return 0u;
    g[0] = stop_guard(x[0], shaft_torque(d, t));
    return 1u;
}

static void guard_values(void *ctx, double t, const double *x, const void *mode, unsigned keys,
                         double *g)
{
    (void)ctx, (void)t, (void)mode, (void)keys;
    g[0] = x[0];
}

static int on_event(void *ctx, double t, double *x, void *mode, unsigned keys, ModelError *e)
{
    (void)keys, (void)e;
    Driveline *d = ctx;
    x[0] = 0.0; /* the car comes to rest; static road load from here on */
    *(int *)mode = is_stuck(d, 0.0, shaft_torque(d, t), d->brake);
    return 0;
}

/* ---- model.h ------------------------------------------------------------------ */
int model_make(void *state, void *cache, const double *vals, ModelError *e)
{
    (void)cache;
    Driveline *d = state;
    char r[32];
    memset(d, 0, sizeof *d);
    d->r = vals[VR_driveline_tire_radius];
    d->I_V = vals[VR_driveline_mass] * pow(d->r, 2.0); /* eq. 2.3.1 */
    d->load_c0 = vals[VR_driveline_load_c0];
    d->load_c2 = vals[VR_driveline_load_c2];
    d->T_L0 = d->load_c0 * d->r;
    double w_V0 = vals[VR_initial_wheel_speed];
    if (!isfinite(w_V0))
        return model_fail(e, "initial wheel speed must be finite, got %s", repr_double(w_V0, r));
    d->t = 0.0;
    d->x[0] = w_V0;
    d->stuck = 0;
    d->direction = 1.0;
    return 0;
}

void model_set_time(void *state, double t)
{
    ((Driveline *)state)->t = t;
}

int model_apply_inputs(void *state, void *cache, const double *vals, ModelError *e)
{
    (void)cache, (void)e;
    Driveline *d = state;
    d->T_S = vals[VR_shaft_torque];
    d->dT_S = vals[VR_shaft_torque_rate];
    d->brake = vals[VR_brake_torque];
    d->t_in = d->t; /* the inputs apply from now */
    return 0;
}

int model_initialize(void *state, void *cache, ModelError *e)
{
    (void)cache;
    Driveline *d = state;
    d->t_in = d->t;
    return select_mode(d, d->t, d->x, &d->stuck, e);
}

int model_step(void *state, void *cache, double h, ModelError *e)
{
    (void)cache;
    Driveline *d = state;
    Driveline saved = *d;
    HybridSystem s = {3, d, derivatives, select_mode, guards, guard_values, on_event, NULL};
    double t0 = d->t;
    d->t_in = t0; /* held inputs (and their ramps) apply from the step start */
    if (hybrid_advance(&s, t0, h, d->x, &d->stuck, e) ||
        check_speeds(d->x, 1, t0 + h, SPEED_LIMIT, e)) {
        *d = saved;
        return 1;
    }
    d->t = t0 + h;
    return 0;
}

int model_outputs(void *state, void *cache, const double *vals, double *out, ModelError *e)
{
    (void)cache, (void)vals;
    Driveline *d = state;
    double w_V = d->x[0], T_S = shaft_torque(d, d->t), dw, T_L;
    int stuck = is_stuck(d, w_V, T_S, d->brake); /* the mode the next step starts in */
    if (vehicle_derivatives(d, T_S, w_V, stuck, 0.0, d->brake, &dw, &T_L, e))
        return 1;
    out[VR_wheel_speed] = w_V;
    out[VR_vehicle_speed] = w_V * d->r;
    out[VR_vehicle_speed_mph] = w_V * d->r / MPH;
    out[VR_vehicle_acceleration] = dw * d->r;
    out[VR_load_torque] = T_L;
    out[VR_wheel_acceleration] = dw;
    out[VR_load_work] = d->x[1];
    out[VR_shaft_work] = d->x[2];
    return 0;
}

int model_live(void *state, void *cache, const double *vals, unsigned vr, double age,
               double *x, ModelError *e)
{
    (void)cache, (void)vals, (void)age;
    Driveline *d = state;
    double w_V = d->x[0];
    switch (vr) {
    case VR_wheel_speed: *x = w_V; return 0;
    case VR_vehicle_speed: *x = w_V * d->r; return 0;
    case VR_vehicle_speed_mph: *x = w_V * d->r / MPH; return 0;
    case VR_load_work: *x = d->x[1]; return 0;
    case VR_shaft_work: *x = d->x[2]; return 0;
    default: return model_fail(e, "%s is not a live output", VARS[vr].name);
    }
}
