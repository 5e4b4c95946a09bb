"""Algebraic equilibria of the model: stall, steady top speed, and the reducer matching rule (eq. 56).

Each equilibrium is the one the dynamics reach from below: the first root of the net torque
(or force) met when the state grows from zero, where it changes sign from + to −.
"""
import math
from typing import NamedTuple

from .converter import Converter
from .engine import FullLoadCurve
from .numerics import first_root_above
from .powertrain import EngineSide, Powertrain


class NoEquilibriumError(ValueError):
    """The model has no equilibrium of the requested kind (for example no torque at all)."""


def _upper_bracket(function, start: float, initial_width: float) -> float:
    """A point above `start` where `function` is negative, by doubling the search width."""
    width = initial_width
    for _ in range(60):
        if function(start + width) < 0.0:
            return start + width
        width *= 2.0
    raise NoEquilibriumError("net torque stays positive: no equilibrium")


def pump_equilibrium_speed(side: EngineSide, turbine_speed: float, fuel_supply: float) -> float:
    """Pump speed ω_p [rad/s] where M_r = M_p with the turbine held at `turbine_speed`.

    With the turbine at rest this is the stall point (docs/model.md, Initial state). Returns 0 when the engine
    cannot turn the pump at all (no positive net torque at ω_p = 0).
    """

    def net_torque(pump_speed: float) -> float:
        return side.pump_acceleration(pump_speed, turbine_speed, fuel_supply)

    if net_torque(0.0) <= 0.0:
        return 0.0
    upper = _upper_bracket(net_torque, 0.0, max(abs(turbine_speed), 100.0))
    root = first_root_above(net_torque, 0.0, upper, intervals=200)
    if root is None:  # pragma: no cover - the bracket guarantees a sign change
        raise NoEquilibriumError("no pump equilibrium found")
    return root


def stall_pump_speed(side: EngineSide, fuel_supply: float) -> float:
    """ω_p [rad/s] at stall: vehicle held, pump settled (M_e i_r η_r = M_p at i = 0)."""
    return pump_equilibrium_speed(side, 0.0, fuel_supply)


class SteadyState(NamedTuple):
    pump_speed: float    # rad/s
    vehicle_speed: float  # m/s


def steady_state(model: Powertrain, fuel_supply: float, grade_angle: float = 0.0,
                 speed_limit: float = 150.0) -> SteadyState:
    """The steady forward speed (v_max) with the pump in equilibrium at the matching turbine speed."""
    vehicle = model.vehicle_side
    turbine_speed_of = vehicle.driveline.turbine_speed

    def net_acceleration(speed: float) -> float:
        turbine_speed = turbine_speed_of(speed)
        pump_speed = pump_equilibrium_speed(model.engine_side, turbine_speed, fuel_supply)
        turbine_torque = model.engine_side.converter.torques(pump_speed, turbine_speed)[1]
        # a tiny positive speed gives the moving-vehicle force balance also at the start
        return vehicle.acceleration(max(speed, 1e-9), turbine_torque, grade_angle)

    speed = first_root_above(net_acceleration, 0.0, speed_limit, intervals=150, absolute_tolerance=1e-10)
    if speed is None:
        raise NoEquilibriumError(f"no steady forward speed below {speed_limit} m/s")
    turbine_speed = turbine_speed_of(speed)
    return SteadyState(pump_equilibrium_speed(model.engine_side, turbine_speed, fuel_supply), speed)


class EnginePoint(NamedTuple):
    speed: float   # rad/s
    torque: float  # N·m
    power: float   # W


def _maximum(function, lower: float, upper: float, intervals: int = 2000) -> float:
    """Location of the maximum of a smooth unimodal-near-the-top function on [lower, upper]."""
    step = (upper - lower) / intervals
    best = max(range(intervals + 1), key=lambda k: function(lower + k * step))
    a, b = lower + max(best - 1, 0) * step, lower + min(best + 1, intervals) * step
    golden = (math.sqrt(5.0) - 1.0) / 2.0
    for _ in range(100):
        c, d = b - golden * (b - a), a + golden * (b - a)
        if function(c) >= function(d):
            b = d
        else:
            a = c
    return 0.5 * (a + b)


def zero_torque_speed(full_load: FullLoadCurve, upper: float = 2000.0) -> float:
    """The governor end: first engine speed [rad/s] above the torque peak where M_full = 0."""
    peak = max_torque_point(full_load, upper).speed
    root = first_root_above(full_load.torque, peak, upper, intervals=2000)
    if root is None:
        raise NoEquilibriumError(f"full-load torque does not reach zero below {upper} rad/s")
    return root


def max_torque_point(full_load: FullLoadCurve, upper: float = 2000.0) -> EnginePoint:
    speed = _maximum(full_load.torque, 0.0, upper)
    torque = full_load.torque(speed)
    return EnginePoint(speed, torque, speed * torque)


def max_power_point(full_load: FullLoadCurve, upper: float = 2000.0) -> EnginePoint:
    speed = _maximum(lambda w: w * full_load.torque(w), 0.0, upper)
    torque = full_load.torque(speed)
    return EnginePoint(speed, torque, speed * torque)


def reducer_ratio_for_stall_speed(
    full_load: FullLoadCurve,
    converter: Converter,
    reducer_efficiency: float,
    stall_engine_speed: float,
    fuel_supply: float = 1.0,
) -> float:
    """i_r = ∛(λ_p(0) ρ D⁵ n_e² / (M_e η_r)) (eq. 56), n_e in rev/s: the reducer ratio that puts
    the stall point at engine speed `stall_engine_speed` [rad/s].

    From M_e i_r η_r = λ ρ D⁵ n_p² at i = 0 with n_p = n_e / i_r. The paper writes ω_e; with the
    rev/s reading of eq. (4) (docs/model.md, Torque converter) the speed here is n_e = ω_e/2π.
    """
    engine_torque = fuel_supply * full_load.torque(stall_engine_speed)
    if engine_torque <= 0.0:
        raise NoEquilibriumError(
            f"engine torque {engine_torque:.4g} N·m at {stall_engine_speed:.4g} rad/s: no stall point there"
        )
    lam = converter.pump_torque_coefficient(0.0)
    return (lam * converter.capacity * stall_engine_speed**2 / (engine_torque * reducer_efficiency)) ** (1.0 / 3.0)

