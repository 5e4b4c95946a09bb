"""Co-simulation through the FMUs against the monolithic reference, solved fresh, on the paper cases."""
import pytest

from hdtc.studies.paper import PAPER_CASES, PAPER_FOLDER
from hdtc.results.runs import cosimulate, solve
from hdtc.scenarios.scenario import load_scenario
from hdtc_physics.outputs import METRIC_KEYS

from support import relative_error

TARGET = 1e-3  # every metric within 0.1 % of the reference at the default settings (the harness issue)
# the standing-start figures to 1e-4 (VEHICLE_TESTS.md): the Hermite crossings are far better than that
ROAD_TEST_TARGETS = {"time_0_100_kmh": 1e-4, "time_0_400_m": 1e-4, "speed_at_400_m": 1e-4, "time_0_1000_m": 1e-4,
                     "speed_at_1000_m": 1e-4, "cruise_fuel_supply_80_kmh": 1e-12, "max_start_grade_percent": 1e-12}


@pytest.mark.parametrize("case", PAPER_CASES)
def test_default_cosimulation_matches_the_reference(fmus, case):
    scenario = load_scenario(PAPER_FOLDER / f"{case}.toml")
    cosim, reference = cosimulate(scenario), solve(scenario)
    assert cosim.complete and cosim.steady_state_reached
    for key in METRIC_KEYS:
        target = ROAD_TEST_TARGETS.get(key, TARGET)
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
        variant = replace(scenario, coupling=replace(scenario.coupling, scheme=scheme, communication_step=step))
        return (cosimulate(variant).metrics["dynamic_factor_max"] - reference) / reference

    plain = error("gauss-seidel", 0.01)
    assert 0.008 < plain < 0.016, f"Gauss-Seidel 10 ms: {plain:+.2e}"
    assert 0.008 < error("jacobi", 0.01) < 0.016, "classic Jacobi: first order as well"
    assert abs(error("interface-jacobian", 0.05)) < 1e-5
