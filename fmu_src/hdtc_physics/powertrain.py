"""The two sides of the model and their right-hand sides (docs/model.md, paper eqs. 16, 53, 57).

* `EngineSide` (ICE + reducer + converter), state pump speed ω_p:
  J1 dω_p/dt = M_r − M_p (eq. 16).
* `VehicleSide` (turbine shaft + driveline + wheels + body), state vehicle speed v:
  m δ_m dv/dt = F_o − R_v − R_u − R_f, with rolling resistance as a reaction at standstill.
* `Powertrain`: both coupled rigidly through ω_T = v i_o i_m / r_d, the monolithic model.
"""
import math
from dataclasses import dataclass, replace
from typing import NamedTuple, Optional, Tuple

from .converter import Converter
from .driveline import Driveline
from .engine import Engine, Reducer
from .road import aero_drag, grade_resistance, rolling_resistance_limit


def speed_ratio_rate(pump_speed: float, turbine_speed: float, pump_acceleration: float,
                     turbine_acceleration: float) -> float:
    """di/dt [1/s] of i = ω_T/ω_p: (α_T − i α_p)/ω_p; 0 while the pump is at rest (i is 0 there)."""
    if pump_speed == 0.0:
        return 0.0
    return (turbine_acceleration - turbine_speed / pump_speed * pump_acceleration) / pump_speed


class EngineOutputs(NamedTuple):
    """Everything the engine side can report at one instant (SI)."""

    pump_speed: float
    engine_speed: float
    engine_torque: float
    reducer_torque: float        # M_r, at the pump shaft
    pump_torque: float
    turbine_torque: float
    speed_ratio: float           # i = ω_T/ω_p (0 while the pump is at rest)
    torque_ratio: float          # k
    converter_efficiency: float  # η = k i for i ≤ 1, 1/i in overrun (power flows turbine → pump)
    pump_acceleration: float
    turbine_torque_by_turbine_speed: float  # ∂M_T/∂ω_T [N·m·s/rad]
    turbine_torque_by_pump_speed: float     # ∂M_T/∂ω_p [N·m·s/rad]


@dataclass(frozen=True)
class EngineSide:
    """ICE + reducer + HDTC, reduced to the pump shaft with inertia J1 [kg·m²] (eq. 20)."""

    engine: Engine
    reducer: Reducer
    converter: Converter
    inertia: float
    lockup: Optional["LockupClutch"] = None  # `lockup.LockupClutch` between pump and turbine; None: none

    def pump_acceleration_and_turbine_torque(
        self, pump_speed: float, turbine_speed: float, fuel_supply: float
    ) -> Tuple[float, float]:
        """(dω_p/dt [rad/s²], M_T [N·m]) — the hot-path form of eq. (16) and eq. (12)."""
        engine_speed = self.reducer.ratio * pump_speed
        engine_torque = self.engine.torque(engine_speed, fuel_supply)
        reducer_torque = self.reducer.pump_side_torque(engine_torque, engine_speed)
        pump_torque, turbine_torque = self.converter.torques(pump_speed, turbine_speed)
        return (reducer_torque - pump_torque) / self.inertia, turbine_torque

    def reducer_torque(self, pump_speed: float, fuel_supply: float) -> float:
        """M_r [N·m]: the engine's torque at the pump shaft (eq. 15) with the pump at `pump_speed`."""
        engine_speed = self.reducer.ratio * pump_speed
        return self.reducer.pump_side_torque(self.engine.torque(engine_speed, fuel_supply), engine_speed)

    def pump_acceleration(self, pump_speed: float, turbine_speed: float, fuel_supply: float) -> float:
        return self.pump_acceleration_and_turbine_torque(pump_speed, turbine_speed, fuel_supply)[0]

    def pump_model(self, pump_speed: float, turbine_speed: float, fuel_supply: float,
                   turbine_torque_by_pump_speed: float) -> Tuple[float, float]:
        """The linear pump model the vehicle integrates with (docs/coupling.md, "The pump model"):
        (∂α_p/∂ω_p [1/s], ∂M_T/∂ω_p · ∂α_p/∂ω_T [N·m/rad]), by forward differences. The pump part τ of
        the turbine torque then follows dτ/dt = R + ∂α_p/∂ω_p τ + ∂M_T/∂ω_p ∂α_p/∂ω_T (ω_T − ω_T0)."""
        rate = self.pump_acceleration
        base = rate(pump_speed, turbine_speed, fuel_supply)
        pump_delta, turbine_delta = 1e-6 * (abs(pump_speed) + 1.0), 1e-6 * (abs(turbine_speed) + 1.0)
        decay = (rate(pump_speed + pump_delta, turbine_speed, fuel_supply) - base) / pump_delta
        by_turbine = (rate(pump_speed, turbine_speed + turbine_delta, fuel_supply) - base) / turbine_delta
        return decay, turbine_torque_by_pump_speed * by_turbine

    def turbine_torque_curvatures(self, pump_speed: float, turbine_speed: float,
                                  turbine_torque_by_pump_speed: float) -> Tuple[float, float, float]:
        """The second-order terms of the turbine torque the vehicle integrates with (docs/coupling.md,
        "The second-order expansion"): (A [1/(N·m)], B [s/rad], C [N·m·s²/rad²]) in
        M_T ≈ M_T0 + J Δω_T + τ + τ (A τ + B Δω_T) + C Δω_T², where τ = ∂M_T/∂ω_p Δω_p is the pump
        part; A = ½ M_pp/M_p², B = M_pt/M_p, C = ½ M_tt from the second partial derivatives of
        M_T (by central differences of the analytic first ones) and M_p = ∂M_T/∂ω_p. A pump at
        rest (M_p = 0) gives A = B = 0. `turbine_torque_by_pump_speed` is M_p at the point (the
        caller has it from `outputs`)."""
        point = self.converter.operating_point
        delta = 1e-4 * (abs(pump_speed) + abs(turbine_speed) + 1.0)
        faster_turbine, slower_turbine = point(pump_speed, turbine_speed + delta), point(pump_speed, turbine_speed - delta)
        speed_curvature = 0.5 * (faster_turbine.turbine_torque_by_turbine_speed
                                 - slower_turbine.turbine_torque_by_turbine_speed) / (2.0 * delta)
        by_pump = turbine_torque_by_pump_speed
        if by_pump == 0.0:
            return 0.0, 0.0, speed_curvature
        cross = (faster_turbine.turbine_torque_by_pump_speed - slower_turbine.turbine_torque_by_pump_speed) / (2.0 * delta)
        pump_second = (point(pump_speed + delta, turbine_speed).turbine_torque_by_pump_speed
                       - point(pump_speed - delta, turbine_speed).turbine_torque_by_pump_speed) / (2.0 * delta)
        return 0.5 * pump_second / (by_pump * by_pump), cross / by_pump, speed_curvature

    def outputs(self, pump_speed: float, turbine_speed: float, fuel_supply: float) -> EngineOutputs:
        converter = self.converter
        engine_speed = self.reducer.ratio * pump_speed
        engine_torque = self.engine.torque(engine_speed, fuel_supply)
        reducer_torque = self.reducer.pump_side_torque(engine_torque, engine_speed)
        point = converter.operating_point(pump_speed, turbine_speed)
        speed_ratio = turbine_speed / pump_speed if pump_speed != 0.0 else 0.0
        torque_ratio = converter.torque_ratio(speed_ratio)
        if speed_ratio > 1.0:
            efficiency = 1.0 / speed_ratio
        else:
            efficiency = torque_ratio * speed_ratio
        return EngineOutputs(
            pump_speed=pump_speed,
            engine_speed=engine_speed,
            engine_torque=engine_torque,
            reducer_torque=reducer_torque,
            pump_torque=point.pump_torque,
            turbine_torque=point.turbine_torque,
            speed_ratio=speed_ratio,
            torque_ratio=torque_ratio,
            converter_efficiency=efficiency,
            pump_acceleration=(reducer_torque - point.pump_torque) / self.inertia,
            turbine_torque_by_turbine_speed=point.turbine_torque_by_turbine_speed,
            turbine_torque_by_pump_speed=point.turbine_torque_by_pump_speed,
        )


class VehicleOutputs(NamedTuple):
    speed: float
    turbine_speed: float
    tractive_force: float
    aero_drag: float
    resistance_force: float  # rolling resistance + brake force acting (a reaction at standstill)
    grade_resistance: float
    acceleration: float
    dynamic_factor: float


@dataclass(frozen=True)
class VehicleSide:
    """Vehicle body of mass m [kg] on its driveline, with road loads and δ_m."""

    mass: float
    gravity: float
    rolling_resistance_coefficient: float
    aero_drag_factor: float
    driveline: Driveline
    rotating_mass_coefficient: float

    def _resistance_limit(self, grade_angle: float, brake_force: float) -> float:
        return brake_force + rolling_resistance_limit(
            self.rolling_resistance_coefficient, self.mass, self.gravity, grade_angle)

    def acceleration(self, speed: float, turbine_torque: float, grade_angle: float,
                     brake_force: float = 0.0, added_inertia: float = 0.0) -> float:
        """dv/dt [m/s²].

        Rolling resistance f m g cos u and the brake force [N] oppose motion; at v = 0 they are
        a reaction that holds the car up to their sum (docs/model.md; a brake is friction too).
        At rest the drive is judged for each direction with its own direction of power flow
        (see `standstill_drives`).

        `added_inertia` J_a [kg·m²] rides rigidly on the turbine (the engine with the lock-up
        clutch stuck): the turbine torque is then `turbine_torque` − J_a dω_T/dt, and the
        acceleration solves the balance with it (`_with_added_inertia`); ignored at rest."""
        if added_inertia != 0.0 and speed != 0.0:
            return self._with_added_inertia(speed, turbine_torque, grade_angle, brake_force, added_inertia)
        if speed == 0.0:
            forward, backward, limit = self.standstill_drives(turbine_torque, grade_angle, brake_force)
            if forward > limit:
                return (forward - limit) / (self.mass * self.rotating_mass_coefficient)
            if backward < -limit:
                return (backward + limit) / (self.mass * self.rotating_mass_coefficient)
            return 0.0
        driveline = self.driveline
        force = driveline.tractive_force(turbine_torque, driveline.turbine_speed(speed))
        force -= aero_drag(self.aero_drag_factor, speed) + grade_resistance(self.mass, self.gravity, grade_angle)
        limit = self._resistance_limit(grade_angle, brake_force)
        force += -limit if speed > 0.0 else limit
        return force / (self.mass * self.rotating_mass_coefficient)

    def _with_added_inertia(self, speed: float, static_torque: float, grade_angle: float, brake_force: float,
                            added_inertia: float) -> float:
        """m δ a = F(M_s − J_a c a) − R with c = i_o i / r_d, F through the driveline with its
        efficiency in the direction of power flow: linear on each side of M_T = 0, so each branch
        is solved and the one whose M_T has its sign kept (M_T = 0 between them)."""
        driveline = self.driveline
        ratio, efficiency, radius = driveline.overall_ratio, driveline.overall_efficiency, driveline.wheel_radius
        turbine_per_speed = ratio / radius
        resisting = aero_drag(self.aero_drag_factor, speed) + grade_resistance(self.mass, self.gravity, grade_angle)
        limit = self._resistance_limit(grade_angle, brake_force)
        resisting += limit if speed > 0.0 else -limit
        inertial_mass = self.mass * self.rotating_mass_coefficient
        for gain, forward in ((ratio * efficiency / radius, True), (ratio / (efficiency * radius), False)):
            acceleration = (static_torque * gain - resisting) / (inertial_mass + added_inertia * turbine_per_speed * gain)
            torque = static_torque - added_inertia * turbine_per_speed * acceleration
            if (torque * speed > 0.0) == forward:
                return acceleration
        return -resisting / inertial_mass

    def standstill_drives(self, turbine_torque: float, grade_angle: float, brake_force: float = 0.0):
        """(forward drive, backward drive, holding limit) [N] at v = 0.

        The net force F_o − R_u the car would feel just after starting forwards and just after
        starting backwards: the driveline efficiency multiplies or divides by the direction of
        power flow, so the two differ (a converter resisting a roll-back passes 1/η² more wheel
        force). The car stays at rest when forward ≤ limit and backward ≥ −limit."""
        driveline = self.driveline
        grade = grade_resistance(self.mass, self.gravity, grade_angle)
        forward = driveline.tractive_force(turbine_torque, 1.0) - grade
        backward = driveline.tractive_force(turbine_torque, -1.0) - grade
        return forward, backward, self._resistance_limit(grade_angle, brake_force)

    def breakaway_margin(self, turbine_torque: float, grade_angle: float, brake_force: float = 0.0) -> float:
        """[N] at v = 0: positive when the car cannot stay at rest (the larger excess of the two directions)."""
        forward, backward, limit = self.standstill_drives(turbine_torque, grade_angle, brake_force)
        return max(forward - limit, -backward - limit)

    def breakaway_direction(self, turbine_torque: float, grade_angle: float, brake_force: float = 0.0) -> int:
        """The direction (+1/−1) in which a car at rest has the larger excess of drive over the limit."""
        forward, backward, limit = self.standstill_drives(turbine_torque, grade_angle, brake_force)
        return 1 if forward - limit >= -backward - limit else -1

    def holds_at_rest(self, turbine_torque: float, grade_angle: float, brake_force: float = 0.0) -> bool:
        """True if, at v = 0, rolling resistance and brake can balance the drive and grade forces."""
        return self.breakaway_margin(turbine_torque, grade_angle, brake_force) <= 0.0

    def dynamic_factor(self, speed: float, turbine_torque: float) -> float:
        """D = (F_o − R_v)/(m g) [1] (eq. 57)."""
        driveline = self.driveline
        force = driveline.tractive_force(turbine_torque, driveline.turbine_speed(speed))
        return (force - aero_drag(self.aero_drag_factor, speed)) / (self.mass * self.gravity)

    def outputs(self, speed: float, turbine_torque: float, grade_angle: float,
                brake_force: float = 0.0, added_inertia: float = 0.0) -> VehicleOutputs:
        """Everything at one state; with `added_inertia`, `turbine_torque` is the static part
        and the tractive force that of the torque the turbine really passes on."""
        driveline = self.driveline
        turbine_speed = driveline.turbine_speed(speed)
        acceleration = self.acceleration(speed, turbine_torque, grade_angle, brake_force, added_inertia)
        if added_inertia != 0.0 and speed != 0.0:
            turbine_torque -= added_inertia * driveline.overall_ratio / driveline.wheel_radius * acceleration
        force = driveline.tractive_force(turbine_torque, turbine_speed)
        drag = aero_drag(self.aero_drag_factor, speed)
        grade = grade_resistance(self.mass, self.gravity, grade_angle)
        # the resistance actually acting, from the balance (a reaction at standstill)
        resistance = force - drag - grade - self.mass * self.rotating_mass_coefficient * acceleration
        return VehicleOutputs(
            speed=speed,
            turbine_speed=turbine_speed,
            tractive_force=force,
            aero_drag=drag,
            resistance_force=resistance,
            grade_resistance=grade,
            acceleration=acceleration,
            dynamic_factor=(force - drag) / (self.mass * self.gravity),
        )

    def steady_speed(self, turbine_torque: float, grade_angle: float) -> float:
        """Forward speed [m/s] at which a constant turbine torque balances the road loads
        (F_o = R_v + R_f + R_u); 0 if the torque cannot move the car forward."""
        force = self.driveline.tractive_force(turbine_torque, 1.0)
        resisting = rolling_resistance_limit(
            self.rolling_resistance_coefficient, self.mass, self.gravity, grade_angle
        ) + grade_resistance(self.mass, self.gravity, grade_angle)
        excess = force - resisting
        return math.sqrt(excess / self.aero_drag_factor) if excess > 0.0 else 0.0


@dataclass(frozen=True)
class Powertrain:
    """The monolithic two-state model (ω_p, v): engine side and vehicle side coupled rigidly, the
    vehicle in one gear of its transmission (`gearset.Transmission`; None: a single gear)."""

    engine_side: EngineSide
    vehicle_side: VehicleSide
    transmission: Optional[object] = None
    gear: int = 1

    def in_gear(self, gear: int) -> "Powertrain":
        """The same powertrain with the turbine tied in `gear`."""
        if gear == self.gear:
            return self
        return replace(self, vehicle_side=self.transmission.side(gear), gear=gear)

    def derivatives(
        self, pump_speed: float, vehicle_speed: float, fuel_supply: float, grade_angle: float,
        brake_force: float = 0.0,
    ) -> Tuple[float, float]:
        """(dω_p/dt [rad/s²], dv/dt [m/s²])."""
        turbine_speed = self.vehicle_side.driveline.turbine_speed(vehicle_speed)
        pump_acceleration, turbine_torque = self.engine_side.pump_acceleration_and_turbine_torque(
            pump_speed, turbine_speed, fuel_supply
        )
        return pump_acceleration, self.vehicle_side.acceleration(
            vehicle_speed, turbine_torque, grade_angle, brake_force)

    def outputs(self, pump_speed: float, vehicle_speed: float, fuel_supply: float, grade_angle: float,
                brake_force: float = 0.0):
        """(EngineOutputs, VehicleOutputs) at one state."""
        turbine_speed = self.vehicle_side.driveline.turbine_speed(vehicle_speed)
        engine = self.engine_side.outputs(pump_speed, turbine_speed, fuel_supply)
        vehicle = self.vehicle_side.outputs(vehicle_speed, engine.turbine_torque, grade_angle, brake_force)
        return engine, vehicle
