/* The FMI 2.0 co-simulation layer of the native HM440 plant FMUs: one file for
 * all three (Engine, Transmission, Driveline), apart from the models (the
 * Modelica Reference-FMUs' layout: fmi2Functions.c apart from model.c).
 *
 * What it does, for any model behind model.h:
 * - the co-simulation state machine of FMI 2.0 (section 4.2.4) as one table
 *   of allowed calls per state (ALLOWED in interface.h, generated from the
 *   table the Python FMUs use);
 * - value references, types and ranges from the variable table (VARS in
 *   interface.h, generated from hm440.fmu.interfaces): every set is checked
 *   and all or nothing, parameters are fixed after initialization;
 * - outputs: evaluated once per point and served until an input changes
 *   (with feedthrough) or the next step; never a non-finite value under OK;
 * - steps: a bad size or time is refused, a failed model step keeps the last
 *   good state and puts the instance in the error state;
 * - FMU states: a copy of the instance's plain data (no pointers), their
 *   serialization with a magic header, the GUID and a checksum; reset.
 * It follows, call by call, what the Python FMUs do (hm440/fmu/slave.py and
 * bridge.py): tests run both builds side by side.
 */
#include "common.h"

#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi/fmi2Functions.h"
#include "interface.h"
#include "model.h"

/* ---- messages ---------------------------------------------------------- */
int model_fail(ModelError *e, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(e->msg, sizeof e->msg, fmt, ap);
    va_end(ap);
    return 1;
}

const char *repr_double(double x, char buf[32])
{
    if (isnan(x))
        return strcpy(buf, "nan");
    if (isinf(x))
        return strcpy(buf, x > 0 ? "inf" : "-inf");
    /* the shortest digits that read back as x, then Python's layout: fixed
     * notation for exponents -4..15, else d.ddde+XX */
    char e[40];
    int p;
    for (p = 1; p <= 17; p++) {
        snprintf(e, sizeof e, "%.*e", p - 1, x);
        if (strtod(e, NULL) == x)
            break;
    }
    char digits[24];
    int nd = 0, neg = e[0] == '-';
    const char *s = e + neg;
    for (; *s && *s != 'e'; s++)
        if (*s >= '0' && *s <= '9')
            digits[nd++] = *s;
    digits[nd] = 0;
    while (nd > 1 && digits[nd - 1] == '0')
        digits[--nd] = 0;
    int exp10 = atoi(s + 1);
    char *o = buf;
    if (neg)
        *o++ = '-';
    if (exp10 >= -4 && exp10 < 16) {
        if (exp10 < 0) {
            o += sprintf(o, "0.");
            for (int i = -1; i > exp10; i--)
                *o++ = '0';
            o += sprintf(o, "%s", digits);
        } else {
            for (int i = 0; i <= exp10; i++)
                *o++ = i < nd ? digits[i] : '0';
            *o++ = '.';
            if (nd > exp10 + 1)
                o += sprintf(o, "%s", digits + exp10 + 1);
            else
                *o++ = '0';
        }
        *o = 0;
    } else {
        *o++ = digits[0];
        if (nd > 1) {
            *o++ = '.';
            o += sprintf(o, "%s", digits + 1);
        }
        sprintf(o, "e%c%02d", exp10 < 0 ? '-' : '+', exp10 < 0 ? -exp10 : exp10);
    }
    return buf;
}

/* Python's "%g" of a float (the ranges in messages) */
static const char *g_double(double x, char buf[32])
{
    if (isinf(x))
        return strcpy(buf, x > 0 ? "inf" : "-inf");
    snprintf(buf, 32, "%g", x);
    return buf;
}

/* ---- the instance ------------------------------------------------------ */
typedef enum { S_INSTANTIATED, S_INIT, S_STEP_COMPLETE, S_TERMINATED, S_ERROR } FmiState;
static const char *const STATE_NAMES[] = {"instantiated", "initializationMode", "stepComplete",
                                          "terminated", "error"};

/* The instance's plain data: everything an FMU state saves. */
typedef struct {
    FmiState state;
    int made;          /* the model was built from the current parameters */
    int run;           /* the slave's run phase (initialization ended) */
    double t;          /* the FMU's time */
    double u_time;     /* FMU time at which an input was last set */
    double h_last;     /* the last step size (0: none yet) */
    int u_dirty;       /* an input was set since the last step */
    int u_applied;     /* the model holds the inputs vals */
    double vals[N_VARS];
} Data;

typedef struct {
    int64_t id;
    unsigned char *blob; /* Data, then the model's state */
} State;

typedef struct {
    fmi2CallbackLogger logger;
    fmi2ComponentEnvironment env;
    char *name;
    int logging_on;
    Data d;
    unsigned char *model; /* MODEL_STATE_SIZE */
    unsigned char *cache; /* MODEL_CACHE_SIZE */
    /* the evaluated outputs (valid while out_valid) */
    int out_valid;
    double out[N_VARS];
    int age_warned;
    State **states;
    size_t nstates, capstates;
    int64_t next_id;
} Comp;

#define BLOB_SIZE (sizeof(Data) + MODEL_STATE_SIZE)

static void logv(Comp *c, fmi2Status st, const char *fmt, va_list ap)
{
    if (!c || !c->logger)
        return;
    if (st == fmi2OK && !c->logging_on)
        return;
    static const char *const cats[] = {"logAll", "logStatusWarning", "logStatusDiscard",
                                       "logStatusError", "logStatusFatal", "logAll"};
    char msg[2048], esc[4096];
    vsnprintf(msg, sizeof msg, fmt, ap);
    /* the logger takes a printf format (and hosts such as fmpy pass it on
     * without formatting): the message itself, its '%' escaped */
    size_t k = 0;
    for (const char *p = msg; *p && k < sizeof esc - 2; p++) {
        esc[k++] = *p;
        if (*p == '%')
            esc[k++] = '%';
    }
    esc[k] = 0;
    c->logger(c->env, c->name, st, cats[st <= fmi2Fatal ? st : 5], esc);
}

static void logf_(Comp *c, fmi2Status st, const char *fmt, ...) HM440_PRINTF(3, 4);
static void logf_(Comp *c, fmi2Status st, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    logv(c, st, fmt, ap);
    va_end(ap);
}

static fmi2Status refuse(Comp *c, const char *fmt, ...) HM440_PRINTF(2, 3);
static fmi2Status refuse(Comp *c, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    logv(c, fmi2Error, fmt, ap);
    va_end(ap);
    return fmi2Error;
}

/* the state machine: is `call` allowed now?  (refused with the reason) */
static int allowed(Comp *c, int call)
{
    if (ALLOWED[call] & (1u << c->d.state))
        return 1;
    logf_(c, fmi2Error, "%s is not allowed in state %s (FMI 2.0, section 4.2.4)",
          CALL_NAMES[call], STATE_NAMES[c->d.state]);
    return 0;
}

#define COMP(c)                                                                           \
    Comp *c = (Comp *)c_;                                                                 \
    if (!c)                                                                               \
        return fmi2Error

static void defaults(Comp *c)
{
    memset(&c->d, 0, sizeof c->d);
    c->d.state = S_INSTANTIATED;
    for (unsigned vr = 0; vr < N_VARS; vr++)
        c->d.vals[vr] = VARS[vr].causality == VC_OUTPUT ? 0.0 : VARS[vr].start;
    c->d.u_dirty = 1;
    c->out_valid = 0;
    c->age_warned = 0;
}

/* every parameter within its physical range (params.check): 0, or 1 with
 * each one that is not named in e */
static int check_params(const double *vals, ModelError *e)
{
    int bad = 0;
    size_t n = 0;
    for (int i = 0; i < N_PARAM_CHECKS; i++) {
        const ParamCheck *k = &PARAM_CHECKS[i];
        double v = vals[k->vr];
        char r[32], a[32], b[32];
        const char *what = NULL;
        char text[256];
        if (isnan(v))
            what = "must be a number";
        else if ((k->open_lo ? v <= k->lo : v < k->lo) || v > k->hi) {
            snprintf(text, sizeof text, "must lie in %s%s, %s]", k->open_lo ? "(" : "[",
                     g_double(k->lo, a), g_double(k->hi, b));
            what = text;
        }
        if (!what)
            continue;
        if (VARS[k->vr].type == VT_INTEGER)
            snprintf(r, sizeof r, "%.0f", v);
        else
            repr_double(v, r);
        n += (size_t)snprintf(e->msg + n, n < sizeof e->msg ? sizeof e->msg - n : 0, "%s%s = %s: %s",
                              bad ? "; " : "parameters out of range: ", VARS[k->vr].name, r, what);
        if (n >= sizeof e->msg)
            n = sizeof e->msg - 1;
        bad = 1;
    }
    return bad;
}

/* the model built from the parameters if it is not (the slave's _ensure_model) */
static int ensure_model(Comp *c, ModelError *e)
{
    if (c->d.made)
        return 0;
    if (check_params(c->d.vals, e))
        return 1;
    memset(c->model, 0, MODEL_STATE_SIZE);
    memset(c->cache, 0, MODEL_CACHE_SIZE ? MODEL_CACHE_SIZE : 1);
    if (model_make(c->model, c->cache, c->d.vals, e))
        return 1;
    c->d.made = 1;
    c->out_valid = 0;
    c->d.u_applied = 0;
    return 0;
}

/* ---- values ---------------------------------------------------------------- */
/* Is x a valid value of variable vr?  0, or 1 with the reason in why. */
static int invalid(unsigned vr, double x, char *why, size_t n)
{
    const VarInfo *v = &VARS[vr];
    char a[32], b[32], r[32];
    if (v->type == VT_BOOLEAN)
        return 0;
    if (v->type == VT_REAL && !isfinite(x) && !(v->causality == VC_PARAMETER && x == v->start)) {
        snprintf(why, n, "%s: must be finite, got %s", v->name, repr_double(x, r));
        return 1;
    }
    if (!v->has_range || (v->lo <= x && x <= v->hi))
        return 0;
    char unit[40] = "";
    if (v->unit[0] && strcmp(v->unit, "1") != 0)
        snprintf(unit, sizeof unit, " %s", v->unit);
    if (v->type == VT_INTEGER)
        snprintf(r, sizeof r, "%.0f", x);
    else
        repr_double(x, r);
    if (v->lo == 0.0 && x < 0.0)
        snprintf(why, n, "%s: must not be negative, got %s%s (range [0, %s])", v->name, r, unit,
                 g_double(v->hi, b));
    else
        snprintf(why, n, "%s: must lie in [%s, %s]%s, got %s", v->name, g_double(v->lo, a),
                 g_double(v->hi, b), unit, r);
    return 1;
}

/* inputs were set now (changed: a value differs from before): the slave's _stored */
static void stored(Comp *c, int changed)
{
    c->d.u_time = c->d.t;
    c->d.u_dirty = 1;
    if (changed) {
        c->d.u_applied = 0;
        if (MODEL_FEEDTHROUGH || !c->d.run)
            c->out_valid = 0;
    }
}

/* Are vr[0..nvr) value references of variables of `type`?  (refused, naming the
 * first that is not) */
static int refs_ok(Comp *c, VarType type, const fmi2ValueReference vr[], size_t nvr,
                   const void *values, const char *fn)
{
    if (nvr && (!vr || !values)) {
        refuse(c, "%s: NULL array of %zu values", fn, nvr);
        return 0;
    }
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= N_VARS) {
            refuse(c, "fmi2Get/Set%s: unknown value reference %u", fn + 7, vr[i]);
            return 0;
        }
        if (VARS[vr[i]].type != type) {
            refuse(c, "fmi2Get/Set%s: value reference %u (%s) is a %s", fn + 7, vr[i],
                   VARS[vr[i]].name, TYPE_NAMES[VARS[vr[i]].type]);
            return 0;
        }
    }
    return 1;
}

static fmi2Status set_values(Comp *c, VarType type, const fmi2ValueReference vr[], size_t nvr,
                             const double *x, const char *fn)
{
    if (!allowed(c, CALL_SET) || !refs_ok(c, type, vr, nvr, x, fn))
        return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        const VarInfo *v = &VARS[vr[i]];
        char why[512];
        if (v->causality == VC_OUTPUT)
            return refuse(c, "%s: %s is an output; it cannot be set", fn, v->name);
        if (v->causality == VC_PARAMETER && c->d.state != S_INSTANTIATED &&
            c->d.state != S_INIT)
            return refuse(c, "%s: %s is a fixed parameter; set it before "
                          "fmi2ExitInitializationMode (or after fmi2Reset). Nothing was changed",
                          fn, v->name);
        if (invalid(vr[i], x[i], why, sizeof why))
            return refuse(c, "%s: refused %s; nothing was changed", fn, why);
    }
    int changed = 0, inputs = 0;
    for (size_t i = 0; i < nvr; i++) {
        const VarInfo *v = &VARS[vr[i]];
        if (v->causality == VC_PARAMETER) {
            c->d.vals[vr[i]] = x[i];
            c->d.made = 0;
            c->out_valid = 0;
        } else {
            inputs = 1;
            if (c->d.vals[vr[i]] != x[i])
                changed = 1;
            c->d.vals[vr[i]] = x[i];
        }
    }
    if (inputs)
        stored(c, changed);
    return fmi2OK;
}

/* e: output vr's value x is not finite */
static int non_finite(const Comp *c, unsigned vr, double x, ModelError *e)
{
    char r[32], t[32];
    return model_fail(e, "%s = %s at t = %s s is not finite (an input or parameter beyond this "
                      "model's scale?)", VARS[vr].name, repr_double(x, r), repr_double(c->d.t, t));
}

/* the outputs evaluated into c->out (the slave's _evaluate and _checked_outputs) */
static int evaluate(Comp *c, ModelError *e)
{
    if (ensure_model(c, e))
        return 1;
    if (!c->d.run || (MODEL_FEEDTHROUGH && c->d.u_dirty)) {
        if (model_apply_inputs(c->model, c->cache, c->d.vals, e))
            return 1;
        c->d.u_applied = 1;
    }
    if (model_outputs(c->model, c->cache, c->d.vals, c->out, e))
        return 1;
    for (unsigned vr = 0; vr < N_VARS; vr++)
        if (VARS[vr].causality == VC_OUTPUT && !isfinite(c->out[vr]))
            return non_finite(c, vr, c->out[vr], e);
    c->out_valid = 1;
    return 0;
}

/* how old the inputs are (the slave's _input_age): 0 when set at this point,
 * a step when set before the last fmi2DoStep; inputs older than 2.5 steps
 * are not being updated: taken as current, said once as information */
static double input_age(Comp *c)
{
    double age = c->d.t - c->d.u_time;
    if (!(age > 0.0))
        age = 0.0;
    if (c->d.h_last > 0.0 && age > 2.5 * c->d.h_last) {
        if (!c->age_warned) {
            char r[32];
            snprintf(r, sizeof r, "%.6g", age);
            logf_(c, fmi2OK, "inputs not set for %s s: taken as current (no prediction over "
                  "their age)", r);
            c->age_warned = 1;
        }
        return 0.0;
    }
    return age;
}

/* one output's value (the slave's _output); nonzero with e set on failure */
static int output(Comp *c, unsigned vr, double *x, ModelError *e)
{
    const VarInfo *v = &VARS[vr];
    if (v->live && (c->d.run || (v->live_init && c->d.state != S_INSTANTIATED))) {
        if (ensure_model(c, e))
            return 1;
        double age = MODEL_USES_INPUT_AGE ? input_age(c) : 0.0;
        if (model_live(c->model, c->cache, c->d.vals, vr, age, x, e))
            return 1;
        return isfinite(*x) ? 0 : non_finite(c, vr, *x, e);
    }
    if (!c->out_valid && evaluate(c, e))
        return 1;
    *x = c->out[vr];
    return 0;
}

static fmi2Status get_values(Comp *c, VarType type, const fmi2ValueReference vr[], size_t nvr,
                             double *x, const char *fn)
{
    if (!allowed(c, CALL_GET) || !refs_ok(c, type, vr, nvr, x, fn))
        return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        const VarInfo *v = &VARS[vr[i]];
        if (v->causality != VC_OUTPUT) {
            x[i] = c->d.vals[vr[i]];
            continue;
        }
        ModelError e;
        if (output(c, vr[i], &x[i], &e)) {
            if (v->live)
                logf_(c, fmi2Error, "cannot evaluate %s: %s", v->name, e.msg);
            else
                logf_(c, fmi2Error, "cannot evaluate the outputs: %s", e.msg);
            return refuse(c, "%s: %s not finite (the model could not evaluate it; see the "
                          "messages above)", fn, v->name);
        }
    }
    return fmi2OK;
}

/* ---- FMI functions ------------------------------------------------------- */
FMI2_Export const char *fmi2GetTypesPlatform(void)
{
    return fmi2TypesPlatform;
}

FMI2_Export const char *fmi2GetVersion(void)
{
    return fmi2Version;
}

FMI2_Export fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType,
                                          fmi2String fmuGUID, fmi2String fmuResourceLocation,
                                          const fmi2CallbackFunctions *functions,
                                          fmi2Boolean visible, fmi2Boolean loggingOn)
{
    (void)fmuResourceLocation, (void)visible;
    Comp tmp;
    memset(&tmp, 0, sizeof tmp);
    if (functions) {
        tmp.logger = functions->logger;
        tmp.env = functions->componentEnvironment;
    }
    tmp.name = (char *)(instanceName ? instanceName : "");
    tmp.logging_on = 1;
    if (fmuType != fmi2CoSimulation) {
        refuse(&tmp, "fmi2Instantiate: %s is a co-simulation FMU (fmuType fmi2CoSimulation), "
               "not model exchange", MODEL_IDENTIFIER);
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, MODEL_GUID) != 0) {
        refuse(&tmp, "fmi2Instantiate: GUID '%s' is not this FMU's ('%s')",
               fmuGUID ? fmuGUID : "(null)", MODEL_GUID);
        return NULL;
    }
    Comp *c = calloc(1, sizeof *c);
    if (!c)
        return NULL;
    c->logger = tmp.logger;
    c->env = tmp.env;
    c->name = malloc(strlen(tmp.name) + 1);
    c->model = calloc(1, MODEL_STATE_SIZE);
    c->cache = calloc(1, MODEL_CACHE_SIZE ? MODEL_CACHE_SIZE : 1);
    if (!c->name || !c->model || !c->cache) {
        free(c->name), free(c->model), free(c->cache), free(c);
        refuse(&tmp, "fmi2Instantiate: out of memory");
        return NULL;
    }
    strcpy(c->name, tmp.name);
    c->logging_on = loggingOn ? 1 : 0;
    c->next_id = 1;
    defaults(c);
    return c;
}

FMI2_Export void fmi2FreeInstance(fmi2Component c_)
{
    Comp *c = (Comp *)c_;
    if (!c)
        return;
    for (size_t i = 0; i < c->nstates; i++) {
        free(c->states[i]->blob);
        free(c->states[i]);
    }
    free(c->states);
    free(c->name);
    free(c->model);
    free(c->cache);
    free(c);
}

FMI2_Export fmi2Status fmi2SetDebugLogging(fmi2Component c_, fmi2Boolean loggingOn,
                                          size_t nCategories, const fmi2String categories[])
{
    COMP(c);
    (void)nCategories, (void)categories;
    if (!allowed(c, CALL_SET_DEBUG_LOGGING))
        return fmi2Error;
    c->logging_on = loggingOn ? 1 : 0;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2SetupExperiment(fmi2Component c_, fmi2Boolean toleranceDefined,
                                          fmi2Real tolerance, fmi2Real startTime,
                                          fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    COMP(c);
    (void)toleranceDefined, (void)tolerance, (void)stopTimeDefined, (void)stopTime;
    if (!allowed(c, CALL_SETUP_EXPERIMENT))
        return fmi2Error;
    if (!isfinite(startTime)) {
        char r[32];
        return refuse(c, "fmi2SetupExperiment: startTime must be finite, got %s",
                      repr_double(startTime, r));
    }
    c->d.t = startTime;
    c->d.u_time = startTime;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2EnterInitializationMode(fmi2Component c_)
{
    COMP(c);
    if (!allowed(c, CALL_ENTER_INITIALIZATION_MODE))
        return fmi2Error;
    c->d.state = S_INIT;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2ExitInitializationMode(fmi2Component c_)
{
    COMP(c);
    if (!allowed(c, CALL_EXIT_INITIALIZATION_MODE))
        return fmi2Error;
    /* the slave's fmi_exit_initialization: build the model (every parameter
     * checked), its clock set to the FMU's, the inputs applied, initialized */
    ModelError e;
    int failed = ensure_model(c, &e);
    if (!failed) {
        model_set_time(c->model, c->d.t);
        failed = model_apply_inputs(c->model, c->cache, c->d.vals, &e) ||
                 model_initialize(c->model, c->cache, &e);
    }
    if (failed) {
        c->d.made = 0;
        return refuse(c, "initialization failed: %s", e.msg);
    }
    c->d.u_applied = 1;
    c->out_valid = 0;
    c->d.run = 1;
    c->d.state = S_STEP_COMPLETE;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2Terminate(fmi2Component c_)
{
    COMP(c);
    if (!allowed(c, CALL_TERMINATE))
        return fmi2Error;
    c->d.state = S_TERMINATED;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2Reset(fmi2Component c_)
{
    COMP(c);
    if (!allowed(c, CALL_RESET))
        return fmi2Error;
    defaults(c);
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2DoStep(fmi2Component c_, fmi2Real t, fmi2Real h,
                                  fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    COMP(c);
    (void)noSetFMUStatePriorToCurrentPoint;
    char a[32], b[32];
    if (!allowed(c, CALL_DO_STEP))
        return fmi2Error;
    if (!(0.0 < h && h < INFINITY))
        return refuse(c, "communication step size must be positive and finite, got %s",
                      repr_double(h, a));
    if (h > MAX_COMMUNICATION_STEP)
        return refuse(c, "communication step size %s s is above the %g s this FMU takes in one "
                      "fmi2DoStep (take several steps)", repr_double(h, a),
                      MAX_COMMUNICATION_STEP);
    if (!(fabs(t - c->d.t) <= 1e-9 * fmax(1.0, fabs(t))))
        return refuse(c, "fmi2DoStep at t = %s but the FMU is at t = %s (use fmi2SetFMUstate "
                      "to go back)", repr_double(t, a), repr_double(c->d.t, b));
    ModelError e;
    int failed = ensure_model(c, &e);
    if (!failed && !c->d.u_applied) {
        failed = model_apply_inputs(c->model, c->cache, c->d.vals, &e);
        if (!failed)
            c->d.u_applied = 1;
    }
    if (!failed)
        failed = model_step(c->model, c->cache, h, &e);
    if (failed) {
        c->d.state = S_ERROR;
        return refuse(c, "step from t = %s failed: %s; the FMU keeps its state at t = %s "
                      "(fmi2SetFMUstate or fmi2Reset to go on)", repr_double(t, a), e.msg,
                      repr_double(t, b));
    }
    c->d.t = t + h;
    c->d.h_last = h;
    c->d.u_dirty = 0;
    c->out_valid = 0;
    return fmi2OK;
}

/* ---- get and set ------------------------------------------------------------ */
/* values of one call converted on the stack (a longer call: malloc) */
#define MAX_STACK 256

FMI2_Export fmi2Status fmi2GetReal(fmi2Component c_, const fmi2ValueReference vr[], size_t nvr,
                                   fmi2Real value[])
{
    COMP(c);
    return get_values(c, VT_REAL, vr, nvr, value, "fmi2GetReal");
}

#define INT_LIKE_GET(FN, CTYPE, TYPE)                                                      \
    FMI2_Export fmi2Status FN(fmi2Component c_, const fmi2ValueReference vr[], size_t nvr, \
                              CTYPE value[])                                               \
    {                                                                                      \
        COMP(c);                                                                           \
        double stack[MAX_STACK], *x = nvr <= MAX_STACK ? stack : malloc(nvr * sizeof *x);        \
        if (!x)                                                                            \
            return refuse(c, #FN ": out of memory");                                       \
        fmi2Status st = get_values(c, TYPE, vr, nvr, x, #FN);                              \
        if (st == fmi2OK && value)                                                         \
            for (size_t i = 0; i < nvr; i++)                                               \
                value[i] = (CTYPE)x[i];                                                    \
        if (x != stack)                                                                    \
            free(x);                                                                       \
        return st;                                                                         \
    }
INT_LIKE_GET(fmi2GetInteger, fmi2Integer, VT_INTEGER)
INT_LIKE_GET(fmi2GetBoolean, fmi2Boolean, VT_BOOLEAN)

FMI2_Export fmi2Status fmi2GetString(fmi2Component c_, const fmi2ValueReference vr[], size_t nvr,
                                     fmi2String value[])
{
    COMP(c);
    double stack[MAX_STACK], *x = nvr <= MAX_STACK ? stack : malloc(nvr * sizeof *x);
    if (!x)
        return refuse(c, "fmi2GetString: out of memory");
    fmi2Status st = get_values(c, VT_STRING, vr, nvr, x, "fmi2GetString");
    if (st == fmi2OK && value)
        for (size_t i = 0; i < nvr; i++)
            value[i] = VARS[vr[i]].choices[(int)x[i]];
    if (x != stack)
        free(x);
    return st;
}

FMI2_Export fmi2Status fmi2SetReal(fmi2Component c_, const fmi2ValueReference vr[], size_t nvr,
                                   const fmi2Real value[])
{
    COMP(c);
    return set_values(c, VT_REAL, vr, nvr, value, "fmi2SetReal");
}

#define INT_LIKE_SET(FN, CTYPE, TYPE, CONV)                                                \
    FMI2_Export fmi2Status FN(fmi2Component c_, const fmi2ValueReference vr[], size_t nvr, \
                              const CTYPE value[])                                         \
    {                                                                                      \
        COMP(c);                                                                           \
        if (nvr && !value)                                                                 \
            return set_values(c, TYPE, vr, nvr, NULL, #FN);                                \
        double stack[MAX_STACK] = {0}, *x = nvr <= MAX_STACK ? stack : malloc(nvr * sizeof *x);  \
        if (!x)                                                                            \
            return refuse(c, #FN ": out of memory");                                       \
        for (size_t i = 0; i < nvr; i++)                                                   \
            x[i] = CONV(value[i]);                                                         \
        fmi2Status st = set_values(c, TYPE, vr, nvr, x, #FN);                              \
        if (x != stack)                                                                    \
            free(x);                                                                       \
        return st;                                                                         \
    }
#define AS_DOUBLE(v) ((double)(v))
#define AS_BOOL(v) ((v) ? 1.0 : 0.0)
INT_LIKE_SET(fmi2SetInteger, fmi2Integer, VT_INTEGER, AS_DOUBLE)
INT_LIKE_SET(fmi2SetBoolean, fmi2Boolean, VT_BOOLEAN, AS_BOOL)

FMI2_Export fmi2Status fmi2SetString(fmi2Component c_, const fmi2ValueReference vr[], size_t nvr,
                                     const fmi2String value[])
{
    COMP(c);
    if (!allowed(c, CALL_SET) || !refs_ok(c, VT_STRING, vr, nvr, value, "fmi2SetString"))
        return fmi2Error;
    double stack[MAX_STACK] = {0}, *x = nvr <= MAX_STACK ? stack : malloc(nvr * sizeof *x);
    if (!x)
        return refuse(c, "fmi2SetString: out of memory");
    fmi2Status st = fmi2OK;
    for (size_t i = 0; i < nvr && st == fmi2OK; i++) {
        const VarInfo *v = &VARS[vr[i]];
        const char *s = value[i] ? value[i] : "";
        int k;
        for (k = 0; k < v->n_choices; k++)
            if (strcmp(s, v->choices[k]) == 0)
                break;
        if (k == v->n_choices && v->causality == VC_PARAMETER) {
            char list[512] = "";
            for (int j = 0; j < v->n_choices; j++)
                snprintf(list + strlen(list), sizeof list - strlen(list), "%s'%s'",
                         j ? ", " : "", v->choices[j]);
            st = refuse(c, "fmi2SetString: refused %s: must be one of %s, got '%s'; nothing "
                        "was changed", v->name, list, s);
        }
        x[i] = k;
    }
    if (st == fmi2OK)
        st = set_values(c, VT_STRING, vr, nvr, x, "fmi2SetString");
    if (x != stack)
        free(x);
    return st;
}

/* ---- FMU states ------------------------------------------------------------ */
static State *find_state(Comp *c, fmi2FMUstate s, size_t *index)
{
    for (size_t i = 0; s && i < c->nstates; i++)
        if (c->states[i] == (State *)s) {
            if (index)
                *index = i;
            return c->states[i];
        }
    return NULL;
}

static State *new_state(Comp *c)
{
    if (c->nstates == c->capstates) {
        size_t cap = c->capstates ? 2 * c->capstates : 8;
        State **p = realloc(c->states, cap * sizeof *p);
        if (!p)
            return NULL;
        c->states = p;
        c->capstates = cap;
    }
    State *s = calloc(1, sizeof *s);
    if (!s)
        return NULL;
    s->blob = malloc(BLOB_SIZE);
    if (!s->blob) {
        free(s);
        return NULL;
    }
    s->id = c->next_id++;
    c->states[c->nstates++] = s;
    return s;
}

static void snapshot(Comp *c, unsigned char *blob)
{
    memcpy(blob, &c->d, sizeof c->d);
    memcpy(blob + sizeof c->d, c->model, MODEL_STATE_SIZE);
}

/* the instance from a saved state: the model's cache rebuilt from its parameters */
static int restore(Comp *c, const unsigned char *blob, ModelError *e)
{
    Data d;
    memcpy(&d, blob, sizeof d);
    if ((unsigned)d.state > S_ERROR)
        return model_fail(e, "unknown FMI state %d", (int)d.state);
    for (unsigned vr = 0; vr < N_VARS; vr++) {
        char why[512];
        if (VARS[vr].causality != VC_OUTPUT && invalid(vr, d.vals[vr], why, sizeof why))
            return model_fail(e, "%s", why);
    }
    if (d.made) { /* the cache from the state's parameters */
        unsigned char *scratch = calloc(1, MODEL_STATE_SIZE);
        if (!scratch)
            return model_fail(e, "out of memory");
        memset(c->cache, 0, MODEL_CACHE_SIZE ? MODEL_CACHE_SIZE : 1);
        int bad = model_make(scratch, c->cache, d.vals, e);
        free(scratch);
        if (bad) {
            if (c->d.made) { /* the instance's own cache back */
                ModelError e2;
                unsigned char *s2 = calloc(1, MODEL_STATE_SIZE);
                if (s2)
                    model_make(s2, c->cache, c->d.vals, &e2);
                free(s2);
            }
            return 1;
        }
    }
    c->d = d;
    memcpy(c->model, blob + sizeof d, MODEL_STATE_SIZE);
    c->d.u_applied = 0;
    c->out_valid = 0;
    return 0;
}

static void bad_state(Comp *c, const char *fn)
{
    logf_(c, fmi2Error, "%s: not an FMU state of this instance (NULL, freed, or of another "
          "instance)", fn);
}

FMI2_Export fmi2Status fmi2GetFMUstate(fmi2Component c_, fmi2FMUstate *FMUstate)
{
    COMP(c);
    if (!allowed(c, CALL_GET_STATE))
        return fmi2Error;
    if (!FMUstate)
        return refuse(c, "fmi2GetFMUstate: NULL pointer");
    State *s = find_state(c, *FMUstate, NULL);
    if (!s)
        s = new_state(c);
    if (!s)
        return refuse(c, "fmi2GetFMUstate: out of memory");
    snapshot(c, s->blob);
    *FMUstate = s;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2SetFMUstate(fmi2Component c_, fmi2FMUstate FMUstate)
{
    COMP(c);
    if (!allowed(c, CALL_SET_STATE))
        return fmi2Error;
    State *s = find_state(c, FMUstate, NULL);
    if (!s) {
        bad_state(c, "fmi2SetFMUstate");
        return fmi2Error;
    }
    ModelError e;
    if (restore(c, s->blob, &e))
        return refuse(c, "fmi2SetFMUstate: the state does not fit this FMU (%s); nothing was "
                      "changed", e.msg);
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2FreeFMUstate(fmi2Component c_, fmi2FMUstate *FMUstate)
{
    COMP(c);
    if (!allowed(c, CALL_FREE_STATE))
        return fmi2Error;
    if (!FMUstate || !*FMUstate)
        return fmi2OK; /* FMI 2.0: freeing NULL is a no-op */
    size_t i;
    State *s = find_state(c, *FMUstate, &i);
    if (!s) {
        bad_state(c, "fmi2FreeFMUstate");
        return fmi2Error;
    }
    free(s->blob);
    free(s);
    c->states[i] = c->states[--c->nstates];
    *FMUstate = NULL;
    return fmi2OK;
}

/* serialized: magic, GUID, NUL, the blob's size (uint64), a checksum (FNV-1a 64
 * of the blob), the blob */
static const char STATE_MAGIC[] = "HM440-NATIVE-FMUSTATE-1\n";
#define SER_HEAD (sizeof STATE_MAGIC - 1 + sizeof MODEL_GUID + 16)

static uint64_t fnv1a(const unsigned char *p, size_t n)
{
    uint64_t h = 1469598103934665603ull;
    for (size_t i = 0; i < n; i++) {
        h ^= p[i];
        h *= 1099511628211ull;
    }
    return h;
}

FMI2_Export fmi2Status fmi2SerializedFMUstateSize(fmi2Component c_, fmi2FMUstate FMUstate,
                                                  size_t *size)
{
    COMP(c);
    if (!allowed(c, CALL_SERIALIZE))
        return fmi2Error;
    if (!find_state(c, FMUstate, NULL) || !size) {
        bad_state(c, "fmi2SerializedFMUstateSize");
        return fmi2Error;
    }
    *size = SER_HEAD + BLOB_SIZE;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2SerializeFMUstate(fmi2Component c_, fmi2FMUstate FMUstate,
                                             fmi2Byte serializedState[], size_t size)
{
    COMP(c);
    if (!allowed(c, CALL_SERIALIZE))
        return fmi2Error;
    State *s = find_state(c, FMUstate, NULL);
    if (!s || !serializedState) {
        bad_state(c, "fmi2SerializeFMUstate");
        return fmi2Error;
    }
    if (size < SER_HEAD + BLOB_SIZE)
        return refuse(c, "fmi2SerializeFMUstate: buffer of %zu bytes, the state needs %zu (ask "
                      "fmi2SerializedFMUstateSize)", size, (size_t)(SER_HEAD + BLOB_SIZE));
    unsigned char *o = (unsigned char *)serializedState;
    uint64_t n = BLOB_SIZE, h = fnv1a(s->blob, BLOB_SIZE);
    memcpy(o, STATE_MAGIC, sizeof STATE_MAGIC - 1);
    o += sizeof STATE_MAGIC - 1;
    memcpy(o, MODEL_GUID, sizeof MODEL_GUID); /* with its NUL */
    o += sizeof MODEL_GUID;
    memcpy(o, &n, 8);
    memcpy(o + 8, &h, 8);
    memcpy(o + 16, s->blob, BLOB_SIZE);
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2DeSerializeFMUstate(fmi2Component c_,
                                               const fmi2Byte serializedState[], size_t size,
                                               fmi2FMUstate *FMUstate)
{
    COMP(c);
    if (!allowed(c, CALL_DESERIALIZE))
        return fmi2Error;
    if (!FMUstate || (!serializedState && size))
        return refuse(c, "fmi2DeSerializeFMUstate: NULL argument");
    const unsigned char *p = (const unsigned char *)serializedState;
    size_t m = sizeof STATE_MAGIC - 1;
    if (size < m || memcmp(p, STATE_MAGIC, m) != 0)
        return refuse(c, "fmi2DeSerializeFMUstate: not a serialized HM440 FMU state (%zu bytes)",
                      size);
    if (size < SER_HEAD || memcmp(p + m, MODEL_GUID, sizeof MODEL_GUID) != 0) {
        char other[64] = "";
        size_t k = 0;
        while (m + k < size && k < sizeof other - 1 && p[m + k]) {
            other[k] = (char)p[m + k];
            k++;
        }
        other[k] = 0;
        return refuse(c, "fmi2DeSerializeFMUstate: the state is of another FMU or build (GUID "
                      "%s, this FMU %s)", other, MODEL_GUID);
    }
    uint64_t n, h;
    memcpy(&n, p + m + sizeof MODEL_GUID, 8);
    memcpy(&h, p + m + sizeof MODEL_GUID + 8, 8);
    if (n != BLOB_SIZE || size != SER_HEAD + BLOB_SIZE || fnv1a(p + SER_HEAD, BLOB_SIZE) != h)
        return refuse(c, "fmi2DeSerializeFMUstate: the state is corrupted (checksum mismatch)");
    /* tried now, so that a state that does not fit is refused here */
    unsigned char *before = malloc(BLOB_SIZE);
    if (!before)
        return refuse(c, "fmi2DeSerializeFMUstate: out of memory");
    snapshot(c, before);
    int keep_applied = c->d.u_applied;
    ModelError e;
    int bad = restore(c, p + SER_HEAD, &e);
    if (!bad) {
        ModelError e2;
        restore(c, before, &e2);
        c->d.u_applied = keep_applied;
        c->out_valid = 0;
    }
    free(before);
    if (bad)
        return refuse(c, "fmi2DeSerializeFMUstate: the state does not fit this FMU (%s)", e.msg);
    State *s = find_state(c, *FMUstate, NULL);
    if (!s)
        s = new_state(c);
    if (!s)
        return refuse(c, "fmi2DeSerializeFMUstate: out of memory");
    memcpy(s->blob, p + SER_HEAD, BLOB_SIZE);
    *FMUstate = s;
    return fmi2OK;
}

/* ---- not provided (the model description says so) ---------------------------- */
static fmi2Status unsupported(fmi2Component c_, const char *fn, const char *why)
{
    Comp *c = (Comp *)c_;
    if (c)
        logf_(c, fmi2Error, "%s: not supported by this FMU (%s)", fn, why);
    return fmi2Error;
}

#include "fmi2_unsupported.h"
