<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="CController" guid="{5f0c7a2e-3b1d-4c8e-9a6f-2d4b8e1c0a01}" description="Benchmark peer of TwoRotorController: complementary filter (a_c = 5.3) and Fig. 4 PI-D controller (kp 0.38, ki 0.3, kd 0.86) at Ts = 0.0243 s, in plain C" generationTool="scripts/bench/fmu/c_controller" variableNamingConvention="flat" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="CController" canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false" canRunAsynchronuously="false" canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="false" canGetAndSetFMUstate="false" canSerializeFMUstate="false" providesDirectionalDerivative="false"/>
  <LogCategories>
    <Category name="logStatusError" description="Refused calls"/>
  </LogCategories>
  <DefaultExperiment startTime="0.0" stopTime="50.0" stepSize="0.0243"/>
  <ModelVariables>
    <ScalarVariable name="theta_ref" valueReference="1" description="Attitude reference (deg)" causality="input" variability="continuous">
      <Real start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="y_a" valueReference="2" description="Accelerometer inclination (deg)" causality="input" variability="continuous">
      <Real start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="y_g" valueReference="3" description="Rate gyro output (deg/s)" causality="input" variability="continuous">
      <Real start="0.0"/>
    </ScalarVariable>
    <ScalarVariable name="u" valueReference="10" description="Differential command" causality="output" variability="discrete">
      <Real/>
    </ScalarVariable>
    <ScalarVariable name="u_R" valueReference="11" description="Right motor PWM u_nom + u" causality="output" variability="discrete">
      <Real/>
    </ScalarVariable>
    <ScalarVariable name="u_L" valueReference="12" description="Left motor PWM u_nom - u" causality="output" variability="discrete">
      <Real/>
    </ScalarVariable>
    <ScalarVariable name="theta_hat" valueReference="13" description="Estimated attitude (deg)" causality="output" variability="discrete">
      <Real/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="4"/>
      <Unknown index="5"/>
      <Unknown index="6"/>
      <Unknown index="7"/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="4"/>
      <Unknown index="5"/>
      <Unknown index="6"/>
      <Unknown index="7"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
