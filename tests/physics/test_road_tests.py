"""Road-test figures (docs/vehicle-tests.md) against closed forms and hand calculations."""
import math

import numpy as np
import pytest

from hdtc_physics.equilibrium import pump_equilibrium_speed, stall_pump_speed
from hdtc_physics.road_tests import (SPEED_80_KMH, SPEED_100_KMH, cruise_fuel_supply, first_crossing,
                                     gradeability, max_start_grade_percent, model_figures, standing_start,
                                     steady_dynamic_factor)
from hdtc_physics.stepping import advance_vehicle

from support import build_paper_model


def test_crossings_of_a_constant_acceleration_are_exact():
    """v = a t, s = a t²/2 sampled every 0.05 s: the cubic Hermite holds them exactly."""
    a = 0.7
    time = np.arange(0.0, 80.0, 0.05)
    figures = standing_start(time, a * time, np.full_like(time, a), a * time**2 / 2)
    assert figures["time_0_100_kmh"] == pytest.approx(SPEED_100_KMH / a, rel=1e-12)
    for metres in (400, 1000):
        assert figures[f"time_0_{metres}_m"] == pytest.approx(math.sqrt(2 * metres / a), rel=1e-12)
        assert figures[f"speed_at_{metres}_m"] == pytest.approx(math.sqrt(2 * metres * a), rel=1e-12)


def test_a_figure_not_reached_is_none():
    time = np.arange(0.0, 10.0, 0.05)
    figures = standing_start(time, 0.5 * time, np.full_like(time, 0.5), 0.25 * time**2)
    assert figures == {"time_0_100_kmh": None, "time_0_400_m": None, "speed_at_400_m": None,
                       "time_0_1000_m": None, "speed_at_1000_m": None}


def test_a_constant_force_car_without_drag_has_the_closed_form_times():
    """The Vehicle side with no drag under a constant turbine torque: a = (F_o − f m g)/(m δ_m),
    integrated by the FMU's own stepper; the figures from its samples match t = v/a, √(2 s/a)."""
    model, _ = build_paper_model(1.5, aero_drag_factor=0.0)
    vehicle = model.vehicle_side
    torque = 120.0
    force = vehicle.driveline.tractive_force(torque, 1.0)
    a = (force - vehicle.rolling_resistance_coefficient * vehicle.mass * vehicle.gravity) / (
        vehicle.mass * vehicle.rotating_mass_coefficient)
    step, speed, distance = 0.05, 0.0, 0.0
    rows = [(0.0, 0.0, 0.0)]
    for k in range(1, 2000):
        speed, distance, _ = advance_vehicle(vehicle, speed, distance, torque, 0.0, 0.0, 0.0, 0.0, step, 0.05)
        rows.append((k * step, speed, distance))
    time, v, s = (np.array(column) for column in zip(*rows))
    figures = standing_start(time, v, np.full_like(time, a), s)
    assert figures["time_0_100_kmh"] == pytest.approx(SPEED_100_KMH / a, rel=1e-9)
    assert figures["time_0_400_m"] == pytest.approx(math.sqrt(800 / a), rel=1e-9)
    assert figures["speed_at_1000_m"] == pytest.approx(math.sqrt(2000 * a), rel=1e-9)


def test_cruise_fuel_balances_the_road_loads_by_hand(model_im15):
    """At φ_80 the tractive force, with the pump in equilibrium, equals rolling resistance plus drag."""
    fuel = cruise_fuel_supply(model_im15, SPEED_80_KMH)
    vehicle, side = model_im15.vehicle_side, model_im15.engine_side
    turbine_speed = SPEED_80_KMH * 8.5 * 1.5 / 0.273
    pump_speed = pump_equilibrium_speed(side, turbine_speed, fuel)
    turbine_torque = side.converter.torques(pump_speed, turbine_speed)[1]
    force = turbine_torque * 8.5 * 1.5 * 0.98 * 0.98 / 0.273
    loads = 0.02 * 1200 * 9.81 + 0.525 * SPEED_80_KMH**2
    assert force == pytest.approx(loads, rel=1e-9)
    assert 0.0 < fuel < 1.0


def test_start_grade_from_the_stall_torque_by_hand(model_im1):
    side = model_im1.engine_side
    pump_speed = stall_pump_speed(side, 1.0)
    turbine_torque = side.converter.torques(pump_speed, 0.0)[1]
    d_stall = turbine_torque * 8.5 * 1.0 * 0.98 * 0.98 / 0.273 / (1200 * 9.81)
    u = math.asin(d_stall / math.hypot(1.0, 0.02)) - math.atan(0.02)
    assert max_start_grade_percent(model_im1, 1.0) == pytest.approx(100 * math.tan(u), rel=1e-12)
    assert math.sin(u) + 0.02 * math.cos(u) == pytest.approx(d_stall, rel=1e-12)


def test_more_fuel_climbs_steeper_and_needs_no_more_cruise_fuel(model_im1, model_im15):
    for model in (model_im1, model_im15):
        grades = [max_start_grade_percent(model, fuel) for fuel in (0.5, 0.75, 1.0)]
        assert grades[0] < grades[1] < grades[2]
        assert model_figures(model, 0.5)["cruise_fuel_supply_80_kmh"] == model_figures(model, 1.0)[
            "cruise_fuel_supply_80_kmh"], "the cruise fuel is a property of the car and the road"


def test_gradeability_is_the_grade_of_the_steady_dynamic_factor(model_im15):
    points = gradeability(model_im15, 1.0, [0.0, 10.0, 25.0])
    for point in points:
        u = math.atan(point.grade_percent / 100)
        assert math.sin(u) + 0.02 * math.cos(u) == pytest.approx(point.dynamic_factor, rel=1e-12)
        assert point.dynamic_factor == steady_dynamic_factor(model_im15, 1.0, point.speed)
    assert points[0].grade_percent == max_start_grade_percent(model_im15, 1.0)


def test_a_first_crossing_at_the_first_sample():
    assert first_crossing([0.0, 1.0], [5.0, 6.0], [1.0, 1.0], 4.0) == 0.0


def test_standing_start_figures_need_a_standing_start():
    """A run from a cruise at 80 km/h has no 0-100 km/h, 0-400 m or 0-1000 m: all None."""
    time = np.linspace(0.0, 60.0, 601)
    speed = 22.0 + 0.2 * time
    figures = standing_start(time, speed, np.full_like(time, 0.2), 22.0 * time + 0.1 * time**2)
    assert set(figures) == {"time_0_100_kmh", "time_0_400_m", "speed_at_400_m", "time_0_1000_m", "speed_at_1000_m"}
    assert all(value is None for value in figures.values()), figures


def test_a_level_reached_to_round_off_is_reached():
    """A kick-down run stopped by its 120 km/h event may end a few ulps short of the level: that is
    its crossing, the last sample's time (it was once None, the run 7e-15 m/s short)."""
    level = 120.0 / 3.6
    time = np.array([0.0, 1.0, 2.0])
    speed = np.array([level - 1.0, level - 0.5, level - 7e-15])
    assert first_crossing(time, speed, np.full(3, 0.5), level) == 2.0
    assert first_crossing(time, speed - 1e-6, np.full(3, 0.5), level) is None
