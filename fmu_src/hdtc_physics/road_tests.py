"""Road-test figures (docs/vehicle-tests.md): standing start, kick-down elasticity, gradeability.

* From a run's series (either solver): the first times the speed reaches 100 km/h and the distance
  400 m and 1000 m, and the speeds then. Each crossing is found on the cubic Hermite through the
  two samples around it, from the values and their time derivatives (speed with acceleration,
  distance with speed): the error falls as the sample interval to the fourth power, so the 0.05 s
  grid gives the times to far better than 1e-4.
* From the model alone (algebraic steady states): the cruise fuel supply that holds a speed
  steady, the steady-state dynamic factor D_ss(v) with the pump in equilibrium at each speed, the
  gradeability curve (the steepest grade held at each steady speed: sin u + f cos u = D_ss(v)),
  and the steepest grade the car can move off on (the same at v = 0, the stall point).

The kick-down time (80 → 120 km/h) needs a run of its own, from the steady state at 80 km/h; the
harness runs it with the same solver and reads its crossing with `first_crossing`.
"""
from typing import List, NamedTuple, Optional, Sequence

from .equilibrium import NoEquilibriumError, pump_equilibrium_speed, steady_state, zero_torque_speed
from .lockup import static_locked_torque
from .numerics import NoRootError, brent_root, first_root_above, hermite
from .powertrain import Powertrain
from .road import exact_grade_percent

KMH = 1.0 / 3.6  # m/s per km/h
SPEED_100_KMH = 100.0 * KMH
SPEED_80_KMH = 80.0 * KMH
SPEED_120_KMH = 120.0 * KMH
DISTANCES = (400.0, 1000.0)  # m
CROSSING_ROUND_OFF = 1e-12  # relative: a level reached to this is reached


def first_crossing(time: Sequence[float], values: Sequence[float], rates: Sequence[float],
                   level: float) -> Optional[float]:
    """The first time [s] the sampled `values` (with time derivatives `rates`) reach `level` from
    below, to round-off (a run stopped by an event at the level may end a few ulps short of it);
    None if they never do. A series that starts at or above the level gives its first time."""
    reached = level - CROSSING_ROUND_OFF * abs(level)
    if values[0] >= reached:
        return float(time[0])
    for k in range(1, len(time)):
        if values[k] >= reached:
            h = time[k] - time[k - 1]
            y0, y1, d0, d1 = values[k - 1], values[k], rates[k - 1] * h, rates[k] * h
            if y1 <= level:
                return float(time[k])
            try:
                s = brent_root(lambda s: hermite(s, y0, y1, d0, d1) - level, 0.0, 1.0, absolute_tolerance=1e-14)
            except NoRootError:  # pragma: no cover - y0 < level <= y1 brackets a root
                s = (level - y0) / (y1 - y0)
            return float(time[k - 1] + s * h)
    return None


def value_at(time: Sequence[float], values: Sequence[float], rates: Sequence[float], at: float) -> float:
    """`values` at time `at` on the same cubic Hermite (at within the series)."""
    for k in range(1, len(time)):
        if time[k] >= at:
            h = time[k] - time[k - 1]
            return float(hermite((at - time[k - 1]) / h, values[k - 1], values[k], rates[k - 1] * h, rates[k] * h))
    return float(values[-1])


def standing_start(time, speed, acceleration, distance) -> dict:
    """time_0_100_kmh, time_0_400_m, speed_at_400_m, time_0_1000_m, speed_at_1000_m (None where not
    reached, and all None for a run that does not start at rest: they describe a standing start)
    from a run's samples."""
    names = ["time_0_100_kmh"] + [f"{kind}_{metres:.0f}_m" for metres in DISTANCES for kind in ("time_0", "speed_at")]
    if speed[0] != 0.0:
        return dict.fromkeys(names)
    figures = {"time_0_100_kmh": first_crossing(time, speed, acceleration, SPEED_100_KMH)}
    for metres in DISTANCES:
        at = first_crossing(time, distance, speed, metres)
        figures[f"time_0_{metres:.0f}_m"] = at
        figures[f"speed_at_{metres:.0f}_m"] = None if at is None else value_at(time, speed, acceleration, at)
    return figures


# -- algebraic steady states --------------------------------------------------------------------------
def steady_turbine_torque(model: Powertrain, fuel_supply: float, speed: float, locked: bool = False) -> float:
    """M_T [N·m] with the pump in equilibrium against the turbine at the speed v [m/s] (`locked`:
    with the lock-up clutch stuck, the pump at the turbine's speed)."""
    turbine_speed = model.vehicle_side.driveline.turbine_speed(speed)
    if locked:
        return static_locked_torque(model.engine_side, turbine_speed, fuel_supply)
    pump_speed = pump_equilibrium_speed(model.engine_side, turbine_speed, fuel_supply)
    return model.engine_side.converter.torques(pump_speed, turbine_speed)[1]


def steady_dynamic_factor(model: Powertrain, fuel_supply: float, speed: float) -> float:
    """D_ss(v) = (F_o − R_v)/(m g) with the pump in equilibrium at that speed [1]."""
    return model.vehicle_side.dynamic_factor(speed, steady_turbine_torque(model, fuel_supply, speed))


def cruise_fuel_supply(model: Powertrain, speed: float, grade_angle: float = 0.0, brake_force: float = 0.0,
                       locked: bool = False) -> float:
    """The fuel supply φ that holds `speed` [m/s] steady on the grade (and against the brake force):
    pump and vehicle in equilibrium (`locked`: the lock-up clutch stuck); NoEquilibriumError if no
    φ in [0, 1] does."""
    vehicle = model.vehicle_side

    def net_acceleration(fuel: float) -> float:
        return vehicle.acceleration(speed, steady_turbine_torque(model, fuel, speed, locked), grade_angle,
                                    brake_force)

    if net_acceleration(1.0) < 0.0:
        raise NoEquilibriumError(f"full fuel cannot hold {speed / KMH:.4g} km/h on this road")
    if net_acceleration(0.0) > 0.0:
        raise NoEquilibriumError(f"the car speeds up beyond {speed / KMH:.4g} km/h with no fuel (downhill)")
    return brent_root(net_acceleration, 0.0, 1.0, absolute_tolerance=1e-13)


class GradePoint(NamedTuple):
    speed: float            # m/s
    dynamic_factor: float   # D_ss(v) [1]
    grade_percent: float    # 100 tan u, the steepest grade held at that steady speed


def gradeability(model: Powertrain, fuel_supply: float, speeds: Sequence[float], schedule=None) -> List[GradePoint]:
    """The gradeability curve: at each steady speed, D_ss(v) and the grade it holds (with a shift
    schedule, in the gear that holds the steepest: the envelope over the gears)."""
    f = model.vehicle_side.rolling_resistance_coefficient
    candidates = gears(model, schedule)
    points = []
    for speed in speeds:
        d = max(steady_dynamic_factor(candidate, fuel_supply, speed) for candidate in candidates)
        points.append(GradePoint(speed, d, exact_grade_percent(d, f)))
    return points


def max_start_grade_percent(model: Powertrain, fuel_supply: float) -> float:
    """The steepest grade (100 tan u) the car can move off on from rest at this fuel supply: the
    stall tractive force equals m g (sin u + f cos u)."""
    return gradeability(model, fuel_supply, [0.0])[0].grade_percent


def gears(model: Powertrain, schedule) -> List[Powertrain]:
    """The powertrain in each gear a run can use: every gear with a shift schedule, else the one
    engaged (a gear that no controller changes is held)."""
    if schedule is None or model.transmission is None:
        return [model]
    return [model.in_gear(k) for k in range(1, model.transmission.count + 1)]


def cruise_gear(model: Powertrain, speed: float, grade_angle: float = 0.0, schedule=None) -> Powertrain:
    """The powertrain in the gear it cruises at `speed` in: with a shift schedule, the highest gear
    whose cruise fuel holds the speed and keeps it above that gear's downshift line; without one,
    the gear engaged."""
    if schedule is None or model.transmission is None:
        return model
    for gear in range(model.transmission.count, 1, -1):
        candidate = model.in_gear(gear)
        try:
            fuel = cruise_fuel_supply(candidate, speed, grade_angle)
        except NoEquilibriumError:
            continue
        if speed >= schedule.downshift_speed(gear - 1, fuel):
            return candidate
    return model.in_gear(1)


def top_speed(model: Powertrain, fuel_supply: float, grade_angle: float = 0.0, schedule=None) -> float:
    """The highest steady speed [m/s] in any gear the run can use (NoEquilibriumError if none)."""
    speeds = []
    for candidate in gears(model, schedule):
        try:
            speeds.append(steady_state(candidate, fuel_supply, grade_angle).vehicle_speed)
        except NoEquilibriumError:
            pass
    if not speeds:
        raise NoEquilibriumError(f"no steady speed at fuel supply {fuel_supply:g} in any gear")
    return max(speeds)


def locked_top_speed(model: Powertrain, fuel_supply: float, grade_angle: float = 0.0) -> float:
    """The steady speed [m/s] in the engaged gear with the lock-up clutch stuck: the first speed,
    rising from rest, where the engine's torque through the driveline meets the road loads."""
    vehicle = model.vehicle_side
    turbine_per_speed = vehicle.driveline.turbine_speed(1.0)
    limit = zero_torque_speed(model.engine_side.engine.full_load) / model.engine_side.reducer.ratio

    def net_acceleration(speed: float) -> float:
        return vehicle.acceleration(speed, steady_turbine_torque(model, fuel_supply, speed, True), grade_angle)

    speed = first_root_above(net_acceleration, 0.1, limit / turbine_per_speed)
    if speed is None:
        raise NoEquilibriumError(f"no steady speed locked at fuel supply {fuel_supply:g}")
    return speed


def model_figures(model: Powertrain, fuel_supply: float, grade_angle: float = 0.0, schedule=None) -> dict:
    """The figures that need no run: cruise_fuel_supply_80_kmh (in the gear it cruises in; None
    where no fuel supply holds 80 km/h on the road) and max_start_grade_percent (in the gear it
    moves off in: gear 1 with a shift schedule)."""
    try:
        cruise = cruise_fuel_supply(cruise_gear(model, SPEED_80_KMH, grade_angle, schedule), SPEED_80_KMH,
                                    grade_angle)
    except NoEquilibriumError:
        cruise = None
    start = model.in_gear(1) if schedule is not None and model.transmission is not None else model
    return {"cruise_fuel_supply_80_kmh": cruise, "max_start_grade_percent": max_start_grade_percent(start, fuel_supply)}
