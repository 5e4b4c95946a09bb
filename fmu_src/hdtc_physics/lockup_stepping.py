"""Advancing the engine side with its lock-up clutch over one communication step.

The turbine speed over the step is the interface's ramp ω_T(t) = ω_T0 + α t. The clutch is a
hybrid with two modes (`lockup`), and the step is split at its events:

* open (no capacity, none commanded): exactly `stepping.advance_engine`, so a run without
  lock-up is unchanged to the last bit;
* slipping: RK4 sub-steps of the pump with M_c = C(t)·direction; where the slip passes zero
  within a sub-step, the Illinois method finds the instant (as the shift synchronisation does),
  and there the clutch sticks if it can hold (|M_hold| ≤ C), or else slips on the other way;
* stuck: the pump moves with the turbine. If the pump's speed and the turbine input differ at
  the start of a step (a master that holds the input, which jumps from step to step), the pump
  is carried linearly from its own speed to the turbine's at the step's end. The clutch
  releases at the first instant |M_hold| exceeds C (found by bisection on the sub-step) and
  slips from there in the direction of M_hold.

`LockupState.turbine_acceleration` is the acceleration of the stuck pump over the last step, the
α_T of the reported locked torque M_T = M_r − J1 α_T.
"""
from typing import NamedTuple

from .lockup import (LockupClutch, holding_torque, release_direction, slip_direction, slipping)
from .numerics import InputPolynomial, illinois_crossing, rk4_vector_step, substep_count
from .powertrain import EngineSide
from .stepping import SYNC_ITERATIONS, SYNC_TOLERANCE, advance_engine

MAX_EVENTS_PER_SUBSTEP = 4  # stick, release, stick...: more within one sub-step is chatter, refused
RELEASE_ITERATIONS = 50


class LockupState(NamedTuple):
    """The engine side's state with the lock-up clutch."""

    pump_speed: float            # ω_p [rad/s]
    engagement: float            # c ∈ [0, 1]: the capacity's fraction of C_max
    locked: bool                 # stuck: the pump moves with the turbine
    direction: float             # sign of the slip ω_p − ω_T while slipping (±1)
    clutch_heat: float           # ∫ M_c (ω_p − ω_T) dt [J]
    turbine_acceleration: float  # α_T of the stuck pump over the last step [rad/s²]
    changed_at: float = -1.0     # time of the last stick or release [s]; −1 before any


def initial_lockup_state(pump_speed: float, turbine_speed: float, engagement: float) -> LockupState:
    """At t = 0: stuck where engaged with the pump at the turbine's speed."""
    locked = engagement > 0.0 and pump_speed == turbine_speed
    return LockupState(pump_speed, engagement, locked, slip_direction(pump_speed, turbine_speed), 0.0, 0.0)


class _Step(NamedTuple):
    """What one communication step holds fixed."""

    side: EngineSide
    clutch: LockupClutch
    fuel_supply: float
    command: float
    engagement: float      # at the step's start
    turbine_speed: float   # ω_T0
    turbine_acceleration: float

    def capacity(self, elapsed: float) -> float:
        return self.clutch.capacity(self.clutch.engagement_after(self.engagement, self.command, elapsed))

    def turbine(self, elapsed: float) -> float:
        return self.turbine_speed + self.turbine_acceleration * elapsed


def clutch_open(state: LockupState, command: float) -> bool:
    """Open over the whole step (no capacity, none commanded): the engine steps as `advance_engine`."""
    return not state.locked and state.engagement == 0.0 and command == 0.0


def advance_engine_lockup(side: EngineSide, clutch: LockupClutch, state: LockupState, turbine_speed: float,
                          turbine_acceleration: float, fuel_supply: float, command: float, step: float,
                          max_substep: float, start_time: float = 0.0, tolerance: float = 0.0,
                          turbine_jerk: float = 0.0, turbine_jerk_rate: float = 0.0) -> LockupState:
    """The state at the end of a step of length `step` [s] from `start_time` with the lock-up
    `command` (0 … 1). With the clutch open `tolerance` > 0 integrates the pump under error control
    (`advance_engine`) along the turbine speed's polynomial (`numerics.InputPolynomial`); a slipping
    or stuck clutch keeps RK4 sub-steps of `max_substep`, where its events are found, along the
    ramp to the same end speed."""
    if clutch_open(state, command):
        pump_speed = advance_engine(side, state.pump_speed, turbine_speed, turbine_acceleration, fuel_supply, step,
                                    max_substep, tolerance, turbine_jerk, turbine_jerk_rate)
        return state._replace(pump_speed=pump_speed, turbine_acceleration=0.0)
    turbine_acceleration = InputPolynomial(turbine_speed, turbine_acceleration, turbine_jerk,
                                           turbine_jerk_rate).mean_rate(step)
    context = _Step(side, clutch, fuel_supply, command, state.engagement, turbine_speed, turbine_acceleration)
    # stuck from the start: carried from its own speed to the turbine's at the step's end
    stuck_acceleration = ((turbine_speed + turbine_acceleration * step - state.pump_speed) / step if state.locked
                          else turbine_acceleration)
    n = substep_count(step, max_substep)
    h = step / n
    for k in range(n):
        start, end, events = k * h, (k + 1) * h, 0
        while start < end - 1e-12 * step:
            if events > MAX_EVENTS_PER_SUBSTEP:
                raise ArithmeticError(f"the lock-up clutch sticks and slips more than {MAX_EVENTS_PER_SUBSTEP} "
                                      f"times within {h:g} s: chatter (reduce max_substep)")
            was_locked = state.locked
            if was_locked:
                state, start = _stuck(context, state, start, end, stuck_acceleration)
            else:
                state, start = _slipping(context, state, start, end)
                stuck_acceleration = turbine_acceleration  # stuck from here on: on the turbine's own ramp
            if state.locked != was_locked:
                state = state._replace(changed_at=start_time + start)
            events += 1
    return state._replace(engagement=clutch.engagement_after(state.engagement, command, step),
                          turbine_acceleration=stuck_acceleration if state.locked else 0.0)


def _stuck(context: _Step, state: LockupState, start: float, end: float, acceleration: float):
    """Stuck from `start`: (state at `end`, end), or (state at the release, its time)."""
    pump_start = state.pump_speed

    def margin(elapsed: float) -> float:
        speed = pump_start + acceleration * (elapsed - start)
        holding = holding_torque(context.side, speed, context.fuel_supply, acceleration)
        return abs(holding) - context.capacity(elapsed)

    if margin(end) <= 0.0:
        return state._replace(pump_speed=pump_start + acceleration * (end - start)), end
    low, high = start, end  # margin(low) <= 0 < margin(high)
    for _ in range(RELEASE_ITERATIONS):
        middle = 0.5 * (low + high)
        if margin(middle) <= 0.0:
            low = middle
        else:
            high = middle
        if high - low <= 1e-12 * max(1.0, end):
            break
    speed = pump_start + acceleration * (high - start)
    slip = speed - context.turbine(high)  # not 0 where the pump was carried to a held input's jump
    direction = slip_direction(speed, context.turbine(high)) if abs(slip) > SYNC_TOLERANCE else release_direction(
        holding_torque(context.side, speed, context.fuel_supply, acceleration))
    return state._replace(pump_speed=speed, locked=False, direction=direction), high


def _slipping(context: _Step, state: LockupState, start: float, end: float):
    """Slipping from `start`: (state at `end`, end), or (state where the slip passes zero, its
    time) with the clutch stuck there, or slipping on the other way if it cannot hold."""
    side, fuel, direction = context.side, context.fuel_supply, state.direction
    capacity_of, turbine = context.capacity, context.turbine

    def rates(elapsed, y):
        torques = slipping(side, y[0], turbine(elapsed), fuel, capacity_of(elapsed), direction)
        return (torques.pump_acceleration, torques.clutch_torque * (y[0] - turbine(elapsed)))

    def advanced(length):
        y = rk4_vector_step(rates, start, (state.pump_speed, state.clutch_heat), length)
        return y, y[0] - turbine(start + length)

    slip_start = state.pump_speed - turbine(start)
    if slip_start * direction < -SYNC_TOLERANCE:  # the turbine input jumped past the pump: slip the other way
        return state._replace(direction=-direction), start
    y, slip = advanced(end - start)
    if capacity_of(start) == 0.0 and capacity_of(end) == 0.0:  # no clutch: the slip's sign is the converter's
        return state._replace(pump_speed=y[0], clutch_heat=y[1], direction=slip_direction(y[0], turbine(end))), end
    if slip * direction > SYNC_TOLERANCE:
        return state._replace(pump_speed=y[0], clutch_heat=y[1]), end
    length, y = illinois_crossing(advanced, end - start, slip_start, (y, slip), SYNC_TOLERANCE, SYNC_ITERATIONS)
    at = start + length
    speed = turbine(at)
    stuck = abs(holding_torque(side, speed, fuel, context.turbine_acceleration)) <= capacity_of(at)
    return state._replace(pump_speed=speed, clutch_heat=y[1], locked=stuck,
                          direction=direction if stuck else -direction), at
