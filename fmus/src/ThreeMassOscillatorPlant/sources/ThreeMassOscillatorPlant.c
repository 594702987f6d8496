/* Three-mass floating oscillator WITHOUT its controller (Kumar & Singh 2010, Sect. 6.1, Eq. 8):
 *   m1 x1'' = k (x2 - x1) + force,  m2 x2'' = k (x1 - 2 x2 + x3),  m3 x3'' = k (x2 - x3).
 * The actuator force on mass 1 is the input; the controller (Sect. 5) is the importer's.
 * Outputs: y = x3 (Eq. 10), the measured position and rate of the driven mass, and the plant's
 * own energy E = 1/2 xd' M xd + 1/2 x' K x (Eq. 33 without the controller's virtual spring).
 */
#include <math.h>
#include <stdio.h>

#include "model.h"

enum {
    M1, M2, M3, K, FORCE,
    X1, X2, X3, V1, V2, V3,
    DX1, DX2, DX3, DV1, DV2, DV3,
    Y, DRIVE_POS, DRIVE_VEL, E,
    NV
};

static const VarInfo vars[NV] = {
    {"m1", VK_FIXED, 1.0},   {"m2", VK_FIXED, 1.0},   {"m3", VK_FIXED, 1.0},
    {"k", VK_FIXED, 1.0},    {"force", VK_INPUT, 0.0},
    {"x1", VK_STATE, 0.0},   {"x2", VK_STATE, 0.0},   {"x3", VK_STATE, 0.0},
    {"v1", VK_STATE, 0.0},   {"v2", VK_STATE, 0.0},   {"v3", VK_STATE, 0.0},
    {"der(x1)", VK_DERIVATIVE, 0.0}, {"der(x2)", VK_DERIVATIVE, 0.0},
    {"der(x3)", VK_DERIVATIVE, 0.0}, {"der(v1)", VK_DERIVATIVE, 0.0},
    {"der(v2)", VK_DERIVATIVE, 0.0}, {"der(v3)", VK_DERIVATIVE, 0.0},
    {"y", VK_OUTPUT, 0.0},   {"drive_pos", VK_OUTPUT, 0.0}, {"drive_vel", VK_OUTPUT, 0.0},
    {"E", VK_OUTPUT, 0.0},
};

static int check(const double *v, char *msg, size_t len) {
    int i;
    for (i = M1; i <= M3; i++)
        if (!(v[i] > 0.0) || !isfinite(v[i])) {
            snprintf(msg, len, "mass %s = %g must be positive and finite", vars[i].name, v[i]);
            return 1;
        }
    if (!(v[K] >= 0.0) || !isfinite(v[K])) {
        snprintf(msg, len, "spring stiffness k = %g must be nonnegative and finite", v[K]);
        return 1;
    }
    return 0;
}

static void calculated(double *v) { (void)v; }

/* x = (x1, x2, x3, v1, v2, v3) */
static void derivatives(const double *v, const double *x, double *dx) {
    double k = v[K];
    dx[0] = x[3];
    dx[1] = x[4];
    dx[2] = x[5];
    dx[3] = (k * (x[1] - x[0]) + v[FORCE]) / v[M1];
    dx[4] = k * (x[0] - 2.0 * x[1] + x[2]) / v[M2];
    dx[5] = k * (x[1] - x[2]) / v[M3];
}

static void outputs(double *v) {
    double d12 = v[X1] - v[X2], d23 = v[X2] - v[X3];
    v[Y] = v[X3];
    v[DRIVE_POS] = v[X1];
    v[DRIVE_VEL] = v[V1];
    v[E] = 0.5 * (v[M1] * v[V1] * v[V1] + v[M2] * v[V2] * v[V2] + v[M3] * v[V3] * v[V3])
         + 0.5 * v[K] * (d12 * d12 + d23 * d23);
}

/* Exact directional derivative: the dynamics are linear in (states, force), E is quadratic. */
static void tangent(const double *v, const double *dv, double *dres) {
    double k = v[K];
    double d12 = v[X1] - v[X2], dd12 = dv[X1] - dv[X2];
    double d23 = v[X2] - v[X3], dd23 = dv[X2] - dv[X3];
    dres[DX1] = dv[V1];
    dres[DX2] = dv[V2];
    dres[DX3] = dv[V3];
    dres[DV1] = (k * (dv[X2] - dv[X1]) + dv[FORCE]) / v[M1];
    dres[DV2] = k * (dv[X1] - 2.0 * dv[X2] + dv[X3]) / v[M2];
    dres[DV3] = k * (dv[X2] - dv[X3]) / v[M3];
    dres[Y] = dv[X3];
    dres[DRIVE_POS] = dv[X1];
    dres[DRIVE_VEL] = dv[V1];
    dres[E] = v[M1] * v[V1] * dv[V1] + v[M2] * v[V2] * dv[V2] + v[M3] * v[V3] * dv[V3]
            + k * (d12 * dd12 + d23 * dd23);
}

const ModelInfo model_info = {
    "ThreeMassOscillatorPlant",
    "{5c7a2e90-1d3b-4f6a-8e24-7b9c0d1e2f03}",
    NV, vars,
    6, X1, DX1,
    check, calculated, derivatives, outputs, tangent,
    1, /* input interpolation and first output derivatives (modelDescription.xml) */
};
