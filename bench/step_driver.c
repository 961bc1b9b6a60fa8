/* A minimal C importer for timing: loads an FMU binary, instantiates it for
 * CoSimulation, applies start values, and times fmi2DoStep (median of batches of 100).
 * No Python in the loop, so the FMU's own cost per step is what is measured.
 *
 *   step_driver LIB.so GUID STEP NSTEPS [VR=VALUE ...]      prints: ns_per_step
 */
#define _POSIX_C_SOURCE 199309L
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment e, fmi2String name, fmi2Status s, fmi2String cat, fmi2String msg, ...) {
    (void)e; (void)cat;
    if (s >= fmi2Error) fprintf(stderr, "%s: %s\n", name, msg);
}

static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

static int cmp(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

#define LOAD(name) name##TYPE *name = (name##TYPE *)dlsym(lib, #name)

int main(int argc, char **argv) {
    if (argc < 5) { fprintf(stderr, "usage: step_driver LIB.so GUID STEP NSTEPS [VR=VALUE ...]\n"); return 2; }
    void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "%s\n", dlerror()); return 1; }
    LOAD(fmi2Instantiate); LOAD(fmi2SetupExperiment); LOAD(fmi2EnterInitializationMode);
    LOAD(fmi2ExitInitializationMode); LOAD(fmi2SetReal); LOAD(fmi2DoStep); LOAD(fmi2FreeInstance);
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c = fmi2Instantiate("bench", fmi2CoSimulation, argv[2], "", &cb, fmi2False, fmi2False);
    if (!c) return 1;
    double h = atof(argv[3]);
    long n = atol(argv[4]);
    fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
    fmi2EnterInitializationMode(c);
    for (int i = 5; i < argc; i++) {
        fmi2ValueReference vr = (fmi2ValueReference)atol(argv[i]);
        double v = atof(strchr(argv[i], '=') + 1);
        if (fmi2SetReal(c, &vr, 1, &v) != fmi2OK) return 1;
    }
    fmi2ExitInitializationMode(c);
    long batches = n / 100;
    double *cost = malloc(sizeof(double) * (size_t)batches), t = 0.0;
    for (long b = 0; b < batches; b++) {
        double t0 = now();
        for (int k = 0; k < 100; k++, t += h)
            if (fmi2DoStep(c, t, h, fmi2True) != fmi2OK) return 1;
        cost[b] = (now() - t0) / 100;
    }
    qsort(cost, (size_t)batches, sizeof(double), cmp);
    printf("%.1f\n", 1e9 * cost[batches / 2]);
    fmi2FreeInstance(c);
    return 0;
}
