/* Interface between the shared FMI 2.0 implementation (fmi2common.c) and one model.
 *
 * Every Real variable of the model lives in one array v[], indexed by its value reference
 * (value reference == index in ModelVariables, 0-based).  States and their derivatives are
 * contiguous blocks.  A model supplies only its equations through the functions below.
 */
#ifndef COSIM_MODEL_H
#define COSIM_MODEL_H

#include <stddef.h>

typedef enum {
    VK_FIXED,      /* causality="parameter" variability="fixed" */
    VK_TUNABLE,    /* causality="parameter" variability="tunable" */
    VK_CALCULATED, /* causality="calculatedParameter" */
    VK_INPUT,      /* causality="input" */
    VK_STATE,      /* local continuous state, initial="exact" */
    VK_DERIVATIVE, /* local, derivative of a state */
    VK_OUTPUT      /* causality="output" */
} VarKind;

typedef struct {
    const char *name;
    VarKind kind;
    double start; /* start value (ignored for calculated/derivative/output) */
} VarInfo;

typedef struct {
    const char *modelIdentifier;
    const char *guid;
    int nv;              /* number of Real variables */
    const VarInfo *vars; /* nv entries, index == value reference */
    int nx;              /* number of continuous states */
    int x0;              /* value reference of the first state */
    int dx0;             /* value reference of the first derivative */
    /* Check parameter values; return 0 if valid, else write a message into msg. */
    int (*check)(const double *v, char *msg, size_t len);
    /* Compute calculated parameters from parameters in v. */
    void (*calculated)(double *v);
    /* Derivatives dx[0..nx) of the states x[0..nx); parameters and input read from v. */
    void (*derivatives)(const double *v, const double *x, double *dx);
    /* Compute the outputs into v from parameters, input and states in v. */
    void (*outputs)(double *v);
    /* Optional (NULL if not provided): exact directional derivative.  dv holds seeds for the
     * states and input (zero elsewhere); writes into dres the directional derivatives of the
     * derivative and output entries (other entries untouched). */
    void (*tangent)(const double *v, const double *dv, double *dres);
    /* Nonzero where the model description declares canInterpolateInputs="true" and
     * maxOutputDerivativeOrder="1" (needs tangent): Co-Simulation then takes each input as the
     * polynomial of its derivatives set by fmi2SetRealInputDerivatives (orders 1 to
     * MAX_INPUT_ORDER) over a step, and fmi2GetRealOutputDerivatives gives the outputs' first
     * time derivatives.  Zero (the default of a shorter initializer): inputs held over a step. */
    int interpolates_inputs;
} ModelInfo;

/* Defined by the model's .c file. */
extern const ModelInfo model_info;

#endif
