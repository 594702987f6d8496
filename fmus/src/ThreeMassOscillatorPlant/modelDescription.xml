<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="ThreeMassOscillatorPlant" guid="{5c7a2e90-1d3b-4f6a-8e24-7b9c0d1e2f03}"
  description="Three-mass floating oscillator without controller, force input on mass 1 (Kumar &amp; Singh 2010, Sect. 6.1, Eq. 8)"
  generationTool="cosim (hand-written C, fmus/src)" variableNamingConvention="structured"
  numberOfEventIndicators="0">
  <ModelExchange modelIdentifier="ThreeMassOscillatorPlant" needsExecutionTool="false" completedIntegratorStepNotNeeded="true" canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="true" canSerializeFMUstate="true" providesDirectionalDerivative="true">
      <SourceFiles>
        <File name="ThreeMassOscillatorPlant.c"/>
        <File name="fmi2common.c"/>
      </SourceFiles>
  </ModelExchange>
  <CoSimulation modelIdentifier="ThreeMassOscillatorPlant" needsExecutionTool="false" canHandleVariableCommunicationStepSize="true" canInterpolateInputs="true" maxOutputDerivativeOrder="1" canRunAsynchronuously="false" canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="true" canSerializeFMUstate="true" providesDirectionalDerivative="true">
      <SourceFiles>
        <File name="ThreeMassOscillatorPlant.c"/>
        <File name="fmi2common.c"/>
      </SourceFiles>
  </CoSimulation>
  <UnitDefinitions>
    <Unit name="J"><BaseUnit kg="1" m="2" s="-2"/></Unit>
    <Unit name="N"><BaseUnit kg="1" m="1" s="-2"/></Unit>
    <Unit name="N/m"><BaseUnit kg="1" s="-2"/></Unit>
    <Unit name="kg"><BaseUnit kg="1"/></Unit>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>
    <Unit name="m/s2"><BaseUnit m="1" s="-2"/></Unit>
  </UnitDefinitions>
  <DefaultExperiment startTime="0" stopTime="12" tolerance="1e-8"/>
  <ModelVariables>
    <!-- 1 --><ScalarVariable name="m1" valueReference="0" causality="parameter" variability="fixed"
      description="mass 1 (driven)">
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
    <!-- 5 --><ScalarVariable name="force" valueReference="4" causality="input" variability="continuous"
      description="actuator force on mass 1">
      <Real unit="N" start="0.0"/>
    </ScalarVariable>
    <!-- 6 --><ScalarVariable name="x1" valueReference="5" causality="local" variability="continuous" initial="exact"
      description="position of mass 1">
      <Real unit="m" start="0.0"/>
    </ScalarVariable>
    <!-- 7 --><ScalarVariable name="x2" valueReference="6" causality="local" variability="continuous" initial="exact"
      description="position of mass 2">
      <Real unit="m" start="0.0"/>
    </ScalarVariable>
    <!-- 8 --><ScalarVariable name="x3" valueReference="7" causality="local" variability="continuous" initial="exact"
      description="position of mass 3">
      <Real unit="m" start="0.0"/>
    </ScalarVariable>
    <!-- 9 --><ScalarVariable name="v1" valueReference="8" causality="local" variability="continuous" initial="exact"
      description="velocity of mass 1">
      <Real unit="m/s" start="0.0"/>
    </ScalarVariable>
    <!-- 10 --><ScalarVariable name="v2" valueReference="9" causality="local" variability="continuous" initial="exact"
      description="velocity of mass 2">
      <Real unit="m/s" start="0.0"/>
    </ScalarVariable>
    <!-- 11 --><ScalarVariable name="v3" valueReference="10" causality="local" variability="continuous" initial="exact"
      description="velocity of mass 3">
      <Real unit="m/s" start="0.0"/>
    </ScalarVariable>
    <!-- 12 --><ScalarVariable name="der(x1)" valueReference="11" causality="local" variability="continuous" initial="calculated"
      description="der(x1) = v1">
      <Real unit="m/s" derivative="6"/>
    </ScalarVariable>
    <!-- 13 --><ScalarVariable name="der(x2)" valueReference="12" causality="local" variability="continuous" initial="calculated"
      description="der(x2) = v2">
      <Real unit="m/s" derivative="7"/>
    </ScalarVariable>
    <!-- 14 --><ScalarVariable name="der(x3)" valueReference="13" causality="local" variability="continuous" initial="calculated"
      description="der(x3) = v3">
      <Real unit="m/s" derivative="8"/>
    </ScalarVariable>
    <!-- 15 --><ScalarVariable name="der(v1)" valueReference="14" causality="local" variability="continuous" initial="calculated"
      description="acceleration of mass 1">
      <Real unit="m/s2" derivative="9"/>
    </ScalarVariable>
    <!-- 16 --><ScalarVariable name="der(v2)" valueReference="15" causality="local" variability="continuous" initial="calculated"
      description="acceleration of mass 2">
      <Real unit="m/s2" derivative="10"/>
    </ScalarVariable>
    <!-- 17 --><ScalarVariable name="der(v3)" valueReference="16" causality="local" variability="continuous" initial="calculated"
      description="acceleration of mass 3">
      <Real unit="m/s2" derivative="11"/>
    </ScalarVariable>
    <!-- 18 --><ScalarVariable name="y" valueReference="17" causality="output" variability="continuous" initial="calculated"
      description="output y = x3 (Eq. 10)">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- 19 --><ScalarVariable name="drive_pos" valueReference="18" causality="output" variability="continuous" initial="calculated"
      description="measured position of the driven mass 1 (x1)">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- 20 --><ScalarVariable name="drive_vel" valueReference="19" causality="output" variability="continuous" initial="calculated"
      description="measured velocity of the driven mass 1 (v1)">
      <Real unit="m/s"/>
    </ScalarVariable>
    <!-- 21 --><ScalarVariable name="E" valueReference="20" causality="output" variability="continuous" initial="calculated"
      description="energy of the plant alone: 0.5*(m1 v1^2 + m2 v2^2 + m3 v3^2) + 0.5*k*((x1-x2)^2 + (x2-x3)^2)">
      <Real unit="J"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="18" dependencies="8"/>
      <Unknown index="19" dependencies="6"/>
      <Unknown index="20" dependencies="9"/>
      <Unknown index="21" dependencies="6 7 8 9 10 11"/>
    </Outputs>
    <Derivatives>
      <Unknown index="12" dependencies="9"/>
      <Unknown index="13" dependencies="10"/>
      <Unknown index="14" dependencies="11"/>
      <Unknown index="15" dependencies="5 6 7"/>
      <Unknown index="16" dependencies="6 7 8"/>
      <Unknown index="17" dependencies="7 8"/>
    </Derivatives>
    <InitialUnknowns>
      <Unknown index="12"/>
      <Unknown index="13"/>
      <Unknown index="14"/>
      <Unknown index="15"/>
      <Unknown index="16"/>
      <Unknown index="17"/>
      <Unknown index="18"/>
      <Unknown index="19"/>
      <Unknown index="20"/>
      <Unknown index="21"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
