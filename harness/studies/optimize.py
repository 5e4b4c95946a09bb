"""`hdtc optimize`: find the quickest engine–converter match with Optuna, evaluating on Dask (docs/optimize.md).

An optimisation file names a base scenario, the design variables with their bounds, the objective
(a figure, "-figure" to maximise it, or a weighted sum), constraints on figures and the budget:

    [optimize]
    name = "quickest_0_100"
    scenario = "../paper/fuel100_im1.5.toml"
    objective = "time_0_100_kmh"            # or "-dynamic_factor_max", or { time_0_100_kmh = 1.0, ... }
    constraints = ["max_speed >= 40"]       # figure >= or <= a bound, SI
    trials = 40                             # evaluations in all (a resumed study counts those done)
    seed = 1
    sampler = "tpe"                         # or "cmaes"
    solver = "cosimulation"                 # or "reference"

    [variables.reducer_ratio]               # any numeric model parameter, or fuel_supply
    lower = 0.30
    upper = 0.70

Each trial is one point run as a sweep point is (`sweep.run_point`: the scenario with the trial's
values as overrides, its figures or its failure), on the local Dask cluster or a scheduler, as
many at a time as there are workers (Optuna's ask-and-tell; TPE's constant liar spreads the
points asked before the others are told). Every finished trial goes to the journal at once
(`journal.Journal`, as sweeps do); `--resume` tells Optuna the journaled trials again, in their
order, and asks only for the rest. The results (tables, the optimum's scenario, the plots) are
staged and put in place together with the table at the end (`write_results`): an interrupted
study leaves its journal and the previous results as they were. A failed point (the model has
no solution there, an FMU error) is told as failed and recorded; a point that breaks a
constraint is told with its violations (`Trial.set_constraint`: TPE's constrained optimisation
prefers feasible points, then the least violation). CMA-ES in Optuna has no constraint support:
there an infeasible point is told as failed.
"""
import json
import math
import os
import re
import time
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Callable, Dict, List, Optional, Sequence, Tuple

from hdtc_physics.data import MAX_SHIFT_SPEED_KMH
from hdtc_physics.outputs import QUANTITIES
from hdtc_physics.parameters import PARAMETERS_BY_NAME
from hdtc_physics.tomlfile import StrictTable, read_toml

from ..core import interrupts
from ..core.arguments import SOLVERS, TRIALS
from ..core.errors import ClusterError, ScenarioError
from ..core.files import StagedFiles, atomic_write
from ..scenarios.scenario import load_scenario
from .cluster import DEFAULT_TIMEOUT, check_address, dask_client
from .journal import Journal, journal_names, typed
from .shift_variables import shift_pair
from .sweep import (FIGURES, bounds, check_row, open_study_file, parquet_bytes, point_key, progress_bar, run_point,
                    study_digest, sweepable)

SAMPLERS = ("tpe", "cmaes")
STRUCTURAL = ("gear_count",)  # parameters that cannot vary alone
DEFAULT_TRIALS = 40
CONSTRAINT = re.compile(r"^\s*(?P<figure>[a-z_0-9]+)\s*(?P<op>>=|<=)\s*(?P<bound>[-+0-9.eE]+)\s*$")
TRIAL_FIELDS = ("objective", "feasible", "violation")
# the files of a study besides its journal: tables, the optimum's scenario (and schedule), the plots
OUTPUT_SUFFIXES = (".csv", ".json", ".parquet", "_best.toml", "_best_schedule.toml", "_history.png",
                   "_variables.png", "_dynamic_factor.png")


@dataclass(frozen=True)
class Constraint:
    figure: str
    op: str       # ">=" or "<="
    bound: float

    def violation(self, figures: Dict[str, float]) -> float:
        """How far the figure is on the wrong side of the bound (<= 0: satisfied), in its own unit."""
        value = figures[self.figure]
        return self.bound - value if self.op == ">=" else value - self.bound

    def __str__(self) -> str:
        return f"{self.figure} {self.op} {self.bound:g}"


@dataclass(frozen=True)
class Optimization:
    path: Path
    name: str
    scenario_path: Path
    variables: Dict[str, Tuple[float, float]]  # name → (lower, upper)
    objective: Dict[str, float]                 # figure → weight; minimised: Σ weight · figure
    constraints: Tuple[Constraint, ...]
    trials: int
    seed: int
    sampler: str
    solver: str

    def objective_of(self, figures: Dict[str, float]) -> float:
        return sum(weight * figures[figure] for figure, weight in self.objective.items())

    @property
    def objective_text(self) -> str:
        terms = [("-" if w == -1.0 else "" if w == 1.0 else f"{w:g} ") + f for f, w in self.objective.items()]
        return " + ".join(terms).replace("+ -", "- ")

    def digest(self) -> str:
        """What the trials depend on: the definition (budget aside) and the base scenario's files."""
        return study_digest({"variables": {k: list(v) for k, v in self.variables.items()},
                             "objective": self.objective, "constraints": [str(c) for c in self.constraints],
                             "seed": self.seed, "sampler": self.sampler, "solver": self.solver}, self.scenario_path)


def _figure(table: StrictTable, key: str, figure: str) -> str:
    if figure not in FIGURES:
        table.fail(key, f"names {figure!r}, not a figure; allowed: {', '.join(FIGURES)}")
    return figure


def _objective(head: StrictTable) -> Dict[str, float]:
    value = head.get("objective", what="a figure, \"-figure\" to maximise, or a table of weights")
    if isinstance(value, str):
        figure = value.strip()
        weight = -1.0 if figure.startswith("-") else 1.0
        return {_figure(head, "objective", figure.removeprefix("-").strip()): weight}
    if isinstance(value, dict) and value:
        weights = {}
        for figure, weight in value.items():
            if isinstance(weight, bool) or not isinstance(weight, (int, float)) or not math.isfinite(weight) \
                    or weight == 0:
                head.fail("objective", f"weight of {figure} = {weight!r}: must be a finite number other than 0")
            weights[_figure(head, "objective", figure)] = float(weight)
        return weights
    head.fail("objective", f"= {value!r}: must be a figure such as \"time_0_100_kmh\", \"-dynamic_factor_max\", or a "
                           "table of weights { time_0_100_kmh = 1.0, time_0_400_m = 0.5 }")


def _constraints(head: StrictTable) -> Tuple[Constraint, ...]:
    texts = head.get("constraints", [], what="constraints such as \"max_speed >= 40\"")
    if not isinstance(texts, list) or not all(isinstance(t, str) for t in texts):
        head.fail("constraints", f"= {texts!r}: must be an array of strings such as \"max_speed >= 40\"")
    constraints = []
    for text in texts:
        match = CONSTRAINT.match(text)
        if match is None:
            head.fail("constraints", f"entry {text!r}: must read \"<figure> >= <number>\" or \"<figure> <= <number>\"")
        try:
            bound = float(match["bound"])
        except ValueError:
            bound = math.nan
        if not math.isfinite(bound):
            head.fail("constraints", f"entry {text!r}: {match['bound']!r} is not a finite number")
        constraints.append(Constraint(_figure(head, "constraints", match["figure"]), match["op"], bound))
    return tuple(constraints)


def _integer(head: StrictTable, key: str, default: int, lowest: int, highest: int) -> int:
    value = head.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int) or not lowest <= value <= highest:
        head.fail(key, f"= {value!r}: must be an integer in [{lowest}, {highest:,}]")
    return value


def load_optimization(path) -> Optimization:
    """An optimisation file, checked whole: the base scenario, variables, objective, constraints."""
    path, document, head, name, scenario_path = open_study_file(path, "optimize", ("optimize", "variables"),
                                                                "optimisation file")
    objective = _objective(head)
    constraints = _constraints(head)
    trials = _integer(head, "trials", DEFAULT_TRIALS, 1, TRIALS.highest)
    seed = _integer(head, "seed", 0, 0, 2**32 - 1)
    sampler = head.text("sampler", "tpe", choices=SAMPLERS)
    solver = head.text("solver", "cosimulation", choices=SOLVERS)
    head.finish()
    load_scenario(scenario_path, require_fmus=False)  # the base must be valid on its own
    tables = document.get("variables", {})
    if not isinstance(tables, dict) or not tables:
        raise ScenarioError(f"{path}: [variables] must name at least one design variable")
    variables = {}
    pairs = _gear_pairs(scenario_path)
    for variable, table in tables.items():
        pair = shift_pair(variable)
        if pair is not None and not 1 <= pair <= pairs:
            raise ScenarioError(f"{path}: [variables.{variable}] needs a shift schedule with gear pair {pair}; the base "
                                f"scenario's has {pairs} pair(s)" if pairs else
                                f"{path}: [variables.{variable}] needs a base scenario with a shift schedule")
        if variable in STRUCTURAL:
            raise ScenarioError(f"{path}: [variables.{variable}] changes the gearset's structure (the schedule and "
                                "the gear tables are made for one gear count); not a design variable")
        if pair is None and variable not in sweepable():
            raise ScenarioError(f"{path}: [variables.{variable}] is not a design variable; allowed: "
                                f"{', '.join(sweepable())}, or upshift_kmh_<pair> (the full-fuel upshift speed of "
                                "a gear pair, 1 for 1-2)")
        reader = StrictTable(path, f"variables.{variable}", table, ScenarioError)
        lower, upper = bounds(reader)
        for key, value in (("lower", lower), ("upper", upper)):  # every point must be a valid value
            if pair is not None:
                if not 0.0 < value <= MAX_SHIFT_SPEED_KMH:
                    reader.fail(key, f"= {value:g}: must be in (0, {MAX_SHIFT_SPEED_KMH:g}] km/h")
            elif variable == "fuel_supply":
                if not 0.0 <= value <= 1.0:
                    reader.fail(key, f"= {value:g}: must be in [0, 1] (fuel_supply)")
            else:
                try:
                    PARAMETERS_BY_NAME[variable].check(value, f"{reader.where(key)}")
                except ValueError as error:
                    raise ScenarioError(str(error)) from None
        variables[variable] = (lower, upper)
    return Optimization(path, name, scenario_path, variables, objective, constraints, trials, seed, sampler, solver)


# -- Optuna ---------------------------------------------------------------------------------------
def _study(optimization: Optimization):
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    if optimization.sampler == "cmaes":
        sampler = optuna.samplers.CmaEsSampler(seed=optimization.seed, warn_independent_sampling=False)
    else:
        sampler = optuna.samplers.TPESampler(seed=optimization.seed,
                                             n_startup_trials=min(10, max(2, optimization.trials // 4)))
    return optuna.create_study(direction="minimize", sampler=sampler)


def _constraint_map(optimization: Optimization, violations: Sequence[float]) -> Dict[str, float]:
    """Optuna's constraint values (feasible where every one is <= 0), by the constraint's text, and
    "figures reached" (1 where the run never reaches a figure the study needs)."""
    names = [str(c) for c in optimization.constraints] + ["figures reached"]
    return {name: float(v) for name, v in zip(names, violations)}


def _distributions(optimization: Optimization) -> dict:
    """Optuna's distributions: whole numbers for integer parameters (gear_count), else floats."""
    from optuna.distributions import FloatDistribution, IntDistribution

    def distribution(name, lower, upper):
        spec = PARAMETERS_BY_NAME.get(name)
        if spec is not None and spec.integer:
            return IntDistribution(math.ceil(lower), math.floor(upper))
        return FloatDistribution(lower, upper)

    return {name: distribution(name, *bounds) for name, bounds in optimization.variables.items()}


# -- shift speeds as design variables -------------------------------------------------------------------
def _gear_pairs(scenario_path: Path) -> int:
    setup = load_scenario(scenario_path, require_fmus=False).transmission
    if setup is None:
        return 0
    from hdtc_physics.data import load_shift_schedule

    return len(load_shift_schedule(setup.schedule_file).upshift)


def scaled_schedule_text(schedule_file: Path, speeds: Dict[int, float]) -> str:
    """The shift schedule with gear pair k's up- and downshift rows scaled so that its upshift at
    the last (highest) fuel supply is `speeds[k]` km/h: the lines keep their shape over the fuel
    supply and their hysteresis."""
    document = read_toml(schedule_file, ScenarioError, "shift schedule")
    schedule = document["schedule"]
    for pair, speed in speeds.items():
        factor = speed / schedule["upshift_kmh"][pair - 1][-1]
        for key in ("upshift_kmh", "downshift_kmh"):
            schedule[key][pair - 1] = [value * factor for value in schedule[key][pair - 1]]
    lines = [f"# {schedule_file.name} with the full-fuel upshift speeds "
             + ", ".join(f"{pair}-{pair + 1}: {speed:.6g} km/h" for pair, speed in sorted(speeds.items()))
             + " (hdtc optimize)"]
    return "\n".join(lines + toml_lines(document)) + "\n"


def run_design_point(scenario_path: str, index: int, point: Dict[str, float], solver: str) -> dict:
    """One trial on a worker: model parameters as overrides, shift speeds as a scaled copy of the
    base scenario's schedule (in a temporary folder of the worker); the row of `sweep.run_point`."""
    speeds = {shift_pair(name): value for name, value in point.items() if shift_pair(name) is not None}
    if not speeds:
        return run_point(scenario_path, index, point, solver)
    import tempfile

    overrides = {name: value for name, value in point.items() if shift_pair(name) is None}
    with tempfile.TemporaryDirectory(prefix="hdtc_schedule_") as folder:
        schedule = Path(folder) / "schedule.toml"
        try:
            base = load_scenario(scenario_path, require_fmus=False).transmission.schedule_file
            schedule.write_text(scaled_schedule_text(base, speeds))
        except (ScenarioError, OSError) as error:
            return {"point": index, **point, "status": "failed", "error": " ".join(str(error).split())}
        row = run_point(scenario_path, index, {**overrides, "shift_schedule": str(schedule)}, solver)
    row.pop("shift_schedule", None)
    return {**row, **point, "key": point_key(point)}


def _missing(row: dict, figure: str) -> bool:
    value = row.get(figure)
    return value is None or value == "" or (isinstance(value, float) and math.isnan(value))


def _judged(optimization: Optimization, row: dict) -> dict:
    """The row with its objective, feasibility and total violation (each relative to its bound).

    A figure the run never reaches (no 0-100 km/h time: the car never gets to 100 km/h) breaks the
    design: its trial is infeasible, with a violation of 1 for each such figure (Optuna's constraint
    "figures reached"), and its objective is told to Optuna as +inf (the journal leaves it empty)."""
    if row["status"] != "ok":
        return {**row, "objective": "", "feasible": "", "violation": ""}
    needed = dict.fromkeys(list(optimization.objective) + [c.figure for c in optimization.constraints])
    unreached = [f for f in needed if _missing(row, f)]
    violations = [0.0 if _missing(row, c.figure) else c.violation(row) for c in optimization.constraints]
    violation = len(unreached) + sum(max(0.0, v) / max(abs(c.bound), 1e-12)
                                     for v, c in zip(violations, optimization.constraints))
    told = math.inf if any(_missing(row, f) for f in optimization.objective) else optimization.objective_of(row)
    if unreached:
        row = {**row, "error": f"never reaches {', '.join(unreached)}"}
    return {**row, "objective": told if math.isfinite(told) else "", "feasible": violation == 0.0,
            "violation": violation, "_violations": violations + [float(len(unreached))], "_told": told}


def _tell(study, optimization: Optimization, trial, row: dict) -> None:
    """Tell Optuna a finished trial: its objective (with its constraint violations), or that it failed."""
    from optuna.trial import TrialState

    if row["status"] != "ok" or (optimization.sampler == "cmaes" and not row["feasible"]):
        study.tell(trial, state=TrialState.FAIL)
        return
    for key, value in (_constraint_map(optimization, row["_violations"]) if optimization.sampler == "tpe"
                       else {}).items():
        trial.set_constraint(key, value)
    study.tell(trial, float(row["_told"]))


def check_trial(optimization: Optimization, row: dict) -> None:
    """The journal's check of a resumed trial (ValueError): its values numbers within their
    variables' bounds, its key theirs, and its objective, feasibility and violation those its
    figures give (a journal's point numbers may have gaps: trials unfinished at an interruption)."""
    values = typed_trial(row)
    params = {name: values[name] for name in optimization.variables}
    for name, value in params.items():
        lower, upper = optimization.variables[name]
        if not lower <= value <= upper:
            raise ValueError(f"{name} = {value!r} is outside the bounds {optimization.variables[name]}")
    check_row(row, params)
    judged = _judged(optimization, {**values, "status": row["status"]})
    for key in TRIAL_FIELDS:
        if str(judged[key]) != row[key]:
            raise ValueError(f"{key} = {row[key]!r}, but the trial's figures give {judged[key]!r}")


def _replay(study, optimization: Optimization, rows: Sequence[dict]) -> None:
    """The journaled trials (checked: `check_trial`), told again in their order, so that the
    sampler continues the study."""
    for row in rows:
        _replay_one(study, optimization, row)


def _replay_one(study, optimization: Optimization, row: dict) -> None:
    import optuna
    from optuna.trial import TrialState

    distributions = _distributions(optimization)
    values = typed_trial(row)
    params = {name: values[name] for name in optimization.variables}
    judged = _judged(optimization, {**values, "status": row["status"]})
    if row["status"] != "ok" or (optimization.sampler == "cmaes" and not judged["feasible"]):
        trial = optuna.trial.create_trial(state=TrialState.FAIL, params=params, distributions=distributions)
    else:
        trial = optuna.trial.create_trial(value=float(judged["_told"]), params=params, distributions=distributions,
                                          constraints=_constraint_map(optimization, judged["_violations"])
                                          if optimization.sampler == "tpe" else None)
    study.add_trial(trial)


# -- running ----------------------------------------------------------------------------------------
def fieldnames(optimization: Optimization) -> List[str]:
    return ["point", "key", *optimization.variables, "status", "error", *TRIAL_FIELDS, *FIGURES,
            "simulated_time", "wall_time", "steady_state_reached", "worker", "finished_at"]


@dataclass
class OptimizationResult:
    optimization: Optimization
    rows: List[dict]           # every trial, in trial order
    table: Path
    parquet: Path
    evaluate: Callable = None  # what ran each point (`run_design_point`, or a test's stand-in)
    summary: dict = None       # what `hdtc optimize --json` prints (`write_results`)

    @property
    def failed(self) -> List[dict]:
        return [r for r in self.rows if r["status"] != "ok"]

    @property
    def best(self) -> Optional[dict]:
        """The feasible trial with the least objective; None if no trial is feasible."""
        feasible = [r for r in self.rows if r["status"] == "ok" and r["feasible"] is True]
        return min(feasible, key=lambda r: float(r["objective"])) if feasible else None


def run_optimization(optimization: Optimization, out: Path, *, trials: Optional[int] = None,
                     scheduler: Optional[str] = None, workers: Optional[int] = None, resume: bool = False,
                     progress: bool = True, timeout: float = DEFAULT_TIMEOUT, plots: bool = True,
                     evaluate: Callable[[str, int, dict, str], dict] = None) -> OptimizationResult:
    """Run the study to `trials` evaluations in all (the file's budget by default) and write its
    results (`write_results`); returns every trial and the summary.

    `evaluate(scenario_path, index, point, solver)` runs one point on a worker (a sweep point by
    default) and returns its row: status, error and the figures."""
    if scheduler:
        check_address(scheduler)
    evaluate = evaluate or run_design_point
    out = Path(out)
    check_outputs(optimization, out)
    budget = trials or optimization.trials
    names = fieldnames(optimization)
    journal = Journal(out, optimization.name, names, optimization.digest(), partial(check_trial, optimization))
    if resume:
        journal.rows_to_resume()  # a journal of another study, or a changed one, is refused before anything starts
    with dask_client(scheduler, workers, timeout) as client:
        journal.lock()
        try:
            rows = journal.rows_to_resume() if resume else []
            budget = max(budget, len(rows))  # a smaller budget keeps every journaled trial and asks for none
            study = _study(optimization)
            _replay(study, optimization, rows)
            parallel = max(1, len(client.scheduler_info().get("workers", {})) or workers or 1)
            rows = _run_trials(optimization, journal, client, study, rows, budget, parallel, progress, evaluate)
            result = OptimizationResult(optimization, rows, journal.complete, out / f"{optimization.name}.parquet",
                                        evaluate)
            result.summary = write_results(result, journal, plots, stand_in=evaluate is not run_design_point)
            return result
        finally:
            journal.unlock()


def _run_trials(optimization, journal, client, study, rows, budget, parallel, progress, evaluate) -> List[dict]:
    """Ask, run and tell trials until `budget` are done in all, journaling each; every trial, in
    trial order. New trials are numbered on from the journal's highest."""
    from concurrent.futures import CancelledError

    from distributed import as_completed

    journal.start(rows)
    rows = [typed_trial(r) for r in rows]
    bar = progress_bar(progress, budget, len(rows), "trial", "optimize")
    distributions = _distributions(optimization)
    pending: Dict[object, Tuple[object, int, dict]] = {}
    next_point = max((r["point"] for r in rows), default=-1) + 1
    queue = as_completed()

    def ask_more():
        nonlocal next_point
        while len(rows) + len(pending) < budget and len(pending) < parallel:
            trial = study.ask(distributions)
            point = {name: trial.params[name] for name in optimization.variables}
            future = client.submit(evaluate, str(optimization.scenario_path), next_point, point,
                                   optimization.solver, pure=False)
            pending[future] = (trial, next_point, point)
            queue.add(future)
            next_point += 1

    try:
        ask_more()
        for future in queue:
            trial, index, point = pending.pop(future)
            try:
                result = future.result()
            except (CancelledError, OSError) as error:  # the scheduler or its connection went away
                raise ClusterError(f"lost the Dask cluster during trial {index} ({type(error).__name__}); the "
                                   f"journal {journal.partial} keeps the finished trials: --resume continues") from None
            row = _judged(optimization, {**result, **point, "point": index, "key": point_key(point),
                                         "finished_at": time.time()})
            _tell(study, optimization, trial, row)
            journal.append(row)
            rows.append(row)
            if bar is not None:
                bar.set_postfix(best=_best_text(rows))
                bar.update(1)
            interrupts.check()
            ask_more()
    finally:
        if bar is not None:
            bar.close()
        journal.close()
        for future in pending:
            future.cancel()
    return sorted((typed_trial({k: v for k, v in r.items() if not k.startswith("_")}) for r in rows),
                  key=lambda r: r["point"])


def output_names(optimization: Optimization) -> List[str]:
    """Every file a study writes in its folder (the tables, the optimum, the plots, the journal's)."""
    return [f"{optimization.name}{suffix}" for suffix in OUTPUT_SUFFIXES] + journal_names(optimization.name)


def check_outputs(optimization: Optimization, out: Path) -> None:
    """Refuse, before any work, a study whose results would overwrite one of its input files."""
    from ..core.files import check_output_file

    scenario = load_scenario(optimization.scenario_path, require_fmus=False)
    inputs = [optimization.path, optimization.scenario_path, scenario.data.path,
              scenario.data.parameters.full_load_curve_file, scenario.data.parameters.converter_file]
    if scenario.transmission is not None:
        inputs.append(scenario.transmission.schedule_file)
    for name in output_names(optimization):
        check_output_file(out / name, inputs=inputs, what="--out")


def typed_trial(row: dict) -> dict:
    """A journal row (strings) with numbers as floats and `feasible` as a boolean (None if failed)."""
    feasible = row.get("feasible")
    values = typed({k: v for k, v in row.items() if k != "feasible"})
    values["feasible"] = None if feasible in ("", None) else feasible in (True, "True")
    return values


def _best_text(rows) -> str:
    feasible = [float(r["objective"]) for r in rows if r["status"] == "ok" and r["feasible"] is True]
    return f"{min(feasible):.6g}" if feasible else "-"


# -- the optimum as a scenario file -------------------------------------------------------------------
PATH_KEYS = {"scenario": ("data", "engine_fmu", "vehicle_fmu"), "transmission": ("schedule", "shift_control_fmu")}


def best_scenario_text(optimization: Optimization, best: dict, folder: Path) -> str:
    """The base scenario with the optimum's values as its parameters, as a scenario file in `folder`
    (its paths made relative to there; the base's expected and paper figures left out)."""
    document = read_toml(optimization.scenario_path, ScenarioError, "scenario file")
    base_folder = optimization.scenario_path.parent

    def moved(value: str) -> str:
        return os.path.relpath((base_folder / value).resolve(), folder.resolve())

    for table, keys in PATH_KEYS.items():
        for key in keys:
            if isinstance(document.get(table, {}).get(key), str):
                document[table][key] = moved(document[table][key])
    parameters = document.setdefault("parameters", {})
    for key, value in list(parameters.items()):
        spec = PARAMETERS_BY_NAME.get(key)
        if spec is not None and spec.is_text and key.endswith("_file") and isinstance(value, str):
            parameters[key] = moved(value)
    for name in optimization.variables:
        gear = _gear_slot(name)
        if shift_pair(name) is not None:
            document["transmission"]["schedule"] = best_schedule_name(optimization)
        elif gear is not None and "gear_ratios" in document.get("transmission", {}):
            key, index = gear  # the gears of a [transmission] table are given there, not in [parameters]
            transmission = document["transmission"]
            if key not in transmission:
                base = load_scenario(optimization.scenario_path, require_fmus=False).model_parameters
                transmission[key] = [getattr(base, _gear_parameter("efficiency", k + 1))
                                     for k in range(len(transmission["gear_ratios"]))]
            transmission[key][index] = float(best[name])
        elif name == "fuel_supply":
            document.setdefault("inputs", {})["fuel_supply"] = float(best[name])
        else:
            parameters[name] = float(best[name])
    document.pop("expected", None)
    document.pop("paper", None)
    head = document.setdefault("scenario", {})
    head["name"] = f"{optimization.name}_best"
    head["description"] = (f"The optimum of {optimization.path.name} (trial {int(best['point'])}): "
                           f"{optimization.objective_text} = {float(best['objective']):.6g}")
    lines = [f"# Written by `hdtc optimize {optimization.path.name}`: the base scenario "
             f"{optimization.scenario_path.name} with the optimum's design values."]
    return "\n".join(lines + toml_lines(document)) + "\n"


def _gear_parameter(what: str, gear: int) -> str:
    """The model parameter of gear `gear`'s ratio or efficiency (gear 1: the planetary's)."""
    return f"planetary_{what}" if gear == 1 else f"gear_{what}_{gear}"


def _gear_slot(name: str) -> Optional[Tuple[str, int]]:
    """("gear_ratios" or "gear_efficiencies", index) of a gear parameter; None for others."""
    for what, key in (("ratio", "gear_ratios"), ("efficiency", "gear_efficiencies")):
        for gear in range(1, 7):
            if name == _gear_parameter(what, gear):
                return key, gear - 1
    return None


def best_schedule_name(optimization: Optimization) -> str:
    return f"{optimization.name}_best_schedule.toml"


def toml_lines(document: dict) -> List[str]:
    """TOML of a scenario document: tables of scalars and arrays, arrays of tables ([[events]])."""
    lines = []
    for name, table in document.items():
        if isinstance(table, list):
            for entry in table:
                lines += ["", f"[[{name}]]"] + [f"{k} = {_toml_value(v)}" for k, v in entry.items()]
        else:
            lines += ["", f"[{name}]"] + [f"{k} = {_toml_value(v)}" for k, v in table.items()]
    return lines


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(v)}" for k, v in value.items()) + " }"
    raise ValueError(f"cannot write {value!r} as TOML")


def figure_values(row: dict) -> Dict[str, float]:
    return {key: (None if row.get(key) in (None, "") or (isinstance(row[key], float) and math.isnan(row[key]))
                  else float(row[key])) for key in FIGURES}


def figure_unit(key: str) -> str:
    return QUANTITIES[key].unit


# -- the results ----------------------------------------------------------------------------------------
def _run(optimization: Optimization, scenario_path: Path, **overrides):
    from ..results.runs import cosimulate, solve

    scenario = load_scenario(scenario_path, **overrides)
    return cosimulate(scenario) if optimization.solver == "cosimulation" else solve(scenario)


def write_results(result: OptimizationResult, journal: Journal, plots: bool = True, stand_in: bool = False) -> dict:
    """The tables, the best design's scenario file, the plots, and what `hdtc optimize --json`
    prints (the best design, the base scenario's figures, the failures). Each file is staged and
    all are put in place with the table (`Journal.finish`, which also removes the previous study's
    optimum and plots this one does not replace): until then the previous results stay as they
    were. The base and the optimum are run again here (the plots need their series; the optimum's
    rerun is its staged scenario file's check). With a stand-in evaluation the base is evaluated
    by it too, and no runs or D(v) plot are made."""
    staged = StagedFiles()
    try:
        summary = _stage_results(result, journal.folder, staged, plots, stand_in)
        written = [Path(summary["files"][key]).name for key in ("scenario", "schedule") if key in summary["files"]]
        written += [Path(plot).name for plot in summary["files"].get("plots", [])]
        best = summary["best"]
        journal.finish({"trials": len(result.rows), "failed": len(result.failed),
                        "solver": result.optimization.solver, "optimization_file": str(result.optimization.path),
                        "best_point": None if best is None else best["trial"]}, staged, written)
    finally:
        staged.discard()
    return summary


def _stage_results(result: OptimizationResult, out: Path, staged: StagedFiles, plots: bool, stand_in: bool) -> dict:
    """`write_results`' files written to their `staged` places; the summary, naming where they go."""
    from . import optimize_plots

    optimization = result.optimization
    files = {"table": str(result.table), "parquet": str(result.parquet)}
    atomic_write(staged.stage(result.parquet), parquet_bytes(result.rows, fieldnames(optimization)))
    if stand_in:
        base_run = None
        base_figures = figure_values(run_point_stand_in(result, optimization))
    else:
        base_run = _run(optimization, optimization.scenario_path)
        base_figures = figure_values(base_run.metrics)
    base = {"objective": _objective_or_none(optimization, base_figures), "figures": base_figures}
    best_row = result.best
    best = None
    if best_row is not None:
        rerun = {}  # the optimum's rerun reads the staged schedule
        speeds = {shift_pair(n): float(best_row[n]) for n in optimization.variables if shift_pair(n) is not None}
        if speeds:
            base_schedule = load_scenario(optimization.scenario_path, require_fmus=False).transmission.schedule_file
            schedule_file = out / best_schedule_name(optimization)
            staged_schedule = staged.stage(schedule_file)
            atomic_write(staged_schedule, scaled_schedule_text(base_schedule, speeds).encode())
            rerun["shift_schedule"] = str(staged_schedule)
            files["schedule"] = str(schedule_file)
        scenario_file = out / f"{optimization.name}_best.toml"
        staged_scenario = staged.stage(scenario_file)
        atomic_write(staged_scenario, best_scenario_text(optimization, best_row, out).encode())
        best = {"parameters": {name: float(best_row[name]) for name in optimization.variables},
                "objective": float(best_row["objective"]), "figures": figure_values(best_row),
                "scenario": str(scenario_file), "trial": int(best_row["point"])}
        files["scenario"] = str(scenario_file)
    if plots and result.rows:
        design = {name: base_value(optimization, name) for name in optimization.variables}
        drawn = [out / f"{optimization.name}_{what}.png" for what in ("history", "variables")]
        optimize_plots.history_plot(optimization, result.rows, staged.stage(drawn[0]))
        optimize_plots.variables_plot(optimization, result.rows, best_row, design, staged.stage(drawn[1]))
        if best is not None and base_run is not None:
            best_run = _run(optimization, staged_scenario, **rerun)
            drawn.append(out / f"{optimization.name}_dynamic_factor.png")
            optimize_plots.dynamic_factor_plot(optimization, base_run, best_run, staged.stage(drawn[-1]))
        files["plots"] = [str(path) for path in drawn]
    return {"best": best, "base": base, "evaluations": len(result.rows), "failed": len(result.failed),
            "failures": [{"trial": int(row["point"]), "error": row["error"]} for row in result.failed],
            "objective": optimization.objective_text, "constraints": [str(c) for c in optimization.constraints],
            "files": files}


def run_point_stand_in(result: OptimizationResult, optimization: Optimization) -> dict:
    """The base scenario by the stand-in evaluation of a test: the study's own rows carry it as
    point -1 of the design values the base has."""
    evaluate = result.evaluate
    return evaluate(str(optimization.scenario_path), -1, {n: base_value(optimization, n)
                                                        for n in optimization.variables}, optimization.solver)


def base_value(optimization: Optimization, name: str) -> float:
    """The base scenario's value of a design variable (a shift speed in km/h)."""
    scenario = load_scenario(optimization.scenario_path, require_fmus=False)
    pair = shift_pair(name)
    if pair is not None:
        from hdtc_physics.data import load_shift_schedule

        return load_shift_schedule(scenario.transmission.schedule_file).upshift[pair - 1][-1] * 3.6
    return scenario.run.fuel_supply if name == "fuel_supply" else float(getattr(scenario.model_parameters, name))


def _objective_or_none(optimization: Optimization, figures: Dict[str, Optional[float]]) -> Optional[float]:
    if any(figures.get(f) is None for f in optimization.objective):
        return None
    return optimization.objective_of(figures)
