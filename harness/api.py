"""The Python API (`import hdtc`): everything the command line does, as functions (docs/api.md).

    import hdtc
    run = hdtc.cosimulate("scenarios/paper/fuel100_im1.5.toml", communication_step=0.1)
    run.metrics["dynamic_factor_max"], run.series.head(), run.plot_dynamic_factor()

Scenarios are given as a path or a loaded `Scenario`; keyword overrides (`hdtc.load_scenario`'s,
see `overridable()`) change its values with the file's own checks. Failures raise the
exceptions of `hdtc.errors` (and the physics package's `DataError`/`ParameterError` for bad
data), each with a one-line message. Every argument is checked before any work starts, with the
command line's ranges (`core.arguments`): a wrong type raises `ArgumentTypeError` (a TypeError),
a bad value `ArgumentError` (a ValueError), naming the argument and what it accepts.
"""
from pathlib import Path
from typing import List, Optional, Sequence, Union

from .core import arguments
from .core.errors import ArgumentError, ArgumentTypeError, FmuFileError, ScenarioError, one_line
from .core.project import PAPER_DATA
from .results.run import Run
from .scenarios.scenario import OVERRIDE_KEYS, Scenario, load_scenario, overridable

PathLike = Union[str, Path]
__all__ = ["load_scenario", "overridable", "scenario_files", "cosimulate", "reference", "paper", "paper_cases", "sweep",
           "optimize", "regress", "regen", "check", "build", "export", "match", "j643", "shift_map", "coupling_study",
           "libcosim"]
COUPLING_OVERRIDES = tuple(sorted(k for k, (table, _) in OVERRIDE_KEYS.items() if table == "coupling"))


def _scenario(scenario: Union[Scenario, PathLike], overrides: dict) -> Scenario:
    if isinstance(scenario, Scenario):
        if not overrides:
            return scenario
        return load_scenario(scenario.path, **{**scenario.overrides, **overrides})
    return load_scenario(arguments.path("scenario", scenario), **overrides)


def _cluster_options(scheduler, workers, timeout, resume, progress) -> dict:
    """The options sweeps and optimisations share, checked (the scheduler's address too) before
    any cluster starts: a local cluster of workers=-1 would never start."""
    from .studies.cluster import DEFAULT_TIMEOUT, check_address

    if scheduler is not None:
        if not isinstance(scheduler, str):
            raise ArgumentTypeError(f"scheduler = {arguments.shown(scheduler)}: must be a Dask scheduler's address, "
                                    f"tcp://HOST:PORT, or None, not {type(scheduler).__name__}")
        check_address(scheduler)
    timeout = arguments.TIMEOUT.check("timeout", timeout, optional=True)
    return dict(scheduler=scheduler, workers=arguments.WORKERS.check("workers", workers, optional=True),
                timeout=DEFAULT_TIMEOUT if timeout is None else timeout, resume=arguments.flag("resume", resume),
                progress=arguments.flag("progress", progress))


def cosimulate(scenario: Union[Scenario, PathLike], *, progress: bool = False, **overrides) -> Run:
    """Co-simulate a scenario through the FMUs; returns its `Run` (check `.complete`)."""
    from .results.runs import cosimulate as run_cosimulation

    progress = arguments.flag("progress", progress)
    return run_cosimulation(_scenario(scenario, overrides), progress=progress)


def reference(scenario: Union[Scenario, PathLike], *, method: str = "LSODA", rtol: float = 1e-10,
              atol: float = 1e-9, progress: bool = False, **overrides) -> Run:
    """Solve a scenario with the monolithic reference (scipy `solve_ivp`)."""
    from .results.runs import solve

    options = dict(method=arguments.choice("method", method, arguments.REFERENCE_METHODS),
                   rtol=arguments.RTOL.check("rtol", rtol), atol=arguments.ATOL.check("atol", atol),
                   progress=arguments.flag("progress", progress))
    return solve(_scenario(scenario, overrides), **options)


def paper_cases(progress: bool = False, out=None, **overrides):
    """The paper's six cases, co-simulated and by the reference: [(scenario, cosim Run, reference Run)];
    `overrides` (communication_step, or tolerance for adaptive steps) set the co-simulation's coupling."""
    from .studies.paper import run_paper_cases

    progress, out = arguments.flag("progress", progress), arguments.function("out", out, optional=True)
    for keyword in overrides:  # the reference solves each case as its file has it
        if keyword not in COUPLING_OVERRIDES:
            raise ArgumentTypeError(f"paper_cases: {keyword!r} is not a coupling setting; the overrides set the "
                                    f"co-simulation's coupling: {', '.join(COUPLING_OVERRIDES)}")
    return run_paper_cases(progress=progress, out=out, **overrides)


def _are_paper_cases(cases) -> bool:
    """Whether `cases` is a list of (Scenario, Run, Run), as `paper_cases()` returns."""
    return isinstance(cases, list) and all(
        isinstance(case, tuple) and len(case) == 3 and isinstance(case[0], Scenario)
        and all(isinstance(run, Run) for run in case[1:]) for case in cases)


def paper(progress: bool = False, cases=None):
    """The paper's Table 5 beside the reference and the co-simulation, as a DataFrame (of the
    `cases` from `paper_cases()`, or of a new run of them)."""
    from .studies.paper import comparison_frame

    progress = arguments.flag("progress", progress)
    if cases is not None and not _are_paper_cases(cases):
        raise ArgumentTypeError(f"cases = {arguments.shown(cases)}: must be what paper_cases() returns, "
                                "[(Scenario, co-simulation Run, reference Run)], or None")
    return comparison_frame(cases if cases is not None else paper_cases(progress=progress))


def sweep(sweep_file: PathLike, out: PathLike = "out/sweeps", *, solver: str = "cosimulation",
          scheduler: Optional[str] = None, workers: Optional[int] = None, resume: bool = False,
          max_points: Optional[int] = None, timeout: Optional[float] = None, progress: bool = False,
          plots: bool = True):
    """Run a design sweep on Dask; its table as a DataFrame (`.attrs`: files written, failed points)."""
    import pandas

    from .studies.journal import typed
    from .studies.sweep import DEFAULT_MAX_POINTS, load_sweep, run_sweep

    sweep_file, out = arguments.path("sweep_file", sweep_file), arguments.path("out", out)
    solver = arguments.choice("solver", solver, arguments.SOLVERS)
    max_points = arguments.MAX_POINTS.check("max_points", max_points, optional=True)
    options, plots = _cluster_options(scheduler, workers, timeout, resume, progress), arguments.flag("plots", plots)
    definition = load_sweep(sweep_file, max_points=max_points or DEFAULT_MAX_POINTS)
    result = run_sweep(definition, out, solver=solver, plots=plots, **options)
    files = {"table": str(result.table), "parquet": str(result.parquet)}
    if plots:
        files["plots"] = [str(p) for p in result.plots]
    frame = pandas.DataFrame([typed(r) for r in result.rows])
    frame.attrs.update(name=definition.name, files=files, failed=len(result.failed), points=len(result.rows),
                       ran=result.ran)
    return frame


def optimize(optimization_file: PathLike, out: PathLike = "out/optimize", *, trials: Optional[int] = None,
             scheduler: Optional[str] = None, workers: Optional[int] = None, resume: bool = False,
             timeout: Optional[float] = None, progress: bool = False, plots: bool = True, evaluate=None) -> dict:
    """Optimise a design with Optuna on Dask (docs/optimize.md). Returns the summary `hdtc optimize
    --json` prints: best (parameters, objective, figures, scenario file), base, evaluations,
    failed, failures (trial and error), and the files written. `evaluate` replaces the point
    runner (a stand-in, for tests)."""
    from .studies.optimize import load_optimization, run_optimization

    optimization_file, out = arguments.path("optimization_file", optimization_file), arguments.path("out", out)
    trials = arguments.TRIALS.check("trials", trials, optional=True)
    evaluate = arguments.function("evaluate", evaluate, optional=True)
    options, plots = _cluster_options(scheduler, workers, timeout, resume, progress), arguments.flag("plots", plots)
    definition = load_optimization(optimization_file)
    return run_optimization(definition, out, trials=trials, plots=plots, evaluate=evaluate, **options).summary


def scenario_files(paths: Optional[Union[PathLike, Sequence[PathLike]]] = None) -> List[Path]:
    """The scenario files named by `paths` (a path, or a sequence of them; a folder stands for the
    scenario files under it), or every one under ./scenarios; ScenarioError if there are none."""
    from .studies.regression import scenario_files as files_under

    given = [] if paths is None else arguments.paths("paths", paths)
    folders = given or [Path.cwd() / "scenarios"]
    found = []
    for path in folders:
        found += files_under(path) if (path.is_dir() or not given) else [path]
    if not found:
        raise ScenarioError(f"no scenario files in {', '.join(str(p) for p in folders)}")
    return found


def regress(paths: Optional[Union[PathLike, Sequence[PathLike]]] = None, *, progress: bool = False,
            results: Optional[PathLike] = None, plots: bool = True, **overrides):
    """Co-simulate scenarios (default: ./scenarios) and compare with their expected metrics: a list
    of `Check`s; with `results`, each run's folder is written there too."""
    from .studies.regression import load_unique, regress as run_regression

    progress, plots = arguments.flag("progress", progress), arguments.flag("plots", plots)
    results = arguments.path("results", results, optional=True)
    return run_regression(load_unique(scenario_files(paths), **overrides), progress=progress, results=results,
                          plots=plots)


def regen(paths: Union[PathLike, Sequence[PathLike]], out=print) -> None:
    """Rewrite each scenario's [expected] metrics from the monolithic reference."""
    from .studies.regression import load_unique, regenerate

    files, out = arguments.paths("paths", paths, required=True), arguments.function("out", out)
    for scenario in load_unique(files):
        regenerate(scenario, out=out)


def check(paths: Optional[Union[PathLike, Sequence[PathLike]]] = None, data_only: bool = False, **overrides):
    """Validate scenarios (default: ./scenarios), their data and FMUs (with `data_only`, not the
    FMUs), without running; with `overrides` (the coupling of `hdtc check --step/--tolerance`)
    applied as `load_scenario` does."""
    from .studies.checks import check_files

    return check_files(scenario_files(paths), arguments.flag("data_only", data_only), **overrides)


def build(out: Optional[PathLike] = None, *, container: bool = False, validate: bool = True, log=print) -> List[Path]:
    """Build (and validate) Engine.fmu, Vehicle.fmu and ShiftControl.fmu, and with `container`
    Powertrain.fmu (Engine and Vehicle) and AutomaticPowertrain.fmu (all three)."""
    from .fmu.build import BUILD_DIR, build_all, build_container

    folder = arguments.path("out", out, optional=True) or BUILD_DIR
    container, validate = arguments.flag("container", container), arguments.flag("validate", validate)
    log = arguments.function("log", log)
    built = build_all(folder, validate=validate, out=log)
    if container:
        built.append(build_container(folder))
        log(f"built {built[-1]} (Engine and Vehicle in one container FMU)")
        built.append(build_container(folder, name="AutomaticPowertrain"))
        log(f"built {built[-1]} (Engine, Vehicle and ShiftControl in one container FMU)")
    return built


def export(scenario: Union[Scenario, PathLike], form: str, out: PathLike, note: Optional[str] = None,
           **overrides) -> List[Path]:
    """Write a scenario as an SSP or OSP system structure, with `note` in its description (default:
    the coupling error a fixed-step Jacobi host should expect at its step, `host_coupling_note`)."""
    from .interop.export import export as write_export

    form, out = arguments.choice("form", form, arguments.FORMATS), arguments.path("out", out)
    return write_export(_scenario(scenario, overrides), form, out, note)


def match(data: PathLike = PAPER_DATA, fractions: Sequence[float] = (0.75, 0.8, 0.85), fuel: float = 1.0):
    """Reducer ratios for target stall speeds (eq. 56): (data set, [MatchPoint])."""
    from hdtc_physics.data import load_powertrain

    from .studies.matching import match as match_points

    data = arguments.path("data", data)
    fractions = arguments.numbers_of("fractions", fractions, arguments.SPEED_FRACTION)
    fuel = arguments.FUEL.check("fuel", fuel)
    loaded = load_powertrain(data)
    return loaded, match_points(loaded, fractions, fuel)


def j643(converter: PathLike, out: PathLike, *, diameter: float, density: float, unit: str = "rpm/sqrt(N.m)",
         speed_ratio_step: float = 0.05) -> int:
    """Write a λ-form converter characteristic as SAE J643 test data; returns the number of rows.
    The file is replaced only once the new one has loaded back."""
    from hdtc_physics.converter import CAPACITY_FACTOR_UNITS

    from .studies.j643 import write_j643

    converter, out = arguments.path("converter", converter), arguments.path("out", out)
    return write_j643(converter, out, diameter=arguments.DIAMETER.check("diameter", diameter),
                      density=arguments.DENSITY.check("density", density),
                      unit=arguments.choice("unit", unit, CAPACITY_FACTOR_UNITS),
                      speed_ratio_step=arguments.SPEED_RATIO_STEP.check("speed_ratio_step", speed_ratio_step))


def shift_map(data: PathLike, out: PathLike, *, gear_ratios: Optional[Sequence[float]] = None,
              gear_efficiencies: Optional[Sequence[float]] = None,
              fuel_supplies: Sequence[float] = (0.25, 0.5, 0.75, 1.0), downshift_fraction: float = 0.8,
              plot: Optional[PathLike] = None):
    """The acceleration-optimal shift schedule of a data set (its gears, or `gear_ratios`), written
    to `out` as a schedule file (replaced only once the new one loads) and drawn to `plot`."""
    from hdtc_physics.parameters import MAX_GEARS

    from .studies.shift_map import write_shift_map

    data, out = arguments.path("data", data), arguments.path("out", out)
    plot = arguments.path("plot", plot, optional=True)
    if gear_ratios is not None:
        gear_ratios = arguments.numbers_of("gear_ratios", gear_ratios, arguments.GEAR_RATIO, 2, MAX_GEARS)
    if gear_efficiencies is not None:
        if gear_ratios is None:
            raise ArgumentError("gear_efficiencies: given without gear_ratios; the efficiencies are those of the "
                                "gears given (the data file's gearset has its own)")
        gear_efficiencies = arguments.numbers_of("gear_efficiencies", gear_efficiencies, arguments.GEAR_EFFICIENCY,
                                                 len(gear_ratios), len(gear_ratios))  # one for each gear
    fuel_supplies = arguments.numbers_of("fuel_supplies", fuel_supplies, arguments.FUEL)
    downshift_fraction = arguments.DOWNSHIFT_FRACTION.check("downshift_fraction", downshift_fraction)
    return write_shift_map(data, out, ratios=gear_ratios, efficiencies=gear_efficiencies,
                           fuel_supplies=fuel_supplies, downshift_fraction=downshift_fraction, plot=plot)


def coupling_study(scenario: PathLike, steps: Sequence[float], repeats: int = 3, out=print) -> List[dict]:
    """Metric error against communication step for each coupling scheme."""
    from .studies.coupling_study import coupling_study as study

    scenario = arguments.path("scenario", scenario)
    steps = arguments.numbers_of("steps", steps, arguments.STUDY_STEP)
    repeats, out = arguments.REPEATS.check("repeats", repeats), arguments.function("out", out)
    return study(scenario, steps=steps, repeats=repeats, out=out)


def libcosim(system: PathLike, kind: str, step: float, stop: float, out: PathLike) -> Path:
    """Run an exported OSP or SSP system in libcosim; its vehicle trace as CSV in `out`."""
    import numpy as np

    from .core.files import atomic_write
    from .interop.libcosim_run import run
    from .results.files import series_csv

    system, out = arguments.path("system", system), arguments.path("out", out)
    kind = arguments.choice("kind", kind, arguments.FORMATS)
    step, stop = arguments.LIBCOSIM_STEP.check("step", step), arguments.LIBCOSIM_STOP.check("stop", stop)
    if step > stop:
        raise ArgumentError(f"--step {step:g} s is longer than --stop {stop:g} s")
    if not system.exists():
        raise ScenarioError(f"{system}: no such system structure")
    if kind == "osp" and not (system / "OspSystemStructure.xml").is_file():
        raise ScenarioError(f"{system}: no OspSystemStructure.xml in this folder (--kind osp wants the folder)")
    if kind == "ssp" and not (system.is_dir() or system.suffix in (".ssp", ".ssd")) or (
            system.exists() and not system.is_dir() and not system.is_file()):
        raise ScenarioError(f"{system}: not an SSP system (a .ssp or .ssd file, or a folder with SystemStructure.ssd)")
    try:
        trace = run(system, kind, step, stop)
    except AssertionError as error:  # libcosimpy reports every failure by assert
        raise FmuFileError(f"{system}: libcosim cannot run this system: {one_line(error)}") from None
    return atomic_write(out, series_csv({k: np.asarray(v) for k, v in trace.items()}))
