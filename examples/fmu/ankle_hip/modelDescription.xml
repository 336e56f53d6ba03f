<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="stance_ankle_hip" guid="{a3c7e1f2-4b58-4d0a-8e6f-2b91d7c40e55}"
    description="Ankle-hip double pendulum, M(q2) q'' + C + G = u (stance, thesis chapter 6)"
    generationTool="stance examples/fmu" variableNamingConvention="flat" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="ankle_hip" canHandleVariableCommunicationStepSize="true"
      canGetAndSetFMUstate="false" canSerializeFMUstate="false" providesDirectionalDerivative="false"/>
  <UnitDefinitions>
    <Unit name="N.m"><BaseUnit kg="1" m="2" s="-2"/></Unit>
    <Unit name="rad"/>
    <Unit name="rad/s"><BaseUnit s="-1"/></Unit>
    <Unit name="kg"><BaseUnit kg="1"/></Unit>
    <Unit name="kg.m2"><BaseUnit kg="1" m="2"/></Unit>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="m/s2"><BaseUnit m="1" s="-2"/></Unit>
  </UnitDefinitions>
  <ModelVariables>
    <ScalarVariable name="u_ankle" valueReference="0" causality="input" variability="continuous" description="ankle torque on the leg, positive forward">
      <Real unit="N.m" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="u_hip" valueReference="1" causality="input" variability="continuous" description="hip torque on the trunk, positive forward">
      <Real unit="N.m" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="q1" valueReference="2" causality="output" variability="continuous" initial="exact" description="leg angle from upright">
      <Real unit="rad" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="q2" valueReference="3" causality="output" variability="continuous" initial="exact" description="trunk angle relative to the leg">
      <Real unit="rad" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="q1_rate" valueReference="4" causality="output" variability="continuous" initial="exact">
      <Real unit="rad/s" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="q2_rate" valueReference="5" causality="output" variability="continuous" initial="exact">
      <Real unit="rad/s" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="leg_mass_kg" valueReference="6" causality="parameter" variability="fixed" initial="exact">
      <Real unit="kg" start="25.333333333333332"/>
    </ScalarVariable>
    <ScalarVariable name="trunk_mass_kg" valueReference="7" causality="parameter" variability="fixed" initial="exact">
      <Real unit="kg" start="50.666666666666664"/>
    </ScalarVariable>
    <ScalarVariable name="leg_com_height_m" valueReference="8" causality="parameter" variability="fixed" initial="exact">
      <Real unit="m" start="0.7208"/>
    </ScalarVariable>
    <ScalarVariable name="leg_length_m" valueReference="9" causality="parameter" variability="fixed" initial="exact">
      <Real unit="m" start="0.901"/>
    </ScalarVariable>
    <ScalarVariable name="trunk_com_over_hip_m" valueReference="10" causality="parameter" variability="fixed" initial="exact">
      <Real unit="m" start="0.799"/>
    </ScalarVariable>
    <ScalarVariable name="leg_inertia_kg_m2" valueReference="11" causality="parameter" variability="fixed" initial="exact" description="about the leg's COM">
      <Real unit="kg.m2" start="60.0"/>
    </ScalarVariable>
    <ScalarVariable name="trunk_inertia_kg_m2" valueReference="12" causality="parameter" variability="fixed" initial="exact" description="about the trunk's COM">
      <Real unit="kg.m2" start="45.0"/>
    </ScalarVariable>
    <ScalarVariable name="gravity_m_s2" valueReference="13" causality="parameter" variability="fixed" initial="exact">
      <Real unit="m/s2" start="9.8"/>
    </ScalarVariable>
    <ScalarVariable name="q1_0" valueReference="14" causality="parameter" variability="fixed" initial="exact">
      <Real unit="rad" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="q2_0" valueReference="15" causality="parameter" variability="fixed" initial="exact">
      <Real unit="rad" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="q1_rate0" valueReference="16" causality="parameter" variability="fixed" initial="exact">
      <Real unit="rad/s" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="q2_rate0" valueReference="17" causality="parameter" variability="fixed" initial="exact">
      <Real unit="rad/s" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="substeps" valueReference="0" causality="parameter" variability="fixed" initial="exact" description="RK4 steps per communication step">
      <Integer start="100"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="3"/>
      <Unknown index="4"/>
      <Unknown index="5"/>
      <Unknown index="6"/>
    </Outputs>
  </ModelStructure>
</fmiModelDescription>
