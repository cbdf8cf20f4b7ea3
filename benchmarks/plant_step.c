/* plant_step.c: the native plant FMUs stepped alone in C, CPU per 1 ms step.
 *
 *   plant_step N DIR:GUID:VR=X,VR=X... [DIR:GUID:...]
 *
 * For each FMU folder (unzipped, named by its model identifier): instantiate,
 * set the inputs given (value reference = value), initialize, take N steps of
 * 1 ms and print "NAME us_per_step" (process CPU time).  No master, no
 * recording: the model and the FMI layer alone.  (benchmarks/cosim_speed.py
 * builds and runs it.)
 */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "fmi/fmi2Functions.h"

static void logger(fmi2ComponentEnvironment e, fmi2String n, fmi2Status s, fmi2String c,
                   fmi2String m, ...)
{
    (void)e;
    if (s > fmi2OK)
        fprintf(stderr, "%s %d %s: %s\n", n, (int)s, c, m);
}

static double cpu(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

int main(int argc, char **argv)
{
    if (argc < 3) {
        fprintf(stderr, "usage: plant_step N DIR:GUID:VR=X,... ...\n");
        return 2;
    }
    long n = atol(argv[1]);
    for (int a = 2; a < argc; a++) {
        char buf[4096];
        snprintf(buf, sizeof buf, "%s", argv[a]);
        char *dir = strtok(buf, ":"), *guid = strtok(NULL, ":"), *sets = strtok(NULL, "");
        const char *id = strrchr(dir, '/') ? strrchr(dir, '/') + 1 : dir;
        char so[2048], res[2048];
        snprintf(so, sizeof so, "%s/binaries/linux64/%s.so", dir, id);
        snprintf(res, sizeof res, "file://%s/resources", dir);
        void *h = dlopen(so, RTLD_NOW | RTLD_LOCAL);
        if (!h) {
            fprintf(stderr, "%s\n", dlerror());
            return 1;
        }
        fmi2InstantiateTYPE *inst;
        fmi2SetupExperimentTYPE *setup;
        fmi2EnterInitializationModeTYPE *enter;
        fmi2ExitInitializationModeTYPE *exitm;
        fmi2DoStepTYPE *step;
        fmi2SetRealTYPE *setr;
        fmi2FreeInstanceTYPE *freei;
        *(void **)&inst = dlsym(h, "fmi2Instantiate");
        *(void **)&setup = dlsym(h, "fmi2SetupExperiment");
        *(void **)&enter = dlsym(h, "fmi2EnterInitializationMode");
        *(void **)&exitm = dlsym(h, "fmi2ExitInitializationMode");
        *(void **)&step = dlsym(h, "fmi2DoStep");
        *(void **)&setr = dlsym(h, "fmi2SetReal");
        *(void **)&freei = dlsym(h, "fmi2FreeInstance");
        fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
        fmi2Component c = inst(id, fmi2CoSimulation, guid, res, &cb, fmi2False, fmi2False);
        if (!c)
            return 1;
        setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
        for (char *kv = sets ? strtok(sets, ",") : NULL; kv; kv = strtok(NULL, ",")) {
            fmi2ValueReference vr = (fmi2ValueReference)atoi(kv);
            double x = atof(strchr(kv, '=') + 1);
            setr(c, &vr, 1, &x);
        }
        enter(c);
        exitm(c);
        double t = 0.0, c0 = cpu();
        for (long k = 0; k < n; k++, t += 1e-3)
            if (step(c, t, 1e-3, fmi2True) > fmi2Warning) {
                fprintf(stderr, "%s: step %ld failed\n", id, k);
                return 1;
            }
        double us = 1e6 * (cpu() - c0) / (double)n;
        printf("%s %.4f\n", id, us);
        freei(c);
    }
    return 0;
}
