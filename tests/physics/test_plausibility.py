"""The figures behind the data warnings (docs/model.md, "Making your own car"), by hand."""
import pytest

from hdtc_physics.equilibrium import max_torque_point, stall_pump_speed
from hdtc_physics.plausibility import longest_shift, stall_fraction, turbine_energy_share

from support import build_paper_model


def test_the_turbine_energy_share_is_its_inertia_at_the_wheels_over_the_mass():
    """The paper's car at i_m = 1: J_t (i_o i_m / r_d)^2 / m = 0.9 (8.5 / 0.273)^2 / 1200 = 0.72707
    (its turbine holds 73 % of the car's kinetic energy), at i_m = 1.5 2.25 times that; warned above 5 %."""
    model, _ = build_paper_model(1.0)
    share = turbine_energy_share(model)
    assert share.value == pytest.approx(0.9 * (8.5 / 0.273) ** 2 / 1200.0, rel=1e-12)
    assert share.value == pytest.approx(0.72707, abs=1e-5) and share.limit == 0.05
    assert turbine_energy_share(build_paper_model(1.5)[0]).value == pytest.approx(2.25 * share.value, rel=1e-12)


def test_a_multi_speed_car_is_judged_in_its_top_gear():
    """Four gears 2.4 / 1.5 / 1.0 / 0.75: the share is the top gear's, 0.75^2 of the one-gear 1.0 car's."""
    model, _ = build_paper_model(2.4, gear_count=4, gear_ratio_2=1.5, gear_ratio_3=1.0, gear_ratio_4=0.75)
    one_gear = turbine_energy_share(build_paper_model(1.0)[0]).value
    assert turbine_energy_share(model).value == pytest.approx(0.75 ** 2 * one_gear, rel=1e-12)


def test_the_stall_fraction_is_the_stall_engine_speed_over_the_torque_peaks():
    """The paper's car stalls its engine at 1373 rpm against the 4146 rpm of its largest torque: 0.331."""
    model, _ = build_paper_model(1.0)
    side = model.engine_side
    expected = side.reducer.engine_speed(stall_pump_speed(side, 1.0)) / max_torque_point(side.engine.full_load).speed
    figure = stall_fraction(model)
    assert figure.value == pytest.approx(expected, rel=1e-12) and figure.value == pytest.approx(0.3312, abs=1e-4)
    assert figure.limit == 0.5


def test_the_longest_shift_is_the_longest_inertia_phase():
    shifts = [{"time": 1.0, "duration": 0.4}, {"time": 5.0, "duration": 3.1}, {"time": 9.0, "duration": None}]
    assert longest_shift(shifts)["time"] == 5.0 and longest_shift([]) is None
