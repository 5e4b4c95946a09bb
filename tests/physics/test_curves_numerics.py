"""Curves and numerical kernels against independent values (hand, scipy, closed forms)."""
import math

import numpy as np
import pytest
from scipy.interpolate import PchipInterpolator

from hdtc_physics.curves import Polynomial, Table
from hdtc_physics.numerics import (InputPolynomial, NoRootError, brent_root, first_root_above, hermite, rk4_step,
                                    substep_count)


def test_polynomial_value_and_derivative_by_hand():
    p = Polynomial([1.0, -2.0, 3.0])  # 1 - 2x + 3x²
    assert p.value(2.0) == pytest.approx(9.0, abs=1e-15)
    assert p.derivative(2.0) == pytest.approx(10.0, abs=1e-15)


def test_polynomial_change_of_argument_units():
    """q(ω) = p(ω / 2π): the curve in rad/s from the one in rev/s."""
    p = Polynomial([43.37, 5.064, 4.351e-2, -7.163e-4, -6.173e-7])
    q = p.scaled_argument(2 * math.pi)
    for n in (0.0, 20.0, 69.1, 115.0):
        assert q.value(2 * math.pi * n) == pytest.approx(p.value(n), rel=1e-13)


def test_table_matches_scipy_pchip_inside_and_extends_linearly():
    x = [0.0, 0.5, 1.1, 2.0, 3.5, 4.0]
    y = [1.0, 1.2, 1.1, 0.4, 0.5, 2.0]
    table, reference = Table(x, y), PchipInterpolator(x, y)
    grid = np.linspace(0.0, 4.0, 401)
    got = [table.value(v) for v in grid]
    slope = [table.derivative(v) for v in grid]
    assert np.max(np.abs(np.array(got) - reference(grid))) < 1e-12, "values differ from scipy's PCHIP"
    assert np.max(np.abs(np.array(slope) - reference(grid, 1))) < 1e-10, "slopes differ from scipy's PCHIP"
    end_slope = float(reference(4.0, 1))
    assert table.value(5.0) == pytest.approx(2.0 + end_slope, rel=1e-12), "beyond the end: the end tangent"
    assert table.derivative(-1.0) == pytest.approx(float(reference(0.0, 1)), rel=1e-12)


def test_table_rejects_non_increasing_abscissa():
    with pytest.raises(ValueError, match="strictly increasing"):
        Table([0.0, 1.0, 1.0], [1.0, 2.0, 3.0])


def test_rk4_step_exponential_decay_and_mean():
    """dy/dt = -y: one step of h = 0.1 has local error ≈ h⁵/120 = 8.3e-8."""
    end, mean = rk4_step(lambda t, y: -y, 0.0, 1.0, 0.1)
    assert end == pytest.approx(math.exp(-0.1), abs=1e-7)
    # mean of y over the step: (1 - e^-h)/h
    assert mean == pytest.approx((1 - math.exp(-0.1)) / 0.1, abs=1e-5)


def test_brent_root_and_first_root():
    assert brent_root(lambda x: x**3 - 2.0, 0.0, 2.0) == pytest.approx(2 ** (1 / 3), abs=1e-12)
    # cos has roots at π/2, 3π/2: the first above 0 is π/2
    assert first_root_above(math.cos, 0.0, 6.0) == pytest.approx(math.pi / 2, abs=1e-12)
    assert first_root_above(lambda x: 1.0 + x, 0.0, 5.0) is None
    with pytest.raises(NoRootError):
        brent_root(lambda x: 1.0 + x * x, -1.0, 1.0)


def test_substep_count():
    assert substep_count(0.01, 0.005) == 2
    assert substep_count(0.011, 0.005) == 3
    assert substep_count(0.001, 0.005) == 1


@pytest.mark.parametrize("at", [0.0, 0.25, 0.7])
def test_the_hermite_input_polynomial_is_the_cubic_hermite_with_its_derivatives(at):
    """InputPolynomial.from_ends re-expanded `at` seconds into a 0.7 s step: its values are the cubic
    Hermite's (`hermite`), it meets both ends' values and rates, and its derivatives are the
    Hermite's by central differences (stencils exact for a cubic: the error is rounding alone)."""
    value, rate, end_value, end_rate, step = 1.0, 2.0, 3.5, -1.0, 0.7
    cubic = InputPolynomial.from_ends(value, rate, end_value, end_rate, step, at)

    def exact(t):
        return hermite(t / step, value, end_value, rate * step, end_rate * step)

    for t in (0.0, 0.1, 0.35, 0.6, 0.7):
        assert cubic.at(t - at) == pytest.approx(exact(t), abs=1e-12), f"value at {t} s"
    assert cubic.at(-at) == pytest.approx(value, abs=1e-12) and cubic.at(step - at) == pytest.approx(end_value, abs=1e-12)
    assert cubic.derivative(-at) == pytest.approx(rate, abs=1e-11)
    assert cubic.derivative(step - at) == pytest.approx(end_rate, abs=1e-11)
    d = 1e-2
    assert cubic.first == pytest.approx((8 * (exact(at + d) - exact(at - d)) - exact(at + 2 * d) + exact(at - 2 * d))
                                        / (12 * d), rel=1e-9)
    assert cubic.second == pytest.approx((exact(at + d) - 2 * exact(at) + exact(at - d)) / d**2, rel=1e-8)
    assert cubic.third == pytest.approx((exact(at + 2 * d) - 2 * exact(at + d) + 2 * exact(at - d)
                                         - exact(at - 2 * d)) / (2 * d**3), rel=1e-6)
