"""Internal combustion engine and the gearbox reducer in front of the pump (paper eqs. 15, 20)."""
from dataclasses import dataclass
from typing import Union

from .curves import Polynomial, Table

Curve = Union[Polynomial, Table]

# Below this engine speed the friction torque fades linearly to zero, so that a motored engine
# coming to rest stops instead of being driven backwards by a constant friction torque.
FRICTION_FADE_SPEED = 10.0  # rad/s (≈ 95 rpm, far below idle)


def gear_output_torque(input_torque: float, input_speed: float, ratio: float, efficiency: float) -> float:
    """Torque after a gear stage that multiplies torque by `ratio`, with its efficiency applied
    in the direction of power flow.

    Power flows forward when input torque and input speed have the same sign (at zero speed: when
    the torque is positive); then the output torque is input·ratio·η, otherwise input·ratio/η.
    Used for the reducer (M_r = M_e i_r η_r, eq. 15) and the driveline (F_o, eq. 13).
    """
    forward = input_torque * input_speed > 0.0 or (input_speed == 0.0 and input_torque >= 0.0)
    if forward:
        return input_torque * ratio * efficiency
    return input_torque * ratio / efficiency


@dataclass(frozen=True)
class FullLoadCurve:
    """Full-load engine torque M_full(ω_e) [N·m] of engine speed ω_e [rad/s] (paper Table 1).

    `curve` takes ω_e in rad/s (loaders convert rpm or rev/s tables and polynomials exactly).
    Beyond the zero-torque speed the curve goes negative (governor, engine braking): kept.
    """

    curve: Curve
    source: str = ""

    def torque(self, engine_speed: float) -> float:
        return self.curve.value(engine_speed)


@dataclass(frozen=True)
class Engine:
    """Engine torque M_e = φ·(M_full + M_fr) − M_fr at fuel supply φ ∈ [0, 1].

    With the friction torque M_fr = 0 (default) this is the proportional fuel model of docs/model.md
    2.2 (M_e = φ·M_full); M_fr > 0 gives a motored (engine braking) torque −M_fr at φ = 0.
    """

    full_load: FullLoadCurve
    friction_torque: float = 0.0

    def torque(self, engine_speed: float, fuel_supply: float) -> float:
        friction = self.friction_torque
        if friction == 0.0:
            return fuel_supply * self.full_load.torque(engine_speed)
        fade = min(1.0, abs(engine_speed) / FRICTION_FADE_SPEED)
        friction_now = friction * fade if engine_speed >= 0.0 else -friction * fade
        return fuel_supply * (self.full_load.torque(engine_speed) + friction) - friction_now


@dataclass(frozen=True)
class Reducer:
    """Single-speed gearbox between engine and pump: i_r = ω_e/ω_p, efficiency η_r (eq. 15)."""

    ratio: float
    efficiency: float

    def engine_speed(self, pump_speed: float) -> float:
        return self.ratio * pump_speed

    def pump_side_torque(self, engine_torque: float, engine_speed: float) -> float:
        """M_r [N·m]: the engine torque delivered to the pump shaft (eq. 15)."""
        return gear_output_torque(engine_torque, engine_speed, self.ratio, self.efficiency)


def primary_inertia(pump_inertia: float, flywheel_inertia: float, reducer: Reducer) -> float:
    """J1 = J_p + J_z i_r² η_r [kg·m²], subsystem I reduced to the pump shaft (eq. 20)."""
    return pump_inertia + flywheel_inertia * reducer.ratio**2 * reducer.efficiency
