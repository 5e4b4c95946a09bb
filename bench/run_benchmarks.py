"""`make bench`: speed, cost per communication step, accuracy per cost, sweep scaling.

Writes docs/benchmarks.md (and its plot). The machine is shared and noisy: every time is a
median over repeats, and what matters are the ratios measured side by side in the same run.
Nothing here is asserted by the tests.

    .venv/bin/python bench/run_benchmarks.py [--repeats N] [--quick]
"""
import argparse
import datetime
import os
import platform
import statistics
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Tuple

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from hdtc.cosim.fmus import FmuInstance  # noqa: E402
from hdtc.cosim.master import ENGINE_RECORD, VEHICLE_RECORD  # noqa: E402
from hdtc.cosim.system import fmu_parameters  # noqa: E402
from hdtc.studies.paper import paper_scenarios  # noqa: E402
from hdtc.core.tables import markdown_table  # noqa: E402
from hdtc.core.files import atomic_write  # noqa: E402
from hdtc.results.runs import cosimulate, solve  # noqa: E402
from hdtc.scenarios.scenario import load_scenario  # noqa: E402
from hdtc_physics.fixed_step import solve_fixed_step  # noqa: E402
from hdtc_physics.outputs import METRIC_KEYS  # noqa: E402

DOC = ROOT / "docs" / "benchmarks.md"
STEP_COST_CASE = ROOT / "scenarios" / "paper" / "fuel100_im1.5.toml"
SWEEP = ROOT / "scenarios" / "sweeps" / "reducer_and_diameter.toml"


def median_of(function, repeats):
    values = [function() for _ in range(repeats)]
    return statistics.median(v[0] for v in values), values[0][1]


def timed(run, *arguments, **options):
    """For `median_of`: a function that makes the run and returns (its own wall time, the run)."""
    def once():
        record = run(*arguments, **options)
        return record.wall_time, record
    return once


def worst_error(metrics, reference):
    return worst_metric(metrics, reference)[0]


def worst_metric(metrics, reference):
    """(the largest relative error of any metric against the reference, that metric)."""
    return max(((abs(metrics[k] - reference[k]) / abs(reference[k]), k) for k in METRIC_KEYS
                if metrics.get(k) is not None and reference.get(k)), default=(float("inf"), "no metrics"))


# -- 1. the paper table ------------------------------------------------------------------------------
PAPER_TOLERANCE = 1e-4  # the default tolerance (hdtc.scenarios.scenario.DEFAULT_TOLERANCE)
FIXED_STEP = 0.05  # s: the fixed-step co-simulation of the tables (the default until 2026-12-22)


def paper_table(repeats: int, out=print):
    rows, totals = [], {"cosim": 0.0, "rk4": 0.0, "reference": 0.0, "simulated": 0.0, "adaptive": 0.0}
    worst = adaptive_worst = 0.0
    for scenario in paper_scenarios():
        model, parameters = scenario.model, scenario.model_parameters
        start = dict(initial_mode=parameters.initial_mode, idle_speed=parameters.idle_speed)
        adaptive_scenario = load_scenario(scenario.path)  # the default: error-controlled at PAPER_TOLERANCE
        fixed_scenario = load_scenario(scenario.path, communication_step=FIXED_STEP)

        def cosim():
            record = cosimulate(fixed_scenario)
            return record.wall_time, record

        def adaptive():
            record = cosimulate(adaptive_scenario)
            return record.wall_time, record

        def rk4():
            result = solve_fixed_step(model, scenario.run, step=1e-3, **start)
            return result.wall_time, result

        def scipy_reference():
            record = solve(scenario)
            return record.wall_time, record

        reference_time, reference = median_of(scipy_reference, repeats)
        cosim_time, record = median_of(cosim, repeats)
        adaptive_time, adaptive_record = median_of(adaptive, repeats)
        rk4_time, rk4_result = median_of(rk4, repeats)
        error = worst_error(record.metrics, reference.metrics)
        worst = max(worst, error)
        adaptive_error = worst_metric(adaptive_record.metrics, reference.metrics)
        adaptive_worst = max(adaptive_worst, adaptive_error[0])
        simulated = record.simulated_time
        for key, value in (("cosim", cosim_time), ("rk4", rk4_time), ("reference", reference_time),
                           ("simulated", simulated), ("adaptive", adaptive_time)):
            totals[key] += value
        rows.append([scenario.name, f"{simulated:.1f}", f"{cosim_time:.3f}", f"{adaptive_time:.3f}", f"{rk4_time:.3f}",
                     f"{reference_time:.3f}", f"{cosim_time / rk4_time:.2f}", f"{cosim_time / reference_time:.2f}",
                     f"{adaptive_time / reference_time:.2f}", f"{record.communication_steps}",
                     f"{adaptive_record.communication_steps} ({adaptive_record.rejected_steps})", f"{error:.1e}",
                     f"{adaptive_error[0]:.1e} ({adaptive_error[1]})",
                     f"{worst_error(rk4_result.metrics, reference.metrics):.1e}"])
        out(f"  paper {scenario.name}: co-sim {cosim_time:.3f} s, adaptive {adaptive_time:.3f} s, RK4 {rk4_time:.3f} s, "
            f"scipy {reference_time:.3f} s")
    rows.append(["**all six**", f"{totals['simulated']:.1f}", f"{totals['cosim']:.3f}", f"{totals['adaptive']:.3f}",
                 f"{totals['rk4']:.3f}", f"{totals['reference']:.3f}", f"**{totals['cosim'] / totals['rk4']:.2f}**",
                 f"{totals['cosim'] / totals['reference']:.2f}", f"**{totals['adaptive'] / totals['reference']:.2f}**",
                 "", "", f"**{worst:.1e}**", f"**{adaptive_worst:.1e}**", ""])
    header = ["case", "simulated [s]", f"fixed {FIXED_STEP:g} s [s]", f"default (adaptive {PAPER_TOLERANCE:g}) [s]",
              "(a) RK4 1 ms [s]", "(b) scipy [s]", "fixed / (a)", "fixed / (b)", "default / (b)", "fixed steps",
              "default steps (retaken)", "fixed worst metric error", "default worst metric error (metric)",
              "(a) worst metric error"]
    totals["adaptive_worst"] = adaptive_worst
    return markdown_table(header, rows), totals, worst


# -- 7. adaptive steps ---------------------------------------------------------------------------------
ADAPTIVE_TOLERANCES = (1e-3, 3e-4, 1e-4, 1e-5)
FIXED_STEPS = (0.1, 0.05)
BEFORE_COUPLING = dict(pump_model=False, speed_interpolation="linear")  # the interface-Jacobian of 2026-12-15


def adaptive_steps(repeats: int, out=print) -> str:
    """The six paper cases co-simulated with fixed steps and adaptive ones at several tolerances,
    beside scipy's LSODA at rtol 1e-10 (the reference) and 1e-5: total wall time, total steps, the
    largest metric error against the reference, and the worst case's worst metric."""
    scenarios = paper_scenarios()
    references = [solve(s) for s in scenarios]
    variants = [(f"fixed {h:g} s", dict(communication_step=h)) for h in FIXED_STEPS] + [
        ("fixed 0.05 s, linear speed, no pump model (before)", dict(communication_step=0.05, **BEFORE_COUPLING)),
        ("adaptive 1e-05, linear speed (the speed coupling before the cubic)",
         dict(tolerance=1e-5, speed_interpolation="linear"))] + [
        (f"adaptive, tolerance {t:g}", dict(tolerance=t)) for t in ADAPTIVE_TOLERANCES]
    rows = []
    for rtol in (1e-10, 1e-5):
        wall = 0.0
        worst = (0.0, "", "")
        for scenario, reference in zip(scenarios, references):
            time_taken, record = median_of(timed(solve, scenario, rtol=rtol), repeats)
            wall += time_taken
            worst = max(worst, (*worst_metric(record.metrics, reference.metrics), scenario.name))
        rows.append([f"scipy LSODA, rtol {rtol:g}", "-", f"{wall:.3f}", f"{worst[0]:.1e} ({worst[1]}, {worst[2]})"])
        out(f"  LSODA rtol {rtol:g}: {wall:.3f} s")
    for label, overrides in variants:
        wall, steps, rejected = 0.0, 0, 0
        worst = (0.0, "", "")
        for scenario, reference in zip(scenarios, references):
            variant = load_scenario(scenario.path, **overrides)
            time_taken, record = median_of(timed(cosimulate, variant), repeats)
            wall += time_taken
            steps += record.communication_steps
            rejected += record.rejected_steps or 0
            worst = max(worst, (*worst_metric(record.metrics, reference.metrics), scenario.name))
        rows.append([label, f"{steps} ({rejected} retaken)", f"{wall:.3f}", f"{worst[0]:.1e} ({worst[1]}, {worst[2]})"])
        out(f"  {label}: {steps} steps, {wall:.3f} s, worst {worst[0]:.1e}")
    return markdown_table(["run", "steps, six cases", "wall time, six cases [s]", "worst metric error (metric, case)"],
                          rows)


# -- 8. the other scenarios ---------------------------------------------------------------------------
OTHER_SCENARIOS = tuple(sorted((ROOT / "scenarios").glob("*.toml"))) + tuple(
    sorted((ROOT / "scenarios" / "automatic").glob("*.toml")))


def other_scenarios(repeats: int, out=print) -> Tuple[str, dict]:
    """Every scenario beyond the paper's (road tests, automatic transmissions): the reference, fixed
    steps of FIXED_STEP and the default (adaptive steps at PAPER_TOLERANCE), side by side; with a shift control,
    whether the adaptive run's shifts start at the reference's instants."""
    rows, totals = [], {"reference": 0.0, "fixed": 0.0, "adaptive": 0.0, "automatic reference": 0.0,
                        "automatic adaptive": 0.0}
    for path in OTHER_SCENARIOS:
        scenario = load_scenario(path)  # the default: error-controlled at PAPER_TOLERANCE
        adaptive_scenario = scenario
        reference_time, reference = median_of(timed(solve, scenario), repeats)
        fixed_time, fixed = median_of(timed(cosimulate, load_scenario(path, communication_step=FIXED_STEP)), repeats)
        adaptive_time, adaptive = median_of(timed(cosimulate, adaptive_scenario), repeats)
        shifting = scenario.transmission is not None
        same = ("yes" if len(adaptive.shifts) == len(reference.shifts) and all(
            a["to"] == b["to"] and abs(a["time"] - b["time"]) <= 1e-9 for a, b in zip(adaptive.shifts, reference.shifts))
            else "no") if shifting else "-"
        for key, value in (("reference", reference_time), ("fixed", fixed_time), ("adaptive", adaptive_time)):
            totals[key] += value
            if shifting and key != "fixed":
                totals[f"automatic {key}"] += value
        fixed_error, adaptive_error = worst_metric(fixed.metrics, reference.metrics), worst_metric(
            adaptive.metrics, reference.metrics)
        rows.append([path.relative_to(ROOT / "scenarios").with_suffix("").as_posix(), f"{reference_time:.3f}",
                     f"{fixed_time:.3f} ({fixed.communication_steps})", f"{fixed_error[0]:.1e}",
                     f"{adaptive_time:.3f} ({adaptive.communication_steps})",
                     f"{adaptive_error[0]:.1e} ({adaptive_error[1]})", f"{adaptive_time / reference_time:.2f}", same])
        out(f"  {path.stem}: reference {reference_time:.3f} s, fixed {fixed_time:.3f} s, adaptive {adaptive_time:.3f} s")
    rows.append(["**all**", f"{totals['reference']:.3f}", f"{totals['fixed']:.3f}", "", f"{totals['adaptive']:.3f}", "",
                 f"**{totals['adaptive'] / totals['reference']:.2f}**", ""])
    header = ["scenario", "reference [s]", f"fixed {FIXED_STEP:g} s [s] (steps)", "fixed worst error",
              f"adaptive {PAPER_TOLERANCE:g} [s] (steps)", "adaptive worst error (metric)", "adaptive / reference",
              "shifts at the reference's instants"]
    return markdown_table(header, rows), totals


# -- 9. a lean monolithic solve --------------------------------------------------------------------------
LEAN_RTOL = 1e-5          # issue 25's yardstick
LEAN_MATCHED_RTOL = 1e-7  # the rtol at which the lean solve's worst figure is about the default's (2026-12-22)


def lean_solve(scenario, rtol: float = LEAN_RTOL):
    """A lean monolithic solve of a paper case (issue 25's yardstick): scipy's LSODA at LEAN_RTOL on
    (pump speed, speed, distance) of the same physics functions, a terminal event at the steady
    state, no recording beyond the solver's steps, no road tests; its figures from its dense
    output on a 0.05 s grid. Returns (wall time, metrics)."""
    import numpy as np
    from scipy.integrate import solve_ivp

    from hdtc_physics.assembly import initial_pump_speed
    from hdtc_physics.metrics import compute_metrics

    started = time.perf_counter()
    model, parameters = scenario.model, scenario.model_parameters
    engine, vehicle, settings = model.engine_side, model.vehicle_side, scenario.run
    fuel, grade, brake = settings.inputs_at(0.0)
    turbine = vehicle.driveline.turbine_speed

    def rates(_t, y):
        pump_acceleration, torque = engine.pump_acceleration_and_turbine_torque(y[0], turbine(y[1]), fuel)
        return (pump_acceleration, vehicle.acceleration(y[1], torque, grade, brake), y[1])

    def steady(t, y):
        pump_acceleration, acceleration, _ = rates(t, y)
        return settings.steadiness(acceleration, pump_acceleration) if t >= settings.earliest_stop else 1.0

    steady.terminal = True
    start = (initial_pump_speed(engine, parameters.initial_mode, parameters.idle_speed, fuel, turbine(0.0)), 0.0, 0.0)
    solution = solve_ivp(rates, (0.0, settings.max_time), start, method="LSODA", rtol=rtol, atol=1e-8,
                         events=steady, dense_output=True)
    grid = np.append(np.arange(0.0, solution.t[-1], 0.05), solution.t[-1])
    pump_speed, speed, distance = solution.sol(grid)
    torque = np.array([engine.pump_acceleration_and_turbine_torque(w, turbine(v), fuel)[1]
                       for w, v in zip(pump_speed, speed)])
    outputs = [vehicle.outputs(v, m, grade, brake) for v, m in zip(speed, torque)]
    series = {"time": grid, "vehicle_speed": speed, "distance": distance,
              "acceleration": np.array([o.acceleration for o in outputs]),
              "dynamic_factor": np.array([o.dynamic_factor for o in outputs])}
    metrics = compute_metrics(series, rolling_resistance_coefficient=vehicle.rolling_resistance_coefficient,
                              rotating_mass_coefficient=vehicle.rotating_mass_coefficient, gravity=vehicle.gravity)
    return time.perf_counter() - started, metrics


STANDING_FIGURES = ("dynamic_factor_max", "speed_at_dynamic_factor_max", "max_speed", "max_acceleration",
                    "time_0_100_kmh", "time_0_400_m", "time_0_1000_m")  # what a lean solve gives


def lean_comparison(repeats: int, out=print) -> Tuple[str, dict]:
    """The six paper cases: the default co-simulation (one run each, road tests aside, as `hdtc
    paper` times it) beside `lean_solve` at LEAN_RTOL and at LEAN_MATCHED_RTOL, in interleaved
    rounds; the worst of STANDING_FIGURES against the reference for each."""
    from hdtc.results.runs import _cosimulate_one

    scenarios = paper_scenarios()
    references = [solve(s).metrics for s in scenarios]
    runs = {"lean": lambda s: lean_solve(s, LEAN_RTOL), "matched": lambda s: lean_solve(s, LEAN_MATCHED_RTOL),
            "cosim": lambda s: (lambda run: (run.wall_time, run.metrics))(_cosimulate_one(s))}
    rounds = {name: [] for name in runs}
    worst = {name: (0.0, "") for name in runs}
    for _ in range(max(repeats, 3)):
        totals = dict.fromkeys(runs, 0.0)
        for scenario, reference in zip(scenarios, references):
            for name, run in runs.items():
                wall, metrics = run(scenario)
                totals[name] += wall
                for key in STANDING_FIGURES:
                    worst[name] = max(worst[name], (abs(metrics[key] - reference[key]) / abs(reference[key]),
                                                    f"{key}, {scenario.name}"))
        for name in runs:
            rounds[name].append(totals[name])
    medians = {name: statistics.median(walls) for name, walls in rounds.items()}
    out(f"  lean LSODA {medians['lean']:.3f} s (rtol {LEAN_MATCHED_RTOL:g}: {medians['matched']:.3f} s), "
        f"default co-simulation {medians['cosim']:.3f} s")
    labels = {"lean": f"lean scipy LSODA, rtol {LEAN_RTOL:g}", "matched": f"lean scipy LSODA, rtol {LEAN_MATCHED_RTOL:g}",
              "cosim": "co-simulation, the default"}
    rows = [[labels[name], f"{medians[name]:.3f}", f"{worst[name][0]:.1e} ({worst[name][1]})"] for name in runs]
    return markdown_table(["run", "wall time, six cases [s] (median of rounds)", "worst figure error (figure, case)"],
                          rows), {**medians, "worst": {name: value[0] for name, value in worst.items()}}


# -- 2. cost per communication step -----------------------------------------------------------------
def bare_loop(scenario, steps: int, step: float, record: bool = True) -> float:
    """Gauss–Seidel with nothing but FMU2Slave.setReal/doStep/getReal: wall time per step.

    With `record`, it also gets the outputs the harness records, every step, and keeps them: the
    same FMI traffic as the harness, so the difference is the master's own work."""
    engine, vehicle = (FmuInstance(scenario.engine_fmu, "bare-engine"), FmuInstance(scenario.vehicle_fmu, "bare-vehicle"))
    fuel, grade, brake = scenario.run.inputs_at(0.0)
    vehicle.instantiate(fmu_parameters(scenario, "vehicle"))
    vehicle.exit_initialization()
    engine.instantiate(fmu_parameters(scenario, "engine"))
    engine.exit_initialization()
    e, v = engine.slave, vehicle.slave
    speed_vr = [vehicle.value_reference("turbine_speed")]
    engine_speed_vr = [engine.value_reference("turbine_speed")]
    torque_vr = [engine.value_reference("turbine_torque")]
    vehicle_torque_vr = [vehicle.value_reference("turbine_torque")]
    vehicle_record = [vehicle.value_reference(n) for n in VEHICLE_RECORD] if record else []
    engine_record = [engine.value_reference(n) for n in ENGINE_RECORD] if record else []
    e.setReal(engine_speed_vr, v.getReal(speed_vr))
    v.setReal(vehicle_torque_vr, e.getReal(torque_vr))
    rows = []
    started = time.perf_counter()
    for k in range(steps):
        t = k * step
        v.doStep(t, step)
        e.setReal(engine_speed_vr, v.getReal(speed_vr))
        e.doStep(t, step)
        v.setReal(vehicle_torque_vr, e.getReal(torque_vr))
        if record:
            rows.append((t + step, *v.getReal(vehicle_record), *e.getReal(engine_record)))
    elapsed = time.perf_counter() - started
    engine.close()
    vehicle.close()
    return elapsed / steps


def harness_loop(scenario, steps: int, step: float, scheme: str) -> float:
    """The harness's master (recording every step, testing the stop criterion): wall time per step."""
    variant = replace(scenario, coupling=replace(scenario.coupling, scheme=scheme, communication_step=step,
                                                 step_control="fixed"),
                      run=replace(scenario.run, max_time=steps * step, stop_on_steady_state=False))
    from hdtc.cosim.master import run_cosimulation

    clock = StepClock()
    result = run_cosimulation(variant, step_callback=clock)
    assert result.communication_steps == steps
    return (clock.last - clock.first) / (steps - 1)


class StepClock:
    """The wall clock after the first and after the last step of a run."""

    def __init__(self):
        self.first = self.last = None

    def __call__(self, _time):
        self.last = time.perf_counter()
        if self.first is None:
            self.first = self.last


def step_cost(repeats: int, out=print):
    """Per-step wall time of each loop, measured in interleaved rounds; ratios per round, median."""
    scenario = load_scenario(STEP_COST_CASE)
    steps, step = 2000, 0.05
    loops = {
        "bare FMU2Slave loop, Gauss–Seidel, getting the recorded outputs every step":
            lambda: bare_loop(scenario, steps, step),
        "bare FMU2Slave loop, Gauss–Seidel, exchange only (for reference)":
            lambda: bare_loop(scenario, steps, step, record=False),
        "harness, gauss-seidel": lambda: harness_loop(scenario, steps, step, "gauss-seidel"),
        "harness, interface-jacobian (default)": lambda: harness_loop(scenario, steps, step, "interface-jacobian"),
    }
    rounds = [{label: loop() for label, loop in loops.items()} for _ in range(max(repeats, 5))]
    base = next(iter(loops))
    rows = []
    for label in loops:
        cost = statistics.median(r[label] for r in rounds)
        ratio = statistics.median(r[label] / r[base] for r in rounds)
        rows.append([label, f"{cost * 1e6:.1f}", f"{ratio:.2f}"])
        out(f"  step cost {label}: {cost * 1e6:.1f} us ({ratio:.2f})")
    return markdown_table(["loop", "wall time per step [µs] (median)", "ratio to the first (median of rounds)"],
                          rows)


# -- 4. sweep scaling -----------------------------------------------------------------------------------
SWEEP_PROBE = r"""
import sys, time, json
from pathlib import Path
from hdtc.studies.sweep import load_sweep, run_sweep
sweep = load_sweep(sys.argv[1])
started = time.perf_counter()
rows = run_sweep(sweep, Path(sys.argv[2]), workers=int(sys.argv[3]), progress=False, plots=False).rows
finished = sorted(float(r["finished_at"]) for r in rows)
print(json.dumps({"wall": time.perf_counter() - started, "points": len(rows),
                  "run_time": sum(float(r["wall_time"]) for r in rows),
                  "running_rate": (len(rows) - 1) / (finished[-1] - finished[0]),
                  "failed": sum(r["status"] != "ok" for r in rows)}))
"""


def fixed_sweep(folder: Path) -> Path:
    """The example sweep over a copy of its base case with fixed steps of FIXED_STEP."""
    base = ROOT / "scenarios" / "paper" / "fuel100_im1.5.toml"
    text = base.read_text().replace('data = "../../data/paper/powertrain.toml"',
                                    f'data = "{ROOT / "data" / "paper" / "powertrain.toml"}"')
    scenario = folder / "fixed_base.toml"
    scenario.write_text(text.split("[paper]")[0] + f'\n[coupling]\ncommunication_step = {FIXED_STEP}\n')
    sweep = folder / "fixed_sweep.toml"
    sweep.write_text(SWEEP.read_text().replace('scenario = "../paper/fuel100_im1.5.toml"', f'scenario = "{scenario}"'))
    return sweep


def sweep_scaling(repeats: int, out=print):
    import json
    import tempfile

    results = {}
    for workers in (1, 2, "2, fixed"):
        walls = []
        for _ in range(repeats):
            with tempfile.TemporaryDirectory() as folder:
                sweep = fixed_sweep(Path(folder)) if workers == "2, fixed" else SWEEP
                (Path(folder) / "out").mkdir()
                completed = subprocess.run([sys.executable, "-c", SWEEP_PROBE, str(sweep), str(Path(folder) / "out"),
                                            str(2 if workers == "2, fixed" else workers)],
                                           capture_output=True, text=True, cwd=ROOT, check=True)
                walls.append(json.loads(completed.stdout.splitlines()[-1]))
        wall = statistics.median(w["wall"] for w in walls)
        results[workers] = {"wall": wall, "points": walls[0]["points"],
                            "run_time": statistics.median(w["run_time"] for w in walls),
                            "running_rate": statistics.median(w["running_rate"] for w in walls)}
        out(f"  sweep with {workers} worker(s): {wall:.2f} s for {walls[0]['points']} points")
    scenario = load_scenario(ROOT / "scenarios" / "paper" / "fuel100_im1.5.toml")
    single = statistics.median(cosimulate(scenario).wall_time for _ in range(repeats))
    rows = []
    for workers, result in results.items():
        rate = result["points"] / result["wall"]
        running = result["running_rate"]
        per_point = (2 if workers == "2, fixed" else workers) / running  # a worker's wall s per point, running
        rows.append([str(workers), f"{result['wall']:.2f}", f"{rate:.2f}",
                     f"{rate / (results[1]['points'] / results[1]['wall']):.2f}", f"{running:.2f}",
                     f"{running / results[1]['running_rate']:.2f}", f"{result['run_time'] / result['points']:.3f}",
                     "-" if workers == "2, fixed" else f"{per_point - single:+.3f}"])
    table = markdown_table(["workers", "wall time [s], cluster start included", "points/s", "speed-up",
                            "points/s once running", "speed-up once running", "run time per point [s]",
                            "overhead per point against a single run [s]"], rows)
    return table, results, single


# -- 6. start-up ------------------------------------------------------------------------------------------
BEFORE = "b5131fb"  # the last commit before the start-up work (issue 11): `harness`, importing scipy and matplotlib
STARTUP_CASE = "scenarios/tip_in.toml"


def _before_tree(folder: Path) -> Path:
    """A work tree of BEFORE beside this one, using this tree's FMUs."""
    tree = folder / "before"
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(tree), BEFORE], check=True,
                   capture_output=True)
    (tree / "build").symlink_to(ROOT / "build")
    return tree


def startup(repeats: int, out=print):
    """Whole-process wall time of `hdtc run CASE --no-plots` and `hdtc --help`, before and after,
    measured in interleaved rounds (medians)."""
    import tempfile

    with tempfile.TemporaryDirectory() as folder:
        folder = Path(folder)
        tree = _before_tree(folder)
        try:
            old = {**os.environ, "PYTHONPATH": f"{tree}{os.pathsep}{tree / 'fmu_src'}"}
            commands = {
                ("hdtc run --no-plots", "before"): ([sys.executable, "-m", "harness", "run", str(tree / STARTUP_CASE),
                                                     "--no-plots", "--quiet", "--out", str(folder / "a")], old, tree),
                ("hdtc run --no-plots", "after"): ([sys.executable, "-m", "hdtc", "run", str(ROOT / STARTUP_CASE),
                                                    "--no-plots", "--quiet", "--out", str(folder / "b")], None, ROOT),
                ("hdtc --help", "before"): ([sys.executable, "-m", "harness", "--help"], old, tree),
                ("hdtc --help", "after"): ([sys.executable, "-m", "hdtc", "--help"], None, ROOT),
            }
            times = {key: [] for key in commands}
            for _ in range(max(repeats, 5)):
                for key, (command, environment, cwd) in commands.items():
                    started = time.perf_counter()
                    subprocess.run(command, env=environment, cwd=cwd, check=True, capture_output=True)
                    times[key].append(time.perf_counter() - started)
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(tree)], capture_output=True)
    rows = []
    for command in dict.fromkeys(key[0] for key in times):
        before, after = (statistics.median(times[(command, which)]) for which in ("before", "after"))
        ratio = statistics.median(b / a for b, a in zip(times[(command, "before")], times[(command, "after")]))
        rows.append([f"`{command}`", f"{before:.2f}", f"{after:.2f}", f"{ratio:.2f}"])
        out(f"  start-up {command}: {before:.2f} s before, {after:.2f} s after")
    return markdown_table(["command", f"before ({BEFORE}) [s]", "after [s]", "before / after (median of rounds)"], rows)


# -- 5. profile ------------------------------------------------------------------------------------------
def profile(out=print) -> str:
    try:
        from pyinstrument import Profiler
    except ImportError:
        return "(pyinstrument not installed: `pip install pyinstrument`)"
    scenario = load_scenario(ROOT / "scenarios" / "paper" / "fuel50_im1.toml")
    cosimulate(scenario)
    profiler = Profiler(interval=0.0005)
    profiler.start()
    cosimulate(scenario)
    profiler.stop()
    text = profiler.output_text(unicode=False, color=False)
    lines = [line for line in text.splitlines() if line.strip() and not line.startswith(("  _", " /_", "/  "))]
    out("  profiled fuel50_im1")
    return "\n".join(lines[:45])


def machine() -> str:
    cpu = "unknown CPU"
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return (f"{platform.system()} {platform.release()}, {cpu}, {os.cpu_count()} cores, "
            f"Python {platform.python_version()}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--quick", action="store_true", help="one repeat, no accuracy study (a smoke run)")
    arguments = parser.parse_args(argv)
    repeats = 1 if arguments.quick else arguments.repeats
    say = lambda message: print(message, file=sys.stderr, flush=True)  # noqa: E731
    started = time.perf_counter()
    say("1. paper table")
    table, totals, worst = paper_table(repeats, say)
    say("2. cost per communication step")
    cost = step_cost(repeats, say)
    study_table = "(skipped with --quick)"
    if not arguments.quick:
        say("3. accuracy per cost")
        from hdtc.studies.coupling_study import coupling_study, study_markdown, study_plot

        rows = coupling_study(ROOT / "scenarios" / "paper" / "fuel100_im1.5.toml", repeats=repeats, out=say)
        study_plot(rows, ROOT / "docs" / "benchmarks_accuracy.png", "fuel100_im1.5: error against step")
        study_table = study_markdown(rows)
        # the same study is docs/coupling.md's table and figure (`hdtc coupling-study ... --out docs`)
        from hdtc.docs import regenerate

        study_plot(rows, ROOT / "docs" / "coupling_study.png", "fuel100_im1.5: error against step")
        regenerate(ROOT / "docs" / "coupling.md", names=["coupling-study"], contents={"coupling-study": study_table})
    say("4. sweep scaling")
    sweep_table, sweep_results, single = sweep_scaling(repeats, say)
    say("5. profile")
    profile_text = profile(say)
    say("6. start-up")
    startup_table = startup(repeats, say)
    say("7. adaptive steps")
    adaptive_table = adaptive_steps(repeats, say)
    say("8. the other scenarios")
    other_table, other_totals = other_scenarios(repeats, say)
    say("9. a lean monolithic solve")
    lean_table, lean_totals = lean_comparison(repeats, say)
    speedup = (sweep_results[2]["points"] / sweep_results[2]["wall"]) / (sweep_results[1]["points"] / sweep_results[1]["wall"])
    running_speedup = sweep_results[2]["running_rate"] / sweep_results[1]["running_rate"]
    fixed_sweep_ratio = sweep_results[2]["running_rate"] / sweep_results["2, fixed"]["running_rate"]
    command = " ".join(["python", "bench/run_benchmarks.py", *(argv if argv is not None else sys.argv[1:])])
    text = TEMPLATE.format(
        date=datetime.date.today().isoformat(), machine=machine(), command=command, repeats=repeats,
        paper_table=table, ratio_a=totals["cosim"] / totals["rk4"], ratio_b=totals["cosim"] / totals["reference"],
        worst=worst, cost_table=cost, study_table=study_table, sweep_table=sweep_table, speedup=speedup,
        running_speedup=running_speedup,
        single=single, profile=profile_text, startup_table=startup_table, before=BEFORE, startup_case=STARTUP_CASE,
        adaptive_table=adaptive_table, fixed_sweep_ratio=fixed_sweep_ratio, fixed_step=FIXED_STEP,
        paper_tolerance=PAPER_TOLERANCE, ratio_adaptive=totals["adaptive"] / totals["reference"],
        adaptive_worst=totals["adaptive_worst"],
        other_table=other_table, other_ratio=other_totals["adaptive"] / other_totals["reference"],
        automatic_ratio=other_totals["automatic adaptive"] / other_totals["automatic reference"],
        goal="met here" if totals["adaptive"] <= 0.5 * totals["reference"] and totals["adaptive_worst"] <= 1e-4
        else "not met here",
        lean_table=lean_table, lean_ratio=lean_totals["cosim"] / lean_totals["lean"], lean_rtol=LEAN_RTOL,
        matched_rtol=LEAN_MATCHED_RTOL, matched_ratio=lean_totals["cosim"] / lean_totals["matched"],
        matched_worst=lean_totals["worst"]["matched"], lean_worst=lean_totals["worst"]["lean"],
        cosim_worst=lean_totals["worst"]["cosim"],
        lean_goal="met here" if lean_totals["cosim"] <= lean_totals["lean"] else "not met here",
        duration=time.perf_counter() - started,
        accuracy_plot="![accuracy per cost](benchmarks_accuracy.png)" if not arguments.quick else "",
    )
    atomic_write(DOC, text.encode())
    say(f"wrote {DOC} in {time.perf_counter() - started:.0f} s")
    return 0


TEMPLATE = """# Benchmarks

Measured on {date}: {machine}. The machine is shared and noisy: times are medians of {repeats}
repeat(s), and the ratios compare runs made side by side in the same benchmark run. Command:
`make bench` (`{command}`, {duration:.0f} s in all). Nothing here is asserted by the tests.

## 1. The paper table: co-simulation against monolithic solvers

The six paper cases to steady state. Co-simulation: the Engine and Vehicle FMUs through the
harness, with fixed {fixed_step:g} s steps (the default until 2026-12-22) and at the default
(interface-Jacobian coupling, error-controlled steps at {paper_tolerance:g}), FMU loading and
instantiation included. (a): a monolithic fixed-step RK4 at 1 ms in pure Python over the same
physics (`hdtc_physics/fixed_step.py`). (b): the scipy reference (LSODA, rtol 10⁻¹⁰). Errors are the
largest relative deviation of any metric from (b).

{paper_table}

**At the default (`hdtc paper`): {ratio_adaptive:.2f} times the wall time of scipy's LSODA (the
reference), every metric within {adaptive_worst:.1e}** (the goal is at most 0.5 within 10⁻⁴: {goal};
docs/coupling.md, "The default"). With fixed {fixed_step:g} s steps: {ratio_a:.2f} times the 1 ms
RK4 (a) and {ratio_b:.2f} times LSODA, every metric within {worst:.1e}. The fixed-step baseline
pays for its 1 ms step on the slow approach to top speed; section 9 compares the default with a
lean monolithic solve.

## 2. Cost per communication step

2000 steps of 0.05 s of the 100 % / i_m = 1.5 case, timed from the first to the last step, in
interleaved rounds (the ratios are medians over rounds, each taken side by side). The bare loop
calls only `FMU2Slave.setReal`, `doStep` and `getReal` in Gauss–Seidel order, and gets the same 16
outputs the harness records every step, so the two move the same data through the same FMUs; the
harness also keeps its time as a step count, tests the stop criterion, and by default passes the
interface Jacobian and the speed ramp (two more calls). Target: the harness adds ≤ 30 %.

{cost_table}

The harness's ports call the FMI functions on preallocated ctypes buffers (`harness/fmus.py`), which
is what keeps its extra work (two more reads, recording, the stop test) within the budget of fmpy's
own wrappers. Most of a step is the FMUs' own work: RK4 sub-steps and output evaluation in Python.

## 3. Accuracy per cost

Every coupling scheme at several communication steps on the 100 % / i_m = 1.5 case (the study of
docs/coupling.md, rerun here): the largest error of D_max, V_Dmax, v_max and j_max against the
median wall time of a run.

{accuracy_plot}

{study_table}

## 4. Sweep scaling on Dask

The example sweep (`scenarios/sweeps/reducer_and_diameter.toml`, 25 co-simulations) on a local
Dask cluster of 1 and 2 worker processes, each started fresh (cluster start-up included). A single
run of the base case alone takes {single:.3f} s (median).

{sweep_table}

The last row runs the same sweep with fixed steps (a copy of its base case with
`communication_step = {fixed_step:g}`) on 2 workers: **the default gives {fixed_sweep_ratio:.2f} times its points
per second once running** (its speed-up column is against 1 worker at the default).

**Speed-up with 2 workers: {running_speedup:.2f} once the cluster runs, {speedup:.2f} including its
start-up** (target ≥ 1.8 on 2 cores). "Once running" counts the points from the first result to the
last; the start-up (a fresh local cluster, the imports and the FMU extraction in each worker) is a
fixed cost of a second or so that a 25-point sweep of 0.25 s runs does not amortise. The overhead
per point is a worker's wall time per point, once running, beyond a single run in this process:
task dispatch, the journal and the scheduler share the same 2 cores as the workers.

## 5. Profile

pyinstrument over one co-simulation of the longest case (fuel50_im1, 11 350 steps), the top of
the call tree:

```
{profile}
```

What the profile showed, and what was done about it:

* The converter's torque evaluation computed λ and k *with their slopes* in the inner RK4 loop,
  where only the values are needed. Value-only twins of the regularised curves
  (`Converter._lambda_value`, `_k_value`; tested equal to 10⁻¹⁵) made `Converter.torques`
  1.7–2.0 times faster (847 → 510 ns at i = 0.25, 958 → 491 ns at i = 0.96, medians of timeit
  repeats); a whole engine right-hand side now costs about 1 µs.
* FMI calls through fmpy's `getReal`/`setReal` wrappers build ctypes arrays on every call; the
  harness's `RealPort`s preallocate them and call the C functions directly.
* pythonfmu's `get_real` walks the variables one by one; the FMUs compute all outputs once per
  change of state or input and serve the rest from a cache.
* Left as is: the RK4 sub-steps themselves (pure-float Python; the engine uses 2 per step at the
  default settings, the accuracy would allow 1) and pythonfmu's per-call C↔Python bridging.

## 6. Start-up

Whole-process wall time of a one-scenario run without plots (`{startup_case}`, 170 s simulated,
about 0.3 s of stepping) and of `hdtc --help`, before the start-up work ({before}, the harness then
imported scipy, matplotlib and pandas for every command) and now (each command imports what it
uses: the reference imports scipy when it solves, plots import matplotlib when they draw, Parquet
is written without pandas), in interleaved rounds:

{startup_table}

## 7. Adaptive communication steps

The six paper cases with fixed steps and with adaptive ones (`[coupling] step_control = "adaptive"`,
docs/coupling.md), beside scipy's LSODA at the reference's rtol 10⁻¹⁰ and at 10⁻⁵. Errors against
the reference, all metrics (the road tests' included). The "before" rows are the coupling of
2026-12-15 (the Engine on a linear turbine-speed ramp; the fixed-step row also without the pump model
and the second-order expansion, which go together).

{adaptive_table}

## 8. The other scenarios: road tests and automatic transmissions

Every scenario beyond the paper's, each by the reference, by the co-simulation with fixed
{fixed_step:g} s steps and at the default (adaptive steps at tolerance {paper_tolerance:g}): wall times (communication steps),
the largest relative metric error against the reference (the road tests' included). With adaptive
steps the master samples the ShiftControl FMU within a step on the step's dense output
(docs/coupling.md, "Sampled FMUs within a step"); the last column says whether every shift then
starts at the reference's sample instant, to the gear. With fixed steps the automatic runs'
figures at a shift's synchronisation (D_max and j_max in gear, where the engine settles within
about 50 ms after an upshift) are extrapolated from the samples after it, hence their larger
errors (where another peak then wins, V_Dmax moves to it; the run warns); adaptive
steps take a sample there. **Adaptive: {other_ratio:.2f} times the
reference's time over all of them, {automatic_ratio:.2f} over the automatic-transmission ones.**

{other_table}

## 9. Against a lean monolithic solve

The six paper cases by a lean monolithic solve (`lean_solve`: scipy's LSODA at rtol {lean_rtol:g} on
pump speed, speed and distance of the same physics functions, a terminal event at the steady
state, its figures from its dense output on a 0.05 s grid; no recording, no road tests) and by the
default co-simulation (one run per case, road tests aside, as `hdtc paper` times it), in
interleaved rounds; errors of the standing-start figures against the reference. **The default
co-simulation takes {lean_ratio:.2f} times the lean solve's time** (the goal is at most 1: {lean_goal}).
At rtol {lean_rtol:g} the lean solve is not at the default's accuracy, though: its worst figure is
{lean_worst:.1e} off against the default's {cosim_worst:.1e} (V_Dmax, a flat maximum, moves most).
At rtol {matched_rtol:g}, where its worst figure ({matched_worst:.1e}) is of the default's order, the
default co-simulation takes {matched_ratio:.2f} times its time.

{lean_table}
"""

if __name__ == "__main__":
    sys.exit(main())
