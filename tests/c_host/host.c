#include <stdio.h>
#include <stdlib.h>
#include <stdarg.h>
#include <dlfcn.h>
typedef void* C; typedef unsigned int VR; typedef int ST;
typedef struct { void (*logger)(void*, const char*, int, const char*, const char*, ...);
  void* (*alloc)(size_t, size_t); void (*freem)(void*); void (*stepFinished)(void*, int); void* env; } CB;
static void logger(void* e, const char* n, int s, const char* c, const char* m, ...) { printf("[%d] %s\n", s, m); }
int main(int argc, char** argv) {
  void* h = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL); if (!h) { printf("dlopen: %s\n", dlerror()); return 1; }
  C (*inst)(const char*, int, const char*, const char*, const CB*, int, int) = dlsym(h, "fmi2Instantiate");
  ST (*setup)(C, int, double, double, int, double) = dlsym(h, "fmi2SetupExperiment");
  ST (*enter)(C) = dlsym(h, "fmi2EnterInitializationMode");
  ST (*exitm)(C) = dlsym(h, "fmi2ExitInitializationMode");
  ST (*dostep)(C, double, double, int) = dlsym(h, "fmi2DoStep");
  ST (*getr)(C, const VR*, size_t, double*) = dlsym(h, "fmi2GetReal");
  ST (*setr)(C, const VR*, size_t, const double*) = dlsym(h, "fmi2SetReal");
  CB cb = { logger, calloc, free, NULL, NULL };
  C c = inst("chost", 1, argv[2], argv[3], &cb, 0, 1);
  if (!c) { printf("instantiate failed\n"); return 1; }
  setup(c, 0, 0, 0.0, 0, 0); enter(c);
  VR th = 0; double v = 70.0; setr(c, &th, 1, &v);
  exitm(c);
  int k; ST s = 0;
  for (k = 0; k < 500 && s == 0; k++) s = dostep(c, k * 1e-3, 1e-3, 1);
  VR out = atoi(argv[4]); double tq; getr(c, &out, 1, &tq);
  printf("status %d after %d steps, engine_torque %.17g\n", s, k, tq);
  return 0;
}
