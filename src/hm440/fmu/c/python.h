/* The Python C-API as the HM440 Python FMUs' binary uses it: every function
 * looked up at run time (no link dependency on libpython), and the search for
 * and start of an interpreter (python.c).  No Python header is needed: the
 * objects are opaque pointers. */
#ifndef HM440_PYTHON_H
#define HM440_PYTHON_H

#include <stddef.h>
#include <stdint.h>
#include <wchar.h>

typedef void PyObject;
typedef intptr_t Py_ssize_t;
typedef int PyGILState_STATE;

typedef struct {
    int (*IsInitialized)(void);
    void (*InitializeEx)(int);
    void (*SetPythonHome)(const wchar_t *);
    wchar_t *(*DecodeLocale)(const char *, size_t *);
    const char *(*GetVersion)(void);
    void *(*EvalSaveThread)(void);
    PyGILState_STATE (*GILEnsure)(void);
    void (*GILRelease)(PyGILState_STATE);
    PyObject *(*ImportModule)(const char *);
    PyObject *(*CallMethod)(PyObject *, const char *, const char *, ...);
    PyObject *(*BuildValue)(const char *, ...);
    PyObject *(*GetAttrString)(PyObject *, const char *);
    PyObject *(*CallObject)(PyObject *, PyObject *);
    void (*DecRef)(PyObject *);
    void (*IncRef)(PyObject *);
    PyObject *(*BytesFrom)(const char *, Py_ssize_t);
    int (*BytesAsStringAndSize)(PyObject *, char **, Py_ssize_t *);
    PyObject *(*TupleGetItem)(PyObject *, Py_ssize_t);
    Py_ssize_t (*TupleSize)(PyObject *);
    PyObject *(*ListNew)(Py_ssize_t);
    int (*ListSetItem)(PyObject *, Py_ssize_t, PyObject *);
    PyObject *(*ListGetItem)(PyObject *, Py_ssize_t);
    Py_ssize_t (*ListSize)(PyObject *);
    PyObject *(*LongFromLongLong)(long long);
    long long (*LongAsLongLong)(PyObject *);
    PyObject *(*FloatFromDouble)(double);
    double (*FloatAsDouble)(PyObject *);
    PyObject *(*BoolFromLong)(long);
    int (*ObjectIsTrue)(PyObject *);
    PyObject *(*UnicodeFromString)(const char *);
    const char *(*UnicodeAsUTF8)(PyObject *);
    PyObject *(*ErrOccurred)(void);
    void (*ErrFetch)(PyObject **, PyObject **, PyObject **);
    void (*ErrClear)(void);
    PyObject *(*ObjectStr)(PyObject *);
    int *IgnoreEnvironmentFlag;
    int *NoUserSiteDirectory;
} PythonApi;

extern PythonApi py;

/* Find and start a Python once per process (thread-safe); 1 when py is usable,
 * else 0 with the reason (and how to fix it) in *why. */
int python_start(const char **why);

/* Which Python runs the FMUs, for the log. */
const char *python_where(void);

/* The pending Python exception as text into out (the GIL held); cleared. */
void python_error_text(char *out, size_t n);

#endif
