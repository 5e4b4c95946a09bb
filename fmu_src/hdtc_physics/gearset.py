"""An N-speed gearset behind the turbine, and the inertia phase of a clutch-to-clutch shift
(docs/transmission.md).

In gear k the turbine is tied to the wheels, ω_T = c_k v with c_k = i_o i_k / r_d, and the vehicle
is docs/model.md's with i_m → i_k, η_m → η_k (`Transmission.side(k)`). During a shift from gear k to
gear j the turbine is free, a state of its own with inertia J_t, and a slipping shift clutch
carries the torque T_s (at the turbine shaft) to the output:

* upshift (i_j < i_k, the turbine must slow to c_j v): T_s = M_T + max(κ_up M_T, ΔT_min);
* downshift (i_j > i_k, it must speed up): T_s = M_T − max(κ_down M_T, ΔT_min);
* J_t dω_T/dt = M_T − T_s, m δ_out dv/dt = F(T_s) − R_f − R_v − R_u, δ_out the rotating-mass
  factor of the inertias downstream of the gearset, F(T_s) = T_s c η_o η through the gear whose
  clutch carries it: j on an upshift, k on a downshift, the other whenever T_s < 0 (power off), so
  that T_s goes through the clutch whose slip has its sign and the clutch heat
  T_s (ω_T − c v) is never negative;
* the phase ends when ω_T = c_j v (synchronised): the turbine is tied in gear j again.

Over the phase the turbine's work equals the change of ½ J_t ω_T² + ½ m δ_out v² plus the road
losses R v, the gear losses T_s c v (1 − η_o η) and the clutch heat, exactly (`power_terms`).
"""
import math
from dataclasses import dataclass
from typing import NamedTuple, Tuple

from .powertrain import VehicleOutputs, VehicleSide
from .road import aero_drag, grade_resistance, rolling_resistance_limit


@dataclass(frozen=True)
class ShiftSettings:
    """How hard the shift clutches work (docs/transmission.md)."""

    upshift_torque_rise: float = 0.3    # κ_up [1]
    downshift_torque_dip: float = 0.5   # κ_down [1]
    min_torque: float = 20.0            # ΔT_min [N·m]


class ShiftRates(NamedTuple):
    """The rates and torques of the inertia phase at one instant."""

    turbine_acceleration: float  # dω_T/dt [rad/s²]
    acceleration: float          # dv/dt [m/s²]
    clutch_torque: float         # T_s [N·m] at the turbine shaft
    carrying_gear: int           # the gear whose clutch carries T_s
    slip: float                  # ω_T − c v of that clutch [rad/s]
    tractive_force: float        # F(T_s) at the wheels [N]


class PowerTerms(NamedTuple):
    """The power balance of the inertia phase [W]: turbine = d(kinetic)/dt + road + gear + clutch."""

    turbine: float
    road: float
    gear: float
    clutch: float


@dataclass(frozen=True)
class Transmission:
    """The vehicle behind the turbine with an N-speed gearset.

    `gears[k − 1]` is the vehicle in gear k with its turbine tied to the wheels;
    `output_rotating_mass_coefficient` δ_out holds only the inertias downstream of the gearset
    (the same in every gear); `turbine_inertia` J_t is everything on the gearset's input side.
    """

    gears: Tuple[VehicleSide, ...]
    output_rotating_mass_coefficient: float
    turbine_inertia: float
    shift: ShiftSettings = ShiftSettings()

    @property
    def count(self) -> int:
        return len(self.gears)

    def side(self, gear: int) -> VehicleSide:
        return self.gears[gear - 1]

    def turbine_speed(self, gear: int, speed: float) -> float:
        """ω_T = c_gear v [rad/s] with the turbine tied in `gear`."""
        return self.gears[gear - 1].driveline.turbine_speed(speed)

    def is_upshift(self, from_gear: int, to_gear: int) -> bool:
        return self.side(to_gear).driveline.planetary_ratio < self.side(from_gear).driveline.planetary_ratio

    def clutch_torque(self, turbine_torque: float, upshift: bool) -> float:
        """T_s [N·m]: M_T raised (upshift) or lowered (downshift), by at least ΔT_min."""
        settings = self.shift
        if upshift:
            return turbine_torque + max(settings.upshift_torque_rise * turbine_torque, settings.min_torque)
        return turbine_torque - max(settings.downshift_torque_dip * turbine_torque, settings.min_torque)

    def shift_rates(self, from_gear: int, to_gear: int, turbine_speed: float, speed: float, turbine_torque: float,
                    grade_angle: float, brake_force: float = 0.0) -> ShiftRates:
        """dω_T/dt, dv/dt and the clutch's torque in the inertia phase of a shift."""
        upshift = self.is_upshift(from_gear, to_gear)
        torque = self.clutch_torque(turbine_torque, upshift)
        forward_gear, backward_gear = (to_gear, from_gear) if upshift else (from_gear, to_gear)
        carrying = forward_gear if torque >= 0.0 else backward_gear
        side = self.side(carrying)
        driveline = side.driveline
        force = driveline.tractive_force(torque, math.copysign(1.0, speed) if speed else 1.0)
        net = force - aero_drag(side.aero_drag_factor, speed) - grade_resistance(side.mass, side.gravity, grade_angle)
        limit = brake_force + rolling_resistance_limit(side.rolling_resistance_coefficient, side.mass, side.gravity,
                                                       grade_angle)
        net += -limit if speed > 0.0 else (limit if speed < 0.0 else -math.copysign(min(limit, abs(net)), net))
        return ShiftRates(
            turbine_acceleration=(turbine_torque - torque) / self.turbine_inertia,
            acceleration=net / (side.mass * self.output_rotating_mass_coefficient),
            clutch_torque=torque,
            carrying_gear=carrying,
            slip=turbine_speed - driveline.turbine_speed(speed),
            tractive_force=force,
        )

    def shift_outputs(self, from_gear: int, to_gear: int, turbine_speed: float, speed: float, turbine_torque: float,
                      grade_angle: float, brake_force: float = 0.0) -> VehicleOutputs:
        """What the vehicle side reports during the inertia phase (as `VehicleSide.outputs` in a gear)."""
        rates = self.shift_rates(from_gear, to_gear, turbine_speed, speed, turbine_torque, grade_angle, brake_force)
        side = self.side(rates.carrying_gear)
        drag = aero_drag(side.aero_drag_factor, speed)
        grade = grade_resistance(side.mass, side.gravity, grade_angle)
        force = rates.tractive_force
        return VehicleOutputs(
            speed=speed, turbine_speed=turbine_speed, tractive_force=force, aero_drag=drag,
            resistance_force=force - drag - grade - side.mass * self.output_rotating_mass_coefficient * rates.acceleration,
            grade_resistance=grade, acceleration=rates.acceleration,
            dynamic_factor=(force - drag) / (side.mass * side.gravity))

    def target_slip(self, to_gear: int, turbine_speed: float, speed: float) -> float:
        """ω_T − c_j v [rad/s]: zero when the shift to `to_gear` is synchronised."""
        return turbine_speed - self.turbine_speed(to_gear, speed)

    def power_terms(self, rates: ShiftRates, turbine_speed: float, speed: float, turbine_torque: float,
                    grade_angle: float, brake_force: float = 0.0) -> PowerTerms:
        """The power balance of the inertia phase at one instant (moving forward)."""
        side = self.side(rates.carrying_gear)
        output_speed = side.driveline.turbine_speed(speed)
        force = rates.tractive_force
        resistance = (aero_drag(side.aero_drag_factor, speed) + grade_resistance(side.mass, side.gravity, grade_angle)
                      + brake_force + rolling_resistance_limit(side.rolling_resistance_coefficient, side.mass,
                                                               side.gravity, grade_angle))
        return PowerTerms(
            turbine=turbine_torque * turbine_speed,
            road=resistance * speed,
            gear=rates.clutch_torque * output_speed - force * speed,
            clutch=rates.clutch_torque * rates.slip,
        )

    def kinetic_energy(self, turbine_speed: float, speed: float) -> float:
        """½ J_t ω_T² + ½ m δ_out v² [J]: the kinetic energy of the inertia phase's two states."""
        mass = self.gears[0].mass
        return 0.5 * self.turbine_inertia * turbine_speed**2 + 0.5 * mass * self.output_rotating_mass_coefficient * \
            speed**2
