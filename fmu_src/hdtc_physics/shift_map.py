"""Acceleration-optimal shift lines from the steady-state dynamic factors (docs/transmission.md).

For each fuel supply φ and gear pair (k, k+1), the upshift speed is where the steady-state
dynamic factors of the two gears cross, D_ss,k(v) = D_ss,k+1(v): below it gear k pulls harder,
above it gear k+1 (the envelope of the paper's Figs. 8–9 over all gears). Where they do not
cross below gear k's speed limit (the engine at the speed where its full-load torque has fallen
to zero, the pump and turbine turning together), the upshift is at that limit. The downshift
line is `downshift_fraction` of the upshift line (hysteresis; a design choice, docs/model.md).
"""
from typing import List, Sequence

from .equilibrium import NoEquilibriumError
from .numerics import brent_root, first_root_above
from .powertrain import Powertrain
from .road_tests import steady_dynamic_factor
from .shift_control import ShiftSchedule

SCAN_STEP = 0.25  # m/s: the grid on which a crossing is bracketed before it is refined
DEFAULT_FUEL_SUPPLIES = (0.25, 0.5, 0.75, 1.0)


def engine_speed_limit(model: Powertrain) -> float:
    """ω_e [rad/s] where the full-load torque falls to zero above its maximum (the governed speed)."""
    full_load = model.engine_side.engine.full_load
    speeds = [5.0 * n for n in range(1, 801)]
    peak = max(speeds, key=full_load.torque)
    root = first_root_above(full_load.torque, peak, speeds[-1], intervals=400)
    if root is None:
        raise NoEquilibriumError(f"the full-load torque does not fall to zero below {speeds[-1]:g} rad/s")
    return root


def gear_speed_limit(model: Powertrain, gear: int) -> float:
    """The vehicle speed [m/s] at which, in `gear`, the turbine turns at the pump's speed with the
    engine at its speed limit."""
    turbine_speed = engine_speed_limit(model) / model.engine_side.reducer.ratio
    driveline = model.transmission.side(gear).driveline
    return turbine_speed / driveline.turbine_speed(1.0)


def dynamic_factor_curve(model: Powertrain, gear: int, fuel_supply: float, speeds: Sequence[float]) -> List[float]:
    """D_ss(v) of `gear` at the given speeds [1]."""
    in_gear = model.in_gear(gear)
    return [steady_dynamic_factor(in_gear, fuel_supply, v) for v in speeds]


def upshift_speed(model: Powertrain, gear: int, fuel_supply: float) -> float:
    """The speed [m/s] above which gear + 1 pulls at least as hard as `gear` (or gear's limit)."""
    lower, upper = model.in_gear(gear), model.in_gear(gear + 1)
    limit = gear_speed_limit(model, gear)

    def advantage(speed: float) -> float:
        return steady_dynamic_factor(lower, fuel_supply, speed) - steady_dynamic_factor(upper, fuel_supply, speed)

    count = max(2, int(limit / SCAN_STEP))
    previous_speed, previous = 0.0, advantage(0.0)
    for n in range(1, count + 1):
        speed = limit * n / count
        value = advantage(speed)
        if previous > 0.0 >= value:
            return brent_root(advantage, previous_speed, speed, absolute_tolerance=1e-9)
        previous_speed, previous = speed, value
    return limit


def shift_map(model: Powertrain, fuel_supplies: Sequence[float] = DEFAULT_FUEL_SUPPLIES,
              downshift_fraction: float = 0.8, min_time_in_gear: float = 1.0,
              kick_down_fuel_rise: float = 0.3) -> ShiftSchedule:
    """The acceleration-optimal schedule of a multi-speed `model` (`Powertrain.transmission`)."""
    count = model.transmission.count
    if count < 2:
        raise ValueError("a shift map needs at least two gears (gear_count >= 2)")
    upshift = tuple(tuple(upshift_speed(model, k, fuel) for fuel in fuel_supplies) for k in range(1, count))
    downshift = tuple(tuple(downshift_fraction * v for v in row) for row in upshift)
    return ShiftSchedule(tuple(fuel_supplies), upshift, downshift, min_time_in_gear, kick_down_fuel_rise)


def envelope_maximum(model: Powertrain, fuel_supply: float, points: int = 200) -> float:
    """The largest steady-state D of any gear at `fuel_supply`: the maximum of the envelope."""
    best = -float("inf")
    for gear in range(1, model.transmission.count + 1):
        limit = gear_speed_limit(model, gear)
        best = max(best, max(dynamic_factor_curve(model, gear, fuel_supply,
                                                  [limit * k / points for k in range(points + 1)])))
    return best
