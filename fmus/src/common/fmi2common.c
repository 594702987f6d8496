/* Shared FMI 2.0 implementation (Model Exchange and Co-Simulation in one binary).
 *
 * The model supplies its equations through model.h; this file implements the FMI API, the
 * FMU state handling and, for Co-Simulation, an error-controlled Dormand-Prince 5(4)
 * integrator with PI step-size control.  C99.
 *
 * A model with interpolates_inputs (model.h) takes each input over a communication step as the
 * polynomial u(t0 + s) = u + u' s + u'' s^2/2 + u''' s^3/6 of the derivatives set by
 * fmi2SetRealInputDerivatives (fmi2SetReal of the input clears them), evaluated at every stage
 * of the integrator; after the step the input and its derivatives are the polynomial's at the
 * step's end, so a step that sets nothing new continues the same polynomial.  Its
 * fmi2GetRealOutputDerivatives gives the outputs' first time derivatives, exact from the
 * model's tangent: dy/dt = dy/dx der(x) + dy/du u'.
 */
#include <float.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "model.h"

#define DEFAULT_RTOL 1e-8
#define ATOL_FACTOR 1e-3   /* absolute tolerance = ATOL_FACTOR * relative tolerance */
#define MAX_STEPS_PER_DOSTEP 50000000L
#define STATE_MAGIC 0x434f5349 /* "COSI" */
#define MAX_INPUT_ORDER 3      /* highest input derivative fmi2SetRealInputDerivatives takes */

typedef enum { MODE_INSTANTIATED, MODE_INIT, MODE_RUN, MODE_TERMINATED, MODE_ERROR } Mode;

typedef struct {
    int magic;
    int nv;
    int mode;
    double time;
    double h;    /* step size proposed for the next integrator step (0: not yet known) */
    double rtol;
    double *v;
    double *du; /* input derivatives, nv * MAX_INPUT_ORDER */
} SavedState;

typedef struct {
    fmi2CallbackFunctions cb;
    char *name;
    fmi2Type type;
    int loggingOn;
    Mode mode;
    double time;
    double h;
    double rtol;
    double *v;
    double *du; /* du[i * MAX_INPUT_ORDER + k - 1]: the k-th derivative of input i (zero else) */
    double *u0; /* the inputs at the start of the current communication step */
    int *inputs, ninputs; /* the value references of the inputs */
    double *dv, *dres;    /* work space of fmi2GetRealOutputDerivatives, nv each */
    /* integrator work space */
    double *x, *xn, *k[7], *err, *tmp;
} Instance;

/* ------------------------------------------------------------------ logging / helpers */

static void logmsg(Instance *c, fmi2Status status, const char *category, const char *fmt, ...) {
    char buf[1024];
    va_list ap;
    if (!c || !c->cb.logger) return;
    if (status == fmi2OK && !c->loggingOn) return;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    /* the logger formats its message printf-like: escape '%' (and pass no format args, as
       some importers print the message verbatim) */
    {
        char out[2048];
        size_t i, j = 0;
        for (i = 0; buf[i] && j + 2 < sizeof out; i++) {
            if (buf[i] == '%') out[j++] = '%';
            out[j++] = buf[i];
        }
        out[j] = 0;
        c->cb.logger(c->cb.componentEnvironment, c->name, status, category, out);
    }
}

#define FAIL(c, ...) do { logmsg((c), fmi2Error, "logStatusError", __VA_ARGS__); return fmi2Error; } while (0)

static const ModelInfo *M = &model_info;

static fmi2Status require(Instance *c, const char *fn, int allowed_mask) {
    if (!c) return fmi2Error;
    if (!(allowed_mask & (1 << c->mode)))
        FAIL(c, "%s: not allowed in the current state of the FMU (mode %d)", fn, (int)c->mode);
    return fmi2OK;
}
#define ANY ((1 << MODE_INSTANTIATED) | (1 << MODE_INIT) | (1 << MODE_RUN) | (1 << MODE_TERMINATED) | (1 << MODE_ERROR))
#define BEFORE_RUN ((1 << MODE_INSTANTIATED) | (1 << MODE_INIT))
#define RUN (1 << MODE_RUN)
#define INIT_OR_RUN ((1 << MODE_INIT) | (1 << MODE_RUN))

static void set_start_values(Instance *c) {
    int i;
    for (i = 0; i < M->nv; i++) c->v[i] = M->vars[i].start;
    memset(c->du, 0, (size_t)M->nv * MAX_INPUT_ORDER * sizeof(double));
    M->calculated(c->v);
    c->time = 0.0;
    c->h = 0.0;
    c->rtol = DEFAULT_RTOL;
    c->mode = MODE_INSTANTIATED;
}

/* Recompute everything that depends on the current parameters, input and states. */
static void update(Instance *c) {
    M->calculated(c->v);
    M->derivatives(c->v, c->v + M->x0, c->v + M->dx0);
    M->outputs(c->v);
}

/* ------------------------------------------------------------------ common functions */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    Instance *c = (Instance *)comp;
    (void)nCategories; (void)categories;
    if (!c) return fmi2Error;
    c->loggingOn = loggingOn ? 1 : 0;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    Instance *c;
    int i, nx = M->nx;
    (void)fmuResourceLocation; (void)visible;
    if (!functions || !functions->allocateMemory || !functions->freeMemory) return NULL;
    if (!instanceName) instanceName = "";
    if (!fmuGUID || strcmp(fmuGUID, M->guid) != 0) {
        if (functions->logger) {
            char msg[512];
            snprintf(msg, sizeof msg, "fmi2Instantiate: wrong GUID %s, expected %s",
                     fmuGUID ? fmuGUID : "(null)", M->guid);
            functions->logger(functions->componentEnvironment, instanceName, fmi2Error,
                              "logStatusError", msg);
        }
        return NULL;
    }
    c = (Instance *)calloc(1, sizeof(Instance));
    if (!c) return NULL;
    c->cb = *functions;
    c->name = (char *)malloc(strlen(instanceName) + 1);
    c->v = (double *)calloc((size_t)M->nv, sizeof(double));
    c->du = (double *)calloc((size_t)M->nv * MAX_INPUT_ORDER, sizeof(double));
    c->u0 = (double *)calloc((size_t)M->nv, sizeof(double));
    c->inputs = (int *)calloc((size_t)M->nv, sizeof(int));
    c->dv = (double *)calloc((size_t)M->nv, sizeof(double));
    c->dres = (double *)calloc((size_t)M->nv, sizeof(double));
    c->x = (double *)calloc((size_t)nx, sizeof(double));
    c->xn = (double *)calloc((size_t)nx, sizeof(double));
    c->err = (double *)calloc((size_t)nx, sizeof(double));
    c->tmp = (double *)calloc((size_t)nx, sizeof(double));
    for (i = 0; i < 7; i++) c->k[i] = (double *)calloc((size_t)nx, sizeof(double));
    if (!c->name || !c->v || !c->du || !c->u0 || !c->inputs || !c->dv || !c->dres || !c->x || !c->xn || !c->err || !c->tmp || !c->k[6]) {
        fmi2FreeInstance(c);
        return NULL;
    }
    strcpy(c->name, instanceName);
    for (i = 0; i < M->nv; i++)
        if (M->vars[i].kind == VK_INPUT) c->inputs[c->ninputs++] = i;
    c->type = fmuType;
    c->loggingOn = loggingOn ? 1 : 0;
    set_start_values(c);
    return c;
}

void fmi2FreeInstance(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    int i;
    if (!c) return;
    free(c->name); free(c->v); free(c->du); free(c->u0); free(c->inputs); free(c->dv); free(c->dres); free(c->x); free(c->xn); free(c->err); free(c->tmp);
    for (i = 0; i < 7; i++) free(c->k[i]);
    free(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    Instance *c = (Instance *)comp;
    (void)stopTimeDefined; (void)stopTime;
    if (require(c, "fmi2SetupExperiment", 1 << MODE_INSTANTIATED)) return fmi2Error;
    if (toleranceDefined) {
        if (!(tolerance > 0.0) || !(tolerance < 1.0))
            FAIL(c, "fmi2SetupExperiment: tolerance %g must be in (0, 1)", tolerance);
        c->rtol = tolerance;
    } else {
        c->rtol = DEFAULT_RTOL;
    }
    if (!isfinite(startTime)) FAIL(c, "fmi2SetupExperiment: start time is not finite");
    c->time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    if (require(c, "fmi2EnterInitializationMode", 1 << MODE_INSTANTIATED)) return fmi2Error;
    c->mode = MODE_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    char msg[512] = "";
    if (require(c, "fmi2ExitInitializationMode", 1 << MODE_INIT)) return fmi2Error;
    M->calculated(c->v);
    if (M->check(c->v, msg, sizeof msg) != 0) {
        c->mode = MODE_ERROR;
        FAIL(c, "invalid parameters: %s", msg);
    }
    update(c);
    c->mode = MODE_RUN;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    if (require(c, "fmi2Terminate", RUN)) return fmi2Error;
    c->mode = MODE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    if (!c) return fmi2Error;
    set_start_values(c);
    return fmi2OK;
}

/* ------------------------------------------------------------------ get / set */

fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    Instance *c = (Instance *)comp;
    size_t i;
    if (require(c, "fmi2GetReal", ANY)) return fmi2Error;
    if (nvr > 0 && (!vr || !value)) FAIL(c, "fmi2GetReal: null argument");
    for (i = 0; i < nvr; i++)
        if (vr[i] >= (fmi2ValueReference)M->nv)
            FAIL(c, "fmi2GetReal: unknown value reference %u", (unsigned)vr[i]);
    update(c);
    for (i = 0; i < nvr; i++) value[i] = c->v[vr[i]];
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    Instance *c = (Instance *)comp;
    size_t i;
    if (require(c, "fmi2SetReal", BEFORE_RUN | RUN)) return fmi2Error;
    if (nvr > 0 && (!vr || !value)) FAIL(c, "fmi2SetReal: null argument");
    /* check all first so that a failing call changes nothing */
    for (i = 0; i < nvr; i++) {
        const VarInfo *var;
        if (vr[i] >= (fmi2ValueReference)M->nv)
            FAIL(c, "fmi2SetReal: unknown value reference %u", (unsigned)vr[i]);
        var = &M->vars[vr[i]];
        switch (var->kind) {
        case VK_FIXED:
        case VK_STATE:
            if (c->mode == MODE_RUN)
                FAIL(c, "fmi2SetReal: %s %s cannot be set after initialization",
                     var->kind == VK_FIXED ? "fixed parameter" : "state", var->name);
            break;
        case VK_TUNABLE:
        case VK_INPUT:
            break;
        default:
            FAIL(c, "fmi2SetReal: variable %s cannot be set", var->name);
        }
        if (!isfinite(value[i])) FAIL(c, "fmi2SetReal: value %g of %s is not finite", value[i], var->name);
    }
    for (i = 0; i < nvr; i++) {
        c->v[vr[i]] = value[i];
        if (M->vars[vr[i]].kind == VK_INPUT) /* a new value starts a held input */
            memset(c->du + (size_t)vr[i] * MAX_INPUT_ORDER, 0, MAX_INPUT_ORDER * sizeof(double));
    }
    return fmi2OK;
}

static fmi2Status no_vars(Instance *c, const char *fn, size_t nvr) {
    if (!c) return fmi2Error;
    if (nvr > 0) FAIL(c, "%s: the model has no variables of this type", fn);
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    (void)vr; (void)value; return no_vars((Instance *)c, "fmi2GetInteger", nvr);
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    (void)vr; (void)value; return no_vars((Instance *)c, "fmi2GetBoolean", nvr);
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    (void)vr; (void)value; return no_vars((Instance *)c, "fmi2GetString", nvr);
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    (void)vr; (void)value; return no_vars((Instance *)c, "fmi2SetInteger", nvr);
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    (void)vr; (void)value; return no_vars((Instance *)c, "fmi2SetBoolean", nvr);
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    (void)vr; (void)value; return no_vars((Instance *)c, "fmi2SetString", nvr);
}

/* ------------------------------------------------------------------ FMU state */

static SavedState *new_state(void) {
    SavedState *s = (SavedState *)calloc(1, sizeof(SavedState));
    if (!s) return NULL;
    s->v = (double *)calloc((size_t)M->nv, sizeof(double));
    s->du = (double *)calloc((size_t)M->nv * MAX_INPUT_ORDER, sizeof(double));
    if (!s->v || !s->du) { free(s->v); free(s->du); free(s); return NULL; }
    return s;
}

fmi2Status fmi2GetFMUstate(fmi2Component comp, fmi2FMUstate *FMUstate) {
    Instance *c = (Instance *)comp;
    SavedState *s;
    if (require(c, "fmi2GetFMUstate", ANY)) return fmi2Error;
    if (!FMUstate) FAIL(c, "fmi2GetFMUstate: null argument");
    s = (SavedState *)*FMUstate;
    if (!s) {
        s = new_state();
        if (!s) FAIL(c, "fmi2GetFMUstate: out of memory");
    } else if (s->magic != STATE_MAGIC || s->nv != M->nv) {
        FAIL(c, "fmi2GetFMUstate: the given FMU state does not belong to this model");
    }
    s->magic = STATE_MAGIC;
    s->nv = M->nv;
    s->mode = (int)c->mode;
    s->time = c->time;
    s->h = c->h;
    s->rtol = c->rtol;
    memcpy(s->v, c->v, (size_t)M->nv * sizeof(double));
    memcpy(s->du, c->du, (size_t)M->nv * MAX_INPUT_ORDER * sizeof(double));
    *FMUstate = s;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component comp, fmi2FMUstate FMUstate) {
    Instance *c = (Instance *)comp;
    SavedState *s = (SavedState *)FMUstate;
    if (require(c, "fmi2SetFMUstate", ANY)) return fmi2Error;
    if (!s || s->magic != STATE_MAGIC || s->nv != M->nv)
        FAIL(c, "fmi2SetFMUstate: invalid FMU state");
    c->mode = (Mode)s->mode;
    c->time = s->time;
    c->h = s->h;
    c->rtol = s->rtol;
    memcpy(c->v, s->v, (size_t)M->nv * sizeof(double));
    memcpy(c->du, s->du, (size_t)M->nv * MAX_INPUT_ORDER * sizeof(double));
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate *FMUstate) {
    Instance *c = (Instance *)comp;
    SavedState *s;
    if (!c) return fmi2Error;
    if (!FMUstate) return fmi2OK;
    s = (SavedState *)*FMUstate;
    if (s) { free(s->v); free(s->du); free(s); }
    *FMUstate = NULL;
    return fmi2OK;
}

/* serialized layout: int32 magic, int32 nv, int32 mode, int32 pad, double time, h, rtol, v[nv],
 * du[nv * MAX_INPUT_ORDER] */
static size_t serialized_size(void) {
    return 4 * sizeof(int) + (3 + (size_t)M->nv * (1 + MAX_INPUT_ORDER)) * sizeof(double);
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component comp, fmi2FMUstate FMUstate, size_t *size) {
    Instance *c = (Instance *)comp;
    SavedState *s = (SavedState *)FMUstate;
    if (!c) return fmi2Error;
    if (!s || s->magic != STATE_MAGIC || !size) FAIL(c, "fmi2SerializedFMUstateSize: invalid FMU state");
    *size = serialized_size();
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component comp, fmi2FMUstate FMUstate, fmi2Byte data[],
                                 size_t size) {
    Instance *c = (Instance *)comp;
    SavedState *s = (SavedState *)FMUstate;
    int hdr[4];
    double d[3];
    if (!c) return fmi2Error;
    if (!s || s->magic != STATE_MAGIC || !data) FAIL(c, "fmi2SerializeFMUstate: invalid FMU state");
    if (size < serialized_size()) FAIL(c, "fmi2SerializeFMUstate: buffer too small (%u bytes)", (unsigned)size);
    hdr[0] = STATE_MAGIC; hdr[1] = s->nv; hdr[2] = s->mode; hdr[3] = 0;
    d[0] = s->time; d[1] = s->h; d[2] = s->rtol;
    memcpy(data, hdr, sizeof hdr);
    memcpy(data + sizeof hdr, d, sizeof d);
    memcpy(data + sizeof hdr + sizeof d, s->v, (size_t)s->nv * sizeof(double));
    memcpy(data + sizeof hdr + sizeof d + (size_t)s->nv * sizeof(double), s->du,
           (size_t)s->nv * MAX_INPUT_ORDER * sizeof(double));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component comp, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate *FMUstate) {
    Instance *c = (Instance *)comp;
    SavedState *s;
    int hdr[4];
    double d[3];
    if (!c) return fmi2Error;
    if (!serializedState || !FMUstate || size != serialized_size())
        FAIL(c, "fmi2DeSerializeFMUstate: serialized state has the wrong size");
    memcpy(hdr, serializedState, sizeof hdr);
    if (hdr[0] != STATE_MAGIC || hdr[1] != M->nv || hdr[2] < 0 || hdr[2] > MODE_ERROR)
        FAIL(c, "fmi2DeSerializeFMUstate: data is not a serialized state of this model");
    memcpy(d, serializedState + sizeof hdr, sizeof d);
    s = (SavedState *)*FMUstate;
    if (!s) {
        s = new_state();
        if (!s) FAIL(c, "fmi2DeSerializeFMUstate: out of memory");
    }
    s->magic = STATE_MAGIC; s->nv = hdr[1]; s->mode = hdr[2];
    s->time = d[0]; s->h = d[1]; s->rtol = d[2];
    memcpy(s->v, serializedState + sizeof hdr + sizeof d, (size_t)M->nv * sizeof(double));
    memcpy(s->du, serializedState + sizeof hdr + sizeof d + (size_t)M->nv * sizeof(double),
           (size_t)M->nv * MAX_INPUT_ORDER * sizeof(double));
    *FMUstate = s;
    return fmi2OK;
}

/* ------------------------------------------------------------------ directional derivatives */

fmi2Status fmi2GetDirectionalDerivative(fmi2Component comp, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[]) {
    Instance *c = (Instance *)comp;
    double *dv, *dres;
    size_t i;
    if (require(c, "fmi2GetDirectionalDerivative", INIT_OR_RUN)) return fmi2Error;
    if (!M->tangent) FAIL(c, "fmi2GetDirectionalDerivative: not provided by this model");
    for (i = 0; i < nKnown; i++) {
        VarKind k;
        if (vKnown_ref[i] >= (fmi2ValueReference)M->nv)
            FAIL(c, "fmi2GetDirectionalDerivative: unknown value reference %u", (unsigned)vKnown_ref[i]);
        k = M->vars[vKnown_ref[i]].kind;
        if (k != VK_STATE && k != VK_INPUT)
            FAIL(c, "fmi2GetDirectionalDerivative: known %s is not a state or input",
                 M->vars[vKnown_ref[i]].name);
    }
    for (i = 0; i < nUnknown; i++) {
        VarKind k;
        if (vUnknown_ref[i] >= (fmi2ValueReference)M->nv)
            FAIL(c, "fmi2GetDirectionalDerivative: unknown value reference %u", (unsigned)vUnknown_ref[i]);
        k = M->vars[vUnknown_ref[i]].kind;
        if (k != VK_DERIVATIVE && k != VK_OUTPUT)
            FAIL(c, "fmi2GetDirectionalDerivative: unknown %s is not a derivative or output",
                 M->vars[vUnknown_ref[i]].name);
    }
    dv = (double *)calloc((size_t)M->nv, sizeof(double));
    dres = (double *)calloc((size_t)M->nv, sizeof(double));
    if (!dv || !dres) { free(dv); free(dres); FAIL(c, "fmi2GetDirectionalDerivative: out of memory"); }
    for (i = 0; i < nKnown; i++) dv[vKnown_ref[i]] += dvKnown[i];
    update(c);
    M->tangent(c->v, dv, dres);
    for (i = 0; i < nUnknown; i++) dvUnknown[i] = dres[vUnknown_ref[i]];
    free(dv); free(dres);
    return fmi2OK;
}

/* ------------------------------------------------------------------ Model Exchange */

fmi2Status fmi2EnterEventMode(fmi2Component c) { return require((Instance *)c, "fmi2EnterEventMode", RUN); }

fmi2Status fmi2NewDiscreteStates(fmi2Component comp, fmi2EventInfo *info) {
    Instance *c = (Instance *)comp;
    if (require(c, "fmi2NewDiscreteStates", RUN)) return fmi2Error;
    if (!info) FAIL(c, "fmi2NewDiscreteStates: null argument");
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = fmi2False;
    info->nextEventTimeDefined = fmi2False;
    info->nextEventTime = 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    return require((Instance *)c, "fmi2EnterContinuousTimeMode", RUN);
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component comp, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation) {
    Instance *c = (Instance *)comp;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (require(c, "fmi2CompletedIntegratorStep", RUN)) return fmi2Error;
    if (enterEventMode) *enterEventMode = fmi2False;
    if (terminateSimulation) *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component comp, fmi2Real time) {
    Instance *c = (Instance *)comp;
    if (require(c, "fmi2SetTime", BEFORE_RUN | RUN)) return fmi2Error;
    if (!isfinite(time)) FAIL(c, "fmi2SetTime: time is not finite");
    c->time = time;
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component comp, const fmi2Real x[], size_t nx) {
    Instance *c = (Instance *)comp;
    size_t i;
    if (require(c, "fmi2SetContinuousStates", BEFORE_RUN | RUN)) return fmi2Error;
    if (nx != (size_t)M->nx || (nx && !x)) FAIL(c, "fmi2SetContinuousStates: expected %d states, got %u", M->nx, (unsigned)nx);
    for (i = 0; i < nx; i++)
        if (!isfinite(x[i])) FAIL(c, "fmi2SetContinuousStates: state %s is not finite", M->vars[M->x0 + (int)i].name);
    memcpy(c->v + M->x0, x, nx * sizeof(double));
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component comp, fmi2Real dx[], size_t nx) {
    Instance *c = (Instance *)comp;
    if (require(c, "fmi2GetDerivatives", ANY)) return fmi2Error;
    if (nx != (size_t)M->nx || (nx && !dx)) FAIL(c, "fmi2GetDerivatives: expected %d states, got %u", M->nx, (unsigned)nx);
    update(c);
    memcpy(dx, c->v + M->dx0, nx * sizeof(double));
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component comp, fmi2Real ev[], size_t ni) {
    (void)ev; return no_vars((Instance *)comp, "fmi2GetEventIndicators", ni);
}

fmi2Status fmi2GetContinuousStates(fmi2Component comp, fmi2Real x[], size_t nx) {
    Instance *c = (Instance *)comp;
    if (require(c, "fmi2GetContinuousStates", ANY)) return fmi2Error;
    if (nx != (size_t)M->nx || (nx && !x)) FAIL(c, "fmi2GetContinuousStates: expected %d states, got %u", M->nx, (unsigned)nx);
    memcpy(x, c->v + M->x0, nx * sizeof(double));
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component comp, fmi2Real x_nominal[], size_t nx) {
    Instance *c = (Instance *)comp;
    size_t i;
    if (require(c, "fmi2GetNominalsOfContinuousStates", ANY)) return fmi2Error;
    if (nx != (size_t)M->nx || (nx && !x_nominal)) FAIL(c, "fmi2GetNominalsOfContinuousStates: expected %d states", M->nx);
    for (i = 0; i < nx; i++) x_nominal[i] = 1.0;
    return fmi2OK;
}

/* ------------------------------------------------------------------ Co-Simulation */

/* Dormand-Prince 5(4) coefficients (Dormand & Prince 1980). The models are autonomous: the
 * nodes serve only to evaluate interpolated inputs at the stages' times. */
static const double DP_C[7] = {0.0, 1.0 / 5, 3.0 / 10, 4.0 / 5, 8.0 / 9, 1.0, 1.0};
static const double DP_A[7][6] = {
    {0},
    {1.0 / 5},
    {3.0 / 40, 9.0 / 40},
    {44.0 / 45, -56.0 / 15, 32.0 / 9},
    {19372.0 / 6561, -25360.0 / 2187, 64448.0 / 6561, -212.0 / 729},
    {9017.0 / 3168, -355.0 / 33, 46732.0 / 5247, 49.0 / 176, -5103.0 / 18656},
    {35.0 / 384, 0.0, 500.0 / 1113, 125.0 / 192, -2187.0 / 6784, 11.0 / 84}};
/* error coefficients: 5th-order weights minus 4th-order weights */
static const double DP_E[7] = {71.0 / 57600, 0.0, -71.0 / 16695, 71.0 / 1920,
                               -17253.0 / 339200, 22.0 / 525, -1.0 / 40};

static double err_norm(Instance *c, const double *e, const double *x0, const double *x1) {
    int i, n = M->nx;
    double s = 0.0, atol = ATOL_FACTOR * c->rtol;
    for (i = 0; i < n; i++) {
        double sc = atol + c->rtol * fmax(fabs(x0[i]), fabs(x1[i]));
        double q = e[i] / sc;
        s += q * q;
    }
    return sqrt(s / n);
}

/* Initial step size (Hairer, Norsett & Wanner, Solving ODE I, II.4). */
static double initial_step(Instance *c, const double *x, const double *f0, double hmax) {
    int i, n = M->nx;
    double d0 = 0, d1 = 0, d2 = 0, h0, h1, atol = ATOL_FACTOR * c->rtol;
    for (i = 0; i < n; i++) {
        double sc = atol + c->rtol * fabs(x[i]);
        d0 += (x[i] / sc) * (x[i] / sc);
        d1 += (f0[i] / sc) * (f0[i] / sc);
    }
    d0 = sqrt(d0 / n); d1 = sqrt(d1 / n);
    h0 = (d0 < 1e-5 || d1 < 1e-5) ? 1e-6 : 0.01 * d0 / d1;
    h0 = fmin(h0, hmax);
    for (i = 0; i < n; i++) c->tmp[i] = x[i] + h0 * f0[i];
    M->derivatives(c->v, c->tmp, c->err);
    for (i = 0; i < n; i++) {
        double sc = atol + c->rtol * fabs(x[i]);
        double q = (c->err[i] - f0[i]) / sc;
        d2 += q * q;
    }
    d2 = sqrt(d2 / n) / h0;
    h1 = (fmax(d1, d2) <= 1e-15) ? fmax(1e-6, h0 * 1e-3) : pow(0.01 / fmax(d1, d2), 1.0 / 5);
    return fmin(fmin(100 * h0, h1), hmax);
}

/* Whether any input has a nonzero derivative (a polynomial input over the step). */
static int inputs_move(const Instance *c) {
    int i, k;
    if (!M->interpolates_inputs) return 0;
    for (i = 0; i < c->ninputs; i++)
        for (k = 0; k < MAX_INPUT_ORDER; k++)
            if (c->du[c->inputs[i] * MAX_INPUT_ORDER + k] != 0.0) return 1;
    return 0;
}

/* The inputs at s after the start of the step (their start values in c->u0), into c->v. */
static void inputs_at(Instance *c, double s) {
    int i;
    for (i = 0; i < c->ninputs; i++) {
        int j = c->inputs[i];
        const double *d = c->du + (size_t)j * MAX_INPUT_ORDER;
        c->v[j] = c->u0[j] + s * (d[0] + s * (d[1] / 2.0 + s * d[2] / 6.0));
    }
}

/* After a step of length s: the inputs and their derivatives are the polynomial's at its end. */
static void inputs_shift(Instance *c, double s) {
    int i;
    inputs_at(c, s);
    for (i = 0; i < c->ninputs; i++) {
        double *d = c->du + (size_t)c->inputs[i] * MAX_INPUT_ORDER;
        d[0] += s * (d[1] + s * d[2] / 2.0);
        d[1] += s * d[2];
    }
}

fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    Instance *c = (Instance *)comp;
    int n = M->nx, i, j, s;
    double t, tend, h, errold = 1e-4;
    long steps = 0;
    int reject = 0, moving;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (require(c, "fmi2DoStep", RUN)) return fmi2Error;
    if (c->type != fmi2CoSimulation) FAIL(c, "fmi2DoStep: instance was not instantiated for Co-Simulation");
    if (!(communicationStepSize >= 0.0) || !isfinite(communicationStepSize))
        FAIL(c, "fmi2DoStep: invalid communication step size %g", communicationStepSize);
    if (fabs(currentCommunicationPoint - c->time) > 1e-12 * fmax(1.0, fabs(c->time)))
        FAIL(c, "fmi2DoStep: communication point %.17g does not match the FMU time %.17g",
             currentCommunicationPoint, c->time);
    M->calculated(c->v);
    t = currentCommunicationPoint;
    tend = t + communicationStepSize;
    if (communicationStepSize == 0.0) return fmi2OK;
    moving = inputs_move(c);
    if (moving) memcpy(c->u0, c->v, (size_t)M->nv * sizeof(double));
    memcpy(c->x, c->v + M->x0, (size_t)n * sizeof(double));
    M->derivatives(c->v, c->x, c->k[0]);
    h = c->h;
    if (!(h > 0.0)) h = initial_step(c, c->x, c->k[0], communicationStepSize);

    while (t < tend) {
        double hstep, errn, fac;
        int last = 0;
        if (++steps > MAX_STEPS_PER_DOSTEP) {
            c->mode = MODE_ERROR;
            FAIL(c, "fmi2DoStep: more than %ld integrator steps at t=%g", MAX_STEPS_PER_DOSTEP, t);
        }
        hstep = h;
        if (t + hstep >= tend || tend - (t + hstep) < 1e-10 * hstep) { hstep = tend - t; last = 1; }
        if (hstep < 1e-14 * fmax(1.0, fabs(t)) && !last) {
            c->mode = MODE_ERROR;
            FAIL(c, "fmi2DoStep: step size %g too small at t=%g", hstep, t);
        }
        for (s = 1; s < 7; s++) {
            for (i = 0; i < n; i++) {
                double acc = 0.0;
                for (j = 0; j < s; j++) acc += DP_A[s][j] * c->k[j][i];
                c->tmp[i] = c->x[i] + hstep * acc;
            }
            if (s == 6) memcpy(c->xn, c->tmp, (size_t)n * sizeof(double));
            if (moving) inputs_at(c, t - currentCommunicationPoint + DP_C[s] * hstep);
            M->derivatives(c->v, c->tmp, c->k[s]);
        }
        for (i = 0; i < n; i++) {
            double e = 0.0;
            for (s = 0; s < 7; s++) e += DP_E[s] * c->k[s][i];
            c->err[i] = hstep * e;
        }
        errn = err_norm(c, c->err, c->x, c->xn);
        if (!isfinite(errn)) {
            h = hstep * 0.1;
            reject = 1;
            continue;
        }
        if (errn <= 1.0) {
            /* accepted: PI control (Hairer's DOPRI5: beta = 0.04, alpha = 0.2 - 0.75 beta) */
            double hnew;
            fac = pow(errn, 0.17) * pow(errold, -0.04) / 0.9;
            fac = fmax(0.2, fmin(10.0, fac)); /* step may grow by at most 5x */
            hnew = hstep / fac;
            if (reject) hnew = fmin(hnew, hstep);
            errold = fmax(errn, 1e-4);
            t = last ? tend : t + hstep;
            memcpy(c->x, c->xn, (size_t)n * sizeof(double));
            memcpy(c->k[0], c->k[6], (size_t)n * sizeof(double)); /* FSAL */
            /* a step shortened to hit the communication point does not shrink the memory */
            h = (last && hstep < h) ? fmax(h, hnew) : hnew;
            reject = 0;
        } else {
            fac = fmin(10.0, pow(errn, 0.2) / 0.9);
            h = hstep / fac;
            reject = 1;
        }
    }
    memcpy(c->v + M->x0, c->x, (size_t)n * sizeof(double));
    if (moving) inputs_shift(c, communicationStepSize);
    c->time = tend;
    c->h = h;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    if (!c) return fmi2Error;
    FAIL(c, "fmi2CancelStep: doStep never runs asynchronously");
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    Instance *c = (Instance *)comp;
    size_t i;
    if (!c) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    if (!M->interpolates_inputs)
        FAIL(c, "fmi2SetRealInputDerivatives: inputs are held constant over a step (canInterpolateInputs=false)");
    if (require(c, "fmi2SetRealInputDerivatives", BEFORE_RUN | RUN)) return fmi2Error;
    if (!vr || !order || !value) FAIL(c, "fmi2SetRealInputDerivatives: null argument");
    for (i = 0; i < nvr; i++) { /* check all first so that a failing call changes nothing */
        if (vr[i] >= (fmi2ValueReference)M->nv || M->vars[vr[i]].kind != VK_INPUT)
            FAIL(c, "fmi2SetRealInputDerivatives: value reference %u is not an input", (unsigned)vr[i]);
        if (order[i] < 1 || order[i] > MAX_INPUT_ORDER)
            FAIL(c, "fmi2SetRealInputDerivatives: order %d of %s is not 1 to %d", (int)order[i],
                 M->vars[vr[i]].name, MAX_INPUT_ORDER);
        if (!isfinite(value[i]))
            FAIL(c, "fmi2SetRealInputDerivatives: value %g of %s is not finite", value[i], M->vars[vr[i]].name);
    }
    for (i = 0; i < nvr; i++) c->du[(size_t)vr[i] * MAX_INPUT_ORDER + (size_t)order[i] - 1] = value[i];
    return fmi2OK;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    Instance *c = (Instance *)comp;
    double *dv, *dres;
    size_t i;
    int j;
    if (!c) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    dv = c->dv;
    dres = c->dres;
    if (!M->interpolates_inputs || !M->tangent)
        FAIL(c, "fmi2GetRealOutputDerivatives: not provided (maxOutputDerivativeOrder=0)");
    if (require(c, "fmi2GetRealOutputDerivatives", INIT_OR_RUN)) return fmi2Error;
    if (!vr || !order || !value) FAIL(c, "fmi2GetRealOutputDerivatives: null argument");
    for (i = 0; i < nvr; i++) {
        if (vr[i] >= (fmi2ValueReference)M->nv || M->vars[vr[i]].kind != VK_OUTPUT)
            FAIL(c, "fmi2GetRealOutputDerivatives: value reference %u is not an output", (unsigned)vr[i]);
        if (order[i] != 1)
            FAIL(c, "fmi2GetRealOutputDerivatives: order %d of %s (maxOutputDerivativeOrder=1)",
                 (int)order[i], M->vars[vr[i]].name);
    }
    memset(dv, 0, (size_t)M->nv * sizeof(double));
    update(c); /* der(x) at the current states and inputs */
    for (j = 0; j < M->nx; j++) dv[M->x0 + j] = c->v[M->dx0 + j];
    for (j = 0; j < c->ninputs; j++)
        dv[c->inputs[j]] = c->du[(size_t)c->inputs[j] * MAX_INPUT_ORDER];
    M->tangent(c->v, dv, dres);
    for (i = 0; i < nvr; i++) value[i] = dres[vr[i]];
    return fmi2OK;
}

static fmi2Status status_query(Instance *c, const char *fn) {
    if (!c) return fmi2Error;
    FAIL(c, "%s: no asynchronous step is pending", fn);
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)s; (void)value; return status_query((Instance *)c, "fmi2GetStatus");
}
fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Real *value) {
    Instance *c = (Instance *)comp;
    if (c && s == fmi2LastSuccessfulTime && value) { *value = c->time; return fmi2OK; }
    return status_query(c, "fmi2GetRealStatus");
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s; (void)value; return status_query((Instance *)c, "fmi2GetIntegerStatus");
}
fmi2Status fmi2GetBooleanStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Boolean *value) {
    Instance *c = (Instance *)comp;
    if (c && s == fmi2Terminated && value) { *value = fmi2False; return fmi2OK; }
    return status_query(c, "fmi2GetBooleanStatus");
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)s; (void)value; return status_query((Instance *)c, "fmi2GetStringStatus");
}
