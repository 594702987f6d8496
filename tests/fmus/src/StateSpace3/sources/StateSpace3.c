/* A linear state-space model as an FMI 3.0 FMU with array variables and structural parameters,
 * for tests only, written apart from the shared FMI layers (its own FMI 3 functions, C99).
 *
 *     der(x) = Ak x + B u,   y = C x + D u,   x(0) = x0,   Ak = A + (k - 1) S (n = 6 only)
 *
 * n, m, r (UInt64 structural parameters, set in Configuration Mode) give the numbers of states,
 * inputs and outputs; A (n x n), B (n x m), C (r x n), D (r x m), x0 (n) are Float64 parameter
 * arrays in row-major order, u (m) the input, y (r) the output, x (n) the continuous state.
 * Their start values are the bundled three-mass oscillator's closed loop (m1 = m2 = m3 = 1,
 * k = 1, kp = 5, kd = 0.1; x = [x1 x2 x3 v1 v2 v3], u = [r], y = [x3 v3]).  The scalar k
 * scales the springs as the oscillator's k does: S is dA/dk of that closed loop, used for n = 6.
 * Co-Simulation integrates with classic Runge-Kutta in sub-steps of at most 1 ms (the input
 * held), so a step's error is far below the oscillator's 1e-8 tolerance. Every Float64 setter
 * and getter checks nValues against the arrays' current sizes; directional derivatives take
 * whole arrays, as FMI 3 has them. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"

#define NMAX 16
#define TOKEN "{5d2c7a10-8f3e-4b61-a9d4-3c6e1f0b7a52}"
#define MAX_SUBSTEP 1e-3

enum { VR_TIME, VR_N, VR_M, VR_R, VR_A, VR_B, VR_C, VR_D, VR_X0, VR_U, VR_Y, VR_X, VR_DX, VR_K, NVR };
enum { INSTANTIATED, CONFIGURATION, INITIALIZATION, EVENT, CONTINUOUS, STEP, TERMINATED };

typedef struct {
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
    int cosim, mode;
    size_t n, m, r;
    double A[NMAX * NMAX], B[NMAX * NMAX], C[NMAX * NMAX], D[NMAX * NMAX], x0[NMAX];
    double u[NMAX], x[NMAX], k, time;
} Model;

static const double A6[36] = {0, 0, 0, 1, 0, 0,   0, 0, 0, 0, 1, 0,   0, 0, 0, 0, 0, 1,
                              -6, 1, 0, -0.1, 0, 0,   1, -2, 1, 0, 0, 0,   0, 1, -1, 0, 0, 0};
static const double S6[36] = {0, 0, 0, 0, 0, 0,   0, 0, 0, 0, 0, 0,   0, 0, 0, 0, 0, 0,
                              -1, 1, 0, 0, 0, 0,   1, -2, 1, 0, 0, 0,   0, 1, -1, 0, 0, 0};
static const double B6[6] = {0, 0, 0, 5, 0, 0};
static const double C6[12] = {0, 0, 1, 0, 0, 0,   0, 0, 0, 0, 0, 1};

static void fail(Model *c, const char *fmt, ...) __attribute__((format(printf, 2, 3)));

#include <stdarg.h>
static void fail(Model *c, const char *fmt, ...) {
    char text[512];
    va_list args;
    va_start(args, fmt);
    vsnprintf(text, sizeof text, fmt, args);
    va_end(args);
    if (c && c->log) c->log(c->env, fmi3Error, "logStatusError", text);
}

static void defaults(Model *c) {
    memset(c->A, 0, sizeof c->A); memset(c->B, 0, sizeof c->B); memset(c->C, 0, sizeof c->C);
    memset(c->D, 0, sizeof c->D); memset(c->x0, 0, sizeof c->x0); memset(c->u, 0, sizeof c->u);
    memset(c->x, 0, sizeof c->x);
    if (c->n == 6 && c->m == 1 && c->r == 2) {
        memcpy(c->A, A6, sizeof A6); memcpy(c->B, B6, sizeof B6); memcpy(c->C, C6, sizeof C6);
    }
}

static size_t size_of(const Model *c, fmi3ValueReference vr) {
    switch (vr) {
    case VR_TIME: case VR_K: return 1;
    case VR_A: return c->n * c->n;
    case VR_B: return c->n * c->m;
    case VR_C: return c->r * c->n;
    case VR_D: return c->r * c->m;
    case VR_X0: case VR_X: case VR_DX: return c->n;
    case VR_U: return c->m;
    case VR_Y: return c->r;
    default: return 0;
    }
}

static void rhs(const Model *c, const double *x, double *dx) {
    size_t i, j, n = c->n;
    double kk = n == 6 ? c->k - 1.0 : 0.0;
    for (i = 0; i < n; i++) {
        double s = 0.0;
        for (j = 0; j < n; j++) s += (c->A[i * n + j] + kk * (n == 6 ? S6[i * n + j] : 0.0)) * x[j];
        for (j = 0; j < c->m; j++) s += c->B[i * c->m + j] * c->u[j];
        dx[i] = s;
    }
}

static void output(const Model *c, double *y) {
    size_t i, j;
    for (i = 0; i < c->r; i++) {
        double s = 0.0;
        for (j = 0; j < c->n; j++) s += c->C[i * c->n + j] * c->x[j];
        for (j = 0; j < c->m; j++) s += c->D[i * c->m + j] * c->u[j];
        y[i] = s;
    }
}

static fmi3Instance instantiate(fmi3String token, int cosim, fmi3InstanceEnvironment env,
                                fmi3LogMessageCallback log) {
    Model *c;
    if (!token || strcmp(token, TOKEN) != 0) {
        if (log) log(env, fmi3Error, "logStatusError", "wrong instantiation token");
        return NULL;
    }
    c = (Model *)calloc(1, sizeof(Model));
    if (!c) return NULL;
    c->env = env; c->log = log; c->cosim = cosim; c->mode = INSTANTIATED;
    c->n = 6; c->m = 1; c->r = 2; c->k = 1.0;
    defaults(c);
    return c;
}

const char *fmi3GetVersion(void) { return fmi3Version; }
fmi3Status fmi3SetDebugLogging(fmi3Instance i, fmi3Boolean on, size_t n, const fmi3String cat[]) {
    (void)i; (void)on; (void)n; (void)cat; return fmi3OK;
}
fmi3Instance fmi3InstantiateModelExchange(fmi3String name, fmi3String token, fmi3String res,
                                          fmi3Boolean visible, fmi3Boolean logging,
                                          fmi3InstanceEnvironment env, fmi3LogMessageCallback log) {
    (void)name; (void)res; (void)visible; (void)logging;
    return instantiate(token, 0, env, log);
}
fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String res,
                                         fmi3Boolean visible, fmi3Boolean logging, fmi3Boolean eventMode,
                                         fmi3Boolean early, const fmi3ValueReference req[], size_t nreq,
                                         fmi3InstanceEnvironment env, fmi3LogMessageCallback log,
                                         fmi3IntermediateUpdateCallback update) {
    (void)name; (void)res; (void)visible; (void)logging; (void)early; (void)req; (void)nreq; (void)update;
    if (eventMode) {
        if (log) log(env, fmi3Error, "logStatusError", "event mode is not supported");
        return NULL;
    }
    return instantiate(token, 1, env, log);
}
fmi3Instance fmi3InstantiateScheduledExecution(fmi3String name, fmi3String token, fmi3String res,
                                               fmi3Boolean visible, fmi3Boolean logging,
                                               fmi3InstanceEnvironment env, fmi3LogMessageCallback log,
                                               fmi3ClockUpdateCallback cu, fmi3LockPreemptionCallback lp,
                                               fmi3UnlockPreemptionCallback up) {
    (void)name; (void)token; (void)res; (void)visible; (void)logging; (void)cu; (void)lp; (void)up;
    if (log) log(env, fmi3Error, "logStatusError", "Scheduled Execution is not supported");
    return NULL;
}
void fmi3FreeInstance(fmi3Instance instance) { free(instance); }

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    Model *c = (Model *)instance;
    if (!c) return fmi3Error;
    if (c->mode != INSTANTIATED) {
        fail(c, "fmi3EnterConfigurationMode: only from the Instantiated state");
        return fmi3Error;
    }
    c->mode = CONFIGURATION;
    return fmi3OK;
}
fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    Model *c = (Model *)instance;
    if (!c || c->mode != CONFIGURATION) { fail(c, "fmi3ExitConfigurationMode: not in Configuration Mode"); return fmi3Error; }
    c->mode = INSTANTIATED;
    return fmi3OK;
}
fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean tolDefined, fmi3Float64 tol,
                                       fmi3Float64 start, fmi3Boolean stopDefined, fmi3Float64 stop) {
    Model *c = (Model *)instance;
    (void)tolDefined; (void)tol; (void)stopDefined; (void)stop;
    if (!c || c->mode != INSTANTIATED) { fail(c, "fmi3EnterInitializationMode: not in the Instantiated state"); return fmi3Error; }
    c->mode = INITIALIZATION;
    c->time = start;
    return fmi3OK;
}
fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    Model *c = (Model *)instance;
    if (!c || c->mode != INITIALIZATION) { fail(c, "fmi3ExitInitializationMode: not in Initialization Mode"); return fmi3Error; }
    if (c->n != 6 && c->k != 1.0) { fail(c, "k scales the springs of the 6-state oscillator; with n = %zu leave k = 1", c->n); return fmi3Error; }
    memcpy(c->x, c->x0, sizeof c->x);
    c->mode = c->cosim ? STEP : EVENT;
    return fmi3OK;
}
fmi3Status fmi3EnterEventMode(fmi3Instance instance) { Model *c = (Model *)instance; if (!c) return fmi3Error; c->mode = EVENT; return fmi3OK; }
fmi3Status fmi3Terminate(fmi3Instance instance) { Model *c = (Model *)instance; if (!c) return fmi3Error; c->mode = TERMINATED; return fmi3OK; }
fmi3Status fmi3Reset(fmi3Instance instance) {
    Model *c = (Model *)instance;
    if (!c) return fmi3Error;
    c->mode = INSTANTIATED; c->n = 6; c->m = 1; c->r = 2; c->k = 1.0; c->time = 0.0;
    defaults(c);
    return fmi3OK;
}

static double *storage(Model *c, fmi3ValueReference vr) {
    switch (vr) {
    case VR_A: return c->A; case VR_B: return c->B; case VR_C: return c->C; case VR_D: return c->D;
    case VR_X0: return c->x0; case VR_U: return c->u; case VR_X: return c->x; case VR_K: return &c->k;
    case VR_TIME: return &c->time;
    default: return NULL;
    }
}

static int counted(Model *c, const char *fn, const fmi3ValueReference vr[], size_t nvr, size_t nValues, int uint) {
    size_t i, total = 0;
    for (i = 0; i < nvr; i++) {
        int structural = vr[i] == VR_N || vr[i] == VR_M || vr[i] == VR_R;
        if (vr[i] >= NVR || structural != uint) { fail(c, "%s: no such variable: value reference %u", fn, (unsigned)vr[i]); return 0; }
        total += uint ? 1 : size_of(c, vr[i]);
    }
    if (total != nValues) { fail(c, "%s: Expected nValues = %zu but was %zu", fn, total, nValues); return 0; }
    return 1;
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Float64 values[], size_t nValues) {
    Model *c = (Model *)instance;
    size_t i, at = 0;
    if (!c || !counted(c, "fmi3GetFloat64", vr, nvr, nValues, 0)) return fmi3Error;
    for (i = 0; i < nvr; i++) {
        size_t size = size_of(c, vr[i]);
        if (vr[i] == VR_Y) output(c, values + at);
        else if (vr[i] == VR_DX) rhs(c, c->x, values + at);
        else memcpy(values + at, storage(c, vr[i]), size * sizeof(double));
        at += size;
    }
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Float64 values[], size_t nValues) {
    Model *c = (Model *)instance;
    size_t i, at = 0;
    if (!c || !counted(c, "fmi3SetFloat64", vr, nvr, nValues, 0)) return fmi3Error;
    for (i = 0; i < nvr; i++) {
        size_t size = size_of(c, vr[i]);
        int parameter = vr[i] != VR_U;
        if (vr[i] == VR_Y || vr[i] == VR_DX || vr[i] == VR_X || vr[i] == VR_TIME) {
            fail(c, "fmi3SetFloat64: value reference %u cannot be set", (unsigned)vr[i]); return fmi3Error;
        }
        if (parameter && c->mode != INSTANTIATED && c->mode != INITIALIZATION && c->mode != CONFIGURATION) {
            fail(c, "fmi3SetFloat64: parameter %u is fixed after initialization", (unsigned)vr[i]); return fmi3Error;
        }
        memcpy(storage(c, vr[i]), values + at, size * sizeof(double));
        at += size;
    }
    return fmi3OK;
}

fmi3Status fmi3GetUInt64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         fmi3UInt64 values[], size_t nValues) {
    Model *c = (Model *)instance;
    size_t i;
    if (!c || !counted(c, "fmi3GetUInt64", vr, nvr, nValues, 1)) return fmi3Error;
    for (i = 0; i < nvr; i++) values[i] = vr[i] == VR_N ? c->n : vr[i] == VR_M ? c->m : c->r;
    return fmi3OK;
}

fmi3Status fmi3SetUInt64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         const fmi3UInt64 values[], size_t nValues) {
    Model *c = (Model *)instance;
    size_t i;
    if (!c || !counted(c, "fmi3SetUInt64", vr, nvr, nValues, 1)) return fmi3Error;
    if (c->mode != CONFIGURATION) { fail(c, "fmi3SetUInt64: structural parameters are set in Configuration Mode only"); return fmi3Error; }
    for (i = 0; i < nvr; i++) {
        if (values[i] < 1 || values[i] > NMAX) { fail(c, "fmi3SetUInt64: sizes are 1 to %d, not %llu", NMAX, (unsigned long long)values[i]); return fmi3Error; }
        if (vr[i] == VR_N) c->n = values[i]; else if (vr[i] == VR_M) c->m = values[i]; else c->r = values[i];
    }
    defaults(c);  /* the arrays change shape: the defaults of that shape (zeros but for 6, 1, 2) */
    return fmi3OK;
}

static fmi3Status none(fmi3Instance instance, const char *fn, size_t nvr) {
    if (nvr == 0) return fmi3OK;
    fail((Model *)instance, "%s: this FMU has no variables of that type", fn);
    return fmi3Error;
}

#define NO_VARIABLES(T, CT)                                                                       \
    fmi3Status fmi3Get##T(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,      \
                          CT values[], size_t nValues) {                                         \
        (void)vr; (void)values; (void)nValues; return none(instance, "fmi3Get" #T, nvr);         \
    }                                                                                            \
    fmi3Status fmi3Set##T(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,      \
                          const CT values[], size_t nValues) {                                   \
        (void)vr; (void)values; (void)nValues; return none(instance, "fmi3Set" #T, nvr);         \
    }
NO_VARIABLES(Float32, fmi3Float32)
NO_VARIABLES(Int8, fmi3Int8)
NO_VARIABLES(UInt8, fmi3UInt8)
NO_VARIABLES(Int16, fmi3Int16)
NO_VARIABLES(UInt16, fmi3UInt16)
NO_VARIABLES(Int32, fmi3Int32)
NO_VARIABLES(UInt32, fmi3UInt32)
NO_VARIABLES(Int64, fmi3Int64)
NO_VARIABLES(Boolean, fmi3Boolean)
NO_VARIABLES(String, fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance i, const fmi3ValueReference vr[], size_t nvr, size_t s[], fmi3Binary v[], size_t nv) {
    (void)vr; (void)s; (void)v; (void)nv; return none(i, "fmi3GetBinary", nvr);
}
fmi3Status fmi3SetBinary(fmi3Instance i, const fmi3ValueReference vr[], size_t nvr, const size_t s[], const fmi3Binary v[], size_t nv) {
    (void)vr; (void)s; (void)v; (void)nv; return none(i, "fmi3SetBinary", nvr);
}
fmi3Status fmi3GetClock(fmi3Instance i, const fmi3ValueReference vr[], size_t nvr, fmi3Clock v[]) { (void)vr; (void)v; return none(i, "fmi3GetClock", nvr); }
fmi3Status fmi3SetClock(fmi3Instance i, const fmi3ValueReference vr[], size_t nvr, const fmi3Clock v[]) { (void)vr; (void)v; return none(i, "fmi3SetClock", nvr); }

static fmi3Status unsupported(fmi3Instance instance, const char *fn) {
    fail((Model *)instance, "%s: not supported by this FMU", fn);
    return fmi3Error;
}
fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance i, fmi3ValueReference vr, size_t *n) { (void)vr; (void)n; return unsupported(i, "fmi3GetNumberOfVariableDependencies"); }
fmi3Status fmi3GetVariableDependencies(fmi3Instance i, fmi3ValueReference d, size_t a[], fmi3ValueReference b[], size_t e[], fmi3DependencyKind k[], size_t n) {
    (void)d; (void)a; (void)b; (void)e; (void)k; (void)n; return unsupported(i, "fmi3GetVariableDependencies");
}
/* Whole arrays, as FMI 3 has it: the seed holds a value per element of the knowns (x, u), the
 * sensitivity one per element of the unknowns (der(x), y): d der(x) = Ak dx + B du, dy = C dx + D du. */
fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nu,
                                        const fmi3ValueReference knowns[], size_t nk, const fmi3Float64 seed[],
                                        size_t ns, fmi3Float64 out[], size_t no) {
    Model *c = (Model *)instance;
    Model d;
    size_t i, at = 0, total = 0;
    if (!c) return fmi3Error;
    d = *c;
    memset(d.x, 0, sizeof d.x);
    memset(d.u, 0, sizeof d.u);
    for (i = 0; i < nk; i++) {
        size_t size = size_of(c, knowns[i]);
        if (knowns[i] != VR_X && knowns[i] != VR_U) { fail(c, "fmi3GetDirectionalDerivative: known %u is neither x nor u", (unsigned)knowns[i]); return fmi3Error; }
        if (at + size > ns) { fail(c, "fmi3GetDirectionalDerivative: Expected nSeed >= %zu but was %zu", at + size, ns); return fmi3Error; }
        memcpy(knowns[i] == VR_X ? d.x : d.u, seed + at, size * sizeof(double));
        at += size;
    }
    if (at != ns) { fail(c, "fmi3GetDirectionalDerivative: Expected nSeed = %zu but was %zu", at, ns); return fmi3Error; }
    for (i = 0; i < nu; i++) total += size_of(c, unknowns[i]);
    if (total != no) { fail(c, "fmi3GetDirectionalDerivative: Expected nSensitivity = %zu but was %zu", total, no); return fmi3Error; }
    for (i = 0, at = 0; i < nu; i++) {
        if (unknowns[i] == VR_DX) rhs(&d, d.x, out + at);
        else if (unknowns[i] == VR_Y) output(&d, out + at);
        else { fail(c, "fmi3GetDirectionalDerivative: unknown %u is neither der(x) nor y", (unsigned)unknowns[i]); return fmi3Error; }
        at += size_of(c, unknowns[i]);
    }
    return fmi3OK;
}
fmi3Status fmi3GetAdjointDerivative(fmi3Instance i, const fmi3ValueReference u[], size_t nu, const fmi3ValueReference k[], size_t nk,
                                    const fmi3Float64 s[], size_t ns, fmi3Float64 o[], size_t no) {
    (void)u; (void)nu; (void)k; (void)nk; (void)s; (void)ns; (void)o; (void)no; return unsupported(i, "fmi3GetAdjointDerivative");
}
fmi3Status fmi3GetOutputDerivatives(fmi3Instance i, const fmi3ValueReference vr[], size_t nvr, const fmi3Int32 o[], fmi3Float64 v[], size_t nv) {
    (void)vr; (void)nvr; (void)o; (void)v; (void)nv; return unsupported(i, "fmi3GetOutputDerivatives");
}
fmi3Status fmi3GetIntervalDecimal(fmi3Instance i, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 a[], fmi3IntervalQualifier q[]) { (void)vr; (void)a; (void)q; return none(i, "fmi3GetIntervalDecimal", nvr); }
fmi3Status fmi3GetIntervalFraction(fmi3Instance i, const fmi3ValueReference vr[], size_t nvr, fmi3UInt64 a[], fmi3UInt64 b[], fmi3IntervalQualifier q[]) { (void)vr; (void)a; (void)b; (void)q; return none(i, "fmi3GetIntervalFraction", nvr); }
fmi3Status fmi3GetShiftDecimal(fmi3Instance i, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 a[]) { (void)vr; (void)a; return none(i, "fmi3GetShiftDecimal", nvr); }
fmi3Status fmi3GetShiftFraction(fmi3Instance i, const fmi3ValueReference vr[], size_t nvr, fmi3UInt64 a[], fmi3UInt64 b[]) { (void)vr; (void)a; (void)b; return none(i, "fmi3GetShiftFraction", nvr); }
fmi3Status fmi3SetIntervalDecimal(fmi3Instance i, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 a[]) { (void)vr; (void)a; return none(i, "fmi3SetIntervalDecimal", nvr); }
fmi3Status fmi3SetIntervalFraction(fmi3Instance i, const fmi3ValueReference vr[], size_t nvr, const fmi3UInt64 a[], const fmi3UInt64 b[]) { (void)vr; (void)a; (void)b; return none(i, "fmi3SetIntervalFraction", nvr); }
fmi3Status fmi3SetShiftDecimal(fmi3Instance i, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 a[]) { (void)vr; (void)a; return none(i, "fmi3SetShiftDecimal", nvr); }
fmi3Status fmi3SetShiftFraction(fmi3Instance i, const fmi3ValueReference vr[], size_t nvr, const fmi3UInt64 a[], const fmi3UInt64 b[]) { (void)vr; (void)a; (void)b; return none(i, "fmi3SetShiftFraction", nvr); }
fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance i) { return unsupported(i, "fmi3EvaluateDiscreteStates"); }
fmi3Status fmi3ActivateModelPartition(fmi3Instance i, fmi3ValueReference c, fmi3Float64 t) { (void)c; (void)t; return unsupported(i, "fmi3ActivateModelPartition"); }
fmi3Status fmi3GetFMUState(fmi3Instance i, fmi3FMUState *s) { (void)s; return unsupported(i, "fmi3GetFMUState"); }
fmi3Status fmi3SetFMUState(fmi3Instance i, fmi3FMUState s) { (void)s; return unsupported(i, "fmi3SetFMUState"); }
fmi3Status fmi3FreeFMUState(fmi3Instance i, fmi3FMUState *s) { (void)s; return unsupported(i, "fmi3FreeFMUState"); }
fmi3Status fmi3SerializedFMUStateSize(fmi3Instance i, fmi3FMUState s, size_t *n) { (void)s; (void)n; return unsupported(i, "fmi3SerializedFMUStateSize"); }
fmi3Status fmi3SerializeFMUState(fmi3Instance i, fmi3FMUState s, fmi3Byte b[], size_t n) { (void)s; (void)b; (void)n; return unsupported(i, "fmi3SerializeFMUState"); }
fmi3Status fmi3DeserializeFMUState(fmi3Instance i, const fmi3Byte b[], size_t n, fmi3FMUState *s) { (void)s; (void)b; (void)n; return unsupported(i, "fmi3DeserializeFMUState"); }

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *update, fmi3Boolean *terminate,
                                    fmi3Boolean *nominals, fmi3Boolean *values, fmi3Boolean *defined,
                                    fmi3Float64 *next) {
    if (!instance) return fmi3Error;
    if (update) *update = fmi3False;
    if (terminate) *terminate = fmi3False;
    if (nominals) *nominals = fmi3False;
    if (values) *values = fmi3False;
    if (defined) *defined = fmi3False;
    if (next) *next = 0.0;
    return fmi3OK;
}
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) { Model *c = (Model *)instance; if (!c) return fmi3Error; c->mode = CONTINUOUS; return fmi3OK; }
fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSet, fmi3Boolean *event, fmi3Boolean *terminate) {
    (void)noSet;
    if (!instance) return fmi3Error;
    if (event) *event = fmi3False;
    if (terminate) *terminate = fmi3False;
    return fmi3OK;
}
fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) { Model *c = (Model *)instance; if (!c) return fmi3Error; c->time = time; return fmi3OK; }

static int states_ok(Model *c, const char *fn, size_t nx) {
    if (!c) return 0;
    if (nx != c->n) { fail(c, "%s: Expected nx = %zu but was %zu", fn, c->n, nx); return 0; }
    return 1;
}
fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 x[], size_t nx) {
    Model *c = (Model *)instance;
    if (!states_ok(c, "fmi3SetContinuousStates", nx)) return fmi3Error;
    memcpy(c->x, x, nx * sizeof(double));
    return fmi3OK;
}
fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 dx[], size_t nx) {
    Model *c = (Model *)instance;
    if (!states_ok(c, "fmi3GetContinuousStateDerivatives", nx)) return fmi3Error;
    rhs(c, c->x, dx);
    return fmi3OK;
}
fmi3Status fmi3GetEventIndicators(fmi3Instance i, fmi3Float64 z[], size_t nz) { (void)z; return nz == 0 && i ? fmi3OK : fmi3Error; }
fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 x[], size_t nx) {
    Model *c = (Model *)instance;
    if (!states_ok(c, "fmi3GetContinuousStates", nx)) return fmi3Error;
    memcpy(x, c->x, nx * sizeof(double));
    return fmi3OK;
}
fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[], size_t nx) {
    Model *c = (Model *)instance;
    size_t i;
    if (!states_ok(c, "fmi3GetNominalsOfContinuousStates", nx)) return fmi3Error;
    for (i = 0; i < nx; i++) nominals[i] = 1.0;
    return fmi3OK;
}
fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance i, size_t *nz) { if (!i || !nz) return fmi3Error; *nz = 0; return fmi3OK; }
fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nx) {
    Model *c = (Model *)instance;
    if (!c || !nx) return fmi3Error;
    *nx = c->n;
    return fmi3OK;
}

fmi3Status fmi3EnterStepMode(fmi3Instance instance) { Model *c = (Model *)instance; if (!c) return fmi3Error; c->mode = STEP; return fmi3OK; }
fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noSet,
                      fmi3Boolean *eventNeeded, fmi3Boolean *terminate, fmi3Boolean *early, fmi3Float64 *last) {
    Model *c = (Model *)instance;
    size_t steps, s, i, n;
    double dt, k1[NMAX], k2[NMAX], k3[NMAX], k4[NMAX], y[NMAX];
    (void)noSet;
    if (!c) return fmi3Error;
    if (c->mode != STEP) { fail(c, "fmi3DoStep: not in Step Mode"); return fmi3Error; }
    if (!(h >= 0.0)) { fail(c, "fmi3DoStep: negative step %g", h); return fmi3Error; }
    n = c->n;
    steps = (size_t)ceil(h / MAX_SUBSTEP - 1e-9);
    if (steps < 1) steps = 1;
    dt = h / (double)steps;
    for (s = 0; s < steps; s++) {
        rhs(c, c->x, k1);
        for (i = 0; i < n; i++) y[i] = c->x[i] + 0.5 * dt * k1[i];
        rhs(c, y, k2);
        for (i = 0; i < n; i++) y[i] = c->x[i] + 0.5 * dt * k2[i];
        rhs(c, y, k3);
        for (i = 0; i < n; i++) y[i] = c->x[i] + dt * k3[i];
        rhs(c, y, k4);
        for (i = 0; i < n; i++) c->x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
    c->time = t + h;
    if (eventNeeded) *eventNeeded = fmi3False;
    if (terminate) *terminate = fmi3False;
    if (early) *early = fmi3False;
    if (last) *last = c->time;
    return fmi3OK;
}
