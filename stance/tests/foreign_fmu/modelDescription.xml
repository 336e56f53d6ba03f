<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Lab.InvertedPendulum" guid="{0d4c3b2a-1f0e-4d9c-8b7a-6a5f4e3d2c1b}"
    description="An inverted pendulum on an ankle, semi-implicit Euler at 0.5 ms" generationTool="hand-written C"
    variableNamingConvention="structured" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="InvPend" canHandleVariableCommunicationStepSize="true"
      canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="false"/>
  <UnitDefinitions>
    <Unit name="N.m"><BaseUnit kg="1" m="2" s="-2"/></Unit>
    <Unit name="rad"><BaseUnit rad="1"/></Unit>
    <Unit name="rad/s"><BaseUnit rad="1" s="-1"/></Unit>
    <Unit name="kg"><BaseUnit kg="1"/></Unit>
    <Unit name="kg.m2"><BaseUnit kg="1" m="2"/></Unit>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="m/s2"><BaseUnit m="1" s="-2"/></Unit>
  </UnitDefinitions>
  <TypeDefinitions>
    <SimpleType name="Modelica.SIunits.Torque"><Real quantity="Torque" unit="N.m"/></SimpleType>
    <SimpleType name="Modelica.SIunits.Angle"><Real quantity="Angle" unit="rad"/></SimpleType>
    <SimpleType name="Modelica.SIunits.AngularVelocity"><Real quantity="AngularVelocity" unit="rad/s"/></SimpleType>
  </TypeDefinitions>
  <DefaultExperiment startTime="0.0" stopTime="10.0" stepSize="0.01"/>
  <ModelVariables>
    <ScalarVariable name="ankle.tau" valueReference="100" causality="input" variability="continuous">
      <Real declaredType="Modelica.SIunits.Torque" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="body.phi" valueReference="200" causality="output" variability="continuous" initial="calculated">
      <Real declaredType="Modelica.SIunits.Angle"/>
    </ScalarVariable>
    <ScalarVariable name="body.w" valueReference="201" causality="output" variability="continuous" initial="calculated">
      <Real declaredType="Modelica.SIunits.AngularVelocity"/>
    </ScalarVariable>
    <ScalarVariable name="body.m" valueReference="300" causality="parameter" variability="fixed" initial="exact">
      <Real unit="kg" start="70.0"/>
    </ScalarVariable>
    <ScalarVariable name="body.J" valueReference="301" causality="parameter" variability="fixed" initial="exact">
      <Real unit="kg.m2" start="60.0"/>
    </ScalarVariable>
    <ScalarVariable name="body.h" valueReference="302" causality="parameter" variability="fixed" initial="exact">
      <Real unit="m" start="0.9"/>
    </ScalarVariable>
    <ScalarVariable name="g" valueReference="303" causality="parameter" variability="fixed" initial="exact">
      <Real unit="m/s2" start="9.81"/>
    </ScalarVariable>
    <ScalarVariable name="body.phi_start" valueReference="400" causality="parameter" variability="fixed" initial="exact">
      <Real declaredType="Modelica.SIunits.Angle" start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="body.w_start" valueReference="401" causality="parameter" variability="fixed" initial="exact">
      <Real declaredType="Modelica.SIunits.AngularVelocity" start="0.0"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="2" dependencies=""/>
      <Unknown index="3" dependencies=""/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="2" dependencies="8"/>
      <Unknown index="3" dependencies="9"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
