<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="stance_sip" guid="{5f1c2a4e-7b1d-4c61-9a3e-3d2f0c8e51a1}"
    description="Single inverted pendulum, I0 theta'' = m g L sin(theta) + u (stance, thesis eq. 4.1)"
    generationTool="stance examples/fmu" variableNamingConvention="flat" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="sip" canHandleVariableCommunicationStepSize="true"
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
    <ScalarVariable name="u_ankle" valueReference="0" causality="input" variability="continuous" description="ankle torque on the body, positive forward">
      <Real unit="N.m" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="theta" valueReference="1" causality="output" variability="continuous" initial="exact" description="lean from upright, positive forward">
      <Real unit="rad" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="theta_rate" valueReference="2" causality="output" variability="continuous" initial="exact">
      <Real unit="rad/s" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="mass" valueReference="3" causality="parameter" variability="fixed" initial="exact">
      <Real unit="kg" start="76.0"/>
    </ScalarVariable>
    <ScalarVariable name="inertia" valueReference="4" causality="parameter" variability="fixed" initial="exact" description="about the ankle axis">
      <Real unit="kg.m2" start="66.0"/>
    </ScalarVariable>
    <ScalarVariable name="com_height" valueReference="5" causality="parameter" variability="fixed" initial="exact">
      <Real unit="m" start="0.87"/>
    </ScalarVariable>
    <ScalarVariable name="gravity" valueReference="6" causality="parameter" variability="fixed" initial="exact">
      <Real unit="m/s2" start="9.8"/>
    </ScalarVariable>
    <ScalarVariable name="theta0" valueReference="7" causality="parameter" variability="fixed" initial="exact">
      <Real unit="rad" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="theta_rate0" valueReference="8" causality="parameter" variability="fixed" initial="exact">
      <Real unit="rad/s" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="cop" valueReference="9" causality="output" variability="continuous" initial="calculated" description="centre of pressure forward of the ankle">
      <Real unit="m"/>
    </ScalarVariable>
    <ScalarVariable name="substeps" valueReference="0" causality="parameter" variability="fixed" initial="exact" description="RK4 steps per communication step">
      <Integer start="20"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="2"/>
      <Unknown index="3"/>
      <Unknown index="10" dependencies="1" dependenciesKind="dependent"/>
    </Outputs>
  </ModelStructure>
</fmiModelDescription>
