"""Monolithic reference: the two-state model integrated by scipy's `solve_ivp` at tight tolerance.

The same `Powertrain.derivatives` the FMUs split between them, integrated in one piece with an
implicit or automatic-stiffness method (LSODA by default, Radau as the cross-check), dense output,
input events as segment boundaries, standstill as a state machine (the vehicle stops when v
crosses zero and rolling resistance can hold it, and breaks away when it no longer can), and the
steady-state stop of `RunSettings`. Distance is integrated as a third state.

With an automatic transmission the run is hybrid (docs/transmission.md): the shift controller's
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
from .shift_control import ShiftController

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
    clutch heat) until the synchronisation event ties the turbine in the new gear again.

    The work is split as `solve_ivp` splits its own: the initial state here, the segments and their
    events in `_HybridRun`, the rows in `_Rows`."""
    started = wallclock.perf_counter()
    turbine_speed0 = model.vehicle_side.driveline.turbine_speed(settings.initial_speed)
    lock = _Lockup(model.engine_side.lockup, 0.0, initial_lockup, initial_lockup, initial_lockup > 0.0)
    if lock.locked:  # closed at t = 0: the pump at the turbine's speed, the clutch stuck
        pump_speed0 = turbine_speed0
    else:
        pump_speed0 = initial_pump_speed(model.engine_side, initial_mode, idle_speed, settings.fuel_supply_at_start,
                                         turbine_speed0)
    control = (controller.initial_state(model.gear, settings.fuel_supply_at_start, initial_lockup)
               if controller is not None else None)
    run = _HybridRun(model, settings, controller, control, lock, np.array([pump_speed0, settings.initial_speed, 0.0]),
                     _Solver(method, rtol, atol, progress))
    run.run()
    series = run.rows.series()
    first_gear = run.model.in_gear(1).vehicle_side if run.model.transmission is not None else run.model.vehicle_side
    metrics = compute_metrics(
        series,
        rolling_resistance_coefficient=first_gear.rolling_resistance_coefficient,
        rotating_mass_coefficient=first_gear.rotating_mass_coefficient,
        gravity=first_gear.gravity,
        break_times=segment_times(run.shifts),
    )
    return ReferenceResult(series, metrics, run.steady, run.t, wallclock.perf_counter() - started, method,
                           run.evaluations, run.shifts, run.lockups)


class _Solver:
    """How each segment is integrated (`solve_ivp`'s method and tolerances), and the count of the
    model's evaluations: progress every PROGRESS_EVERY, and a stop at MAX_EVALUATIONS."""

    def __init__(self, method: str, rtol: float, atol: float, progress):
        self.method, self.rtol, self.atol, self.progress = method, rtol, atol, progress
        self.calls = 0

    def counted(self, t, acceleration, pump_acceleration):
        self.calls += 1
        if self.calls % PROGRESS_EVERY == 0:
            if self.calls > MAX_EVALUATIONS:
                raise ArithmeticError(f"no progress: {MAX_EVALUATIONS:,} evaluations of the model by "
                                      f"t = {t:.6g} s (the model is too stiff for the solver there)")
            if self.progress is not None:
                self.progress(t, acceleration, pump_acceleration)

    def solve(self, rhs, span, state, events):
        with warnings.catch_warnings():  # LSODA warns of repeated failures: the status says so
            warnings.simplefilter("ignore")
            return solve_ivp(rhs, span, state, method=self.method, rtol=self.rtol, atol=self.atol,
                             dense_output=True, events=events)


class _Rows:
    """The series as rows: the output grid k·interval, and, with a shift control, the solver's own
    steps and the segments' ends too (`steps`, `add`)."""

    def __init__(self, interval: float, with_steps: bool):
        self.interval, self.with_steps = interval, with_steps
        self.rows: List[tuple] = []
        self.next_output = 0  # index k of the next output time k·interval

    def until(self, row, solution, end: float, inclusive: bool):
        """The grid's rows up to `end` (`row(t, y)` of the dense output `solution`)."""
        while True:
            t_out = self.next_output * self.interval
            if t_out > end + 1e-12 or (not inclusive and t_out >= end - 1e-12):
                return
            self.rows.append(row(t_out, solution(t_out)))
            self.next_output += 1

    def steps(self, row, solution, end: float = math.inf):
        """With a shift control, rows at the solver's own steps before `end` too (off the output
        grid): a shift's inertia phase and the engine's settling after it last tens of milliseconds
        in a car with a light turbine, and their peaks are figures the grid alone would miss."""
        if not self.with_steps:
            return
        spacing = self.interval * STEP_ROW_SPACING
        last = float(solution.t[0])
        for s in solution.t[1:-1]:
            s = float(s)
            grid = round(s / self.interval) * self.interval
            if s >= end - spacing:
                break
            if s - last >= spacing and abs(s - grid) >= spacing:
                self.rows.append(row(s, solution.sol(s)))
                last = s

    def add(self, row, t: float, y):
        """A segment's end `t` (state `y`) as a row, with a shift control and where it is off the grid."""
        if self.with_steps and not _on_grid(t, self.interval):
            self.rows.append(row(t, y))

    def series(self) -> Dict[str, np.ndarray]:
        rows = sorted(self.rows, key=lambda r: r[0])  # the solver's steps and the segments' ends among the grid's
        rows = [r for k, r in enumerate(rows) if k == 0 or r[0] > rows[k - 1][0]]
        return {name: np.array([r[k] for r in rows]) for k, name in enumerate(SERIES_NAMES)}


class _HybridRun:
    """The run's segments, from one input event, controller decision, clutch event or shift
    synchronisation to the next: the state, the gear and the clutch between them."""

    def __init__(self, model: Powertrain, settings: RunSettings, controller: Optional[ShiftController], control,
                 lock: "_Lockup", state, solver: _Solver):
        self.model, self.settings, self.controller, self.control = model, settings, controller, control
        self.lock, self.state, self.solver = lock, state, solver
        self.rows = _Rows(settings.output_interval, controller is not None)
        self.shifts: List[dict] = []
        self.lockups: List[dict] = []
        self.shift: Optional[_Shift] = None
        self.heat = 0.0  # clutch heat of the shifts so far [J]
        self.inputs = settings.inputs_at(0.0)
        self.t, self.evaluations = 0.0, 0
        self.steady = self.stopped = self.broke_away = False

    def row(self, t_out: float, y) -> tuple:
        if self.shift:
            return shift_row(self.model, self.shift.target, t_out, y, self.inputs)
        return sample_row(self.model, t_out, y, self.inputs, self.heat, self.lock)

    def run(self):
        settings = self.settings
        boundaries = [0.0, *settings.segment_times(), settings.max_time]
        segment = 0
        while self.t < settings.max_time and not self.stopped:
            while boundaries[segment + 1] <= self.t:
                segment += 1
            end = boundaries[segment + 1]
            self.inputs = settings.inputs_at(self.t)
            self._begin_segment()
            if self.shift is not None:
                self._inertia_phase(end)
            else:
                self._tied(end)
        self.rows.rows.append(self.row(self.t, self.state))

    def _sample_controller(self, until: float, inclusive: bool, state_at) -> Optional[float]:
        """Run the controller's samples up to `until`; the time of one that commands a shift or a
        new lock-up command."""
        controller, model, lock, shift = self.controller, self.model, self.lock, self.shift
        while True:
            s = controller.sample_time(self.control.sample)
            if s > until + SAMPLE_TOLERANCE or (not inclusive and s >= until - SAMPLE_TOLERANCE):
                return None
            y = state_at(s)
            turbine_speed = float(y[3]) if shift is not None else model.vehicle_side.driveline.turbine_speed(float(y[1]))
            pump_speed = turbine_speed if lock.locked else float(y[0])
            self.control = controller.sample(self.control, float(y[1]), self.settings.inputs_at(s)[0],
                                             shift is not None, lock.engagement_at(s),
                                             turbine_speed / pump_speed if pump_speed else 0.0)
            if shift is None and (self.control.output_gear != model.gear or self.control.output_lockup != lock.command):
                return s

    def _begin_segment(self):
        """At a segment's start: a stuck clutch that cannot hold releases; the controller's sample
        here, and the commands it gives (a new lock-up command, a shift)."""
        t, state = self.t, self.state
        if self.shift is None and self.lock.locked and state[1] != 0.0 and not _holds(self.model, self.inputs,
                                                                                      self.lock, t, state):
            # stuck, but the clutch cannot hold here (a start it cannot hold, a torque step beyond its
            # capacity at an event): it releases at once, as no crossing is left for the event to find
            self.lock = _clutch_changed(self.model, self.inputs, self.lock, t, state)
            self.lockups.append({"time": t, "event": "release"})
        if self.controller is None or self.shift is not None:
            return
        self._sample_controller(t, True, lambda _s: state)
        control = self.control
        if control.output_lockup != self.lock.command:
            self.lock = self.lock.moved(t, command=control.output_lockup)
        if control.output_gear != self.model.gear:
            if not self.lock.open:
                raise ValueError(f"at t = {t:.6g} s: a shift with the lock-up clutch engaged (the shift control "
                                 "opens it first)")
            if state[1] == 0.0:  # at rest the new gear is engaged at once
                self.shifts.append(_shift_record(t, self.model.gear, control.output_gear, 0.0, 0.0, 0.0))
                self.model = self.model.in_gear(control.output_gear)
            else:
                self.shift = _Shift(control.output_gear, t, float(state[1]), self.heat)
                self.state = np.array([*state, self.model.vehicle_side.driveline.turbine_speed(state[1]), self.heat])

    def _inertia_phase(self, end: float):
        """The shift's inertia phase to `end`, its synchronisation or the stop speed."""
        shift, model = self.shift, self.model
        solution = _solve_shift(model, shift, self.settings, self.inputs, self.state, self.t, end, self.solver)
        self.evaluations += solution.nfev
        t_end = float(solution.t[-1])
        self.rows.until(self.row, solution.sol, t_end, inclusive=False)
        self.rows.steps(self.row, solution)
        if self.controller is not None:
            self._sample_controller(t_end, False, solution.sol)
        self.state = solution.y[:, -1].copy()
        if solution.status == 1:
            if solution.t_events[0].size:  # synchronised: tied in the new gear again
                self.heat = float(self.state[4])
                self.shifts.append(_shift_record(shift.time, model.gear, shift.target, shift.speed,
                                                 t_end - shift.time, self.heat - shift.heat))
                self.model = model.in_gear(shift.target)
                self.shift = None
                self.state = self.state[:3]
                self.rows.add(self.row, t_end, self.state)  # the right limit, in the new gear
            else:  # the stop speed
                self.stopped = True
        self.t = t_end

    def _tied(self, end: float):
        """A segment with the turbine tied in its gear, to `end` or the first event."""
        model, settings, inputs, lock, t = self.model, self.settings, self.inputs, self.lock, self.t
        motion = _motion(model, self.state, inputs, self.broke_away)
        self.broke_away = False
        if not lock.open and lock.reached() > t + 1e-12:
            end = min(end, lock.reached())
        rates = _tied_rates(model, inputs, motion, lock)
        counted = self.solver.counted

        def rhs(t, y):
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
        solution = self.solver.solve(rhs, (t, end_first), self.state, events)
        self.evaluations += solution.nfev
        if solution.status < 0:
            raise ArithmeticError(f"at t = {float(solution.t[-1]):.6g} s: {solution.message}")
        t_end = float(solution.t[-1])
        commanded = self._sample_controller(t_end, False, solution.sol) if self.controller is not None else None
        if commanded is not None:  # a shift starts at that sample: the rest of the segment is void
            self.rows.until(self.row, solution.sol, commanded, inclusive=False)
            self.rows.steps(self.row, solution, commanded)
            self.state, self.t = solution.sol(commanded).copy(), commanded
            return
        self.rows.until(self.row, solution.sol, t_end, inclusive=False)
        self.rows.steps(self.row, solution)
        if t_end < settings.max_time:  # the left limit at an event or a clutch ramp's end
            self.rows.add(self.row, t_end, solution.y[:, -1])
        state = self.state = solution.y[:, -1].copy()
        if solution.status == 1:  # an event ended the segment
            fired = next(event for event, times in zip(events, solution.t_events) if times.size)
            if fired is events[0]:  # stop or breakaway
                state[1] = 0.0
                self.broke_away = motion == 0
            elif fired is clutch_event:  # stick, slip through, or release
                was_locked = lock.locked
                self.lock = _clutch_changed(model, inputs, lock, t_end, state)
                if self.lock.locked != was_locked:
                    self.lockups.append({"time": t_end, "event": "lock" if self.lock.locked else "release"})
            else:  # steady, or the stop speed reached
                self.steady = fired is steady_event
                self.stopped = True
        elif steady_event and end_first < end:
            pump_acceleration, acceleration = rates(t_end, state)
            self.steady = self.stopped = settings.is_steady(t_end, acceleration, pump_acceleration)
        if not self.lock.open and abs(t_end - self.lock.reached()) <= 1e-12 * max(1.0, t_end) and solution.status == 0:
            self.lock = self.lock.moved(t_end)  # the engagement has reached the command
        self.t = t_end


def _on_grid(t: float, interval: float) -> bool:
    """Whether `t` is an output time k·interval (to round-off)."""
    return abs(t / interval - round(t / interval)) <= 1e-9 * max(1.0, t / interval)


def _shift_record(time: float, from_gear: int, to_gear: int, speed: float, duration: float, heat: float) -> dict:
    """A shift as `outputs.SHIFT_FIELDS` describes it."""
    return {"time": time, "from": from_gear, "to": to_gear, "vehicle_speed": speed, "duration": duration,
            "clutch_heat": heat}


def _solve_shift(model: Powertrain, shift: _Shift, settings: RunSettings, inputs: tuple, state, t: float, end: float,
                 solver: _Solver):
    """The inertia phase from t to `end`, or to its synchronisation (event 0) or the stop speed."""
    engine, transmission = model.engine_side, model.transmission
    fuel, grade, brake = inputs
    from_gear, target = model.gear, shift.target

    def rhs(t, y):
        pump_acceleration, turbine_torque = engine.pump_acceleration_and_turbine_torque(y[0], y[3], fuel)
        rates = transmission.shift_rates(from_gear, target, y[3], y[1], turbine_torque, grade, brake)
        solver.counted(t, rates.acceleration, pump_acceleration)
        return [pump_acceleration, rates.acceleration, y[1], rates.turbine_acceleration,
                rates.clutch_torque * rates.slip]

    def synchronised(_t, y):
        return transmission.target_slip(target, y[3], y[1])

    synchronised.terminal = True
    synchronised.direction = -1.0 if transmission.is_upshift(from_gear, target) else 1.0
    events = [synchronised]
    if settings.stop_speed is not None:
        events.append(_speed_event(settings.stop_speed))
    solution = solver.solve(rhs, (t, end), state, events)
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
