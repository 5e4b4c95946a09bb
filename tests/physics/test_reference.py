"""The monolithic reference solver: identities along runs, equilibria, edge cases, convergence."""
import math

import numpy as np
import pytest

from hdtc_physics.equilibrium import steady_state
from hdtc_physics.outputs import METRIC_KEYS
from hdtc_physics.reference import solve_reference
from hdtc_physics.run import Event, RunSettings
from hdtc_physics.stepping import advance_powertrain
from hdtc_physics.units import grade_percent_to_angle

from support import build_paper_model, relative_error


# V_Dmax is where a flat maximum lies: a change of 1e-9 in D moves it by ~1e-5 relative.
FLAT_MAXIMUM_TOLERANCE = 2e-5


def run(model, parameters, settings, **options):
    return solve_reference(model, settings, initial_mode=options.pop("initial_mode", parameters.initial_mode),
                           idle_speed=parameters.idle_speed, **options)


@pytest.fixture(scope="module")
def full_fuel_run():
    model, parameters = build_paper_model(1.5)
    return model, run(model, parameters, RunSettings(fuel_supply=1.0))


def test_dynamic_factor_identity_along_a_run(full_fuel_run):
    """D = f cos u + sin u + δ_m (dv/dt)/g holds at every sample while moving (eq. 57)."""
    model, result = full_fuel_run
    s = result.series
    moving = s["vehicle_speed"] > 0.0
    delta = model.vehicle_side.rotating_mass_coefficient
    identity = 0.02 + delta * s["acceleration"] / 9.81
    error = np.max(np.abs(s["dynamic_factor"][moving] - identity[moving]))
    assert error < 1e-12, f"largest deviation from the identity: {error:.3g}"


def test_run_ends_at_the_algebraic_steady_state(full_fuel_run):
    model, result = full_fuel_run
    assert result.steady_state_reached
    expected = steady_state(model, 1.0)
    got = result.series["vehicle_speed"][-1]
    # the run stops when |dv/dt| < 1e-4 m/s²; the remaining approach is below 1e-4 relative
    assert relative_error(got, expected.vehicle_speed) < 1e-4, f"v_end {got} vs steady {expected.vehicle_speed}"
    assert relative_error(result.series["pump_speed"][-1], expected.pump_speed) < 1e-4


def test_dynamic_factor_maximum_lies_in_the_coupling_region(full_fuel_run):
    """docs/model.md: every D_max of the paper cases lies at i ≈ 0.99, tens of seconds into the run."""
    _, result = full_fuel_run
    s = result.series
    index = int(np.argmax(s["dynamic_factor"]))
    assert 0.98 < s["speed_ratio"][index] < 1.0
    assert 10.0 < s["time"][index] < 200.0


@pytest.mark.parametrize("fuel, planetary_ratio", [(1.0, 1.0), (0.5, 1.5)])
def test_stall_and_idle_starts_give_the_same_maximum(fuel, planetary_ratio):
    model, parameters = build_paper_model(planetary_ratio)
    settings = RunSettings(fuel_supply=fuel)
    stall = run(model, parameters, settings, initial_mode="stall").metrics
    idle = run(model, parameters, settings, initial_mode="idle").metrics
    for key in ("dynamic_factor_max", "speed_at_dynamic_factor_max", "max_speed"):
        tolerance = FLAT_MAXIMUM_TOLERANCE if key == "speed_at_dynamic_factor_max" else 1e-6
        assert relative_error(idle[key], stall[key]) < tolerance, f"{key}: stall {stall[key]}, idle {idle[key]}"
    assert idle["time_at_dynamic_factor_max"] != pytest.approx(stall["time_at_dynamic_factor_max"], abs=1e-3)


def test_standstill_hold_with_tiny_fuel():
    model, parameters = build_paper_model(1.0)
    settings = RunSettings(fuel_supply=0.05, max_time=30.0)
    result = run(model, parameters, settings)
    assert model.vehicle_side.holds_at_rest(result.series["turbine_torque"][-1], 0.0), "test premise"
    assert np.all(result.series["vehicle_speed"] == 0.0), "the car must not creep"
    assert result.series["pump_speed"][-1] > 0.0


def test_rolls_back_on_a_steep_grade_at_low_fuel():
    model, parameters = build_paper_model(1.0)
    settings = RunSettings(fuel_supply=0.1, grade_angle=grade_percent_to_angle(30.0), max_time=20.0)
    s = run(model, parameters, settings).series
    assert s["vehicle_speed"][-1] < -1.0
    assert np.all(np.diff(s["vehicle_speed"]) <= 0.0), "speed falls monotonically backwards"
    assert np.all(s["speed_ratio"][1:] < 0.0), "turbine backwards, pump forwards"


def test_overrun_coast_down_with_friction():
    """Fuel 0 from 30 m/s with 20 N·m engine friction: the turbine drives the pump (i > 1),
    the wheels brake the car (F_o < 0) and the speed falls."""
    model, parameters = build_paper_model(1.0, friction_torque=20.0)
    settings = RunSettings(fuel_supply=0.0, initial_speed=30.0, max_time=30.0)
    s = run(model, parameters, settings).series
    assert np.all(s["speed_ratio"] > 1.0)
    assert np.all(s["tractive_force"] < 0.0)
    assert np.all(np.diff(s["vehicle_speed"]) < 0.0)
    assert s["vehicle_speed"][-1] < 25.0


def test_coming_to_rest_stops_instead_of_creeping_backwards():
    """Fuel cut at 10 m/s with friction: the car stops and then stays at v = 0 on level road."""
    model, parameters = build_paper_model(1.0, friction_torque=20.0)
    settings = RunSettings(fuel_supply=0.0, initial_speed=10.0, max_time=200.0, stop_on_steady_state=False)
    s = run(model, parameters, settings).series
    stopped = np.nonzero(s["vehicle_speed"] == 0.0)[0]
    assert stopped.size, "the car should come to rest"
    assert np.all(s["vehicle_speed"][stopped[0]:] == 0.0)
    assert np.all(s["vehicle_speed"] >= 0.0)


def test_tip_in_event():
    """Fuel 50 % → 100 % at t = 20 s: D jumps up within the run at the event."""
    model, parameters = build_paper_model(1.5)
    settings = RunSettings(fuel_supply=0.5, events=(Event(20.0, fuel_supply=1.0),))
    s = run(model, parameters, settings).series
    before = s["dynamic_factor"][s["time"] < 20.0]
    after = s["dynamic_factor"][s["time"] >= 20.0]
    assert after.max() > before.max() + 0.05
    assert np.all(s["fuel_supply"][s["time"] >= 20.0] == 1.0)


@pytest.mark.parametrize("fuel, planetary_ratio", [(1.0, 1.5), (0.5, 1.0)])
def test_metrics_converge_across_solvers_and_tolerances(fuel, planetary_ratio):
    model, parameters = build_paper_model(planetary_ratio)
    settings = RunSettings(fuel_supply=fuel)
    base = run(model, parameters, settings, method="LSODA", rtol=1e-10, atol=1e-9).metrics
    for method, rtol in [("LSODA", 1e-8), ("Radau", 1e-10)]:
        other = run(model, parameters, settings, method=method, rtol=rtol, atol=1e-9).metrics
        for key in [k for k in METRIC_KEYS if base.get(k) is not None]:  # the series' figures (no kick-down run)
            tolerance = FLAT_MAXIMUM_TOLERANCE if key == "speed_at_dynamic_factor_max" else 2e-6
            assert relative_error(other[key], base[key]) < tolerance, (
                f"{key}: LSODA 1e-10 {base[key]}, {method} {rtol:g} {other[key]}")


def test_fixed_step_rk4_baseline_agrees_with_reference(full_fuel_run):
    """advance_powertrain (the monolithic RK4 of the benchmarks) at 10 ms follows the reference."""
    model, result = full_fuel_run
    pump_speed, speed = result.series["pump_speed"][0], 0.0
    step = 0.01
    target_time = result.metrics["time_at_dynamic_factor_max"]
    steps = int(round(target_time / step))
    for _ in range(steps):
        pump_speed, speed = advance_powertrain(model, pump_speed, speed, 1.0, 0.0, 0.0, step)
    expected = np.interp(steps * step, result.series["time"], result.series["vehicle_speed"])
    assert relative_error(speed, expected) < 1e-6
    assert math.isfinite(pump_speed)
