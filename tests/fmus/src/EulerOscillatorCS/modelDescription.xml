<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="EulerOscillatorCS" guid="{e0e0e0e0-1e57-4c0d-9a1e-0000000000017}"
  description="Three-mass oscillator for tests: Co-Simulation by fixed-step forward Euler at 1 ms in whole steps"
  generationTool="cosim (hand-written C, tests/fmus/src)" variableNamingConvention="structured"
  numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="EulerOscillatorCS" needsExecutionTool="false" canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false" maxOutputDerivativeOrder="0" canRunAsynchronuously="false" canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="true" canSerializeFMUstate="true" providesDirectionalDerivative="true">
      <SourceFiles>
        <File name="EulerOscillatorCS.c"/>
      </SourceFiles>
  </CoSimulation>
  <UnitDefinitions>
    <Unit name="1"><BaseUnit/></Unit>
    <Unit name="J"><BaseUnit kg="1" m="2" s="-2"/></Unit>
    <Unit name="N.s/m"><BaseUnit kg="1" s="-1"/></Unit>
    <Unit name="N/m"><BaseUnit kg="1" s="-2"/></Unit>
    <Unit name="kg"><BaseUnit kg="1"/></Unit>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>
    <Unit name="m/s2"><BaseUnit m="1" s="-2"/></Unit>
  </UnitDefinitions>
  <DefaultExperiment startTime="0" stopTime="12" tolerance="1e-8" stepSize="0.001"/>
  <ModelVariables>
    <!-- 1 --><ScalarVariable name="m1" valueReference="0" causality="parameter" variability="fixed"
      description="mass 1 (actuated)">
      <Real min="0" unit="kg" start="1.0"/>
    </ScalarVariable>
    <!-- 2 --><ScalarVariable name="m2" valueReference="1" causality="parameter" variability="fixed"
      description="mass 2">
      <Real min="0" unit="kg" start="1.0"/>
    </ScalarVariable>
    <!-- 3 --><ScalarVariable name="m3" valueReference="2" causality="parameter" variability="fixed"
      description="mass 3 (output)">
      <Real min="0" unit="kg" start="1.0"/>
    </ScalarVariable>
    <!-- 4 --><ScalarVariable name="k" valueReference="3" causality="parameter" variability="fixed"
      description="stiffness of the springs 1-2 and 2-3">
      <Real min="0" unit="N/m" start="1.0"/>
    </ScalarVariable>
    <!-- 5 --><ScalarVariable name="kp" valueReference="4" causality="parameter" variability="tunable"
      description="proportional gain of the PD controller on mass 1">
      <Real min="0" unit="N/m" start="5.0"/>
    </ScalarVariable>
    <!-- 6 --><ScalarVariable name="kd" valueReference="5" causality="parameter" variability="tunable"
      description="derivative gain of the PD controller on mass 1">
      <Real min="0" unit="N.s/m" start="0.1"/>
    </ScalarVariable>
    <!-- 7 --><ScalarVariable name="r" valueReference="6" causality="input" variability="continuous"
      description="reference position of mass 1">
      <Real unit="m" start="0.0"/>
    </ScalarVariable>
    <!-- 8 --><ScalarVariable name="x1" valueReference="7" causality="local" variability="continuous" initial="exact"
      description="position of mass 1">
      <Real unit="m" start="0.0"/>
    </ScalarVariable>
    <!-- 9 --><ScalarVariable name="x2" valueReference="8" causality="local" variability="continuous" initial="exact"
      description="position of mass 2">
      <Real unit="m" start="0.0"/>
    </ScalarVariable>
    <!-- 10 --><ScalarVariable name="x3" valueReference="9" causality="local" variability="continuous" initial="exact"
      description="position of mass 3">
      <Real unit="m" start="0.0"/>
    </ScalarVariable>
    <!-- 11 --><ScalarVariable name="v1" valueReference="10" causality="local" variability="continuous" initial="exact"
      description="velocity of mass 1">
      <Real unit="m/s" start="0.0"/>
    </ScalarVariable>
    <!-- 12 --><ScalarVariable name="v2" valueReference="11" causality="local" variability="continuous" initial="exact"
      description="velocity of mass 2">
      <Real unit="m/s" start="0.0"/>
    </ScalarVariable>
    <!-- 13 --><ScalarVariable name="v3" valueReference="12" causality="local" variability="continuous" initial="exact"
      description="velocity of mass 3">
      <Real unit="m/s" start="0.0"/>
    </ScalarVariable>
    <!-- 14 --><ScalarVariable name="der(x1)" valueReference="13" causality="local" variability="continuous" initial="calculated"
      description="der(x1) = v1">
      <Real unit="m/s" derivative="8"/>
    </ScalarVariable>
    <!-- 15 --><ScalarVariable name="der(x2)" valueReference="14" causality="local" variability="continuous" initial="calculated"
      description="der(x2) = v2">
      <Real unit="m/s" derivative="9"/>
    </ScalarVariable>
    <!-- 16 --><ScalarVariable name="der(x3)" valueReference="15" causality="local" variability="continuous" initial="calculated"
      description="der(x3) = v3">
      <Real unit="m/s" derivative="10"/>
    </ScalarVariable>
    <!-- 17 --><ScalarVariable name="der(v1)" valueReference="16" causality="local" variability="continuous" initial="calculated"
      description="acceleration of mass 1">
      <Real unit="m/s2" derivative="11"/>
    </ScalarVariable>
    <!-- 18 --><ScalarVariable name="der(v2)" valueReference="17" causality="local" variability="continuous" initial="calculated"
      description="acceleration of mass 2">
      <Real unit="m/s2" derivative="12"/>
    </ScalarVariable>
    <!-- 19 --><ScalarVariable name="der(v3)" valueReference="18" causality="local" variability="continuous" initial="calculated"
      description="acceleration of mass 3">
      <Real unit="m/s2" derivative="13"/>
    </ScalarVariable>
    <!-- 20 --><ScalarVariable name="y" valueReference="19" causality="output" variability="continuous" initial="calculated"
      description="output y = x3 (Eq. 10)">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- 21 --><ScalarVariable name="F" valueReference="20" causality="output" variability="continuous" initial="calculated"
      description="performance index F = 0.5*sqrt(v3^2 + (x3 - r)^2) (Eq. 38; mixes m and m/s in SI numbers)">
      <Real unit="1"/>
    </ScalarVariable>
    <!-- 22 --><ScalarVariable name="E" valueReference="21" causality="output" variability="continuous" initial="calculated"
      description="residual (Lyapunov) energy about the equilibrium of the current r (Eq. 33)">
      <Real unit="J"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="20" dependencies="10"/>
      <Unknown index="21" dependencies="7 10 13"/>
      <Unknown index="22" dependencies="7 8 9 10 11 12 13"/>
    </Outputs>
    <Derivatives>
      <Unknown index="14" dependencies="11"/>
      <Unknown index="15" dependencies="12"/>
      <Unknown index="16" dependencies="13"/>
      <Unknown index="17" dependencies="7 8 9 11"/>
      <Unknown index="18" dependencies="8 9 10"/>
      <Unknown index="19" dependencies="9 10"/>
    </Derivatives>
    <InitialUnknowns>
      <Unknown index="14"/>
      <Unknown index="15"/>
      <Unknown index="16"/>
      <Unknown index="17"/>
      <Unknown index="18"/>
      <Unknown index="19"/>
      <Unknown index="20"/>
      <Unknown index="21"/>
      <Unknown index="22"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
