/* hybrid.h: fixed-step RK4 for hybrid (mode-switching) systems, the C twin
 * of hm440/integrate.py (and the stepping loop of hm440/models/base.py).
 *
 * The mode is decided at the start of each step and frozen within it; a
 * guard (a slip speed) that changes sign inside the step is an event: the
 * step is cut at the crossing (Illinois regula falsi on the RK4 step
 * length), the system's event handler runs there, the mode is decided again
 * and the rest of the step is taken.
 */
#ifndef HM440_HYBRID_H
#define HM440_HYBRID_H

#include "model.h"

#define HYBRID_MAX_STATES 32
#define HYBRID_MAX_GUARDS 8
/* the crossing is located to this fraction of a second */
#define EVENT_TIME_TOL 1e-13
#define MAX_EVENTS_PER_STEP 64
/* s: the longest internal step (base.H_MAX) */
#define H_MAX 1e-3

/* A hybrid system: n states, a mode of mode_size bytes (compared bytewise).
 * Guards are numbered 0..HYBRID_MAX_GUARDS-1 in the order the Python
 * system's guards dict lists them; a mask says which exist. */
typedef struct {
    int n;
    void *ctx;
    /* dx/dt with the mode frozen */
    int (*derivatives)(void *ctx, double t, const double *x, const void *mode, double *dx,
                       ModelError *e);
    /* the mode at a step start (mode: in the previous, out the new) */
    int (*select_mode)(void *ctx, double t, const double *x, void *mode, ModelError *e);
    /* the guards at a step start: their mask, values in g[key]; NULL: none */
    unsigned (*guards)(void *ctx, double t, const double *x, const void *mode, double *g);
    /* the guards `keys` at (t, x) */
    void (*guard_values)(void *ctx, double t, const double *x, const void *mode, unsigned keys,
                         double *g);
    /* x and mode after the events `keys` at t */
    int (*on_event)(void *ctx, double t, double *x, void *mode, unsigned keys, ModelError *e);
    /* bookkeeping at each (sub)step end; NULL: none */
    int (*after_step)(void *ctx, double t, const double *x, const void *mode, ModelError *e);
} HybridSystem;

/* one RK4 step of h (integrate.rk4) */
int rk4(const HybridSystem *s, double t, const double *x, const void *mode, double h,
        double *out, ModelError *e);
/* advance by h with events (integrate.hybrid_step); x and mode in place */
int hybrid_step(const HybridSystem *s, double t, double *x, void *mode, double h,
                ModelError *e);
/* number of equal internal steps of at most h_max in h (integrate.substeps) */
int substeps(double h, double h_max);
/* the internal steps of a communication step h (models.base.Hybrid.advance) */
int internal_steps(double h);
/* a communication step of h from t0 in internal_steps(h) equal steps, x and mode in
 * place (the loop of models.base.Hybrid.advance); 1 with e set when a step fails or
 * ends in a non-finite state (the caller restores its state) */
int hybrid_advance(const HybridSystem *s, double t0, double h, double *x, void *mode,
                   ModelError *e);
/* every speed x[0..n) within +-limit at t (the speed slots of Hybrid.advance); 1 with e
 * set naming the largest */
int check_speeds(const double *x, int n, double t, double limit, ModelError *e);
/* every value finite (integrate.all_finite) */
int all_finite(const double *x, int n);

#endif
