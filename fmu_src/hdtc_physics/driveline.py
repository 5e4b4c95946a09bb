"""Mechanical driveline behind the turbine: planetary gearset, final drive, wheels (eqs. 13, 33, 39, 44)."""
from dataclasses import dataclass

from .engine import gear_output_torque

ROTATING_MASS_VARIANTS = ("physical", "paper")


@dataclass(frozen=True)
class Driveline:
    """Turbine shaft → planetary (i_m, η_m) → final drive (i_o, η_o) → wheels of radius r_d [m].

    Inertias [kg·m²] at their own shafts: turbine J_t, the shaft after the planetary J_transm
    (turning at ω_T/i_m), all wheels together ΣJ_w.
    """

    planetary_ratio: float
    planetary_efficiency: float
    final_drive_ratio: float
    final_drive_efficiency: float
    wheel_radius: float
    turbine_inertia: float
    transmission_inertia: float
    wheels_inertia: float

    @property
    def overall_ratio(self) -> float:
        return self.planetary_ratio * self.final_drive_ratio

    @property
    def overall_efficiency(self) -> float:
        return self.planetary_efficiency * self.final_drive_efficiency

    def turbine_speed(self, vehicle_speed: float) -> float:
        """ω_T = v i_o i_m / r_d [rad/s] (eq. 39)."""
        return vehicle_speed * self.overall_ratio / self.wheel_radius

    def tractive_force(self, turbine_torque: float, turbine_speed: float) -> float:
        """F_o = M_T i_o i_m η_o η_m / r_d [N] (eq. 13), efficiency in the direction of power flow."""
        wheel_torque = gear_output_torque(
            turbine_torque, turbine_speed, self.overall_ratio, self.overall_efficiency
        )
        return wheel_torque / self.wheel_radius

    def secondary_inertia(self) -> float:
        """J2 = J_t + J_transm/(i_m² η_m) + ΣJ_w/(i_o² i_m² η_o η_m) [kg·m²] (eq. 33)."""
        i_m, i_o = self.planetary_ratio, self.final_drive_ratio
        eta_m, eta_o = self.planetary_efficiency, self.final_drive_efficiency
        return (
            self.turbine_inertia
            + self.transmission_inertia / (i_m**2 * eta_m)
            + self.wheels_inertia / (i_o**2 * i_m**2 * eta_o * eta_m)
        )

    def output_rotating_mass_coefficient(self, mass: float, variant: str = "physical") -> float:
        """δ_out [1]: the rotating-mass factor of the inertias downstream of the gearset only, the
        same in every gear: 1 + (J_transm i_o² η_o + ΣJ_w)/(m r_d²) (the turbine left out; "paper"
        counts the wheels twice, as eq. (44))."""
        r2 = self.wheel_radius**2
        coefficient = 1.0 + (self.transmission_inertia * self.final_drive_ratio**2 * self.final_drive_efficiency
                             + self.wheels_inertia) / (mass * r2)
        if variant == "paper":
            coefficient += self.wheels_inertia / (mass * r2)
        return coefficient

    def rotating_mass_coefficient(self, mass: float, variant: str = "physical") -> float:
        """δ_m [1]: 1 + J2 (i_o i_m)² η_o η_m /(m r_d²) ("physical", docs/model.md).

        "paper" is eq. (44) as printed, which adds ΣJ_w/(m r_d²) although J2 already holds the
        wheels (eq. 33): the wheel inertia is counted twice.
        """
        if variant not in ROTATING_MASS_VARIANTS:
            raise ValueError(f"rotating-mass variant {variant!r}: must be one of {ROTATING_MASS_VARIANTS}")
        r2 = self.wheel_radius**2
        coefficient = 1.0 + self.secondary_inertia() * self.overall_ratio**2 * self.overall_efficiency / (
            mass * r2
        )
        if variant == "paper":
            coefficient += self.wheels_inertia / (mass * r2)
        return coefficient
