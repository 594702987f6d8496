/* Double-pendulum gantry crane WITHOUT its controller (Kumar & Singh 2010, Sect. 6.2,
 * Tanaka & Kouno 1998): the drive force on the trolley is the input.  NONLINEAR large-angle equations of motion from the Lagrangian
 *   T = 1/2 m v^2 + 1/2 m1 |p1'|^2 + 1/2 I1 w1^2 + 1/2 m2 |p2'|^2 + 1/2 I2 w2^2,
 *   p1 = (x + l1 sin th1, -l1 cos th1),  p2 = (x + L sin th1 + l2 sin th2, -L cos th1 - l2 cos th2),
 *   V = -m1 g l1 cos th1 - m2 g (L cos th1 + l2 cos th2),  L = l1 + l1c,
 * generalised force u - a v on x, u the input `force`.  With the constants c_ij of Eqs. 39-41:
 *   M(q) = [c11, c12 cos th1, c13 cos th2; c12 cos th1, c22, c23 cos(th1-th2);
 *           c13 cos th2, c23 cos(th1-th2), c33]
 *   M(q) q'' = b,  b = [u - a v + c12 sin th1 w1^2 + c13 sin th2 w2^2;
 *                       -c23 sin(th1-th2) w2^2 - c24 sin th1;
 *                        c23 sin(th1-th2) w1^2 - c34 sin th2]
 * which for small angles and rates is exactly Eqs. 39-41 with u in place of the PD law.
 * Outputs: y (Eq. 42), F (Eqs. 43-46), the measured trolley position and rate, and the plant's own
 * energy E = T + V - V(th1 = th2 = 0) (the closed loop's energy without the controller spring).
 */
#include <math.h>
#include <stdio.h>

#include "model.h"

enum {
    PM, PM1, PM2, PL2, RATIO, L1C, PI1, PI2, PA, PG, L1, FORCE,
    X, TH1, TH2, V, W1, W2,
    DX, DTH1, DTH2, DV, DW1, DW2,
    Y, F, DRIVE_POS, DRIVE_VEL, E,
    NV
};

static const VarInfo vars[NV] = {
    {"m", VK_FIXED, 8.0},       {"m1", VK_FIXED, 0.5},      {"m2", VK_FIXED, 6.0},
    {"l2", VK_FIXED, 0.3},      {"ratio", VK_FIXED, 5.0},   {"l1c", VK_FIXED, 0.1},
    {"I1", VK_FIXED, 0.0008},   {"I2", VK_FIXED, 0.06},     {"a", VK_FIXED, 1.0},
    {"g", VK_FIXED, 9.81},      {"l1", VK_CALCULATED, 0.0}, {"force", VK_INPUT, 0.0},
    {"x", VK_STATE, 0.0},       {"theta1", VK_STATE, 0.0},  {"theta2", VK_STATE, 0.0},
    {"v", VK_STATE, 0.0},       {"w1", VK_STATE, 0.0},      {"w2", VK_STATE, 0.0},
    {"der(x)", VK_DERIVATIVE, 0.0},  {"der(theta1)", VK_DERIVATIVE, 0.0},
    {"der(theta2)", VK_DERIVATIVE, 0.0}, {"der(v)", VK_DERIVATIVE, 0.0},
    {"der(w1)", VK_DERIVATIVE, 0.0}, {"der(w2)", VK_DERIVATIVE, 0.0},
    {"y", VK_OUTPUT, 0.0},      {"F", VK_OUTPUT, 0.0},
    {"drive_pos", VK_OUTPUT, 0.0}, {"drive_vel", VK_OUTPUT, 0.0}, {"E", VK_OUTPUT, 0.0},
};

static int check(const double *v, char *msg, size_t len) {
    static const int positive[] = {PM, PM1, PM2, PL2, RATIO};
    static const int nonneg[] = {L1C, PI1, PI2, PA, PG};
    size_t i;
    for (i = 0; i < sizeof positive / sizeof positive[0]; i++) {
        int j = positive[i];
        if (!(v[j] > 0.0) || !isfinite(v[j])) {
            snprintf(msg, len, "%s = %g must be positive and finite", vars[j].name, v[j]);
            return 1;
        }
    }
    for (i = 0; i < sizeof nonneg / sizeof nonneg[0]; i++) {
        int j = nonneg[i];
        if (!(v[j] >= 0.0) || !isfinite(v[j])) {
            snprintf(msg, len, "%s = %g must be nonnegative and finite", vars[j].name, v[j]);
            return 1;
        }
    }
    return 0;
}

static void calculated(double *v) { v[L1] = v[RATIO] * v[PL2]; }

typedef struct { double c11, c12, c13, c22, c23, c24, c33, c34, L; } Consts;

/* The constants c_ij of Eqs. 39-41 (c21 = c12, c31 = c13, c32 = c23). */
static Consts consts(const double *v) {
    Consts c;
    double l1 = v[RATIO] * v[PL2], L = l1 + v[L1C], m1 = v[PM1], m2 = v[PM2], l2 = v[PL2], g = v[PG];
    c.L = L;
    c.c11 = v[PM] + m1 + m2;
    c.c12 = m1 * l1 + m2 * L;
    c.c13 = m2 * l2;
    c.c22 = m1 * l1 * l1 + m2 * L * L + v[PI1];
    c.c23 = m2 * l2 * L;
    c.c24 = m1 * g * l1 + m2 * g * L;
    c.c33 = m2 * l2 * l2 + v[PI2];
    c.c34 = m2 * g * l2;
    return c;
}

static void mass_matrix(const Consts *c, double th1, double th2, double Mm[3][3]) {
    Mm[0][0] = c->c11;
    Mm[0][1] = Mm[1][0] = c->c12 * cos(th1);
    Mm[0][2] = Mm[2][0] = c->c13 * cos(th2);
    Mm[1][1] = c->c22;
    Mm[1][2] = Mm[2][1] = c->c23 * cos(th1 - th2);
    Mm[2][2] = c->c33;
}

/* Solve the symmetric positive definite 3x3 system A z = b by Cholesky factorisation. */
static void solve3(double A[3][3], const double b[3], double z[3]) {
    double L11 = sqrt(A[0][0]);
    double L21 = A[1][0] / L11, L31 = A[2][0] / L11;
    double L22 = sqrt(A[1][1] - L21 * L21);
    double L32 = (A[2][1] - L31 * L21) / L22;
    double L33 = sqrt(A[2][2] - L31 * L31 - L32 * L32);
    double y1 = b[0] / L11, y2 = (b[1] - L21 * y1) / L22, y3 = (b[2] - L31 * y1 - L32 * y2) / L33;
    z[2] = y3 / L33;
    z[1] = (y2 - L32 * z[2]) / L22;
    z[0] = (y1 - L21 * z[1] - L31 * z[2]) / L11;
}

/* q'' from the state (x, th1, th2, v, w1, w2) */
static void accelerations(const double *v, const Consts *c, const double *s, double qdd[3]) {
    double th1 = s[1], th2 = s[2], vv = s[3], w1 = s[4], w2 = s[5];
    double u = v[FORCE];
    double s12 = sin(th1 - th2), Mm[3][3], b[3];
    mass_matrix(c, th1, th2, Mm);
    b[0] = u - v[PA] * vv + c->c12 * sin(th1) * w1 * w1 + c->c13 * sin(th2) * w2 * w2;
    b[1] = -c->c23 * s12 * w2 * w2 - c->c24 * sin(th1);
    b[2] = c->c23 * s12 * w1 * w1 - c->c34 * sin(th2);
    solve3(Mm, b, qdd);
}

static void derivatives(const double *v, const double *s, double *ds) {
    Consts c = consts(v);
    double qdd[3];
    accelerations(v, &c, s, qdd);
    ds[0] = s[3];
    ds[1] = s[4];
    ds[2] = s[5];
    ds[3] = qdd[0];
    ds[4] = qdd[1];
    ds[5] = qdd[2];
}

static void outputs(double *v) {
    Consts c = consts(v);
    double th1 = v[TH1], th2 = v[TH2], w1 = v[W1], w2 = v[W2], vv = v[V];
    double m2 = v[PM2], l2 = v[PL2], L = c.L;
    double Mm[3][3], qd[3] = {vv, w1, w2}, T = 0.0, Vpot;
    double xd, yd, KE, PE;
    int i, j;
    v[Y] = L * th1 + l2 * th2;                                        /* Eq. 42 */
    PE = m2 * v[PG] * (L * (1.0 - cos(th1)) + l2 * (1.0 - cos(th2))); /* Eq. 43 */
    xd = L * cos(th1) * w1 + l2 * cos(th2) * w2;                      /* d/dt Eq. 45 */
    yd = L * sin(th1) * w1 + l2 * sin(th2) * w2;                      /* d/dt Eq. 46 */
    KE = 0.5 * (m2 * (xd * xd + yd * yd) + v[PI2] * w2 * w2);         /* Eq. 44 */
    v[F] = KE + PE;
    mass_matrix(&c, th1, th2, Mm);
    for (i = 0; i < 3; i++)
        for (j = 0; j < 3; j++) T += 0.5 * qd[i] * Mm[i][j] * qd[j];
    /* V - V(th1 = th2 = 0) */
    Vpot = c.c24 * (1.0 - cos(th1)) + c.c34 * (1.0 - cos(th2));
    v[DRIVE_POS] = v[X];
    v[DRIVE_VEL] = vv;
    v[E] = T + Vpot;
}

/* Exact directional derivative (forward mode by hand): M dq'' = db - dM q''. */
static void tangent(const double *v, const double *dv, double *dres) {
    Consts c = consts(v);
    double th1 = v[TH1], th2 = v[TH2], vv = v[V], w1 = v[W1], w2 = v[W2];
    double dth1 = dv[TH1], dth2 = dv[TH2], dvv = dv[V], dw1 = dv[W1], dw2 = dv[W2];
    double s1 = sin(th1), c1 = cos(th1), s2 = sin(th2), c2 = cos(th2);
    double s12 = sin(th1 - th2), c12 = cos(th1 - th2), d12 = dth1 - dth2;
    double m2 = v[PM2], l2 = v[PL2], L = c.L;
    double st[6] = {v[X], th1, th2, vv, w1, w2};
    double qdd[3], Mm[3][3], dM[3][3], db[3], rhs[3], dqdd[3];
    double qd[3] = {vv, w1, w2}, dqd[3] = {dvv, dw1, dw2};
    double du = dv[FORCE];
    double xd, yd, dxd, dyd, dT = 0.0;
    int i, j;

    accelerations(v, &c, st, qdd);
    mass_matrix(&c, th1, th2, Mm);
    dM[0][0] = dM[1][1] = dM[2][2] = 0.0;
    dM[0][1] = dM[1][0] = -c.c12 * s1 * dth1;
    dM[0][2] = dM[2][0] = -c.c13 * s2 * dth2;
    dM[1][2] = dM[2][1] = -c.c23 * s12 * d12;
    db[0] = du - v[PA] * dvv + c.c12 * (c1 * dth1 * w1 * w1 + 2.0 * s1 * w1 * dw1)
          + c.c13 * (c2 * dth2 * w2 * w2 + 2.0 * s2 * w2 * dw2);
    db[1] = -c.c23 * (c12 * d12 * w2 * w2 + 2.0 * s12 * w2 * dw2) - c.c24 * c1 * dth1;
    db[2] = c.c23 * (c12 * d12 * w1 * w1 + 2.0 * s12 * w1 * dw1) - c.c34 * c2 * dth2;
    for (i = 0; i < 3; i++) {
        rhs[i] = db[i];
        for (j = 0; j < 3; j++) rhs[i] -= dM[i][j] * qdd[j];
    }
    solve3(Mm, rhs, dqdd);
    dres[DX] = dvv;
    dres[DTH1] = dw1;
    dres[DTH2] = dw2;
    dres[DV] = dqdd[0];
    dres[DW1] = dqdd[1];
    dres[DW2] = dqdd[2];

    dres[Y] = L * dth1 + l2 * dth2;
    xd = L * c1 * w1 + l2 * c2 * w2;
    yd = L * s1 * w1 + l2 * s2 * w2;
    dxd = L * (c1 * dw1 - s1 * w1 * dth1) + l2 * (c2 * dw2 - s2 * w2 * dth2);
    dyd = L * (s1 * dw1 + c1 * w1 * dth1) + l2 * (s2 * dw2 + c2 * w2 * dth2);
    dres[F] = m2 * (xd * dxd + yd * dyd) + v[PI2] * w2 * dw2
            + m2 * v[PG] * (L * s1 * dth1 + l2 * s2 * dth2);
    for (i = 0; i < 3; i++)
        for (j = 0; j < 3; j++) dT += qd[i] * Mm[i][j] * dqd[j] + 0.5 * qd[i] * dM[i][j] * qd[j];
    dres[DRIVE_POS] = dv[X];
    dres[DRIVE_VEL] = dvv;
    dres[E] = dT + c.c24 * s1 * dth1 + c.c34 * s2 * dth2;
}

const ModelInfo model_info = {
    "DoublePendulumCranePlant",
    "{9d4f6a83-2e5b-4a8c-b3f1-8a2e1c6d9b04}",
    NV, vars,
    6, X, DX,
    check, calculated, derivatives, outputs, tangent,
    1, /* input interpolation and first output derivatives (modelDescription.xml) */
};
