/* HM440 FMI 2.0 co-simulation binary: finds a Python, forwards every fmi2
 * call to the FMU's Python bridge (runtime package <HM440_RUNTIME>.fmu.bridge).
 *
 * - No link dependency on libpython: every Python C-API function is looked up
 *   with dlsym, in the process (a Python host: fmpy, a Python script) or in a
 *   libpython this file loads itself (a C host: fmusim, a Compliance Checker,
 *   libcosim, Ecos, Dymola ...).  Search order: $HM440_LIBPYTHON (only that,
 *   when set), the libpython the FMU was built with (HM440_BUILD_LIBPYTHON),
 *   then libpython3.13 ... libpython3.8 by soname.  The library is loaded
 *   RTLD_GLOBAL (extension modules link against it) and the interpreter's
 *   home set to that installation's prefix (never a virtual environment,
 *   never $PYTHONHOME: the environment is ignored).
 * - No Python found, or a Python that cannot start: fmi2Instantiate logs
 *   why and how to fix it and returns NULL.  The host process never dies.
 * - The interpreter is never finalized (an FMU cannot know whether the host
 *   or another FMU still uses it); this library is never unloaded
 *   (-z nodelete), so nothing of it is called after dlclose.
 * - All FMI semantics (state machine, value references, parameters, FMU
 *   states) are in bridge.py; each call returns one bytes object: status,
 *   payload, messages.  This file only moves bytes and forwards messages.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <limits.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "fmi/fmi2Functions.h"

#ifndef HM440_MODEL
#error "HM440_MODEL (the model identifier) must be defined"
#endif
#ifndef HM440_RUNTIME
#error "HM440_RUNTIME (the FMU's runtime package) must be defined"
#endif
#ifndef HM440_BUILD_LIBPYTHON
#define HM440_BUILD_LIBPYTHON ""
#endif
#ifndef HM440_BUILD_HOME
#define HM440_BUILD_HOME ""
#endif

/* ---- the Python C-API, looked up at run time -------------------------- */
typedef void PyObject;
typedef intptr_t Py_ssize_t;
typedef int PyGILState_STATE;

static struct {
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
    PyObject *(*CallObjArgs)(PyObject *, ...);
    PyObject *(*UnicodeFromString)(const char *);
    PyObject *(*FloatFromDouble)(double);
    PyObject *(*GetAttrString)(PyObject *, const char *);
    PyObject *(*GetAttr)(PyObject *, PyObject *);
    PyObject *(*InternFromString)(const char *);
    void (*DecRef)(PyObject *);
    void (*IncRef)(PyObject *);
    PyObject *(*BytesFrom)(const char *, Py_ssize_t);
    int (*BytesAsStringAndSize)(PyObject *, char **, Py_ssize_t *);
    PyObject *(*TupleGetItem)(PyObject *, Py_ssize_t);
    Py_ssize_t (*TupleSize)(PyObject *);
    int (*DictSetItem)(PyObject *, PyObject *, PyObject *);
    PyObject *(*LongFromLong)(long);
    PyObject *(*BoolFromLong)(long);
    PyObject *(*ErrOccurred)(void);
    void (*ErrFetch)(PyObject **, PyObject **, PyObject **);
    void (*ErrClear)(void);
    PyObject *(*ObjectStr)(PyObject *);
    const char *(*UnicodeAsUTF8)(PyObject *);
    int *IgnoreEnvironmentFlag;
    int *NoUserSiteDirectory;
} py;

static pthread_once_t py_once = PTHREAD_ONCE_INIT;
static int py_ok = 0;
static char py_why[4096] = "";    /* why no Python could be used */
static char py_where[1024] = "";  /* which Python is used, for the log */

static void *sym(void *h, const char *name, int *missing)
{
    void *p = dlsym(h, name);
    if (!p) {
        if (*missing == 0)
            snprintf(py_why + strlen(py_why), sizeof py_why - strlen(py_why),
                     " missing symbol %s;", name);
        (*missing)++;
    }
    return p;
}

static int resolve(void *h)
{
    int m = 0;
    *(void **)&py.IsInitialized = sym(h, "Py_IsInitialized", &m);
    *(void **)&py.InitializeEx = sym(h, "Py_InitializeEx", &m);
    *(void **)&py.DecodeLocale = sym(h, "Py_DecodeLocale", &m);
    *(void **)&py.GetVersion = sym(h, "Py_GetVersion", &m);
    *(void **)&py.EvalSaveThread = sym(h, "PyEval_SaveThread", &m);
    *(void **)&py.GILEnsure = sym(h, "PyGILState_Ensure", &m);
    *(void **)&py.GILRelease = sym(h, "PyGILState_Release", &m);
    *(void **)&py.ImportModule = sym(h, "PyImport_ImportModule", &m);
    *(void **)&py.CallMethod = sym(h, "PyObject_CallMethod", &m);
    *(void **)&py.CallObjArgs = sym(h, "PyObject_CallFunctionObjArgs", &m);
    *(void **)&py.UnicodeFromString = sym(h, "PyUnicode_FromString", &m);
    *(void **)&py.FloatFromDouble = sym(h, "PyFloat_FromDouble", &m);
    *(void **)&py.GetAttrString = sym(h, "PyObject_GetAttrString", &m);
    *(void **)&py.GetAttr = sym(h, "PyObject_GetAttr", &m);
    *(void **)&py.InternFromString = sym(h, "PyUnicode_InternFromString", &m);
    *(void **)&py.DecRef = sym(h, "Py_DecRef", &m);
    *(void **)&py.IncRef = sym(h, "Py_IncRef", &m);
    *(void **)&py.BytesFrom = sym(h, "PyBytes_FromStringAndSize", &m);
    *(void **)&py.BytesAsStringAndSize = sym(h, "PyBytes_AsStringAndSize", &m);
    *(void **)&py.TupleGetItem = sym(h, "PyTuple_GetItem", &m);
    *(void **)&py.TupleSize = sym(h, "PyTuple_Size", &m);
    *(void **)&py.DictSetItem = sym(h, "PyDict_SetItem", &m);
    *(void **)&py.LongFromLong = sym(h, "PyLong_FromLong", &m);
    *(void **)&py.BoolFromLong = sym(h, "PyBool_FromLong", &m);
    *(void **)&py.ErrOccurred = sym(h, "PyErr_Occurred", &m);
    *(void **)&py.ErrFetch = sym(h, "PyErr_Fetch", &m);
    *(void **)&py.ErrClear = sym(h, "PyErr_Clear", &m);
    *(void **)&py.ObjectStr = sym(h, "PyObject_Str", &m);
    *(void **)&py.UnicodeAsUTF8 = sym(h, "PyUnicode_AsUTF8", &m);
    /* optional: configuration before Py_InitializeEx (3.8 - 3.13) */
    *(void **)&py.SetPythonHome = dlsym(h, "Py_SetPythonHome");
    py.IgnoreEnvironmentFlag = (int *)dlsym(h, "Py_IgnoreEnvironmentFlag");
    py.NoUserSiteDirectory = (int *)dlsym(h, "Py_NoUserSiteDirectory");
    return m == 0;
}

static int is_file(const char *p)
{
    struct stat st;
    return stat(p, &st) == 0 && S_ISREG(st.st_mode);
}

static int version_of(int *major, int *minor)
{
    const char *v = py.GetVersion();
    return v && sscanf(v, "%d.%d", major, minor) == 2;
}

/* The installation prefix of the loaded libpython: the nearest ancestor of
 * the library's folder that holds lib/pythonX.Y/os.py (a virtual
 * environment has no os.py, so it is never chosen). */
static int home_of_library(char *home, size_t n, int major, int minor)
{
    Dl_info info;
    char path[PATH_MAX], probe[PATH_MAX + 64];
    if (!dladdr((void *)py.GetVersion, &info) || !info.dli_fname ||
        !realpath(info.dli_fname, path))
        return 0;
    for (int up = 0; up < 5; up++) {
        char *slash = strrchr(path, '/');
        if (!slash || slash == path)
            return 0;
        *slash = '\0';
        snprintf(probe, sizeof probe, "%s/lib/python%d.%d/os.py", path, major, minor);
        if (is_file(probe)) {
            snprintf(home, n, "%s", path);
            return 1;
        }
    }
    return 0;
}

static void *try_library(const char *name)
{
    void *h = dlopen(name, RTLD_NOW | RTLD_GLOBAL);
    if (!h) {
        const char *e = dlerror();
        snprintf(py_why + strlen(py_why), sizeof py_why - strlen(py_why),
                 "\n  %s: %s", name, e ? e : "cannot load");
        return NULL;
    }
    if (!resolve(h)) {
        snprintf(py_why + strlen(py_why), sizeof py_why - strlen(py_why),
                 "\n  %s: not a usable libpython", name);
        return NULL;
    }
    int major, minor;
    if (!version_of(&major, &minor) || major != 3 || minor < 8) {
        snprintf(py_why + strlen(py_why), sizeof py_why - strlen(py_why),
                 "\n  %s: Python %s, 3.8 or newer needed", name, py.GetVersion());
        return NULL;
    }
    return h;
}

/* the interpreter's home, which must outlive it (not static: kept, not lost) */
wchar_t *hm440_python_home = NULL;

static void load_python(void)
{
    /* 1. a Python already in the process (a Python host) */
    void *h = NULL;
    const char *how = "";
    if (dlsym(RTLD_DEFAULT, "Py_IsInitialized") && resolve(RTLD_DEFAULT) &&
        py.IsInitialized()) {
        py_ok = 1;
        snprintf(py_where, sizeof py_where, "the host's Python %.40s", py.GetVersion());
        return;
    }
    py_why[0] = '\0';
    const char *override = getenv("HM440_LIBPYTHON");
    if (override && *override) {
        h = try_library(override);
        how = "HM440_LIBPYTHON";
        if (!h) {
            char tmp[sizeof py_why];
            snprintf(tmp, sizeof tmp, "HM440_LIBPYTHON=%s cannot be used:%s", override, py_why);
            snprintf(py_why, sizeof py_why, "%s", tmp);
            return;
        }
    } else {
        if (*HM440_BUILD_LIBPYTHON && is_file(HM440_BUILD_LIBPYTHON)) {
            h = try_library(HM440_BUILD_LIBPYTHON);
            how = "the build's";
        }
        static const char *names[] = {"libpython3.13.so.1.0", "libpython3.12.so.1.0",
                                      "libpython3.11.so.1.0", "libpython3.10.so.1.0",
                                      "libpython3.9.so.1.0", "libpython3.8.so.1.0", NULL};
        for (int i = 0; !h && names[i]; i++) {
            h = try_library(names[i]);
            how = "found by name";
        }
        if (!h) {
            char tmp[sizeof py_why];
            snprintf(tmp, sizeof tmp,
                     "no Python runtime found (tried:%s\n"
                     "). Install a shared libpython 3.8 or newer (Debian/Ubuntu: apt install "
                     "libpython3.11) or set HM440_LIBPYTHON=/path/to/libpython3.X.so.1.0",
                     py_why);
            snprintf(py_why, sizeof py_why, "%s", tmp);
            return;
        }
    }
    if (py.IsInitialized()) { /* loaded by someone else and started */
        py_ok = 1;
        snprintf(py_where, sizeof py_where, "Python %.40s (already running)", py.GetVersion());
        return;
    }
    int major = 0, minor = 0;
    version_of(&major, &minor);
    char home[PATH_MAX] = "";
    Dl_info info;
    char lib[PATH_MAX] = "", build[PATH_MAX] = "";
    if (dladdr((void *)py.GetVersion, &info) && info.dli_fname)
        if (!realpath(info.dli_fname, lib))
            snprintf(lib, sizeof lib, "%s", info.dli_fname);
    if (*HM440_BUILD_HOME && *HM440_BUILD_LIBPYTHON && realpath(HM440_BUILD_LIBPYTHON, build) &&
        strcmp(lib, build) == 0)
        snprintf(home, sizeof home, "%s", HM440_BUILD_HOME);
    else if (!home_of_library(home, sizeof home, major, minor)) {
        snprintf(py_why, sizeof py_why,
                 "%s (%s) has no standard library beside it (no lib/python%d.%d/os.py above "
                 "it); set HM440_LIBPYTHON to the libpython of a complete installation",
                 lib, how, major, minor);
        return;
    }
    /* the environment is ignored: PYTHONHOME/PYTHONPATH of a virtual
     * environment or of another Python kill an embedded interpreter */
    if (py.IgnoreEnvironmentFlag)
        *py.IgnoreEnvironmentFlag = 1;
    if (py.NoUserSiteDirectory)
        *py.NoUserSiteDirectory = 1;
    hm440_python_home = py.DecodeLocale(home, NULL);
    if (py.SetPythonHome && hm440_python_home)
        py.SetPythonHome(hm440_python_home);
    else
        setenv("PYTHONHOME", home, 1);
    py.InitializeEx(0); /* no signal handlers in the host */
    if (!py.IsInitialized()) {
        snprintf(py_why, sizeof py_why, "Python %d.%d at %s did not start", major, minor, home);
        return;
    }
    py.EvalSaveThread(); /* release the GIL: every call takes it */
    py_ok = 1;
    snprintf(py_where, sizeof py_where, "Python %d.%d (%s, home %s)", major, minor, lib, home);
}

/* ---- instances ------------------------------------------------------------ */
typedef struct State State;

/* Memory the Python part shares with this file (bridge.Instance.shared):
 * while the instance is in stepComplete, a set of valid input values is
 * stored here without entering Python (the Python part reads them at its
 * next call), and a get of outputs the Python part has evaluated is served
 * from here.  All FMI semantics stay in Python: it decides which value
 * references qualify (inputs with their valid ranges, outputs that are not
 * evaluated live), when the fast path is on, and when the outputs here are
 * current; anything else goes to Python as before. */
enum { SH_FAST, SH_VALID, SH_PENDING, SH_FEEDTHROUGH, SH_VALID_REAL, SH_NCHANGED,
       SH_VALID_STEP, SH_GEN, SH_SYNCED };
/* the changed list's generations wrap here (bridge._GEN_WRAP) */
#define SH_GEN_WRAP (1 << 30)
/* out_kind bits besides the type: OUT_STEP an output evaluated at the end of
 * fmi2DoStep as well (it depends on no input: current under SH_VALID_STEP
 * too), OUT_STEP_ONLY one current only under SH_VALID_STEP (evaluated live in
 * Python otherwise) */
enum { OUT_TYPE = 7, OUT_STEP = 8, OUT_STEP_ONLY = 16 };
typedef struct {
    int32_t *ctl;               /* SH_*: fast path on, Integer/Boolean outputs current, inputs
                                 * set since Python's last call, feedthrough, Real outputs
                                 * current, number of inputs changed, the outputs evaluated
                                 * at the end of the last step current, the generation of
                                 * the changed list */
    int32_t *in_kind, *out_kind; /* per value reference: 1 Real, 2 Integer, 3 Boolean, 0 none
                                  * (out_kind: | OUT_STEP, OUT_STEP_ONLY) */
    double *lo, *hi;            /* an input's valid range (a value outside goes to Python) */
    double *inv, *outv;         /* input and output values */
    int32_t *changed, *mark;    /* the inputs changed (value references), each listed once:
                                 * mark the generation it was last listed in */
    int32_t *step_idx;          /* a step output's index in stepv */
    double *stepv;              /* the step outputs' values (current under SH_VALID_STEP) */
    uint64_t n;                 /* value references 0 .. n-1 */
} Shared;

#define VRB_CACHE 16
typedef struct {
    PyObject *inst;
    PyObject *m_get, *m_set, *m_step; /* bound methods, looked up once */
    Shared sh;
    int has_sh;
    PyObject **in_names;     /* per value reference: a shared input's name (owned), or NULL */
    struct {
        PyObject *b;          /* the packed value references of a recent get or set (owned) */
        size_t len;
        fmi2ValueReference *vr; /* a copy of them (malloc'd) */
    } vrb[VRB_CACHE];         /* passed again for the same references: their hash is computed
                               * once (the Python part finds its plan by them) */
    unsigned vrb_next;
    fmi2CallbackFunctions cb;
    char *name;
    char *strbuf;            /* fmi2GetString values, valid until the next call */
    const char **strptr;
    size_t strcap, ptrcap;
    State **states;
    size_t nstates, capstates;
    pthread_mutex_t lock;
} Comp;

static void sync_inputs(Comp *c);

struct State {
    int64_t id;
    char *blob;  /* serialized, between fmi2SerializedFMUstateSize and fmi2SerializeFMUstate */
    size_t blen;
};

static void logmsg(const fmi2CallbackFunctions *cb, const char *name, fmi2Status st,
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

/* Format the pending Python exception (the GIL held); clears it. */
static void py_error_text(char *out, size_t n)
{
    PyObject *t = NULL, *v = NULL, *tb = NULL;
    snprintf(out, n, "unknown Python error");
    if (!py.ErrOccurred())
        return;
    py.ErrFetch(&t, &v, &tb);
    PyObject *s = v ? py.ObjectStr(v) : (t ? py.ObjectStr(t) : NULL);
    const char *txt = s ? py.UnicodeAsUTF8(s) : NULL;
    if (txt)
        snprintf(out, n, "Python error: %s", txt);
    if (s)
        py.DecRef(s);
    if (t)
        py.DecRef(t);
    if (v)
        py.DecRef(v);
    if (tb)
        py.DecRef(tb);
    py.ErrClear();
}

/* A parsed bridge response; messages copied out so that they are logged
 * without the GIL. */
typedef struct {
    fmi2Status status;
    char *payload;
    size_t plen;
    char *msgs;
    size_t mlen;
} Reply;

/* The parts of a bridge reply (the GIL held): status, the payload and the
 * messages that follow it, pointing into r's bytes.  0 when r is not a
 * well-formed reply. */
static int reply_parts(PyObject *r, int32_t *st, char **payload, int32_t *plen, char **msgs,
                       size_t *mlen)
{
    char *buf;
    Py_ssize_t len;
    if (!r || py.BytesAsStringAndSize(r, &buf, &len) != 0 || len < 8)
        return 0;
    memcpy(st, buf, 4);
    memcpy(plen, buf + 4, 4);
    if (*plen < 0 || 8 + (Py_ssize_t)*plen > len)
        return 0;
    *payload = buf + 8;
    *msgs = buf + 8 + *plen;
    *mlen = (size_t)(len - 8 - *plen);
    return 1;
}

static int parse_reply(PyObject *r, Reply *out)
{
    char *pay, *m;
    int32_t st, plen;
    size_t mlen;
    memset(out, 0, sizeof *out);
    if (!reply_parts(r, &st, &pay, &plen, &m, &mlen))
        return 0;
    out->status = (fmi2Status)st;
    out->plen = (size_t)plen;
    out->payload = malloc(out->plen + 1);
    out->mlen = mlen;
    out->msgs = malloc(out->mlen + 1);
    if (!out->payload || !out->msgs)
        return 0;
    memcpy(out->payload, pay, out->plen);
    out->payload[out->plen] = '\0';
    memcpy(out->msgs, m, out->mlen);
    out->msgs[out->mlen] = '\0';
    return 1;
}

static void emit(const fmi2CallbackFunctions *cb, const char *name, Reply *r)
{
    size_t i = 0;
    while (i + 4 <= r->mlen) {
        int32_t st;
        memcpy(&st, r->msgs + i, 4);
        i += 4;
        const char *cat = r->msgs + i;
        i += strnlen(cat, r->mlen - i) + 1;
        if (i > r->mlen)
            break;
        const char *msg = r->msgs + i;
        i += strnlen(msg, r->mlen - i) + 1;
        if (i > r->mlen + 1)
            break;
        logmsg(cb, name, (fmi2Status)st, cat, msg);
    }
}

static void reply_free(Reply *r)
{
    free(r->payload);
    free(r->msgs);
}

/* Any call into Python but a get may change what the outputs are: the
 * outputs held here are not served until Python says they are current. */
static void invalidate(Comp *c)
{
    if (c->has_sh)
        c->sh.ctl[SH_VALID] = c->sh.ctl[SH_VALID_REAL] = c->sh.ctl[SH_VALID_STEP] = 0;
}

/* A set served here: every value reference a shared input of this kind and
 * every value inside its range, else 0 (Python takes the call). */
static int shared_set(Comp *c, int kind, const fmi2ValueReference vr[], size_t nvr,
                      const void *vals)
{
    Shared *s = &c->sh;
    if (!c->has_sh || !s->ctl[SH_FAST])
        return 0;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= s->n || s->in_kind[vr[i]] != kind)
            return 0;
        double x = kind == 1 ? ((const fmi2Real *)vals)[i] : (double)((const fmi2Integer *)vals)[i];
        if (!(s->lo[vr[i]] <= x && x <= s->hi[vr[i]])) /* NaN fails too */
            return 0;
    }
    int changed = 0;
    for (size_t i = 0; i < nvr; i++) {
        double x = kind == 1 ? ((const fmi2Real *)vals)[i] : (double)((const fmi2Integer *)vals)[i];
        if (s->inv[vr[i]] != x) {
            s->inv[vr[i]] = x;
            changed = 1;
            if (s->mark[vr[i]] != s->ctl[SH_GEN]) {
                s->mark[vr[i]] = s->ctl[SH_GEN];
                s->changed[s->ctl[SH_NCHANGED]++] = (int32_t)vr[i];
            }
        }
    }
    s->ctl[SH_PENDING] = 1;
    if (changed && s->ctl[SH_FEEDTHROUGH])
        s->ctl[SH_VALID] = s->ctl[SH_VALID_REAL] = 0;
    return 1;
}

/* A get served here: every value reference a shared output of this kind,
 * each current (all evaluated outputs, or the step's), else 0. */
static int shared_get(Comp *c, int kind, const fmi2ValueReference vr[], size_t nvr, void *out)
{
    Shared *s = &c->sh;
    if (!c->has_sh || !s->ctl[SH_FAST])
        return 0;
    int all = s->ctl[kind == 1 ? SH_VALID_REAL : SH_VALID], step = s->ctl[SH_VALID_STEP];
    if (!all && !step)
        return 0;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= s->n)
            return 0;
        int k = s->out_kind[vr[i]];
        if ((k & OUT_TYPE) != kind || !((k & OUT_STEP_ONLY) ? step : all || (step && (k & OUT_STEP))))
            return 0;
    }
    for (size_t i = 0; i < nvr; i++) {
        int k = s->out_kind[vr[i]];
        double x = step && (k & (OUT_STEP | OUT_STEP_ONLY)) ? s->stepv[s->step_idx[vr[i]]]
                                                            : s->outv[vr[i]];
        if (kind == 1)
            ((fmi2Real *)out)[i] = x;
        else if (kind == 2)
            ((fmi2Integer *)out)[i] = (fmi2Integer)x;
        else
            ((fmi2Boolean *)out)[i] = x != 0.0 ? fmi2True : fmi2False;
    }
    return 1;
}

/* Call c->inst.<method>(fmt, ...) with the GIL; copies the reply and logs
 * its messages after releasing the GIL.  Evaluates to the status. */
#define CALL(c, out, method, fmt, ...)                                                     \
    ({                                                                                     \
        invalidate(c);                                                                     \
        PyGILState_STATE g_ = py.GILEnsure();                                              \
        PyObject *r_ = py.CallMethod((c)->inst, method, fmt, __VA_ARGS__);                  \
        int ok_ = parse_reply(r_, (out));                                                    \
        char err_[2048] = "";                                                              \
        if (!ok_)                                                                          \
            py_error_text(err_, sizeof err_);                                              \
        if (r_)                                                                            \
            py.DecRef(r_);                                                                 \
        py.GILRelease(g_);                                                                 \
        if (!ok_) {                                                                        \
            reply_free((out));                                                             \
            memset((out), 0, sizeof *(out));                                               \
            (out)->status = fmi2Error;                                                     \
            logmsg(&(c)->cb, (c)->name, fmi2Error, "logStatusError", err_);                \
        } else                                                                             \
            emit(&(c)->cb, (c)->name, (out));                                              \
        (out)->status;                                                                     \
    })

static PyObject *bytes_with_gil(const void *p, size_t n)
{
    return py.BytesFrom((const char *)p, (Py_ssize_t)n);
}

/* ---- the hot calls: bound methods looked up once, no format strings, the
 * GIL taken once, the payload copied straight into the caller's array ---- */
static PyObject *kind_str[4]; /* "Real", "Integer", "Boolean", "String" (made once) */
enum { K_REAL, K_INTEGER, K_BOOLEAN, K_STRING };
/* attribute names, interned once (a look-up by them hits the type's cache) */
static PyObject *s_slave, *s_u;

/* With the GIL held: the value references as bytes (a new reference), the
 * object of an earlier call with the same references when there is one.  A
 * master passes the same arrays at every communication point. */
static PyObject *vr_bytes(Comp *c, const fmi2ValueReference vr[], size_t nvr)
{
    size_t len = nvr * sizeof *vr;
    for (unsigned i = 0; i < VRB_CACHE; i++)
        if (c->vrb[i].b && c->vrb[i].len == len && memcmp(c->vrb[i].vr, vr, len) == 0) {
            py.IncRef(c->vrb[i].b);
            return c->vrb[i].b;
        }
    PyObject *b = py.BytesFrom((const char *)vr, (Py_ssize_t)len);
    fmi2ValueReference *copy = b ? malloc(len ? len : 1) : NULL;
    if (copy) {
        unsigned i = c->vrb_next++ % VRB_CACHE;
        if (c->vrb[i].b)
            py.DecRef(c->vrb[i].b);
        free(c->vrb[i].vr);
        memcpy(copy, vr, len);
        py.IncRef(b);
        c->vrb[i].b = b;
        c->vrb[i].len = len;
        c->vrb[i].vr = copy;
    }
    return b;
}

/* With the GIL held: check the reply r, copy its payload into out (when
 * outlen bytes are expected) and its messages into a malloc'd *msgs. */
static fmi2Status take_reply(PyObject *r, void *out, size_t outlen, char **msgs, size_t *mlen,
                             char *err, size_t nerr)
{
    char *pay, *m;
    int32_t st, plen;
    size_t n;
    *msgs = NULL;
    *mlen = 0;
    if (!reply_parts(r, &st, &pay, &plen, &m, &n)) {
        if (!r || py.ErrOccurred())
            py_error_text(err, nerr); /* and clears it */
        else
            snprintf(err, nerr, "malformed reply from the FMU's Python part");
        return fmi2Error;
    }
    if (st <= fmi2Warning && out) {
        if ((size_t)plen != outlen) {
            snprintf(err, nerr, "reply of %d bytes, %zu expected", plen, outlen);
            st = fmi2Error;
        } else
            memcpy(out, pay, outlen);
    }
    if (n) {
        *msgs = malloc(n + 1);
        if (*msgs) {
            memcpy(*msgs, m, n);
            (*msgs)[n] = '\0';
            *mlen = n;
        }
    }
    return (fmi2Status)st;
}

static void finish(Comp *c, char *msgs, size_t mlen, const char *err)
{
    if (*err)
        logmsg(&c->cb, c->name, fmi2Error, "logStatusError", err);
    if (msgs) {
        Reply r = {fmi2OK, NULL, 0, msgs, mlen};
        emit(&c->cb, c->name, &r);
        free(msgs);
    }
}

static fmi2Status fast_get(Comp *c, int kind, const fmi2ValueReference vr[], size_t nvr,
                           void *out, size_t size)
{
    char *msgs;
    size_t mlen;
    char err[600] = "";
    PyGILState_STATE g = py.GILEnsure();
    sync_inputs(c);
    PyObject *vrb = vr_bytes(c, vr, nvr);
    PyObject *r = vrb ? py.CallObjArgs(c->m_get, kind_str[kind], vrb, NULL) : NULL;
    fmi2Status st = take_reply(r, out, nvr * size, &msgs, &mlen, err, sizeof err);
    if (r)
        py.DecRef(r);
    if (vrb)
        py.DecRef(vrb);
    py.GILRelease(g);
    finish(c, msgs, mlen, err);
    return st;
}

static fmi2Status fast_set(Comp *c, int kind, const fmi2ValueReference vr[], size_t nvr,
                           const void *vals, size_t nbytes)
{
    char *msgs;
    size_t mlen;
    char err[600] = "";
    invalidate(c);
    PyGILState_STATE g = py.GILEnsure();
    PyObject *vrb = vr_bytes(c, vr, nvr);
    PyObject *valb = py.BytesFrom((const char *)vals, (Py_ssize_t)nbytes);
    PyObject *r = (vrb && valb) ? py.CallObjArgs(c->m_set, kind_str[kind], vrb, valb, NULL)
                                : NULL;
    fmi2Status st = take_reply(r, NULL, 0, &msgs, &mlen, err, sizeof err);
    if (r)
        py.DecRef(r);
    if (vrb)
        py.DecRef(vrb);
    if (valb)
        py.DecRef(valb);
    py.GILRelease(g);
    finish(c, msgs, mlen, err);
    return st;
}

/* ---- inquiry ---------------------------------------------------------------- */
FMI2_Export const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
FMI2_Export const char *fmi2GetVersion(void) { return fmi2Version; }

/* ---- the resources folder beside this binary (.../binaries/linux64/X.so) ---- */
static void own_resources(char *out, size_t n)
{
    Dl_info info;
    char path[PATH_MAX];
    out[0] = '\0';
    if (!dladdr((void *)fmi2GetVersion, &info) || !info.dli_fname ||
        !realpath(info.dli_fname, path))
        return;
    for (int up = 0; up < 3; up++) {
        char *s = strrchr(path, '/');
        if (!s)
            return;
        *s = '\0';
    }
    snprintf(out, n, "%s/resources", path);
}

/* The shared memory's addresses from the Python part (the GIL held):
 * bytes of 12 little-endian uint64 (ctl, in_kind, out_kind, lo, hi, inv, outv,
 * changed, mark, step_idx, stepv, n).  Without them every call goes to Python. */
static void attach_shared(Comp *c)
{
    PyObject *r = py.CallMethod(c->inst, "shared", NULL);
    char *buf;
    Py_ssize_t len;
    uint64_t a[12];
    if (r && py.BytesAsStringAndSize(r, &buf, &len) == 0 && len == (Py_ssize_t)sizeof a) {
        memcpy(a, buf, sizeof a);
        c->sh.ctl = (int32_t *)(uintptr_t)a[0];
        c->sh.in_kind = (int32_t *)(uintptr_t)a[1];
        c->sh.out_kind = (int32_t *)(uintptr_t)a[2];
        c->sh.lo = (double *)(uintptr_t)a[3];
        c->sh.hi = (double *)(uintptr_t)a[4];
        c->sh.inv = (double *)(uintptr_t)a[5];
        c->sh.outv = (double *)(uintptr_t)a[6];
        c->sh.changed = (int32_t *)(uintptr_t)a[7];
        c->sh.mark = (int32_t *)(uintptr_t)a[8];
        c->sh.step_idx = (int32_t *)(uintptr_t)a[9];
        c->sh.stepv = (double *)(uintptr_t)a[10];
        c->sh.n = a[11];
        c->has_sh = 1;
    } else
        py.ErrClear();
    if (r)
        py.DecRef(r);
    if (!c->has_sh)
        return;
    /* the inputs' names, for sync_inputs (none: Python reads the list) */
    PyObject *t = py.CallMethod(c->inst, "input_names", NULL);
    if (t && py.TupleSize(t) == (Py_ssize_t)c->sh.n) {
        c->in_names = calloc(c->sh.n ? c->sh.n : 1, sizeof *c->in_names);
        for (uint64_t i = 0; c->in_names && i < c->sh.n; i++) {
            PyObject *s = py.TupleGetItem(t, (Py_ssize_t)i);
            const char *u = s ? py.UnicodeAsUTF8(s) : NULL;
            if (u && u[0]) {
                py.IncRef(s);
                c->in_names[i] = s;
            }
        }
    }
    if (!t || py.ErrOccurred())
        py.ErrClear();
    if (t)
        py.DecRef(t);
}

/* Before a get or fmi2DoStep enters Python (the GIL held): the inputs the
 * sets changed, stored into the slave's inputs (bridge.Instance.input_names)
 * as Python's _sync would store them; the list cleared and SH_SYNCED set, so
 * that Python only notes that inputs changed.  On any failure nothing is
 * cleared: Python then stores them all itself (storing one twice is
 * harmless). */
static void sync_inputs(Comp *c)
{
    Shared *s = &c->sh;
    if (!c->has_sh || !c->in_names || !s->ctl[SH_PENDING] || s->ctl[SH_NCHANGED] <= 0)
        return;
    PyObject *slave = py.GetAttr(c->inst, s_slave);
    PyObject *u = slave ? py.GetAttr(slave, s_u) : NULL;
    int ok = u != NULL;
    int32_t n = s->ctl[SH_NCHANGED];
    for (int32_t i = 0; ok && i < n; i++) {
        int32_t vr = s->changed[i];
        PyObject *name = vr >= 0 && (uint64_t)vr < s->n ? c->in_names[vr] : NULL;
        if (!name) {
            ok = 0;
            break;
        }
        double x = s->inv[vr];
        int k = s->in_kind[vr];
        PyObject *v = k == 1 ? py.FloatFromDouble(x)
                    : k == 2 ? py.LongFromLong((long)x)
                    : k == 3 ? py.BoolFromLong(x != 0.0) : NULL;
        if (!v || py.DictSetItem(u, name, v) != 0)
            ok = 0;
        if (v)
            py.DecRef(v);
    }
    if (ok) {
        s->ctl[SH_NCHANGED] = 0;
        if (s->ctl[SH_GEN] + 1 >= SH_GEN_WRAP) { /* as bridge._clear_marks */
            for (uint64_t i = 0; i < s->n; i++)
                s->mark[i] = 0;
            s->ctl[SH_GEN] = 1;
        } else
            s->ctl[SH_GEN]++; /* the marks of this list are stale from now */
        s->ctl[SH_SYNCED] = 1;
    } else
        py.ErrClear();
    if (u)
        py.DecRef(u);
    if (slave)
        py.DecRef(slave);
}

FMI2_Export fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType,
                                          fmi2String fmuGUID, fmi2String fmuResourceLocation,
                                          const fmi2CallbackFunctions *functions,
                                          fmi2Boolean visible, fmi2Boolean loggingOn)
{
    const char *name = instanceName ? instanceName : HM440_MODEL;
    if (fmuType != fmi2CoSimulation) {
        logmsg(functions, name, fmi2Error, "logStatusError",
               "fmi2Instantiate: " HM440_MODEL " is a co-simulation FMU only "
               "(fmuType must be fmi2CoSimulation)");
        return NULL;
    }
    pthread_once(&py_once, load_python);
    if (!py_ok) {
        char msg[sizeof py_why + 64];
        snprintf(msg, sizeof msg, "fmi2Instantiate: %s", py_why);
        logmsg(functions, name, fmi2Error, "logStatusError", msg);
        return NULL;
    }
    Comp *c = calloc(1, sizeof *c);
    if (!c)
        return NULL;
    if (functions)
        memcpy(&c->cb, functions, sizeof c->cb);
    c->name = strdup(name);
    pthread_mutex_init(&c->lock, NULL);
    char res[PATH_MAX + 16];
    own_resources(res, sizeof res);

    PyGILState_STATE g = py.GILEnsure();
    char err[2048] = "";
    PyObject *bridge = NULL, *pair = NULL, *reply = NULL;
    Reply r;
    memset(&r, 0, sizeof r);
    int ok = 0;
    /* sys.path gets the resources folder (the runtime package lives there) */
    PyObject *sys = py.ImportModule("sys");
    PyObject *path = sys ? py.GetAttrString(sys, "path") : NULL;
    PyObject *ins = path ? py.CallMethod(path, "insert", "(is)", 0, res) : NULL;
    if (ins) {
        py.DecRef(ins);
        bridge = py.ImportModule(HM440_RUNTIME ".fmu.bridge");
        if (path) { /* the bridge keeps its own entry; leave no duplicate */
            PyObject *rm = py.CallMethod(path, "remove", "(s)", res);
            if (rm)
                py.DecRef(rm);
            else
                py.ErrClear();
        }
    }
    if (bridge)
        pair = py.CallMethod(bridge, "instantiate", "(sssssii)", HM440_MODEL, name,
                             fmuGUID ? fmuGUID : "", fmuResourceLocation ? fmuResourceLocation : "",
                             res, visible ? 1 : 0, loggingOn ? 1 : 0);
    if (pair) {
        PyObject *inst = py.TupleGetItem(pair, 0); /* borrowed */
        reply = inst ? py.TupleGetItem(pair, 1) : NULL;
        ok = reply && parse_reply(reply, &r);
        if (!ok)
            py_error_text(err, sizeof err);
        else if (r.status <= fmi2Warning) { /* an Instance, not None */
            c->m_get = py.GetAttrString(inst, "get");
            c->m_set = py.GetAttrString(inst, "set");
            c->m_step = py.GetAttrString(inst, "do_step");
            static const char *kinds[] = {"Real", "Integer", "Boolean", "String"};
            for (int k = 0; k < 4; k++)
                if (!kind_str[k])
                    kind_str[k] = py.InternFromString(kinds[k]); /* kept for good */
            if (!s_slave)
                s_slave = py.InternFromString("slave");
            if (!s_u)
                s_u = py.InternFromString("_u");
            if (c->m_get && c->m_set && c->m_step && kind_str[3] && s_slave && s_u) {
                py.IncRef(inst);
                c->inst = inst;
                attach_shared(c);
            } else {
                py_error_text(err, sizeof err);
                ok = 0;
            }
        }
    } else
        py_error_text(err, sizeof err);
    if (pair)
        py.DecRef(pair);
    if (bridge)
        py.DecRef(bridge);
    if (path)
        py.DecRef(path);
    if (sys)
        py.DecRef(sys);
    py.GILRelease(g);

    if (ok) {
        if (loggingOn) {
            char msg[sizeof py_where + 32];
            snprintf(msg, sizeof msg, "running on %s", py_where);
            logmsg(&c->cb, c->name, fmi2OK, "logAll", msg);
        }
        emit(&c->cb, c->name, &r);
    } else {
        char msg[2200];
        snprintf(msg, sizeof msg, "fmi2Instantiate: cannot start the FMU's Python part (%s) "
                 "with %s", err, py_where);
        logmsg(&c->cb, c->name, fmi2Error, "logStatusError", msg);
    }
    reply_free(&r);
    if (!c->inst) {
        free(c->name);
        pthread_mutex_destroy(&c->lock);
        free(c);
        return NULL;
    }
    return c;
}

/* ---- the rest of the API ---------------------------------------------------- */
#define COMP(c)                                                                     \
    Comp *c = (Comp *)c_;                                                           \
    if (!c || !c->inst)                                                             \
        return fmi2Error;

static fmi2Status simple(Comp *c, const char *method)
{
    Reply r;
    fmi2Status st = CALL(c, &r, method, NULL, NULL);
    reply_free(&r);
    return st;
}

FMI2_Export void fmi2FreeInstance(fmi2Component c_)
{
    Comp *c = (Comp *)c_;
    if (!c)
        return;
    if (c->inst) {
        Reply r;
        CALL(c, &r, "free", NULL, NULL);
        reply_free(&r);
        PyGILState_STATE g = py.GILEnsure();
        py.DecRef(c->m_get);
        py.DecRef(c->m_set);
        py.DecRef(c->m_step);
        py.DecRef(c->inst);
        for (uint64_t i = 0; c->in_names && i < c->sh.n; i++)
            if (c->in_names[i])
                py.DecRef(c->in_names[i]);
        for (unsigned i = 0; i < VRB_CACHE; i++) {
            if (c->vrb[i].b)
                py.DecRef(c->vrb[i].b);
            free(c->vrb[i].vr);
        }
        py.GILRelease(g);
        c->inst = NULL;
    }
    for (size_t i = 0; i < c->nstates; i++) {
        free(c->states[i]->blob);
        free(c->states[i]);
    }
    free(c->states);
    free(c->in_names);
    free(c->strbuf);
    free(c->strptr);
    free(c->name);
    pthread_mutex_destroy(&c->lock);
    free(c);
}

FMI2_Export fmi2Status fmi2SetDebugLogging(fmi2Component c_, fmi2Boolean loggingOn,
                                           size_t nCategories, const fmi2String categories[])
{
    COMP(c);
    (void)nCategories;
    (void)categories;
    Reply r;
    fmi2Status st = CALL(c, &r, "set_debug_logging", "(i)", loggingOn ? 1 : 0);
    reply_free(&r);
    return st;
}

FMI2_Export fmi2Status fmi2SetupExperiment(fmi2Component c_, fmi2Boolean toleranceDefined,
                                           fmi2Real tolerance, fmi2Real startTime,
                                           fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    COMP(c);
    Reply r;
    fmi2Status st = CALL(c, &r, "setup_experiment", "(didid)", startTime,
                         stopTimeDefined ? 1 : 0, stopTime, toleranceDefined ? 1 : 0, tolerance);
    reply_free(&r);
    return st;
}

FMI2_Export fmi2Status fmi2EnterInitializationMode(fmi2Component c_)
{
    COMP(c);
    return simple(c, "enter_initialization_mode");
}

FMI2_Export fmi2Status fmi2ExitInitializationMode(fmi2Component c_)
{
    COMP(c);
    return simple(c, "exit_initialization_mode");
}

FMI2_Export fmi2Status fmi2Terminate(fmi2Component c_)
{
    COMP(c);
    return simple(c, "terminate");
}

FMI2_Export fmi2Status fmi2Reset(fmi2Component c_)
{
    COMP(c);
    return simple(c, "reset");
}

FMI2_Export fmi2Status fmi2DoStep(fmi2Component c_, fmi2Real currentCommunicationPoint,
                                  fmi2Real communicationStepSize,
                                  fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    COMP(c);
    (void)noSetFMUStatePriorToCurrentPoint;
    char *msgs;
    size_t mlen;
    char err[600] = "";
    invalidate(c);
    PyGILState_STATE g = py.GILEnsure();
    sync_inputs(c);
    PyObject *t = py.FloatFromDouble(currentCommunicationPoint);
    PyObject *h = py.FloatFromDouble(communicationStepSize);
    PyObject *r = (t && h) ? py.CallObjArgs(c->m_step, t, h, NULL) : NULL;
    fmi2Status st = take_reply(r, NULL, 0, &msgs, &mlen, err, sizeof err);
    if (r)
        py.DecRef(r);
    if (t)
        py.DecRef(t);
    if (h)
        py.DecRef(h);
    py.GILRelease(g);
    finish(c, msgs, mlen, err);
    return st;
}

/* ---- values ------------------------------------------------------------------ */
static fmi2Status get_values(Comp *c, int k, const char *kind, const fmi2ValueReference vr[],
                             size_t nvr, void *out, size_t size)
{
    /* a zero-length get goes to the Python half like any other: it obeys
       the state machine (fmi2Error outside the states that allow a get) */
    if (nvr && (!vr || !out)) {
        logmsg(&c->cb, c->name, fmi2Error, "logStatusError", "fmi2Get: NULL array");
        return fmi2Error;
    }
    if (size && nvr) {
        if (shared_get(c, k + 1, vr, nvr, out))
            return fmi2OK;
        return fast_get(c, k, vr, nvr, out, size);
    }
    PyGILState_STATE g = py.GILEnsure();
    PyObject *vrb = bytes_with_gil(vr, nvr * sizeof(fmi2ValueReference));
    py.GILRelease(g);
    Reply r;
    fmi2Status st = CALL(c, &r, "get", "(sO)", kind, vrb);
    g = py.GILEnsure();
    if (vrb)
        py.DecRef(vrb);
    py.GILRelease(g);
    if (st <= fmi2Warning && nvr) {
        if (size && r.plen == nvr * size)
            memcpy(out, r.payload, r.plen);
        else if (size) {
            logmsg(&c->cb, c->name, fmi2Error, "logStatusError", "fmi2Get: wrong reply size");
            st = fmi2Error;
        }
    }
    if (st <= fmi2Warning && !size && nvr) { /* strings: NUL-separated, kept until the next call */
        free(c->strbuf);
        c->strbuf = r.payload;
        r.payload = NULL;
        if (c->ptrcap < nvr) {
            free(c->strptr);
            c->strptr = malloc(nvr * sizeof *c->strptr);
            c->ptrcap = c->strptr ? nvr : 0;
        }
        size_t k = 0;
        for (size_t i = 0; i < nvr && c->strptr; i++) {
            c->strptr[i] = c->strbuf + k;
            k += strlen(c->strbuf + k) + 1;
            if (k > r.plen) {
                st = fmi2Error;
                break;
            }
        }
        if (st <= fmi2Warning && c->strptr)
            memcpy(out, c->strptr, nvr * sizeof *c->strptr);
    }
    reply_free(&r);
    return st;
}

static fmi2Status set_values(Comp *c, int k, const char *kind, const fmi2ValueReference vr[],
                             size_t nvr, const void *vals, size_t size)
{
    /* a zero-length set obeys the state machine like any other (see get_values) */
    if (nvr && (!vr || !vals)) {
        logmsg(&c->cb, c->name, fmi2Error, "logStatusError", "fmi2Set: NULL array");
        return fmi2Error;
    }
    if (size && nvr) {
        if (shared_set(c, k + 1, vr, nvr, vals))
            return fmi2OK;
        return fast_set(c, k, vr, nvr, vals, nvr * size);
    }
    char *joined = NULL;
    size_t jlen = 0;
    if (!size) { /* strings: join with NULs */
        const fmi2String *s = (const fmi2String *)vals;
        for (size_t i = 0; i < nvr; i++)
            jlen += (s[i] ? strlen(s[i]) : 0) + 1;
        joined = malloc(jlen ? jlen : 1);
        if (!joined)
            return fmi2Error;
        size_t k = 0;
        for (size_t i = 0; i < nvr; i++) {
            size_t n = s[i] ? strlen(s[i]) : 0;
            memcpy(joined + k, s[i] ? s[i] : "", n);
            joined[k + n] = '\0';
            k += n + 1;
        }
    }
    PyGILState_STATE g = py.GILEnsure();
    PyObject *vrb = bytes_with_gil(vr, nvr * sizeof(fmi2ValueReference));
    PyObject *valb = size ? bytes_with_gil(vals, nvr * size) : bytes_with_gil(joined, jlen);
    py.GILRelease(g);
    free(joined);
    Reply r;
    fmi2Status st = CALL(c, &r, "set", "(sOO)", kind, vrb, valb);
    g = py.GILEnsure();
    if (vrb)
        py.DecRef(vrb);
    if (valb)
        py.DecRef(valb);
    py.GILRelease(g);
    reply_free(&r);
    return st;
}

FMI2_Export fmi2Status fmi2GetReal(fmi2Component c_, const fmi2ValueReference vr[], size_t nvr,
                                   fmi2Real value[])
{
    COMP(c);
    return get_values(c, K_REAL, "Real", vr, nvr, value, sizeof(fmi2Real));
}
FMI2_Export fmi2Status fmi2GetInteger(fmi2Component c_, const fmi2ValueReference vr[],
                                      size_t nvr, fmi2Integer value[])
{
    COMP(c);
    return get_values(c, K_INTEGER, "Integer", vr, nvr, value, sizeof(fmi2Integer));
}
FMI2_Export fmi2Status fmi2GetBoolean(fmi2Component c_, const fmi2ValueReference vr[],
                                      size_t nvr, fmi2Boolean value[])
{
    COMP(c);
    return get_values(c, K_BOOLEAN, "Boolean", vr, nvr, value, sizeof(fmi2Boolean));
}
FMI2_Export fmi2Status fmi2GetString(fmi2Component c_, const fmi2ValueReference vr[],
                                     size_t nvr, fmi2String value[])
{
    COMP(c);
    return get_values(c, K_STRING, "String", vr, nvr, value, 0);
}
FMI2_Export fmi2Status fmi2SetReal(fmi2Component c_, const fmi2ValueReference vr[], size_t nvr,
                                   const fmi2Real value[])
{
    COMP(c);
    return set_values(c, K_REAL, "Real", vr, nvr, value, sizeof(fmi2Real));
}
FMI2_Export fmi2Status fmi2SetInteger(fmi2Component c_, const fmi2ValueReference vr[],
                                      size_t nvr, const fmi2Integer value[])
{
    COMP(c);
    return set_values(c, K_INTEGER, "Integer", vr, nvr, value, sizeof(fmi2Integer));
}
FMI2_Export fmi2Status fmi2SetBoolean(fmi2Component c_, const fmi2ValueReference vr[],
                                      size_t nvr, const fmi2Boolean value[])
{
    COMP(c);
    return set_values(c, K_BOOLEAN, "Boolean", vr, nvr, value, sizeof(fmi2Boolean));
}
FMI2_Export fmi2Status fmi2SetString(fmi2Component c_, const fmi2ValueReference vr[],
                                     size_t nvr, const fmi2String value[])
{
    COMP(c);
    return set_values(c, K_STRING, "String", vr, nvr, value, 0);
}

/* ---- FMU states: handles registered per instance, so a pointer that is not
 * ours is refused instead of dereferenced ---------------------------------- */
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
    logmsg(&c->cb, c->name, fmi2Error, "logStatusError", msg);
}

FMI2_Export fmi2Status fmi2GetFMUstate(fmi2Component c_, fmi2FMUstate *FMUstate)
{
    COMP(c);
    if (!FMUstate)
        return fmi2Error;
    State *s = find_state(c, *FMUstate, NULL);
    Reply r;
    fmi2Status st = CALL(c, &r, "get_state", "(L)", (long long)(s ? s->id : 0));
    if (st <= fmi2Warning && r.plen == 8) {
        int64_t id;
        memcpy(&id, r.payload, 8);
        if (!s)
            s = new_state(c, id);
        if (s) {
            free(s->blob);
            s->blob = NULL;
            *FMUstate = s;
        } else
            st = fmi2Error;
    } else if (st <= fmi2Warning)
        st = fmi2Error;
    reply_free(&r);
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
    Reply r;
    fmi2Status st = CALL(c, &r, "set_state", "(L)", (long long)s->id);
    reply_free(&r);
    return st;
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
    Reply r;
    fmi2Status st = CALL(c, &r, "free_state", "(L)", (long long)s->id);
    reply_free(&r);
    free(s->blob);
    free(s);
    c->states[i] = c->states[--c->nstates];
    *FMUstate = NULL;
    return st;
}

static fmi2Status serialize(Comp *c, State *s)
{
    if (s->blob)
        return fmi2OK;
    Reply r;
    fmi2Status st = CALL(c, &r, "serialize", "(L)", (long long)s->id);
    if (st <= fmi2Warning) {
        s->blob = r.payload;
        s->blen = r.plen;
        r.payload = NULL;
    }
    reply_free(&r);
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
        logmsg(&c->cb, c->name, fmi2Error, "logStatusError", msg);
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
        logmsg(&c->cb, c->name, fmi2Error, "logStatusError",
               "fmi2DeSerializeFMUstate: NULL argument");
        return fmi2Error;
    }
    PyGILState_STATE g = py.GILEnsure();
    PyObject *blob = bytes_with_gil(serializedState ? (const void *)serializedState : "", size);
    py.GILRelease(g);
    Reply r;
    fmi2Status st = CALL(c, &r, "deserialize", "(O)", blob);
    g = py.GILEnsure();
    if (blob)
        py.DecRef(blob);
    py.GILRelease(g);
    if (st <= fmi2Warning && r.plen == 8) {
        int64_t id;
        memcpy(&id, r.payload, 8);
        State *s = find_state(c, *FMUstate, NULL);
        if (s) { /* overwrite the given state */
            Reply r2;
            CALL(c, &r2, "free_state", "(L)", (long long)s->id);
            reply_free(&r2);
            free(s->blob);
            s->blob = NULL;
            s->id = id;
        } else
            s = new_state(c, id);
        if (s)
            *FMUstate = s;
        else
            st = fmi2Error;
    } else if (st <= fmi2Warning)
        st = fmi2Error;
    reply_free(&r);
    return st;
}

/* ---- not provided (the model description says so) ---------------------------- */
static fmi2Status unsupported(fmi2Component c_, const char *fn, const char *why)
{
    Comp *c = (Comp *)c_;
    char msg[300];
    snprintf(msg, sizeof msg, "%s: not supported by this FMU (%s)", fn, why);
    logmsg(c ? &c->cb : NULL, c ? c->name : NULL, fmi2Error, "logStatusError", msg);
    return fmi2Error;
}

FMI2_Export fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference a[],
                                                    size_t na, const fmi2ValueReference b[],
                                                    size_t nb, const fmi2Real dv[], fmi2Real df[])
{
    (void)a, (void)na, (void)b, (void)nb, (void)dv, (void)df;
    return unsupported(c, "fmi2GetDirectionalDerivative", "providesDirectionalDerivative=false");
}
FMI2_Export fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                                   size_t nvr, const fmi2Integer order[],
                                                   const fmi2Real value[])
{
    (void)vr, (void)nvr, (void)order, (void)value;
    return unsupported(c, "fmi2SetRealInputDerivatives",
                       "canInterpolateInputs=false; connect the *_rate/*_acceleration inputs");
}
FMI2_Export fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                                    size_t nvr, const fmi2Integer order[],
                                                    fmi2Real value[])
{
    (void)vr, (void)nvr, (void)order, (void)value;
    return unsupported(c, "fmi2GetRealOutputDerivatives",
                       "maxOutputDerivativeOrder=0; read the *_rate/*_acceleration outputs");
}
FMI2_Export fmi2Status fmi2CancelStep(fmi2Component c)
{
    return unsupported(c, "fmi2CancelStep", "steps are synchronous");
}
FMI2_Export fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *v)
{
    (void)s, (void)v;
    return unsupported(c, "fmi2GetStatus", "steps are synchronous");
}
FMI2_Export fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v)
{
    (void)s, (void)v;
    return unsupported(c, "fmi2GetRealStatus", "steps are synchronous");
}
FMI2_Export fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s,
                                            fmi2Integer *v)
{
    (void)s, (void)v;
    return unsupported(c, "fmi2GetIntegerStatus", "steps are synchronous");
}
FMI2_Export fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s,
                                            fmi2Boolean *v)
{
    (void)s, (void)v;
    return unsupported(c, "fmi2GetBooleanStatus", "steps are synchronous");
}
FMI2_Export fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s,
                                           fmi2String *v)
{
    (void)s, (void)v;
    return unsupported(c, "fmi2GetStringStatus", "steps are synchronous");
}

/* ---- a communication point in one call (for a master; not part of FMI) ------
 * hm440_batch runs a list of operations in order: FMI calls through the
 * function pointers given (of any FMU: this binary's or another's) and
 * copies of single values between the callers' buffers.  A master that
 * finds this symbol can make one call per step instead of one ctypes call
 * per FMI call (hm440.cosim.master).  It stops at the first call whose status
 * is fmi2Error or worse: returns its index and the status in *status; -1
 * when every call returned fmi2OK or fmi2Warning. */
typedef struct {
    int32_t op;  /* HB_* */
    int32_t pad;
    void *fn;    /* HB_GET, HB_SET: fmi2Get/Set<Type>; HB_STEP: fmi2DoStep */
    void *comp;  /* its fmi2Component */
    const fmi2ValueReference *vr;
    size_t n;
    void *a;     /* GET/SET: the values; COPY, INT2DBL, TIME: the destination */
    const void *b; /* COPY, INT2DBL: the source */
} HBOp;
enum { HB_GET, HB_SET, HB_STEP, HB_COPY8, HB_COPY4, HB_INT2DBL, HB_TIME };

typedef fmi2Status (*hb_get_fn)(void *, const fmi2ValueReference *, size_t, void *);
typedef fmi2Status (*hb_set_fn)(void *, const fmi2ValueReference *, size_t, const void *);
typedef fmi2Status (*hb_step_fn)(void *, fmi2Real, fmi2Real, fmi2Boolean);

FMI2_Export int hm440_batch(const HBOp *ops, size_t nops, double t, double h, int32_t *status)
{
    for (size_t i = 0; i < nops; i++) {
        const HBOp *o = &ops[i];
        fmi2Status st = fmi2OK;
        switch (o->op) {
        case HB_GET:
            st = ((hb_get_fn)o->fn)(o->comp, o->vr, o->n, o->a);
            break;
        case HB_SET:
            st = ((hb_set_fn)o->fn)(o->comp, o->vr, o->n, o->a);
            break;
        case HB_STEP:
            st = ((hb_step_fn)o->fn)(o->comp, t, h, fmi2True);
            break;
        case HB_COPY8:
            memcpy(o->a, o->b, 8);
            break;
        case HB_COPY4:
            memcpy(o->a, o->b, 4);
            break;
        case HB_INT2DBL:
            *(double *)o->a = (double)*(const int32_t *)o->b;
            break;
        case HB_TIME:
            *(double *)o->a = t;
            break;
        default:
            *status = fmi2Fatal;
            return (int)i;
        }
        if (st > fmi2Warning) {
            *status = st;
            return (int)i;
        }
    }
    *status = fmi2OK;
    return -1;
}
