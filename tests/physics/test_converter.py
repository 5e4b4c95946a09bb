"""Torque converter: λ form by hand, the regularisation of docs/model.md, Regularisation, invariants, J643 conversion."""
import math

import numpy as np
import pytest

from hdtc_physics.converter import (
    Converter,
    ConverterPoint,
    capacity_factor_from_pump_torque_coefficient,
    pump_torque_coefficient_from_capacity_factor,
)
from hdtc_physics.data import load_converter_characteristic
from hdtc_physics.powertrain import speed_ratio_rate

from support import DATA

RHO, D, I_C = 870.0, 0.11, 0.9


@pytest.fixture(scope="module")
def characteristic():
    return load_converter_characteristic(DATA / "converter_lambda.toml")[0]


@pytest.fixture(scope="module")
def converter(characteristic):
    return Converter(characteristic, RHO, D, I_C)


def test_lambda_and_k_by_hand(converter):
    assert converter.pump_torque_coefficient(0.5) == pytest.approx(0.972 + 5.073e-14 * 0.5 + 3.313e-5 * 0.25, rel=1e-14)
    assert converter.torque_ratio(0.5) == pytest.approx(1.167 - 0.1161 * 0.5 + 9.779e-4 * 0.25, rel=1e-14)


def test_pump_and_turbine_torque_by_hand(converter):
    """M_p = λ ρ D⁵ n_p² with n_p in rev/s; at ω_p = 400 rad/s, ω_T = 200 rad/s (i = 0.5)."""
    n_p = 400.0 / (2 * math.pi)
    lam = 0.972 + 5.073e-14 * 0.5 + 3.313e-5 * 0.25
    k = 1.167 - 0.1161 * 0.5 + 9.779e-4 * 0.25
    pump, turbine = converter.torques(400.0, 200.0)
    assert pump == pytest.approx(lam * RHO * D**5 * n_p**2, rel=1e-13)
    assert turbine == pytest.approx(k * lam * RHO * D**5 * n_p**2, rel=1e-13)


# Effective curves tabulated in the design's paper_vehicle.toml ([converter.regularization] points),
# computed there independently of this code: [i, k_eff, lambda_eff]. Six digits are printed; the
# slope term of our λ (C1 at i_c) moves λ by at most 1e-6 on this range.
DESIGN_POINTS = [
    (0.92, 1.05526, 0.933146), (0.94, 1.03937, 0.816503), (0.96, 1.02118, 0.622097),
    (0.98, 1.00622, 0.349930), (0.99, 1.00167, 0.184685), (1.00, 1.00000, 0.000000),
    (1.02, 1.00000, -0.357706), (1.05, 1.00000, -0.777621), (1.10, 1.00000, -1.166432),
    (1.20, 1.00000, -1.399713), (1.50, 1.00000, -2.187033), (2.00, 1.00000, -3.888033),
]


@pytest.mark.parametrize("i, k_expected, lam_expected", DESIGN_POINTS)
def test_regularised_curves_match_design_table(converter, i, k_expected, lam_expected):
    omega_p = 500.0
    pump, turbine = converter.torques(omega_p, i * omega_p)
    lam = pump / (converter.capacity * omega_p**2)  # λ_eff referred to the pump speed
    assert lam == pytest.approx(lam_expected, abs=2e-6), f"lambda_eff({i})"
    k = turbine / pump if pump != 0.0 else converter.torque_ratio(i)
    assert k == pytest.approx(k_expected, abs=1e-5), f"k_eff({i})"


def test_efficiency_never_exceeds_one(converter):
    for i in np.linspace(0.0, 1.0, 2001):
        eta = converter.torque_ratio(i) * i
        assert eta <= 1.0 + 1e-15, f"k*i = {eta} at i = {i}"


def test_zero_torque_at_zero_slip(converter):
    for omega in (50.0, 500.0, 2000.0):
        assert converter.torques(omega, omega) == (0.0, 0.0)


@pytest.mark.parametrize("i_join", [I_C, 1.0])
def test_continuity_of_value_and_slope(converter, i_join):
    """Torques and their (analytic, finite-difference-checked below) slopes agree on both sides."""
    omega_p, eps = 500.0, 1e-10
    left = converter.operating_point(omega_p, (i_join - eps) * omega_p)
    right = converter.operating_point(omega_p, (i_join + eps) * omega_p)
    torque_scale = converter.capacity * omega_p**2  # λ = 1 at this pump speed
    for name, a, b in zip(ConverterPoint._fields, left, right):
        scale = torque_scale if name.endswith("_torque") else torque_scale / omega_p
        assert abs(a - b) < 1e-6 * scale, f"{name} at i = {i_join}: {a} left, {b} right"


def test_overrun_torque_bounded_as_pump_stops(converter):
    """i > 1: M_p = −λ(1/i) ρ D⁵ n_T² → −λ(0) ρ D⁵ n_T² as ω_p → 0, never beyond max λ."""
    omega_t = 800.0
    lambda_max = max(converter.pump_torque_coefficient(i) for i in np.linspace(0.0, 1.0, 1001))
    limit = -lambda_max * converter.capacity * omega_t**2
    for omega_p in np.linspace(0.0, omega_t, 401):
        pump, turbine = converter.torques(omega_p, omega_t)
        assert limit - 1e-9 <= pump <= 0.0
        assert turbine == pump, "k = 1 in overrun"
    assert converter.torques(0.0, omega_t)[0] == pytest.approx(-0.972 * converter.capacity * omega_t**2, rel=1e-12)


def test_backward_turbine_uses_stall_values(converter):
    pump, turbine = converter.torques(400.0, -100.0)
    stall_pump, stall_turbine = converter.torques(400.0, 0.0)
    assert (pump, turbine) == (stall_pump, stall_turbine)


def test_symmetry_for_reversed_pump(converter):
    assert converter.torques(-400.0, -100.0) == tuple(-x for x in converter.torques(400.0, 100.0))


@pytest.mark.parametrize("omega_p, omega_t", [(400.0, 0.0), (400.0, 150.0), (500.0, 470.0), (500.0, 497.0),
                                              (300.0, 330.0), (100.0, 900.0), (400.0, -50.0)])
def test_partial_derivatives_against_finite_differences(converter, omega_p, omega_t):
    """Central differences; at stall (ω_T = 0, a kink by design) the forward difference."""
    point = converter.operating_point(omega_p, omega_t)
    h = 1e-4
    for index, (dp, dt) in enumerate([(h, 0.0), (0.0, h)]):
        plus = converter.torques(omega_p + dp, omega_t + dt)
        minus = converter.torques(omega_p - dp, omega_t - dt)
        if omega_t == 0.0 and dt:
            minus, span = converter.torques(omega_p, omega_t), h
        else:
            span = 2 * h
        fd_pump = (plus[0] - minus[0]) / span
        fd_turbine = (plus[1] - minus[1]) / span
        analytic_pump = point[2 + index]
        analytic_turbine = point[4 + index]
        assert analytic_pump == pytest.approx(fd_pump, rel=1e-6, abs=1e-8), f"dM_p, direction {index}"
        assert analytic_turbine == pytest.approx(fd_turbine, rel=1e-6, abs=1e-8), f"dM_T, direction {index}"
    assert (point.pump_torque, point.turbine_torque) == pytest.approx(converter.torques(omega_p, omega_t), rel=1e-14)


def test_capacity_factor_by_hand():
    """Design note: K = n/√M = 514 rpm/√(N·m) at the pump for λ = 0.972, ρ = 870, D = 0.11."""
    k_rpm = capacity_factor_from_pump_torque_coefficient(0.972, "rpm/sqrt(N.m)", RHO, D)
    assert k_rpm == pytest.approx(60.0 / math.sqrt(0.972 * RHO * D**5), rel=1e-14)
    assert k_rpm == pytest.approx(514.1, abs=0.05)
    k_rad = capacity_factor_from_pump_torque_coefficient(0.972, "rad/s/sqrt(N.m)", RHO, D)
    assert k_rad == pytest.approx(k_rpm * math.pi / 30.0, rel=1e-14)
    for unit in ("rpm/sqrt(N.m)", "rad/s/sqrt(N.m)"):
        back = pump_torque_coefficient_from_capacity_factor(
            capacity_factor_from_pump_torque_coefficient(0.8, unit, RHO, D), unit, RHO, D)
        assert back == pytest.approx(0.8, rel=1e-14)


def test_j643_file_round_trip(characteristic):
    """λ form → K table (data/paper/converter_j643.toml) → λ form: exact at the points, and the
    interpolated curves within 1e-6 of the polynomials between them."""
    j643, conditions = load_converter_characteristic(DATA / "converter_j643.toml")
    assert (conditions.active_diameter, conditions.fluid_density) == (D, RHO)
    for i in j643.pump_torque_coefficient.x:
        assert j643.pump_torque_coefficient.value(i) == pytest.approx(
            characteristic.pump_torque_coefficient.value(i), rel=1e-14)
        assert j643.torque_ratio.value(i) == pytest.approx(characteristic.torque_ratio.value(i), rel=1e-14)
    for i in np.linspace(0.0, 0.9, 181):
        assert abs(j643.pump_torque_coefficient.value(i) - characteristic.pump_torque_coefficient.value(i)) < 1e-6
        assert abs(j643.torque_ratio.value(i) - characteristic.torque_ratio.value(i)) < 1e-6
    lambda_converter = Converter(characteristic, RHO, D, I_C)
    j643_converter = Converter(j643, RHO, D, I_C)
    for omega_t in (0.0, 200.0, 450.0, 495.0, 520.0):
        a, b = lambda_converter.torques(500.0, omega_t), j643_converter.torques(500.0, omega_t)
        assert b[0] == pytest.approx(a[0], rel=2e-6, abs=1e-9) and b[1] == pytest.approx(a[1], rel=2e-6, abs=1e-9)


def test_hot_path_twins_equal_the_curves_with_slopes(converter):
    """Converter.torques uses value-only twins of the regularised curves; they must not drift."""
    for i in np.linspace(-0.5, 0.999, 3000):
        assert converter._lambda_value(i) == pytest.approx(converter._lambda_and_slope(i)[0], abs=1e-15)
        assert converter._k_value(i) == pytest.approx(converter._k_and_slope(i)[0], abs=1e-15)


@pytest.mark.parametrize("pump_speed, turbine_speed, pump_acceleration, turbine_acceleration", [
    (300.0, 120.0, -40.0, 25.0), (250.0, 240.0, 3.0, 1.5), (400.0, 410.0, 10.0, -2.0)])
def test_speed_ratio_rate_against_a_central_difference(pump_speed, turbine_speed, pump_acceleration,
                                                       turbine_acceleration):
    """di/dt of i = ω_T/ω_p along straight speeds, against (i(δ) − i(−δ))/2δ (error ~ δ² i''' ≈ 1e-13)."""
    delta = 1e-4

    def ratio(t):
        return (turbine_speed + turbine_acceleration * t) / (pump_speed + pump_acceleration * t)

    expected = (ratio(delta) - ratio(-delta)) / (2.0 * delta)
    assert speed_ratio_rate(pump_speed, turbine_speed, pump_acceleration, turbine_acceleration) == pytest.approx(
        expected, rel=1e-8, abs=1e-12)
    assert speed_ratio_rate(0.0, turbine_speed, pump_acceleration, turbine_acceleration) == 0.0, "pump at rest"
