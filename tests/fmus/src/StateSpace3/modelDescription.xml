<?xml version="1.0" encoding="UTF-8"?>
<!-- A linear state-space model with FMI 3.0 arrays and structural parameters, for tests only
     (sources/StateSpace3.c). The start values are the bundled three-mass oscillator's closed
     loop (m1 = m2 = m3 = 1, k = 1, kp = 5, kd = 0.1): x = [x1 x2 x3 v1 v2 v3], u = [r],
     y = [x3 v3]; k scales its springs as the oscillator's k does. -->
<fmiModelDescription fmiVersion="3.0" modelName="StateSpace3"
  instantiationToken="{5d2c7a10-8f3e-4b61-a9d4-3c6e1f0b7a52}"
  description="der(x) = A x + B u, y = C x + D u, with the three-mass oscillator's matrices (test FMU)"
  generationTool="hand-written C (tests/fmus/src/StateSpace3)" variableNamingConvention="structured">
  <ModelExchange modelIdentifier="StateSpace3" needsCompletedIntegratorStep="false"
    canGetAndSetFMUState="false" canSerializeFMUState="false" providesDirectionalDerivatives="true"/>
  <CoSimulation modelIdentifier="StateSpace3" canHandleVariableCommunicationStepSize="true"
    canGetAndSetFMUState="false" canSerializeFMUState="false" providesDirectionalDerivatives="true"
    hasEventMode="false" canReturnEarlyAfterIntermediateUpdate="false"/>
  <DefaultExperiment startTime="0" stopTime="12" tolerance="1e-8"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous" description="simulation time"/>
    <UInt64 name="n" valueReference="1" causality="structuralParameter" variability="fixed" start="6" min="1" max="16" description="number of states"/>
    <UInt64 name="m" valueReference="2" causality="structuralParameter" variability="fixed" start="1" min="1" max="16" description="number of inputs"/>
    <UInt64 name="r" valueReference="3" causality="structuralParameter" variability="fixed" start="2" min="1" max="16" description="number of outputs"/>
    <Float64 name="A" valueReference="4" causality="parameter" variability="fixed" description="system matrix"
      start="0 0 0 1 0 0  0 0 0 0 1 0  0 0 0 0 0 1  -6 1 0 -0.1 0 0  1 -2 1 0 0 0  0 1 -1 0 0 0">
      <Dimension valueReference="1"/><Dimension valueReference="1"/>
    </Float64>
    <Float64 name="B" valueReference="5" causality="parameter" variability="fixed" description="input matrix"
      start="0 0 0 5 0 0">
      <Dimension valueReference="1"/><Dimension valueReference="2"/>
    </Float64>
    <Float64 name="C" valueReference="6" causality="parameter" variability="fixed" description="output matrix"
      start="0 0 1 0 0 0  0 0 0 0 0 1">
      <Dimension valueReference="3"/><Dimension valueReference="1"/>
    </Float64>
    <Float64 name="D" valueReference="7" causality="parameter" variability="fixed" description="feedthrough matrix"
      start="0 0">
      <Dimension valueReference="3"/><Dimension valueReference="2"/>
    </Float64>
    <Float64 name="x0" valueReference="8" causality="parameter" variability="fixed" description="initial state"
      start="0 0 0 0 0 0">
      <Dimension valueReference="1"/>
    </Float64>
    <Float64 name="u" valueReference="9" causality="input" variability="continuous" description="inputs" start="0">
      <Dimension valueReference="2"/>
    </Float64>
    <Float64 name="y" valueReference="10" causality="output" variability="continuous" description="outputs">
      <Dimension valueReference="3"/>
    </Float64>
    <Float64 name="x" valueReference="11" causality="local" variability="continuous" description="state">
      <Dimension valueReference="1"/>
    </Float64>
    <Float64 name="der(x)" valueReference="12" causality="local" variability="continuous" derivative="11" description="time derivative of the state">
      <Dimension valueReference="1"/>
    </Float64>
    <Float64 name="k" valueReference="13" causality="parameter" variability="fixed" start="1" min="0"
      description="spring stiffness of the 6-state oscillator (A + (k - 1) dA/dk); leave 1 for other n"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="10"/>
    <ContinuousStateDerivative valueReference="12"/>
    <InitialUnknown valueReference="10"/>
    <InitialUnknown valueReference="12"/>
  </ModelStructure>
</fmiModelDescription>
