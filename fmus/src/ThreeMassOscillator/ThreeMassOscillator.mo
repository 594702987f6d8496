// ThreeMassOscillator.mo -- the three-mass floating oscillator of
// Kumar & Singh (2010), Sect. 6.1: plant Eq. (8) with springs of stiffness k,
// closed by the collocated PD law of Eq. (35) on mass 1.
// Names, defaults and outputs as the README documents them
// ("Bundled plant FMUs", fmus/ThreeMassOscillator.fmu).
//
// Two classes live in this file:
//
//   ThreeMassOscillator      the plant as the FMU exposes it: `input Real r`
//                            (reference position of mass 1), states
//                            x1 x2 x3 v1 v2 v3, outputs y, F, E.
//
//   ThreeMassOscillatorStep  the same plant with the reference bound to a
//                            parameter:  extends ThreeMassOscillator(r = r_final).
//                            With the default start values (rest at the origin)
//                            this is the response to a reference step
//                            0 -> r_final at t = 0.  It exists because rumoca
//                            0.10.2 cannot drive a time-varying input
//                            (Model.simulate(inputs=...) raises "not yet
//                            available"), so tests simulate this class, e.g.
//                              m = rumoca.Session().load(path, model="ThreeMassOscillatorStep")
//                              m.simulate(t=(0, 20), dt=0.05, params={"k": 1.4, "r_final": 1})
//                            rumoca's default solver settings (BDF, behaving like
//                            atol = 1e-6) leave global errors of ~1e-3 here; pass
//                            config=rumoca.SimConfig(solver="rk-like", rtol=1e-10,
//                            atol=1e-10) for ~1e-8 (tests/test_modelica.py).
//
// All quantities SI.
model ThreeMassOscillator "Three unit masses, two springs k, collocated PD on mass 1 (Eqs. 8, 35, 37)"
  parameter Real m1 = 1 "mass 1 (actuated)";
  parameter Real m2 = 1 "mass 2";
  parameter Real m3 = 1 "mass 3 (output mass)";
  parameter Real k = 1 "spring stiffness between 1-2 and between 2-3";
  parameter Real kp = 5 "PD proportional gain";
  parameter Real kd = 0.1 "PD derivative gain";

  input Real r "reference position of mass 1";

  Real x1(start = 0, fixed = true) "position of mass 1";
  Real x2(start = 0, fixed = true) "position of mass 2";
  Real x3(start = 0, fixed = true) "position of mass 3";
  Real v1(start = 0, fixed = true) "velocity of mass 1";
  Real v2(start = 0, fixed = true) "velocity of mass 2";
  Real v3(start = 0, fixed = true) "velocity of mass 3";
  Real u "actuator force on mass 1";

  output Real y "payload position x3 (Eq. 10)";
  output Real F "performance index of mass 3 about the current reference (Eq. 38)";
  output Real E "closed-loop Lyapunov energy about the equilibrium of r (Eq. 33)";
equation
  // kinematics: each position's derivative is its velocity
  der(x1) = v1;
  der(x2) = v2;
  der(x3) = v3;
  // collocated PD on mass 1, Eq. (35) with D = [1 0 0]^T, x_r = r*[1 1 1]^T
  u = kp*(r - x1) - kd*v1;
  // Eq. (8): M xdd + K x = D u, with M = diag(m1, m2, m3) and
  // K = k*[1 -1 0; -1 2 -1; 0 -1 1]; one row per mass
  m1*der(v1) = u - k*(x1 - x2);
  m2*der(v2) = k*(x1 - x2) - k*(x2 - x3);
  m3*der(v3) = k*(x2 - x3);
  // outputs
  y = x3;                                   // Eq. (10): z = [0 0 1] x
  F = 0.5*sqrt(v3^2 + (x3 - r)^2);          // Eq. (38) with x_3r = r
  // Eq. (33): 1/2 (xd' M xd + (x - x_r)' K (x - x_r) + kp (x - x_r)' D D' (x - x_r));
  // K x_r = 0, so the spring term only sees the spring elongations
  E = 0.5*(m1*v1^2 + m2*v2^2 + m3*v3^2)
    + 0.5*k*((x1 - x2)^2 + (x2 - x3)^2)
    + 0.5*kp*(x1 - r)^2;
end ThreeMassOscillator;

model ThreeMassOscillatorStep "ThreeMassOscillator with the reference held at the parameter r_final (a step 0 -> r_final at t = 0 from rest)"
  parameter Real r_final = 1 "reference position for t >= 0";
  extends ThreeMassOscillator(r = r_final);
end ThreeMassOscillatorStep;
