/* engine.c: the Engine FMU's model, the C twin of hm440/models/engine.py,
 * hm440/models/engine_core.py and hm440/physics/engine.py.
 *
 * Mean-value 3.8 L V6: throttle mass flow m_ai = f(theta) g(P_m), manifold
 * filling dP_m/dt = (R T_m / V_m)(m_ai - m_ao), speed-density breathing, the
 * cylinder charge reaching the crank after the induction-to-power delay of
 * 180 deg crank angle (a history of the charge, interpolated), the torque
 * regression of Crossley & Cook (1991) split into its air and air-free parts,
 * the idle-speed controller's bypass valve (PI with conditional-integration
 * anti-windup) and its spark reserve, the starter, and the torque request through an ideal
 * (lagged, limited) or a realizable (spark-retard) actuator with an optional
 * command delay.  State: P_m, the request lag, the crank work, the idle
 * integrator.
 */
#include "common.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "hybrid.h"
#include "interface.h"
#include "model.h"

#define PI 3.141592653589793
/* entries of the charge history (one per internal step and event within the
 * delay horizon, about 110 at 1 ms steps) and of the delayed requests (one
 * per communication point within request_delay) */
#define HIST_CAP 8192
#define REQ_CAP 4096

typedef struct {
    /* parameters (params.Engine) */
    double V_d, n_cyl, V_m, P_amb, T_m, R_air, throttle_max_flow, throttle_flow[4];
    int cho_hedrick, realizable;
    double eta_peak, eta_curv, N_eta_peak, eta_min, delay_angle, delay_min_speed;
    double c0, c_ma, c_af, c_af2, c_sa, c_sa2, c_n, c_n2, c_nsa, c_sama, c_sa2ma;
    double throttle_max, request_lag, request_min, request_max, retard_min_fraction;
    double retard_lag, request_delay, drag_speed, fire_speed, idle_speed, idle_max_flow;
    double rev_limit, rev_cut, fuel_resume_speed, fuel_cut_speed, throttle_leak_flow;
    double idle_decel_opening, idle_decel_speed;
    double idle_throttle, idle_base, idle_kp, idle_ki, starter_torque, starter_speed;
    double idle_spark_retard, idle_spark_gain;
    double k_m;
    /* state */
    double t, x[5]; /* P_m, T_lag, W_E, x_I, fuel used */
    double speed, acc, t_in;
    double throttle, spark, afr, torque_request;
    int request_active, start;
    /* the charge history: entries [h0, h0 + n_hist) of the arrays, and the
     * delayed requests: [r0, r0 + n_req); entries are appended at the end and
     * dropped from the front by moving the start, so that a step changes
     * nothing before the end of the entries it began with: the scalars
     * above (saved before a step) restore a failed one */
    int h0, n_hist, r0, n_req;
    double hist_t[HIST_CAP], hist_m[HIST_CAP];
    double req_t[REQ_CAP], req_v[REQ_CAP];
} Engine;

/* the part of the state a step must restore when it fails (see above) */
#define ENGINE_SCALARS offsetof(Engine, hist_t)

const size_t MODEL_STATE_SIZE = sizeof(Engine);
const size_t MODEL_CACHE_SIZE = 0;
const int MODEL_USES_INPUT_AGE = 0;

static int not_finite(ModelError *e, const char *what, double x)
{
    char r[32];
    return model_fail(e, "%s must be finite, got %s", what, repr_double(x, r));
}

static int out_of_range(ModelError *e, const char *what, double x, double lo, double hi)
{
    char r[32];
    return model_fail(e, "%s must lie in [%g, %g], got %s", what, lo, hi, repr_double(x, r));
}

/* ---- physics (EnginePhysics) ---------------------------------------------- */
/* throttle characteristic, kg/s (theta in deg), at least the closed plate's leakage */
static int throttle_flow(const Engine *g, double theta, double *f, ModelError *e)
{
    if (!isfinite(theta))
        return not_finite(e, "throttle angle", theta);
    if (theta < 0.0 || theta > g->throttle_max)
        return out_of_range(e, "throttle angle", theta, 0.0, g->throttle_max);
    if (g->cho_hedrick) {
        if (theta >= 79.46)
            *f = g->throttle_max_flow;
        else
            *f = g->throttle_max_flow * (1.0 - cos((1.14459 * theta - 1.06) * (PI / 180.0)));
    } else {
        const double *c = g->throttle_flow;
        *f = 1e-3 * (c[0] + theta * (c[1] + theta * (c[2] + theta * c[3])));
    }
    *f = py_max(*f, g->throttle_leak_flow);
    return 0;
}

/* pressure-ratio factor */
static double pressure_factor(const Engine *g, double P_m)
{
    double Pa = g->P_amb;
    if (P_m >= Pa)
        return 0.0;
    if (g->cho_hedrick)
        return -expm1(9.0 * (P_m / Pa - 1.0));
    if (P_m <= 0.5 * Pa)
        return 1.0;
    return 2.0 / Pa * sqrt(P_m * Pa - P_m * P_m);
}

static double eta_v(const Engine *g, double N)
{
    double x = N / g->N_eta_peak - 1.0;
    return py_max(g->eta_min, g->eta_peak - g->eta_curv * x * x);
}

/* m_ao, kg/s: speed-density breathing */
static double port_flow(const Engine *g, double P_m, double N)
{
    if (N <= 0.0)
        return 0.0;
    return eta_v(g, N) * g->V_d * N * P_m / (4.0 * PI * g->R_air * g->T_m);
}

/* m_a, g of air per cylinder per intake event */
static double charge(const Engine *g, double P_m, double N)
{
    return 1e3 * eta_v(g, py_max(N, 0.0)) * g->V_d / g->n_cyl * P_m / (g->R_air * g->T_m);
}

static int dP_m(const Engine *g, double P_m, double theta, double N, double idle_air, double *dP,
                ModelError *e)
{
    char r[32];
    if (!isfinite(P_m))
        return not_finite(e, "manifold pressure", P_m);
    if (P_m < 0.0)
        return model_fail(e, "manifold pressure must not be negative, got %s",
                          repr_double(P_m, r));
    if (!isfinite(N))
        return not_finite(e, "engine speed", N);
    double f;
    if (throttle_flow(g, theta, &f, e))
        return 1;
    double inflow = f + idle_air * g->idle_max_flow;
    *dP = g->k_m * (inflow * pressure_factor(g, P_m) - port_flow(g, P_m, N));
    return 0;
}

static double idle_u(const Engine *g, double x_I, double N, double theta)
{
    double base = theta <= g->idle_throttle ? g->idle_base : 0.0;
    return base + g->idle_kp * (g->idle_speed - N) + x_I;
}

/* the throttle follower's floor of the bypass opening (EnginePhysics.decel_opening) */
static double decel_opening(const Engine *g, double N, double theta)
{
    if (theta > g->idle_throttle || N <= g->idle_speed)
        return 0.0;
    if (N >= g->idle_decel_speed)
        return g->idle_decel_opening;
    return g->idle_decel_opening * (N - g->idle_speed) / (g->idle_decel_speed - g->idle_speed);
}

static double idle_opening(const Engine *g, double x_I, double N, double theta)
{
    double u = py_max(idle_u(g, x_I, N, theta), decel_opening(g, N, theta));
    return py_min(py_max(u, 0.0), 1.0);
}

static double idle_rate(const Engine *g, double x_I, double N, double theta)
{
    double err = g->idle_speed - N;
    double u = idle_u(g, x_I, N, theta);
    if ((u >= 1.0 && err > 0.0) ||
        (u <= py_max(0.0, decel_opening(g, N, theta)) && err < 0.0))
        return 0.0;
    return g->idle_ki * err;
}

/* 1 up to lo, 0 from hi, linear between (EnginePhysics._fade) */
static double fade(double N, double lo, double hi)
{
    if (N <= lo)
        return 1.0;
    if (N >= hi)
        return 0.0;
    return (hi - N) / (hi - lo);
}

/* the fraction of intake events fuelled: the rev limiter, and with the
 * throttle closed the deceleration cut-off (EnginePhysics.fuel_factor) */
static double fuel_factor(const Engine *g, double N, double theta)
{
    double f = fade(N, g->rev_limit, g->rev_cut);
    if (theta <= g->idle_throttle)
        f *= fade(N, g->fuel_resume_speed, g->fuel_cut_speed);
    return f;
}

/* the spark fired: the input spark with the throttle open, the idle spark
 * reserve with it closed (EnginePhysics.fired_spark) */
static double fired_spark(const Engine *g, double spark, double N, double theta)
{
    if (theta > g->idle_throttle)
        return spark;
    double R = g->idle_spark_retard;
    double offset = py_min(py_max(g->idle_spark_gain * (g->idle_speed - N), -R), 2.0 * R) - R;
    return spark + fuel_factor(g, N, theta) * offset;
}

static double combustion_factor(const Engine *g, double N, double theta)
{
    double x = N / g->fire_speed;
    if (x <= 0.0)
        return 0.0;
    if (x >= 1.0)
        return fuel_factor(g, N, theta);
    return x * x * (3.0 - 2.0 * x);
}

/* the torque regression, N.m (m_a in g, N in rad/s, s in deg) */
static int indicated_torque(const Engine *g, double m_a, double N, double spark, double afr,
                            double *T, ModelError *e)
{
    if (!isfinite(m_a))
        return not_finite(e, "cylinder air charge", m_a);
    if (!isfinite(N))
        return not_finite(e, "engine speed", N);
    if (!isfinite(spark))
        return not_finite(e, "spark advance", spark);
    if (!isfinite(afr))
        return not_finite(e, "air-fuel ratio", afr);
    double m = m_a, n = py_max(N, 0.0), s = spark, af = afr;
    *T = (g->c0 + g->c_ma * m + g->c_af * af + g->c_af2 * af * af + g->c_sa * s +
          g->c_sa2 * s * s + g->c_n * n + g->c_n2 * n * n + g->c_nsa * n * s +
          g->c_sama * s * m + g->c_sa2ma * s * s * m);
    return 0;
}

/* engine torque at the crank: the air part scaled by the combustion factor,
 * the air-free part (friction, pumping) by tanh(N / drag_speed) */
static int brake_torque(const Engine *g, double m_a, double N, double spark, double afr,
                        double theta, double *T, ModelError *e)
{
    if (!isfinite(N))
        return not_finite(e, "engine speed", N);
    double motoring, full;
    if (indicated_torque(g, 0.0, fabs(N), spark, afr, &motoring, e) ||
        indicated_torque(g, m_a, fabs(N), spark, afr, &full, e))
        return 1;
    double air = full - motoring;
    *T = combustion_factor(g, N, theta) * air + tanh(N / g->drag_speed) * motoring;
    return 0;
}

static int motoring_torque(const Engine *g, double N, double spark, double afr, double *T,
                           ModelError *e)
{
    if (!isfinite(N))
        return not_finite(e, "engine speed", N);
    double it;
    if (indicated_torque(g, 0.0, fabs(N), spark, afr, &it, e))
        return 1;
    *T = tanh(N / g->drag_speed) * it;
    return 0;
}

static double starter(const Engine *g, double N)
{
    return g->starter_torque * py_max(0.0, 1.0 - N / g->starter_speed);
}

static double delay(const Engine *g, double N)
{
    return g->delay_angle / py_max(N, g->delay_min_speed);
}

static double torque_per_charge(const Engine *g, double spark)
{
    return g->c_ma + g->c_sama * spark + g->c_sa2ma * spark * spark;
}

/* P_m where throttle (and idle air) flow equals port flow (bisection) */
static int steady_manifold_pressure(const Engine *g, double theta, double N, double *P,
                                    ModelError *e)
{
    double u = idle_opening(g, 0.0, N, theta), f;
    if (throttle_flow(g, theta, &f, e))
        return 1;
    f = f + u * g->idle_max_flow;
    double lo = 0.0, hi = g->P_amb;
    for (int i = 0; i < 200; i++) {
        double mid = 0.5 * (lo + hi);
        if (f * pressure_factor(g, mid) - port_flow(g, mid, N) > 0.0)
            lo = mid;
        else
            hi = mid;
    }
    *P = 0.5 * (lo + hi);
    return 0;
}

/* ---- the delivered torque (EngineCore) ------------------------------------ */
/* bisect.bisect_left / bisect_right over hist_t[0..n) */
static int bisect_left(const double *a, int n, double x)
{
    int lo = 0, hi = n;
    while (lo < hi) {
        int mid = (lo + hi) / 2;
        if (a[mid] < x)
            lo = mid + 1;
        else
            hi = mid;
    }
    return lo;
}

static int bisect_right(const double *a, int n, double x)
{
    int lo = 0, hi = n;
    while (lo < hi) {
        int mid = (lo + hi) / 2;
        if (x < a[mid])
            hi = mid;
        else
            lo = mid + 1;
    }
    return lo;
}

/* the request in effect at t: the last one set at or before t - request_delay */
static double request_at(const Engine *g, double t)
{
    double t_q = t - g->request_delay + 1e-9;
    const double *rt = g->req_t + g->r0, *rv = g->req_v + g->r0;
    for (int i = g->n_req - 1; i >= 0; i--)
        if (rt[i] <= t_q)
            return rv[i];
    return g->n_req ? rv[0] : g->torque_request;
}

/* at each communication point: the delayed request in effect from now; the
 * requests no later query can reach are dropped (the last one before
 * t - request_delay stays: it answers every later query that none after it
 * does) */
static void after_advance(Engine *g)
{
    if (g->request_delay > 0.0 && g->n_req) {
        g->torque_request = request_at(g, g->t);
        double cut = g->t - g->request_delay;
        int k = 0;
        while (g->n_req - k > 1 && g->req_t[g->r0 + k + 1] < cut)
            k++;
        g->r0 += k;
        g->n_req -= k;
    }
}

/* the history's entries moved to the front of the arrays (between steps) */
static void compact_history(Engine *g)
{
    memmove(g->hist_t, g->hist_t + g->h0, (size_t)g->n_hist * sizeof(double));
    memmove(g->hist_m, g->hist_m + g->h0, (size_t)g->n_hist * sizeof(double));
    g->h0 = 0;
}

static int record(Engine *g, double t, double P_m, double N, ModelError *e)
{
    if (g->h0 + g->n_hist == HIST_CAP)
        return model_fail(e, "the engine's charge history is full (%d entries within the "
                          "induction-to-power delay): communication steps this short are not "
                          "supported by the native Engine; take steps of at least %.3g s",
                          HIST_CAP, 2.0 * (g->delay_angle / g->delay_min_speed + 4 * H_MAX) /
                          HIST_CAP);
    g->hist_t[g->h0 + g->n_hist] = t;
    g->hist_m[g->h0 + g->n_hist] = charge(g, P_m, N);
    g->n_hist++;
    double horizon = g->delay_angle / g->delay_min_speed + 4 * H_MAX;
    int cut = bisect_left(g->hist_t + g->h0, g->n_hist, t - horizon) - 1;
    if (cut > 0) {
        g->h0 += cut;
        g->n_hist -= cut;
    }
    return 0;
}

/* cylinder charge of the intake event at t_query (history, linear interpolation) */
static double charge_at(const Engine *g, double t_query, double P_m, double N)
{
    int n = g->n_hist;
    const double *ts = g->hist_t + g->h0, *ms = g->hist_m + g->h0;
    if (!n || t_query >= ts[n - 1])
        return charge(g, P_m, N);
    int i = bisect_right(ts, n, t_query);
    if (i == 0)
        return ms[0];
    double t0 = ts[i - 1], t1 = ts[i];
    double f = t1 > t0 ? (t_query - t0) / (t1 - t0) : 1.0;
    return ms[i - 1] + f * (ms[i] - ms[i - 1]);
}

static double charge_rate_at(const Engine *g, double t_query, double P_m, double N, double dP)
{
    (void)P_m;
    int n = g->n_hist;
    const double *ts = g->hist_t + g->h0, *ms = g->hist_m + g->h0;
    if (!n || t_query >= ts[n - 1])
        return charge(g, dP, N); /* the charge is linear in P_m */
    int i = bisect_right(ts, n, t_query);
    if (i == 0 || ts[i] <= ts[i - 1])
        return 0.0;
    return (ms[i] - ms[i - 1]) / (ts[i] - ts[i - 1]);
}

static int air_torque(const Engine *g, double t, double P_m, double N, double *T, ModelError *e)
{
    double m_a = charge_at(g, t - delay(g, N), P_m, N);
    if (brake_torque(g, m_a, N, fired_spark(g, g->spark, N, g->throttle), g->afr, g->throttle, T,
                     e))
        return 1;
    if (g->start)
        *T = *T + starter(g, N);
    return 0;
}

static double air_rate(const Engine *g, double t, double P_m, double N, double dP)
{
    double dm = charge_rate_at(g, t - delay(g, N), P_m, N, dP);
    return combustion_factor(g, N, g->throttle) *
           torque_per_charge(g, fired_spark(g, g->spark, N, g->throttle)) * dm;
}

static double lag(const Engine *g)
{
    return g->realizable ? g->retard_lag : g->request_lag;
}

/* (T_min, T_max) the realizable actuator can deliver now */
static int torque_range(const Engine *g, double t, double P_m, double N, const double *T_air_in,
                        double *lo, double *hi, ModelError *e)
{
    double T_air = 0.0, motoring = 0.0;
    if (T_air_in)
        T_air = *T_air_in;
    else if (air_torque(g, t, P_m, N, &T_air, e))
        return 1;
    if (motoring_torque(g, N, fired_spark(g, g->spark, N, g->throttle), g->afr, &motoring, e))
        return 1;
    double combustion = py_max(T_air - motoring, 0.0);
    *lo = T_air - (1.0 - g->retard_min_fraction) * combustion;
    *hi = T_air;
    return 0;
}

static double requested(const Engine *g, double T_lag)
{
    double T = lag(g) > 0.0 ? T_lag : g->torque_request;
    return py_min(py_max(T, g->request_min), g->request_max);
}

static double lag_rate(const Engine *g, double T_lag)
{
    double l = lag(g);
    if (l > 0.0)
        return (g->torque_request - T_lag) / l;
    return 0.0;
}

static int delivered_rate(const Engine *g, double t, double P_m, double N, double T_lag,
                          double dP, double *rate, ModelError *e)
{
    if (!g->request_active) {
        *rate = air_rate(g, t, P_m, N, dP);
        return 0;
    }
    double T = lag(g) > 0.0 ? T_lag : g->torque_request;
    if (!(g->request_min < T && T < g->request_max)) {
        *rate = 0.0;
        return 0;
    }
    if (g->realizable) {
        double lo, hi;
        if (torque_range(g, t, P_m, N, NULL, &lo, &hi, e))
            return 1;
        if (T >= hi) {
            *rate = air_rate(g, t, P_m, N, dP);
            return 0;
        }
        if (T <= lo) {
            *rate = g->retard_min_fraction * air_rate(g, t, P_m, N, dP);
            return 0;
        }
    }
    *rate = lag_rate(g, T_lag);
    return 0;
}

static int delivered(const Engine *g, double t, double P_m, double N, double T_lag,
                     const double *T_air, double *T_E, ModelError *e)
{
    if (!g->request_active) {
        if (T_air) {
            *T_E = *T_air;
            return 0;
        }
        return air_torque(g, t, P_m, N, T_E, e);
    }
    double T = requested(g, T_lag);
    if (g->realizable) {
        double lo, hi;
        if (torque_range(g, t, P_m, N, T_air, &lo, &hi, e))
            return 1;
        *T_E = py_min(py_max(T, lo), hi);
        return 0;
    }
    *T_E = T;
    return 0;
}

static double speed_at(const Engine *g, double t)
{
    return g->speed + g->acc * (t - g->t_in);
}

/* ---- the hybrid system ---------------------------------------------------- */
static int derivatives(void *ctx, double t, const double *x, const void *mode, double *dx,
                       ModelError *e)
{
    (void)mode;
    Engine *g = ctx;
    double N = speed_at(g, t), T_E, dP;
    if (delivered(g, t, x[0], N, x[1], NULL, &T_E, e))
        return 1;
    double u = idle_opening(g, x[3], N, g->throttle);
    if (dP_m(g, py_max(x[0], 0.0), g->throttle, N, u, &dP, e))
        return 1;
    dx[0] = dP;
    dx[1] = lag_rate(g, x[1]);
    dx[2] = T_E * N;
    dx[3] = idle_rate(g, x[3], N, g->throttle);
    dx[4] = port_flow(g, py_max(x[0], 0.0), N) / g->afr * fuel_factor(g, N, g->throttle);
    return 0;
}

static int select_mode(void *ctx, double t, const double *x, void *mode, ModelError *e)
{
    (void)ctx, (void)t, (void)x, (void)mode, (void)e;
    return 0;
}

static void guard_values(void *ctx, double t, const double *x, const void *mode, unsigned keys,
                         double *g)
{
    (void)ctx, (void)t, (void)x, (void)mode, (void)keys, (void)g;
}

static int on_event(void *ctx, double t, double *x, void *mode, unsigned keys, ModelError *e)
{
    (void)ctx, (void)t, (void)x, (void)mode, (void)keys, (void)e;
    return 0;
}

static int after_step(void *ctx, double t, const double *x, const void *mode, ModelError *e)
{
    (void)mode;
    Engine *g = ctx;
    return record(g, t, x[0], speed_at(g, t), e);
}

/* ---- model.h ------------------------------------------------------------------ */
int model_make(void *state, void *cache, const double *v, ModelError *e)
{
    (void)cache;
    Engine *g = state;
    memset(g, 0, sizeof *g);
    g->V_d = v[VR_engine_V_d];
    g->n_cyl = v[VR_engine_n_cyl];
    g->V_m = v[VR_engine_V_m];
    g->P_amb = v[VR_engine_P_amb];
    g->T_m = v[VR_engine_T_m];
    g->R_air = v[VR_engine_R_air];
    g->cho_hedrick = (int)v[VR_engine_throttle_model] ==
                     CHOICE_engine_throttle_model_cho_hedrick;
    g->throttle_max_flow = v[VR_engine_throttle_max_flow];
    g->throttle_flow[0] = v[VR_engine_throttle_flow_1];
    g->throttle_flow[1] = v[VR_engine_throttle_flow_2];
    g->throttle_flow[2] = v[VR_engine_throttle_flow_3];
    g->throttle_flow[3] = v[VR_engine_throttle_flow_4];
    g->eta_peak = v[VR_engine_eta_peak];
    g->eta_curv = v[VR_engine_eta_curv];
    g->N_eta_peak = v[VR_engine_N_eta_peak];
    g->eta_min = v[VR_engine_eta_min];
    g->delay_angle = v[VR_engine_delay_angle];
    g->delay_min_speed = v[VR_engine_delay_min_speed];
    g->c0 = v[VR_engine_c0];
    g->c_ma = v[VR_engine_c_ma];
    g->c_af = v[VR_engine_c_af];
    g->c_af2 = v[VR_engine_c_af2];
    g->c_sa = v[VR_engine_c_sa];
    g->c_sa2 = v[VR_engine_c_sa2];
    g->c_n = v[VR_engine_c_n];
    g->c_n2 = v[VR_engine_c_n2];
    g->c_nsa = v[VR_engine_c_nsa];
    g->c_sama = v[VR_engine_c_sama];
    g->c_sa2ma = v[VR_engine_c_sa2ma];
    g->throttle_max = v[VR_engine_throttle_max];
    g->realizable = (int)v[VR_engine_actuator] == CHOICE_engine_actuator_realizable;
    g->request_lag = v[VR_engine_request_lag];
    g->request_min = v[VR_engine_request_min];
    g->request_max = v[VR_engine_request_max];
    g->retard_min_fraction = v[VR_engine_retard_min_fraction];
    g->retard_lag = v[VR_engine_retard_lag];
    g->request_delay = v[VR_engine_request_delay];
    g->drag_speed = v[VR_engine_drag_speed];
    g->fire_speed = v[VR_engine_fire_speed];
    g->rev_limit = v[VR_engine_rev_limit];
    g->rev_cut = v[VR_engine_rev_cut];
    g->fuel_resume_speed = v[VR_engine_fuel_resume_speed];
    g->fuel_cut_speed = v[VR_engine_fuel_cut_speed];
    g->throttle_leak_flow = v[VR_engine_throttle_leak_flow];
    g->idle_decel_opening = v[VR_engine_idle_decel_opening];
    g->idle_decel_speed = v[VR_engine_idle_decel_speed];
    g->idle_speed = v[VR_engine_idle_speed];
    g->idle_max_flow = v[VR_engine_idle_max_flow];
    g->idle_throttle = v[VR_engine_idle_throttle];
    g->idle_base = v[VR_engine_idle_base];
    g->idle_kp = v[VR_engine_idle_kp];
    g->idle_spark_retard = v[VR_engine_idle_spark_retard];
    g->idle_spark_gain = v[VR_engine_idle_spark_gain];
    g->idle_ki = v[VR_engine_idle_ki];
    g->starter_torque = v[VR_engine_starter_torque];
    g->starter_speed = v[VR_engine_starter_speed];
    g->k_m = g->R_air * g->T_m / g->V_m;
    /* EngineCore._engine_init */
    g->throttle = 0.0;
    g->spark = v[VR_engine_spark_advance];
    g->afr = v[VR_engine_air_fuel_ratio];
    /* EngineModel.__init__ */
    double speed0 = v[VR_initial_engine_speed], throttle0 = v[VR_initial_throttle];
    if (!isfinite(speed0))
        return not_finite(e, "engine speed", speed0);
    g->speed = speed0;
    if (!isfinite(throttle0))
        return not_finite(e, "throttle", throttle0);
    if (throttle0 < 0.0 || throttle0 > g->throttle_max)
        return out_of_range(e, "throttle", throttle0, 0.0, g->throttle_max);
    g->throttle = throttle0;
    double P;
    if (steady_manifold_pressure(g, g->throttle, g->speed, &P, e))
        return 1;
    g->x[0] = P;
    return 0;
}

void model_set_time(void *state, double t)
{
    ((Engine *)state)->t = t;
}

int model_apply_inputs(void *state, void *cache, const double *v, ModelError *e)
{
    (void)cache;
    Engine *g = state;
    char r[32];
    /* EngineModel.set_inputs, in its order of checks */
    g->speed = v[VR_engine_speed];
    g->acc = v[VR_engine_acceleration];
    g->start = v[VR_start] != 0.0;
    double th = v[VR_throttle];
    if (th < 0.0 || th > g->throttle_max)
        return out_of_range(e, "throttle", th, 0.0, g->throttle_max);
    g->throttle = th;
    g->spark = v[VR_spark_advance];
    g->afr = v[VR_air_fuel_ratio];
    if (g->afr <= 0.0)
        return model_fail(e, "air-fuel ratio must be positive, got %s", repr_double(g->afr, r));
    double req = v[VR_torque_request];
    if (g->request_delay > 0.0) {
        double t = g->t;
        int last = g->r0 + g->n_req - 1;
        if (g->n_req && g->req_t[last] == t)
            g->req_v[last] = req;
        else {
            if (g->r0 + g->n_req == REQ_CAP) { /* (between steps: moved to the front) */
                memmove(g->req_t, g->req_t + g->r0, (size_t)g->n_req * sizeof(double));
                memmove(g->req_v, g->req_v + g->r0, (size_t)g->n_req * sizeof(double));
                g->r0 = 0;
            }
            if (g->n_req == REQ_CAP)
                return model_fail(e, "more than %d torque requests within engine.request_delay "
                                  "= %g s: take longer communication steps", REQ_CAP,
                                  g->request_delay);
            g->req_t[g->r0 + g->n_req] = t;
            g->req_v[g->r0 + g->n_req] = req;
            g->n_req++;
        }
        g->torque_request = request_at(g, t);
    } else
        g->torque_request = req;
    g->request_active = v[VR_torque_request_active] != 0.0;
    g->t_in = g->t; /* the inputs apply from now */
    return 0;
}

int model_initialize(void *state, void *cache, ModelError *e)
{
    (void)cache;
    Engine *g = state;
    g->x[1] = g->torque_request;
    g->t_in = g->t;
    return record(g, g->t, g->x[0], g->speed, e);
}

int model_step(void *state, void *cache, double h, ModelError *e)
{
    (void)cache;
    Engine *g = state;
    int mode = 0;
    if (g->h0 + g->n_hist + internal_steps(h) >= HIST_CAP) /* room for this step's entries */
        compact_history(g);
    unsigned char backup[ENGINE_SCALARS];
    memcpy(backup, g, ENGINE_SCALARS);
    HybridSystem s = {5, g, derivatives, select_mode, NULL, guard_values, on_event, after_step};
    double t0 = g->t;
    g->t_in = t0;
    if (hybrid_advance(&s, t0, h, g->x, &mode, e)) {
        memcpy(g, backup, ENGINE_SCALARS);
        return 1;
    }
    g->t = t0 + h;
    after_advance(g);
    return 0;
}

int model_outputs(void *state, void *cache, const double *v, double *out, ModelError *e)
{
    (void)cache, (void)v;
    Engine *g = state;
    double P_m = g->x[0], N = speed_at(g, g->t);
    double u = idle_opening(g, g->x[3], N, g->throttle), dP, T_air, lo, hi, T_E, rate;
    if (dP_m(g, py_max(P_m, 0.0), g->throttle, N, u, &dP, e) ||
        air_torque(g, g->t, P_m, N, &T_air, e) ||
        torque_range(g, g->t, P_m, N, &T_air, &lo, &hi, e) ||
        delivered(g, g->t, P_m, N, g->x[1], &T_air, &T_E, e) ||
        delivered_rate(g, g->t, P_m, N, g->x[1], dP, &rate, e))
        return 1;
    out[VR_engine_torque] = T_E;
    out[VR_torque_max] = hi;
    out[VR_torque_min] = lo;
    out[VR_request_limited] =
        g->request_active && T_E != (lag(g) > 0.0 ? g->x[1] : g->torque_request);
    out[VR_engine_torque_rate] = rate;
    out[VR_manifold_pressure] = P_m;
    out[VR_air_charge] = charge(g, P_m, N);
    out[VR_fuel_rate] = port_flow(g, P_m, N) / g->afr * fuel_factor(g, N, g->throttle); /* EnginePhysics.fuel_rate */
    out[VR_engine_work] = g->x[2];
    out[VR_fuel_used] = g->x[4];
    out[VR_idle_air] = u;
    out[VR_stalled] = N < 0.5 * g->fire_speed;
    return 0;
}

/* torque_max and torque_min for the engine speed, spark, mixture and starter
 * given now (EngineModel.limits_at), without applying the other inputs */
int model_live(void *state, void *cache, const double *v, unsigned vr, double age, double *x,
               ModelError *e)
{
    (void)cache, (void)age;
    Engine *g = state;
    double spark = g->spark, afr = g->afr, lo, hi;
    int start = g->start;
    g->spark = v[VR_spark_advance];
    g->afr = v[VR_air_fuel_ratio];
    g->start = v[VR_start] != 0.0;
    int bad = torque_range(g, g->t, g->x[0], v[VR_engine_speed], NULL, &lo, &hi, e);
    g->spark = spark, g->afr = afr, g->start = start;
    if (bad)
        return 1;
    if (vr == VR_torque_max)
        *x = hi;
    else if (vr == VR_torque_min)
        *x = lo;
    else
        return model_fail(e, "%s is not a live output", VARS[vr].name);
    return 0;
}
