"""Engine full-load torque, fuel model, reducer and J1 against hand calculations."""
import math

import pytest

from hdtc_physics.data import load_full_load_curve
from hdtc_physics.engine import FRICTION_FADE_SPEED, Engine, Reducer, primary_inertia
from hdtc_physics.equilibrium import max_power_point, max_torque_point, zero_torque_speed
from hdtc_physics.units import rad_s_to_rpm, rpm_to_rad_s

from support import DATA


def m_full_by_hand(n_rev_s: float) -> float:
    """Table 1 as read in docs/model.md, n in rev/s."""
    return 43.37 + 5.064 * n_rev_s + 4.351e-2 * n_rev_s**2 - 7.163e-4 * n_rev_s**3 - 6.173e-7 * n_rev_s**4


@pytest.fixture(scope="module")
def full_load():
    return load_full_load_curve(DATA / "engine_full_load.toml")


@pytest.mark.parametrize("rpm", [600.0, 1373.0, 3000.0, 4146.0, 6000.0, 7000.0])
def test_full_load_polynomial_points(full_load, rpm):
    expected = m_full_by_hand(rpm / 60.0)
    assert full_load.torque(rpm_to_rad_s(rpm)) == pytest.approx(expected, rel=1e-12), f"M_full({rpm} rpm)"


def test_full_load_characteristic_points_of_the_design(full_load):
    """docs/model.md: 350.6 N·m at 4146 rpm, 169 kW at 4977 rpm, zero torque at 6913 rpm."""
    peak = max_torque_point(full_load)
    power = max_power_point(full_load)
    assert peak.torque == pytest.approx(350.6, abs=0.05)
    assert rad_s_to_rpm(peak.speed) == pytest.approx(4146, abs=1.0)
    assert power.power == pytest.approx(169.3e3, abs=50.0)
    assert rad_s_to_rpm(power.speed) == pytest.approx(4977, abs=1.0)
    assert rad_s_to_rpm(zero_torque_speed(full_load)) == pytest.approx(6913, abs=1.0)


def test_engine_braking_above_zero_torque_speed_is_kept(full_load):
    """Not clamped: at 7000 rpm the curve gives −25.4 N·m (paper_vehicle.toml table)."""
    assert full_load.torque(rpm_to_rad_s(7000)) == pytest.approx(-25.4, abs=0.05)


def test_table_form_reproduces_polynomial(full_load):
    table = load_full_load_curve(DATA / "engine_full_load_table.toml")
    for rpm in range(600, 7001, 200):  # the knots, rounded to 0.1 N·m in the file
        assert table.torque(rpm_to_rad_s(rpm)) == pytest.approx(full_load.torque(rpm_to_rad_s(rpm)), abs=0.051)
    for rpm in range(700, 6901, 200):  # between knots: interpolation error of the cubic
        assert table.torque(rpm_to_rad_s(rpm)) == pytest.approx(full_load.torque(rpm_to_rad_s(rpm)), abs=0.3)


def test_fuel_models(full_load):
    omega = rpm_to_rad_s(3000)
    m_full = m_full_by_hand(50.0)
    assert Engine(full_load).torque(omega, 0.5) == pytest.approx(0.5 * m_full, rel=1e-12)
    friction = Engine(full_load, friction_torque=20.0)
    assert friction.torque(omega, 0.5) == pytest.approx(0.5 * (m_full + 20.0) - 20.0, rel=1e-12)
    assert friction.torque(omega, 0.0) == pytest.approx(-20.0, rel=1e-12), "motored engine"
    assert friction.torque(omega, 1.0) == pytest.approx(m_full, rel=1e-12), "full load unchanged"
    half_fade = 0.5 * FRICTION_FADE_SPEED
    assert friction.torque(half_fade, 0.0) == pytest.approx(-10.0, rel=1e-12), "friction fades at rest"
    assert friction.torque(0.0, 0.0) == 0.0


def test_reducer_efficiency_follows_power_flow():
    reducer = Reducer(0.35, 0.96)
    assert reducer.pump_side_torque(300.0, 400.0) == pytest.approx(300.0 * 0.35 * 0.96, rel=1e-15)
    assert reducer.pump_side_torque(-30.0, 400.0) == pytest.approx(-30.0 * 0.35 / 0.96, rel=1e-15)
    assert reducer.pump_side_torque(50.0, 0.0) == pytest.approx(50.0 * 0.35 * 0.96, rel=1e-15)
    assert reducer.engine_speed(1000.0) == pytest.approx(350.0)


def test_primary_inertia_eq20():
    """J1 = 0.92 + 0.1 · 0.35² · 0.96 = 0.93176 kg·m²."""
    assert primary_inertia(0.92, 0.1, Reducer(0.35, 0.96)) == pytest.approx(0.93176, abs=1e-12)


def test_speed_conversion_exact():
    assert rpm_to_rad_s(60.0) == pytest.approx(2 * math.pi, rel=1e-15)
