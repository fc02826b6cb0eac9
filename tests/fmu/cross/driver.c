/* A minimal FMI 2 / FMI 3 co-simulation master for the cross-platform tests
 * (tests/fmu/test_cross_platform.py): it loads the controller's and the plant's binary from
 * their unzipped FMUs with LoadLibrary/GetProcAddress (Windows) or dlopen/dlsym (Linux), runs
 * the closed loop of the paper's step (theta_ref = STEP deg from t = 1 s) for N periods of Ts
 * and prints one line per period:
 *   k t theta theta_dot y_a y_g u u_R u_L theta_hat
 * with the plant's outputs at t_k (before its step) and the controller's outputs after its step
 * at t_k, each as %.17g (exact round trip). The loop is the Gauss-Seidel one of
 * tests/fmu/fmuhelpers.py:closed_loop. It is built from one source for Linux (gcc), Windows
 * (mingw, run under Wine) and aarch64 Linux (run under qemu-user); the binary directory it
 * loads from is the one of the platform it was compiled for.
 *
 * usage: driver 2|3 N STEP CTRL_DIR CTRL_TOKEN PLANT_DIR PLANT_TOKEN VRS
 *   VRS: comma-separated value references, controller theta_ref,y_a,y_g,u,u_R,u_L,theta_hat
 *   then plant u_R,u_L and theta,theta_dot,y_a,y_g (13 in all).
 * Exit status 0 on success; any FMI status other than OK is an error naming the call. */

#define __USE_MINGW_ANSI_STDIO 1 /* C99 printf of doubles with mingw, not msvcrt's */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmi3Functions.h"

#ifdef _WIN32
#include <windows.h>
typedef HMODULE lib_t;
static lib_t lib_open(const char *path) { return LoadLibraryA(path); }
static void *lib_sym(lib_t l, const char *name) { return (void *)GetProcAddress(l, name); }
static void lib_close(lib_t l) { FreeLibrary(l); }
#define FMI2_PLATFORM "win64"
#define FMI3_PLATFORM "x86_64-windows"
#define LIB_EXT ".dll"
#else
#include <dlfcn.h>
typedef void *lib_t;
static lib_t lib_open(const char *path) { return dlopen(path, RTLD_NOW | RTLD_LOCAL); }
static void *lib_sym(lib_t l, const char *name) { return dlsym(l, name); }
static void lib_close(lib_t l) { dlclose(l); }
#if defined(__aarch64__)
#define FMI2_PLATFORM "" /* FMI 2 names no aarch64 platform */
#define FMI3_PLATFORM "aarch64-linux"
#else
#define FMI2_PLATFORM "linux64"
#define FMI3_PLATFORM "x86_64-linux"
#endif
#define LIB_EXT ".so"
#endif

#define TS 0.0243
#define N_VRS 13

static void die(const char *what) {
    fprintf(stderr, "driver: %s\n", what);
    exit(1);
}

static void check(int status, const char *call) {
    if (status != 0) {
        fprintf(stderr, "driver: %s returned status %d\n", call, status);
        exit(1);
    }
}

static lib_t load(int version, const char *dir, const char *model) {
    char path[4096];
    const char *platform = version == 2 ? FMI2_PLATFORM : FMI3_PLATFORM;
    if (!*platform) die("FMI 2 has no binary for this platform");
    snprintf(path, sizeof path, "%s/binaries/%s/%s%s", dir, platform, model, LIB_EXT);
    lib_t l = lib_open(path);
    if (!l) {
        fprintf(stderr, "driver: cannot load %s\n", path);
        exit(1);
    }
    return l;
}

static void *sym(lib_t l, const char *name) {
    void *p = lib_sym(l, name);
    if (!p) {
        fprintf(stderr, "driver: missing symbol %s\n", name);
        exit(1);
    }
    return p;
}

static void print_row(int k, double t, const double p[4], const double c[4]) {
    printf("%d %.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g\n", k, t, p[0], p[1], p[2],
           p[3], c[0], c[1], c[2], c[3]);
}

static double theta_ref_at(double t, double step) { return t >= 1.0 - 1e-12 ? step : 0.0; }

/* ---- FMI 2 ---------------------------------------------------------------------------- */

static void logger2(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                    fmi2String category, fmi2String message, ...) {
    (void)env;
    va_list ap;
    va_start(ap, message);
    fprintf(stderr, "[%s %d %s] ", name ? name : "", (int)status, category ? category : "");
    vfprintf(stderr, message, ap);
    fputc('\n', stderr);
    va_end(ap);
}

typedef struct {
    lib_t lib;
    fmi2Component c;
    fmi2FreeInstanceTYPE *freeInstance;
    fmi2SetRealTYPE *setReal;
    fmi2GetRealTYPE *getReal;
    fmi2DoStepTYPE *doStep;
    fmi2TerminateTYPE *terminate;
} fmu2;

static fmu2 open2(const char *dir, const char *model, const char *guid, const char *name,
                  const fmi2CallbackFunctions *cb) {
    fmu2 f;
    char res[4200];
    f.lib = load(2, dir, model);
    fmi2InstantiateTYPE *instantiate = (fmi2InstantiateTYPE *)sym(f.lib, "fmi2Instantiate");
    fmi2SetupExperimentTYPE *setup = (fmi2SetupExperimentTYPE *)sym(f.lib, "fmi2SetupExperiment");
    fmi2EnterInitializationModeTYPE *enter =
        (fmi2EnterInitializationModeTYPE *)sym(f.lib, "fmi2EnterInitializationMode");
    fmi2ExitInitializationModeTYPE *exit_ =
        (fmi2ExitInitializationModeTYPE *)sym(f.lib, "fmi2ExitInitializationMode");
    f.freeInstance = (fmi2FreeInstanceTYPE *)sym(f.lib, "fmi2FreeInstance");
    f.setReal = (fmi2SetRealTYPE *)sym(f.lib, "fmi2SetReal");
    f.getReal = (fmi2GetRealTYPE *)sym(f.lib, "fmi2GetReal");
    f.doStep = (fmi2DoStepTYPE *)sym(f.lib, "fmi2DoStep");
    f.terminate = (fmi2TerminateTYPE *)sym(f.lib, "fmi2Terminate");
    snprintf(res, sizeof res, "file:%s/resources", dir); /* our FMUs read no resources */
    f.c = instantiate(name, fmi2CoSimulation, guid, res, cb, fmi2False, fmi2False);
    if (!f.c) die("fmi2Instantiate returned NULL");
    check(setup(f.c, fmi2False, 0.0, 0.0, fmi2False, 0.0), "fmi2SetupExperiment");
    check(enter(f.c), "fmi2EnterInitializationMode");
    check(exit_(f.c), "fmi2ExitInitializationMode");
    return f;
}

static void run2(int n, double step, const char *cdir, const char *ctok, const char *pdir,
                 const char *ptok, const unsigned vr[N_VRS]) {
    fmi2CallbackFunctions cb = {logger2, calloc, free, NULL, NULL};
    fmu2 c = open2(cdir, "TwoRotorController", ctok, "controller", &cb);
    fmu2 p = open2(pdir, "TwoRotorPlant", ptok, "plant", &cb);
    const fmi2ValueReference *c_in = vr, *c_out = vr + 3, *p_in = vr + 7, *p_out = vr + 9;
    double y[4], u[4], in[3];
    check(p.getReal(p.c, p_out, 4, y), "fmi2GetReal(plant)");
    for (int k = 0; k < n; k++) {
        double t = k * TS;
        in[0] = theta_ref_at(t, step);
        in[1] = y[2];
        in[2] = y[3];
        check(c.setReal(c.c, c_in, 3, in), "fmi2SetReal(controller)");
        check(c.doStep(c.c, t, TS, fmi2True), "fmi2DoStep(controller)");
        check(c.getReal(c.c, c_out, 4, u), "fmi2GetReal(controller)");
        print_row(k, t, y, u);
        check(p.setReal(p.c, p_in, 2, u + 1), "fmi2SetReal(plant)");
        check(p.doStep(p.c, t, TS, fmi2True), "fmi2DoStep(plant)");
        check(p.getReal(p.c, p_out, 4, y), "fmi2GetReal(plant)");
    }
    fmu2 *both[2] = {&c, &p};
    for (int i = 0; i < 2; i++) {
        check(both[i]->terminate(both[i]->c), "fmi2Terminate");
        both[i]->freeInstance(both[i]->c);
        lib_close(both[i]->lib);
    }
}

/* ---- FMI 3 ---------------------------------------------------------------------------- */

static void logger3(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category,
                    fmi3String message) {
    fprintf(stderr, "[%s %d %s] %s\n", env ? (const char *)env : "", (int)status,
            category ? category : "", message ? message : "");
}

typedef struct {
    lib_t lib;
    fmi3Instance c;
    fmi3FreeInstanceTYPE *freeInstance;
    fmi3SetFloat64TYPE *setFloat64;
    fmi3GetFloat64TYPE *getFloat64;
    fmi3DoStepTYPE *doStep;
    fmi3TerminateTYPE *terminate;
} fmu3;

static fmu3 open3(const char *dir, const char *model, const char *token, const char *name) {
    fmu3 f;
    char res[4200];
    f.lib = load(3, dir, model);
    fmi3InstantiateCoSimulationTYPE *instantiate =
        (fmi3InstantiateCoSimulationTYPE *)sym(f.lib, "fmi3InstantiateCoSimulation");
    fmi3EnterInitializationModeTYPE *enter =
        (fmi3EnterInitializationModeTYPE *)sym(f.lib, "fmi3EnterInitializationMode");
    fmi3ExitInitializationModeTYPE *exit_ =
        (fmi3ExitInitializationModeTYPE *)sym(f.lib, "fmi3ExitInitializationMode");
    f.freeInstance = (fmi3FreeInstanceTYPE *)sym(f.lib, "fmi3FreeInstance");
    f.setFloat64 = (fmi3SetFloat64TYPE *)sym(f.lib, "fmi3SetFloat64");
    f.getFloat64 = (fmi3GetFloat64TYPE *)sym(f.lib, "fmi3GetFloat64");
    f.doStep = (fmi3DoStepTYPE *)sym(f.lib, "fmi3DoStep");
    f.terminate = (fmi3TerminateTYPE *)sym(f.lib, "fmi3Terminate");
    snprintf(res, sizeof res, "%s/resources/", dir); /* our FMUs read no resources */
    f.c = instantiate(name, token, res, fmi3False, fmi3False, fmi3False, fmi3False, NULL, 0,
                      (fmi3InstanceEnvironment)name, logger3, NULL);
    if (!f.c) die("fmi3InstantiateCoSimulation returned NULL");
    check(enter(f.c, fmi3False, 0.0, 0.0, fmi3False, 0.0), "fmi3EnterInitializationMode");
    check(exit_(f.c), "fmi3ExitInitializationMode");
    return f;
}

static void step3(fmu3 *f, double t, const char *call) {
    fmi3Boolean event = fmi3False, terminate = fmi3False, early = fmi3False;
    fmi3Float64 last = 0.0;
    check(f->doStep(f->c, t, TS, fmi3True, &event, &terminate, &early, &last), call);
    if (terminate || early) die("fmi3DoStep asked to terminate or returned early");
}

static void run3(int n, double step, const char *cdir, const char *ctok, const char *pdir,
                 const char *ptok, const unsigned vr[N_VRS]) {
    fmu3 c = open3(cdir, "TwoRotorController", ctok, "controller");
    fmu3 p = open3(pdir, "TwoRotorPlant", ptok, "plant");
    const fmi3ValueReference *c_in = vr, *c_out = vr + 3, *p_in = vr + 7, *p_out = vr + 9;
    double y[4], u[4], in[3];
    check(p.getFloat64(p.c, p_out, 4, y, 4), "fmi3GetFloat64(plant)");
    for (int k = 0; k < n; k++) {
        double t = k * TS;
        in[0] = theta_ref_at(t, step);
        in[1] = y[2];
        in[2] = y[3];
        check(c.setFloat64(c.c, c_in, 3, in, 3), "fmi3SetFloat64(controller)");
        step3(&c, t, "fmi3DoStep(controller)");
        check(c.getFloat64(c.c, c_out, 4, u, 4), "fmi3GetFloat64(controller)");
        print_row(k, t, y, u);
        check(p.setFloat64(p.c, p_in, 2, u + 1, 2), "fmi3SetFloat64(plant)");
        step3(&p, t, "fmi3DoStep(plant)");
        check(p.getFloat64(p.c, p_out, 4, y, 4), "fmi3GetFloat64(plant)");
    }
    fmu3 *both[2] = {&c, &p};
    for (int i = 0; i < 2; i++) {
        check(both[i]->terminate(both[i]->c), "fmi3Terminate");
        both[i]->freeInstance(both[i]->c);
        lib_close(both[i]->lib);
    }
}

int main(int argc, char **argv) {
    if (argc != 9) die("usage: driver 2|3 N STEP CTRL_DIR CTRL_TOKEN PLANT_DIR PLANT_TOKEN VRS");
    int version = atoi(argv[1]);
    int n = atoi(argv[2]);
    double step = strtod(argv[3], NULL);
    unsigned vr[N_VRS];
    char *s = argv[8];
    for (int i = 0; i < N_VRS; i++) {
        char *end;
        vr[i] = (unsigned)strtoul(s, &end, 10);
        if (end == s || (i < N_VRS - 1 && *end != ',') || (i == N_VRS - 1 && *end != '\0'))
            die("VRS: expected 13 comma-separated value references");
        s = end + 1;
    }
    if (n <= 0) die("N must be positive");
    if (version == 2)
        run2(n, step, argv[4], argv[5], argv[6], argv[7], vr);
    else if (version == 3)
        run3(n, step, argv[4], argv[5], argv[6], argv[7], vr);
    else
        die("version must be 2 or 3");
    return fflush(stdout) == 0 ? 0 : 1;
}
