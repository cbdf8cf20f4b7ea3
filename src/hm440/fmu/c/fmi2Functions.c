/* FMI 2.0 co-simulation functions of the HM440 Python FMUs.
 *
 * Each fmi2 call becomes one call of the FMU's Python instance
 * (<HM440_RUNTIME>.fmu.bridge.Instance, whose docstring is the contract):
 * the method of the call's name with plain arguments (value references as a
 * list of int, values as a list of float, int, bool or str), and its reply
 * (status, result, messages) read back; the messages are logged after the
 * GIL is released.  The FMI semantics (state machine, value references,
 * validation, FMU states) are the bridge's; this file converts arguments and
 * results and keeps the FMU state handles the host holds.
 *
 * No Python found, or a Python that cannot start: fmi2Instantiate logs why
 * and how to fix it and returns NULL; the host process never dies.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "instance.h"

#ifndef HM440_RUNTIME
#error "HM440_RUNTIME (the FMU's runtime package) must be defined"
#endif

static const char *KIND[] = {"Real", "Integer", "Boolean", "String"};

/* ---- the resources folder beside this binary (.../binaries/linux64/X.so) ---- */
static void own_resources(char *out, size_t n)
{
    Dl_info info;
    char path[PATH_MAX];
    out[0] = '\0';
    if (!dladdr((void *)logmsg, &info) || !info.dli_fname || !realpath(info.dli_fname, path))
        return;
    for (int up = 0; up < 3; up++) {
        char *s = strrchr(path, '/');
        if (!s)
            return;
        *s = '\0';
    }
    snprintf(out, n, "%s/resources", path);
}

/* The GIL held: the bridge module of the FMU's runtime, imported with the
 * resources folder (where the runtime package lives) first on sys.path. */
static PyObject *import_bridge(const char *res)
{
    PyObject *bridge = NULL;
    PyObject *sys = py.ImportModule("sys");
    PyObject *path = sys ? py.GetAttrString(sys, "path") : NULL;
    PyObject *ins = path ? py.CallMethod(path, "insert", "(is)", 0, res) : NULL;
    if (ins) {
        py.DecRef(ins);
        bridge = py.ImportModule(HM440_RUNTIME ".fmu.bridge");
        /* the bridge keeps its own entry; leave no duplicate */
        PyObject *rm = py.CallMethod(path, "remove", "(s)", res);
        if (rm)
            py.DecRef(rm);
        else if (bridge)
            py.ErrClear();
    }
    if (path)
        py.DecRef(path);
    if (sys)
        py.DecRef(sys);
    return bridge;
}

/* ---- inquiry and instances --------------------------------------------------- */
FMI2_Export const char *fmi2GetTypesPlatform(void)
{
    return fmi2TypesPlatform;
}

FMI2_Export const char *fmi2GetVersion(void)
{
    return fmi2Version;
}

static void free_comp(Comp *c)
{
    for (size_t i = 0; i < c->nstates; i++) {
        free(c->states[i]->blob);
        free(c->states[i]);
    }
    free(c->states);
    free(c->vars);
    free(c->pend);
    free(c->msgs);
    free(c->strbuf);
    free(c->strptr);
    free(c->name);
    free(c);
}

FMI2_Export fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType,
                                          fmi2String fmuGUID, fmi2String fmuResourceLocation,
                                          const fmi2CallbackFunctions *functions,
                                          fmi2Boolean visible, fmi2Boolean loggingOn)
{
    const char *name = instanceName ? instanceName : HM440_MODEL;
    char msg[4200];
    if (fmuType != fmi2CoSimulation) {
        logmsg(functions, name, fmi2Error, "logStatusError",
               "fmi2Instantiate: " HM440_MODEL " is a co-simulation FMU only "
               "(fmuType must be fmi2CoSimulation)");
        return NULL;
    }
    const char *why;
    if (!python_start(&why)) {
        snprintf(msg, sizeof msg, "fmi2Instantiate: %s", why);
        logmsg(functions, name, fmi2Error, "logStatusError", msg);
        return NULL;
    }
    Comp *c = calloc(1, sizeof *c);
    if (!c || !(c->name = strdup(name))) {
        free(c);
        return NULL;
    }
    if (functions)
        memcpy(&c->cb, functions, sizeof c->cb);
    char res[PATH_MAX + 16];
    own_resources(res, sizeof res);

    PyGILState_STATE g = py.GILEnsure();
    char err[2048] = "";
    PyObject *bridge = import_bridge(res);
    PyObject *r = bridge ? py.CallMethod(bridge, "instantiate", "(sssssii)", HM440_MODEL, name,
                                         fmuGUID ? fmuGUID : "",
                                         fmuResourceLocation ? fmuResourceLocation : "", res,
                                         visible ? 1 : 0, loggingOn ? 1 : 0)
                        : NULL;
    if (!r)
        python_error_text(err, sizeof err);
    PyObject *inst;
    fmi2Status st = r ? read_reply(c, r, &inst) : fmi2Error;
    if (st <= fmi2Warning && inst)
        c->inst = inst; /* an Instance, not None */
    else if (inst)
        py.DecRef(inst);
    if (c->inst && !read_layout(c)) {
        snprintf(err, sizeof err, "no variable layout from the FMU's Python part");
        py.DecRef(c->inst);
        c->inst = NULL;
    }
    c->settable = 1; /* (the state is instantiated) */
    if (r)
        py.DecRef(r);
    if (bridge)
        py.DecRef(bridge);
    py.GILRelease(g);

    if (c->inst && loggingOn) {
        snprintf(msg, sizeof msg, "running on %s", python_where());
        logmsg(&c->cb, c->name, fmi2OK, "logAll", msg);
    }
    log_messages(c);
    if (!c->inst) {
        if (*err) {
            snprintf(msg, sizeof msg, "fmi2Instantiate: cannot start the FMU's Python part (%s) "
                     "with %s", err, python_where());
            log_error(c, msg);
        }
        free_comp(c);
        return NULL;
    }
    return c;
}

FMI2_Export void fmi2FreeInstance(fmi2Component c_)
{
    Comp *c = (Comp *)c_;
    if (!c)
        return;
    if (c->inst) {
        call(c, "free", no_args, NULL);
        PyGILState_STATE g = py.GILEnsure();
        py.DecRef(c->inst);
        py.GILRelease(g);
    }
    free_comp(c);
}

/* ---- the lifecycle ----------------------------------------------------------- */
static PyObject *logging_args(void *on)
{
    return py.BuildValue("(i)", *(fmi2Boolean *)on ? 1 : 0);
}

FMI2_Export fmi2Status fmi2SetDebugLogging(fmi2Component c_, fmi2Boolean loggingOn,
                                           size_t nCategories, const fmi2String categories[])
{
    COMP(c);
    (void)nCategories, (void)categories;
    return call(c, "set_debug_logging", logging_args, &loggingOn);
}

typedef struct {
    double start, stop, tol;
    int has_stop, has_tol;
} Experiment;

static PyObject *experiment_args(void *p)
{
    Experiment *e = p;
    PyObject *stop = e->has_stop ? py.FloatFromDouble(e->stop) : py.BuildValue("");
    PyObject *tol = e->has_tol ? py.FloatFromDouble(e->tol) : py.BuildValue("");
    return stop && tol ? py.BuildValue("(dNN)", e->start, stop, tol) : NULL;
}

FMI2_Export fmi2Status fmi2SetupExperiment(fmi2Component c_, fmi2Boolean toleranceDefined,
                                           fmi2Real tolerance, fmi2Real startTime,
                                           fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    COMP(c);
    Experiment e = {startTime, stopTime, tolerance, stopTimeDefined != 0, toleranceDefined != 0};
    return call(c, "setup_experiment", experiment_args, &e);
}

FMI2_Export fmi2Status fmi2EnterInitializationMode(fmi2Component c_)
{
    COMP(c);
    return call(c, "enter_initialization_mode", no_args, NULL);
}

FMI2_Export fmi2Status fmi2ExitInitializationMode(fmi2Component c_)
{
    COMP(c);
    return call(c, "exit_initialization_mode", no_args, NULL);
}

FMI2_Export fmi2Status fmi2Terminate(fmi2Component c_)
{
    COMP(c);
    return call(c, "terminate", no_args, NULL);
}

FMI2_Export fmi2Status fmi2Reset(fmi2Component c_)
{
    COMP(c);
    return call(c, "reset", no_args, NULL);
}

static PyObject *step_args(void *p)
{
    const double *th = p;
    return py.BuildValue("(dd)", th[0], th[1]);
}

FMI2_Export fmi2Status fmi2DoStep(fmi2Component c_, fmi2Real currentCommunicationPoint,
                                  fmi2Real communicationStepSize,
                                  fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    COMP(c);
    (void)noSetFMUStatePriorToCurrentPoint;
    double th[2] = {currentCommunicationPoint, communicationStepSize};
    return call(c, "do_step", step_args, th);
}

/* ---- values ------------------------------------------------------------------ */
/* The GIL held: the get's result list into out (strings: copied into c's
 * buffer, valid until the next get); 0 when it is not nvr values. */
static int take_values(Comp *c, int kind, PyObject *res, size_t nvr, void *out)
{
    if (!res || py.ListSize(res) != (Py_ssize_t)nvr) {
        py.ErrClear();
        return 0;
    }
    size_t total = 0;
    for (size_t i = 0; i < nvr; i++) {
        PyObject *x = py.ListGetItem(res, (Py_ssize_t)i);
        if (kind == K_REAL)
            ((fmi2Real *)out)[i] = py.FloatAsDouble(x);
        else if (kind == K_INTEGER)
            ((fmi2Integer *)out)[i] = (fmi2Integer)py.LongAsLongLong(x);
        else if (kind == K_BOOLEAN)
            ((fmi2Boolean *)out)[i] = py.ObjectIsTrue(x) == 1 ? fmi2True : fmi2False;
        else {
            const char *s = py.UnicodeAsUTF8(x);
            total += s ? strlen(s) + 1 : 0;
        }
    }
    if (kind == K_STRING && !py.ErrOccurred()) {
        char *buf = malloc(total ? total : 1);
        const char **ptr = malloc((nvr ? nvr : 1) * sizeof *ptr);
        if (!buf || !ptr) {
            free(buf), free(ptr);
            return 0;
        }
        free(c->strbuf), free(c->strptr);
        c->strbuf = buf, c->strptr = ptr;
        for (size_t i = 0, k = 0; i < nvr; i++) {
            const char *s = py.UnicodeAsUTF8(py.ListGetItem(res, (Py_ssize_t)i));
            size_t n = strlen(s) + 1;
            memcpy(buf + k, s, n);
            ptr[i] = buf + k;
            k += n;
        }
        memcpy(out, ptr, nvr * sizeof *ptr);
    }
    if (py.ErrOccurred()) {
        py.ErrClear();
        return 0;
    }
    return 1;
}

/* The cached outputs among vr served from the cache (the model's at this point). */
static void cached_values(const Comp *c, int kind, const fmi2ValueReference vr[], size_t nvr,
                          void *out)
{
    for (size_t i = 0; i < nvr; i++) {
        if (c->vars[vr[i]].role != ROLE_OUTPUT)
            continue;
        double x = c->vars[vr[i]].value;
        if (kind == K_REAL)
            ((fmi2Real *)out)[i] = x;
        else if (kind == K_INTEGER)
            ((fmi2Integer *)out)[i] = (fmi2Integer)x;
        else
            ((fmi2Boolean *)out)[i] = x != 0.0 ? fmi2True : fmi2False;
    }
}

/* The GIL held: an Integer output's value as int() takes it (an int, a
 * bool, or a float truncated toward zero). */
static double as_integer(PyObject *x)
{
    long long i = py.LongAsLongLong(x);
    if (i == -1 && py.ErrOccurred()) {
        py.ErrClear();
        return trunc(py.FloatAsDouble(x));
    }
    return (double)i;
}

/* The GIL held: the cached outputs' values, and those of the nrest others
 * rest of the same get into rest_out, from the bridge's outputs(). */
static fmi2Status fill_cache(Comp *c, int kind, const fmi2ValueReference rest[], size_t nrest,
                             void *rest_out)
{
    PyObject *res, *vrs = vr_list(rest, nrest);
    fmi2Status st = invoke(c, "outputs", vrs ? py.BuildValue("(sN)", KIND[kind], vrs) : NULL,
                           &res);
    PyObject *cached = st <= fmi2Warning && res && py.ListSize(res) == 2
                           ? py.ListGetItem(res, 0) : NULL;
    Py_ssize_t n = cached ? py.ListSize(cached) : -1, k = 0;
    for (size_t i = 0; i < c->nvars && n >= 0; i++) {
        Var *v = &c->vars[i];
        PyObject *x = v->role == ROLE_OUTPUT && k < n ? py.ListGetItem(cached, k) : NULL;
        k += v->role == ROLE_OUTPUT;
        if (x && v->kind == K_INTEGER)
            v->value = as_integer(x);
        else if (x)
            v->value = v->kind == K_REAL ? py.FloatAsDouble(x) : (double)(py.ObjectIsTrue(x) == 1);
    }
    if (st <= fmi2Warning && (k != n || py.ErrOccurred() ||
                              !take_values(c, kind, py.ListGetItem(res, 1), nrest, rest_out))) {
        py.ErrClear();
        keep_message(c, fmi2Error, "logStatusError", "fmi2Get: malformed outputs from the "
                     "FMU's Python part");
        st = fmi2Error;
    }
    c->cache_ok = st <= fmi2Warning;
    if (res)
        py.DecRef(res);
    return st;
}

/* The values asked for from the bridge's get. */
static fmi2Status bridge_get(Comp *c, int kind, const fmi2ValueReference vr[], size_t nvr,
                             void *out)
{
    PyGILState_STATE g = py.GILEnsure();
    PyObject *vrs = vr_list(vr, nvr), *res;
    fmi2Status st = invoke(c, "get", vrs ? py.BuildValue("(sN)", KIND[kind], vrs) : NULL, &res);
    if (st <= fmi2Warning && !take_values(c, kind, res, nvr, out)) {
        keep_message(c, fmi2Error, "logStatusError", "fmi2Get: malformed values from the "
                     "FMU's Python part");
        st = fmi2Error;
    }
    if (res)
        py.DecRef(res);
    py.GILRelease(g);
    log_messages(c);
    return st;
}

static fmi2Status get_values(Comp *c, int kind, const fmi2ValueReference vr[], size_t nvr,
                             void *out)
{
    /* a zero-length get goes to the bridge like any other: it obeys the state
       machine (fmi2Error outside the states that allow a get) */
    if (nvr && (!vr || !out)) {
        log_error(c, "fmi2Get: NULL array");
        return fmi2Error;
    }
    size_t ncached = 0;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= c->nvars || c->vars[vr[i]].kind != kind)
            return bridge_get(c, kind, vr, nvr, out); /* (which says what is wrong) */
        ncached += c->vars[vr[i]].role == ROLE_OUTPUT;
    }
    if (!ncached)
        return bridge_get(c, kind, vr, nvr, out);
    /* the others (inputs, parameters, live outputs) from the bridge, in the same call */
    size_t nrest = nvr - ncached, size = kind == K_REAL ? sizeof(fmi2Real) : sizeof(fmi2Integer);
    fmi2ValueReference *rest = nrest ? malloc(nrest * sizeof *rest) : NULL;
    char *vals = nrest ? malloc(nrest * size) : NULL;
    if (nrest && (!rest || !vals)) {
        free(rest), free(vals);
        log_error(c, "fmi2Get: out of memory");
        return fmi2Error;
    }
    for (size_t i = 0, j = 0; i < nvr; i++)
        if (c->vars[vr[i]].role != ROLE_OUTPUT)
            rest[j++] = vr[i];
    fmi2Status st = fmi2OK;
    if (!c->cache_ok) {
        PyGILState_STATE g = py.GILEnsure();
        st = fill_cache(c, kind, rest, nrest, vals);
        py.GILRelease(g);
        log_messages(c);
    } else if (nrest)
        st = bridge_get(c, kind, rest, nrest, vals);
    if (st <= fmi2Warning) {
        cached_values(c, kind, vr, nvr, out);
        for (size_t i = 0, j = 0; i < nvr; i++)
            if (c->vars[vr[i]].role != ROLE_OUTPUT)
                memcpy((char *)out + i * size, vals + size * j++, size);
    }
    free(rest), free(vals);
    return st;
}

/* The GIL held: the values as a new list of Python objects of their kind. */
static PyObject *value_list(int kind, const void *vals, size_t nvr)
{
    PyObject *l = py.ListNew((Py_ssize_t)nvr);
    for (size_t i = 0; l && i < nvr; i++) {
        PyObject *x = kind == K_REAL      ? py.FloatFromDouble(((const fmi2Real *)vals)[i])
                      : kind == K_INTEGER ? py.LongFromLongLong(((const fmi2Integer *)vals)[i])
                      : kind == K_BOOLEAN ? py.BoolFromLong(((const fmi2Boolean *)vals)[i] != 0)
                      : py.UnicodeFromString(((const fmi2String *)vals)[i]
                                                 ? ((const fmi2String *)vals)[i] : "");
        if (!x || py.ListSetItem(l, (Py_ssize_t)i, x) != 0) {
            py.DecRef(l);
            return NULL;
        }
    }
    return l;
}

/* The value of a set as a double (Real, Integer, Boolean). */
static double value_at(int kind, const void *vals, size_t i)
{
    return kind == K_REAL      ? ((const fmi2Real *)vals)[i]
           : kind == K_INTEGER ? (double)((const fmi2Integer *)vals)[i]
                               : (double)(((const fmi2Boolean *)vals)[i] != 0);
}

/* A set the fast path takes: the state allows it, and every value is of an
 * input of this kind and inside its valid range (NaN is not). */
static int fast_set(const Comp *c, int kind, const fmi2ValueReference vr[], size_t nvr,
                    const void *vals)
{
    if (!c->settable || kind == K_STRING || !nvr)
        return 0;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= c->nvars)
            return 0;
        const Var *v = &c->vars[vr[i]];
        double x = value_at(kind, vals, i);
        if (v->kind != kind || v->role != ROLE_INPUT ||
            (kind != K_BOOLEAN && !(x >= v->lo && x <= v->hi)))
            return 0;
    }
    return 1;
}

static fmi2Status set_values(Comp *c, int kind, const fmi2ValueReference vr[], size_t nvr,
                             const void *vals)
{
    /* a zero-length set obeys the state machine like any other (see get_values) */
    if (nvr && (!vr || !vals)) {
        log_error(c, "fmi2Set: NULL array");
        return fmi2Error;
    }
    if (fast_set(c, kind, vr, nvr, vals)) {
        /* kept, and handed to the Python part before its next call */
        for (size_t i = 0; i < nvr; i++) {
            Var *v = &c->vars[vr[i]];
            if (v->pending < 0) {
                v->pending = (long)c->npend;
                c->pend[c->npend++] = vr[i];
            }
            v->value = value_at(kind, vals, i);
        }
        c->cache_ok = 0;
        return fmi2OK;
    }
    PyGILState_STATE g = py.GILEnsure();
    PyObject *vrs = vr_list(vr, nvr), *xs = value_list(kind, vals, nvr), *res;
    PyObject *args = vrs && xs ? py.BuildValue("(sNN)", KIND[kind], vrs, xs) : NULL;
    if (!args) {
        if (vrs)
            py.DecRef(vrs);
        if (xs)
            py.DecRef(xs);
        if (!py.ErrOccurred())
            keep_message(c, fmi2Error, "logStatusError", "fmi2Set: a value is not valid UTF-8");
    }
    fmi2Status st = invoke(c, "set", args, &res);
    if (res)
        py.DecRef(res);
    py.GILRelease(g);
    log_messages(c);
    return st;
}

FMI2_Export fmi2Status fmi2GetReal(fmi2Component c_, const fmi2ValueReference vr[], size_t nvr,
                                   fmi2Real value[])
{
    COMP(c);
    return get_values(c, K_REAL, vr, nvr, value);
}
FMI2_Export fmi2Status fmi2GetInteger(fmi2Component c_, const fmi2ValueReference vr[],
                                      size_t nvr, fmi2Integer value[])
{
    COMP(c);
    return get_values(c, K_INTEGER, vr, nvr, value);
}
FMI2_Export fmi2Status fmi2GetBoolean(fmi2Component c_, const fmi2ValueReference vr[],
                                      size_t nvr, fmi2Boolean value[])
{
    COMP(c);
    return get_values(c, K_BOOLEAN, vr, nvr, value);
}
FMI2_Export fmi2Status fmi2GetString(fmi2Component c_, const fmi2ValueReference vr[],
                                     size_t nvr, fmi2String value[])
{
    COMP(c);
    return get_values(c, K_STRING, vr, nvr, value);
}
FMI2_Export fmi2Status fmi2SetReal(fmi2Component c_, const fmi2ValueReference vr[], size_t nvr,
                                   const fmi2Real value[])
{
    COMP(c);
    return set_values(c, K_REAL, vr, nvr, value);
}
FMI2_Export fmi2Status fmi2SetInteger(fmi2Component c_, const fmi2ValueReference vr[],
                                      size_t nvr, const fmi2Integer value[])
{
    COMP(c);
    return set_values(c, K_INTEGER, vr, nvr, value);
}
FMI2_Export fmi2Status fmi2SetBoolean(fmi2Component c_, const fmi2ValueReference vr[],
                                      size_t nvr, const fmi2Boolean value[])
{
    COMP(c);
    return set_values(c, K_BOOLEAN, vr, nvr, value);
}
FMI2_Export fmi2Status fmi2SetString(fmi2Component c_, const fmi2ValueReference vr[],
                                     size_t nvr, const fmi2String value[])
{
    COMP(c);
    return set_values(c, K_STRING, vr, nvr, value);
}

/* ---- not provided (the model description says so) ---------------------------- */
static fmi2Status unsupported(fmi2Component c_, const char *fn, const char *why)
{
    char msg[300];
    snprintf(msg, sizeof msg, "%s: not supported by this FMU (%s)", fn, why);
    log_error((Comp *)c_, msg);
    return fmi2Error;
}

#include "fmi2_unsupported.h"
