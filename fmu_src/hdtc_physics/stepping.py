"""Advancing each side over one communication step with RK4 sub-steps.

The FMUs call these; the fixed-step monolithic baseline calls `advance_powertrain`. The inputs a
side receives are held or ramped over the step as the co-simulation interface defines them:

* engine side: turbine speed ω_T(t) = ω_T0 + α (t − t0) + j (t − t0)²/2 + r (t − t0)³/6, the
  Taylor polynomial of FMI's input derivatives (α = j = r = 0: zero-order hold; j = r = 0: a ramp;
  the master's cubic Hermite between the step's end values and rates, docs/coupling.md);
* vehicle side: turbine torque M_T(t) = M_T0 + J (ω_T(t) − ω_T0) + R (t − t0) + A (α_T(t) − α_0),
  where J = ∂M_T/∂ω_T, R = ∂M_T/∂ω_p · dω_p/dt and A = ∂M_T/∂α_T come from the engine
  (J = R = A = 0: zero-order hold); with the engine's pump model the part R t becomes the state τ
  and the engine's curvatures add the second-order terms (`expanded_torque`). A = −J1 with the lock-up clutch stuck: the engine's inertia
  rides on the turbine, and the vehicle carries it within its step (the added-mass term of
  docs/coupling.md). α_0 is the turbine acceleration M_T0 was computed with: the mean over the
  vehicle's previous step, the ramp the master passed the engine (`GearboxState.turbine_ramp`).

With an N-speed gearset (`advance_transmission`) the vehicle side is tied in a gear, where it
steps exactly as `advance_vehicle`, or in the inertia phase of a shift, where the turbine speed
is a state of its own until the shift synchronises (found within the sub-step, see
`gearset.Transmission`); the rest of the step then continues in the new gear.
"""
from typing import Callable, NamedTuple, Tuple

from .gearset import Transmission
from .numerics import (InputPolynomial, illinois_crossing, integrate_controlled, rk4_step, rk4_vector_step,
                       substep_count)
from .powertrain import EngineSide, Powertrain, VehicleSide

SYNC_TOLERANCE = 1e-9  # rad/s: the slip at which a shift counts as synchronised
SYNC_ITERATIONS = 30
# The scales of the controlled integration's error test |error| <= tolerance (|y| + scale), and
# for the pump |error| <= tolerance · scale: the turbine torque answers the pump speed at about
# 9 N·m per rad/s, so an error relative to ω_p (≈ 1800 rad/s) would be 150 times one relative to M_T.
PUMP_SPEED_SCALE = 10.0           # rad/s (about 100 rpm)
VEHICLE_SCALES = (1.0, 10.0, 1.0)  # speed [m/s], distance [m], pump part of the torque [N·m]


Curvatures = Tuple[float, float, float]  # (A, B, C) of `expanded_torque`
NO_CURVATURE: Curvatures = (0.0, 0.0, 0.0)


def expanded_torque(start: float, by_speed: float, curvatures: Curvatures, change: float, pump_part: float) -> float:
    """The turbine torque the vehicle integrates with: M_T0 + J Δω_T + τ to first order, plus
    τ (A τ + B Δω_T) + C Δω_T² (`EngineSide.turbine_torque_curvatures`), where τ is the pump part
    (the pump speed's change times ∂M_T/∂ω_p). With no curvature, bit for bit the first-order sum."""
    pump_curvature, cross_curvature, speed_curvature = curvatures
    return (start + (by_speed + speed_curvature * change) * change
            + pump_part * (1.0 + pump_curvature * pump_part + cross_curvature * change))


def advance_engine(
    side: EngineSide,
    pump_speed: float,
    turbine_speed: float,
    turbine_acceleration: float,
    fuel_supply: float,
    step: float,
    max_substep: float,
    tolerance: float = 0.0,
    turbine_jerk: float = 0.0,
    turbine_jerk_rate: float = 0.0,
) -> float:
    """Pump speed ω_p [rad/s] at the end of a step of length `step` [s] along the turbine speed
    `InputPolynomial(turbine_speed, turbine_acceleration, turbine_jerk, turbine_jerk_rate)`: by RK4
    sub-steps no longer than `max_substep`, or with `tolerance` > 0 by error-controlled
    RODAS4 sub-steps (any step length: `numerics.integrate_controlled`)."""
    rate_of = side.pump_acceleration
    turbine = InputPolynomial(turbine_speed, turbine_acceleration, turbine_jerk, turbine_jerk_rate)
    turbine_at = turbine.at

    def rate(elapsed: float, omega_p: float) -> float:
        return rate_of(omega_p, turbine_at(elapsed), fuel_supply)

    if tolerance > 0.0:
        accelerate = side.pump_acceleration_and_turbine_torque

        def rates(elapsed: float, y: Tuple[float]) -> Tuple[float]:
            return (accelerate(y[0], turbine_at(elapsed), fuel_supply)[0],)

        return integrate_controlled(rates, (pump_speed,), step, tolerance, (PUMP_SPEED_SCALE,), relative=(0.0,))[0]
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
    torque_by_turbine_acceleration: float = 0.0,
    reference_acceleration: float = 0.0,
    tolerance: float = 0.0,
    torque_rate_decay: float = 0.0,
    torque_rate_by_turbine_speed: float = 0.0,
    curvatures: Curvatures = NO_CURVATURE,
) -> Tuple[float, float, float]:
    """(v [m/s], travelled distance [m], the pump part τ of the torque [N·m]) at the end of a step:
    by RK4 sub-steps no longer than `max_substep`, or with `tolerance` > 0 by error-controlled
    RODAS4 sub-steps (any step length; the rates depend on v and τ, not on x or the time).

    The turbine torque over the step is `expanded_torque` (M_T0 + J (ω_T − ω_T0) + τ and the
    engine's `curvatures`), where the pump part τ(0) = 0 follows the engine's linear pump model
    dτ/dt = R + D τ + G (ω_T − ω_T0) (`EngineSide.pump_model`; with D = G = 0 and no curvature,
    τ = R t: the interface-Jacobian expansion of docs/coupling.md).

    A sub-step in which v changes sign ends at rest when rolling resistance can hold the car
    there (docs/model.md): the vehicle stops instead of creeping backwards. With
    `torque_by_turbine_acceleration` A ≠ 0 the torque's part A α_T is carried as inertia −A on
    the turbine (`VehicleSide.acceleration`), α_T about `reference_acceleration`.
    """
    turbine_speed_of = side.driveline.turbine_speed
    acceleration_of = side.acceleration
    turbine_speed_start = turbine_speed_of(speed)
    static_torque = turbine_torque - torque_by_turbine_acceleration * reference_acceleration
    added_inertia = -torque_by_turbine_acceleration

    def torque_of(v: float, pump_part: float) -> float:
        return expanded_torque(static_torque, torque_by_turbine_speed, curvatures,
                               turbine_speed_of(v) - turbine_speed_start, pump_part)

    def stopped(speed_start: float, speed_end: float, pump_part: float) -> float:
        """The speed at a sub-step's end: 0 where it passed through rest and the car can stay there."""
        if speed_start != 0.0 and speed_end * speed_start < 0.0 and side.holds_at_rest(
                torque_of(0.0, pump_part), grade_angle, brake_force):
            return 0.0
        return speed_end

    if tolerance == 0.0 and torque_rate_decay == 0.0 and torque_rate_by_turbine_speed == 0.0 and not any(curvatures):
        def rate(elapsed: float, v: float) -> float:
            return acceleration_of(v, torque_of(v, torque_rate * elapsed), grade_angle, brake_force, added_inertia)

        n = substep_count(step, max_substep)
        h = step / n
        for k in range(n):
            new_speed, mean_speed = rk4_step(rate, k * h, speed, h)
            distance += mean_speed * h
            speed = stopped(speed, new_speed, torque_rate * (k + 1) * h)
        return speed, distance, torque_rate * step

    def rates(_elapsed, y):
        v, _, pump_part = y
        turbine_change = turbine_speed_of(v) - turbine_speed_start
        torque = expanded_torque(static_torque, torque_by_turbine_speed, curvatures, turbine_change, pump_part)
        return (acceleration_of(v, torque, grade_angle, brake_force, added_inertia), v,
                torque_rate + torque_rate_decay * pump_part + torque_rate_by_turbine_speed * turbine_change)

    def after(_elapsed, _length, start, end):
        return stopped(start[0], end[0], end[2]), end[1], end[2]

    state = (speed, distance, 0.0)
    if tolerance > 0.0:  # at rest the v column is left out: the friction's reaction is no stiffness
        return integrate_controlled(rates, state, step, tolerance, VEHICLE_SCALES, after, autonomous=True,
                                    columns=lambda y: (0, 2) if y[0] != 0.0 else (2,))
    # classical RK4 on (v, x, τ), written out: the same operations as `rk4_vector_step` (bit for bit),
    # without its tuple building on the default path's every sub-step (the rates ignore the time and x)
    n = substep_count(step, max_substep)
    h = step / n
    half = 0.5 * h
    v, x, tau = state
    for k in range(n):
        a1, v1, r1 = rates(0.0, (v, x, tau))
        a2, v2, r2 = rates(0.0, (v + half * a1, x, tau + half * r1))
        a3, v3, r3 = rates(0.0, (v + half * a2, x, tau + half * r2))
        a4, v4, r4 = rates(0.0, (v + h * a3, x, tau + h * r3))
        end = (v + h * (a1 + 2.0 * a2 + 2.0 * a3 + a4) / 6.0, x + h * (v1 + 2.0 * v2 + 2.0 * v3 + v4) / 6.0,
               tau + h * (r1 + 2.0 * r2 + 2.0 * r3 + r4) / 6.0)
        v, x, tau = after(k * h, h, (v, x, tau), end)
    return v, x, tau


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


class GearboxState(NamedTuple):
    """The vehicle side's state with an N-speed gearset."""

    speed: float                # v [m/s]
    distance: float             # [m]
    gear: int                   # the gear engaged (during a shift: the one being left)
    target_gear: int            # the gear a shift in progress goes to; 0: no shift
    turbine_speed: float        # ω_T [rad/s]: a state during a shift, c_gear v otherwise
    clutch_heat: float          # heat of all shift clutches so far [J]
    shift_elapsed: float        # time since the shift in progress began [s]
    last_shift_duration: float  # duration of the last completed shift [s]
    turbine_ramp: float = 0.0   # mean dω_T/dt over the last step [rad/s²]: α_0 of the next one
    pump_torque_change: float = 0.0  # the pump part τ of M_T the last step ended with [N·m]
    turbine_acceleration: float = 0.0  # dω_T/dt at the last step's end by its own torque [rad/s²]

    @property
    def shifting(self) -> bool:
        return self.target_gear != 0


def initial_gearbox_state(transmission: Transmission, gear: int, speed: float) -> GearboxState:
    return GearboxState(speed, 0.0, gear, 0, transmission.turbine_speed(gear, speed), 0.0, 0.0, 0.0)


def advance_transmission(
    transmission: Transmission,
    state: GearboxState,
    gear_command: int,
    turbine_torque: float,
    torque_by_turbine_speed: float,
    torque_rate: float,
    grade_angle: float,
    brake_force: float,
    step: float,
    max_substep: float,
    torque_by_turbine_acceleration: float = 0.0,
    tolerance: float = 0.0,
    pump_model: Tuple[float, float] = (0.0, 0.0),
    curvatures: Curvatures = NO_CURVATURE,
) -> GearboxState:
    """The state at the end of a step. A `gear_command` other than the engaged gear starts a shift
    at the beginning of the step when none is in progress (a command during a shift waits for its
    end); a shift at rest synchronises at once. The engine's inertia term A is carried in gear;
    in a shift's inertia phase it is left out (the shift control opens the lock-up first). With
    `tolerance` > 0 the car in gear is integrated under error control (`advance_vehicle`); the
    inertia phase keeps RK4 sub-steps of `max_substep`, where its synchronisation is found. The
    engine's `pump_model` (D, G) of `advance_vehicle` is used in gear and in a shift's inertia
    phase (there the pump part τ is a fifth RK4 state); the `curvatures` of `expanded_torque`
    apply in both (the rest of a step after a synchronisation is expanded again from there, to
    first order). The end rate dω_T/dt is the turbine's own, in gear or in the inertia phase,
    except in a step in which the gear changed or the engine's inertia rides on the turbine (there
    the step's mean rate)."""
    turbine_start = state.turbine_speed
    end = _advanced_transmission(transmission, state, gear_command, turbine_torque, torque_by_turbine_speed,
                                 torque_rate, grade_angle, brake_force, step, max_substep,
                                 torque_by_turbine_acceleration, tolerance, pump_model, curvatures)
    ramp = (end.turbine_speed - turbine_start) / step
    torque = expanded_torque(turbine_torque, torque_by_turbine_speed, curvatures, end.turbine_speed - turbine_start,
                             end.pump_torque_change)
    if end.shifting and torque_by_turbine_acceleration == 0.0:
        end_rate = transmission.shift_rates(end.gear, end.target_gear, end.turbine_speed, end.speed, torque,
                                            grade_angle, brake_force).turbine_acceleration
    elif end.gear == state.gear and not state.shifting and torque_by_turbine_acceleration == 0.0:
        side = transmission.side(end.gear)
        end_rate = side.driveline.turbine_speed(side.acceleration(end.speed, torque, grade_angle, brake_force))
    else:  # the gear changed within the step, or the engine's inertia is on the turbine: the step's mean rate
        end_rate = ramp
    return end._replace(turbine_ramp=ramp, turbine_acceleration=end_rate)


def shift_ahead(state: GearboxState, gear_command: int) -> bool:
    """Whether a step from `state` spends time in a shift's inertia phase: one in progress, or one the
    `gear_command` starts (at rest the gear changes at once, `_advanced_transmission`)."""
    return state.shifting or (gear_command != state.gear and state.speed != 0.0)


def _advanced_transmission(transmission, state, gear_command, turbine_torque, torque_by_turbine_speed, torque_rate,
                           grade_angle, brake_force, step, max_substep, torque_by_turbine_acceleration, tolerance,
                           pump_model, curvatures):
    if not state.shifting and gear_command != state.gear:
        if state.speed == 0.0:
            state = state._replace(gear=gear_command, turbine_speed=0.0, last_shift_duration=0.0)
        else:
            state = state._replace(target_gear=gear_command, shift_elapsed=0.0)
    if not state.shifting:
        return _tied(transmission, state, turbine_torque, torque_by_turbine_speed, torque_rate, grade_angle,
                     brake_force, step, max_substep, torque_by_turbine_acceleration, tolerance, pump_model,
                     curvatures)
    turbine_start = state.turbine_speed
    decay, by_turbine = pump_model

    def torque_at(turbine_speed: float, pump_part: float) -> float:
        return expanded_torque(turbine_torque, torque_by_turbine_speed, curvatures, turbine_speed - turbine_start,
                               pump_part)

    def pump_part_rate(turbine_speed: float, pump_part: float) -> float:
        return torque_rate + decay * pump_part + by_turbine * (turbine_speed - turbine_start)

    state = state._replace(pump_torque_change=0.0)
    n = substep_count(step, max_substep)
    h = step / n
    for k in range(n):
        state, synchronised_after = _shift_substep(transmission, state, h, torque_at, pump_part_rate, grade_angle,
                                                   brake_force)
        if synchronised_after is not None:
            rest = step - k * h - synchronised_after
            if rest <= 1e-12 * step:
                return state
            # on in the new gear, the torque expanded again from the synchronisation (to first order)
            pump_part = state.pump_torque_change
            tied = _tied(transmission, state, torque_at(state.turbine_speed, pump_part), torque_by_turbine_speed,
                         pump_part_rate(state.turbine_speed, pump_part), grade_angle, brake_force, rest,
                         max_substep, tolerance=tolerance, pump_model=pump_model)
            return tied._replace(pump_torque_change=pump_part + tied.pump_torque_change)
    return state


def _tied(transmission, state, turbine_torque, torque_by_turbine_speed, torque_rate, grade_angle, brake_force,
          step, max_substep, torque_by_turbine_acceleration=0.0, tolerance=0.0, pump_model=(0.0, 0.0),
          curvatures=NO_CURVATURE) -> GearboxState:
    speed, distance, pump_part = advance_vehicle(
        transmission.side(state.gear), state.speed, state.distance, turbine_torque, torque_by_turbine_speed,
        torque_rate, grade_angle, brake_force, step, max_substep, torque_by_turbine_acceleration, state.turbine_ramp,
        tolerance, *pump_model, curvatures)
    return state._replace(speed=speed, distance=distance, turbine_speed=transmission.turbine_speed(state.gear, speed),
                          pump_torque_change=pump_part)


ShiftVector = Tuple[float, float, float, float, float]  # (ω_T, v, distance, clutch heat, pump part τ)


def _shift_rk4(transmission: Transmission, state: GearboxState, h: float,
               torque_at: Callable[[float, float], float], pump_part_rate: Callable[[float, float], float],
               grade_angle: float, brake_force: float) -> ShiftVector:
    """One RK4 step of the inertia phase's five states (autonomous: the torque's time dependence is
    the pump part τ, a state)."""
    from_gear, to_gear = state.gear, state.target_gear

    def rates(_elapsed, y):
        turbine_speed, speed, pump_part = y[0], y[1], y[4]
        shift = transmission.shift_rates(from_gear, to_gear, turbine_speed, speed, torque_at(turbine_speed, pump_part),
                                         grade_angle, brake_force)
        return (shift.turbine_acceleration, shift.acceleration, speed, shift.clutch_torque * shift.slip,
                pump_part_rate(turbine_speed, pump_part))

    return rk4_vector_step(rates, 0.0, (state.turbine_speed, state.speed, state.distance, state.clutch_heat,
                                        state.pump_torque_change), h)


def _shift_substep(transmission, state, h, torque_at, pump_part_rate, grade_angle, brake_force):
    """(state after the sub-step, None) while the shift goes on; (state at synchronisation, time
    into the sub-step) when the slip to the target gear passes zero within it, found by the
    Illinois method on the length of the sub-step (each trial a fresh RK4 step from its start)."""
    target = state.target_gear
    slip_start = transmission.target_slip(target, state.turbine_speed, state.speed)

    def advanced(length):
        y = _shift_rk4(transmission, state, length, torque_at, pump_part_rate, grade_angle, brake_force)
        return y, transmission.target_slip(target, y[0], y[1])

    y, slip = advanced(h)
    if slip * slip_start > 0.0 and abs(slip) > SYNC_TOLERANCE:
        return _shifted(state, y, h), None
    length, y = illinois_crossing(advanced, h, slip_start, (y, slip), SYNC_TOLERANCE, SYNC_ITERATIONS)
    synchronised = _shifted(state, y, length)
    return synchronised._replace(gear=target, target_gear=0,
                                 turbine_speed=transmission.turbine_speed(target, synchronised.speed),
                                 last_shift_duration=synchronised.shift_elapsed), length


def _shifted(state: GearboxState, y: ShiftVector, length: float) -> GearboxState:
    return state._replace(turbine_speed=y[0], speed=y[1], distance=y[2], clutch_heat=y[3], pump_torque_change=y[4],
                          shift_elapsed=state.shift_elapsed + length)
