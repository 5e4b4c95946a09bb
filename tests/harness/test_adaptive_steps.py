"""Adaptive communication steps (docs/coupling.md, "Adaptive steps"): the tolerance is honoured,
events, sample instants and the stop criterion are hit, and adaptive runs agree with fixed ones."""
import numpy as np
import pytest

from hdtc.cli import main
from hdtc.core.errors import ScenarioError
from hdtc.cosim.master import run_cosimulation
from hdtc.results.runs import _solve_one, solve
from hdtc.scenarios.scenario import load_scenario
from hdtc.studies.paper import PAPER_FOLDER

from support import relative_error

CONVERGING = ("time_0_100_kmh", "time_0_400_m", "speed_at_400_m", "speed_at_dynamic_factor_max",
              "dynamic_factor_max", "max_acceleration")
FLOOR = 1e-6  # relative: where the reference's own sampled figures (a crossing interpolated on 0.05 s) stop converging
SETTLED = ("max_speed",)  # the steady state's speed: set by the stop criterion, not by the steps


def test_the_error_falls_with_the_tolerance(fmus):
    """fuel100_im1.5 against the reference at tolerances 1e-3 and 1e-5. The control keeps the
    torque miss per step near tolerance × torque, an error per unit step, so the global error
    should fall about as the tolerance (tolerance proportionality, as scipy's rtol): a hundredfold
    tolerance should cut it about a hundred times. Asserted: by at least 50 times in the geometric
    mean of the figures and 20 in each, for the figures not already within `FLOOR` at 1e-3 (v at
    400 m, 2.7e-7 at 1e-3 and 2.0e-7 at 1e-5 whatever the FMUs' share of the tolerance: the
    reference's own interpolation of the 400 m crossing on its 0.05 s samples). Measured
    2026-12-22, the FMUs at the master's tolerance: 41 (0-100 km/h) to 944 (D_max's speed), mean 205. Every
    figure is within 1e-5 at 1e-5 (measured at most 1.0e-6), and v_max within 1e-6 at both."""
    scenario = PAPER_FOLDER / "fuel100_im1.5.toml"
    reference = solve(load_scenario(scenario)).metrics
    errors = {}
    for tolerance in (1e-3, 1e-5):
        run = run_cosimulation(load_scenario(scenario, tolerance=tolerance))
        assert run.complete and run.steady_state_reached, run.error
        errors[tolerance] = {key: relative_error(run.metrics[key], reference[key]) for key in CONVERGING + SETTLED}
    falls = {key: errors[1e-3][key] / errors[1e-5][key] for key in CONVERGING if errors[1e-3][key] > FLOOR}
    assert len(falls) >= len(CONVERGING) - 1, f"at the floor already at 1e-3: {errors[1e-3]}"
    for key in CONVERGING:
        loose, tight = errors[1e-3][key], errors[1e-5][key]
        assert tight < 1e-5, f"{key}: error {tight:.2e} at tolerance 1e-5"
        assert key not in falls or falls[key] > 20.0, f"{key}: error {loose:.2e} at 1e-3, {tight:.2e} at 1e-5"
    mean_fall = float(np.exp(np.mean(np.log(list(falls.values())))))
    assert mean_fall > 50.0, f"the errors fall {mean_fall:.0f} times on average: {falls}"
    for key in SETTLED:
        assert max(errors[1e-3][key], errors[1e-5][key]) < 1e-6, (key, errors)


def test_steps_land_on_events_and_the_run_ends_on_its_stop_criterion(fmus):
    """tip_in.toml changes the fuel at 30 s: a sample falls on 30 s exactly. The fixed master stops on
    the first grid point past steady state; the adaptive one retakes that step to the criterion's
    crossing (interpolated), so the run ends with the steadiness measure just at 0, not past it."""
    path = "scenarios/tip_in.toml"
    scenario = load_scenario(path, tolerance=1e-5)
    adaptive = run_cosimulation(scenario)
    fixed = run_cosimulation(load_scenario(path, communication_step=0.05))
    assert adaptive.steady_state_reached
    assert np.any(adaptive.series["time"] == 30.0), "no sample at the fuel event's time"

    def steadiness(run):
        return scenario.run.steadiness(run.series["acceleration"][-1], run.series["pump_acceleration"][-1])

    assert -1e-3 < steadiness(adaptive) <= 0.0, f"the adaptive run ends at steadiness {steadiness(adaptive):.2e}"
    assert steadiness(fixed) < steadiness(adaptive), "the fixed run should end past the crossing"
    for key in ("dynamic_factor_max", "max_speed"):
        assert relative_error(adaptive.metrics[key], fixed.metrics[key]) < 1e-4, key


@pytest.mark.parametrize("name, passed_share", [("two_speed", 0.8), ("four_speed_lockup", 0.7),
                                                ("kick_down_lockup", 0.2)])
def test_automatic_transmission_shifts_at_the_same_times(fmus, name, passed_share):
    """Adaptive steps pass the ShiftControl's sample instants, which the master samples on the
    steps' dense output, retaking a step to the instant before a decision: every shift starts at the
    reference's sample instant, the lock-up sticks and releases where the reference's does, and
    at least `passed_share` of the instants lie inside steps (with fixed steps, or before: none)."""
    path = f"scenarios/automatic/{name}.toml"
    scenario = load_scenario(path, tolerance=1e-4)
    adaptive = run_cosimulation(scenario)
    reference = _solve_one(scenario)
    assert adaptive.complete and reference.complete
    assert [s["to"] for s in adaptive.shifts] == [s["to"] for s in reference.shifts]
    assert [s["time"] for s in adaptive.shifts] == pytest.approx([s["time"] for s in reference.shifts], abs=1e-9)
    assert [e["event"] for e in adaptive.lockups] == [e["event"] for e in reference.lockups]
    assert [e["time"] for e in adaptive.lockups] == pytest.approx([e["time"] for e in reference.lockups], abs=1e-3)
    time = adaptive.series["time"]
    instants = np.arange(0.0, time[-1], scenario.transmission.sample_period)
    on_a_boundary = np.min(np.abs(time[:, None] - instants[None, :]), axis=0) < 1e-9
    assert 1.0 - on_a_boundary.mean() >= passed_share, f"{on_a_boundary.sum()} of {len(instants)} instants ended steps"
    assert relative_error(adaptive.metrics["max_speed"], reference.metrics["max_speed"]) < 1e-4


@pytest.mark.parametrize("table, message", [
    ({"step_control": "fixed", "tolerance": 1e-5}, 'tolerance applies to step_control = "adaptive" only'),
    ({"scheme": "gauss-seidel", "step_control": "adaptive"}, "needs the scheme interface-jacobian"),
    ({"step_control": "adaptive", "min_step": 0.1, "communication_step": 0.05}, "must lie in [min_step, max_step]"),
    ({"step_control": "sometimes"}, "step_control"),
    ({"scheme": "jacobi", "pump_model": True}, "pump_model applies to the schemes interface-jacobian and iterative"),
    ({"pump_model": "yes"}, "pump_model"),
])
def test_bad_step_control_is_refused_naming_the_field(tmp_path, table, message):
    lines = "\n".join(f"{key} = {str(value).lower() if isinstance(value, bool) else repr(value)}".replace("'", '"')
                      for key, value in table.items())
    source = (PAPER_FOLDER / "fuel100_im1.toml").read_text().replace(
        'data = "../../data/paper/powertrain.toml"', f'data = "{(PAPER_FOLDER / "../../data/paper/powertrain.toml").resolve()}"')
    path = tmp_path / "bad.toml"
    path.write_text(source.split("[expected]")[0] + f"\n[coupling]\n{lines}\n")
    with pytest.raises(ScenarioError) as failure:
        load_scenario(path)
    assert message in str(failure.value) and str(path) in str(failure.value)


def test_step_and_tolerance_options_exclude_each_other(capsys):
    code = main(["run", str(PAPER_FOLDER / "fuel100_im1.toml"), "--step", "0.1", "--tolerance", "1e-5"])
    assert code == 2
    assert "argument --tolerance: not allowed with argument --step" in capsys.readouterr().err


def test_a_breakaway_from_rest_is_not_held_back(fmus):
    """hill_start_15pct at tolerance 1e-4: the car is held by its brake and by rolling resistance
    until the converter's torque breaks it away, some 4 s after the brake's release. At rest the
    Vehicle's Jacobian leaves out ∂a/∂v (the friction's reaction would make it −10⁵ /s, which kept
    the car at rest too long within a long step: the 0–400 m time 2.9e-4 off); every figure within
    1e-4 of the reference (measured 4.3e-5, the 80–120 km/h time)."""
    from hdtc.core.project import SCENARIOS

    scenario = SCENARIOS / "hill_start_15pct.toml"
    reference = solve(load_scenario(scenario)).metrics
    run = run_cosimulation(load_scenario(scenario, tolerance=1e-4))
    assert run.complete, run.error
    errors = {key: relative_error(run.metrics[key], value) for key, value in reference.items()
              if isinstance(value, float) and value and isinstance(run.metrics.get(key), float)}
    worst = max(errors, key=errors.get)
    assert errors[worst] < 1e-4, f"{worst}: {errors[worst]:.2e} off the reference"
