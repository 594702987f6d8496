/* The closed loop of a bare plant FMU (FMI 2.0) and cosim's PD/PID controller, run in compiled
 * code: the integration loop, the control law and every per-step FMI call, through the FMU
 * binary's own function pointers (handed over by cosim.control.runs, which loads this file with
 * ctypes after cosim.control.native has compiled it).
 *
 * Model Exchange (cosim_me_run): the plant's states and the controller's states are one ODE,
 * integrated by an embedded Dormand-Prince 5(4) pair with error control (Hairer, Norsett &
 * Wanner, Solving ODE I, II.4-5), restarted at every communication point (the shaper's switching
 * times, where the reference jumps).
 * Co-Simulation (cosim_cs_run): the loop is closed at communication points of the FMU's doStep,
 * in one of three couplings (Loop.coupling, chosen by cosim.control.loop from what the FMU offers):
 *   held          the force at the step's start held over it (first order in the step);
 *   extrapolated  the force of the measured signals extrapolated linearly from the last two
 *                 points to the step's middle, held over it (second order, the same cost);
 *   interpolated  a predictor-corrector step through FMI's input derivatives, output
 *                 derivatives and FMU state: the step is taken with the force's slope at its
 *                 start (fmi2SetRealInputDerivatives, the slope from fmi2GetRealOutputDerivatives
 *                 of the measured signals), the law evaluated at its end, the FMU rolled back
 *                 (fmi2SetFMUstate) and the step taken again with the cubic through the force
 *                 and its slope at both ends (third order, two doSteps a step).
 * The controller's integral follows the same rule (the held, extrapolated or Hermite-integrated
 * position); the filtered derivative's states advance with the position held.
 *
 * u = kp (r - position) - kd velocity + ki integral, clipped to +-limit (limit <= 0: none);
 * the velocity is a plant variable, or the filter s / (1 + tau s)^2 applied to the position.
 * A plain plant (Loop.plain, Model Exchange only) has no controller: u = r, its own input.
 */
#include <math.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>

typedef void *fmi2Component;
typedef unsigned int fmi2ValueReference;
typedef int fmi2Status; /* fmi2OK 0, fmi2Warning 1, fmi2Discard 2, fmi2Error 3, fmi2Fatal 4 */
typedef int fmi2Boolean;

typedef fmi2Status (*SetTime)(fmi2Component, double);
typedef fmi2Status (*SetStates)(fmi2Component, const double *, size_t);
typedef fmi2Status (*GetDerivatives)(fmi2Component, double *, size_t);
typedef fmi2Status (*SetReal)(fmi2Component, const fmi2ValueReference *, size_t, const double *);
typedef fmi2Status (*GetReal)(fmi2Component, const fmi2ValueReference *, size_t, double *);
typedef fmi2Status (*Completed)(fmi2Component, fmi2Boolean, fmi2Boolean *, fmi2Boolean *);
typedef fmi2Status (*DoStep)(fmi2Component, double, double, fmi2Boolean);
typedef void *fmi2FMUstate;
typedef fmi2Status (*GetState)(fmi2Component, fmi2FMUstate *);
typedef fmi2Status (*SetState)(fmi2Component, fmi2FMUstate);
typedef fmi2Status (*FreeState)(fmi2Component, fmi2FMUstate *);
typedef fmi2Status (*SetInputDerivatives)(fmi2Component, const fmi2ValueReference *, size_t,
                                          const int *, const double *);
typedef fmi2Status (*GetOutputDerivatives)(fmi2Component, const fmi2ValueReference *, size_t,
                                           const int *, double *);

#define MAX_STATES 256
#define ATOL_FACTOR 1e-3 /* absolute tolerance = ATOL_FACTOR * relative, as the bundled FMUs */

enum { LOOP_OK = 0, LOOP_FMI_ERROR = 1, LOOP_INTEGRATOR = 2, LOOP_EVENT = 3 };
enum { COUPLING_HELD = 0, COUPLING_EXTRAPOLATED = 1, COUPLING_INTERPOLATED = 2 };

typedef struct {
    /* the FMU */
    fmi2Component component;
    SetTime set_time;
    SetStates set_states;
    GetDerivatives get_derivatives;
    SetReal set_real;
    GetReal get_real;
    Completed completed_step;
    DoStep do_step;
    int call_completed; /* 0 where the FMU says completedIntegratorStep is not needed */
    int nx;             /* plant states (Model Exchange), 0 for Co-Simulation */
    fmi2ValueReference actuator_vr, position_vr, velocity_vr;
    int position_index, velocity_index; /* index among the plant states, -1: read by value ref. */
    /* the controller; plain: none, the reference drives actuator_vr itself (a bare plant's
     * input) and nothing is measured */
    int pid, filtered, plain;
    double kp, kd, ki, limit, tau;
    /* the integrator */
    double rtol, h;
    long max_steps;
    /* what the run did */
    double time, peak, saturated;
    long steps, rejected, evaluations;
    char message[256];
    /* Co-Simulation coupling (COUPLING_*) and the FMU functions the interpolated one calls */
    int coupling;
    GetState get_state;
    SetState set_state;
    FreeState free_state;
    SetInputDerivatives set_input_derivatives;
    GetOutputDerivatives get_output_derivatives;
    /* the extrapolated coupling's last point (in and out): has_last, its position and rate, and
     * the step from it to the current point */
    int has_last;
    double last_p, last_v, last_h;
} Loop;

static const double C[7] = {0.0, 1.0 / 5, 3.0 / 10, 4.0 / 5, 8.0 / 9, 1.0, 1.0};
static const double A[7][6] = {
    {0},
    {1.0 / 5},
    {3.0 / 40, 9.0 / 40},
    {44.0 / 45, -56.0 / 15, 32.0 / 9},
    {19372.0 / 6561, -25360.0 / 2187, 64448.0 / 6561, -212.0 / 729},
    {9017.0 / 3168, -355.0 / 33, 46732.0 / 5247, 49.0 / 176, -5103.0 / 18656},
    {35.0 / 384, 0.0, 500.0 / 1113, 125.0 / 192, -2187.0 / 6784, 11.0 / 84}};
static const double E[7] = {71.0 / 57600, 0.0, -71.0 / 16695, 71.0 / 1920,
                            -17253.0 / 339200, 22.0 / 525, -1.0 / 40};

static int fmi_failed(Loop *L, fmi2Status status, const char *call) {
    if (status <= 1) return 0; /* OK or Warning */
    snprintf(L->message, sizeof L->message, "%s returned status %d at t = %.17g", call, status,
             L->time);
    return 1;
}

static int controller_states(const Loop *L) { return L->pid + 2 * L->filtered; }

/* The control law; sets *sat when the force was clipped. */
static double force(const Loop *L, double r, double p, double v, double integral, int *sat) {
    double u = L->kp * (r - p) - L->kd * v + (L->pid ? L->ki * integral : 0.0);
    *sat = 0;
    if (L->limit > 0.0 && fabs(u) > L->limit) {
        u = u > 0 ? L->limit : -L->limit;
        *sat = 1;
    }
    return u;
}

/* The measured position and rate of the plant now (its states already set). */
static int measure(Loop *L, const double *x, double *p, double *v) {
    if (L->position_index < 0 && !L->filtered && L->velocity_index < 0) {
        /* both are outputs: one call, one evaluation of the model */
        fmi2ValueReference vrs[2] = {L->position_vr, L->velocity_vr};
        double m[2];
        if (fmi_failed(L, L->get_real(L->component, vrs, 2, m), "fmi2GetReal")) return 1;
        *p = m[0];
        *v = m[1];
        return 0;
    }
    if (L->position_index >= 0) *p = x[L->position_index];
    else if (fmi_failed(L, L->get_real(L->component, &L->position_vr, 1, p), "fmi2GetReal")) return 1;
    if (L->filtered) *v = x[L->nx + L->pid + 1];
    else if (L->velocity_index >= 0) *v = x[L->velocity_index];
    else if (fmi_failed(L, L->get_real(L->component, &L->velocity_vr, 1, v), "fmi2GetReal")) return 1;
    return 0;
}

/* The closed loop's right-hand side at (t, x) for the reference r; the force in *u. */
static int rhs(Loop *L, double r, double t, const double *x, double *dx, double *u, int *sat) {
    double p, v;
    int n = L->nx;
    L->evaluations++;
    if (fmi_failed(L, L->set_time(L->component, t), "fmi2SetTime")) return 1;
    if (fmi_failed(L, L->set_states(L->component, x, (size_t)n), "fmi2SetContinuousStates")) return 1;
    if (L->plain) { /* the input r, set once per segment (me_segment) */
        *u = r;
        *sat = 0;
        p = v = 0.0;
    } else {
        if (measure(L, x, &p, &v)) return 1;
        *u = force(L, r, p, v, L->pid ? x[n] : 0.0, sat);
        if (fmi_failed(L, L->set_real(L->component, &L->actuator_vr, 1, u), "fmi2SetReal")) return 1;
    }
    if (fmi_failed(L, L->get_derivatives(L->component, dx, (size_t)n), "fmi2GetDerivatives")) return 1;
    if (L->pid) dx[n] = r - p;
    if (L->filtered) {
        int i = n + L->pid;
        double tau = L->tau;
        dx[i] = x[i + 1];
        dx[i + 1] = (p - x[i] - 2.0 * tau * x[i + 1]) / (tau * tau);
    }
    return 0;
}

static double err_norm(const Loop *L, int n, const double *e, const double *x0, const double *x1) {
    double s = 0.0, atol = ATOL_FACTOR * L->rtol;
    for (int i = 0; i < n; i++) {
        double q = e[i] / (atol + L->rtol * fmax(fabs(x0[i]), fabs(x1[i])));
        s += q * q;
    }
    return sqrt(s / n);
}

static double initial_step(Loop *L, int n, double r, double t, const double *x, const double *f0,
                           double hmax, double *tmp, double *f1) {
    double d0 = 0, d1 = 0, d2 = 0, h0, h1, u, atol = ATOL_FACTOR * L->rtol;
    int sat;
    for (int i = 0; i < n; i++) {
        double sc = atol + L->rtol * fabs(x[i]);
        d0 += (x[i] / sc) * (x[i] / sc);
        d1 += (f0[i] / sc) * (f0[i] / sc);
    }
    d0 = sqrt(d0 / n);
    d1 = sqrt(d1 / n);
    h0 = (d0 < 1e-5 || d1 < 1e-5) ? 1e-6 : 0.01 * d0 / d1;
    h0 = fmin(h0, hmax);
    for (int i = 0; i < n; i++) tmp[i] = x[i] + h0 * f0[i];
    if (rhs(L, r, t + h0, tmp, f1, &u, &sat)) return -1.0;
    for (int i = 0; i < n; i++) {
        double q = (f1[i] - f0[i]) / (atol + L->rtol * fabs(x[i]));
        d2 += q * q;
    }
    d2 = sqrt(d2 / n) / h0;
    h1 = (fmax(d1, d2) <= 1e-15) ? fmax(1e-6, h0 * 1e-3) : pow(0.01 / fmax(d1, d2), 1.0 / 5);
    return fmin(fmin(100 * h0, h1), hmax);
}

/* The actuator's demand over an accepted step: the peak |u| and, by the trapezoid rule over
 * the step's ends, the time at the limit. */
static void track(Loop *L, double u, int sat, int sat_before, double h) {
    if (fabs(u) > L->peak) L->peak = fabs(u);
    L->saturated += 0.5 * h * (sat + sat_before);
}

/* Integrate from L->time to t_end with the reference r; x (plant then controller states) in
 * and out. Returns LOOP_EVENT with x and L->time at the step where the FMU asked for one. */
static int me_segment(Loop *L, double r, double t_end, double *x) {
    int n = L->nx + controller_states(L);
    double k[7][MAX_STATES], tmp[MAX_STATES], xn[MAX_STATES], err[MAX_STATES];
    double t = L->time, u, u_start, errold = 1e-4;
    int sat, sat_old, reject = 0;
    if (t_end <= t) return LOOP_OK;
    if (L->plain && fmi_failed(L, L->set_real(L->component, &L->actuator_vr, 1, &r), "fmi2SetReal"))
        return LOOP_FMI_ERROR;
    if (rhs(L, r, t, x, k[0], &u_start, &sat_old)) return LOOP_FMI_ERROR;
    if (fabs(u_start) > L->peak) L->peak = fabs(u_start); /* the force right after r jumps */
    /* the smallest step is relative to this segment (and to the time's own resolution); a step
     * carried over from a shorter segment before it (two nearly coincident impulses) that falls
     * below it is estimated anew */
    double hmin = 1e-14 * fmax(fabs(t_end), t_end - t);
    if (!(L->h > 0.0) || L->h < hmin) {
        L->h = initial_step(L, n, r, t, x, k[0], t_end - t, tmp, err);
        if (L->h < 0) return LOOP_FMI_ERROR;
    }
    double h = L->h;
    while (t < t_end) {
        double hstep = h, errn, fac;
        int last = 0;
        if (++L->steps > L->max_steps) {
            snprintf(L->message, sizeof L->message, "more than %ld integrator steps by t = %g",
                     L->max_steps, t);
            return LOOP_INTEGRATOR;
        }
        if (t + hstep >= t_end || t_end - (t + hstep) < 1e-10 * hstep) {
            hstep = t_end - t;
            last = 1;
        }
        if (hstep < hmin && !last) {
            snprintf(L->message, sizeof L->message, "step size %g too small at t = %g", hstep, t);
            return LOOP_INTEGRATOR;
        }
        for (int s = 1; s < 7; s++) {
            for (int i = 0; i < n; i++) {
                double acc = 0.0;
                for (int j = 0; j < s; j++) acc += A[s][j] * k[j][i];
                tmp[i] = x[i] + hstep * acc;
            }
            if (s == 6) memcpy(xn, tmp, (size_t)n * sizeof(double));
            if (rhs(L, r, t + C[s] * hstep, tmp, k[s], &u, &sat)) return LOOP_FMI_ERROR;
        }
        for (int i = 0; i < n; i++) {
            double e = 0.0;
            for (int s = 0; s < 7; s++) e += E[s] * k[s][i];
            err[i] = hstep * e;
        }
        errn = err_norm(L, n, err, x, xn);
        if (!isfinite(errn)) {
            h = hstep * 0.1;
            reject = 1;
            L->rejected++;
            continue;
        }
        if (errn <= 1.0) {
            double hnew;
            fac = pow(errn, 0.17) * pow(errold, -0.04) / 0.9; /* PI step control, DOPRI5's */
            fac = fmax(0.2, fmin(10.0, fac));
            hnew = hstep / fac;
            if (reject) hnew = fmin(hnew, hstep);
            errold = fmax(errn, 1e-4);
            t = last ? t_end : t + hstep;
            memcpy(x, xn, (size_t)n * sizeof(double));
            memcpy(k[0], k[6], (size_t)n * sizeof(double)); /* first same as last */
            track(L, u, sat, sat_old, hstep);
            sat_old = sat;
            /* a step shortened to hit the communication point does not shrink the memory */
            h = (last && hstep < h) ? fmax(h, hnew) : hnew;
            reject = 0;
            L->time = t;
            if (L->call_completed) {
                fmi2Boolean event = 0, terminate = 0;
                /* the FMU's states must be those of the accepted step */
                if (fmi_failed(L, L->set_time(L->component, t), "fmi2SetTime") ||
                    fmi_failed(L, L->set_states(L->component, x, (size_t)L->nx),
                               "fmi2SetContinuousStates") ||
                    fmi_failed(L, L->completed_step(L->component, 1, &event, &terminate),
                               "fmi2CompletedIntegratorStep"))
                    return LOOP_FMI_ERROR;
                if (terminate) {
                    snprintf(L->message, sizeof L->message,
                             "the FMU asked to terminate at t = %.17g", t);
                    return LOOP_FMI_ERROR;
                }
                if (event) {
                    L->h = h;
                    return LOOP_EVENT;
                }
            }
        } else {
            fac = fmin(10.0, pow(errn, 0.2) / 0.9);
            h = hstep / fac;
            reject = 1;
            L->rejected++;
        }
    }
    L->h = h;
    L->time = t_end;
    return LOOP_OK;
}

/* Model Exchange: from L->time through each of points[0..n) with the reference levels[k] up to
 * points[k]. x: the plant's and the controller's states, in and out. record (or NULL): the
 * states at each point, row by row. Returns a LOOP_ code; *done the points completed. */
int cosim_me_run(Loop *L, int npoints, const double *points, const double *levels, double *x,
                 double *record, int *done) {
    int n = L->nx + controller_states(L);
    if (n > MAX_STATES || n < 1) {
        snprintf(L->message, sizeof L->message, "%d states: the compiled loop takes 1 to %d", n,
                 MAX_STATES);
        return LOOP_INTEGRATOR;
    }
    for (int kpt = *done; kpt < npoints; kpt++) {
        int status = me_segment(L, levels[kpt], points[kpt], x);
        if (status != LOOP_OK) return status;
        if (record) memcpy(record + (size_t)kpt * n, x, (size_t)n * sizeof(double));
        *done = kpt + 1;
    }
    return LOOP_OK;
}

/* The filter's states (pf, vf) after h with the position p held: the exact step of
 * tau^2 pf'' + 2 tau pf' + pf = p (critically damped, a = 1/tau). */
static void filter_step(double tau, double p, double h, double *pf, double *vf) {
    double a = 1.0 / tau, e = exp(-a * h), d = *pf - p, w = *vf;
    *pf = p + e * ((1.0 + a * h) * d + h * w);
    *vf = e * (-a * a * h * d + (1.0 - a * h) * w);
}

/* The held coupling's step from t to t + h: the force of the measured signals now. */
static int cs_held(Loop *L, double r, double t, double h, double *c) {
    fmi2ValueReference vrs[2] = {L->position_vr, L->velocity_vr};
    double m[2] = {0.0, 0.0}, u;
    int sat;
    if (fmi_failed(L, L->get_real(L->component, vrs, L->filtered ? 1 : 2, m), "fmi2GetReal"))
        return LOOP_FMI_ERROR;
    u = force(L, r, m[0], L->filtered ? c[L->pid + 1] : m[1], L->pid ? c[0] : 0.0, &sat);
    if (fabs(u) > L->peak) L->peak = fabs(u);
    if (sat) L->saturated += h;
    if (fmi_failed(L, L->set_real(L->component, &L->actuator_vr, 1, &u), "fmi2SetReal") ||
        fmi_failed(L, L->do_step(L->component, t, h, 1), "fmi2DoStep"))
        return LOOP_FMI_ERROR;
    if (L->pid) c[0] += (r - m[0]) * h;
    if (L->filtered) filter_step(L->tau, m[0], h, &c[L->pid], &c[L->pid + 1]);
    return LOOP_OK;
}

/* The extrapolated coupling's step: the measured position and rate extrapolated linearly from
 * the last point through this one to the middle of the step (their mean over it, to second
 * order), the force of those held. The first step of a run has no last point: held. */
static int cs_extrapolated(Loop *L, double r, double t, double h, double *c) {
    fmi2ValueReference vrs[2] = {L->position_vr, L->velocity_vr};
    double m[2] = {0.0, 0.0}, u, pm, vm;
    int sat;
    if (fmi_failed(L, L->get_real(L->component, vrs, 2, m), "fmi2GetReal")) return LOOP_FMI_ERROR;
    u = force(L, r, m[0], m[1], L->pid ? c[0] : 0.0, &sat);
    if (fabs(u) > L->peak) L->peak = fabs(u);
    if (sat) L->saturated += h;
    pm = m[0];
    vm = m[1];
    if (L->has_last) {
        double f = 0.5 * h / L->last_h;
        pm += f * (m[0] - L->last_p);
        vm += f * (m[1] - L->last_v);
        u = force(L, r, pm, vm, L->pid ? c[0] : 0.0, &sat);
    }
    if (fmi_failed(L, L->set_real(L->component, &L->actuator_vr, 1, &u), "fmi2SetReal") ||
        fmi_failed(L, L->do_step(L->component, t, h, 1), "fmi2DoStep"))
        return LOOP_FMI_ERROR;
    if (L->pid) c[0] += (r - pm) * h;
    L->has_last = 1;
    L->last_p = m[0];
    L->last_v = m[1];
    L->last_h = h;
    return LOOP_OK;
}

/* The force's time derivative at the current point, u set: from the measured signals' output
 * derivatives (zero where the force is clipped). dp: the position's. */
static int force_rate(Loop *L, double r, double p, int sat, double *du, double *dp) {
    fmi2ValueReference vrs[2] = {L->position_vr, L->velocity_vr};
    int orders[2] = {1, 1};
    double d[2];
    if (fmi_failed(L, L->get_output_derivatives(L->component, vrs, 2, orders, d),
                   "fmi2GetRealOutputDerivatives"))
        return 1;
    *dp = d[0];
    *du = sat ? 0.0 : -L->kp * d[0] - L->kd * d[1] + (L->pid ? L->ki * (r - p) : 0.0);
    return 0;
}

/* The interpolated coupling's step (predictor-corrector, see the head of this file). *state:
 * the FMU state the step rolls back to, allocated by the first step, freed by the caller. */
static int cs_interpolated(Loop *L, double r, double t, double h, double *c, fmi2FMUstate *state) {
    fmi2ValueReference vrs[2] = {L->position_vr, L->velocity_vr};
    fmi2ValueReference a[3] = {L->actuator_vr, L->actuator_vr, L->actuator_vr};
    int orders[3] = {1, 2, 3}, sat0, sat1;
    double m0[2], m1[2], u0, u1, d0, d1, dp0, dp1, integral = L->pid ? c[0] : 0.0, poly[3];
    if (fmi_failed(L, L->get_real(L->component, vrs, 2, m0), "fmi2GetReal")) return LOOP_FMI_ERROR;
    u0 = force(L, r, m0[0], m0[1], integral, &sat0);
    if (fabs(u0) > L->peak) L->peak = fabs(u0);
    if (sat0) L->saturated += h;
    if (fmi_failed(L, L->set_real(L->component, &L->actuator_vr, 1, &u0), "fmi2SetReal") ||
        force_rate(L, r, m0[0], sat0, &d0, &dp0) ||
        fmi_failed(L, L->get_state(L->component, state), "fmi2GetFMUstate") ||
        fmi_failed(L, L->set_input_derivatives(L->component, a, 1, orders, &d0),
                   "fmi2SetRealInputDerivatives") ||
        fmi_failed(L, L->do_step(L->component, t, h, 0), "fmi2DoStep") ||
        fmi_failed(L, L->get_real(L->component, vrs, 2, m1), "fmi2GetReal"))
        return LOOP_FMI_ERROR;
    /* the predictor's end: the law there (the integral by the trapezoid rule) */
    u1 = force(L, r, m1[0], m1[1], integral + h * (r - 0.5 * (m0[0] + m1[0])), &sat1);
    if (fmi_failed(L, L->set_real(L->component, &L->actuator_vr, 1, &u1), "fmi2SetReal") ||
        force_rate(L, r, m1[0], sat1, &d1, &dp1))
        return LOOP_FMI_ERROR;
    if (sat0 && sat1 && u0 == u1) { /* clipped throughout: held at the limit, as predicted */
        if (L->pid) c[0] += (r - 0.5 * (m0[0] + m1[0])) * h;
        return LOOP_OK;
    }
    if (sat0 || sat1) { /* into or out of the limit: the line between the two ends */
        poly[0] = (u1 - u0) / h;
        poly[1] = poly[2] = 0.0;
    } else { /* the cubic through (u0, d0) and (u1, d1), as derivatives at the start */
        double slope = (u1 - u0) / h;
        poly[0] = d0;
        poly[1] = 2.0 * (3.0 * slope - 2.0 * d0 - d1) / h;
        poly[2] = 6.0 * (d0 + d1 - 2.0 * slope) / (h * h);
    }
    if (fmi_failed(L, L->set_state(L->component, *state), "fmi2SetFMUstate") ||
        fmi_failed(L, L->set_real(L->component, &L->actuator_vr, 1, &u0), "fmi2SetReal") ||
        fmi_failed(L, L->set_input_derivatives(L->component, a, 3, orders, poly),
                   "fmi2SetRealInputDerivatives") ||
        fmi_failed(L, L->do_step(L->component, t, h, 1), "fmi2DoStep"))
        return LOOP_FMI_ERROR;
    /* the integral of r - p over the step by the Hermite (corrected trapezoid) rule */
    if (L->pid) c[0] += r * h - 0.5 * h * (m0[0] + m1[0]) - h * h * (dp0 - dp1) / 12.0;
    return LOOP_OK;
}

/* Co-Simulation: from L->time through each of points[0..n), in communication steps of at most
 * `step`, coupled as L->coupling says; levels[k] is the reference up to points[k]. c: the
 * controller's states, in and out. record (or NULL): c at each point. */
int cosim_cs_run(Loop *L, int npoints, const double *points, const double *levels, double step,
                 double *c, double *record, int *done) {
    int nc = controller_states(L), status = LOOP_OK;
    fmi2FMUstate state = NULL;
    for (int kpt = *done; kpt < npoints && status == LOOP_OK; kpt++) {
        double r = levels[kpt], t_end = points[kpt];
        while (t_end - L->time > 1e-12 * fmax(1.0, t_end)) {
            double t = L->time, h = fmin(step, t_end - t);
            if (t_end - (t + h) < 1e-9 * step) h = t_end - t; /* no sliver of a last step */
            if (L->coupling == COUPLING_INTERPOLATED) status = cs_interpolated(L, r, t, h, c, &state);
            else if (L->coupling == COUPLING_EXTRAPOLATED) status = cs_extrapolated(L, r, t, h, c);
            else status = cs_held(L, r, t, h, c);
            if (status != LOOP_OK) break;
            L->steps++;
            L->time = t + h;
        }
        if (status != LOOP_OK) break;
        L->time = t_end;
        if (record && nc) memcpy(record + (size_t)kpt * nc, c, (size_t)nc * sizeof(double));
        *done = kpt + 1;
    }
    if (state != NULL) {
        fmi2Status freed = L->free_state(L->component, &state);
        if (status == LOOP_OK && fmi_failed(L, freed, "fmi2FreeFMUstate")) status = LOOP_FMI_ERROR;
    }
    return status;
}

/* One evaluation of the right-hand side (the native path's check against cosim's Python one). */
int cosim_rhs(Loop *L, double r, double t, const double *x, double *dx, double *u) {
    int sat;
    return rhs(L, r, t, x, dx, u, &sat) ? LOOP_FMI_ERROR : LOOP_OK;
}

/* A plain plant's values of vrs[0..nvr) at (L->time, x) with the input at r, in one call: the
 * reading at T and at each point of the settle window. */
int cosim_read(Loop *L, double r, const double *x, const unsigned int *vrs, int nvr,
               double *values) {
    if (fmi_failed(L, L->set_time(L->component, L->time), "fmi2SetTime") ||
        fmi_failed(L, L->set_states(L->component, x, (size_t)L->nx), "fmi2SetContinuousStates") ||
        fmi_failed(L, L->set_real(L->component, &L->actuator_vr, 1, &r), "fmi2SetReal") ||
        fmi_failed(L, L->get_real(L->component, vrs, (size_t)nvr, values), "fmi2GetReal"))
        return LOOP_FMI_ERROR;
    return LOOP_OK;
}
