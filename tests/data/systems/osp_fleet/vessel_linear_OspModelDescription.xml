<?xml version="1.0" encoding="UTF-8"?>
<OspModelDescription xmlns="http://opensimulationplatform.com/MSMI/OSPModelDescription" version="0.1">
  <VariableGroups>
    <Force name="external_force">
      <Variable ref="tau_ext_X"/>
      <Variable ref="tau_ext_N"/>
    </Force>
  </VariableGroups>
</OspModelDescription>
