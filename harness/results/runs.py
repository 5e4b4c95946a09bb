"""Running a scenario either way: co-simulated through the FMUs, or by the monolithic reference.

Each way also gives the road-test figures (docs/vehicle-tests.md): the standing-start figures come from
the run's own series, the cruise fuel and the start grade from the model, and the kick-down time
from a second run of the same solver, from the steady state at 80 km/h with the fuel stepped to
the scenario's (skipped, None, where the car cannot hold 80 km/h or reach 120 km/h).
"""
from dataclasses import replace
from typing import Callable, Optional, Tuple

import numpy as np

from hdtc_physics.equilibrium import NoEquilibriumError
from hdtc_physics.plausibility import SHIFT_DURATION_LIMIT, longest_shift, stall_fraction, turbine_energy_share
from hdtc_physics.road import largest_gradable_dynamic_factor
from hdtc_physics.road_tests import SPEED_120_KMH, first_crossing, model_figures
from hdtc_physics.shift_map import engine_speed_limit
from hdtc_physics.units import rad_s_to_rpm

from ..core.progress import RunProgress
from ..core.project import PAPER_DATA
from ..cosim.master import run_cosimulation
from ..scenarios.scenario import Scenario
from .run import Run


def with_road_tests(run: Run, solve_one: Callable[[Scenario], Run]) -> Run:
    """`run` with the figures that need the model or a kick-down run of the same solver."""
    if not run.complete:
        return run
    scenario = run.scenario
    model = scenario.model
    fuel, grade, _ = scenario.run.inputs_at(0.0)
    run.metrics.update(model_figures(model, fuel, grade, scenario.shift_schedule()))
    run.metrics["time_80_120_kmh"] = None
    kick_down = scenario.kick_down_variant()
    if kick_down is not None:
        elastic = solve_one(kick_down)
        run.kick_down = elastic
        if elastic.complete:
            data = elastic.data
            run.metrics["time_80_120_kmh"] = first_crossing(data["time"], data["vehicle_speed"],
                                                            data["acceleration"], SPEED_120_KMH)
    return run


def _cosimulate_one(scenario: Scenario, progress: bool = False) -> Run:
    result = run_cosimulation(scenario, progress=progress)
    return Run(scenario, "cosimulation", result.series, result.metrics, result.steady_state_reached,
               result.complete, result.error, result.end_time, result.communication_steps,
               result.wall_time, tuple(result.warnings), shifts=result.shifts, lockups=result.lockups,
               rejected_steps=result.rejected_steps, coupling_error=result.coupling_error)


def _solve_one(scenario: Scenario, progress: bool = False, **options) -> Run:
    from hdtc_physics.reference import solve_reference

    model, parameters = scenario.model, scenario.model_parameters
    bar = RunProgress(progress, scenario.name, scenario.run, "reference")
    try:
        controller = scenario.transmission.controller() if scenario.transmission is not None else None
        result = solve_reference(model, scenario.run, initial_mode=parameters.initial_mode,
                                 idle_speed=parameters.idle_speed, controller=controller,
                                 initial_lockup=parameters.initial_lockup_engagement, progress=bar.update, **options)
    except (ArithmeticError, ValueError) as error:  # the model has no solution there (overflow, NaN, ...)
        return Run(scenario, "reference", {}, {}, False, False, f"the reference solver failed: {error}", 0.0,
                   None, 0.0)
    finally:
        bar.close()
    return Run(scenario, "reference", result.series, result.metrics, result.steady_state_reached,
               True, None, result.end_time, None, result.wall_time, shifts=result.shifts, lockups=result.lockups)


OVERSPEED_MARGIN = 1e-3  # the engine's speed limit passed by more than round-off


def with_range_warnings(run: Run) -> Run:
    """`run` with a warning where it left the engine's data (`_overspeed`), where a figure is null
    because the formula cannot give it (`_ungradable`), and where the car's data or its shifts lie
    far from what real cars have (`data_warnings`, `_long_shift`)."""
    warnings = tuple(w for w in (_overspeed(run), _ungradable(run), *data_warnings(run.scenario),
                                 _long_shift(run)) if w)
    return replace(run, warnings=tuple(run.warnings) + warnings) if warnings else run


def data_warnings(scenario: Scenario) -> Tuple[str, ...]:
    """One line for each figure of the car's data beyond what real cars have (`plausibility`):
    what `hdtc check` and `hdtc run` say about the data, before and after running. None for the
    paper's own car (its data set in one gear, as the paper runs it): those values are the paper's."""
    model, parameters = scenario.model, scenario.model_parameters
    one_gear = model.transmission is None or len(model.transmission.gears) == 1
    if one_gear and scenario.data.path.resolve() == PAPER_DATA.resolve():
        return ()
    found = []
    share = turbine_energy_share(model)
    if share.value > share.limit:
        found.append(f"the turbine holds {share.value:.0%} of the car's kinetic energy in the top gear "
                     f"(turbine_inertia = {parameters.turbine_inertia:g} kg.m2 against mass = {parameters.mass:g} kg; "
                     "real cars: well below 1 %, J_t 0.03-0.1 kg.m2): its shifts last seconds and heat their "
                     "clutches by hundreds of kJ (docs/model.md, \"Making your own car\")")
    try:
        stall = stall_fraction(model)
    except NoEquilibriumError:  # no stall point (an engine too weak to turn the converter): nothing to compare
        stall = None
    if stall is not None and stall.value < stall.limit:
        found.append(f"the engine stalls at {stall.value:.2f} of the engine speed of its largest torque (real "
                     "matchings: 0.5 to 1): the converter is stiff for this engine; `hdtc match` gives reducer "
                     "ratios for a chosen stall speed (docs/model.md, \"Making your own car\")")
    return tuple(found)


def _long_shift(run: Run) -> Optional[str]:
    """The run's longest inertia phase, where it is beyond what real automatic transmissions take."""
    shift = longest_shift(run.shifts)
    if shift is None or shift["duration"] <= SHIFT_DURATION_LIMIT:
        return None
    return (f"the {shift['from']}-{shift['to']} shift at {shift['time']:.1f} s lasted {shift['duration']:.2f} s with "
            f"{shift['clutch_heat'] / 1e3:.0f} kJ of clutch heat (real automatic transmissions: 0.2-1 s): the "
            "turbine's inertia or the clutch settings are far from a real car's")


def _overspeed(run: Run) -> Optional[str]:
    """The road drove the engine past its speed limit (the full-load torque's zero above its
    peak), where the model only extrapolates the full-load curve (a steep coast downhill)."""
    speeds = run.data.get("engine_speed")
    if speeds is None or len(speeds) == 0:
        return None
    try:
        limit = engine_speed_limit(run.scenario.model)
    except NoEquilibriumError:  # a curve that never falls to zero has no limit to pass
        return None
    top = float(np.max(speeds))
    if top <= limit * (1.0 + OVERSPEED_MARGIN):
        return None
    at = float(run.data["time"][int(np.argmax(speeds))])
    return (f"the engine reached {rad_s_to_rpm(top):,.0f} rpm at {at:.1f} s, {top / limit:.2f} times its speed "
            f"limit ({rad_s_to_rpm(limit):,.0f} rpm, where the full-load torque falls to zero): the road drove it "
            "beyond its data, and the model extrapolates the full-load curve there")


def _ungradable(run: Run) -> Optional[str]:
    """Why u_max (exact) is null: no grade takes a D_max above √(1 + f²)."""
    d_max = run.metrics.get("dynamic_factor_max")
    if d_max is None or run.metrics.get("max_grade_percent_exact") is not None:
        return None
    bound = largest_gradable_dynamic_factor(run.scenario.model_parameters.rolling_resistance_coefficient)
    return (f"u_max (exact) is null: D_max = {d_max:.4g} exceeds sqrt(1 + f^2) = {bound:.6g}, the most that "
            "sin u + f cos u reaches on any grade, so no grade holds the car at D_max")


def recorded(run: Run) -> Run:
    """`run` with its series thinned to the scenario's `[record] interval` (the first and last
    samples always kept). The runs are recorded at every communication step and their figures
    computed from that, so a coarse interval thins the files, never the figures."""
    time = run.data.get("time")
    interval = run.scenario.record_interval
    if time is None or interval is None or len(time) < 2:
        return run
    multiples = time / interval
    if run.solver == "co-simulation" and run.scenario.coupling.adaptive:  # the first sample in each interval
        keep = np.ones(len(time), dtype=bool)
        keep[1:] = np.floor(multiples[1:] + 1e-9) > np.floor(multiples[:-1] + 1e-9)
    else:
        keep = np.abs(multiples - np.round(multiples)) < 1e-9 * np.maximum(1.0, multiples)
    keep[-1] = True
    return replace(run, data={name: values[keep] for name, values in run.data.items()})


def cosimulate(scenario: Scenario, progress: bool = False) -> Run:
    """The scenario through the FMUs, with its road-test figures."""
    return recorded(with_range_warnings(with_road_tests(_cosimulate_one(scenario, progress), _cosimulate_one)))


def solve(scenario: Scenario, progress: bool = False, **options) -> Run:
    """The scenario by the monolithic reference (`solve_reference` options: method, rtol, atol),
    with its road-test figures; scipy is imported here, when a reference is solved."""
    return recorded(with_range_warnings(with_road_tests(_solve_one(scenario, progress, **options),
                                                        lambda s: _solve_one(s, **options))))
