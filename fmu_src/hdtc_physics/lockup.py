"""The lock-up clutch between pump and turbine (docs/lockup.md), pure physics.

Its capacity C(t) = c(t) C_max follows the command c* ∈ [0, 1] at the engage rate 1/T_e (linear,
`engagement_after`). The clutch torque M_c acts on the pump against the slip and on the turbine
with it:

* slipping (ω_p ≠ ω_T): M_c = C sign(ω_p − ω_T); J1 dω_p/dt = M_r − M_p − M_c and the turbine
  torque is M_T = k M_p + M_c;
* stuck (ω_p = ω_T): the pump moves with the turbine, and the clutch carries what holding them
  together takes, M_hold = M_r − M_p − J1 α_T (α_T the turbine's acceleration), as long as
  |M_hold| ≤ C; then M_T = k M_p + M_hold = M_r − (1 − k) M_p − J1 α_T. At ω_p = ω_T the
  converter carries no torque (M_p = 0 at i = 1), so M_T = M_r − J1 α_T: the engine's inertia
  rides rigidly on the turbine (∂M_T/∂α_T = −J1), the added mass of the coupling problem.

Stick and release are events, not a regularisation: a slipping clutch sticks when the slip passes
zero with |M_hold| ≤ C, a stuck one releases when |M_hold| exceeds C (capacity falling as the
command opens it, or a torque it cannot hold), and slips in the direction of M_hold. Between
the two there is no switching back and forth: a released clutch only sticks again at the next
zero of the slip.
"""
import math
from dataclasses import dataclass
from typing import NamedTuple

from .engine import FullLoadCurve
from .equilibrium import max_torque_point
from .powertrain import EngineSide

DEFAULT_CAPACITY_FACTOR = 1.5  # C_max = 1.5 M_e,max i_r η_r (docs/lockup.md)


@dataclass(frozen=True)
class LockupClutch:
    """C_max [N·m] at the turbine shaft and the time T_e [s] from open to full capacity."""

    torque_capacity: float
    engage_time: float

    def engagement_after(self, engagement: float, command: float, elapsed: float) -> float:
        """c after `elapsed` seconds of moving toward `command` at the engage rate (at the command
        once within 1e-12 of it: steps that add up to the engage time end exactly there)."""
        change = elapsed / self.engage_time
        moved = engagement + change if command > engagement else engagement - change
        if (moved - command) * (engagement - command) <= 0.0 or abs(moved - command) <= 1e-12:
            return command
        return moved

    def time_to_reach(self, engagement: float, command: float) -> float:
        """Seconds until the engagement reaches `command` (0 where it is there)."""
        return abs(command - engagement) * self.engage_time

    def capacity(self, engagement: float) -> float:
        return engagement * self.torque_capacity


def default_lockup_capacity(full_load: FullLoadCurve, reducer_ratio: float, reducer_efficiency: float) -> float:
    """C_max [N·m] where the data leave it out: 1.5 times the engine's largest torque at the pump
    shaft, so the clutch holds the engine at full load with a margin."""
    return DEFAULT_CAPACITY_FACTOR * max_torque_point(full_load).torque * reducer_ratio * reducer_efficiency


class ClutchTorques(NamedTuple):
    """The engine side with the clutch, at one instant."""

    pump_acceleration: float  # dω_p/dt [rad/s²]
    turbine_torque: float     # M_T = k M_p + M_c [N·m]
    clutch_torque: float      # M_c [N·m], positive from pump to turbine


def slipping(side: EngineSide, pump_speed: float, turbine_speed: float, fuel_supply: float, capacity: float,
             direction: float) -> ClutchTorques:
    """The pump equation with the clutch slipping; `direction` = sign(ω_p − ω_T) (±1), given
    rather than computed so that a sub-step keeps the sign it started with up to the zero of
    the slip, where the caller decides whether the clutch sticks."""
    reducer_torque = side.reducer_torque(pump_speed, fuel_supply)
    pump_torque, converter_turbine_torque = side.converter.torques(pump_speed, turbine_speed)
    clutch_torque = capacity * direction
    return ClutchTorques((reducer_torque - pump_torque - clutch_torque) / side.inertia,
                         converter_turbine_torque + clutch_torque, clutch_torque)


def static_locked_torque(side: EngineSide, speed: float, fuel_supply: float) -> float:
    """M_r − (1 − k) M_p at ω_p = ω_T = `speed`: the locked turbine torque at zero acceleration
    (the converter's share vanishes at i = 1; kept for a characteristic that does not)."""
    pump_torque, converter_turbine_torque = side.converter.torques(speed, speed)
    return side.reducer_torque(speed, fuel_supply) - pump_torque + converter_turbine_torque


def holding_torque(side: EngineSide, speed: float, fuel_supply: float, turbine_acceleration: float) -> float:
    """M_hold = M_r − M_p − J1 α_T [N·m]: what the stuck clutch must carry."""
    pump_torque = side.converter.torques(speed, speed)[0]
    return side.reducer_torque(speed, fuel_supply) - pump_torque - side.inertia * turbine_acceleration


def locked_torque_by_speed(side: EngineSide, speed: float, fuel_supply: float) -> float:
    """∂M_T/∂ω_T [N·m·s/rad] locked (the pump moves with the turbine): a central difference of
    the static locked torque, the engine curve having no analytic slope everywhere (tables)."""
    step = 1e-4 * max(1.0, abs(speed))
    return (static_locked_torque(side, speed + step, fuel_supply)
            - static_locked_torque(side, speed - step, fuel_supply)) / (2.0 * step)


def release_direction(holding: float) -> float:
    """The slip's sign after a release: the pump runs ahead when the engine pushes harder than
    the clutch holds, falls behind when it pulls back."""
    return 1.0 if holding > 0.0 else -1.0


def slip_direction(pump_speed: float, turbine_speed: float) -> float:
    return math.copysign(1.0, pump_speed - turbine_speed)


def added_mass_ratio(side: EngineSide, vehicle) -> float:
    """r = J1 c² η / (m δ) in the engaged gear (c = i_o i / r_d): the engine's inertia riding on the
    stuck clutch against the vehicle's own, referred to the car. A coupling that passes the
    inertia torque −J1 α_T a step late multiplies a disturbance of α_T by −r each step: it
    diverges where r > 1 (the added-mass instability)."""
    driveline = vehicle.driveline
    turbine_per_speed = driveline.overall_ratio / driveline.wheel_radius
    return (side.inertia * turbine_per_speed**2 * driveline.overall_efficiency
            / (vehicle.mass * vehicle.rotating_mass_coefficient))
