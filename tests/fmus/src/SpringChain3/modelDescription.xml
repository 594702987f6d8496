<?xml version="1.0" encoding="UTF-8"?>
<!-- FMI 3.0 test build of the three-mass oscillator under other names: the equations are
     those of fmus/src/ThreeMassOscillator/sources/ThreeMassOscillator.c, the FMI 3 layer is
     tests/fmus/src/common/fmi3common.c; only the names in this file differ. -->
<fmiModelDescription fmiVersion="3.0" modelName="SpringChain3"
  instantiationToken="{3e1f0c52-7a4b-4c1e-9d52-0b7f3a1c2e01}"
  description="Three masses, two springs, a servo on the first (FMI 3.0 test build, other names)"
  generationTool="cosim (hand-written C, tests/fmus/src)" variableNamingConvention="structured">
  <ModelExchange modelIdentifier="SpringChain3" needsCompletedIntegratorStep="false"
    canGetAndSetFMUState="true" canSerializeFMUState="true" providesDirectionalDerivatives="true"/>
  <CoSimulation modelIdentifier="SpringChain3" canHandleVariableCommunicationStepSize="true"
    canGetAndSetFMUState="true" canSerializeFMUState="true" providesDirectionalDerivatives="true"
    hasEventMode="false" canReturnEarlyAfterIntermediateUpdate="false"/>
  <UnitDefinitions>
    <Unit name="1"><BaseUnit/></Unit>
    <Unit name="J"><BaseUnit kg="1" m="2" s="-2"/></Unit>
    <Unit name="N.s/m"><BaseUnit kg="1" s="-1"/></Unit>
    <Unit name="N/m"><BaseUnit kg="1" s="-2"/></Unit>
    <Unit name="kg"><BaseUnit kg="1"/></Unit>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>
    <Unit name="m/s2"><BaseUnit m="1" s="-2"/></Unit>
    <Unit name="s"><BaseUnit s="1"/></Unit>
  </UnitDefinitions>
  <DefaultExperiment startTime="0" stopTime="12" tolerance="1e-8"/>
  <ModelVariables>
    <Float64 name="mass_first" valueReference="0" causality="parameter" variability="fixed" unit="kg" start="1.0" description="mass 1 (actuated)"/>
    <Float64 name="mass_middle" valueReference="1" causality="parameter" variability="fixed" unit="kg" start="1.0" description="mass 2"/>
    <Float64 name="mass_last" valueReference="2" causality="parameter" variability="fixed" unit="kg" start="1.0" description="mass 3 (output)"/>
    <Float64 name="spring" valueReference="3" causality="parameter" variability="fixed" unit="N/m" start="1.0" description="stiffness of the springs 1-2 and 2-3"/>
    <Float64 name="servo_p" valueReference="4" causality="parameter" variability="tunable" unit="N/m" start="5.0" description="proportional gain of the PD controller on mass 1"/>
    <Float64 name="servo_d" valueReference="5" causality="parameter" variability="tunable" unit="N.s/m" start="0.1" description="derivative gain of the PD controller on mass 1"/>
    <Float64 name="target" valueReference="6" causality="input" variability="continuous" unit="m" start="0.0" description="reference position of mass 1"/>
    <Float64 name="pos_first" valueReference="7" causality="local" variability="continuous" initial="exact" unit="m" start="0.0" description="position of mass 1"/>
    <Float64 name="pos_middle" valueReference="8" causality="local" variability="continuous" initial="exact" unit="m" start="0.0" description="position of mass 2"/>
    <Float64 name="pos_last" valueReference="9" causality="local" variability="continuous" initial="exact" unit="m" start="0.0" description="position of mass 3"/>
    <Float64 name="vel_first" valueReference="10" causality="local" variability="continuous" initial="exact" unit="m/s" start="0.0" description="velocity of mass 1"/>
    <Float64 name="vel_middle" valueReference="11" causality="local" variability="continuous" initial="exact" unit="m/s" start="0.0" description="velocity of mass 2"/>
    <Float64 name="vel_last" valueReference="12" causality="local" variability="continuous" initial="exact" unit="m/s" start="0.0" description="velocity of mass 3"/>
    <Float64 name="der(pos_first)" valueReference="13" causality="local" variability="continuous" initial="calculated" unit="m/s" derivative="7" description="der(pos_first) = vel_first"/>
    <Float64 name="der(pos_middle)" valueReference="14" causality="local" variability="continuous" initial="calculated" unit="m/s" derivative="8" description="der(pos_middle) = vel_middle"/>
    <Float64 name="der(pos_last)" valueReference="15" causality="local" variability="continuous" initial="calculated" unit="m/s" derivative="9" description="der(pos_last) = vel_last"/>
    <Float64 name="der(vel_first)" valueReference="16" causality="local" variability="continuous" initial="calculated" unit="m/s2" derivative="10" description="acceleration of mass 1"/>
    <Float64 name="der(vel_middle)" valueReference="17" causality="local" variability="continuous" initial="calculated" unit="m/s2" derivative="11" description="acceleration of mass 2"/>
    <Float64 name="der(vel_last)" valueReference="18" causality="local" variability="continuous" initial="calculated" unit="m/s2" derivative="12" description="acceleration of mass 3"/>
    <Float64 name="last_pos" valueReference="19" causality="output" variability="continuous" initial="calculated" unit="m" description="output last_pos = pos_last (Eq. 10)"/>
    <Float64 name="last_index" valueReference="20" causality="output" variability="continuous" initial="calculated" unit="1" description="performance index last_index = 0.5*sqrt(vel_last^2 + (pos_last - target)^2) (Eq. 38; mixes m and m/s in SI numbers)"/>
    <Float64 name="stored_energy" valueReference="21" causality="output" variability="continuous" initial="calculated" unit="J" description="residual (Lyapunov) energy about the equilibrium of the current target (Eq. 33)"/>
    <Float64 name="time" valueReference="22" causality="independent" variability="continuous" unit="s" description="simulation time"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="19" dependencies="9"/>
    <Output valueReference="20" dependencies="6 9 12"/>
    <Output valueReference="21" dependencies="6 7 8 9 10 11 12"/>
    <ContinuousStateDerivative valueReference="13" dependencies="10"/>
    <ContinuousStateDerivative valueReference="14" dependencies="11"/>
    <ContinuousStateDerivative valueReference="15" dependencies="12"/>
    <ContinuousStateDerivative valueReference="16" dependencies="6 7 8 10"/>
    <ContinuousStateDerivative valueReference="17" dependencies="7 8 9"/>
    <ContinuousStateDerivative valueReference="18" dependencies="8 9"/>
    <InitialUnknown valueReference="13"/>
    <InitialUnknown valueReference="14"/>
    <InitialUnknown valueReference="15"/>
    <InitialUnknown valueReference="16"/>
    <InitialUnknown valueReference="17"/>
    <InitialUnknown valueReference="18"/>
    <InitialUnknown valueReference="19"/>
    <InitialUnknown valueReference="20"/>
    <InitialUnknown valueReference="21"/>
  </ModelStructure>
</fmiModelDescription>
