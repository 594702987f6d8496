/* Three-mass floating oscillator with collocated PD control (Kumar & Singh 2010, Sect. 6.1,
 * Eq. 8):  m1 x1'' = k (x2 - x1) + u,  m2 x2'' = k (x1 - 2 x2 + x3),  m3 x3'' = k (x2 - x3),
 *          u = kp (r - x1) - kd v1.
 * Outputs: y = x3, F = 0.5 sqrt(v3^2 + (x3 - r)^2) (Eq. 38), E = Lyapunov energy (Eq. 33).
 */
#include <math.h>
#include <stdio.h>

#include "model.h"

enum {
    M1, M2, M3, K, KP, KD, R,
    X1, X2, X3, V1, V2, V3,
    DX1, DX2, DX3, DV1, DV2, DV3,
    Y, F, E,
    NV
};

static const VarInfo vars[NV] = {
    {"m1", VK_FIXED, 1.0},   {"m2", VK_FIXED, 1.0},   {"m3", VK_FIXED, 1.0},
    {"k", VK_FIXED, 1.0},    {"kp", VK_TUNABLE, 5.0}, {"kd", VK_TUNABLE, 0.1},
    {"r", VK_INPUT, 0.0},
    {"x1", VK_STATE, 0.0},   {"x2", VK_STATE, 0.0},   {"x3", VK_STATE, 0.0},
    {"v1", VK_STATE, 0.0},   {"v2", VK_STATE, 0.0},   {"v3", VK_STATE, 0.0},
    {"der(x1)", VK_DERIVATIVE, 0.0}, {"der(x2)", VK_DERIVATIVE, 0.0},
    {"der(x3)", VK_DERIVATIVE, 0.0}, {"der(v1)", VK_DERIVATIVE, 0.0},
    {"der(v2)", VK_DERIVATIVE, 0.0}, {"der(v3)", VK_DERIVATIVE, 0.0},
    {"y", VK_OUTPUT, 0.0},   {"F", VK_OUTPUT, 0.0},   {"E", VK_OUTPUT, 0.0},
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
    if (!isfinite(v[KP]) || !isfinite(v[KD])) {
        snprintf(msg, len, "controller gains kp = %g, kd = %g must be finite", v[KP], v[KD]);
        return 1;
    }
    return 0;
}

static void calculated(double *v) { (void)v; }

/* x = (x1, x2, x3, v1, v2, v3) */
static void derivatives(const double *v, const double *x, double *dx) {
    double k = v[K], u = v[KP] * (v[R] - x[0]) - v[KD] * x[3];
    dx[0] = x[3];
    dx[1] = x[4];
    dx[2] = x[5];
    dx[3] = (k * (x[1] - x[0]) + u) / v[M1];
    dx[4] = k * (x[0] - 2.0 * x[1] + x[2]) / v[M2];
    dx[5] = k * (x[1] - x[2]) / v[M3];
}

static void outputs(double *v) {
    double e3 = v[X3] - v[R], d12 = v[X1] - v[X2], d23 = v[X2] - v[X3], e1 = v[X1] - v[R];
    v[Y] = v[X3];
    v[F] = 0.5 * sqrt(v[V3] * v[V3] + e3 * e3);
    v[E] = 0.5 * (v[M1] * v[V1] * v[V1] + v[M2] * v[V2] * v[V2] + v[M3] * v[V3] * v[V3])
         + 0.5 * v[K] * (d12 * d12 + d23 * d23) + 0.5 * v[KP] * e1 * e1;
}

/* Exact directional derivative: the dynamics are linear, y and E are polynomial; F is
 * differentiable except where its argument vanishes (there the derivative is reported as 0). */
static void tangent(const double *v, const double *dv, double *dres) {
    double k = v[K];
    double du = v[KP] * (dv[R] - dv[X1]) - v[KD] * dv[V1];
    double e3 = v[X3] - v[R], de3 = dv[X3] - dv[R];
    double e1 = v[X1] - v[R], de1 = dv[X1] - dv[R];
    double d12 = v[X1] - v[X2], dd12 = dv[X1] - dv[X2];
    double d23 = v[X2] - v[X3], dd23 = dv[X2] - dv[X3];
    double s = sqrt(v[V3] * v[V3] + e3 * e3);
    dres[DX1] = dv[V1];
    dres[DX2] = dv[V2];
    dres[DX3] = dv[V3];
    dres[DV1] = (k * (dv[X2] - dv[X1]) + du) / v[M1];
    dres[DV2] = k * (dv[X1] - 2.0 * dv[X2] + dv[X3]) / v[M2];
    dres[DV3] = k * (dv[X2] - dv[X3]) / v[M3];
    dres[Y] = dv[X3];
    dres[F] = s > 0.0 ? 0.5 * (v[V3] * dv[V3] + e3 * de3) / s : 0.0;
    dres[E] = v[M1] * v[V1] * dv[V1] + v[M2] * v[V2] * dv[V2] + v[M3] * v[V3] * dv[V3]
            + k * (d12 * dd12 + d23 * dd23) + v[KP] * e1 * de1;
}

const ModelInfo model_info = {
    "ThreeMassOscillator",
    "{3e1f0c52-7a4b-4c1e-9d52-0b7f3a1c2e01}",
    NV, vars,
    6, X1, DX1,
    check, calculated, derivatives, outputs, tangent,
};
