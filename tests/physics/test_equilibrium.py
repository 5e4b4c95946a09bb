"""Stall point, pump equilibrium and the reducer matching rule (eq. 56), computed independently."""
import math

import pytest
from scipy.optimize import brentq

from hdtc_physics.equilibrium import (
    max_power_point,
    pump_equilibrium_speed,
    reducer_ratio_for_stall_speed,
    stall_pump_speed,
)
from hdtc_physics.units import rad_s_to_rpm

from support import build_paper_model


def m_full(n_rev_s):
    return 43.37 + 5.064 * n_rev_s + 4.351e-2 * n_rev_s**2 - 7.163e-4 * n_rev_s**3 - 6.173e-7 * n_rev_s**4


def stall_engine_speed_by_hand(fuel):
    """φ M_full(n_e) i_r η_r = λ(0) ρ D⁵ (n_e/i_r)², solved in rev/s with scipy."""
    lam_rho_d5 = 0.972 * 870.0 * 0.11**5

    def residual(n_e):
        return fuel * m_full(n_e) * 0.35 * 0.96 - lam_rho_d5 * (n_e / 0.35) ** 2

    return brentq(residual, 1.0, 100.0, xtol=1e-14) * 2 * math.pi


@pytest.mark.parametrize("fuel", [1.0, 0.75, 0.5])
def test_stall_point_against_independent_solution(model_im1, fuel):
    pump_speed = stall_pump_speed(model_im1.engine_side, fuel)
    assert 0.35 * pump_speed == pytest.approx(stall_engine_speed_by_hand(fuel), rel=1e-10)
    assert model_im1.engine_side.pump_acceleration(pump_speed, 0.0, fuel) == pytest.approx(0.0, abs=1e-9)


def test_stall_engine_speed_of_the_paper_reducer(model_im1):
    """With i_r = 0.35 the engine stalls at about 1373 rpm at full fuel."""
    assert rad_s_to_rpm(0.35 * stall_pump_speed(model_im1.engine_side, 1.0)) == pytest.approx(1373.1, abs=0.1)


def test_pump_equilibrium_with_turbine_turning(model_im1):
    side = model_im1.engine_side
    for turbine_speed in (300.0, 900.0, 1500.0):
        pump_speed = pump_equilibrium_speed(side, turbine_speed, 1.0)
        assert pump_speed > turbine_speed, "driving: the pump runs ahead of the turbine"
        assert side.pump_acceleration(pump_speed, turbine_speed, 1.0) == pytest.approx(0.0, abs=1e-9)
        slope = (side.pump_acceleration(pump_speed + 1e-3, turbine_speed, 1.0)
                 - side.pump_acceleration(pump_speed - 1e-3, turbine_speed, 1.0))
        assert slope < 0.0, "a stable equilibrium"


def test_pump_equilibrium_in_overrun_with_friction():
    model, _ = build_paper_model(1.0, friction_torque=20.0)
    side = model.engine_side
    pump_speed = pump_equilibrium_speed(side, 900.0, 0.0)
    assert pump_speed < 900.0, "fuel off with friction: the turbine drives the pump (i > 1)"
    assert side.pump_acceleration(pump_speed, 900.0, 0.0) == pytest.approx(0.0, abs=1e-9)


def test_reducer_matching_rule_eq56_by_hand(model_im1):
    """i_r = ∛(λ ρ D⁵ n_e² / (M_e η_r)) with n_e = 0.8 × the max-power speed, in rev/s."""
    side = model_im1.engine_side
    full_load = side.engine.full_load
    target = 0.8 * max_power_point(full_load).speed
    n_e = target / (2 * math.pi)
    expected = (0.972 * 870.0 * 0.11**5 * n_e**2 / (m_full(n_e) * 0.96)) ** (1 / 3)
    ratio = reducer_ratio_for_stall_speed(full_load, side.converter, 0.96, target)
    assert ratio == pytest.approx(expected, rel=1e-12)
    assert ratio == pytest.approx(0.5633, abs=1e-4)


def test_reducer_matching_round_trip():
    """A reducer chosen by eq. (56) stalls the engine exactly at the target speed."""
    model, _ = build_paper_model(1.0)
    target = 0.8 * max_power_point(model.engine_side.engine.full_load).speed
    ratio = reducer_ratio_for_stall_speed(model.engine_side.engine.full_load, model.engine_side.converter,
                                          0.96, target)
    matched, _ = build_paper_model(1.0, reducer_ratio=ratio)
    assert ratio * stall_pump_speed(matched.engine_side, 1.0) == pytest.approx(target, rel=1e-9)
