/* model.h: what a model file (engine.c, transmission.c, driveline.c) gives the
 * generic FMI 2.0 co-simulation layer (fmi2Functions.c), the way the Modelica
 * Reference-FMUs separate fmi2Functions.c from a model's model.c.
 *
 * The layer owns the FMI state machine, the value references, every range
 * check, logging, FMU states and their serialization.  A model owns its
 * physics state: one plain struct (no pointers) that the layer copies for an
 * FMU state, plus an optional cache that can always be rebuilt from the
 * parameters (never part of a state).
 *
 * Values: every input and parameter is a double in vals[value reference]
 * (Integers, Booleans and the index of a String parameter's choice too);
 * an evaluation writes every output at out[value reference].
 */
#ifndef HM440_MODEL_H
#define HM440_MODEL_H

#include <stddef.h>

#include "common.h"

typedef enum { VT_REAL, VT_INTEGER, VT_BOOLEAN, VT_STRING } VarType;
typedef enum { VC_INPUT, VC_OUTPUT, VC_PARAMETER } VarCausality;

typedef struct {
    const char *name;
    VarType type;
    VarCausality causality;
    const char *unit;  /* "" when none */
    double start;      /* String parameter: index of its start value in choices */
    /* inputs and parameters: a valid value lies in [lo, hi] ("range") or is any
     * finite value (has_range = 0); a Real parameter whose start is infinite
     * also takes that value */
    int has_range;
    double lo, hi;
    /* outputs: evaluated on its own, with the inputs given now (live), and so
     * even in initialization mode (live_init) */
    int live, live_init;
    int n_choices;
    const char *const *choices;
} VarInfo;

/* a model's error: the message the layer logs (with fmi2Error) */
typedef struct {
    char msg[768];
} ModelError;

int model_fail(ModelError *e, const char *fmt, ...) HM440_PRINTF(2, 3);

/* Python's repr() of a double ("95.0", "1e-09", "inf"), for messages that read
 * as the Python model's */
const char *repr_double(double x, char buf[32]);

/* ---- what each model file defines ---------------------------------------- */
/* the model's physics state, a plain struct: its size */
extern const size_t MODEL_STATE_SIZE;
/* its cache (rebuilt from the parameters, never saved with a state): its size */
extern const size_t MODEL_CACHE_SIZE;

/* Build the model from the parameters (vals): model_make of the Python
 * model's constructor.  Nonzero with e set when a parameter is out of range. */
int model_make(void *state, void *cache, const double *vals, ModelError *e);
/* the inputs (vals) applied at the model's time: set_inputs */
int model_apply_inputs(void *state, void *cache, const double *vals, ModelError *e);
/* the model's clock set to the FMU's (at fmi2ExitInitializationMode) */
void model_set_time(void *state, double t);
/* initialize (the first mode, the first history entries) */
int model_initialize(void *state, void *cache, ModelError *e);
/* one communication step of h from the model's time; on failure the state is
 * as before the call */
int model_step(void *state, void *cache, double h, ModelError *e);
/* every output at out[vr] (the live ones too) */
int model_outputs(void *state, void *cache, const double *vals, double *out, ModelError *e);
/* one live output (VarInfo.live) with the inputs vals given now; age: how old
 * the inputs are (s), see the layer's input_age */
int model_live(void *state, void *cache, const double *vals, unsigned vr, double age,
               double *x, ModelError *e);
/* the model reads how old its inputs are (only the Transmission does) */
extern const int MODEL_USES_INPUT_AGE;

#endif
