"""Building the model objects from parameters named as in `parameters.PARAMETERS`.

The Engine FMU calls `make_engine_side` with its own parameters, the Vehicle FMU
`make_vehicle_side`, the reference solver `make_powertrain` with a whole data set, so all three
assemble the same physics the same way.
"""
from dataclasses import asdict

from .converter import Converter, ConverterCharacteristic
from .data import PowertrainData
from .driveline import Driveline
from .engine import Engine, FullLoadCurve, Reducer, primary_inertia
from .parameters import PARAMETERS, ParameterError
from .powertrain import EngineSide, Powertrain, VehicleSide
from .equilibrium import pump_equilibrium_speed

REGULARISATION_CHECK_POINTS = 200


def check_converter(converter: Converter, where: str = "coupling_start_speed_ratio") -> None:
    """The regularised characteristic must stay physical: i_c within the data, λ ≥ 0, k·i ≤ 1."""
    i_c = converter.coupling_start_speed_ratio
    valid = converter.characteristic.valid_speed_ratio
    if i_c > valid:
        raise ParameterError(
            f"{where} = {i_c:g}: must be <= {valid:g}, the highest speed ratio of the converter data "
            f"({converter.characteristic.source})"
        )
    for n in range(1, REGULARISATION_CHECK_POINTS + 1):
        i = i_c + (1.0 - i_c) * n / REGULARISATION_CHECK_POINTS
        lam, k = converter.pump_torque_coefficient(i), converter.torque_ratio(i)
        if lam < -1e-12 or k * i > 1.0 + 1e-12:
            raise ParameterError(
                f"{where} = {i_c:g}: the coupling region gives lambda = {lam:.4g}, k*i = {k * i:.4g} at "
                f"i = {i:.4g}; choose another i_c (lambda must stay >= 0 and k*i <= 1)"
            )


def make_engine_side(
    full_load: FullLoadCurve,
    characteristic: ConverterCharacteristic,
    *,
    friction_torque: float,
    flywheel_inertia: float,
    reducer_ratio: float,
    reducer_efficiency: float,
    active_diameter: float,
    fluid_density: float,
    coupling_start_speed_ratio: float,
    pump_inertia: float,
) -> EngineSide:
    reducer = Reducer(reducer_ratio, reducer_efficiency)
    converter = Converter(characteristic, fluid_density, active_diameter, coupling_start_speed_ratio)
    check_converter(converter)
    return EngineSide(
        engine=Engine(full_load, friction_torque),
        reducer=reducer,
        converter=converter,
        inertia=primary_inertia(pump_inertia, flywheel_inertia, reducer),
    )


def make_vehicle_side(
    *,
    mass: float,
    wheel_radius: float,
    rolling_resistance_coefficient: float,
    aero_drag_factor: float,
    gravity: float,
    rotating_mass: str,
    planetary_ratio: float,
    planetary_efficiency: float,
    final_drive_ratio: float,
    final_drive_efficiency: float,
    turbine_inertia: float,
    transmission_inertia: float,
    wheels_inertia: float,
) -> VehicleSide:
    driveline = Driveline(
        planetary_ratio=planetary_ratio,
        planetary_efficiency=planetary_efficiency,
        final_drive_ratio=final_drive_ratio,
        final_drive_efficiency=final_drive_efficiency,
        wheel_radius=wheel_radius,
        turbine_inertia=turbine_inertia,
        transmission_inertia=transmission_inertia,
        wheels_inertia=wheels_inertia,
    )
    return VehicleSide(
        mass=mass,
        gravity=gravity,
        rolling_resistance_coefficient=rolling_resistance_coefficient,
        aero_drag_factor=aero_drag_factor,
        driveline=driveline,
        rotating_mass_coefficient=driveline.rotating_mass_coefficient(mass, rotating_mass),
    )


def side_parameters(values: dict, side: str) -> dict:
    """The scalar model parameters of one side ("engine"/"vehicle"), without files and initial state."""
    return {
        spec.name: values[spec.name]
        for spec in PARAMETERS
        if spec.side == side and spec.unit != "path" and spec.section != "initial_state"
    }


def make_powertrain(data: PowertrainData) -> Powertrain:
    values = asdict(data.parameters)
    return Powertrain(
        make_engine_side(data.full_load, data.characteristic, **side_parameters(values, "engine")),
        make_vehicle_side(**side_parameters(values, "vehicle")),
    )


def initial_pump_speed(
    side: EngineSide, mode: str, idle_speed: float, fuel_supply: float, turbine_speed: float = 0.0
) -> float:
    """ω_p [rad/s] at t = 0 (MODEL.md 2.5): "stall" settles the pump with the turbine held at
    `turbine_speed` at the run's fuel setting; "idle" puts the engine at `idle_speed` [rad/s]."""
    if mode == "stall":
        return pump_equilibrium_speed(side, turbine_speed, fuel_supply)
    if mode == "idle":
        return idle_speed / side.reducer.ratio
    raise ParameterError(f'initial_mode = {mode!r}: must be "stall" or "idle"')
