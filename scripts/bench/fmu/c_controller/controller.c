/* CController: a minimal FMI 2.0 co-simulation FMU doing one control period of the tworotor
 * controller FMU's default configuration, as a benchmark peer of TwoRotorController.
 *
 * Same arithmetic as src/core/estimator.rs (Fusion, complementary filter g = 1 - exp(-a_c Ts))
 * followed by src/core/controller.rs (Fig. 4 PI-D: u = kp e + i - kd rate, backward-Euler
 * integral held as its contribution to u, conditional integration, per-motor limits), with the
 * start values of TwoRotorController's parameters (fmu/src/vars.rs) as constants. Same value
 * references as TwoRotorController for the inputs and outputs, and the same sampling rule: every
 * instant t_k = t_start + k Ts inside [t, t + h) reads the held inputs.
 *
 * Functions that this FMU does not support (FMU state, derivatives, asynchronous steps, status
 * queries, non-Real variables) return fmi2Error.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define GUID "{5f0c7a2e-3b1d-4c8e-9a6f-2d4b8e1c0a01}"

enum {
    VR_THETA_REF = 1,
    VR_Y_A = 2,
    VR_Y_G = 3,
    VR_U = 10,
    VR_U_R = 11,
    VR_U_L = 12,
    VR_THETA_HAT = 13
};

/* Start values of TwoRotorController's parameters: complementary filter, hardware gains. */
static const double TS = 0.0243, A_C = 5.3, KP = 0.38, KI = 0.3, KD = 0.86;
static const double U_NOM = 50.0, U_MIN = 0.0, U_MAX = 100.0;

typedef enum { INSTANTIATED, INITIALIZATION, STEP, TERMINATED } Phase;

typedef struct {
    fmi2CallbackFunctions cb;
    char *name;
    int logging;
    Phase phase;
    double t_start, time;
    double theta_ref, y_a, y_g;         /* inputs */
    double u, u_r, u_l, theta_hat;      /* outputs */
    double g, theta, last_g;            /* estimator */
    double i_term, last_ref, last_y, last_rate; /* controller */
    double lo, hi;                      /* range of u */
    unsigned long long k;
} Inst;

static void logmsg(Inst *s, fmi2Status st, const char *cat, const char *fmt, ...) {
    char buf[256];
    va_list ap;
    if (!s->cb.logger || (st == fmi2OK && !s->logging)) return;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    s->cb.logger(s->cb.componentEnvironment, s->name, st, cat, "%s", buf);
}

static fmi2Status fail(Inst *s, const char *fn, const char *why) {
    logmsg(s, fmi2Error, "logStatusError", "%s: %s", fn, why);
    return fmi2Error;
}

static void start_values(Inst *s) {
    s->phase = INSTANTIATED;
    s->t_start = s->time = 0.0;
    s->theta_ref = s->y_a = s->y_g = 0.0;
}

/* Model::build: the law at rest at zero, outputs [0, u_nom, u_nom, 0]. */
static void build(Inst *s) {
    s->g = 1.0 - exp(-A_C * TS);
    s->theta = s->last_g = 0.0;
    s->i_term = s->last_ref = s->last_y = s->last_rate = 0.0;
    s->hi = fmin(U_MAX - U_NOM, U_NOM - U_MIN);
    s->lo = -s->hi;
    s->k = 0;
    s->u = 0.0;
    s->u_r = s->u_l = U_NOM;
    s->theta_hat = 0.0;
}

static inline double clamp(double x, double lo, double hi) {
    if (x < lo) x = lo;
    if (x > hi) x = hi;
    return x;
}

/* ControlLaw::step: Fusion::update, then Controller::step. */
static inline void law_step(Inst *s) {
    double pred, r, y, rate, e, p, d, i_new, unsat, v, u;
    if (isfinite(s->y_g)) s->last_g = s->y_g;
    pred = s->theta + TS * s->last_g;
    s->theta = isfinite(s->y_a) ? pred + s->g * (s->y_a - pred) : pred;

    if (isfinite(s->theta_ref)) s->last_ref = s->theta_ref;
    r = s->last_ref;
    if (isfinite(s->theta) && isfinite(s->last_g)) {
        s->last_y = s->theta;
        s->last_rate = s->last_g;
    }
    y = s->last_y;
    rate = s->last_rate;
    e = r - y;
    p = KP * e;
    d = -KD * rate;
    i_new = s->i_term + KI * TS * e;
    unsat = p + i_new + d;
    if (!((unsat > s->hi && e > 0.0) || (unsat < s->lo && e < 0.0)))
        s->i_term = clamp(i_new, s->lo, s->hi);
    v = p + s->i_term + d;
    u = clamp(v, s->lo, s->hi);
    s->u = u;
    s->u_r = U_NOM + u;
    s->u_l = U_NOM - u;
    s->theta_hat = s->theta;
}

/* ---- inquiry, life cycle ------------------------------------------------------------------ */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t n,
                               const fmi2String categories[]) {
    (void)n;
    (void)categories;
    if (!c) return fmi2Error;
    ((Inst *)c)->logging = loggingOn != 0;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    Inst tmp, *s;
    (void)fmuResourceLocation;
    (void)visible;
    if (!functions) return NULL;
    memset(&tmp, 0, sizeof tmp);
    tmp.cb = *functions;
    tmp.name = (char *)(instanceName ? instanceName : "?");
    if (!instanceName || !*instanceName) {
        fail(&tmp, "fmi2Instantiate", "instanceName is NULL or empty");
        return NULL;
    }
    if (fmuType != fmi2CoSimulation) {
        fail(&tmp, "fmi2Instantiate", "this FMU supports co-simulation only");
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, GUID) != 0) {
        fail(&tmp, "fmi2Instantiate", "GUID does not match " GUID);
        return NULL;
    }
    s = functions->allocateMemory ? functions->allocateMemory(1, sizeof *s) : calloc(1, sizeof *s);
    if (!s) return NULL;
    memset(s, 0, sizeof *s);
    s->cb = *functions;
    s->logging = loggingOn != 0;
    s->name = s->cb.allocateMemory ? s->cb.allocateMemory(strlen(instanceName) + 1, 1)
                                   : calloc(strlen(instanceName) + 1, 1);
    if (!s->name) {
        if (s->cb.freeMemory) s->cb.freeMemory(s); else free(s);
        return NULL;
    }
    strcpy(s->name, instanceName);
    start_values(s);
    build(s);
    return s;
}

void fmi2FreeInstance(fmi2Component c) {
    Inst *s = c;
    if (!s) return;
    if (s->cb.freeMemory) {
        s->cb.freeMemory(s->name);
        s->cb.freeMemory(s);
    } else {
        free(s->name);
        free(s);
    }
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined,
                               fmi2Real stopTime) {
    Inst *s = c;
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    if (!s) return fmi2Error;
    if (s->phase != INSTANTIATED) return fail(s, "fmi2SetupExperiment", "not after instantiation");
    if (!isfinite(startTime)) return fail(s, "fmi2SetupExperiment", "startTime is not finite");
    s->t_start = s->time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    Inst *s = c;
    if (!s) return fmi2Error;
    if (s->phase != INSTANTIATED) return fail(s, "fmi2EnterInitializationMode", "wrong state");
    s->phase = INITIALIZATION;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Inst *s = c;
    if (!s) return fmi2Error;
    if (s->phase != INITIALIZATION) return fail(s, "fmi2ExitInitializationMode", "wrong state");
    build(s);
    s->phase = STEP;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    Inst *s = c;
    if (!s) return fmi2Error;
    if (s->phase != STEP && s->phase != INITIALIZATION) return fail(s, "fmi2Terminate", "wrong state");
    s->phase = TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    Inst *s = c;
    if (!s) return fmi2Error;
    start_values(s);
    build(s);
    return fmi2OK;
}

/* ---- values ------------------------------------------------------------------------------- */

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    Inst *s = c;
    size_t i;
    if (!s) return fmi2Error;
    if (nvr && (!vr || !value)) return fail(s, "fmi2GetReal", "NULL array");
    for (i = 0; i < nvr; i++) {
        switch (vr[i]) {
        case VR_THETA_REF: value[i] = s->theta_ref; break;
        case VR_Y_A: value[i] = s->y_a; break;
        case VR_Y_G: value[i] = s->y_g; break;
        case VR_U: value[i] = s->u; break;
        case VR_U_R: value[i] = s->u_r; break;
        case VR_U_L: value[i] = s->u_l; break;
        case VR_THETA_HAT: value[i] = s->theta_hat; break;
        default: return fail(s, "fmi2GetReal", "unknown value reference");
        }
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    Inst *s = c;
    size_t i;
    if (!s) return fmi2Error;
    if (s->phase == TERMINATED) return fail(s, "fmi2SetReal", "terminated");
    if (nvr && (!vr || !value)) return fail(s, "fmi2SetReal", "NULL array");
    for (i = 0; i < nvr; i++)
        if (!isfinite(value[i])) return fail(s, "fmi2SetReal", "value is not finite");
    for (i = 0; i < nvr; i++) {
        switch (vr[i]) {
        case VR_THETA_REF: s->theta_ref = value[i]; break;
        case VR_Y_A: s->y_a = value[i]; break;
        case VR_Y_G: s->y_g = value[i]; break;
        default: return fail(s, "fmi2SetReal", "not an input");
        }
    }
    return fmi2OK;
}

static fmi2Status no_vars(fmi2Component c, size_t nvr, const char *fn) {
    if (!c) return fmi2Error;
    return nvr == 0 ? fmi2OK : fail(c, fn, "this FMU has no variables of this type");
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    (void)vr; (void)value;
    return no_vars(c, nvr, "fmi2GetInteger");
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    (void)vr; (void)value;
    return no_vars(c, nvr, "fmi2GetBoolean");
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    (void)vr; (void)value;
    return no_vars(c, nvr, "fmi2GetString");
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    (void)vr; (void)value;
    return no_vars(c, nvr, "fmi2SetInteger");
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    (void)vr; (void)value;
    return no_vars(c, nvr, "fmi2SetBoolean");
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    (void)vr; (void)value;
    return no_vars(c, nvr, "fmi2SetString");
}

/* ---- co-simulation ------------------------------------------------------------------------ */

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    Inst *s = c;
    double end, eps, tol;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!s) return fmi2Error;
    if (s->phase != STEP) return fail(s, "fmi2DoStep", "not in step mode");
    if (!isfinite(h) || h <= 0.0) return fail(s, "fmi2DoStep", "step size must be positive");
    tol = 1e-9 * fmax(fabs(s->time), 1.0) + 1e-6 * h;
    if (!isfinite(t) || fabs(t - s->time) > tol)
        return fail(s, "fmi2DoStep", "communication point does not follow on");
    end = t + h;
    eps = 1e-9 * TS;
    while (s->t_start + (double)s->k * TS < end - eps) {
        law_step(s);
        s->k++;
    }
    s->time = end;
    return fmi2OK;
}

/* ---- unsupported -------------------------------------------------------------------------- */

#define UNSUPPORTED(fn) return c ? fail(c, #fn, "not supported") : fmi2Error

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *st) { (void)st; UNSUPPORTED(fmi2GetFMUstate); }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate st) { (void)st; UNSUPPORTED(fmi2SetFMUstate); }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *st) { (void)st; UNSUPPORTED(fmi2FreeFMUstate); }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate st, size_t *n) {
    (void)st; (void)n; UNSUPPORTED(fmi2SerializedFMUstateSize);
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate st, fmi2Byte b[], size_t n) {
    (void)st; (void)b; (void)n; UNSUPPORTED(fmi2SerializeFMUstate);
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *st) {
    (void)b; (void)n; (void)st; UNSUPPORTED(fmi2DeSerializeFMUstate);
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz,
                                        const fmi2Real dz[], fmi2Real du[]) {
    (void)u; (void)nu; (void)z; (void)nz; (void)dz; (void)du;
    UNSUPPORTED(fmi2GetDirectionalDerivative);
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value; UNSUPPORTED(fmi2SetRealInputDerivatives);
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value; UNSUPPORTED(fmi2GetRealOutputDerivatives);
}
fmi2Status fmi2CancelStep(fmi2Component c) { UNSUPPORTED(fmi2CancelStep); }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v) {
    (void)k; (void)v; UNSUPPORTED(fmi2GetStatus);
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v) {
    (void)k; (void)v; UNSUPPORTED(fmi2GetRealStatus);
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v) {
    (void)k; (void)v; UNSUPPORTED(fmi2GetIntegerStatus);
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v) {
    (void)k; (void)v; UNSUPPORTED(fmi2GetBooleanStatus);
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v) {
    (void)k; (void)v; UNSUPPORTED(fmi2GetStringStatus);
}
