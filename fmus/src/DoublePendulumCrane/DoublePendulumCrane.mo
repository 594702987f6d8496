// DoublePendulumCrane.mo -- the double-rigid-body pendulum gantry crane of
// Kumar & Singh (2010), Sect. 6.2 (after Tanaka & Kouno 1998), Table 2,
// with a PD position loop on the trolley.
// Names, defaults and outputs as the README documents them
// ("Bundled plant FMUs", fmus/DoublePendulumCrane.fmu).
//
// The equations of motion are the NONLINEAR (large-angle) Euler-Lagrange
// equations of this Lagrangian, generalised coordinates
// q = (x, theta1, theta2):
//
//   T = 1/2 m v^2 + 1/2 m1 |d/dt (x + l1 sin th1, -l1 cos th1)|^2 + 1/2 I1 w1^2
//     + 1/2 m2 |d/dt (x + L sin th1 + l2 sin th2, -L cos th1 - l2 cos th2)|^2 + 1/2 I2 w2^2
//     = 1/2 c11 v^2 + 1/2 c22 w1^2 + 1/2 c33 w2^2
//       + c12 cos(th1) v w1 + c13 cos(th2) v w2 + c23 cos(th1 - th2) w1 w2
//   V = -m1 g l1 cos th1 - m2 g (L cos th1 + l2 cos th2)
//   generalised forces: u - a v on x, none on th1, th2,
//
// with the constants c11 ... c34 of Eqs. (39)-(41).  Carrying out
// d/dt dT/dqd - dT/dq + dV/dq = Q gives, in matrix form  M(q) qdd + h(q, qd) = Q,
//
//   M = [ c11           c12 cos th1         c13 cos th2        ]
//       [ c12 cos th1   c22                 c23 cos(th1 - th2) ]
//       [ c13 cos th2   c23 cos(th1 - th2)  c33                ]
//   h = [ -c12 sin(th1) w1^2 - c13 sin(th2) w2^2 ]
//       [  c23 sin(th1 - th2) w2^2 + c24 sin th1  ]
//       [ -c23 sin(th1 - th2) w1^2 + c34 sin th2  ]
//
// Setting cos -> 1, sin(th) -> th and dropping the quadratic rate terms
// gives exactly Eqs. (39)-(41).
//
// Two classes live in this file:
//
//   DoublePendulumCrane      the plant as the FMU exposes it: `input Real r`
//                            (trolley reference), states x theta1 theta2 v w1 w2,
//                            outputs y, F, E.
//
//   DoublePendulumCraneStep  the same plant with the reference bound to a
//                            parameter:  extends DoublePendulumCrane(r = r_final).
//                            From the default start values (rest at the origin)
//                            this is the response to a trolley-reference step
//                            0 -> r_final at t = 0.  It exists because rumoca
//                            0.10.2 cannot drive a time-varying input
//                            (Model.simulate(inputs=...) raises "not yet
//                            available"), so tests simulate this class, e.g.
//                              m = rumoca.Session().load(path, model="DoublePendulumCraneStep")
//                              m.simulate(t=(0, 10), dt=0.05, params={"ratio": 2, "r_final": 1})
//                            rumoca's default solver settings (BDF, behaving like
//                            atol = 1e-6) leave global errors of ~1e-3 here; pass
//                            config=rumoca.SimConfig(solver="rk-like", rtol=1e-10,
//                            atol=1e-10) for ~1e-8 (tests/test_modelica.py).
//                            (l1 and L are recomputed from an overridden ratio).
//
// All quantities SI.
model DoublePendulumCrane "Double-pendulum gantry crane, nonlinear, PD on the trolley (Sect. 6.2, Eqs. 39-46)"
  parameter Real m = 8 "trolley mass";
  parameter Real m1 = 0.5 "mass of link 1 (hook/cable)";
  parameter Real m2 = 6 "payload mass";
  parameter Real l2 = 0.3 "payload pivot to payload centre of mass";
  parameter Real ratio = 5 "length ratio l1/l2 (the uncertain parameter)";
  parameter Real l1 = ratio*l2 "trolley pivot to centre of mass of link 1 (calculated)";
  parameter Real l1c = 0.1 "centre of mass of link 1 to the payload pivot";
  parameter Real L = l1 + l1c "trolley pivot to payload pivot (calculated)";
  parameter Real I1 = 0.0008 "inertia of link 1 about its centre of mass";
  parameter Real I2 = 0.06 "inertia of the payload about its centre of mass";
  parameter Real a = 1.0 "viscous friction coefficient of the trolley";
  parameter Real g = 9.81 "gravitational acceleration";
  parameter Real kp = 10 "PD proportional gain";
  parameter Real kd = 1 "PD derivative gain";

protected
  // constants of Eqs. (39)-(41); c21 = c12, c31 = c13, c32 = c23 (symmetric M)
  parameter Real c11 = m + m1 + m2;
  parameter Real c12 = m1*l1 + m2*L;
  parameter Real c13 = m2*l2;
  parameter Real c22 = m1*l1^2 + m2*L^2 + I1;
  parameter Real c23 = m2*l2*L;
  parameter Real c24 = m1*g*l1 + m2*g*L;
  parameter Real c33 = m2*l2^2 + I2;
  parameter Real c34 = m2*g*l2;
public

  input Real r "trolley reference position";

  Real x(start = 0, fixed = true) "trolley position";
  Real theta1(start = 0, fixed = true) "angle of link 1 from the vertical";
  Real theta2(start = 0, fixed = true) "angle of the payload from the vertical";
  Real v(start = 0, fixed = true) "trolley velocity";
  Real w1(start = 0, fixed = true) "angular rate of link 1";
  Real w2(start = 0, fixed = true) "angular rate of the payload";
  Real u "trolley drive force";
  Real PE "payload potential energy, Eq. (43)";
  Real KE "payload kinetic energy relative to the trolley, Eq. (44)";

  output Real y "payload displacement relative to the trolley, Eq. (42)";
  output Real F "payload energy F = KE + PE, Eqs. (43)-(46)";
  output Real E "closed-loop energy about the equilibrium of r";
equation
  // kinematics: each coordinate's derivative is its rate
  der(x) = v;
  der(theta1) = w1;
  der(theta2) = w2;
  // PD position loop on the trolley
  u = kp*(r - x) - kd*v;
  // Euler-Lagrange equation for x; small-angle form is Eq. (39)
  c11*der(v) + c12*cos(theta1)*der(w1) + c13*cos(theta2)*der(w2)
    - c12*sin(theta1)*w1^2 - c13*sin(theta2)*w2^2 + a*v = u;
  // Euler-Lagrange equation for theta1; small-angle form is Eq. (40)
  c12*cos(theta1)*der(v) + c22*der(w1) + c23*cos(theta1 - theta2)*der(w2)
    + c23*sin(theta1 - theta2)*w2^2 + c24*sin(theta1) = 0;
  // Euler-Lagrange equation for theta2; small-angle form is Eq. (41)
  c13*cos(theta2)*der(v) + c23*cos(theta1 - theta2)*der(w1) + c33*der(w2)
    - c23*sin(theta1 - theta2)*w1^2 + c34*sin(theta2) = 0;
  // outputs
  y = L*theta1 + l2*theta2;                                         // Eq. (42)
  PE = m2*g*(L*(1 - cos(theta1)) + l2*(1 - cos(theta2)));           // Eq. (43)
  // Eq. (44) with the time derivatives of Eqs. (45)-(46):
  //   xcm2' = L cos th1 w1 + l2 cos th2 w2,  ycm2' = L sin th1 w1 + l2 sin th2 w2
  KE = 0.5*(m2*((L*cos(theta1)*w1 + l2*cos(theta2)*w2)^2
              + (L*sin(theta1)*w1 + l2*sin(theta2)*w2)^2) + I2*w2^2);
  F = KE + PE;
  // E = T + (V - V(th1 = th2 = 0)) + 1/2 kp (x - r)^2, T and V as in the header
  E = 0.5*c11*v^2 + 0.5*c22*w1^2 + 0.5*c33*w2^2
    + c12*cos(theta1)*v*w1 + c13*cos(theta2)*v*w2 + c23*cos(theta1 - theta2)*w1*w2
    + m1*g*l1*(1 - cos(theta1)) + m2*g*(L*(1 - cos(theta1)) + l2*(1 - cos(theta2)))
    + 0.5*kp*(x - r)^2;
end DoublePendulumCrane;

model DoublePendulumCraneStep "DoublePendulumCrane with the reference held at the parameter r_final (a step 0 -> r_final at t = 0 from rest)"
  parameter Real r_final = 1 "trolley reference for t >= 0";
  extends DoublePendulumCrane(r = r_final);
end DoublePendulumCraneStep;
