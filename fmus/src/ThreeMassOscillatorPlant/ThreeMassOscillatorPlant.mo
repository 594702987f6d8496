// ThreeMassOscillatorPlant.mo -- the three-mass floating oscillator of
// Kumar & Singh (2010), Sect. 6.1, WITHOUT its controller: plant Eq. (8) with
// springs of stiffness k and the actuator force on mass 1 as the input.  The
// controller (the paper's collocated PD of Sect. 5) is closed by the importer;
// fmus/ThreeMassOscillator.fmu is the same plant with that PD compiled in.
//
// A second class, ThreeMassOscillatorPlantPush = extends ThreeMassOscillatorPlant(force = f_push), holds
// the force at a parameter: from rest, the response to a constant push on mass 1.
// It exists because rumoca 0.10.2 cannot drive a time-varying input, so tests
// simulate this class (tests/test_modelica.py).
//
// All quantities SI.
model ThreeMassOscillatorPlant "Three unit masses, two springs k, force input on mass 1 (Eq. 8)"
  parameter Real m1 = 1 "mass 1 (driven)";
  parameter Real m2 = 1 "mass 2";
  parameter Real m3 = 1 "mass 3 (output mass)";
  parameter Real k = 1 "spring stiffness between 1-2 and between 2-3";

  input Real force "actuator force on mass 1";

  Real x1(start = 0, fixed = true) "position of mass 1";
  Real x2(start = 0, fixed = true) "position of mass 2";
  Real x3(start = 0, fixed = true) "position of mass 3";
  Real v1(start = 0, fixed = true) "velocity of mass 1";
  Real v2(start = 0, fixed = true) "velocity of mass 2";
  Real v3(start = 0, fixed = true) "velocity of mass 3";

  output Real y "payload position x3 (Eq. 10)";
  output Real drive_pos "measured position of the driven mass (x1)";
  output Real drive_vel "measured velocity of the driven mass (v1)";
  output Real E "energy of the plant alone: kinetic plus spring";
equation
  der(x1) = v1;
  der(x2) = v2;
  der(x3) = v3;
  // Eq. (8): M xdd + K x = D force, M = diag(m1, m2, m3),
  // K = k*[1 -1 0; -1 2 -1; 0 -1 1], D = [1 0 0]^T
  m1*der(v1) = force - k*(x1 - x2);
  m2*der(v2) = k*(x1 - x2) - k*(x2 - x3);
  m3*der(v3) = k*(x2 - x3);
  y = x3;
  drive_pos = x1;
  drive_vel = v1;
  // 1/2 xd' M xd + 1/2 x' K x: Eq. (33) without the controller term kp (x - x_r)' D D' (x - x_r)
  E = 0.5*(m1*v1^2 + m2*v2^2 + m3*v3^2) + 0.5*k*((x1 - x2)^2 + (x2 - x3)^2);
end ThreeMassOscillatorPlant;

model ThreeMassOscillatorPlantPush "ThreeMassOscillatorPlant pushed by a constant force f_push from t = 0"
  parameter Real f_push = 1 "drive force held from t = 0";
  extends ThreeMassOscillatorPlant(force = f_push);
end ThreeMassOscillatorPlantPush;
