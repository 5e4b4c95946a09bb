<?xml version="1.0" encoding="UTF-8"?>
<OspSystemStructure xmlns="http://opensimulationplatform.com/MSMI/OSPSystemStructure" version="0.1">
  <!-- A fixed-step Jacobi host (libcosim's algorithm) at 0.05 s: D_max +3.1e-02 relative to the monolithic reference; the scheme is first order, so steps of 0.0016 s or less keep D_max within 0.001 (or run it in hdtc, whose default coupling holds 1e-4). -->
  <StartTime>0.0</StartTime>
  <BaseStepSize>0.05</BaseStepSize>
  <Algorithm>fixedStep</Algorithm>
  <Simulators>
    <Simulator name="engine" source="../../build/fmus/Engine.fmu" stepSize="0.05">
      <InitialValues>
        <InitialValue variable="friction_torque">
          <Real value="0.0"/>
        </InitialValue>
        <InitialValue variable="flywheel_inertia">
          <Real value="0.1"/>
        </InitialValue>
        <InitialValue variable="reducer_ratio">
          <Real value="0.35"/>
        </InitialValue>
        <InitialValue variable="reducer_efficiency">
          <Real value="0.96"/>
        </InitialValue>
        <InitialValue variable="active_diameter">
          <Real value="0.11"/>
        </InitialValue>
        <InitialValue variable="fluid_density">
          <Real value="870.0"/>
        </InitialValue>
        <InitialValue variable="coupling_start_speed_ratio">
          <Real value="0.9"/>
        </InitialValue>
        <InitialValue variable="pump_inertia">
          <Real value="0.92"/>
        </InitialValue>
        <InitialValue variable="lockup_torque_capacity">
          <Real value="176.72009673002236"/>
        </InitialValue>
        <InitialValue variable="lockup_engage_time">
          <Real value="0.5"/>
        </InitialValue>
        <InitialValue variable="full_load_curve_file">
          <String value="data/engine_full_load.toml"/>
        </InitialValue>
        <InitialValue variable="converter_file">
          <String value="data/converter_lambda.toml"/>
        </InitialValue>
        <InitialValue variable="initial_mode">
          <String value="stall"/>
        </InitialValue>
        <InitialValue variable="idle_speed">
          <Real value="83.7758040957278"/>
        </InitialValue>
        <InitialValue variable="max_substep">
          <Real value="0.025"/>
        </InitialValue>
        <InitialValue variable="tolerance">
          <Real value="0.0"/>
        </InitialValue>
        <InitialValue variable="initial_lockup_engagement">
          <Real value="0.0"/>
        </InitialValue>
        <InitialValue variable="initial_fuel_supply">
          <Real value="0.75"/>
        </InitialValue>
        <InitialValue variable="fuel_supply">
          <Real value="0.75"/>
        </InitialValue>
      </InitialValues>
    </Simulator>
    <Simulator name="vehicle" source="../../build/fmus/Vehicle.fmu" stepSize="0.05">
      <InitialValues>
        <InitialValue variable="mass">
          <Real value="1200.0"/>
        </InitialValue>
        <InitialValue variable="wheel_radius">
          <Real value="0.273"/>
        </InitialValue>
        <InitialValue variable="rolling_resistance_coefficient">
          <Real value="0.02"/>
        </InitialValue>
        <InitialValue variable="aero_drag_factor">
          <Real value="0.525"/>
        </InitialValue>
        <InitialValue variable="gravity">
          <Real value="9.81"/>
        </InitialValue>
        <InitialValue variable="rotating_mass">
          <String value="physical"/>
        </InitialValue>
        <InitialValue variable="planetary_ratio">
          <Real value="1.0"/>
        </InitialValue>
        <InitialValue variable="planetary_efficiency">
          <Real value="0.98"/>
        </InitialValue>
        <InitialValue variable="final_drive_ratio">
          <Real value="8.5"/>
        </InitialValue>
        <InitialValue variable="final_drive_efficiency">
          <Real value="0.98"/>
        </InitialValue>
        <InitialValue variable="turbine_inertia">
          <Real value="0.9"/>
        </InitialValue>
        <InitialValue variable="transmission_inertia">
          <Real value="1.0"/>
        </InitialValue>
        <InitialValue variable="wheels_inertia">
          <Real value="5.0"/>
        </InitialValue>
        <InitialValue variable="gear_count">
          <Integer value="1"/>
        </InitialValue>
        <InitialValue variable="gear_ratio_2">
          <Real value="1.0"/>
        </InitialValue>
        <InitialValue variable="gear_ratio_3">
          <Real value="1.0"/>
        </InitialValue>
        <InitialValue variable="gear_ratio_4">
          <Real value="1.0"/>
        </InitialValue>
        <InitialValue variable="gear_ratio_5">
          <Real value="1.0"/>
        </InitialValue>
        <InitialValue variable="gear_ratio_6">
          <Real value="1.0"/>
        </InitialValue>
        <InitialValue variable="gear_efficiency_2">
          <Real value="0.98"/>
        </InitialValue>
        <InitialValue variable="gear_efficiency_3">
          <Real value="0.98"/>
        </InitialValue>
        <InitialValue variable="gear_efficiency_4">
          <Real value="0.98"/>
        </InitialValue>
        <InitialValue variable="gear_efficiency_5">
          <Real value="0.98"/>
        </InitialValue>
        <InitialValue variable="gear_efficiency_6">
          <Real value="0.98"/>
        </InitialValue>
        <InitialValue variable="upshift_torque_rise">
          <Real value="0.3"/>
        </InitialValue>
        <InitialValue variable="downshift_torque_dip">
          <Real value="0.5"/>
        </InitialValue>
        <InitialValue variable="shift_min_torque">
          <Real value="20.0"/>
        </InitialValue>
        <InitialValue variable="initial_speed">
          <Real value="0.0"/>
        </InitialValue>
        <InitialValue variable="initial_gear">
          <Integer value="1"/>
        </InitialValue>
        <InitialValue variable="max_substep">
          <Real value="0.05"/>
        </InitialValue>
        <InitialValue variable="tolerance">
          <Real value="0.0"/>
        </InitialValue>
        <InitialValue variable="road_grade">
          <Real value="0.0"/>
        </InitialValue>
        <InitialValue variable="brake_force">
          <Real value="0.0"/>
        </InitialValue>
      </InitialValues>
    </Simulator>
  </Simulators>
  <Connections>
    <VariableConnection>
      <Variable simulator="vehicle" name="turbine_speed"/>
      <Variable simulator="engine" name="turbine_speed"/>
    </VariableConnection>
    <VariableConnection>
      <Variable simulator="engine" name="turbine_torque"/>
      <Variable simulator="vehicle" name="turbine_torque"/>
    </VariableConnection>
  </Connections>
</OspSystemStructure>
