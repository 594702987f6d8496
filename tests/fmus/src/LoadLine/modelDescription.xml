<?xml version="1.0" encoding="UTF-8"?>
<!-- A test FMU written apart from the bundled ones: its own FMI layer in sources/LoadLine.c,
     sparse value references, no energy output, no FMU state, no directional derivatives. -->
<fmiModelDescription fmiVersion="2.0" modelName="LoadLine" guid="{a6e3c1d7-40b2-4f95-8c1e-3d7b9a0f5e21}"
  description="Three bodies on a line, two springs, a position servo on the first (test FMU)"
  generationTool="hand-written C (tests/fmus/src/LoadLine)" numberOfEventIndicators="0">
  <ModelExchange modelIdentifier="LoadLine" completedIntegratorStepNotNeeded="true" needsExecutionTool="false" canGetAndSetFMUstate="false" canSerializeFMUstate="false" providesDirectionalDerivative="false">
    <SourceFiles><File name="LoadLine.c"/></SourceFiles>
  </ModelExchange>
  <CoSimulation modelIdentifier="LoadLine" canHandleVariableCommunicationStepSize="true" needsExecutionTool="false" canGetAndSetFMUstate="false" canSerializeFMUstate="false" providesDirectionalDerivative="false">
    <SourceFiles><File name="LoadLine.c"/></SourceFiles>
  </CoSimulation>
  <UnitDefinitions>
    <Unit name="N.s/m"><BaseUnit kg="1" s="-1"/></Unit>
    <Unit name="N/m"><BaseUnit kg="1" s="-2"/></Unit>
    <Unit name="kg"><BaseUnit kg="1"/></Unit>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>
    <Unit name="m/s2"><BaseUnit m="1" s="-2"/></Unit>
  </UnitDefinitions>
  <DefaultExperiment startTime="0" stopTime="12"/>
  <ModelVariables>
    <ScalarVariable name="mass_drive" valueReference="10" causality="parameter" variability="fixed" description="mass of the driven body">
      <Real unit="kg" start="1.0"/>
    </ScalarVariable>
    <ScalarVariable name="mass_mid" valueReference="11" causality="parameter" variability="fixed" description="mass of the middle body">
      <Real unit="kg" start="1.0"/>
    </ScalarVariable>
    <ScalarVariable name="mass_load" valueReference="12" causality="parameter" variability="fixed" description="mass of the load body">
      <Real unit="kg" start="1.0"/>
    </ScalarVariable>
    <ScalarVariable name="spring_rate" valueReference="13" causality="parameter" variability="fixed" description="rate of each of the two coupling springs">
      <Real unit="N/m" start="1.0"/>
    </ScalarVariable>
    <ScalarVariable name="kP" valueReference="14" causality="parameter" variability="tunable" description="servo position gain">
      <Real unit="N/m" start="5.0"/>
    </ScalarVariable>
    <ScalarVariable name="kD" valueReference="15" causality="parameter" variability="tunable" description="servo rate gain">
      <Real unit="N.s/m" start="0.1"/>
    </ScalarVariable>
    <ScalarVariable name="command" valueReference="20" causality="input" variability="continuous" description="commanded position of the driven body">
      <Real unit="m" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="q_drive" valueReference="30" causality="local" variability="continuous" initial="exact" description="position of the driven body">
      <Real unit="m" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="q_mid" valueReference="31" causality="local" variability="continuous" initial="exact" description="position of the middle body">
      <Real unit="m" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="q_load" valueReference="32" causality="local" variability="continuous" initial="exact" description="position of the load body">
      <Real unit="m" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="qd_drive" valueReference="33" causality="local" variability="continuous" initial="exact" description="velocity of the driven body">
      <Real unit="m/s" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="qd_mid" valueReference="34" causality="local" variability="continuous" initial="exact" description="velocity of the middle body">
      <Real unit="m/s" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="qd_load" valueReference="35" causality="local" variability="continuous" initial="exact" description="velocity of the load body">
      <Real unit="m/s" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="der(q_drive)" valueReference="40" causality="local" variability="continuous" initial="calculated" description="time derivative of q_drive">
      <Real unit="m/s" derivative="8"/>
    </ScalarVariable>
    <ScalarVariable name="der(q_mid)" valueReference="41" causality="local" variability="continuous" initial="calculated" description="time derivative of q_mid">
      <Real unit="m/s" derivative="9"/>
    </ScalarVariable>
    <ScalarVariable name="der(q_load)" valueReference="42" causality="local" variability="continuous" initial="calculated" description="time derivative of q_load">
      <Real unit="m/s" derivative="10"/>
    </ScalarVariable>
    <ScalarVariable name="der(qd_drive)" valueReference="43" causality="local" variability="continuous" initial="calculated" description="time derivative of qd_drive">
      <Real unit="m/s2" derivative="11"/>
    </ScalarVariable>
    <ScalarVariable name="der(qd_mid)" valueReference="44" causality="local" variability="continuous" initial="calculated" description="time derivative of qd_mid">
      <Real unit="m/s2" derivative="12"/>
    </ScalarVariable>
    <ScalarVariable name="der(qd_load)" valueReference="45" causality="local" variability="continuous" initial="calculated" description="time derivative of qd_load">
      <Real unit="m/s2" derivative="13"/>
    </ScalarVariable>
    <ScalarVariable name="load_position" valueReference="50" causality="output" variability="continuous" initial="calculated" description="position of the load body">
      <Real unit="m"/>
    </ScalarVariable>
    <ScalarVariable name="load_velocity" valueReference="51" causality="output" variability="continuous" initial="calculated" description="velocity of the load body">
      <Real unit="m/s"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="20" dependencies="10"/>
      <Unknown index="21" dependencies="13"/>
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
      <Unknown index="14"/><Unknown index="15"/><Unknown index="16"/><Unknown index="17"/>
      <Unknown index="18"/><Unknown index="19"/><Unknown index="20"/><Unknown index="21"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
