<?xml version="1.0" encoding="UTF-8"?>
<!-- tests/fmu_sources/faulty_fmi2.c: a first-order "vessel" that misbehaves on purpose. -->
<fmiModelDescription fmiVersion="2.0" modelName="faulty" guid="{5f0e2a64-7a0b-4d7e-9d1c-2b1f1c0a9e11}"
    description="test FMU: doStep returns Discard (fault 1) or Error (2), segfaults (3), returns Fatal (4) or hangs (5), from fault_time on"
    generationTool="vessel-cosim tests" variableNamingConvention="flat" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="faulty" canHandleVariableCommunicationStepSize="true"
      canNotUseMemoryManagementFunctions="true">
    <SourceFiles><File name="faulty_fmi2.c"/></SourceFiles>
  </CoSimulation>
  <UnitDefinitions>
    <Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>
    <Unit name="rad/s"><BaseUnit rad="1" s="-1"/></Unit>
    <Unit name="N"><BaseUnit kg="1" m="1" s="-2"/></Unit>
    <Unit name="N.m"><BaseUnit kg="1" m="2" s="-2"/></Unit>
    <Unit name="s"><BaseUnit s="1"/></Unit>
  </UnitDefinitions>
  <ModelVariables>
    <ScalarVariable name="u" valueReference="0" causality="output" variability="continuous" initial="exact"><Real unit="m/s" start="0"/></ScalarVariable>
    <ScalarVariable name="v" valueReference="1" causality="output" variability="continuous" initial="exact"><Real unit="m/s" start="0"/></ScalarVariable>
    <ScalarVariable name="r" valueReference="2" causality="output" variability="continuous" initial="exact"><Real unit="rad/s" start="0"/></ScalarVariable>
    <ScalarVariable name="tau_X" valueReference="3" causality="input" variability="continuous"><Real unit="N" start="0"/></ScalarVariable>
    <ScalarVariable name="tau_Y" valueReference="4" causality="input" variability="continuous"><Real unit="N" start="0"/></ScalarVariable>
    <ScalarVariable name="tau_N" valueReference="5" causality="input" variability="continuous"><Real unit="N.m" start="0"/></ScalarVariable>
    <ScalarVariable name="fault_time" valueReference="6" causality="parameter" variability="fixed"><Real unit="s" start="0.5"/></ScalarVariable>
    <ScalarVariable name="fault" valueReference="7" causality="parameter" variability="fixed"><Integer start="0"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="1" dependencies=""/>
      <Unknown index="2" dependencies=""/>
      <Unknown index="3" dependencies=""/>
    </Outputs>
  </ModelStructure>
</fmiModelDescription>
