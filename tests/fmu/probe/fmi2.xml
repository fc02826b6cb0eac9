<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Probe" guid="{probe-2}" generationTool="tests/fmu/probe" numberOfEventIndicators="0" variableNamingConvention="flat">
  <CoSimulation modelIdentifier="Probe" canHandleVariableCommunicationStepSize="true" canNotUseMemoryManagementFunctions="true"/>
  <TypeDefinitions>
    <SimpleType name="Color">
      <Enumeration>
        <Item name="red" value="1"/>
        <Item name="green" value="2"/>
        <Item name="blue" value="3"/>
      </Enumeration>
    </SimpleType>
  </TypeDefinitions>
  <DefaultExperiment startTime="0" stopTime="1" stepSize="0.1"/>
  <ModelVariables>
    <ScalarVariable name="u" valueReference="0" causality="input" variability="continuous"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="y" valueReference="1" causality="output" variability="continuous" initial="calculated"><Real/></ScalarVariable>
    <ScalarVariable name="t_end" valueReference="2" causality="parameter" variability="fixed" initial="exact"><Real start="1e9"/></ScalarVariable>
    <ScalarVariable name="i_in" valueReference="3" causality="input" variability="discrete"><Integer start="0"/></ScalarVariable>
    <ScalarVariable name="i_out" valueReference="4" causality="output" variability="discrete" initial="calculated"><Integer/></ScalarVariable>
    <ScalarVariable name="b_in" valueReference="5" causality="input" variability="discrete"><Boolean start="false"/></ScalarVariable>
    <ScalarVariable name="b_out" valueReference="6" causality="output" variability="discrete" initial="calculated"><Boolean/></ScalarVariable>
    <ScalarVariable name="s_in" valueReference="7" causality="input" variability="discrete"><String start="a"/></ScalarVariable>
    <ScalarVariable name="s_out" valueReference="8" causality="output" variability="discrete" initial="calculated"><String/></ScalarVariable>
    <ScalarVariable name="e_in" valueReference="9" causality="input" variability="discrete"><Enumeration declaredType="Color" start="1"/></ScalarVariable>
    <ScalarVariable name="e_out" valueReference="10" causality="output" variability="discrete" initial="calculated"><Enumeration declaredType="Color"/></ScalarVariable>
    <ScalarVariable name="n" valueReference="11" causality="output" variability="discrete" initial="calculated"><Integer/></ScalarVariable>
    <ScalarVariable name="fail_at" valueReference="12" causality="parameter" variability="fixed" initial="exact"><Real start="1e9"/></ScalarVariable>
    <ScalarVariable name="fail_init" valueReference="13" causality="parameter" variability="fixed" initial="exact"><Real start="0"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="2" dependencies=""/>
      <Unknown index="5" dependencies=""/>
      <Unknown index="7" dependencies=""/>
      <Unknown index="9" dependencies=""/>
      <Unknown index="11" dependencies=""/>
      <Unknown index="12" dependencies=""/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="2" dependencies=""/>
      <Unknown index="5" dependencies=""/>
      <Unknown index="7" dependencies=""/>
      <Unknown index="9" dependencies=""/>
      <Unknown index="11" dependencies=""/>
      <Unknown index="12" dependencies=""/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
