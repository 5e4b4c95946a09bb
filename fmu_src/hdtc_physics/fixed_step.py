"""A monolithic fixed-step RK4 solve in pure Python: the benchmarks' baseline (docs/benchmarks.md).

The same `Powertrain` right-hand side as the reference and the FMUs, one classical RK4 step of
`step` seconds at a time (`stepping.advance_powertrain`), with the run's input events and its
steady-state stop tested at every recorded sample. What a user would write without FMUs.
"""
import time as wallclock

import numpy as np

from .assembly import initial_pump_speed
from .metrics import compute_metrics
from .powertrain import Powertrain
from .outputs import SERIES_NAMES
from .reference import ReferenceResult, sample_row
from .run import RunSettings
from .stepping import advance_powertrain


def solve_fixed_step(model: Powertrain, settings: RunSettings, *, initial_mode: str, idle_speed: float,
                     step: float = 1e-3, record_every: int = 10) -> ReferenceResult:
    started = wallclock.perf_counter()
    inputs = settings.inputs_at(0.0)
    vehicle_speed = settings.initial_speed
    turbine_speed = model.vehicle_side.driveline.turbine_speed(vehicle_speed)
    pump_speed = initial_pump_speed(model.engine_side, initial_mode, idle_speed, inputs[0], turbine_speed)
    event_steps = {int(round(e.time / step)) for e in settings.sorted_events}
    steps = int(round(settings.max_time / step))
    distance = 0.0
    rows = [sample_row(model, 0.0, (pump_speed, vehicle_speed, distance), inputs)]
    steady = False
    k = 0
    while k < steps and not steady:
        new_pump_speed, new_vehicle_speed = advance_powertrain(model, pump_speed, vehicle_speed, *inputs, step)
        distance += 0.5 * (vehicle_speed + new_vehicle_speed) * step
        pump_speed, vehicle_speed = new_pump_speed, new_vehicle_speed
        k += 1
        if k in event_steps:
            inputs = settings.inputs_at(k * step)
        if k % record_every == 0 or k == steps:
            pump_acceleration, acceleration = model.derivatives(pump_speed, vehicle_speed, *inputs)
            steady = settings.is_steady(k * step, acceleration, pump_acceleration)
            rows.append(sample_row(model, k * step, (pump_speed, vehicle_speed, distance), inputs))
    series = {name: np.array([row[j] for row in rows]) for j, name in enumerate(SERIES_NAMES)}
    vehicle = model.vehicle_side
    metrics = compute_metrics(series, rolling_resistance_coefficient=vehicle.rolling_resistance_coefficient,
                              rotating_mass_coefficient=vehicle.rotating_mass_coefficient, gravity=vehicle.gravity)
    return ReferenceResult(series, metrics, steady, k * step, wallclock.perf_counter() - started,
                           f"RK4 {step:g} s", 4 * k)
