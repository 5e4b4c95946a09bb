"""Hydrodynamic torque converter: pump and turbine torque from the λ characteristic (eqs. 2, 4, 5, 12).

M_p = λ_p(i) ρ D⁵ n_p² with n_p in rev/s (docs/model.md, Torque converter), M_T = k(i) M_p, i = ω_T/ω_p.
Outside the fitted range the characteristic is regularised (docs/model.md, Regularisation):

* i < 0 (turbine backwards, pump forwards): the values at i = 0 (slopes at i = 0 are the
  forward ones, as a car driving off from stall sees them);
* i_c < i ≤ 1 with s = (i − i_c)/(1 − i_c):
  λ = λ_c (1 − s²) + λ'_c (1 − i_c) s (1 − s)²  — zero at i = 1 (no torque at zero slip). The
  second term carries the fitted slope λ'_c across i_c so λ is C1 there too; it vanishes for a
  flat λ (the paper's λ'_c = 6e-5 changes λ by < 1e-6) and does not alter the slope at i = 1;
  k = cubic Hermite from (k_c, k'_c) at i_c to (1, slope 0) at i = 1;
* i > 1 (overrun, the turbine drives the pump): a mirrored fluid coupling,
  M_p = −λ(1/i) ρ D⁵ n_T², k = 1; C1 at i = 1 and bounded as the pump stops.

A pump turning backwards is treated by symmetry, M(−ω_p, −ω_T) = −M(ω_p, ω_T).
"""
import math
from dataclasses import dataclass, field
from typing import NamedTuple, Union

from .curves import Polynomial, Table
from .units import TWO_PI

Curve = Union[Polynomial, Table]

CAPACITY_FACTOR_UNITS = ("rpm/sqrt(N.m)", "rad/s/sqrt(N.m)")
_SPEED_PER_REV_S = {"rpm/sqrt(N.m)": 60.0, "rad/s/sqrt(N.m)": TWO_PI}


def pump_torque_coefficient_from_capacity_factor(
    capacity_factor: float, unit: str, fluid_density: float, active_diameter: float
) -> float:
    """λ_p from an SAE J643 capacity factor K = n_P/√M_P (unit "rpm/sqrt(N.m)" or "rad/s/sqrt(N.m)").

    M_P = (n_P/K)² and M_P = λ ρ D⁵ n_P,rev/s² give λ = (speed units per rev/s)² / (K² ρ D⁵), exactly.
    """
    per_rev_s = _SPEED_PER_REV_S[unit]
    return per_rev_s**2 / (capacity_factor**2 * fluid_density * active_diameter**5)


def capacity_factor_from_pump_torque_coefficient(
    pump_torque_coefficient: float, unit: str, fluid_density: float, active_diameter: float
) -> float:
    """Inverse of `pump_torque_coefficient_from_capacity_factor` (λ > 0)."""
    per_rev_s = _SPEED_PER_REV_S[unit]
    return per_rev_s / math.sqrt(pump_torque_coefficient * fluid_density * active_diameter**5)


class ConverterPoint(NamedTuple):
    """The converter's torques and their partial derivatives at one operating point."""

    pump_torque: float            # M_p [N·m], load torque on the pump
    turbine_torque: float         # M_T [N·m], driving torque on the turbine shaft
    pump_torque_by_pump_speed: float      # ∂M_p/∂ω_p [N·m·s/rad]
    pump_torque_by_turbine_speed: float   # ∂M_p/∂ω_T
    turbine_torque_by_pump_speed: float   # ∂M_T/∂ω_p
    turbine_torque_by_turbine_speed: float  # ∂M_T/∂ω_T


@dataclass(frozen=True)
class ConverterCharacteristic:
    """Dimensionless characteristic: λ_p(i) and k(i) on the fitted range [0, valid_speed_ratio]."""

    pump_torque_coefficient: Curve
    torque_ratio: Curve
    valid_speed_ratio: float
    source: str = ""


@dataclass(frozen=True)
class Converter:
    """A converter of active diameter D [m] filled with fluid of density ρ [kg/m³]."""

    characteristic: ConverterCharacteristic
    fluid_density: float
    active_diameter: float
    coupling_start_speed_ratio: float = 0.9
    # Derived constants, computed once: M_p = λ · capacity · ω_p² with ω in rad/s.
    capacity: float = field(init=False)
    _lambda_c: float = field(init=False)
    _lambda_slope_c: float = field(init=False)
    _k_c: float = field(init=False)
    _k_slope_c: float = field(init=False)

    def __post_init__(self):
        i_c = self.coupling_start_speed_ratio
        lam, k = self.characteristic.pump_torque_coefficient, self.characteristic.torque_ratio
        set_ = object.__setattr__
        set_(self, "capacity", self.fluid_density * self.active_diameter**5 / TWO_PI**2)
        set_(self, "_lambda_c", lam.value(i_c))
        set_(self, "_lambda_slope_c", lam.derivative(i_c))
        set_(self, "_k_c", k.value(i_c))
        set_(self, "_k_slope_c", k.derivative(i_c))

    # -- characteristic with regularisation, for 0 <= i <= 1 (i < 0 uses i = 0) -----------------
    def pump_torque_coefficient(self, speed_ratio: float) -> float:
        """Effective λ(i) for i ≤ 1 (dimensionless, for n_p in rev/s)."""
        return self._lambda_and_slope(speed_ratio)[0]

    def torque_ratio(self, speed_ratio: float) -> float:
        """Effective k(i) for any i (k = 1 in overrun)."""
        if speed_ratio >= 1.0:
            return 1.0
        return self._k_and_slope(speed_ratio)[0]

    def _lambda_and_slope(self, i: float):
        i_c = self.coupling_start_speed_ratio
        if i < 0.0:
            return self.characteristic.pump_torque_coefficient.value(0.0), 0.0
        if i <= i_c:
            curve = self.characteristic.pump_torque_coefficient
            return curve.value(i), curve.derivative(i)
        width = 1.0 - i_c
        s = (i - i_c) / width
        one_minus = 1.0 - s
        slope_term = self._lambda_slope_c * width
        value = self._lambda_c * (1.0 - s * s) + slope_term * s * one_minus * one_minus
        d_ds = -2.0 * self._lambda_c * s + slope_term * (one_minus * one_minus - 2.0 * s * one_minus)
        return value, d_ds / width

    def _k_and_slope(self, i: float):
        i_c = self.coupling_start_speed_ratio
        if i < 0.0:
            return self.characteristic.torque_ratio.value(0.0), 0.0
        if i <= i_c:
            curve = self.characteristic.torque_ratio
            return curve.value(i), curve.derivative(i)
        width = 1.0 - i_c
        s = (i - i_c) / width
        s2 = s * s
        s3 = s2 * s
        k_c, m_c = self._k_c, self._k_slope_c * width
        value = (2 * s3 - 3 * s2 + 1) * k_c + (s3 - 2 * s2 + s) * m_c + (-2 * s3 + 3 * s2)
        d_ds = (6 * s2 - 6 * s) * k_c + (3 * s2 - 4 * s + 1) * m_c + (-6 * s2 + 6 * s)
        return value, d_ds / width

    def _lambda_value(self, i: float) -> float:
        """λ(i) alone: the hot-path twin of `_lambda_and_slope` (same formulas, no slope)."""
        i_c = self.coupling_start_speed_ratio
        if i <= i_c:
            return self.characteristic.pump_torque_coefficient.value(i if i > 0.0 else 0.0)
        s = (i - i_c) / (1.0 - i_c)
        one_minus = 1.0 - s
        return one_minus * (self._lambda_c * (1.0 + s) + self._lambda_slope_c * (1.0 - i_c) * s * one_minus)

    def _k_value(self, i: float) -> float:
        """k(i) alone for i < 1: the hot-path twin of `_k_and_slope`."""
        i_c = self.coupling_start_speed_ratio
        if i <= i_c:
            return self.characteristic.torque_ratio.value(i if i > 0.0 else 0.0)
        s = (i - i_c) / (1.0 - i_c)
        s2 = s * s
        return (2.0 * s2 * s - 3.0 * s2 + 1.0) * (self._k_c - 1.0) + (s2 * s - 2.0 * s2 + s) * self._k_slope_c * (
            1.0 - i_c) + 1.0

    # -- torques ----------------------------------------------------------------------------
    def torques(self, pump_speed: float, turbine_speed: float):
        """(M_p, M_T) [N·m] at pump speed ω_p and turbine speed ω_T [rad/s] (eqs. 4, 12)."""
        if pump_speed < 0.0 or (pump_speed == 0.0 and turbine_speed < 0.0):
            pump_torque, turbine_torque = self.torques(-pump_speed, -turbine_speed)
            return -pump_torque, -turbine_torque
        if turbine_speed > pump_speed:  # overrun: mirrored coupling driven by the turbine
            pump_torque = -self._lambda_value(pump_speed / turbine_speed) * self.capacity * turbine_speed * turbine_speed
            return pump_torque, pump_torque
        if pump_speed == 0.0:
            return 0.0, 0.0
        i = turbine_speed / pump_speed
        pump_torque = self._lambda_value(i) * self.capacity * pump_speed * pump_speed
        return pump_torque, self._k_value(i) * pump_torque

    def operating_point(self, pump_speed: float, turbine_speed: float) -> ConverterPoint:
        """Torques with their partial derivatives (for interface Jacobians and tests)."""
        if pump_speed < 0.0 or (pump_speed == 0.0 and turbine_speed < 0.0):
            p = self.operating_point(-pump_speed, -turbine_speed)
            return ConverterPoint(-p.pump_torque, -p.turbine_torque, *p[2:])
        capacity = self.capacity
        if turbine_speed > pump_speed:
            r = pump_speed / turbine_speed
            lam, lam_slope = self._lambda_and_slope(r)
            pump_torque = -lam * capacity * turbine_speed**2
            by_pump = -capacity * lam_slope * turbine_speed
            by_turbine = -capacity * (2.0 * lam * turbine_speed - lam_slope * pump_speed)
            return ConverterPoint(pump_torque, pump_torque, by_pump, by_turbine, by_pump, by_turbine)
        if pump_speed == 0.0:
            return ConverterPoint(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        i = turbine_speed / pump_speed
        lam, lam_slope = self._lambda_and_slope(i)
        k, k_slope = self._k_and_slope(i)
        pump_torque = lam * capacity * pump_speed**2
        by_pump = capacity * (2.0 * lam * pump_speed - lam_slope * turbine_speed)
        by_turbine = capacity * lam_slope * pump_speed
        di_by_pump, di_by_turbine = -i / pump_speed, 1.0 / pump_speed
        return ConverterPoint(
            pump_torque,
            k * pump_torque,
            by_pump,
            by_turbine,
            k_slope * di_by_pump * pump_torque + k * by_pump,
            k_slope * di_by_turbine * pump_torque + k * by_turbine,
        )
