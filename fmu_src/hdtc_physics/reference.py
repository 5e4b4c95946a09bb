"""Monolithic reference: the two-state model integrated by scipy's `solve_ivp` at tight tolerance.

The same `Powertrain.derivatives` the FMUs split between them, integrated in one piece with an
implicit or automatic-stiffness method (LSODA by default, Radau as the cross-check), dense output,
input events as segment boundaries, standstill as a state machine (the vehicle stops when v
crosses zero and rolling resistance can hold it, and breaks away when it no longer can), and the
steady-state stop of `RunSettings`. Distance is integrated as a third state.
"""
import time as wallclock
import warnings
from dataclasses import dataclass
from typing import Callable, Dict, List, Optional

import numpy as np
from scipy.integrate import solve_ivp

from .assembly import initial_pump_speed
from .metrics import compute_metrics
from .outputs import SERIES_NAMES
from .powertrain import Powertrain
from .run import RunSettings

PROGRESS_EVERY = 256
MAX_EVALUATIONS = 5_000_000  # of the right-hand side per run: a plausible run takes < 100 000
STOP_SPEED = 1e-12  # m/s: how far v must pass through zero for the stop event (then v is set to 0)


@dataclass
class ReferenceResult:
    series: Dict[str, np.ndarray]
    metrics: dict
    steady_state_reached: bool
    end_time: float
    wall_time: float
    solver: str
    function_evaluations: int


def sample_row(model: Powertrain, t: float, state, inputs: tuple) -> tuple:
    engine, vehicle = model.outputs(float(state[0]), float(state[1]), *inputs)
    return (
        t, *inputs, vehicle.speed, vehicle.acceleration, vehicle.dynamic_factor,
        vehicle.tractive_force, vehicle.aero_drag, float(state[2]), vehicle.turbine_speed,
        engine.turbine_torque, engine.pump_speed, engine.engine_speed, engine.engine_torque,
        engine.pump_torque, engine.speed_ratio, engine.torque_ratio, engine.converter_efficiency,
        engine.pump_acceleration,
    )


def solve_reference(
    model: Powertrain,
    settings: RunSettings,
    *,
    initial_mode: str,
    idle_speed: float,
    method: str = "LSODA",
    rtol: float = 1e-10,
    atol: float = 1e-9,
    progress: Optional[Callable[[float, float, float], None]] = None,
) -> ReferenceResult:
    """Integrate one run; returns its series (the columns of `outputs.SERIES_COLUMNS`) and metrics.
    `progress(t, dv/dt, dω_p/dt)` is called every PROGRESS_EVERY evaluations of the right-hand side."""
    started = wallclock.perf_counter()
    vehicle = model.vehicle_side
    inputs = settings.inputs_at(0.0)
    turbine_speed0 = vehicle.driveline.turbine_speed(settings.initial_speed)
    pump_speed0 = initial_pump_speed(model.engine_side, initial_mode, idle_speed, settings.fuel_supply_at_start,
                                     turbine_speed0)
    state = np.array([pump_speed0, settings.initial_speed, 0.0])
    boundaries = [0.0, *settings.segment_times(), settings.max_time]
    interval = settings.output_interval
    rows: List[tuple] = []
    evaluations = 0
    steady = False
    t = 0.0
    next_output = 0  # index k of the next output time k·interval

    def emit_until(solution, end: float, inclusive: bool):
        nonlocal next_output
        while True:
            t_out = next_output * interval
            if t_out > end + 1e-12 or (not inclusive and t_out >= end - 1e-12):
                return
            rows.append(sample_row(model, t_out, solution(t_out), inputs))
            next_output += 1

    segment = 0
    broke_away = False
    calls = [0]
    stopped = False
    while t < settings.max_time and not stopped:
        while boundaries[segment + 1] <= t:
            segment += 1
        end = boundaries[segment + 1]
        inputs = settings.inputs_at(t)
        motion = _motion(model, state, inputs, broke_away)
        broke_away = False

        def rhs(t, y, inputs=inputs, motion=motion):
            if motion == 0:
                pump_acceleration, acceleration = model.engine_side.pump_acceleration(y[0], 0.0, inputs[0]), 0.0
            else:
                pump_acceleration, acceleration = model.derivatives(y[0], y[1], *inputs)
            calls[0] += 1
            if calls[0] % PROGRESS_EVERY == 0:
                if calls[0] > MAX_EVALUATIONS:
                    raise ArithmeticError(f"no progress: {MAX_EVALUATIONS:,} evaluations of the model by "
                                          f"t = {t:.6g} s (the model is too stiff for the solver there)")
                if progress is not None:
                    progress(t, acceleration, pump_acceleration)
            return [pump_acceleration, acceleration, y[1] if motion else 0.0]

        events = [_motion_event(model, inputs, motion)]
        if settings.stop_speed is not None:
            events.append(_speed_event(settings.stop_speed))
        steady_event = None
        if settings.stop_on_steady_state and end > settings.earliest_stop:
            steady_event = _steady_event(model, settings, inputs)
        # the steady test only counts from the earliest stop time on: integrate up to it first
        stop_from = max(t, settings.earliest_stop) if steady_event else end
        if steady_event and t < stop_from < end:
            end_first = stop_from
        else:
            end_first = end
            if steady_event:
                events.append(steady_event)
        with warnings.catch_warnings():  # LSODA warns of repeated failures: the status below says so
            warnings.simplefilter("ignore")
            solution = solve_ivp(rhs, (t, end_first), state, method=method, rtol=rtol, atol=atol,
                                 dense_output=True, events=events)
        evaluations += solution.nfev
        if solution.status < 0:
            raise ArithmeticError(f"at t = {float(solution.t[-1]):.6g} s: {solution.message}")
        t_end = float(solution.t[-1])
        emit_until(solution.sol, t_end, inclusive=False)
        state = solution.y[:, -1].copy()
        if solution.status == 1:  # an event ended the segment
            fired = next(event for event, times in zip(events, solution.t_events) if times.size)
            if fired is events[0]:  # stop or breakaway
                state[1] = 0.0
                broke_away = motion == 0
            else:  # steady, or the stop speed reached
                steady = fired is steady_event
                stopped = True
        elif steady_event and end_first < end:
            pump_acceleration, acceleration = model.derivatives(state[0], state[1], *inputs)
            steady = stopped = settings.is_steady(t_end, acceleration, pump_acceleration)
        t = t_end
    rows.append(sample_row(model, t, state, inputs))
    series = {name: np.array([row[k] for row in rows]) for k, name in enumerate(SERIES_NAMES)}
    metrics = compute_metrics(
        series,
        rolling_resistance_coefficient=vehicle.rolling_resistance_coefficient,
        rotating_mass_coefficient=vehicle.rotating_mass_coefficient,
        gravity=vehicle.gravity,
    )
    return ReferenceResult(series, metrics, steady, t, wallclock.perf_counter() - started, method, evaluations)


def _motion(model: Powertrain, state, inputs: tuple, broke_away: bool) -> int:
    """+1/−1 moving forward/backward, 0 held at rest by rolling resistance and brake.

    Just after a breakaway event the margin is zero to solver precision: the car moves off in
    the direction with the larger excess drive."""
    if state[1] != 0.0:
        return 1 if state[1] > 0.0 else -1
    turbine_torque = model.engine_side.converter.torques(state[0], 0.0)[1]
    vehicle = model.vehicle_side
    if broke_away or not vehicle.holds_at_rest(turbine_torque, inputs[1], inputs[2]):
        return vehicle.breakaway_direction(turbine_torque, inputs[1], inputs[2])
    return 0


def _motion_event(model: Powertrain, inputs: tuple, motion: int):
    """Terminal event: v passes through zero while moving, or the car at rest breaks away."""
    if motion == 0:
        def breakaway(_t, y):
            turbine_torque = model.engine_side.converter.torques(y[0], 0.0)[1]
            return model.vehicle_side.breakaway_margin(turbine_torque, inputs[1], inputs[2])

        breakaway.terminal, breakaway.direction = True, 1.0
        return breakaway

    def stops(_t, y):
        # zero when v has come back through 0 by STOP_SPEED: starting exactly at v = 0 (after a
        # breakaway or a stop) must not count as a crossing
        return motion * y[1] + STOP_SPEED

    stops.terminal, stops.direction = True, -1.0
    return stops


def _speed_event(stop_speed: float):
    """Terminal event: the speed reaches `stop_speed` from below."""
    def reached(_t, y):
        return y[1] - stop_speed

    reached.terminal, reached.direction = True, 1.0
    return reached


def _steady_event(model: Powertrain, settings: RunSettings, inputs: tuple):
    def steadiness(_t, y):
        pump_acceleration, acceleration = model.derivatives(y[0], y[1], *inputs)
        return settings.steadiness(acceleration, pump_acceleration)

    steadiness.terminal, steadiness.direction = True, -1.0
    return steadiness
