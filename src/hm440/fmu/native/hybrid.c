/* hybrid.c: the C twin of hm440/integrate.py (see hybrid.h), operation by
 * operation. */
#include "common.h"

#include <stdio.h>
#include <string.h>

#include "hybrid.h"

int rk4(const HybridSystem *s, double t, const double *x, const void *mode, double h,
        double *out, ModelError *e)
{
    double k1[HYBRID_MAX_STATES], k2[HYBRID_MAX_STATES], k3[HYBRID_MAX_STATES],
        k4[HYBRID_MAX_STATES], xs[HYBRID_MAX_STATES];
    int n = s->n;
    if (s->derivatives(s->ctx, t, x, mode, k1, e))
        return 1;
    for (int i = 0; i < n; i++)
        xs[i] = x[i] + 0.5 * h * k1[i];
    if (s->derivatives(s->ctx, t + 0.5 * h, xs, mode, k2, e))
        return 1;
    for (int i = 0; i < n; i++)
        xs[i] = x[i] + 0.5 * h * k2[i];
    if (s->derivatives(s->ctx, t + 0.5 * h, xs, mode, k3, e))
        return 1;
    for (int i = 0; i < n; i++)
        xs[i] = x[i] + h * k3[i];
    if (s->derivatives(s->ctx, t + h, xs, mode, k4, e))
        return 1;
    for (int i = 0; i < n; i++)
        out[i] = x[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    return 0;
}

int all_finite(const double *x, int n)
{
    for (int i = 0; i < n; i++)
        if (!isfinite(x[i]))
            return 0;
    return 1;
}

static int crossed(double g0, double g1)
{
    return g1 == 0.0 || ((g0 > 0.0) != (g1 > 0.0));
}

/* fraction tau in (0, 1] of the step just past the zero of guard `key` */
static int locate(const HybridSystem *s, double t, const double *x, const void *mode, double h,
                  int key, double g0, double g1, double *tau_out, ModelError *e)
{
    double lo = 0.0, hi = 1.0, f_lo = g0, f_hi = g1;
    int side = 0;
    double xt[HYBRID_MAX_STATES], g[HYBRID_MAX_GUARDS];
    for (int it = 0; it < 200; it++) {
        if ((hi - lo) * h <= EVENT_TIME_TOL || f_hi == 0.0)
            break;
        double tau = f_hi != f_lo ? hi - f_hi * (hi - lo) / (f_hi - f_lo) : 0.5 * (lo + hi);
        if (!(lo < tau && tau < hi))
            tau = 0.5 * (lo + hi);
        if (rk4(s, t, x, mode, tau * h, xt, e))
            return 1;
        s->guard_values(s->ctx, t + tau * h, xt, mode, 1u << key, g);
        double f = g[key];
        if (crossed(g0, f)) {
            hi = tau, f_hi = f;
            if (side == -1)
                f_lo *= 0.5;
            side = -1;
        } else {
            lo = tau, f_lo = f;
            if (side == 1)
                f_hi *= 0.5;
            side = 1;
        }
    }
    *tau_out = hi;
    return 0;
}

/* mode scratch: the largest mode of the models */
#define MAX_MODE 64

int hybrid_step(const HybridSystem *s, double t, double *x, void *mode, double h,
                ModelError *e)
{
    if (!(h > 0.0 && isfinite(h))) {
        char r[32];
        return model_fail(e, "step size must be positive and finite, got %s",
                          repr_double(h, r));
    }
    double t_end = t + h;
    double x1[HYBRID_MAX_STATES], xt[HYBRID_MAX_STATES];
    double g0[HYBRID_MAX_GUARDS], g1[HYBRID_MAX_GUARDS], gt[HYBRID_MAX_GUARDS];
    double taus[HYBRID_MAX_GUARDS];
    int n = s->n;
    for (int ev = 0; ev < MAX_EVENTS_PER_STEP; ev++) {
        double rem = t_end - t;
        if (s->select_mode(s->ctx, t, x, mode, e))
            return 1;
        unsigned keys0 = s->guards ? s->guards(s->ctx, t, x, mode, g0) : 0u;
        if (rk4(s, t, x, mode, rem, x1, e))
            return 1;
        if (!all_finite(x1, n))
            return model_fail(e, "non-finite state at t = %.6f s", t + rem);
        unsigned cross = 0;
        if (keys0) {
            s->guard_values(s->ctx, t + rem, x1, mode, keys0, g1);
            for (int k = 0; k < HYBRID_MAX_GUARDS; k++)
                if ((keys0 >> k & 1u) && crossed(g0[k], g1[k]))
                    cross |= 1u << k;
        }
        if (!cross) {
            memcpy(x, x1, (size_t)n * sizeof *x);
            if (s->after_step && s->after_step(s->ctx, t_end, x, mode, e))
                return 1;
            return 0;
        }
        double tau = INFINITY;
        for (int k = 0; k < HYBRID_MAX_GUARDS; k++)
            if (cross >> k & 1u) {
                if (locate(s, t, x, mode, rem, k, g0[k], g1[k], &taus[k], e))
                    return 1;
                if (taus[k] < tau)
                    tau = taus[k];
            }
        if (tau < 1.0) {
            if (rk4(s, t, x, mode, tau * rem, xt, e))
                return 1;
        } else
            memcpy(xt, x1, (size_t)n * sizeof *xt);
        double t_ev = tau >= 1.0 ? t_end : t + tau * rem;
        s->guard_values(s->ctx, t_ev, xt, mode, cross, gt);
        unsigned keys = 0;
        for (int k = 0; k < HYBRID_MAX_GUARDS; k++)
            if ((cross >> k & 1u) && (taus[k] <= tau || crossed(g0[k], gt[k])))
                keys |= 1u << k;
        memcpy(x, xt, (size_t)n * sizeof *x);
        if (s->on_event(s->ctx, t_ev, x, mode, keys, e))
            return 1;
        t = t_ev;
        if (t_end - t <= EVENT_TIME_TOL) {
            if (s->after_step && s->after_step(s->ctx, t_end, x, mode, e))
                return 1;
            return 0;
        }
        if (s->after_step && s->after_step(s->ctx, t, x, mode, e))
            return 1;
    }
    return model_fail(e, "more than %d events in one step at t = %.6f s", MAX_EVENTS_PER_STEP,
                      t);
}

int substeps(double h, double h_max)
{
    double n = ceil(h / h_max - 1e-9);
    return n > 1.0 ? (int)n : 1;
}

int internal_steps(double h)
{
    return h == H_MAX ? 1 : substeps(h, H_MAX);
}

int hybrid_advance(const HybridSystem *s, double t0, double h, double *x, void *mode,
                   ModelError *e)
{
    int n = internal_steps(h);
    double hs = h / n;
    for (int i = 0; i < n; i++)
        if (hybrid_step(s, t0 + i * hs, x, mode, hs, e))
            return 1;
    if (!all_finite(x, s->n))
        return model_fail(e, "non-finite state at t = %.6f s", t0 + h);
    return 0;
}

int check_speeds(const double *x, int n, double t, double limit, ModelError *e)
{
    int worst = 0;
    for (int i = 1; i < n; i++)
        if (fabs(x[i]) > fabs(x[worst]))
            worst = i;
    if (!(fabs(x[worst]) > limit))
        return 0;
    char r[32];
    snprintf(r, sizeof r, "%.6g", x[worst]);
    return model_fail(e, "a speed of %s rad/s at t = %.6f s is beyond the physical limit %g rad/s "
                      "(an input out of all scale?)", r, t, limit);
}
