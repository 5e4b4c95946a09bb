"""Monolithic reference: the two-state model integrated by scipy's `solve_ivp` at tight tolerance.

The same `Powertrain.derivatives` the FMUs split between them, integrated in one piece with an
implicit or automatic-stiffness method (LSODA by default, Radau as the cross-check), dense output,
input events as segment boundaries, standstill as a state machine (the vehicle stops when v
crosses zero and rolling resistance can hold it, and breaks away when it no longer can), and the
steady-state stop of `RunSettings`. Distance is integrated as a third state.

With an automatic transmission the run is hybrid (TRANSMISSION.md §5): the shift controller's
samples on the dense output, and the inertia phase of each shift as its own segment with the
turbine speed and the clutch heat as states, ended by the synchronisation event. The lock-up
clutch (§3) adds its modes to the tied segments: its engagement is piecewise linear in time
(a segment ends where it reaches the command), slipping it ends at the zero of the slip
(stick, or slip on the other way where it cannot hold), stuck at the instant the torque it must
hold exceeds its capacity (release); stuck, ω_p = c v and the engine's inertia J1 rides on the
turbine (`VehicleSide.acceleration` with added inertia).
"""
import math
import time as wallclock
import warnings
from dataclasses import dataclass, field
from typing import Callable, Dict, List, Optional

import numpy as np
from scipy.integrate import solve_ivp

from .assembly import initial_pump_speed
from .lockup import LockupClutch, holding_torque, release_direction, slipping, static_locked_torque
from .metrics import compute_metrics, segment_times
from .outputs import SERIES_NAMES
from .powertrain import Powertrain
from .run import RunSettings
from .shift_control import ShiftController, initial_controller_state

PROGRESS_EVERY = 256
MAX_EVALUATIONS = 5_000_000  # of the right-hand side per run: a plausible run takes < 100 000
STOP_SPEED = 1e-12  # m/s: how far v must pass through zero for the stop event (then v is set to 0)
SAMPLE_TOLERANCE = 1e-9  # s: a controller sample this close to a segment's end belongs to the next segment
STEP_ROW_SPACING = 1e-3  # the solver's steps as rows at most this fraction of the output interval apart


@dataclass
class ReferenceResult:
    series: Dict[str, np.ndarray]
    metrics: dict
    steady_state_reached: bool
    end_time: float
    wall_time: float
    solver: str
    function_evaluations: int
    shifts: List[dict] = field(default_factory=list)
    lockups: List[dict] = field(default_factory=list)  # {time, event: "lock" or "release"}


def _row(t: float, inputs: tuple, vehicle, distance: float, engine, turbine_torque: float, pump_speed: float,
         pump_acceleration: float, gear: int, shifting: bool, clutch_heat: float, engagement: float) -> tuple:
    """One row of the series, in the order of `outputs.SERIES_NAMES`."""
    return (
        t, *inputs, vehicle.speed, vehicle.acceleration, vehicle.dynamic_factor,
        vehicle.tractive_force, vehicle.aero_drag, distance, vehicle.turbine_speed,
        turbine_torque, pump_speed, engine.engine_speed, engine.engine_torque,
        engine.pump_torque, engine.speed_ratio, engine.torque_ratio, engine.converter_efficiency,
        pump_acceleration, float(gear), 1.0 if shifting else 0.0, clutch_heat, engagement,
        pump_speed - vehicle.turbine_speed,
    )


def sample_row(model: Powertrain, t: float, state, inputs: tuple, clutch_heat: float = 0.0,
               lockup: Optional["_Lockup"] = None) -> tuple:
    """A row of the series with the turbine tied in `model.gear`; `state` = (ω_p, v, distance)."""
    if lockup is not None and not lockup.open:
        return _lockup_row(model, t, state, inputs, clutch_heat, lockup)
    engine, vehicle = model.outputs(float(state[0]), float(state[1]), *inputs)
    return _row(t, inputs, vehicle, float(state[2]), engine, engine.turbine_torque, engine.pump_speed,
                engine.pump_acceleration, model.gear, False, clutch_heat, 0.0)


def _lockup_row(model: Powertrain, t: float, state, inputs: tuple, clutch_heat: float, lockup: "_Lockup") -> tuple:
    """A row with the lock-up clutch stuck or slipping with capacity."""
    side, vehicle_side = model.engine_side, model.vehicle_side
    pump_speed, speed = float(state[0]), float(state[1])
    fuel, grade, brake = inputs
    turbine_speed = vehicle_side.driveline.turbine_speed(speed)
    if lockup.locked:
        engine = side.outputs(turbine_speed, turbine_speed, fuel)
        static = static_locked_torque(side, turbine_speed, fuel)
        vehicle = vehicle_side.outputs(speed, static, grade, brake, side.inertia)
        turbine_acceleration = vehicle.acceleration * turbine_speed / speed if speed else 0.0
        turbine_torque, pump_acceleration = static - side.inertia * turbine_acceleration, turbine_acceleration
        pump_speed = turbine_speed
    else:
        engine = side.outputs(pump_speed, turbine_speed, fuel)
        torques = slipping(side, pump_speed, turbine_speed, fuel, lockup.capacity_at(t), lockup.direction)
        vehicle = vehicle_side.outputs(speed, torques.turbine_torque, grade, brake)
        turbine_torque, pump_acceleration = torques.turbine_torque, torques.pump_acceleration
    return _row(t, inputs, vehicle, float(state[2]), engine, turbine_torque, pump_speed, pump_acceleration,
                model.gear, False, clutch_heat, lockup.engagement_at(t))


def shift_row(model: Powertrain, target: int, t: float, state, inputs: tuple) -> tuple:
    """A row in the inertia phase of a shift from `model.gear` to `target`; `state` =
    (ω_p, v, distance, ω_T, clutch heat)."""
    pump_speed, speed, distance, turbine_speed, heat = (float(x) for x in state)
    engine = model.engine_side.outputs(pump_speed, turbine_speed, inputs[0])
    vehicle = model.transmission.shift_outputs(model.gear, target, turbine_speed, speed, engine.turbine_torque,
                                               inputs[1], inputs[2])
    return _row(t, inputs, vehicle, distance, engine, engine.turbine_torque, engine.pump_speed,
                engine.pump_acceleration, model.gear, True, heat, 0.0)


class _Lockup:
    """The lock-up clutch from `time` on: engagement moving from `engagement` toward `command`,
    stuck or slipping in `direction` (the sign of ω_p − ω_T)."""

    def __init__(self, clutch: Optional[LockupClutch], time: float, engagement: float, command: float,
                 locked: bool, direction: float = 1.0):
        self.clutch, self.time, self.engagement, self.command = clutch, time, engagement, command
        self.locked, self.direction = locked, direction

    @property
    def open(self) -> bool:
        """No capacity now or later in the segment: the converter alone, exactly as without a clutch."""
        return not self.locked and self.engagement == 0.0 and self.command == 0.0

    def engagement_at(self, t: float) -> float:
        if self.clutch is None:
            return 0.0
        return self.clutch.engagement_after(self.engagement, self.command, t - self.time)

    def capacity_at(self, t: float) -> float:
        return self.clutch.capacity(self.engagement_at(t)) if self.clutch is not None else 0.0

    def reached(self) -> float:
        """When the engagement reaches the command (a kink of the capacity: a segment boundary)."""
        return self.time + (self.clutch.time_to_reach(self.engagement, self.command) if self.clutch else 0.0)

    def moved(self, t: float, **changes) -> "_Lockup":
        """The clutch from `t` on, with `changes` (command, locked, direction)."""
        values = dict(command=self.command, locked=self.locked, direction=self.direction)
        values.update(changes)
        return _Lockup(self.clutch, t, self.engagement_at(t), **values)


class _Shift:
    """A shift in progress: where it goes and how it began."""

    def __init__(self, target: int, time: float, speed: float, heat: float):
        self.target, self.time, self.speed, self.heat = target, time, speed, heat


def solve_reference(
    model: Powertrain,
    settings: RunSettings,
    *,
    initial_mode: str,
    idle_speed: float,
    controller: Optional[ShiftController] = None,
    initial_lockup: float = 0.0,
    method: str = "LSODA",
    rtol: float = 1e-10,
    atol: float = 1e-9,
    progress: Optional[Callable[[float, float, float], None]] = None,
) -> ReferenceResult:
    """Integrate one run; returns its series (the columns of `outputs.SERIES_COLUMNS`) and metrics.
    `progress(t, dv/dt, dω_p/dt)` is called every PROGRESS_EVERY evaluations of the right-hand side.

    With a multi-speed transmission and its `controller`, the run is hybrid: the controller is
    evaluated at its sample instants on the dense output; a new gear command ends the segment
    there and starts the inertia phase of the shift, a state of its own (ω_p, v, distance, ω_T,
    clutch heat) until the synchronisation event ties the turbine in the new gear again."""
    started = wallclock.perf_counter()
    inputs = settings.inputs_at(0.0)
    turbine_speed0 = model.vehicle_side.driveline.turbine_speed(settings.initial_speed)
    lock = _Lockup(model.engine_side.lockup, 0.0, initial_lockup, initial_lockup, initial_lockup > 0.0)
    if lock.locked:  # closed at t = 0: the pump at the turbine's speed, the clutch stuck
        pump_speed0 = turbine_speed0
    else:
        pump_speed0 = initial_pump_speed(model.engine_side, initial_mode, idle_speed, settings.fuel_supply_at_start,
                                         turbine_speed0)
    state = np.array([pump_speed0, settings.initial_speed, 0.0])
    boundaries = [0.0, *settings.segment_times(), settings.max_time]
    interval = settings.output_interval
    rows: List[tuple] = []
    shifts: List[dict] = []
    lockups: List[dict] = []
    evaluations = 0
    steady = False
    t = 0.0
    next_output = 0  # index k of the next output time k·interval
    control = (initial_controller_state(model.gear, settings.fuel_supply_at_start, initial_lockup)
               if controller is not None else None)
    shift: Optional[_Shift] = None
    heat = 0.0  # clutch heat of the shifts so far [J]

    def row(t_out, y):
        if shift:
            return shift_row(model, shift.target, t_out, y, inputs)
        return sample_row(model, t_out, y, inputs, heat, lock)

    def emit_until(solution, end: float, inclusive: bool):
        nonlocal next_output
        while True:
            t_out = next_output * interval
            if t_out > end + 1e-12 or (not inclusive and t_out >= end - 1e-12):
                return
            rows.append(row(t_out, solution(t_out)))
            next_output += 1

    def emit_steps(solution, end: float = math.inf):
        """With a shift control, rows at the solver's own steps before `end` too (off the output
        grid): a shift's inertia phase and the engine's settling after it last tens of milliseconds
        in a car with a light turbine, and their peaks are figures the grid alone would miss."""
        if controller is None:
            return
        spacing = interval * STEP_ROW_SPACING
        last = float(solution.t[0])
        for s in solution.t[1:-1]:
            s = float(s)
            grid = round(s / interval) * interval
            if s >= end - spacing:
                break
            if s - last >= spacing and abs(s - grid) >= spacing:
                rows.append(row(s, solution.sol(s)))
                last = s

    def sample_controller(until: float, inclusive: bool, state_at) -> Optional[float]:
        """Run the controller's samples up to `until`; the time of one that commands a shift or a
        new lock-up command."""
        nonlocal control
        while True:
            s = controller.sample_time(control.sample)
            if s > until + SAMPLE_TOLERANCE or (not inclusive and s >= until - SAMPLE_TOLERANCE):
                return None
            y = state_at(s)
            turbine_speed = float(y[3]) if shift is not None else model.vehicle_side.driveline.turbine_speed(float(y[1]))
            pump_speed = turbine_speed if lock.locked else float(y[0])
            control = controller.sample(control, float(y[1]), settings.inputs_at(s)[0], shift is not None,
                                        lock.engagement_at(s), turbine_speed / pump_speed if pump_speed else 0.0)
            if shift is None and (control.output_gear != model.gear or control.output_lockup != lock.command):
                return s

    segment = 0
    broke_away = False
    calls = [0]
    stopped = False

    def counted(t, acceleration, pump_acceleration):
        calls[0] += 1
        if calls[0] % PROGRESS_EVERY == 0:
            if calls[0] > MAX_EVALUATIONS:
                raise ArithmeticError(f"no progress: {MAX_EVALUATIONS:,} evaluations of the model by "
                                      f"t = {t:.6g} s (the model is too stiff for the solver there)")
            if progress is not None:
                progress(t, acceleration, pump_acceleration)

    while t < settings.max_time and not stopped:
        while boundaries[segment + 1] <= t:
            segment += 1
        end = boundaries[segment + 1]
        inputs = settings.inputs_at(t)
        if shift is None and lock.locked and state[1] != 0.0 and not _holds(model, inputs, lock, t, state):
            # stuck, but the clutch cannot hold here (a start it cannot hold, a torque step beyond its
            # capacity at an event): it releases at once, as no crossing is left for the event to find
            lock = _clutch_changed(model, inputs, lock, t, state)
            lockups.append({"time": t, "event": "release"})
        if controller is not None and shift is None:
            sample_controller(t, True, lambda _s: state)
            if control.output_lockup != lock.command:
                lock = lock.moved(t, command=control.output_lockup)
            if control.output_gear != model.gear:
                if not lock.open:
                    raise ValueError(f"at t = {t:.6g} s: a shift with the lock-up clutch engaged (the shift control "
                                     "opens it first)")
                if state[1] == 0.0:  # at rest the new gear is engaged at once
                    shifts.append(_shift_record(t, model.gear, control.output_gear, 0.0, 0.0, 0.0))
                    model = model.in_gear(control.output_gear)
                else:
                    shift = _Shift(control.output_gear, t, float(state[1]), heat)
                    state = np.array([*state, model.vehicle_side.driveline.turbine_speed(state[1]), heat])
        if shift is not None:
            solution = _solve_shift(model, shift, settings, inputs, state, t, end, method, rtol, atol, counted)
            evaluations += solution.nfev
            t_end = float(solution.t[-1])
            emit_until(solution.sol, t_end, inclusive=False)
            emit_steps(solution)
            if controller is not None:
                sample_controller(t_end, False, solution.sol)
            state = solution.y[:, -1].copy()
            if solution.status == 1:
                if solution.t_events[0].size:  # synchronised: tied in the new gear again
                    heat = float(state[4])
                    shifts.append(_shift_record(shift.time, model.gear, shift.target, shift.speed,
                                                t_end - shift.time, heat - shift.heat))
                    model = model.in_gear(shift.target)
                    shift = None
                    state = state[:3]
                    if not _on_grid(t_end, interval):  # the right limit at the synchronisation, in the new gear
                        rows.append(row(t_end, state))
                else:  # the stop speed
                    stopped = True
            t = t_end
            continue
        motion = _motion(model, state, inputs, broke_away)
        broke_away = False
        if not lock.open and lock.reached() > t + 1e-12:
            end = min(end, lock.reached())
        rates = _tied_rates(model, inputs, motion, lock)

        def rhs(t, y, rates=rates, motion=motion):
            pump_acceleration, acceleration = rates(t, y)
            counted(t, acceleration, pump_acceleration)
            return [pump_acceleration, acceleration, y[1] if motion else 0.0]

        events = [_motion_event(model, inputs, motion)]
        clutch_event = _clutch_event(model, inputs, lock, rates) if motion and not lock.open else None
        if clutch_event is not None:
            events.append(clutch_event)
        if settings.stop_speed is not None:
            events.append(_speed_event(settings.stop_speed))
        steady_event = None
        if settings.stop_on_steady_state and end > settings.earliest_stop:
            steady_event = _steady_event(rates, settings)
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
        commanded = sample_controller(t_end, False, solution.sol) if controller is not None else None
        if commanded is not None:  # a shift starts at that sample: the rest of the segment is void
            emit_until(solution.sol, commanded, inclusive=False)
            emit_steps(solution, commanded)
            state, t = solution.sol(commanded).copy(), commanded
            continue
        emit_until(solution.sol, t_end, inclusive=False)
        emit_steps(solution)
        if controller is not None and t_end < settings.max_time and not _on_grid(t_end, interval):
            rows.append(row(t_end, solution.y[:, -1]))  # the left limit at an event or a clutch ramp's end
        state = solution.y[:, -1].copy()
        if solution.status == 1:  # an event ended the segment
            fired = next(event for event, times in zip(events, solution.t_events) if times.size)
            if fired is events[0]:  # stop or breakaway
                state[1] = 0.0
                broke_away = motion == 0
            elif fired is clutch_event:  # stick, slip through, or release
                was_locked = lock.locked
                lock = _clutch_changed(model, inputs, lock, t_end, state)
                if lock.locked != was_locked:
                    lockups.append({"time": t_end, "event": "lock" if lock.locked else "release"})
            else:  # steady, or the stop speed reached
                steady = fired is steady_event
                stopped = True
        elif steady_event and end_first < end:
            pump_acceleration, acceleration = rates(t_end, state)
            steady = stopped = settings.is_steady(t_end, acceleration, pump_acceleration)
        if not lock.open and abs(t_end - lock.reached()) <= 1e-12 * max(1.0, t_end) and solution.status == 0:
            lock = lock.moved(t_end)  # the engagement has reached the command
        t = t_end
    rows.append(row(t, state))
    rows.sort(key=lambda r: r[0])  # the solver's steps and the segments' ends among the grid's
    rows = [r for k, r in enumerate(rows) if k == 0 or r[0] > rows[k - 1][0]]
    series = {name: np.array([r[k] for r in rows]) for k, name in enumerate(SERIES_NAMES)}
    first_gear = model.in_gear(1).vehicle_side if model.transmission is not None else model.vehicle_side
    metrics = compute_metrics(
        series,
        rolling_resistance_coefficient=first_gear.rolling_resistance_coefficient,
        rotating_mass_coefficient=first_gear.rotating_mass_coefficient,
        gravity=first_gear.gravity,
        break_times=segment_times(shifts),
    )
    return ReferenceResult(series, metrics, steady, t, wallclock.perf_counter() - started, method, evaluations,
                           shifts, lockups)


def _on_grid(t: float, interval: float) -> bool:
    """Whether `t` is an output time k·interval (to round-off)."""
    return abs(t / interval - round(t / interval)) <= 1e-9 * max(1.0, t / interval)


def _shift_record(time: float, from_gear: int, to_gear: int, speed: float, duration: float, heat: float) -> dict:
    """A shift as `outputs.SHIFT_FIELDS` describes it."""
    return {"time": time, "from": from_gear, "to": to_gear, "vehicle_speed": speed, "duration": duration,
            "clutch_heat": heat}


def _solve_shift(model: Powertrain, shift: _Shift, settings: RunSettings, inputs: tuple, state, t: float, end: float,
                 method: str, rtol: float, atol: float, counted):
    """The inertia phase from t to `end`, or to its synchronisation (event 0) or the stop speed."""
    engine, transmission = model.engine_side, model.transmission
    fuel, grade, brake = inputs
    from_gear, target = model.gear, shift.target

    def rhs(t, y):
        pump_acceleration, turbine_torque = engine.pump_acceleration_and_turbine_torque(y[0], y[3], fuel)
        rates = transmission.shift_rates(from_gear, target, y[3], y[1], turbine_torque, grade, brake)
        counted(t, rates.acceleration, pump_acceleration)
        return [pump_acceleration, rates.acceleration, y[1], rates.turbine_acceleration,
                rates.clutch_torque * rates.slip]

    def synchronised(_t, y):
        return transmission.target_slip(target, y[3], y[1])

    synchronised.terminal = True
    synchronised.direction = -1.0 if transmission.is_upshift(from_gear, target) else 1.0
    events = [synchronised]
    if settings.stop_speed is not None:
        events.append(_speed_event(settings.stop_speed))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        solution = solve_ivp(rhs, (t, end), state, method=method, rtol=rtol, atol=atol, dense_output=True,
                             events=events)
    if solution.status < 0:
        raise ArithmeticError(f"at t = {float(solution.t[-1]):.6g} s, in a shift: {solution.message}")
    return solution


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


def _steady_event(rates, settings: RunSettings):
    def steadiness(t, y):
        pump_acceleration, acceleration = rates(t, y)
        return settings.steadiness(acceleration, pump_acceleration)

    steadiness.terminal, steadiness.direction = True, -1.0
    return steadiness


def _tied_rates(model: Powertrain, inputs: tuple, motion: int, lock: _Lockup):
    """(dω_p/dt, dv/dt) of a tied segment as a function of (t, y), for the clutch's mode: open
    (the paper's model, unchanged), stuck (ω_p = c v, J1 on the turbine), or slipping."""
    fuel, grade, brake = inputs
    side, vehicle = model.engine_side, model.vehicle_side
    turbine_per_speed = vehicle.driveline.turbine_speed(1.0)
    if lock.open:
        def open_rates(_t, y):
            if motion == 0:
                return side.pump_acceleration(y[0], 0.0, fuel), 0.0
            return model.derivatives(y[0], y[1], *inputs)
        return open_rates
    if lock.locked:
        def stuck_rates(_t, y):
            turbine_speed = turbine_per_speed * y[1]
            acceleration = vehicle.acceleration(y[1], static_locked_torque(side, turbine_speed, fuel), grade, brake,
                                                side.inertia) if motion else 0.0
            return turbine_per_speed * acceleration, acceleration
        return stuck_rates

    def slipping_rates(t, y):
        torques = slipping(side, y[0], turbine_per_speed * y[1], fuel, lock.capacity_at(t), lock.direction)
        acceleration = vehicle.acceleration(y[1], torques.turbine_torque, grade, brake) if motion else 0.0
        return torques.pump_acceleration, acceleration
    return slipping_rates


def _clutch_event(model: Powertrain, inputs: tuple, lock: _Lockup, rates):
    """Terminal event of the clutch: slipping, the zero of the slip; stuck, the release."""
    side, fuel = model.engine_side, inputs[0]
    turbine_per_speed = model.vehicle_side.driveline.turbine_speed(1.0)
    if lock.locked:
        def release(t, y):
            acceleration = rates(t, y)[1]
            holding = holding_torque(side, turbine_per_speed * y[1], fuel, turbine_per_speed * acceleration)
            return abs(holding) - lock.capacity_at(t)

        release.terminal, release.direction = True, 1.0
        return release

    def slip_zero(_t, y):
        return lock.direction * (y[0] - turbine_per_speed * y[1])

    slip_zero.terminal, slip_zero.direction = True, -1.0
    return slip_zero


def _holding(model: Powertrain, inputs: tuple, lock: _Lockup, t: float, state) -> float:
    """M_hold at `t`: what holding pump and turbine together in the locked motion takes."""
    turbine_per_speed = model.vehicle_side.driveline.turbine_speed(1.0)
    acceleration = _tied_rates(model, inputs, 1, lock.moved(t, locked=True))(t, state)[1]
    return holding_torque(model.engine_side, turbine_per_speed * float(state[1]), inputs[0],
                          turbine_per_speed * acceleration)


def _holds(model: Powertrain, inputs: tuple, lock: _Lockup, t: float, state) -> bool:
    """Whether the stuck clutch can hold what the locked motion asks of it at `t`."""
    return abs(_holding(model, inputs, lock, t, state)) <= lock.capacity_at(t)


def _clutch_changed(model: Powertrain, inputs: tuple, lock: _Lockup, t: float, state) -> _Lockup:
    """The clutch after its event at `t` (`state` adjusted in place where it sticks)."""
    turbine_speed = model.vehicle_side.driveline.turbine_speed(float(state[1]))
    holding = _holding(model, inputs, lock, t, state)
    if lock.locked:
        state[0] = turbine_speed
        return lock.moved(t, locked=False, direction=release_direction(holding))
    if abs(holding) <= lock.capacity_at(t):
        state[0] = turbine_speed
        return lock.moved(t, locked=True)
    return lock.moved(t, direction=-lock.direction)
