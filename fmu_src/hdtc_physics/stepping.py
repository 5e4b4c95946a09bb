"""Advancing each side over one communication step with RK4 sub-steps.

The FMUs call these; the fixed-step monolithic baseline calls `advance_powertrain`. The inputs a
side receives are held or ramped over the step as the co-simulation interface defines them:

* engine side: turbine speed ω_T(t) = ω_T0 + α (t − t0) (α = 0: zero-order hold);
* vehicle side: turbine torque M_T(t) = M_T0 + J (ω_T(t) − ω_T0) + R (t − t0), where J = ∂M_T/∂ω_T
  and R = ∂M_T/∂ω_p · dω_p/dt come from the engine (J = R = 0: zero-order hold).
"""
from typing import Tuple

from .numerics import rk4_step, substep_count
from .powertrain import EngineSide, Powertrain, VehicleSide


def advance_engine(
    side: EngineSide,
    pump_speed: float,
    turbine_speed: float,
    turbine_acceleration: float,
    fuel_supply: float,
    step: float,
    max_substep: float,
) -> float:
    """Pump speed ω_p [rad/s] at the end of a step of length `step` [s]."""
    rate_of = side.pump_acceleration

    def rate(elapsed: float, omega_p: float) -> float:
        return rate_of(omega_p, turbine_speed + turbine_acceleration * elapsed, fuel_supply)

    n = substep_count(step, max_substep)
    h = step / n
    for k in range(n):
        pump_speed = rk4_step(rate, k * h, pump_speed, h)[0]
    return pump_speed


def advance_vehicle(
    side: VehicleSide,
    speed: float,
    distance: float,
    turbine_torque: float,
    torque_by_turbine_speed: float,
    torque_rate: float,
    grade_angle: float,
    brake_force: float,
    step: float,
    max_substep: float,
) -> Tuple[float, float]:
    """(v [m/s], travelled distance [m]) at the end of a step.

    A sub-step in which v changes sign ends at rest when rolling resistance can hold the car
    there (MODEL.md 2.4): the vehicle stops instead of creeping backwards.
    """
    turbine_speed_of = side.driveline.turbine_speed
    acceleration_of = side.acceleration
    turbine_speed_start = turbine_speed_of(speed)

    def torque_at(elapsed: float, v: float) -> float:
        return (
            turbine_torque
            + torque_by_turbine_speed * (turbine_speed_of(v) - turbine_speed_start)
            + torque_rate * elapsed
        )

    def rate(elapsed: float, v: float) -> float:
        return acceleration_of(v, torque_at(elapsed, v), grade_angle, brake_force)

    n = substep_count(step, max_substep)
    h = step / n
    for k in range(n):
        new_speed, mean_speed = rk4_step(rate, k * h, speed, h)
        if speed != 0.0 and new_speed * speed < 0.0 and side.holds_at_rest(
            torque_at((k + 1) * h, 0.0), grade_angle, brake_force
        ):
            new_speed = 0.0
        distance += mean_speed * h
        speed = new_speed
    return speed, distance


def advance_powertrain(
    model: Powertrain,
    pump_speed: float,
    vehicle_speed: float,
    fuel_supply: float,
    grade_angle: float,
    brake_force: float,
    step: float,
) -> Tuple[float, float]:
    """One classical RK4 step of the monolithic two-state model (the fixed-step baseline)."""
    derivatives = model.derivatives
    half = 0.5 * step
    inputs = (fuel_supply, grade_angle, brake_force)
    a1, b1 = derivatives(pump_speed, vehicle_speed, *inputs)
    a2, b2 = derivatives(pump_speed + half * a1, vehicle_speed + half * b1, *inputs)
    a3, b3 = derivatives(pump_speed + half * a2, vehicle_speed + half * b2, *inputs)
    a4, b4 = derivatives(pump_speed + step * a3, vehicle_speed + step * b3, *inputs)
    new_pump_speed = pump_speed + step * (a1 + 2.0 * a2 + 2.0 * a3 + a4) / 6.0
    new_vehicle_speed = vehicle_speed + step * (b1 + 2.0 * b2 + 2.0 * b3 + b4) / 6.0
    if vehicle_speed != 0.0 and new_vehicle_speed * vehicle_speed < 0.0:
        turbine_torque = model.engine_side.converter.torques(new_pump_speed, 0.0)[1]
        if model.vehicle_side.holds_at_rest(turbine_torque, grade_angle, brake_force):
            new_vehicle_speed = 0.0
    return new_pump_speed, new_vehicle_speed
