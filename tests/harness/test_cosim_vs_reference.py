"""Co-simulation through the FMUs against the monolithic reference, solved fresh, on the paper cases."""
import pytest

from hdtc.studies.paper import PAPER_CASES, PAPER_FOLDER
from hdtc.results.runs import cosimulate, solve
from hdtc.scenarios.scenario import load_scenario
from hdtc_physics.outputs import METRIC_KEYS, SHIFT_METRIC_KEYS

from support import relative_error

TARGET = 1e-3  # every metric within 0.1 % of the reference at the default settings (the harness issue)
# the standing-start and kick-down figures to 1e-4 (docs/vehicle-tests.md): the Hermite crossings are far
# better than that, and the pump model keeps the kick-down's fuel step within it (3.2e-5 at worst)
ROAD_TEST_TARGETS = {"time_0_100_kmh": 1e-4, "time_0_400_m": 1e-4, "speed_at_400_m": 1e-4, "time_0_1000_m": 1e-4,
                     "speed_at_1000_m": 1e-4, "time_80_120_kmh": 1e-4, "cruise_fuel_supply_80_kmh": 1e-12,
                     "max_start_grade_percent": 1e-12}


@pytest.mark.parametrize("case", PAPER_CASES)
def test_default_cosimulation_matches_the_reference(fmus, case):
    scenario = load_scenario(PAPER_FOLDER / f"{case}.toml")
    cosim, reference = cosimulate(scenario), solve(scenario)
    assert cosim.complete and cosim.steady_state_reached
    for key in METRIC_KEYS:
        target = ROAD_TEST_TARGETS.get(key, TARGET)
        if key in SHIFT_METRIC_KEYS:  # one gear: no shifts
            assert cosim.metrics[key] is None and reference.metrics[key] is None, key
            continue
        assert reference.metrics[key] is not None, f"{case}: the reference has no {key}"
        error = relative_error(cosim.metrics[key], reference.metrics[key])
        assert error < target, (f"{case} {key}: co-sim {cosim.metrics[key]:.6g}, reference {reference.metrics[key]:.6g}, "
                                f"error {error:.2e} > {target}")


def test_plain_coupling_is_first_order_and_the_default_removes_it(fmus):
    """Gauss–Seidel at 10 ms is about 1.2 % off in D_max (the harness issue's own figure), and
    classic Jacobi too (its torque still answers the turbine speed of the step before); the
    interface-Jacobian scheme at 50 ms is far inside 0.1 %."""
    from dataclasses import replace

    scenario = load_scenario(PAPER_FOLDER / "fuel100_im1.5.toml")
    reference = solve(scenario).metrics["dynamic_factor_max"]

    def error(scheme, step):
        variant = replace(scenario, coupling=replace(scenario.coupling, scheme=scheme, communication_step=step,
                                                                 step_control="fixed"))
        return (cosimulate(variant).metrics["dynamic_factor_max"] - reference) / reference

    plain = error("gauss-seidel", 0.01)
    assert 0.008 < plain < 0.016, f"Gauss-Seidel 10 ms: {plain:+.2e}"
    assert 0.008 < error("jacobi", 0.01) < 0.016, "classic Jacobi: first order as well"
    assert abs(error("interface-jacobian", 0.05)) < 1e-5


def test_the_pump_model_carries_the_kick_down_fuel_step(fmus):
    """The 80–120 km/h kick-down of fuel100_im1.5 steps the fuel at t = 0: the pump's acceleration
    jumps and decays at up to 13 /s within a few steps, which the torque expansion alone (a rate
    linear in time) overshoots. At 0.1 s the pump model cuts the time's error from 9.5e-4 to 1.0e-4
    (measured; asserted: below 2e-4 and at least five times smaller)."""
    scenario = PAPER_FOLDER / "fuel100_im1.5.toml"
    reference = solve(load_scenario(scenario)).metrics["time_80_120_kmh"]
    errors = {model: relative_error(cosimulate(load_scenario(scenario, communication_step=0.1, pump_model=model))
                                    .metrics["time_80_120_kmh"], reference) for model in (True, False)}
    assert errors[True] < 2e-4, f"with the pump model: {errors[True]:.2e}"
    assert errors[False] > 5.0 * errors[True], f"expansion only {errors[False]:.2e}, with the model {errors[True]:.2e}"
