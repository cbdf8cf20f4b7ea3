/* FMU states of the HM440 Python FMUs: the bridge keeps each state under an
 * id; the handle the host holds is a State registered with its instance, so
 * that a pointer that is not one of the instance's is refused instead of
 * dereferenced. */
#define _GNU_SOURCE
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "instance.h"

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

static State *new_state(Comp *c, int64_t id)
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
    s->id = id;
    c->states[c->nstates++] = s;
    return s;
}

static void bad_state(Comp *c, const char *fn)
{
    char msg[256];
    snprintf(msg, sizeof msg, "%s: not an FMU state of this instance (NULL, freed, or of "
             "another instance)", fn);
    log_error(c, msg);
}

static PyObject *id_args(void *id)
{
    return py.BuildValue("(L)", (long long)*(int64_t *)id);
}

/* A call whose result is a state id (get_state, deserialize): *id set. */
static fmi2Status call_for_id(Comp *c, const char *method, PyObject *args, int64_t *id)
{
    PyGILState_STATE g = py.GILEnsure();
    PyObject *res;
    fmi2Status st = invoke(c, method, args, &res);
    if (st <= fmi2Warning) {
        *id = res ? (int64_t)py.LongAsLongLong(res) : -1;
        if (*id <= 0 || py.ErrOccurred()) {
            py.ErrClear();
            keep_message(c, fmi2Error, "logStatusError", "malformed state id from the FMU's "
                         "Python part");
            st = fmi2Error;
        }
    }
    if (res)
        py.DecRef(res);
    py.GILRelease(g);
    log_messages(c);
    return st;
}

FMI2_Export fmi2Status fmi2GetFMUstate(fmi2Component c_, fmi2FMUstate *FMUstate)
{
    COMP(c);
    if (!FMUstate)
        return fmi2Error;
    State *s = find_state(c, *FMUstate, NULL); /* a state of ours is overwritten */
    int64_t id = s ? s->id : 0;
    PyGILState_STATE g = py.GILEnsure();
    PyObject *args = py.BuildValue("(L)", (long long)id);
    py.GILRelease(g);
    fmi2Status st = call_for_id(c, "get_state", args, &id);
    if (st > fmi2Warning)
        return st;
    if (!s && !(s = new_state(c, id))) {
        log_error(c, "fmi2GetFMUstate: out of memory");
        return fmi2Error;
    }
    free(s->blob);
    s->blob = NULL;
    *FMUstate = s;
    return st;
}

FMI2_Export fmi2Status fmi2SetFMUstate(fmi2Component c_, fmi2FMUstate FMUstate)
{
    COMP(c);
    State *s = find_state(c, FMUstate, NULL);
    if (!s) {
        bad_state(c, "fmi2SetFMUstate");
        return fmi2Error;
    }
    return call(c, "set_state", id_args, &s->id);
}

FMI2_Export fmi2Status fmi2FreeFMUstate(fmi2Component c_, fmi2FMUstate *FMUstate)
{
    COMP(c);
    if (!FMUstate || !*FMUstate)
        return fmi2OK; /* FMI 2.0: freeing NULL is a no-op */
    size_t i;
    State *s = find_state(c, *FMUstate, &i);
    if (!s) {
        bad_state(c, "fmi2FreeFMUstate");
        return fmi2Error;
    }
    fmi2Status st = call(c, "free_state", id_args, &s->id);
    free(s->blob);
    free(s);
    c->states[i] = c->states[--c->nstates];
    *FMUstate = NULL;
    return st;
}

/* s->blob: the state serialized by the bridge (kept until the state changes) */
static fmi2Status serialize(Comp *c, State *s)
{
    if (s->blob)
        return fmi2OK;
    PyGILState_STATE g = py.GILEnsure();
    PyObject *res;
    fmi2Status st = invoke(c, "serialize", id_args(&s->id), &res);
    char *p;
    Py_ssize_t n;
    if (st <= fmi2Warning) {
        if (res && py.BytesAsStringAndSize(res, &p, &n) == 0 && (s->blob = malloc(n ? n : 1))) {
            memcpy(s->blob, p, (size_t)n);
            s->blen = (size_t)n;
        } else {
            py.ErrClear();
            keep_message(c, fmi2Error, "logStatusError", "fmi2SerializeFMUstate: no serialized "
                         "state from the FMU's Python part");
            st = fmi2Error;
        }
    }
    if (res)
        py.DecRef(res);
    py.GILRelease(g);
    log_messages(c);
    return st;
}

FMI2_Export fmi2Status fmi2SerializedFMUstateSize(fmi2Component c_, fmi2FMUstate FMUstate,
                                                  size_t *size)
{
    COMP(c);
    State *s = find_state(c, FMUstate, NULL);
    if (!s || !size) {
        bad_state(c, "fmi2SerializedFMUstateSize");
        return fmi2Error;
    }
    free(s->blob); /* the state may have been overwritten by fmi2GetFMUstate */
    s->blob = NULL;
    fmi2Status st = serialize(c, s);
    if (st <= fmi2Warning)
        *size = s->blen;
    return st;
}

FMI2_Export fmi2Status fmi2SerializeFMUstate(fmi2Component c_, fmi2FMUstate FMUstate,
                                             fmi2Byte serializedState[], size_t size)
{
    COMP(c);
    State *s = find_state(c, FMUstate, NULL);
    if (!s || !serializedState) {
        bad_state(c, "fmi2SerializeFMUstate");
        return fmi2Error;
    }
    fmi2Status st = serialize(c, s);
    if (st > fmi2Warning)
        return st;
    if (size < s->blen) {
        char msg[160];
        snprintf(msg, sizeof msg, "fmi2SerializeFMUstate: buffer of %zu bytes, the state needs "
                 "%zu (ask fmi2SerializedFMUstateSize)", size, s->blen);
        log_error(c, msg);
        return fmi2Error;
    }
    memcpy(serializedState, s->blob, s->blen);
    return st;
}

FMI2_Export fmi2Status fmi2DeSerializeFMUstate(fmi2Component c_,
                                               const fmi2Byte serializedState[], size_t size,
                                               fmi2FMUstate *FMUstate)
{
    COMP(c);
    if (!FMUstate || (!serializedState && size)) {
        log_error(c, "fmi2DeSerializeFMUstate: NULL argument");
        return fmi2Error;
    }
    PyGILState_STATE g = py.GILEnsure();
    PyObject *blob = py.BytesFrom(serializedState ? (const char *)serializedState : "",
                                  (Py_ssize_t)size);
    PyObject *args = blob ? py.BuildValue("(N)", blob) : NULL;
    py.GILRelease(g);
    int64_t id;
    fmi2Status st = call_for_id(c, "deserialize", args, &id);
    if (st > fmi2Warning)
        return st;
    State *s = find_state(c, *FMUstate, NULL);
    if (s) { /* overwrite the given state */
        call(c, "free_state", id_args, &s->id);
        free(s->blob);
        s->blob = NULL;
        s->id = id;
    } else if (!(s = new_state(c, id))) {
        log_error(c, "fmi2DeSerializeFMUstate: out of memory");
        return fmi2Error;
    }
    *FMUstate = s;
    return st;
}
