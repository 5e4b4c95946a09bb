"""Running a scenario either way: co-simulated through the FMUs, or by the monolithic reference."""
from hdtc_physics.assembly import make_powertrain

from ..core.progress import RunProgress
from ..cosim.master import run_cosimulation
from ..scenarios.scenario import Scenario
from .run import Run


def cosimulate(scenario: Scenario, progress: bool = False) -> Run:
    result = run_cosimulation(scenario, progress=progress)
    return Run(scenario, "cosimulation", result.series, result.metrics, result.steady_state_reached,
               result.complete, result.error, result.end_time, result.communication_steps,
               result.wall_time, tuple(result.warnings))


def reference_model(scenario: Scenario):
    """The monolithic model of a scenario (its data set with its parameter overrides)."""
    data = scenario.model_data
    return make_powertrain(data), data.parameters


def solve(scenario: Scenario, progress: bool = False, **options) -> Run:
    """The scenario by the monolithic reference (`solve_reference` options: method, rtol, atol);
    scipy is imported here, when a reference is solved."""
    from hdtc_physics.reference import solve_reference

    model, parameters = reference_model(scenario)
    bar = RunProgress(progress, scenario.name, scenario.run, "reference")
    try:
        result = solve_reference(model, scenario.run, initial_mode=parameters.initial_mode,
                                 idle_speed=parameters.idle_speed, progress=bar.update, **options)
    except (ArithmeticError, ValueError) as error:  # the model has no solution there (overflow, NaN, ...)
        return Run(scenario, "reference", {}, {}, False, False, f"the reference solver failed: {error}", 0.0,
                   None, 0.0)
    finally:
        bar.close()
    return Run(scenario, "reference", result.series, result.metrics, result.steady_state_reached,
               True, None, result.end_time, None, result.wall_time)
