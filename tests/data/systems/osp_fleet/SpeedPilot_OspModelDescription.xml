<?xml version="1.0" encoding="UTF-8"?>
<OspModelDescription xmlns="http://opensimulationplatform.com/MSMI/OSPModelDescription" version="0.1">
  <VariableGroups>
    <Generic name="bridge">
      <Generic name="command">
        <Variable ref="thrust_kN"/>
        <Variable ref="yaw_moment_kNm"/>
      </Generic>
      <Variable ref="speed_error_kn"/>
    </Generic>
  </VariableGroups>
</OspModelDescription>
