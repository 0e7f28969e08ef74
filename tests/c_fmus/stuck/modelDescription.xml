<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="StuckNative"
  guid="{8c4e810f-3df3-4a00-8276-176fa3c9f000}"
  description="controller whose fmi2DoStep never returns from t = stuck_at on (native busy loop)"
  generationTool="pendulum3d-cosim tests/c_fmus/stuck" variableNamingConvention="structured">
  <CoSimulation modelIdentifier="StuckNative" canHandleVariableCommunicationStepSize="true"/>
  <ModelVariables>
    <ScalarVariable name="psi" valueReference="0" causality="input" variability="continuous"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="vartheta" valueReference="1" causality="input" variability="continuous"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="x" valueReference="2" causality="input" variability="continuous"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="y" valueReference="3" causality="input" variability="continuous"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="r_x" valueReference="4" causality="input" variability="continuous"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="r_y" valueReference="5" causality="input" variability="continuous"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="V_x" valueReference="6" causality="output" variability="continuous" initial="exact"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="V_y" valueReference="7" causality="output" variability="continuous" initial="exact"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="stuck_at" valueReference="8" causality="parameter" variability="fixed" initial="exact"><Real start="0.5"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="7"/>
      <Unknown index="8"/>
    </Outputs>
  </ModelStructure>
</fmiModelDescription>
