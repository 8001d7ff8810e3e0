<?xml version="1.0" encoding="UTF-8"?>
<!-- Written by hand for the system tests: the autopilot, vessel and linear twin of mixed_fleet
     as an OSP configuration. OSP connections convert no units, so the conversions are
     LinearTransformation functions; the twin's external force takes the autopilot's command
     group as it is (kN values read as N: a small force, on purpose), and one plain
     VariableConnection feeds it a sway "force" equal to the vessel's north position. -->
<OspSystemStructure xmlns="http://opensimulationplatform.com/MSMI/OSPSystemStructure" version="0.1">
  <StartTime>0.0</StartTime>
  <EndTime>5.0</EndTime>
  <BaseStepSize>0.01</BaseStepSize>
  <Algorithm>fixedStep</Algorithm>
  <Simulators>
    <Simulator name="pilot" source="SpeedPilot.fmu" stepSize="0.05">
      <InitialValues>
        <InitialValue variable="speed_set_kn"><Real value="4.0"/></InitialValue>
        <InitialValue variable="speed_gain"><Real value="0.05"/></InitialValue>
        <InitialValue variable="yaw_gain"><Real value="0.005"/></InitialValue>
      </InitialValues>
    </Simulator>
    <Simulator name="hull" source="vessel_nonlinear.fmu">
      <InitialValues>
        <InitialValue variable="u0"><Real value="0.5"/></InitialValue>
        <InitialValue variable="r0"><Real value="0.05"/></InitialValue>
      </InitialValues>
    </Simulator>
    <Simulator name="twin" source="vessel_linear_fmi1.fmu"/>
  </Simulators>
  <Functions>
    <LinearTransformation name="to_knots" factor="1.9438444924406046" offset="0.0"/>
    <LinearTransformation name="to_deg_per_s" factor="57.29577951308232"/>
    <LinearTransformation name="thrust_to_N" factor="1000"/>
    <LinearTransformation name="moment_to_Nm" factor="1000"/>
  </Functions>
  <Connections>
    <SignalConnection><Variable simulator="hull" name="u"/><Signal function="to_knots" name="in"/></SignalConnection>
    <SignalConnection><Signal function="to_knots" name="out"/><Variable simulator="pilot" name="speed_kn"/></SignalConnection>
    <SignalConnection><Variable simulator="hull" name="r"/><Signal function="to_deg_per_s" name="in"/></SignalConnection>
    <SignalConnection><Signal function="to_deg_per_s" name="out"/><Variable simulator="pilot" name="yaw_rate_deg"/></SignalConnection>
    <SignalConnection><Variable simulator="pilot" name="thrust_kN"/><Signal function="thrust_to_N" name="in"/></SignalConnection>
    <SignalConnection><Signal function="thrust_to_N" name="out"/><Variable simulator="hull" name="tau_X"/></SignalConnection>
    <SignalConnection><Variable simulator="pilot" name="yaw_moment_kNm"/><Signal function="moment_to_Nm" name="in"/></SignalConnection>
    <SignalConnection><Signal function="moment_to_Nm" name="out"/><Variable simulator="hull" name="tau_N"/></SignalConnection>
    <VariableGroupConnection>
      <VariableGroup simulator="twin" name="external_force"/>
      <VariableGroup simulator="pilot" name="command"/>
    </VariableGroupConnection>
    <VariableConnection>
      <Variable simulator="hull" name="x"/>
      <Variable simulator="twin" name="tau_Y"/>
    </VariableConnection>
  </Connections>
</OspSystemStructure>
