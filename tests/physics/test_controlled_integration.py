"""The FMUs' error-controlled integration (Dormand–Prince 5(4)) against closed forms and fine RK4."""
import math

import pytest

from hdtc_physics.numerics import integrate_controlled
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
    """y' = −0.1 y over 1 s is smooth at 1e-8: seven evaluations, the whole step at once."""
    calls = []

    def rate(t, y):
        calls.append(t)
        return (-0.1 * y[0],)

    end = integrate_controlled(rate, (2.0,), 1.0, 1e-8, (1.0,))[0]
    assert abs(end - 2.0 * math.exp(-0.1)) < 1e-8
    assert len(calls) == 7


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
