"""Driveline (eqs. 13, 33, 39, 44), road loads and the vehicle side against hand calculations."""
import math

import pytest

from hdtc_physics.road import aero_drag, grade_resistance, rolling_resistance_limit
from hdtc_physics.units import grade_percent_to_angle

from support import build_paper_model

M, R_D, F, KA, G = 1200.0, 0.273, 0.02, 0.525, 9.81


@pytest.mark.parametrize("planetary_ratio, physical, paper", [(1.0, 2.5459, 2.6018), (1.5, 3.4187, 3.4746)])
def test_rotating_mass_coefficient(planetary_ratio, physical, paper):
    """δ_m of the design (docs/model.md): physical and eq. (44) as printed, to the 4 printed decimals."""
    model, _ = build_paper_model(planetary_ratio)
    assert model.vehicle_side.rotating_mass_coefficient == pytest.approx(physical, abs=5e-5)
    paper_model, _ = build_paper_model(planetary_ratio, rotating_mass="paper")
    assert paper_model.vehicle_side.rotating_mass_coefficient == pytest.approx(paper, abs=5e-5)


def test_secondary_inertia_eq33_by_hand(model_im1):
    expected = 0.90 + 1.0 / (1.0 * 0.98) + 5.0 / (8.5**2 * 1.0 * 0.98 * 0.98)
    assert model_im1.vehicle_side.driveline.secondary_inertia() == pytest.approx(expected, rel=1e-14)


def test_turbine_speed_eq39_and_tractive_force_eq13(model_im15):
    driveline = model_im15.vehicle_side.driveline
    assert driveline.turbine_speed(20.0) == pytest.approx(20.0 * 8.5 * 1.5 / R_D, rel=1e-15)
    ratio, eta = 8.5 * 1.5, 0.98 * 0.98
    assert driveline.tractive_force(100.0, 300.0) == pytest.approx(100.0 * ratio * eta / R_D, rel=1e-14)
    assert driveline.tractive_force(-100.0, 300.0) == pytest.approx(-100.0 * ratio / eta / R_D, rel=1e-14), (
        "engine braking: power flows from the wheels, efficiency divides")
    assert driveline.tractive_force(100.0, -300.0) == pytest.approx(100.0 * ratio / eta / R_D, rel=1e-14), (
        "rolling backwards against the converter: power flows from the wheels")


def test_road_loads_by_hand():
    u = grade_percent_to_angle(15.0)
    assert rolling_resistance_limit(F, M, G, u) == pytest.approx(F * M * G / math.sqrt(1 + 0.15**2), rel=1e-14)
    assert grade_resistance(M, G, u) == pytest.approx(M * G * 0.15 / math.sqrt(1 + 0.15**2), rel=1e-14)
    assert aero_drag(KA, 30.0) == pytest.approx(KA * 900.0)
    assert aero_drag(KA, -30.0) == pytest.approx(-KA * 900.0), "drag opposes backward motion too"


def test_vehicle_acceleration_by_hand(model_im1):
    vehicle = model_im1.vehicle_side
    delta = vehicle.rotating_mass_coefficient
    force = 150.0 * 8.5 * 0.98 * 0.98 / R_D
    expected = (force - KA * 20.0**2 - F * M * G) / (M * delta)
    assert vehicle.acceleration(20.0, 150.0, 0.0) == pytest.approx(expected, rel=1e-14)


def test_standstill_is_held_by_rolling_resistance(model_im1):
    vehicle = model_im1.vehicle_side
    holding_torque = 0.99 * F * M * G * R_D / (8.5 * 0.98 * 0.98)  # F_o just below f m g
    assert vehicle.acceleration(0.0, holding_torque, 0.0) == 0.0
    assert vehicle.holds_at_rest(holding_torque, 0.0)
    assert vehicle.acceleration(0.0, 1.02 * holding_torque / 0.99, 0.0) > 0.0
    assert vehicle.acceleration(0.0, 0.0, grade_percent_to_angle(30.0)) < 0.0, "rolls back on a steep grade"
    assert vehicle.acceleration(0.0, 0.0, grade_percent_to_angle(1.0)) == 0.0, "held on a gentle grade"


def test_dynamic_factor_identity_while_moving(model_im15):
    """D = f cos u + sin u + δ_m (dv/dt)/g (eq. 57) at states across the operating range."""
    vehicle = model_im15.vehicle_side
    for speed, torque, grade_percent in [(5.0, 250.0, 0.0), (25.0, 120.0, 4.0), (40.0, 60.0, -2.0)]:
        u = grade_percent_to_angle(grade_percent)
        out = vehicle.outputs(speed, torque, u)
        identity = F * math.cos(u) + math.sin(u) + vehicle.rotating_mass_coefficient * out.acceleration / G
        assert out.dynamic_factor == pytest.approx(identity, rel=1e-13)
        assert out.resistance_force == pytest.approx(F * M * G * math.cos(u), rel=1e-10)


def test_steady_speed_under_constant_torque(model_im1):
    vehicle = model_im1.vehicle_side
    torque = 100.0
    expected = math.sqrt((torque * 8.5 * 0.98**2 / R_D - F * M * G) / KA)
    speed = vehicle.steady_speed(torque, 0.0)
    assert speed == pytest.approx(expected, rel=1e-14)
    assert vehicle.acceleration(speed, torque, 0.0) == pytest.approx(0.0, abs=1e-12)
