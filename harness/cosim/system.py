"""A co-simulation system: FMU instances, their connections, the power bond, the driven inputs.

The master (`master.Master`) steps any system of this form; `scenario_system` makes the one a
scenario describes: the Engine and Vehicle FMUs joined by the power bond, and, for an automatic
transmission with a shift schedule, the ShiftControl FMU with its signal connections:

    vehicle.vehicle_speed     ──▶ shift_control.vehicle_speed
    vehicle.shift_in_progress ──▶ shift_control.shift_in_progress   (Boolean)
    engine.speed_ratio        ──▶ shift_control.speed_ratio
    engine.lockup_engagement  ──▶ shift_control.lockup_engagement
    shift_control.gear_command ──▶ vehicle.gear_command             (Integer)
    shift_control.lockup_command ──▶ engine.lockup_command

The power bond (torque forward, speed back) is a connection with a coupling scheme: with the
interface-Jacobian scheme it also carries ∂M_T/∂ω_T, the torque rate and ∂M_T/∂α_T (the engine's
inertia on the turbine while the lock-up is stuck), and the engine ramps the turbine speed over
each step (docs/coupling.md).
"""
from dataclasses import dataclass
from pathlib import Path
from typing import Dict, Optional, Tuple

from hdtc_fmi.variables import SHIFT_CONTROL_INPUT_DERIVATIVES
from hdtc_physics.assembly import side_parameters

from ..scenarios.scenario import Scenario


@dataclass(frozen=True)
class Instance:
    """One FMU instance: `model` names the variable table it must fit (Engine, Vehicle, ShiftControl)."""

    name: str
    model: str
    fmu: Path
    parameters: Dict[str, object]
    sample_period: Optional[float] = None  # stepped once per period, from each sample instant


@dataclass(frozen=True)
class Connection:
    """An output of one instance feeding an input of another; `starts_shift`: a new value starts
    a shift in the target (the fact the master and the shift log need about it: the power bond's
    rates jump there)."""

    source: str
    output: str
    target: str
    input: str
    starts_shift: bool = False


@dataclass(frozen=True)
class PowerBond:
    """The engine–vehicle bond and how it is coupled."""

    engine: str
    vehicle: str
    scheme: str

    def connections(self) -> Tuple[Connection, ...]:
        """Every variable the bond exchanges (the Jacobian and rate only where the scheme uses them)."""
        speed = Connection(self.vehicle, "turbine_speed", self.engine, "turbine_speed")
        torque = [Connection(self.engine, name, self.vehicle, name) for name in BOND_TORQUE]
        return (speed, *torque)


BOND_TORQUE = ("turbine_torque", "turbine_torque_speed_derivative", "turbine_torque_rate",
               "turbine_torque_acceleration_derivative", "turbine_torque_rate_decay",
               "turbine_torque_rate_turbine_derivative", "turbine_torque_pump_curvature",
               "turbine_torque_cross_curvature", "turbine_torque_speed_curvature")
# the engine's inputs the master sets from the vehicle's step: the turbine speed's derivatives at the
# step's start (the ramp; with the cubic, the Hermite polynomial's acceleration, jerk and jerk rate)
BOND_RAMP = ("turbine_acceleration", "turbine_jerk", "turbine_jerk_rate")
BOND_RAMP_UNITS = ("rad/s2", "rad/s3", "rad/s4")
BOND_VEHICLE_READS = ("turbine_acceleration", "turbine_torque_pump_change")  # what the master reads beside the bond
SHIFT_CONTROL = "shift_control"
SHIFT_CONNECTIONS = (
    Connection("vehicle", "vehicle_speed", SHIFT_CONTROL, "vehicle_speed"),
    Connection("vehicle", "shift_in_progress", SHIFT_CONTROL, "shift_in_progress"),
    Connection("engine", "speed_ratio", SHIFT_CONTROL, "speed_ratio"),
    Connection("engine", "lockup_engagement", SHIFT_CONTROL, "lockup_engagement"),
    Connection(SHIFT_CONTROL, "gear_command", "vehicle", "gear_command", starts_shift=True),
    Connection(SHIFT_CONTROL, "lockup_command", "engine", "lockup_command"),
)
# Sampling within a step (sampled.Sampled.within): the time derivative of an output, as another
# output of the same FMU (pythonfmu exports no fmi2GetRealOutputDerivatives), and the derivative
# inputs of the sampled FMU's input it feeds (no fmi2SetRealInputDerivatives either); the master
# passes the cubic Hermite through the values and rates at the step's ends as those derivatives.
OUTPUT_RATES = {("vehicle", "vehicle_speed"): "acceleration", ("engine", "speed_ratio"): "speed_ratio_rate"}
INPUT_DERIVATIVES = {(SHIFT_CONTROL, name): derivatives for name, derivatives in SHIFT_CONTROL_INPUT_DERIVATIVES.items()}
DECISION_TIME = "decision_time"  # a sampled FMU's output: the first instant within a step whose decision changed a command
# The run's inputs (RunSettings.inputs_at) and the FMU inputs they drive, with their units.
DRIVEN = (("fuel_supply", "engine", "fuel_supply", "1"),
          ("road_grade", "vehicle", "road_grade", "rad"),
          ("brake_force", "vehicle", "brake_force", "N"))
SHIFT_DRIVEN = (("fuel_supply", SHIFT_CONTROL, "fuel_supply", "1"),)


@dataclass(frozen=True)
class System:
    instances: Tuple[Instance, ...]
    bond: PowerBond
    connections: Tuple[Connection, ...] = ()
    driven: Tuple[Tuple[str, str, str, str], ...] = DRIVEN  # (run input, instance, variable, unit)

    def instance(self, name: str) -> Instance:
        return next(i for i in self.instances if i.name == name)

    @property
    def sampled(self) -> Tuple[Instance, ...]:
        return tuple(i for i in self.instances if i.sample_period is not None)


def fmu_parameters(scenario: Scenario, role: str) -> Dict[str, object]:
    """Values of the scenario's data set and overrides for the parameters of one FMU."""
    parameters = scenario.model_parameters
    coupling = scenario.coupling
    if role == SHIFT_CONTROL:
        setup = scenario.transmission
        return {"schedule_file": str(setup.schedule_file), "sample_period": setup.sample_period,
                "decision_delay": setup.decision_delay, "initial_fuel_supply": scenario.run.fuel_supply_at_start,
                "initial_gear": parameters.initial_gear,
                "initial_lockup_command": parameters.initial_lockup_engagement}
    values = {name: getattr(parameters, name) for name in side_parameters(parameters.__dict__, role)}
    if role == "engine":
        values.update(full_load_curve_file=parameters.full_load_curve_file,
                      converter_file=parameters.converter_file, initial_mode=parameters.initial_mode,
                      idle_speed=parameters.idle_speed, max_substep=coupling.engine_max_substep,
                      tolerance=coupling.integration_tolerance,
                      initial_lockup_engagement=parameters.initial_lockup_engagement,
                      initial_fuel_supply=scenario.run.fuel_supply_at_start)
    else:
        values.update(initial_speed=scenario.initial_speed, initial_gear=parameters.initial_gear,
                      max_substep=coupling.vehicle_max_substep, tolerance=coupling.integration_tolerance)
    return values


def scenario_system(scenario: Scenario) -> System:
    """The system a scenario runs: two FMUs, or three with an automatic transmission's shift control."""
    instances = [Instance("engine", "Engine", scenario.engine_fmu, fmu_parameters(scenario, "engine")),
                 Instance("vehicle", "Vehicle", scenario.vehicle_fmu, fmu_parameters(scenario, "vehicle"))]
    bond = PowerBond("engine", "vehicle", scenario.coupling.scheme)
    setup = scenario.transmission
    if setup is None:
        return System(tuple(instances), bond)
    instances.append(Instance(SHIFT_CONTROL, "ShiftControl", setup.shift_control_fmu,
                              fmu_parameters(scenario, SHIFT_CONTROL), setup.sample_period))
    return System(tuple(instances), bond, SHIFT_CONNECTIONS, DRIVEN + SHIFT_DRIVEN)
