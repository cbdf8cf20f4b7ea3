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

/* The GIL held: inst.<method>(*args), args a new tuple (consumed; NULL when
 * building it failed).  *result: a new reference to the call's result (None
 * when there is none), or NULL after an error. */
fmi2Status invoke(Comp *c, const char *method, PyObject *args, PyObject **result)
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

