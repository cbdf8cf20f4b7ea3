/* Finding and starting the Python that runs the HM440 Python FMUs.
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
 * - The interpreter is never finalized (an FMU cannot know whether the host
 *   or another FMU still uses it); the binary is never unloaded
 *   (-z nodelete), so nothing of it is called after dlclose.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <limits.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "python.h"

#ifndef HM440_BUILD_LIBPYTHON
#define HM440_BUILD_LIBPYTHON ""
#endif
#ifndef HM440_BUILD_HOME
#define HM440_BUILD_HOME ""
#endif

PythonApi py;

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
    *(void **)&py.BuildValue = sym(h, "Py_BuildValue", &m);
    *(void **)&py.GetAttrString = sym(h, "PyObject_GetAttrString", &m);
    *(void **)&py.CallObject = sym(h, "PyObject_CallObject", &m);
    *(void **)&py.DecRef = sym(h, "Py_DecRef", &m);
    *(void **)&py.IncRef = sym(h, "Py_IncRef", &m);
    *(void **)&py.BytesFrom = sym(h, "PyBytes_FromStringAndSize", &m);
    *(void **)&py.BytesAsStringAndSize = sym(h, "PyBytes_AsStringAndSize", &m);
    *(void **)&py.TupleGetItem = sym(h, "PyTuple_GetItem", &m);
    *(void **)&py.TupleSize = sym(h, "PyTuple_Size", &m);
    *(void **)&py.ListNew = sym(h, "PyList_New", &m);
    *(void **)&py.ListSetItem = sym(h, "PyList_SetItem", &m);
    *(void **)&py.ListGetItem = sym(h, "PyList_GetItem", &m);
    *(void **)&py.ListSize = sym(h, "PyList_Size", &m);
    *(void **)&py.LongFromLongLong = sym(h, "PyLong_FromLongLong", &m);
    *(void **)&py.LongAsLongLong = sym(h, "PyLong_AsLongLong", &m);
    *(void **)&py.FloatFromDouble = sym(h, "PyFloat_FromDouble", &m);
    *(void **)&py.FloatAsDouble = sym(h, "PyFloat_AsDouble", &m);
    *(void **)&py.BoolFromLong = sym(h, "PyBool_FromLong", &m);
    *(void **)&py.ObjectIsTrue = sym(h, "PyObject_IsTrue", &m);
    *(void **)&py.UnicodeFromString = sym(h, "PyUnicode_FromString", &m);
    *(void **)&py.UnicodeAsUTF8 = sym(h, "PyUnicode_AsUTF8", &m);
    *(void **)&py.ErrOccurred = sym(h, "PyErr_Occurred", &m);
    *(void **)&py.ErrFetch = sym(h, "PyErr_Fetch", &m);
    *(void **)&py.ErrClear = sym(h, "PyErr_Clear", &m);
    *(void **)&py.ObjectStr = sym(h, "PyObject_Str", &m);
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

int python_start(const char **why)
{
    pthread_once(&py_once, load_python);
    *why = py_why;
    return py_ok;
}

const char *python_where(void)
{
    return py_where;
}

void python_error_text(char *out, size_t n)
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
