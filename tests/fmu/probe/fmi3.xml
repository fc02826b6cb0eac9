<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="Probe" instantiationToken="{probe-3}" generationTool="tests/fmu/probe" variableNamingConvention="flat">
  <CoSimulation modelIdentifier="Probe" canHandleVariableCommunicationStepSize="true" hasEventMode="false" canReturnEarlyAfterIntermediateUpdate="false"/>
  <TypeDefinitions>
    <EnumerationType name="Color">
      <Item name="red" value="1"/>
      <Item name="green" value="2"/>
      <Item name="blue" value="3"/>
    </EnumerationType>
  </TypeDefinitions>
  <DefaultExperiment startTime="0" stopTime="1" stepSize="0.1"/>
  <ModelVariables>
    <Float64 name="time" valueReference="99" causality="independent" variability="continuous"/>
    <Float64 name="u" valueReference="0" causality="input" variability="continuous" start="0"/>
    <Float64 name="y" valueReference="1" causality="output" variability="continuous" initial="calculated"/>
    <Float64 name="t_end" valueReference="2" causality="parameter" variability="fixed" initial="exact" start="1e9"/>
    <Int32 name="i_in" valueReference="3" causality="input" variability="discrete" start="0"/>
    <Int32 name="i_out" valueReference="4" causality="output" variability="discrete" initial="calculated"/>
    <Boolean name="b_in" valueReference="5" causality="input" variability="discrete" start="false"/>
    <Boolean name="b_out" valueReference="6" causality="output" variability="discrete" initial="calculated"/>
    <String name="s_in" valueReference="7" causality="input" variability="discrete"><Start value="a"/></String>
    <String name="s_out" valueReference="8" causality="output" variability="discrete" initial="calculated"/>
    <Enumeration name="e_in" valueReference="9" causality="input" variability="discrete" declaredType="Color" start="1"/>
    <Enumeration name="e_out" valueReference="10" causality="output" variability="discrete" initial="calculated" declaredType="Color"/>
    <Int32 name="n" valueReference="11" causality="output" variability="discrete" initial="calculated"/>
    <Float64 name="fail_at" valueReference="12" causality="parameter" variability="fixed" initial="exact" start="1e9"/>
    <Float64 name="fail_init" valueReference="13" causality="parameter" variability="fixed" initial="exact" start="0"/>
    <Float32 name="f32_in" valueReference="20" causality="input" variability="continuous" start="0"/>
    <Float32 name="f32_out" valueReference="21" causality="output" variability="continuous" initial="calculated"/>
    <Int8 name="i8_in" valueReference="22" causality="input" variability="discrete" start="0"/>
    <Int8 name="i8_out" valueReference="23" causality="output" variability="discrete" initial="calculated"/>
    <UInt8 name="u8_in" valueReference="24" causality="input" variability="discrete" start="0"/>
    <UInt8 name="u8_out" valueReference="25" causality="output" variability="discrete" initial="calculated"/>
    <Int16 name="i16_in" valueReference="26" causality="input" variability="discrete" start="0"/>
    <Int16 name="i16_out" valueReference="27" causality="output" variability="discrete" initial="calculated"/>
    <UInt16 name="u16_in" valueReference="28" causality="input" variability="discrete" start="0"/>
    <UInt16 name="u16_out" valueReference="29" causality="output" variability="discrete" initial="calculated"/>
    <UInt32 name="u32_in" valueReference="30" causality="input" variability="discrete" start="0"/>
    <UInt32 name="u32_out" valueReference="31" causality="output" variability="discrete" initial="calculated"/>
    <Int64 name="i64_in" valueReference="32" causality="input" variability="discrete" start="0"/>
    <Int64 name="i64_out" valueReference="33" causality="output" variability="discrete" initial="calculated"/>
    <UInt64 name="u64_in" valueReference="34" causality="input" variability="discrete" start="0"/>
    <UInt64 name="u64_out" valueReference="35" causality="output" variability="discrete" initial="calculated"/>
    <Binary name="bin_in" valueReference="36" causality="input" variability="discrete"><Start value="00"/></Binary>
    <Binary name="bin_out" valueReference="37" causality="output" variability="discrete" initial="calculated"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="1" dependencies=""/>
    <Output valueReference="4" dependencies=""/>
    <Output valueReference="6" dependencies=""/>
    <Output valueReference="8" dependencies=""/>
    <Output valueReference="10" dependencies=""/>
    <Output valueReference="11" dependencies=""/>
    <Output valueReference="21" dependencies=""/>
    <Output valueReference="23" dependencies=""/>
    <Output valueReference="25" dependencies=""/>
    <Output valueReference="27" dependencies=""/>
    <Output valueReference="29" dependencies=""/>
    <Output valueReference="31" dependencies=""/>
    <Output valueReference="33" dependencies=""/>
    <Output valueReference="35" dependencies=""/>
    <Output valueReference="37" dependencies=""/>
    <InitialUnknown valueReference="1" dependencies=""/>
    <InitialUnknown valueReference="4" dependencies=""/>
    <InitialUnknown valueReference="6" dependencies=""/>
    <InitialUnknown valueReference="8" dependencies=""/>
    <InitialUnknown valueReference="10" dependencies=""/>
    <InitialUnknown valueReference="11" dependencies=""/>
    <InitialUnknown valueReference="21" dependencies=""/>
    <InitialUnknown valueReference="23" dependencies=""/>
    <InitialUnknown valueReference="25" dependencies=""/>
    <InitialUnknown valueReference="27" dependencies=""/>
    <InitialUnknown valueReference="29" dependencies=""/>
    <InitialUnknown valueReference="31" dependencies=""/>
    <InitialUnknown valueReference="33" dependencies=""/>
    <InitialUnknown valueReference="35" dependencies=""/>
    <InitialUnknown valueReference="37" dependencies=""/>
  </ModelStructure>
</fmiModelDescription>
