/* The "Probe" test FMU (tests/fmu/test_probe_fmu.py): one C source for FMI 2.0 and, with
 * -DFMI3, FMI 3.0 co-simulation, compiled against the official headers that ship with fmpy
 * (fmpy/c-code), so every export has the header's type. The builder appends an error-returning
 * alias for every header function not defined here.
 *
 * What it probes in a master:
 *  - resources: fmi2Instantiate / fmi3InstantiateCoSimulation read the gain g from
 *    <resources>/gain.txt (FMI 2: a percent-encoded file: URI; FMI 3: a native path ending in a
 *    separator) and refuse to instantiate, logging the path tried, when it cannot be read;
 *  - ending the run: a step that would pass the parameter t_end ends the simulation (FMI 2: the
 *    step is refused with fmi2Discard, fmi2Terminated true, fmi2LastSuccessfulTime = its start;
 *    FMI 3: the step completes and sets terminateSimulation);
 *  - every variable type in and out: each output is computed at exit of initialization and at
 *    the end of each step from the inputs as they were set before it (no direct feedthrough):
 *    y = g*u, i_out = i_in + n, b_out = !b_in, s_out = s_in + "!", e_out = e_in, n = steps;
 *    FMI 3 also f32_out = 2*f32_in, <int>_out = <int>_in + 1 (wrapping) for Int8..UInt64, and
 *    bin_out = bin_in reversed.
 *  - fail_at: a step starting at or after this parameter returns Error (rows before it are the
 *    master's to keep); fail_init != 0: exit of initialization returns Error;
 *  - PROBE_TRACE: when this environment variable names a file, instantiate, exit of
 *    initialization, terminate and free append their names to it, so a test sees the call
 *    sequence of the master's teardown. */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifdef FMI3
#include "fmi3Functions.h"
#define OK fmi3OK
#define DISCARD fmi3Discard
#define ERR fmi3Error
typedef fmi3Status status_t;
typedef fmi3Instance comp_t;
typedef fmi3ValueReference vr_t;
#else
#include "fmi2Functions.h"
#define OK fmi2OK
#define DISCARD fmi2Discard
#define ERR fmi2Error
typedef fmi2Status status_t;
typedef fmi2Component comp_t;
typedef fmi2ValueReference vr_t;
#endif

#define STR_MAX 256
#define BIN_MAX 256

enum {
    VR_U = 0, VR_Y, VR_T_END, VR_I_IN, VR_I_OUT, VR_B_IN, VR_B_OUT, VR_S_IN, VR_S_OUT,
    VR_E_IN, VR_E_OUT, VR_N, VR_FAIL_AT, VR_FAIL_INIT,
    /* FMI 3 only */
    VR_F32_IN = 20, VR_F32_OUT, VR_I8_IN, VR_I8_OUT, VR_U8_IN, VR_U8_OUT, VR_I16_IN, VR_I16_OUT,
    VR_U16_IN, VR_U16_OUT, VR_U32_IN, VR_U32_OUT, VR_I64_IN, VR_I64_OUT, VR_U64_IN, VR_U64_OUT,
    VR_BIN_IN, VR_BIN_OUT
};

typedef struct {
    double g, u, y, t_end, fail_at, fail_init, time;
    int32_t i_in, i_out, n;
    int b_in, b_out;
    char s_in[STR_MAX], s_out[STR_MAX];
    int64_t e_in, e_out;
    float f32_in, f32_out;
    int8_t i8_in, i8_out;
    uint8_t u8_in, u8_out;
    int16_t i16_in, i16_out;
    uint16_t u16_in, u16_out;
    uint32_t u32_in, u32_out;
    int64_t i64_in, i64_out;
    uint64_t u64_in, u64_out;
    uint8_t bin_in[BIN_MAX], bin_out[BIN_MAX];
    size_t bin_in_n, bin_out_n;
    char name[128];
#ifdef FMI3
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
#else
    const fmi2CallbackFunctions *cb;
    int terminated;
    double last_time;
#endif
} probe_t;

static void say(probe_t *p, const char *name, status_t s, const char *msg) {
#ifdef FMI3
    if (p && p->log) p->log(p->env, s, s == OK ? "logEvents" : "logStatusError", msg);
    (void)name;
#else
    if (p && p->cb && p->cb->logger)
        p->cb->logger(p->cb->componentEnvironment, name, s,
                      s == OK ? "logAll" : "logStatusError", "%s", msg);
#endif
}

static void outputs(probe_t *p);

static void trace(const char *what) {
    const char *path = getenv("PROBE_TRACE");
    if (!path || !*path) return;
    FILE *f = fopen(path, "a");
    if (!f) return;
    fprintf(f, "%s\n", what);
    fclose(f);
}

static status_t exit_init(probe_t *p) {
    trace("exit_init");
    if (p->fail_init != 0.0) {
        say(p, p->name, ERR, "fail_init: refusing to leave initialization");
        return ERR;
    }
    outputs(p);
    return OK;
}

static void outputs(probe_t *p) {
    p->y = p->g * p->u;
    p->i_out = p->i_in + p->n;
    p->b_out = !p->b_in;
    snprintf(p->s_out, STR_MAX, "%s!", p->s_in);
    p->e_out = p->e_in;
    p->f32_out = 2.0f * p->f32_in;
    p->i8_out = (int8_t)(p->i8_in + 1);
    p->u8_out = (uint8_t)(p->u8_in + 1u);
    p->i16_out = (int16_t)(p->i16_in + 1);
    p->u16_out = (uint16_t)(p->u16_in + 1u);
    p->u32_out = p->u32_in + 1u;
    p->i64_out = (int64_t)((uint64_t)p->i64_in + 1u);
    p->u64_out = p->u64_in + 1u;
    p->bin_out_n = p->bin_in_n;
    for (size_t i = 0; i < p->bin_in_n; i++) p->bin_out[i] = p->bin_in[p->bin_in_n - 1 - i];
}

__attribute__((unused)) static int hexval(char c) {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
}

/* Reads g from <dir>gain.txt; dir ends in a separator. Returns 0 on success. */
static int read_gain(probe_t *p, const char *dir, char *why, size_t nwhy) {
    char path[4096];
    snprintf(path, sizeof path, "%sgain.txt", dir);
    FILE *f = fopen(path, "r");
    if (!f) {
        snprintf(why, nwhy, "cannot open the resource file '%s'", path);
        return -1;
    }
    int ok = fscanf(f, "%lf", &p->g) == 1;
    fclose(f);
    if (!ok) {
        snprintf(why, nwhy, "'%s' does not hold a number", path);
        return -1;
    }
    return 0;
}

static probe_t *new_probe(const char *name) {
    probe_t *p = calloc(1, sizeof *p);
    if (!p) return NULL;
    p->t_end = 1e9;
    p->fail_at = 1e9;
    p->e_in = 1;
    p->bin_in_n = 1; /* start "00" */
    p->bin_in[0] = 0;
    strcpy(p->s_in, "a");
    strncpy(p->name, name ? name : "", sizeof p->name - 1);
    return p;
}

#define SET_STR(dst, src) do { if (!(src)) return ERR; snprintf((dst), STR_MAX, "%s", (src)); } while (0)

#ifndef FMI3
/* ------------------------------------------------------------------------ FMI 2.0 */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[]) { return OK; }

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String res,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logging) {
    if (!cb || !cb->logger || type != fmi2CoSimulation) return NULL;
    probe_t *p = new_probe(name);
    if (!p) return NULL;
    p->cb = cb;
    if (!guid || strcmp(guid, "{probe-2}") != 0) {
        say(p, name, ERR, "wrong guid");
        free(p);
        return NULL;
    }
    /* file:///abs/dir or file://localhost/abs/dir or file:/abs/dir, percent-encoded */
    char dir[4096], why[4300];
    const char *s = res ? res : "";
    if (strncmp(s, "file://localhost/", 17) == 0) s += 16;
    else if (strncmp(s, "file:///", 8) == 0) s += 7;
    else if (strncmp(s, "file:/", 6) == 0) s += 5;
    else {
        snprintf(why, sizeof why, "fmuResourceLocation '%s' is not a file: URI", res ? res : "(null)");
        say(p, name, ERR, why);
        free(p);
        return NULL;
    }
    size_t k = 0;
    for (; *s && k + 2 < sizeof dir; s++) {
        if (*s == '%') {
            int hi = hexval(s[1]), lo = hi < 0 ? -1 : hexval(s[2]);
            if (lo < 0) {
                snprintf(why, sizeof why, "bad percent escape in '%s'", res);
                say(p, name, ERR, why);
                free(p);
                return NULL;
            }
            dir[k++] = (char)(hi * 16 + lo);
            s += 2;
        } else {
            dir[k++] = *s;
        }
    }
    if (k == 0 || dir[k - 1] != '/') dir[k++] = '/';
    dir[k] = 0;
    if (read_gain(p, dir, why, sizeof why) != 0) {
        say(p, name, ERR, why);
        free(p);
        return NULL;
    }
    trace("instantiate");
    return p;
}

void fmi2FreeInstance(fmi2Component c) { trace("free"); free(c); }
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tol_def, fmi2Real tol, fmi2Real t0,
                               fmi2Boolean stop_def, fmi2Real stop) { return OK; }
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { return OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { return exit_init(c); }
fmi2Status fmi2Terminate(fmi2Component c) { trace("terminate"); return OK; }

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    probe_t *p = c;
    for (size_t i = 0; i < n; i++) {
        switch (vr[i]) {
        case VR_U: v[i] = p->u; break;
        case VR_Y: v[i] = p->y; break;
        case VR_T_END: v[i] = p->t_end; break;
        case VR_FAIL_AT: v[i] = p->fail_at; break;
        case VR_FAIL_INIT: v[i] = p->fail_init; break;
        default: return ERR;
        }
    }
    return OK;
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    probe_t *p = c;
    for (size_t i = 0; i < n; i++) {
        switch (vr[i]) {
        case VR_U: p->u = v[i]; break;
        case VR_T_END: p->t_end = v[i]; break;
        case VR_FAIL_AT: p->fail_at = v[i]; break;
        case VR_FAIL_INIT: p->fail_init = v[i]; break;
        default: return ERR;
        }
    }
    return OK;
}
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) {
    probe_t *p = c;
    for (size_t i = 0; i < n; i++) {
        switch (vr[i]) {
        case VR_I_IN: v[i] = p->i_in; break;
        case VR_I_OUT: v[i] = p->i_out; break;
        case VR_N: v[i] = p->n; break;
        case VR_E_IN: v[i] = (int)p->e_in; break;
        case VR_E_OUT: v[i] = (int)p->e_out; break;
        default: return ERR;
        }
    }
    return OK;
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) {
    probe_t *p = c;
    for (size_t i = 0; i < n; i++) {
        switch (vr[i]) {
        case VR_I_IN: p->i_in = v[i]; break;
        case VR_E_IN:
            if (v[i] < 1 || v[i] > 3) return ERR;
            p->e_in = v[i];
            break;
        default: return ERR;
        }
    }
    return OK;
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) {
    probe_t *p = c;
    for (size_t i = 0; i < n; i++) {
        switch (vr[i]) {
        case VR_B_IN: v[i] = p->b_in; break;
        case VR_B_OUT: v[i] = p->b_out; break;
        default: return ERR;
        }
    }
    return OK;
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) {
    probe_t *p = c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] != VR_B_IN) return ERR;
        p->b_in = v[i] != 0;
    }
    return OK;
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) {
    probe_t *p = c;
    for (size_t i = 0; i < n; i++) {
        switch (vr[i]) {
        case VR_S_IN: v[i] = p->s_in; break;
        case VR_S_OUT: v[i] = p->s_out; break;
        default: return ERR;
        }
    }
    return OK;
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) {
    probe_t *p = c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] != VR_S_IN) return ERR;
        SET_STR(p->s_in, v[i]);
    }
    return OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_prior) {
    probe_t *p = c;
    char msg[200];
    if (t >= p->fail_at - 1e-12) {
        snprintf(msg, sizeof msg, "fail_at: refusing the step at t = %g", t);
        say(p, p->name, ERR, msg);
        return ERR;
    }
    if (t + h > p->t_end + 1e-9) {
        p->terminated = 1;
        p->last_time = t;
        snprintf(msg, sizeof msg, "t_end = %g: ending the simulation at t = %g", p->t_end, t);
        say(p, p->name, OK, msg);
        return DISCARD;
    }
    p->n++;
    outputs(p);
    p->last_time = t + h;
    return OK;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v) {
    probe_t *p = c;
    if (s != fmi2LastSuccessfulTime) return DISCARD;
    *v = p->last_time;
    return OK;
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v) {
    probe_t *p = c;
    if (s != fmi2Terminated) return DISCARD;
    *v = p->terminated;
    return OK;
}

#else
/* ------------------------------------------------------------------------ FMI 3.0 */

const char *fmi3GetVersion(void) { return fmi3Version; }
fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean on, size_t n, const fmi3String cats[]) { return OK; }

fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String res,
                                         fmi3Boolean visible, fmi3Boolean logging,
                                         fmi3Boolean event_mode, fmi3Boolean early_return,
                                         const fmi3ValueReference req[], size_t nreq,
                                         fmi3InstanceEnvironment env, fmi3LogMessageCallback log,
                                         fmi3IntermediateUpdateCallback upd) {
    probe_t *p = new_probe(name);
    if (!p) return NULL;
    p->env = env;
    p->log = log;
    char why[4300];
    if (!token || strcmp(token, "{probe-3}") != 0) {
        say(p, name, ERR, "wrong instantiation token");
        free(p);
        return NULL;
    }
    if (!res || !*res || res[strlen(res) - 1] != '/') {
        snprintf(why, sizeof why, "resourcePath '%s' is not a directory path ending in '/'", res ? res : "(null)");
        say(p, name, ERR, why);
        free(p);
        return NULL;
    }
    if (read_gain(p, res, why, sizeof why) != 0) {
        say(p, name, ERR, why);
        free(p);
        return NULL;
    }
    trace("instantiate");
    return p;
}

void fmi3FreeInstance(fmi3Instance c) { trace("free"); free(c); }
fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean tol_def, fmi3Float64 tol,
                                       fmi3Float64 t0, fmi3Boolean stop_def, fmi3Float64 stop) {
    ((probe_t *)c)->time = t0;
    return OK;
}
fmi3Status fmi3ExitInitializationMode(fmi3Instance c) { return exit_init(c); }
fmi3Status fmi3Terminate(fmi3Instance c) { trace("terminate"); return OK; }

#define GETSET(Name, T, ...)                                                                  \
    fmi3Status fmi3Get##Name(fmi3Instance c, const fmi3ValueReference vr[], size_t n, T v[],  \
                             size_t nv) {                                                     \
        probe_t *p = c;                                                                       \
        if (nv != n) return ERR;                                                              \
        for (size_t i = 0; i < n; i++) {                                                      \
            switch (vr[i]) { __VA_ARGS__ default: return ERR; }                               \
        }                                                                                     \
        return OK;                                                                            \
    }
#define G(vr, field) case vr: v[i] = p->field; break;

GETSET(Float64, fmi3Float64, G(99, time) G(VR_U, u) G(VR_Y, y) G(VR_T_END, t_end) G(VR_FAIL_AT, fail_at) G(VR_FAIL_INIT, fail_init))
GETSET(Float32, fmi3Float32, G(VR_F32_IN, f32_in) G(VR_F32_OUT, f32_out))
GETSET(Int8, fmi3Int8, G(VR_I8_IN, i8_in) G(VR_I8_OUT, i8_out))
GETSET(UInt8, fmi3UInt8, G(VR_U8_IN, u8_in) G(VR_U8_OUT, u8_out))
GETSET(Int16, fmi3Int16, G(VR_I16_IN, i16_in) G(VR_I16_OUT, i16_out))
GETSET(UInt16, fmi3UInt16, G(VR_U16_IN, u16_in) G(VR_U16_OUT, u16_out))
GETSET(Int32, fmi3Int32, G(VR_I_IN, i_in) G(VR_I_OUT, i_out) G(VR_N, n))
GETSET(UInt32, fmi3UInt32, G(VR_U32_IN, u32_in) G(VR_U32_OUT, u32_out))
GETSET(Int64, fmi3Int64, G(VR_I64_IN, i64_in) G(VR_I64_OUT, i64_out) G(VR_E_IN, e_in) G(VR_E_OUT, e_out))
GETSET(UInt64, fmi3UInt64, G(VR_U64_IN, u64_in) G(VR_U64_OUT, u64_out))
GETSET(Boolean, fmi3Boolean, G(VR_B_IN, b_in) G(VR_B_OUT, b_out))
GETSET(String, fmi3String, G(VR_S_IN, s_in) G(VR_S_OUT, s_out))

#define SETTER(Name, T, ...)                                                                  \
    fmi3Status fmi3Set##Name(fmi3Instance c, const fmi3ValueReference vr[], size_t n,         \
                             const T v[], size_t nv) {                                        \
        probe_t *p = c;                                                                       \
        if (nv != n) return ERR;                                                              \
        for (size_t i = 0; i < n; i++) {                                                      \
            switch (vr[i]) { __VA_ARGS__ default: return ERR; }                               \
        }                                                                                     \
        return OK;                                                                            \
    }
#define S(vr, field) case vr: p->field = v[i]; break;

SETTER(Float64, fmi3Float64, S(VR_U, u) S(VR_T_END, t_end) S(VR_FAIL_AT, fail_at) S(VR_FAIL_INIT, fail_init))
SETTER(Float32, fmi3Float32, S(VR_F32_IN, f32_in))
SETTER(Int8, fmi3Int8, S(VR_I8_IN, i8_in))
SETTER(UInt8, fmi3UInt8, S(VR_U8_IN, u8_in))
SETTER(Int16, fmi3Int16, S(VR_I16_IN, i16_in))
SETTER(UInt16, fmi3UInt16, S(VR_U16_IN, u16_in))
SETTER(Int32, fmi3Int32, S(VR_I_IN, i_in))
SETTER(UInt32, fmi3UInt32, S(VR_U32_IN, u32_in))
SETTER(Int64, fmi3Int64, S(VR_I64_IN, i64_in)
       case VR_E_IN: if (v[i] < 1 || v[i] > 3) return ERR; p->e_in = v[i]; break;)
SETTER(UInt64, fmi3UInt64, S(VR_U64_IN, u64_in))
SETTER(Boolean, fmi3Boolean, S(VR_B_IN, b_in))
SETTER(String, fmi3String, case VR_S_IN: SET_STR(p->s_in, v[i]); break;)

fmi3Status fmi3GetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t n, size_t sizes[],
                         fmi3Binary v[], size_t nv) {
    probe_t *p = c;
    if (nv != n) return ERR;
    for (size_t i = 0; i < n; i++) {
        switch (vr[i]) {
        case VR_BIN_IN: v[i] = p->bin_in; sizes[i] = p->bin_in_n; break;
        case VR_BIN_OUT: v[i] = p->bin_out; sizes[i] = p->bin_out_n; break;
        default: return ERR;
        }
    }
    return OK;
}
fmi3Status fmi3SetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                         const size_t sizes[], const fmi3Binary v[], size_t nv) {
    probe_t *p = c;
    if (nv != n) return ERR;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] != VR_BIN_IN || sizes[i] > BIN_MAX || (sizes[i] && !v[i])) return ERR;
        memcpy(p->bin_in, v[i], sizes[i]);
        p->bin_in_n = sizes[i];
    }
    return OK;
}

fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 t, fmi3Float64 h, fmi3Boolean no_prior,
                      fmi3Boolean *event, fmi3Boolean *term, fmi3Boolean *early, fmi3Float64 *last) {
    probe_t *p = c;
    char msg[200];
    if (t >= p->fail_at - 1e-12) {
        snprintf(msg, sizeof msg, "fail_at: refusing the step at t = %g", t);
        say(p, p->name, ERR, msg);
        return ERR;
    }
    p->n++;
    outputs(p);
    p->time = t + h;
    *event = fmi3False;
    *early = fmi3False;
    *last = t + h;
    *term = t + h >= p->t_end - 1e-9;
    if (*term) {
        snprintf(msg, sizeof msg, "t_end = %g: ending the simulation at t = %g", p->t_end, t + h);
        say(p, p->name, OK, msg);
    }
    return OK;
}
#endif

/* Every other function of the header: an alias of this one, which returns Error. */
__attribute__((unused)) static int probe_unsupported(void) { return ERR; }
