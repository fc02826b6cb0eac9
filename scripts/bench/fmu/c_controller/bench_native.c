/* Native per-step cost of FMI 2.0 co-simulation controller FMUs, without Python.
 *
 *   bench_native STEPS REPEATS LABEL SO GUID RESOURCE_URI [LABEL SO GUID RESOURCE_URI ...]
 *
 * For each FMU (the unzipped binary SO and its GUID) it dlopens the library, and for every
 * repeat, interleaving the FMUs, instantiates, sets up at t = 0, initializes, then times STEPS
 * steps of fmi2SetReal(theta_ref, y_a, y_g = vr 1, 2, 3) + fmi2DoStep(k Ts, Ts) +
 * fmi2GetReal(u, u_R, u_L, theta_hat = vr 10..13), then STEPS steps of fmi2DoStep alone, with the
 * inputs of tests/fmu/bench_dostep.py ([10, 0.001 (k mod 100), 0.1]); then frees the instance.
 * Prints one line per FMU: "RESULT LABEL <median ns set+step+get> <median ns doStep alone>
 * <last u> <status>", the medians over the repeats, then the per-repeat values.
 */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "fmi2Functions.h"

#define TS 0.0243
#define MAX_FMUS 4
#define MAX_REPEATS 64

typedef struct {
    const char *label, *so, *guid, *res;
    void *dl;
    fmi2InstantiateTYPE *instantiate;
    fmi2FreeInstanceTYPE *free_instance;
    fmi2SetupExperimentTYPE *setup;
    fmi2EnterInitializationModeTYPE *enter;
    fmi2ExitInitializationModeTYPE *exit_;
    fmi2SetRealTYPE *set_real;
    fmi2GetRealTYPE *get_real;
    fmi2DoStepTYPE *do_step;
    double full[MAX_REPEATS], bare[MAX_REPEATS];
    double last_u;
    int status;
} Fmu;

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status st,
                   fmi2String cat, fmi2String msg, ...) {
    va_list ap;
    (void)env;
    fprintf(stderr, "[%s %d %s] ", name ? name : "?", (int)st, cat ? cat : "");
    va_start(ap, msg);
    vfprintf(stderr, msg, ap);
    va_end(ap);
    fputc('\n', stderr);
}

static double now(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

static void *sym(Fmu *f, const char *name) {
    void *p = dlsym(f->dl, name);
    if (!p) {
        fprintf(stderr, "%s: no symbol %s\n", f->so, name);
        exit(2);
    }
    return p;
}

static int cmp(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static double median(const double *v, int n) {
    double t[MAX_REPEATS];
    memcpy(t, v, (size_t)n * sizeof *t);
    qsort(t, (size_t)n, sizeof *t, cmp);
    return n % 2 ? t[n / 2] : 0.5 * (t[n / 2 - 1] + t[n / 2]);
}

static void run(Fmu *f, long steps, int r) {
    static const fmi2ValueReference vin[3] = {1, 2, 3}, vout[4] = {10, 11, 12, 13};
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c;
    double in[3], out[4] = {0}, t0;
    int st = 0;
    long k;
    c = f->instantiate("bench", fmi2CoSimulation, f->guid, f->res, &cb, fmi2False, fmi2False);
    if (!c) {
        fprintf(stderr, "%s: fmi2Instantiate failed\n", f->label);
        exit(3);
    }
    st |= f->setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
    st |= f->enter(c);
    st |= f->exit_(c);
    t0 = now();
    for (k = 0; k < steps; k++) {
        in[0] = 10.0;
        in[1] = 0.001 * (double)(k % 100);
        in[2] = 0.1;
        st |= f->set_real(c, vin, 3, in);
        st |= f->do_step(c, (double)k * TS, TS, fmi2True);
        st |= f->get_real(c, vout, 4, out);
    }
    f->full[r] = (now() - t0) / (double)steps;
    t0 = now();
    for (k = steps; k < 2 * steps; k++) st |= f->do_step(c, (double)k * TS, TS, fmi2True);
    f->bare[r] = (now() - t0) / (double)steps;
    f->last_u = out[0];
    f->status |= st;
    f->free_instance(c);
}

int main(int argc, char **argv) {
    Fmu fmus[MAX_FMUS];
    long steps;
    int repeats, n = 0, i, r;
    if (argc < 7 || (argc - 3) % 4 != 0 || (argc - 3) / 4 > MAX_FMUS) {
        fprintf(stderr, "usage: %s STEPS REPEATS LABEL SO GUID RESOURCE_URI [...]\n", argv[0]);
        return 1;
    }
    steps = atol(argv[1]);
    repeats = atoi(argv[2]);
    if (steps <= 0 || repeats <= 0 || repeats > MAX_REPEATS) {
        fprintf(stderr, "bad STEPS or REPEATS\n");
        return 1;
    }
    memset(fmus, 0, sizeof fmus);
    for (i = 3; i + 3 < argc; i += 4, n++) {
        Fmu *f = &fmus[n];
        f->label = argv[i];
        f->so = argv[i + 1];
        f->guid = argv[i + 2];
        f->res = argv[i + 3];
        f->dl = dlopen(f->so, RTLD_NOW | RTLD_LOCAL);
        if (!f->dl) {
            fprintf(stderr, "dlopen %s: %s\n", f->so, dlerror());
            return 2;
        }
        f->instantiate = (fmi2InstantiateTYPE *)sym(f, "fmi2Instantiate");
        f->free_instance = (fmi2FreeInstanceTYPE *)sym(f, "fmi2FreeInstance");
        f->setup = (fmi2SetupExperimentTYPE *)sym(f, "fmi2SetupExperiment");
        f->enter = (fmi2EnterInitializationModeTYPE *)sym(f, "fmi2EnterInitializationMode");
        f->exit_ = (fmi2ExitInitializationModeTYPE *)sym(f, "fmi2ExitInitializationMode");
        f->set_real = (fmi2SetRealTYPE *)sym(f, "fmi2SetReal");
        f->get_real = (fmi2GetRealTYPE *)sym(f, "fmi2GetReal");
        f->do_step = (fmi2DoStepTYPE *)sym(f, "fmi2DoStep");
    }
    /* One untimed warm-up run each, then the repeats interleaved across the FMUs. */
    for (i = 0; i < n; i++) run(&fmus[i], steps / 10 + 1, 0);
    for (r = 0; r < repeats; r++)
        for (i = 0; i < n; i++) run(&fmus[i], steps, r);
    for (i = 0; i < n; i++) {
        Fmu *f = &fmus[i];
        printf("RESULT %s %.3f %.3f %.17g %d", f->label, 1e9 * median(f->full, repeats),
               1e9 * median(f->bare, repeats), f->last_u, f->status);
        for (r = 0; r < repeats; r++) printf(" %.3f/%.3f", 1e9 * f->full[r], 1e9 * f->bare[r]);
        putchar('\n');
    }
    return 0;
}
