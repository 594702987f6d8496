<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="DoublePendulumCranePlant" guid="{9d4f6a83-2e5b-4a8c-b3f1-8a2e1c6d9b04}"
  description="Double-pendulum gantry crane without controller, nonlinear, drive force on the trolley (Kumar &amp; Singh 2010, Sect. 6.2)"
  generationTool="cosim (hand-written C, fmus/src)" variableNamingConvention="structured"
  numberOfEventIndicators="0">
  <ModelExchange modelIdentifier="DoublePendulumCranePlant" needsExecutionTool="false" completedIntegratorStepNotNeeded="true" canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="true" canSerializeFMUstate="true" providesDirectionalDerivative="true">
      <SourceFiles>
        <File name="DoublePendulumCranePlant.c"/>
        <File name="fmi2common.c"/>
      </SourceFiles>
  </ModelExchange>
  <CoSimulation modelIdentifier="DoublePendulumCranePlant" needsExecutionTool="false" canHandleVariableCommunicationStepSize="true" canInterpolateInputs="true" maxOutputDerivativeOrder="1" canRunAsynchronuously="false" canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="true" canSerializeFMUstate="true" providesDirectionalDerivative="true">
      <SourceFiles>
        <File name="DoublePendulumCranePlant.c"/>
        <File name="fmi2common.c"/>
      </SourceFiles>
  </CoSimulation>
  <UnitDefinitions>
    <Unit name="1"><BaseUnit/></Unit>
    <Unit name="J"><BaseUnit kg="1" m="2" s="-2"/></Unit>
    <Unit name="N"><BaseUnit kg="1" m="1" s="-2"/></Unit>
    <Unit name="N.s/m"><BaseUnit kg="1" s="-1"/></Unit>
    <Unit name="kg"><BaseUnit kg="1"/></Unit>
    <Unit name="kg.m2"><BaseUnit kg="1" m="2"/></Unit>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>
    <Unit name="m/s2"><BaseUnit m="1" s="-2"/></Unit>
    <Unit name="rad"><BaseUnit rad="1"/></Unit>
    <Unit name="rad/s"><BaseUnit rad="1" s="-1"/></Unit>
    <Unit name="rad/s2"><BaseUnit rad="1" s="-2"/></Unit>
  </UnitDefinitions>
  <DefaultExperiment startTime="0" stopTime="6" tolerance="1e-8"/>
  <ModelVariables>
    <!-- 1 --><ScalarVariable name="m" valueReference="0" causality="parameter" variability="fixed"
      description="trolley mass">
      <Real min="0" unit="kg" start="8.0"/>
    </ScalarVariable>
    <!-- 2 --><ScalarVariable name="m1" valueReference="1" causality="parameter" variability="fixed"
      description="mass of link 1">
      <Real min="0" unit="kg" start="0.5"/>
    </ScalarVariable>
    <!-- 3 --><ScalarVariable name="m2" valueReference="2" causality="parameter" variability="fixed"
      description="payload mass">
      <Real min="0" unit="kg" start="6.0"/>
    </ScalarVariable>
    <!-- 4 --><ScalarVariable name="l2" valueReference="3" causality="parameter" variability="fixed"
      description="distance from the payload pivot to the payload centre of mass">
      <Real min="0" unit="m" start="0.3"/>
    </ScalarVariable>
    <!-- 5 --><ScalarVariable name="ratio" valueReference="4" causality="parameter" variability="fixed"
      description="length ratio l1/l2">
      <Real min="0" unit="1" start="5.0"/>
    </ScalarVariable>
    <!-- 6 --><ScalarVariable name="l1c" valueReference="5" causality="parameter" variability="fixed"
      description="distance from the centre of mass of link 1 to the payload pivot">
      <Real min="0" unit="m" start="0.1"/>
    </ScalarVariable>
    <!-- 7 --><ScalarVariable name="I1" valueReference="6" causality="parameter" variability="fixed"
      description="moment of inertia of link 1 about its centre of mass">
      <Real min="0" unit="kg.m2" start="0.0008"/>
    </ScalarVariable>
    <!-- 8 --><ScalarVariable name="I2" valueReference="7" causality="parameter" variability="fixed"
      description="moment of inertia of the payload about its centre of mass">
      <Real min="0" unit="kg.m2" start="0.06"/>
    </ScalarVariable>
    <!-- 9 --><ScalarVariable name="a" valueReference="8" causality="parameter" variability="fixed"
      description="viscous friction coefficient of the trolley">
      <Real min="0" unit="N.s/m" start="1.0"/>
    </ScalarVariable>
    <!-- 10 --><ScalarVariable name="g" valueReference="9" causality="parameter" variability="fixed"
      description="gravitational acceleration">
      <Real min="0" unit="m/s2" start="9.81"/>
    </ScalarVariable>
    <!-- 11 --><ScalarVariable name="l1" valueReference="10" causality="calculatedParameter" variability="fixed" initial="calculated"
      description="distance from the trolley pivot to the centre of mass of link 1, l1 = ratio*l2">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- 12 --><ScalarVariable name="force" valueReference="11" causality="input" variability="continuous"
      description="drive force on the trolley">
      <Real unit="N" start="0.0"/>
    </ScalarVariable>
    <!-- 13 --><ScalarVariable name="x" valueReference="12" causality="local" variability="continuous" initial="exact"
      description="trolley position">
      <Real unit="m" start="0.0"/>
    </ScalarVariable>
    <!-- 14 --><ScalarVariable name="theta1" valueReference="13" causality="local" variability="continuous" initial="exact"
      description="angle of link 1 from the vertical">
      <Real unit="rad" start="0.0"/>
    </ScalarVariable>
    <!-- 15 --><ScalarVariable name="theta2" valueReference="14" causality="local" variability="continuous" initial="exact"
      description="angle of the payload from the vertical">
      <Real unit="rad" start="0.0"/>
    </ScalarVariable>
    <!-- 16 --><ScalarVariable name="v" valueReference="15" causality="local" variability="continuous" initial="exact"
      description="trolley velocity">
      <Real unit="m/s" start="0.0"/>
    </ScalarVariable>
    <!-- 17 --><ScalarVariable name="w1" valueReference="16" causality="local" variability="continuous" initial="exact"
      description="angular rate of link 1">
      <Real unit="rad/s" start="0.0"/>
    </ScalarVariable>
    <!-- 18 --><ScalarVariable name="w2" valueReference="17" causality="local" variability="continuous" initial="exact"
      description="angular rate of the payload">
      <Real unit="rad/s" start="0.0"/>
    </ScalarVariable>
    <!-- 19 --><ScalarVariable name="der(x)" valueReference="18" causality="local" variability="continuous" initial="calculated"
      description="der(x) = v">
      <Real unit="m/s" derivative="13"/>
    </ScalarVariable>
    <!-- 20 --><ScalarVariable name="der(theta1)" valueReference="19" causality="local" variability="continuous" initial="calculated"
      description="der(theta1) = w1">
      <Real unit="rad/s" derivative="14"/>
    </ScalarVariable>
    <!-- 21 --><ScalarVariable name="der(theta2)" valueReference="20" causality="local" variability="continuous" initial="calculated"
      description="der(theta2) = w2">
      <Real unit="rad/s" derivative="15"/>
    </ScalarVariable>
    <!-- 22 --><ScalarVariable name="der(v)" valueReference="21" causality="local" variability="continuous" initial="calculated"
      description="trolley acceleration">
      <Real unit="m/s2" derivative="16"/>
    </ScalarVariable>
    <!-- 23 --><ScalarVariable name="der(w1)" valueReference="22" causality="local" variability="continuous" initial="calculated"
      description="angular acceleration of link 1">
      <Real unit="rad/s2" derivative="17"/>
    </ScalarVariable>
    <!-- 24 --><ScalarVariable name="der(w2)" valueReference="23" causality="local" variability="continuous" initial="calculated"
      description="angular acceleration of the payload">
      <Real unit="rad/s2" derivative="18"/>
    </ScalarVariable>
    <!-- 25 --><ScalarVariable name="y" valueReference="24" causality="output" variability="continuous" initial="calculated"
      description="payload displacement y = (l1 + l1c)*theta1 + l2*theta2 (Eq. 42)">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- 26 --><ScalarVariable name="F" valueReference="25" causality="output" variability="continuous" initial="calculated"
      description="payload energy relative to the trolley, F = KE + PE (Eqs. 43-46)">
      <Real unit="J"/>
    </ScalarVariable>
    <!-- 27 --><ScalarVariable name="drive_pos" valueReference="26" causality="output" variability="continuous" initial="calculated"
      description="measured trolley position (x)">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- 28 --><ScalarVariable name="drive_vel" valueReference="27" causality="output" variability="continuous" initial="calculated"
      description="measured trolley velocity (v)">
      <Real unit="m/s"/>
    </ScalarVariable>
    <!-- 29 --><ScalarVariable name="E" valueReference="28" causality="output" variability="continuous" initial="calculated"
      description="energy of the plant alone about the hanging rest: kinetic plus gravitational, T + V - V(theta1 = theta2 = 0)">
      <Real unit="J"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="25" dependencies="14 15"/>
      <Unknown index="26" dependencies="14 15 17 18"/>
      <Unknown index="27" dependencies="13"/>
      <Unknown index="28" dependencies="16"/>
      <Unknown index="29" dependencies="14 15 16 17 18"/>
    </Outputs>
    <Derivatives>
      <Unknown index="19" dependencies="16"/>
      <Unknown index="20" dependencies="17"/>
      <Unknown index="21" dependencies="18"/>
      <Unknown index="22" dependencies="12 14 15 16 17 18"/>
      <Unknown index="23" dependencies="12 14 15 16 17 18"/>
      <Unknown index="24" dependencies="12 14 15 16 17 18"/>
    </Derivatives>
    <InitialUnknowns>
      <Unknown index="11"/>
      <Unknown index="19"/>
      <Unknown index="20"/>
      <Unknown index="21"/>
      <Unknown index="22"/>
      <Unknown index="23"/>
      <Unknown index="24"/>
      <Unknown index="25"/>
      <Unknown index="26"/>
      <Unknown index="27"/>
      <Unknown index="28"/>
      <Unknown index="29"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
