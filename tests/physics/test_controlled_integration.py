"""The FMUs' error-controlled integration (RODAS4) against closed forms and fine RK4."""
import math

import pytest

from hdtc_physics.numerics import (difference_jacobian, integrate_controlled, inverse, rodas4_scalar_step,
                                   rodas4_step)
from hdtc_physics.stepping import advance_engine, advance_vehicle

from support import build_paper_model, relative_error

STIFFNESS = -13.0  # 1/s: the pump's ∂(dω_p/dt)/∂ω_p near top speed for the paper's car


def forced_decay(time: float) -> float:
    """y(t) of y' = λ (y − sin(t + 0.3)), y(0) = 0, in closed form."""
    lam = STIFFNESS
    b = lam / (1.0 + lam * lam)
    a = lam * b

    def particular(t):
        return a * math.sin(t + 0.3) + b * math.cos(t + 0.3)

    return particular(time) - particular(0.0) * math.exp(lam * time)


@pytest.mark.parametrize("tolerance", [1e-6, 1e-8, 1e-10])
def test_controlled_integration_meets_its_tolerance_on_a_stiff_forced_state(tolerance):
    calls = []

    def rate(t, y):
        calls.append(t)
        return (STIFFNESS * (y[0] - math.sin(t + 0.3)),)

    end = integrate_controlled(rate, (0.0,), 1.0, tolerance, (1.0,))[0]
    error = abs(end - forced_decay(1.0))
    assert error < 3.0 * tolerance, f"tolerance {tolerance:g}: error {error:.2e} after {len(calls)} evaluations"


def test_a_smooth_long_step_costs_one_sub_step():
    """y' = −0.1 y over 1 s is smooth at 1e-6: one sub-step of seven evaluations (six stages and
    the one Jacobian column; autonomous: no ∂f/∂t), the whole step at once."""
    calls = []

    def rate(t, y):
        calls.append(t)
        return (-0.1 * y[0],)

    end = integrate_controlled(rate, (2.0,), 1.0, 1e-6, (1.0,), autonomous=True)[0]
    assert abs(end - 2.0 * math.exp(-0.1)) < 1e-6
    assert len(calls) == 7, f"{len(calls)} evaluations at t = {calls}"


def _fixed_rodas4(rate, state, length, steps, scales, kernel=rodas4_step):
    """`steps` equal RODAS4 steps (no error control) over `length`."""
    h = length / steps
    for k in range(steps):
        rates = rate(k * h, state)
        state = kernel(rate, k * h, state, h, rates,
                       *difference_jacobian(rate, k * h, state, rates, scales, range(len(state)), False))[0]
    return state


KERNELS = pytest.mark.parametrize("kernel", [rodas4_step, rodas4_scalar_step], ids=["vector", "scalar"])


def _forced(lam, frequency=1.0):
    """y' = λ (y − g) + g' with g = sin(frequency t + 0.3): y = g + (y(0) − g(0)) e^(λt)."""
    return lambda t, y: (lam * (y[0] - math.sin(frequency * t + 0.3)) + frequency * math.cos(frequency * t + 0.3),)


@KERNELS
def test_rodas4_is_of_order_four(kernel):
    """Prothero–Robinson y' = λ (y − sin(t + 0.3)) + cos(t + 0.3), y(0) = 1, exact
    y = sin(t + 0.3) + (1 − sin 0.3) e^(λt): with λ = −1 /s the error over 2 s falls 16 times per
    halving of the step (order 4; asserted ≥ 12 from 8 to 64 steps)."""
    exact = math.sin(2.3) + (1.0 - math.sin(0.3)) * math.exp(-2.0)
    errors = [abs(_fixed_rodas4(_forced(-1.0), (1.0,), 2.0, n, (1.0,), kernel)[0] - exact) for n in (8, 16, 32, 64)]
    for coarse, fine in zip(errors, errors[1:]):
        assert coarse / fine >= 12.0, f"errors at 8, 16, 32, 64 steps: {errors}"


@KERNELS
def test_rodas4_is_accurate_on_the_stiff_mode_with_long_steps(kernel):
    """The same problem with λ = −13 /s (the pump) and with λ = −10⁵ /s: four steps of 0.5 s (h λ
    = −6.5 and −5·10⁴, far outside any explicit method's stability) stay within 1e-4 of the exact
    end (L-stable and stiffly accurate: no order collapse to the forcing's error)."""
    for lam in (-13.0, -1e5):
        exact = math.sin(2.3) + (1.0 - math.sin(0.3)) * math.exp(lam * 2.0)
        got = _fixed_rodas4(_forced(lam), (1.0,), 2.0, 4, (1.0,), kernel)[0]
        assert abs(got - exact) < 1e-4, f"λ = {lam:g}: RODAS4 {got!r}, exact {exact!r}"


def test_the_scalar_kernel_is_the_vector_kernel_on_floats():
    """One step of each on the forced stiff state: the same end and error estimate to rounding."""
    rate = _forced(STIFFNESS)
    rates = rate(0.2, (0.7,))
    jacobian = difference_jacobian(rate, 0.2, (0.7,), rates, (1.0,), range(1), False)
    vector = rodas4_step(rate, 0.2, (0.7,), 0.4, rates, *jacobian)
    scalar = rodas4_scalar_step(rate, 0.2, (0.7,), 0.4, rates, *jacobian)
    for got, want in zip(scalar, vector):
        assert abs(got[0] - want[0]) <= 1e-14 * max(abs(want[0]), 1e-3), (scalar, vector)


@pytest.mark.parametrize("matrix, vector, solution", [
    ([[4.0]], [2.0], [0.5]),
    ([[0.0, 2.0], [1.0, 1.0]], [4.0, 3.0], [1.0, 2.0]),           # a zero first pivot
    ([[0.0, 2.0, 1.0], [1.0, 1.0, 0.0], [2.0, 0.0, 3.0]], [7.0, 3.0, 11.0], [1.0, 2.0, 3.0]),
])
def test_the_inverse_solves_hand_made_systems(matrix, vector, solution):
    """matrix · solution = vector by hand; the inverse applied to the vector gives the solution back."""
    got = [sum(a * b for a, b in zip(row, vector)) for row in inverse(matrix)]
    assert all(abs(g - w) < 1e-14 for g, w in zip(got, solution)), got


def test_a_singular_or_large_matrix_is_refused():
    with pytest.raises(ArithmeticError, match="singular"):
        inverse([[1.0, 2.0], [2.0, 4.0]])
    with pytest.raises(ValueError, match="1×1 to 3×3"):
        inverse([[1.0, 0.0, 0.0, 0.0]] * 4)


def test_a_long_stiff_step_costs_a_few_sub_steps():
    """A state far stiffer than the pump (λ = −1000 /s) that follows a slow forcing (g = sin(0.1 t
    + 0.3)) from g(0), over a 5 s step at tolerance 1e-6: at most 5 sub-steps (40 evaluations; an
    explicit pair's stability alone would ask 1500), within 1e-6 of the closed form."""
    calls = []
    rate = _forced(-1000.0, 0.1)

    def counted(t, y):
        calls.append(t)
        return rate(t, y)

    got = integrate_controlled(counted, (math.sin(0.3),), 5.0, 1e-6, (1.0,))[0]
    assert abs(got - math.sin(0.8)) < 1e-6, f"controlled {got!r}, exact {math.sin(0.8)!r}"
    assert len(calls) <= 5 * 8, f"{len(calls)} evaluations ({len(calls) / 8:.0f} sub-steps)"


def test_controlled_pump_step_matches_fine_rk4():
    """A 2 s engine step on a turbine-speed ramp: controlled at 1e-10 equals RK4 at 1 ms to 1e-9."""
    side = build_paper_model()[0].engine_side
    arguments = (side, 1400.0, 1390.0, 8.0, 1.0, 2.0)
    fine = advance_engine(*arguments, max_substep=1e-3)
    controlled = advance_engine(*arguments, max_substep=1e-3, tolerance=1e-10)
    assert relative_error(controlled, fine) < 1e-9, f"controlled {controlled!r}, RK4 {fine!r}"


def test_controlled_vehicle_step_matches_fine_rk4():
    """A 1 s vehicle step with the interface expansion of the torque: speed and distance to 1e-9."""
    side = build_paper_model()[0].vehicle_side
    arguments = (side, 20.0, 100.0, 150.0, -9.0, 2.0, 0.0, 0.0, 1.0)
    fine = advance_vehicle(*arguments, max_substep=1e-3)
    controlled = advance_vehicle(*arguments, max_substep=1e-3, tolerance=1e-11)
    for got, expected, name in zip(controlled, fine, ("speed", "distance", "pump part of the torque")):
        assert relative_error(got, expected) < 1e-9, f"{name}: controlled {got!r}, RK4 {expected!r}"


def test_zero_tolerance_keeps_the_fixed_rk4_sub_steps():
    side = build_paper_model()[0].engine_side
    arguments = (side, 1400.0, 1390.0, 8.0, 1.0, 0.05, 0.025)
    assert advance_engine(*arguments, 0.0) == advance_engine(*arguments)


@pytest.mark.parametrize("step", [0.05, 0.2])
def test_the_pump_model_carries_the_torque_the_engine_then_reports(step):
    """The vehicle's pump part τ of the turbine torque over a step, against the true change from a
    monolithic fine RK4 of both states (M_T(h) − M_T(0) − J Δω_T): with the engine's linear pump
    model (D, G of `EngineSide.pump_model`) the miss is at least five times smaller than with the
    interface-Jacobian expansion alone (τ = R t), at 80 s of fuel100_im1 (v ≈ 44 m/s)."""
    from hdtc_physics.stepping import advance_powertrain

    model, _ = build_paper_model()
    engine, vehicle = model.engine_side, model.vehicle_side
    speed, fuel = 44.0, 1.0
    turbine_speed = vehicle.driveline.turbine_speed(speed)
    pump_speed = turbine_speed + 10.0
    out = engine.outputs(pump_speed, turbine_speed, fuel)
    rate = out.turbine_torque_by_pump_speed * out.pump_acceleration
    pump, car = pump_speed, speed
    for _ in range(1000):  # the truth: both states together, 1000 RK4 steps
        pump, car = advance_powertrain(model, pump, car, fuel, 0.0, 0.0, step / 1000)
    end_turbine = vehicle.driveline.turbine_speed(car)
    truth = (engine.outputs(pump, end_turbine, fuel).turbine_torque - out.turbine_torque
             - out.turbine_torque_by_turbine_speed * (end_turbine - turbine_speed))
    arguments = (vehicle, speed, 0.0, out.turbine_torque, out.turbine_torque_by_turbine_speed, rate, 0.0, 0.0, step,
                 step / 1000)
    plain = advance_vehicle(*arguments)[2]
    model_part = advance_vehicle(*arguments, 0.0, 0.0, 0.0,
                                 *engine.pump_model(pump_speed, turbine_speed, fuel, out.turbine_torque_by_pump_speed))[2]
    assert plain == rate * step
    assert abs(model_part - truth) < abs(plain - truth) / 5.0, (
        f"h = {step}: true pump part {truth:.6e}, with the model {model_part:.6e}, R h {plain:.6e}")


@pytest.mark.parametrize("pump_speed, turbine_speed", [
    (410.8, 372.0),    # just past the coupling point i = 0.9, where λ'' jumps
    (1500.0, 1490.0),  # deep in the coupling region, i ≈ 0.99
    (900.0, 450.0),    # converting, i = 0.5
])
def test_the_second_order_expansion_leaves_a_third_order_residual(pump_speed, turbine_speed):
    """M_T at (ω_p + Δp, ω_T + Δt) against `expanded_torque` with τ = ∂M_T/∂ω_p Δp: with the
    curvatures the miss falls 8 times when the displacement halves (third order; asserted >= 6, or
    it is at rounding level: at i = 0.5 the polynomial converter leaves almost no third-order
    term), and it is at least 10 times smaller than the first-order miss at the larger displacement."""
    from hdtc_physics.stepping import NO_CURVATURE, expanded_torque

    side = build_paper_model(1.5)[0].engine_side
    point = side.converter.operating_point(pump_speed, turbine_speed)
    curvatures = side.turbine_torque_curvatures(pump_speed, turbine_speed, point.turbine_torque_by_pump_speed)

    def misses(scale):
        pump_change, turbine_change = 0.3 * scale, 0.5 * scale  # rad/s
        exact = side.converter.torques(pump_speed + pump_change, turbine_speed + turbine_change)[1]
        tau = point.turbine_torque_by_pump_speed * pump_change
        return [abs(exact - expanded_torque(point.turbine_torque, point.turbine_torque_by_turbine_speed, c,
                                            turbine_change, tau)) for c in (curvatures, NO_CURVATURE)]

    (second_big, first_big), (second_small, _) = misses(2.0), misses(1.0)
    rounding = 1e-10 * abs(point.turbine_torque)
    assert second_big <= rounding or second_big / second_small >= 6.0, (
        f"second-order misses {second_big:.3e}, {second_small:.3e}")
    assert second_big * 10.0 <= first_big, f"second order {second_big:.3e}, first order {first_big:.3e}"


def test_without_curvature_the_expansion_is_the_first_order_sum_bit_for_bit():
    from hdtc_physics.stepping import NO_CURVATURE, expanded_torque

    for start, by_speed, change, tau in ((70.1, -4.8, 0.43, 2.1), (-3.0, -0.2, -1e-3, 5e-4)):
        assert expanded_torque(start, by_speed, NO_CURVATURE, change, tau) == start + by_speed * change + tau
