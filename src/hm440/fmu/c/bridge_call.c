/* Calling the FMU's Python part: one bridge method per fmi2 call, its reply
 * (status, result, messages) read, the messages logged after the GIL is
 * released (a host's logger may block on a thread that needs the GIL). */
#define _GNU_SOURCE
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "instance.h"

/* ---- logging ----------------------------------------------------------------- */
void logmsg(const fmi2CallbackFunctions *cb, const char *name, fmi2Status st,
                   const char *cat, const char *msg)
{
    /* the logger takes a printf format: escape '%' */
    size_t n = strlen(msg), k = 0;
    char *esc = malloc(2 * n + 1);
    if (!esc)
        return;
    for (size_t i = 0; i < n; i++) {
        esc[k++] = msg[i];
        if (msg[i] == '%')
            esc[k++] = '%';
    }
    esc[k] = '\0';
    if (cb && cb->logger)
        cb->logger(cb->componentEnvironment, name ? name : HM440_MODEL, st, cat, esc);
    else
        fprintf(stderr, "[%s] %s: %s\n", name ? name : HM440_MODEL, cat, msg);
    free(esc);
}

void log_error(Comp *c, const char *msg)
{
    logmsg(c ? &c->cb : NULL, c ? c->name : NULL, fmi2Error, "logStatusError", msg);
}

/* Keep a message of the reply for logging (the GIL held). */
void keep_message(Comp *c, fmi2Status st, const char *cat, const char *text)
{
    if (c->nmsgs == c->capmsgs) {
        size_t cap = c->capmsgs ? 2 * c->capmsgs : 4;
        Message *p = realloc(c->msgs, cap * sizeof *p);
        if (!p)
            return;
        c->msgs = p;
        c->capmsgs = cap;
    }
    Message *m = &c->msgs[c->nmsgs];
    m->status = st;
    m->category = strdup(cat ? cat : "logAll");
    m->text = strdup(text ? text : "");
    if (m->category && m->text)
        c->nmsgs++;
    else
        free(m->category), free(m->text);
}

/* Log the kept messages (without the GIL). */
void log_messages(Comp *c)
{
    for (size_t i = 0; i < c->nmsgs; i++) {
        logmsg(&c->cb, c->name, c->msgs[i].status, c->msgs[i].category, c->msgs[i].text);
        free(c->msgs[i].category);
        free(c->msgs[i].text);
    }
    c->nmsgs = 0;
}

/* ---- one call into the bridge ------------------------------------------------ */
/* The GIL held: reply r of a bridge method, (status, result, messages), read;
 * the messages kept; *result a new reference to the result.  A reply that is
 * not of that form (a bug) is fmi2Error, the Python error kept. */
fmi2Status read_reply(Comp *c, PyObject *r, PyObject **result)
{
    char err[2048];
    *result = NULL;
    if (!r || py.TupleSize(r) != 3) {
        if (r)
            snprintf(err, sizeof err, "malformed reply from the FMU's Python part");
        else
            python_error_text(err, sizeof err);
        keep_message(c, fmi2Error, "logStatusError", err);
        return fmi2Error;
    }
    long long st = py.LongAsLongLong(py.TupleGetItem(r, 0));
    PyObject *msgs = py.TupleGetItem(r, 2);
    Py_ssize_t n = msgs ? py.ListSize(msgs) : -1;
    for (Py_ssize_t i = 0; i < n; i++) {
        PyObject *m = py.ListGetItem(msgs, i);
        PyObject *cat = m ? py.TupleGetItem(m, 1) : NULL;
        PyObject *text = cat ? py.TupleGetItem(m, 2) : NULL;
        if (text)
            keep_message(c, (fmi2Status)py.LongAsLongLong(py.TupleGetItem(m, 0)),
                         py.UnicodeAsUTF8(cat), py.UnicodeAsUTF8(text));
    }
    if (py.ErrOccurred() || st < fmi2OK || st > fmi2Fatal) {
        python_error_text(err, sizeof err);
        keep_message(c, fmi2Error, "logStatusError", err);
        return fmi2Error;
    }
    *result = py.TupleGetItem(r, 1);
    py.IncRef(*result);
    return (fmi2Status)st;
}

/* The GIL held: inst.<method>(*args) and its reply read, nothing more. */
static fmi2Status invoke_only(Comp *c, const char *method, PyObject *args, PyObject **result)
{
    PyObject *fn = args ? py.GetAttrString(c->inst, method) : NULL;
    PyObject *r = fn ? py.CallObject(fn, args) : NULL;
    fmi2Status st = read_reply(c, r, result);
    if (r)
        py.DecRef(r);
    if (fn)
        py.DecRef(fn);
    if (args)
        py.DecRef(args);
    return st;
}

/* The GIL held: the value references as a new list of int. */
PyObject *vr_list(const fmi2ValueReference vr[], size_t nvr)
{
    PyObject *l = py.ListNew((Py_ssize_t)nvr);
    for (size_t i = 0; l && i < nvr; i++) {
        PyObject *x = py.LongFromLongLong((long long)vr[i]);
        if (!x || py.ListSetItem(l, (Py_ssize_t)i, x) != 0) { /* (SetItem takes x) */
            py.DecRef(l);
            return NULL;
        }
    }
    return l;
}

/* The GIL held: the inputs the fast path kept (fmi2Functions.c) as two new
 * lists (value references, values), none kept any more; 0 on failure. */
static int take_pending(Comp *c, PyObject **vrs, PyObject **xs)
{
    size_t n = c->npend;
    *vrs = vr_list(c->pend, n);
    *xs = py.ListNew((Py_ssize_t)n);
    for (size_t i = 0; i < n; i++) {
        Var *v = &c->vars[c->pend[i]];
        v->pending = -1;
        PyObject *x = v->kind == K_REAL      ? py.FloatFromDouble(v->value)
                      : v->kind == K_INTEGER ? py.LongFromLongLong((long long)v->value)
                                             : py.BoolFromLong(v->value != 0.0);
        if (*xs && x)
            py.ListSetItem(*xs, (Py_ssize_t)i, x); /* (SetItem takes it) */
        else if (x)
            py.DecRef(x);
    }
    c->npend = 0;
    if (*vrs && *xs && !py.ErrOccurred())
        return 1;
    if (*vrs)
        py.DecRef(*vrs);
    if (*xs)
        py.DecRef(*xs);
    return 0;
}

/* The GIL held: inst.<method>(*args), args a new tuple (consumed; NULL when
 * building it failed).  *result: a new reference to the call's result (None
 * when there is none), or NULL after an error.  The inputs kept on the fast
 * path go with it (with_inputs: a failure there is the call's); after any
 * call but a get the outputs cached are the model's no more; settable is
 * read again after the call. */
fmi2Status invoke(Comp *c, const char *method, PyObject *args, PyObject **result)
{
    *result = NULL;
    if (c->npend || strcmp(method, "get") != 0) /* (a get reads; it changes nothing) */
        c->cache_ok = 0;
    fmi2Status st;
    PyObject *vrs, *xs;
    if (!c->npend || !args)
        st = invoke_only(c, method, args, result);
    else if (take_pending(c, &vrs, &xs))
        st = invoke_only(c, "with_inputs", py.BuildValue("(NNsN)", vrs, xs, method, args), result);
    else { /* (out of memory: the Python error is the call's) */
        py.DecRef(args);
        st = invoke_only(c, method, NULL, result);
    }
    PyObject *settable = py.GetAttrString(c->inst, "settable");
    c->settable = settable && py.ObjectIsTrue(settable) == 1;
    if (settable)
        py.DecRef(settable);
    else
        py.ErrClear();
    return st;
}

/* The GIL held: the bridge's layout() into c->vars (by value reference). */
int read_layout(Comp *c)
{
    PyObject *l = py.CallMethod(c->inst, "layout", "()");
    Py_ssize_t n = l ? py.ListSize(l) : -1;
    size_t size = 0;
    for (Py_ssize_t i = 0; i < n; i++) {
        long long vr = py.LongAsLongLong(py.TupleGetItem(py.ListGetItem(l, i), 0));
        if (vr >= 0 && (size_t)vr + 1 > size)
            size = (size_t)vr + 1;
    }
    c->vars = n >= 0 && !py.ErrOccurred() ? malloc((size ? size : 1) * sizeof *c->vars) : NULL;
    c->pend = c->vars ? malloc((size ? size : 1) * sizeof *c->pend) : NULL;
    if (c->pend) {
        c->nvars = size;
        for (size_t k = 0; k < size; k++)
            c->vars[k] = (Var){-1, ROLE_OTHER, 0.0, 0.0, 0.0, -1};
        for (Py_ssize_t i = 0; i < n; i++) {
            PyObject *t = py.ListGetItem(l, i);
            long long k = py.LongAsLongLong(py.TupleGetItem(t, 0));
            if (k < 0 || (size_t)k >= size)
                continue;
            Var *v = &c->vars[k];
            v->kind = (signed char)py.LongAsLongLong(py.TupleGetItem(t, 1));
            v->role = (signed char)py.LongAsLongLong(py.TupleGetItem(t, 2));
            v->lo = py.FloatAsDouble(py.TupleGetItem(t, 3));
            v->hi = py.FloatAsDouble(py.TupleGetItem(t, 4));
        }
    }
    int ok = c->pend && !py.ErrOccurred();
    if (l)
        py.DecRef(l);
    py.ErrClear();
    return ok;
}

/* A call whose result is not needed: the GIL taken, the messages logged. */
fmi2Status call(Comp *c, const char *method, PyObject *(*args)(void *), void *arg)
{
    PyGILState_STATE g = py.GILEnsure();
    PyObject *res;
    fmi2Status st = invoke(c, method, args(arg), &res);
    if (res)
        py.DecRef(res);
    py.GILRelease(g);
    log_messages(c);
    return st;
}

PyObject *no_args(void *unused)
{
    (void)unused;
    return py.BuildValue("()");
}

