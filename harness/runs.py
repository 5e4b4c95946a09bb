"""Running a scenario either way: co-simulated through the FMUs, or by the monolithic reference."""
from hdtc_physics.assembly import make_powertrain
from hdtc_physics.reference import solve_reference

from .master import run_cosimulation
from .results import RunRecord
from .scenario import Scenario


def cosimulate(scenario: Scenario, progress: bool = False) -> RunRecord:
    result = run_cosimulation(scenario, progress=progress)
    return RunRecord(scenario, "cosimulation", result.series, result.metrics, result.steady_state_reached,
                     result.complete, result.error, result.end_time, result.communication_steps,
                     result.wall_time, tuple(result.warnings))


def reference_model(scenario: Scenario):
    """The monolithic model of a scenario (its data set with its parameter overrides)."""
    data = scenario.model_data
    return make_powertrain(data), data.parameters


def solve(scenario: Scenario, **options) -> RunRecord:
    """The scenario by the monolithic reference (`solve_reference` options: method, rtol, atol)."""
    model, parameters = reference_model(scenario)
    result = solve_reference(model, scenario.run, initial_mode=parameters.initial_mode,
                             idle_speed=parameters.idle_speed, **options)
    return RunRecord(scenario, "reference", result.series, result.metrics, result.steady_state_reached,
                     True, None, result.end_time, None, result.wall_time)
