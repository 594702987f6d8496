/* The three-mass oscillator with the Co-Simulation layer many FMU exporters ship: fixed-step
 * forward Euler at EULER_STEP, advancing only in whole steps (a communication point between two
 * grid points leaves the FMU at the last grid point before it, and an input set there acts from
 * that grid point on). The Model Exchange interface, where the model description declares one,
 * is the exact one of the shared FMI 2.0 implementation.
 *
 * One translation unit, as faulty.c: the oscillator's equations (ThreeMassOscillator.c) and the
 * shared implementation (fmi2common.c) included unchanged, fmi2DoStep renamed out of the way. A
 * model's own source defines EULER_IDENTIFIER and EULER_GUID (strings) before including this.
 */
#include <math.h>

#include "fmi2Functions.h"
#include "model.h"

#if !defined(EULER_IDENTIFIER) || !defined(EULER_GUID)
#error "define EULER_IDENTIFIER and EULER_GUID before including euler.c"
#endif

#define EULER_STEP 1e-3

#define model_info oscillator_model_info
#include "ThreeMassOscillator.c"
#undef model_info

const ModelInfo model_info = {
    EULER_IDENTIFIER, EULER_GUID, NV, vars, 6, X1, DX1,
    check, calculated, derivatives, outputs, tangent,
};

#undef fmi2DoStep
#define fmi2DoStep oscillator_fmi2DoStep
#include "fmi2common.c"
#undef fmi2DoStep
#define fmi2DoStep fmi2FullName(fmi2DoStep)

fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    Instance *c = (Instance *)comp;
    int n = M->nx, i;
    long done;
    double target;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (require(c, "fmi2DoStep", RUN)) return fmi2Error;
    if (c->type != fmi2CoSimulation) FAIL(c, "fmi2DoStep: instance was not instantiated for Co-Simulation");
    if (!(communicationStepSize >= 0.0) || !isfinite(communicationStepSize))
        FAIL(c, "fmi2DoStep: invalid communication step size %g", communicationStepSize);
    M->calculated(c->v);
    target = currentCommunicationPoint + communicationStepSize;
    done = lround(c->time / EULER_STEP); /* whole steps taken so far */
    while ((double)(done + 1) * EULER_STEP <= target + 1e-9 * EULER_STEP) {
        double *x = c->v + M->x0;
        M->derivatives(c->v, x, c->k[0]);
        for (i = 0; i < n; i++) x[i] += EULER_STEP * c->k[0][i];
        done++;
    }
    c->time = (double)done * EULER_STEP;
    return fmi2OK;
}
