/* LoadLine: a test FMU written apart from the bundled ones (its own FMI layer, not
 * fmus/src/common/fmi2common.c), FMI 2.0 Model Exchange and Co-Simulation, no energy output.
 *
 * A drive body, a middle body and a load body on a line, coupled by two springs of rate
 * spring_rate; a position servo with gains kP, kD pushes the drive body towards command.  This
 * is the three-mass oscillator of Kumar & Singh (2010), Eq. 8 with the collocated PD of Eq. 35,
 * under other names and with value references that are not variable indices.
 *
 * Co-Simulation integrates with the classical Runge-Kutta method on equal sub-steps of at most
 * SUBSTEP inside each communication step, command held.  C99.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define GUID "{a6e3c1d7-40b2-4f95-8c1e-3d7b9a0f5e21}"
#define SUBSTEP 0.002

/* value references (sparse on purpose) */
enum {
    VR_M_DRIVE = 10, VR_M_MID = 11, VR_M_LOAD = 12, VR_SPRING = 13, VR_KP = 14, VR_KD = 15,
    VR_COMMAND = 20,
    VR_STATE0 = 30, /* q_drive q_mid q_load qd_drive qd_mid qd_load: 30..35 */
    VR_DER0 = 40,   /* their derivatives: 40..45 */
    VR_LOAD_POS = 50, VR_LOAD_VEL = 51
};
#define NX 6

typedef enum { PHASE_START, PHASE_INIT, PHASE_STEP, PHASE_DONE, PHASE_BROKEN } Phase;

typedef struct {
    double m_drive, m_mid, m_load, spring, kp, kd;
} Params;

typedef struct {
    fmi2CallbackFunctions cb;
    char name[128];
    fmi2Type kind;
    Phase phase;
    Params p;
    double command;
    double q[NX]; /* q_drive q_mid q_load qd_drive qd_mid qd_load */
    double time;
} Body;

static void say(Body *b, fmi2Status status, const char *text) {
    if (b && b->cb.logger) b->cb.logger(b->cb.componentEnvironment, b->name, status, "logStatusError", text);
}

static fmi2Status refuse(Body *b, const char *fn, const char *why) {
    char text[256];
    snprintf(text, sizeof text, "%s: %s", fn, why);
    say(b, fmi2Error, text);
    return fmi2Error;
}

static void rates(const Params *p, double command, const double *q, double *dq) {
    double push = p->kp * (command - q[0]) - p->kd * q[3];
    dq[0] = q[3];
    dq[1] = q[4];
    dq[2] = q[5];
    dq[3] = (p->spring * (q[1] - q[0]) + push) / p->m_drive;
    dq[4] = p->spring * (q[0] - 2.0 * q[1] + q[2]) / p->m_mid;
    dq[5] = p->spring * (q[1] - q[2]) / p->m_load;
}

static void rk4(const Params *p, double command, double *q, double h) {
    double k1[NX], k2[NX], k3[NX], k4[NX], t[NX];
    int i;
    rates(p, command, q, k1);
    for (i = 0; i < NX; i++) t[i] = q[i] + 0.5 * h * k1[i];
    rates(p, command, t, k2);
    for (i = 0; i < NX; i++) t[i] = q[i] + 0.5 * h * k2[i];
    rates(p, command, t, k3);
    for (i = 0; i < NX; i++) t[i] = q[i] + h * k3[i];
    rates(p, command, t, k4);
    for (i = 0; i < NX; i++) q[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
}

static double *param_slot(Body *b, fmi2ValueReference vr) {
    switch (vr) {
    case VR_M_DRIVE: return &b->p.m_drive;
    case VR_M_MID: return &b->p.m_mid;
    case VR_M_LOAD: return &b->p.m_load;
    case VR_SPRING: return &b->p.spring;
    case VR_KP: return &b->p.kp;
    case VR_KD: return &b->p.kd;
    default: return NULL;
    }
}

static int read_value(Body *b, fmi2ValueReference vr, double *out) {
    double *slot = param_slot(b, vr), dq[NX];
    if (slot) { *out = *slot; return 1; }
    if (vr == VR_COMMAND) { *out = b->command; return 1; }
    if (vr >= VR_STATE0 && vr < VR_STATE0 + NX) { *out = b->q[vr - VR_STATE0]; return 1; }
    if (vr >= VR_DER0 && vr < VR_DER0 + NX) {
        rates(&b->p, b->command, b->q, dq);
        *out = dq[vr - VR_DER0];
        return 1;
    }
    if (vr == VR_LOAD_POS) { *out = b->q[2]; return 1; }
    if (vr == VR_LOAD_VEL) { *out = b->q[5]; return 1; }
    return 0;
}

static void defaults(Body *b) {
    b->p.m_drive = b->p.m_mid = b->p.m_load = 1.0;
    b->p.spring = 1.0;
    b->p.kp = 5.0;
    b->p.kd = 0.1;
    b->command = 0.0;
    memset(b->q, 0, sizeof b->q);
    b->time = 0.0;
    b->phase = PHASE_START;
}

/* ------------------------------------------------------------------ the FMI API */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String resources, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    Body *b;
    (void)resources; (void)visible; (void)loggingOn;
    if (!functions || !fmuGUID || strcmp(fmuGUID, GUID) != 0) return NULL;
    b = (Body *)calloc(1, sizeof(Body));
    if (!b) return NULL;
    b->cb = *functions;
    snprintf(b->name, sizeof b->name, "%s", instanceName ? instanceName : "");
    b->kind = fmuType;
    defaults(b);
    return b;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) {
    (void)on; (void)n; (void)cat;
    return c ? fmi2OK : fmi2Error;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDefined, fmi2Real tol,
                               fmi2Real start, fmi2Boolean stopDefined, fmi2Real stop) {
    Body *b = (Body *)c;
    (void)tolDefined; (void)tol; (void)stopDefined; (void)stop;
    if (!b || b->phase != PHASE_START) return refuse(b, "fmi2SetupExperiment", "only before initialization");
    b->time = start;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    Body *b = (Body *)c;
    if (!b || b->phase != PHASE_START) return refuse(b, "fmi2EnterInitializationMode", "only once, after instantiation");
    b->phase = PHASE_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Body *b = (Body *)c;
    if (!b || b->phase != PHASE_INIT) return refuse(b, "fmi2ExitInitializationMode", "not initializing");
    if (!(b->p.m_drive > 0 && b->p.m_mid > 0 && b->p.m_load > 0) || !(b->p.spring >= 0)) {
        b->phase = PHASE_BROKEN;
        return refuse(b, "fmi2ExitInitializationMode", "masses must be positive and the spring rate nonnegative");
    }
    b->phase = PHASE_STEP;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    Body *b = (Body *)c;
    if (!b) return fmi2Error;
    b->phase = PHASE_DONE;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    Body *b = (Body *)c;
    if (!b) return fmi2Error;
    defaults(b);
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real value[]) {
    Body *b = (Body *)c;
    size_t i;
    if (!b) return fmi2Error;
    for (i = 0; i < n; i++)
        if (!read_value(b, vr[i], &value[i])) return refuse(b, "fmi2GetReal", "unknown value reference");
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real value[]) {
    Body *b = (Body *)c;
    size_t i;
    if (!b) return fmi2Error;
    for (i = 0; i < n; i++) {
        double *slot = param_slot(b, vr[i]);
        int running = b->phase == PHASE_STEP;
        if (slot && (!running || vr[i] == VR_KP || vr[i] == VR_KD)) *slot = value[i];
        else if (vr[i] == VR_COMMAND) b->command = value[i];
        else if (vr[i] >= VR_STATE0 && vr[i] < VR_STATE0 + NX && !running) b->q[vr[i] - VR_STATE0] = value[i];
        else return refuse(b, "fmi2SetReal", "variable cannot be set now");
    }
    return fmi2OK;
}

static fmi2Status nothing(fmi2Component c, size_t n) {
    return c && n == 0 ? fmi2OK : refuse((Body *)c, "fmi2Get/Set", "the model has Real variables only");
}
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) { (void)vr; (void)v; return nothing(c, n); }
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) { (void)vr; (void)v; return nothing(c, n); }
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) { (void)vr; (void)v; return nothing(c, n); }
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) { (void)vr; (void)v; return nothing(c, n); }
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) { (void)vr; (void)v; return nothing(c, n); }
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) { (void)vr; (void)v; return nothing(c, n); }

/* no FMU state access, no directional derivatives (the model description says so) */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)s; return refuse((Body *)c, "fmi2GetFMUstate", "not supported"); }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { (void)s; return refuse((Body *)c, "fmi2SetFMUstate", "not supported"); }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)s; return refuse((Body *)c, "fmi2FreeFMUstate", "not supported"); }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) { (void)s; (void)n; return refuse((Body *)c, "fmi2SerializedFMUstateSize", "not supported"); }
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte d[], size_t n) { (void)s; (void)d; (void)n; return refuse((Body *)c, "fmi2SerializeFMUstate", "not supported"); }
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte d[], size_t n, fmi2FMUstate *s) { (void)d; (void)n; (void)s; return refuse((Body *)c, "fmi2DeSerializeFMUstate", "not supported"); }
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference k[], size_t nk, const fmi2Real dk[], fmi2Real du[]) {
    (void)u; (void)nu; (void)k; (void)nk; (void)dk; (void)du;
    return refuse((Body *)c, "fmi2GetDirectionalDerivative", "not supported");
}

/* Model Exchange */
fmi2Status fmi2EnterEventMode(fmi2Component c) { return c ? fmi2OK : fmi2Error; }
fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info) {
    if (!c || !info) return fmi2Error;
    memset(info, 0, sizeof *info);
    return fmi2OK;
}
fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) { return c ? fmi2OK : fmi2Error; }
fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSet, fmi2Boolean *event, fmi2Boolean *stop) {
    (void)noSet;
    if (!c) return fmi2Error;
    if (event) *event = fmi2False;
    if (stop) *stop = fmi2False;
    return fmi2OK;
}
fmi2Status fmi2SetTime(fmi2Component c, fmi2Real t) {
    if (!c) return fmi2Error;
    ((Body *)c)->time = t;
    return fmi2OK;
}
fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t n) {
    if (!c || n != NX) return refuse((Body *)c, "fmi2SetContinuousStates", "expected 6 states");
    memcpy(((Body *)c)->q, x, sizeof(double) * NX);
    return fmi2OK;
}
fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t n) {
    if (!c || n != NX) return refuse((Body *)c, "fmi2GetContinuousStates", "expected 6 states");
    memcpy(x, ((Body *)c)->q, sizeof(double) * NX);
    return fmi2OK;
}
fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t n) {
    Body *b = (Body *)c;
    if (!b || n != NX) return refuse(b, "fmi2GetDerivatives", "expected 6 states");
    rates(&b->p, b->command, b->q, dx);
    return fmi2OK;
}
fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t n) { (void)z; return nothing(c, n); }
fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x[], size_t n) {
    size_t i;
    if (!c || n != NX) return fmi2Error;
    for (i = 0; i < n; i++) x[i] = 1.0;
    return fmi2OK;
}

/* Co-Simulation */
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real now, fmi2Real step, fmi2Boolean noSetPrior) {
    Body *b = (Body *)c;
    int n, i;
    (void)noSetPrior;
    if (!b || b->phase != PHASE_STEP) return refuse(b, "fmi2DoStep", "not initialized");
    if (b->kind != fmi2CoSimulation) return refuse(b, "fmi2DoStep", "instantiated for Model Exchange");
    if (!(step >= 0.0) || fabs(now - b->time) > 1e-9 * fmax(1.0, fabs(now)))
        return refuse(b, "fmi2DoStep", "bad communication point or step");
    n = (int)ceil(step / SUBSTEP - 1e-9);
    for (i = 0; i < n; i++) rk4(&b->p, b->command, b->q, step / n);
    b->time = now + step;
    return fmi2OK;
}
fmi2Status fmi2CancelStep(fmi2Component c) { return refuse((Body *)c, "fmi2CancelStep", "steps are synchronous"); }
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer o[], const fmi2Real v[]) {
    (void)vr; (void)o; (void)v; return n ? refuse((Body *)c, "fmi2SetRealInputDerivatives", "inputs are held") : fmi2OK;
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer o[], fmi2Real v[]) {
    (void)vr; (void)o; (void)v; return n ? refuse((Body *)c, "fmi2GetRealOutputDerivatives", "not provided") : fmi2OK;
}
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *v) { (void)s; (void)v; return refuse((Body *)c, "fmi2GetStatus", "no pending step"); }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v) {
    if (c && s == fmi2LastSuccessfulTime && v) { *v = ((Body *)c)->time; return fmi2OK; }
    return refuse((Body *)c, "fmi2GetRealStatus", "no pending step");
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *v) { (void)s; (void)v; return refuse((Body *)c, "fmi2GetIntegerStatus", "no pending step"); }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v) {
    if (c && s == fmi2Terminated && v) { *v = fmi2False; return fmi2OK; }
    return refuse((Body *)c, "fmi2GetBooleanStatus", "no pending step");
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *v) { (void)s; (void)v; return refuse((Body *)c, "fmi2GetStringStatus", "no pending step"); }
