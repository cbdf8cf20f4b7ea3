/* A C FMI 2.0 host with nothing of Python: dlopen, dlsym, and a small
 * command language so that tests can drive any call sequence.
 *
 *   host CMD...      each CMD one argument, run in order, one output line each:
 *   load:DIR:GUID    dlopen DIR/binaries/linux64/<id>.so (id = last path part of DIR;
 *                    compiled for Windows: LoadLibrary of DIR/binaries/win64/<id>.dll)
 *                    and fmi2Instantiate it (resources = file://DIR/resources);
 *                    further commands act on this instance
 *   setup:T  enter  exit  term  reset  free
 *   step:N:H         N fmi2DoStep of H from the current time (stops at the first
 *                    status > Warning)
 *   stepat:T:H       one fmi2DoStep of H from communication point T (any T; the
 *                    host's current time is not changed)
 *   setr:VR:X  seti:VR:N  setb:VR:0|1  sets:VR:TEXT
 *   getr:VR  geti:VR  gets:VR
 *   save             fmi2GetFMUstate + serialize (kept)
 *   restore          fmi2DeSerializeFMUstate of the kept blob + fmi2SetFMUstate
 *   blob:TEXT        fmi2DeSerializeFMUstate of TEXT (a blob that is not ours)
 *   bogus            fmi2SetFMUstate with a pointer that is no state
 *
 * Output: "CMD -> STATUS [VALUE]"; FMU messages as "log STATUS CATEGORY: TEXT".
 * Exit code 0 when all commands ran (whatever their statuses), 2 for a
 * usage error.  A crash of the FMU shows as a signal exit.
 */
#ifdef _WIN32
#define __USE_MINGW_ANSI_STDIO 1
#include <windows.h>
#define PLATFORM "win64"
#define SUFFIX ".dll"
static void *dlopen(const char *p, int flags) { (void)flags; return (void *)LoadLibraryA(p); }
static void *dlsym(void *h, const char *n) { return (void *)GetProcAddress((HMODULE)h, n); }
static const char *dlerror(void) { return "LoadLibrary failed"; }
#define RTLD_NOW 0
#define RTLD_LOCAL 0
#else
#include <dlfcn.h>
#define PLATFORM "linux64"
#define SUFFIX ".so"
#endif
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef void *C;
typedef unsigned int VR;
typedef int ST;
typedef struct {
    void (*logger)(void *, const char *, int, const char *, const char *, ...);
    void *(*alloc)(size_t, size_t);
    void (*freem)(void *);
    void (*stepFinished)(void *, int);
    void *env;
} CB;

static void logger(void *e, const char *n, int s, const char *c, const char *m, ...)
{
    (void)e;
    va_list ap;
    va_start(ap, m);
    printf("log %d %s %s: ", s, n, c);
    vprintf(m, ap);
    printf("\n");
    va_end(ap);
    fflush(stdout);
}

static struct {
    C (*inst)(const char *, int, const char *, const char *, const CB *, int, int);
    void (*freei)(C);
    ST (*setup)(C, int, double, double, int, double);
    ST (*enter)(C), (*exitm)(C), (*term)(C), (*reset)(C);
    ST (*dostep)(C, double, double, int);
    ST (*getr)(C, const VR *, size_t, double *), (*setr)(C, const VR *, size_t, const double *);
    ST (*geti)(C, const VR *, size_t, int *), (*seti)(C, const VR *, size_t, const int *);
    ST (*gets)(C, const VR *, size_t, const char **), (*sets)(C, const VR *, size_t, const char **);
    ST (*getst)(C, void **), (*setst)(C, void *), (*freest)(C, void **);
    ST (*size)(C, void *, size_t *), (*ser)(C, void *, char *, size_t);
    ST (*deser)(C, const char *, size_t, void **);
} f;

static CB cb = {logger, calloc, free, NULL, NULL};

int main(int argc, char **argv)
{
    C c = NULL;
    double t = 0.0;
    char *blob = NULL;
    size_t blen = 0;
    for (int i = 1; i < argc; i++) {
        char *a = argv[i], buf[4096];
        snprintf(buf, sizeof buf, "%s", a);
        char *cmd = strtok(buf, ":"), *p1 = strtok(NULL, ":"), *p2 = strtok(NULL, "");
        ST s = -1;
        char val[1200] = "";
        if (!strcmp(cmd, "load") && p1 && p2) {
            const char *id = strrchr(p1, '/') ? strrchr(p1, '/') + 1 : p1;
            char so[2048], res[2048];
            snprintf(so, sizeof so, "%s/binaries/" PLATFORM "/%s" SUFFIX, p1, id);
            snprintf(res, sizeof res, "file://%s/resources", p1);
            void *h = dlopen(so, RTLD_NOW | RTLD_LOCAL);
            if (!h) {
                printf("%s -> dlopen failed: %s\n", a, dlerror());
                continue;
            }
#define S(field, name) *(void **)&f.field = dlsym(h, name)
            S(inst, "fmi2Instantiate"); S(freei, "fmi2FreeInstance");
            S(setup, "fmi2SetupExperiment"); S(enter, "fmi2EnterInitializationMode");
            S(exitm, "fmi2ExitInitializationMode"); S(term, "fmi2Terminate");
            S(reset, "fmi2Reset"); S(dostep, "fmi2DoStep");
            S(getr, "fmi2GetReal"); S(setr, "fmi2SetReal");
            S(geti, "fmi2GetInteger"); S(seti, "fmi2SetInteger");
            S(gets, "fmi2GetString"); S(sets, "fmi2SetString");
            S(getst, "fmi2GetFMUstate"); S(setst, "fmi2SetFMUstate");
            S(freest, "fmi2FreeFMUstate"); S(size, "fmi2SerializedFMUstateSize");
            S(ser, "fmi2SerializeFMUstate"); S(deser, "fmi2DeSerializeFMUstate");
            c = f.inst(id, 1, p2, res, &cb, 0, 1);
            t = 0.0;
            printf("%s -> %s\n", a, c ? "instance" : "NULL");
            fflush(stdout);
            continue;
        }
        if (!c) {
            printf("%s -> no instance\n", a);
            continue;
        }
        if (!strcmp(cmd, "setup") && p1) {
            t = atof(p1);
            s = f.setup(c, 0, 0.0, t, 0, 0.0);
        } else if (!strcmp(cmd, "enter"))
            s = f.enter(c);
        else if (!strcmp(cmd, "exit"))
            s = f.exitm(c);
        else if (!strcmp(cmd, "term"))
            s = f.term(c);
        else if (!strcmp(cmd, "reset")) {
            s = f.reset(c);
            t = 0.0;
        } else if (!strcmp(cmd, "free")) {
            f.freei(c);
            c = NULL;
            s = 0;
        } else if (!strcmp(cmd, "step") && p1 && p2) {
            int n = atoi(p1), k;
            double h = atof(p2);
            s = 0;
            for (k = 0; k < n && s <= 1; k++) {
                s = f.dostep(c, t, h, 1);
                if (s <= 1)
                    t += h;
            }
            snprintf(val, sizeof val, "%d steps", k);
        } else if (!strcmp(cmd, "stepat") && p1 && p2) { /* one step from a given time */
            s = f.dostep(c, atof(p1), atof(p2), 1);
        } else if (!strcmp(cmd, "setr") && p1 && p2) {
            VR vr = (VR)atoi(p1);
            double x = strtod(p2, NULL);
            s = f.setr(c, &vr, 1, &x);
        } else if ((!strcmp(cmd, "seti") || !strcmp(cmd, "setb")) && p1 && p2) {
            VR vr = (VR)atoi(p1);
            int x = atoi(p2);
            s = f.seti(c, &vr, 1, &x);
        } else if (!strcmp(cmd, "sets") && p1 && p2) {
            VR vr = (VR)atoi(p1);
            const char *x = p2;
            s = f.sets(c, &vr, 1, &x);
        } else if (!strcmp(cmd, "getr") && p1) {
            VR vr = (VR)atoi(p1);
            double x = 0;
            s = f.getr(c, &vr, 1, &x);
            snprintf(val, sizeof val, "%.17g", x);
        } else if (!strcmp(cmd, "geti") && p1) {
            VR vr = (VR)atoi(p1);
            int x = 0;
            s = f.geti(c, &vr, 1, &x);
            snprintf(val, sizeof val, "%d", x);
        } else if (!strcmp(cmd, "gets") && p1) {
            VR vr = (VR)atoi(p1);
            const char *x = NULL;
            s = f.gets(c, &vr, 1, &x);
            snprintf(val, sizeof val, "%s", x ? x : "(null)");
        } else if (!strcmp(cmd, "save")) {
            void *st = NULL;
            s = f.getst(c, &st);
            size_t n = 0;
            if (s <= 1)
                s = f.size(c, st, &n);
            free(blob);
            blob = malloc(n ? n : 1);
            blen = n;
            if (s <= 1)
                s = f.ser(c, st, blob, n);
            f.freest(c, &st);
            snprintf(val, sizeof val, "%zu bytes", n);
        } else if (!strcmp(cmd, "restore") && blob) {
            void *st = NULL;
            s = f.deser(c, blob, blen, &st);
            if (s <= 1)
                s = f.setst(c, st);
            f.freest(c, &st);
        } else if (!strcmp(cmd, "blob")) {
            void *st = NULL;
            const char *text = p1 ? a + 5 : "";
            s = f.deser(c, text, strlen(text), &st);
            if (s <= 1) {
                s = f.setst(c, st);
                f.freest(c, &st);
            }
        } else if (!strcmp(cmd, "bogus")) {
            static char junk[64] = "not a state";
            s = f.setst(c, junk);
        } else {
            printf("usage: unknown command %s\n", a);
            return 2;
        }
        printf("%s -> %d%s%s\n", a, s, *val ? " " : "", val);
        fflush(stdout);
    }
    free(blob);
    if (c)
        f.freei(c);
    return 0;
}
