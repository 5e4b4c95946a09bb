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
from .gearset import ShiftSettings, Transmission
from .lockup import LockupClutch
from .parameters import MAX_GEARS, PARAMETERS, ParameterError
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
    lockup_torque_capacity: float = 0.0,
    lockup_engage_time: float = 0.5,
) -> EngineSide:
    reducer = Reducer(reducer_ratio, reducer_efficiency)
    converter = Converter(characteristic, fluid_density, active_diameter, coupling_start_speed_ratio)
    check_converter(converter)
    return EngineSide(
        engine=Engine(full_load, friction_torque),
        reducer=reducer,
        converter=converter,
        inertia=primary_inertia(pump_inertia, flywheel_inertia, reducer),
        lockup=LockupClutch(lockup_torque_capacity, lockup_engage_time),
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


def make_transmission(*, planetary_ratio: float, planetary_efficiency: float, gear_count: int,
                      upshift_torque_rise: float, downshift_torque_dip: float, shift_min_torque: float,
                      **others) -> Transmission:
    """The vehicle in each of its gears (gear 1 the planetary ratio, gears 2..N `gear_ratio_k`), and
    the shift. Ratios must fall from gear to gear (an automatic's gears, lowest first)."""
    gears = [(planetary_ratio, planetary_efficiency)] + [
        (others.pop(f"gear_ratio_{k}"), others.pop(f"gear_efficiency_{k}")) for k in range(2, MAX_GEARS + 1)]
    gears = gears[:gear_count]
    for k in range(1, len(gears)):
        if gears[k][0] >= gears[k - 1][0]:
            below = "planetary_ratio" if k == 1 else f"gear_ratio_{k}"
            raise ParameterError(f"gear_ratio_{k + 1} = {gears[k][0]:g}: must be below {below} = "
                                 f"{gears[k - 1][0]:g} (the gears' ratios fall from gear 1 to gear {gear_count})")
    sides = tuple(make_vehicle_side(planetary_ratio=ratio, planetary_efficiency=efficiency, **others)
                  for ratio, efficiency in gears)
    driveline = sides[0].driveline
    return Transmission(
        gears=sides,
        output_rotating_mass_coefficient=driveline.output_rotating_mass_coefficient(others["mass"],
                                                                                    others["rotating_mass"]),
        turbine_inertia=driveline.turbine_inertia,
        shift=ShiftSettings(upshift_torque_rise, downshift_torque_dip, shift_min_torque),
    )


def side_parameters(values: dict, side: str) -> dict:
    """The scalar model parameters of one side ("engine"/"vehicle"), without files and initial state."""
    return {
        spec.name: values[spec.name]
        for spec in PARAMETERS
        if spec.side == side and spec.unit != "path" and spec.section != "initial_state"
    }


def make_powertrain(data: PowertrainData) -> Powertrain:
    """The monolithic model of a data set, in its initial gear (`Powertrain.in_gear` for another)."""
    values = asdict(data.parameters)
    transmission = make_transmission(**side_parameters(values, "vehicle"))
    if values["initial_gear"] > transmission.count:
        raise ParameterError(f"initial_gear = {values['initial_gear']}: must be <= gear_count = {transmission.count}")
    gear = values["initial_gear"]
    return Powertrain(make_engine_side(data.full_load, data.characteristic, **side_parameters(values, "engine")),
                      transmission.side(gear), transmission, gear)


def initial_pump_speed(
    side: EngineSide, mode: str, idle_speed: float, fuel_supply: float, turbine_speed: float = 0.0
) -> float:
    """ω_p [rad/s] at t = 0 (docs/model.md, Initial state): "stall" settles the pump with the turbine held at
    `turbine_speed` at the run's fuel setting; "idle" puts the engine at `idle_speed` [rad/s]."""
    if mode == "stall":
        return pump_equilibrium_speed(side, turbine_speed, fuel_supply)
    if mode == "idle":
        return idle_speed / side.reducer.ratio
    raise ParameterError(f'initial_mode = {mode!r}: must be "stall" or "idle"')
