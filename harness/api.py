"""The Python API (`import hdtc`): everything the command line does, as functions (docs/api.md).

    import hdtc
    run = hdtc.cosimulate("scenarios/paper/fuel100_im1.5.toml", communication_step=0.1)
    run.metrics["dynamic_factor_max"], run.series.head(), run.plot_dynamic_factor()

Scenarios are given as a path or a loaded `Scenario`; keyword overrides (`hdtc.load_scenario`'s,
see `overridable()`) change its values with the file's own checks. Failures raise the
exceptions of `hdtc.errors` (and the physics package's `DataError`/`ParameterError` for bad
data), each with a one-line message.
"""
from pathlib import Path
from typing import List, Optional, Sequence, Union

from .core.errors import FmuFileError, ScenarioError, one_line
from .core.project import PAPER_DATA
from .results.run import Run
from .scenarios.scenario import Scenario, load_scenario, overridable

PathLike = Union[str, Path]
__all__ = ["load_scenario", "overridable", "scenario_files", "cosimulate", "reference", "paper", "paper_cases", "sweep",
           "optimize", "regress",
           "regen", "check", "build", "export", "match", "j643", "coupling_study", "libcosim"]


def _scenario(scenario: Union[Scenario, PathLike], overrides: dict) -> Scenario:
    if isinstance(scenario, Scenario):
        if not overrides:
            return scenario
        return load_scenario(scenario.path, **{**scenario.overrides, **overrides})
    return load_scenario(scenario, **overrides)


def cosimulate(scenario: Union[Scenario, PathLike], *, progress: bool = False, **overrides) -> Run:
    """Co-simulate a scenario through the FMUs; returns its `Run` (check `.complete`)."""
    from .results.runs import cosimulate as run_cosimulation

    return run_cosimulation(_scenario(scenario, overrides), progress=progress)


def reference(scenario: Union[Scenario, PathLike], *, method: str = "LSODA", rtol: float = 1e-10,
              atol: float = 1e-9, progress: bool = False, **overrides) -> Run:
    """Solve a scenario with the monolithic reference (scipy `solve_ivp`)."""
    from .results.runs import solve

    return solve(_scenario(scenario, overrides), progress=progress, method=method, rtol=rtol, atol=atol)


def paper_cases(progress: bool = False, out=None, **overrides):
    """The paper's six cases, co-simulated and by the reference: [(scenario, cosim Run, reference Run)];
    `overrides` (communication_step, or tolerance for adaptive steps) set the co-simulation's coupling."""
    from .studies.paper import run_paper_cases

    return run_paper_cases(progress=progress, out=out, **overrides)


def paper(progress: bool = False, cases=None):
    """The paper's Table 5 beside the reference and the co-simulation, as a DataFrame (of the
    `cases` from `paper_cases()`, or of a new run of them)."""
    from .studies.paper import comparison_frame

    return comparison_frame(cases if cases is not None else paper_cases(progress=progress))


def sweep(sweep_file: PathLike, out: PathLike = "out/sweeps", *, solver: str = "cosimulation",
          scheduler: Optional[str] = None, workers: Optional[int] = None, resume: bool = False,
          max_points: Optional[int] = None, timeout: Optional[float] = None, progress: bool = False,
          plots: bool = True):
    """Run a design sweep on Dask; its table as a DataFrame (`.attrs`: files written, failed points)."""
    import pandas

    from .studies.cluster import DEFAULT_TIMEOUT
    from .studies.sweep import DEFAULT_MAX_POINTS, load_sweep, run_sweep, typed

    definition = load_sweep(sweep_file, max_points=max_points or DEFAULT_MAX_POINTS)
    result = run_sweep(definition, Path(out), solver=solver, scheduler=scheduler, workers=workers,
                       resume=resume, progress=progress, timeout=timeout or DEFAULT_TIMEOUT, plots=plots)
    files = {"table": str(result.table), "parquet": str(result.parquet)}
    if plots:
        files["plots"] = [str(p) for p in result.plots]
    frame = pandas.DataFrame([typed(r) for r in result.rows])
    frame.attrs.update(name=definition.name, files=files, failed=len(result.failed), points=len(result.rows))
    return frame


def optimize(optimization_file: PathLike, out: PathLike = "out/optimize", *, trials: Optional[int] = None,
             scheduler: Optional[str] = None, workers: Optional[int] = None, resume: bool = False,
             timeout: Optional[float] = None, progress: bool = False, plots: bool = True, evaluate=None) -> dict:
    """Optimise a design with Optuna on Dask (docs/optimize.md). Returns the summary `hdtc optimize
    --json` prints: best (parameters, objective, figures, scenario file), base, evaluations,
    failed, failures (trial and error), and the files written. `evaluate` replaces the point
    runner (a stand-in, for tests)."""
    from .studies.cluster import DEFAULT_TIMEOUT
    from .studies.optimize import load_optimization, run_optimization

    definition = load_optimization(optimization_file)
    return run_optimization(definition, Path(out), trials=trials, scheduler=scheduler, workers=workers, resume=resume,
                            progress=progress, timeout=timeout or DEFAULT_TIMEOUT, plots=plots,
                            evaluate=evaluate).summary


def scenario_files(paths: Optional[Sequence[PathLike]] = None) -> List[Path]:
    """The scenario files named by `paths` (a folder stands for the scenario files under it), or
    every one under ./scenarios; ScenarioError if there are none."""
    from .studies.regression import scenario_files as files_under

    folders = [Path(p) for p in paths] if paths else [Path.cwd() / "scenarios"]
    found = []
    for path in folders:
        found += files_under(path) if (path.is_dir() or not paths) else [path]
    if not found:
        raise ScenarioError(f"no scenario files in {', '.join(str(p) for p in folders)}")
    return found


def regress(paths: Optional[Sequence[PathLike]] = None, *, progress: bool = False, results: Optional[PathLike] = None,
            plots: bool = True, **overrides):
    """Co-simulate scenarios (default: ./scenarios) and compare with their expected metrics: a list
    of `Check`s; with `results`, each run's folder is written there too."""
    from .studies.regression import load_unique, regress as run_regression

    return run_regression(load_unique(scenario_files(paths), **overrides), progress=progress,
                          results=Path(results) if results else None, plots=plots)


def regen(paths: Sequence[PathLike], out=print) -> None:
    """Rewrite each scenario's [expected] metrics from the monolithic reference."""
    from .studies.regression import load_unique, regenerate

    for scenario in load_unique([Path(p) for p in paths]):
        regenerate(scenario, out=out)


def check(paths: Optional[Sequence[PathLike]] = None):
    """Validate scenarios (default: ./scenarios), their data and FMUs, without running."""
    from .studies.checks import check_files

    return check_files(scenario_files(paths))


def build(out: Optional[PathLike] = None, *, container: bool = False, validate: bool = True, log=print) -> List[Path]:
    """Build (and validate) Engine.fmu, Vehicle.fmu and ShiftControl.fmu, and with `container`
    Powertrain.fmu (Engine and Vehicle) and AutomaticPowertrain.fmu (all three)."""
    from .fmu.build import BUILD_DIR, build_all, build_container

    folder = Path(out) if out else BUILD_DIR
    built = build_all(folder, validate=validate, out=log)
    if container:
        built.append(build_container(folder))
        log(f"built {built[-1]} (Engine and Vehicle in one container FMU)")
        built.append(build_container(folder, name="AutomaticPowertrain"))
        log(f"built {built[-1]} (Engine, Vehicle and ShiftControl in one container FMU)")
    return built


def export(scenario: Union[Scenario, PathLike], form: str, out: PathLike, **overrides) -> List[Path]:
    """Write a scenario as an SSP or OSP system structure."""
    from .interop.export import export as write_export

    return write_export(_scenario(scenario, overrides), form, Path(out))


def match(data: PathLike = PAPER_DATA, fractions: Sequence[float] = (0.75, 0.8, 0.85), fuel: float = 1.0):
    """Reducer ratios for target stall speeds (eq. 56): (data set, [MatchPoint])."""
    from hdtc_physics.data import load_powertrain

    from .studies.matching import match as match_points

    loaded = load_powertrain(data)
    return loaded, match_points(loaded, fractions, fuel)


def j643(converter: PathLike, out: PathLike, *, diameter: float, density: float, unit: str = "rpm/sqrt(N.m)",
         speed_ratio_step: float = 0.05) -> int:
    """Write a λ-form converter characteristic as SAE J643 test data; returns the number of rows.
    The file is replaced only once the new one has loaded back."""
    from .studies.j643 import write_j643

    return write_j643(Path(converter), Path(out), diameter=diameter, density=density, unit=unit,
                      speed_ratio_step=speed_ratio_step)


def shift_map(data: PathLike, out: PathLike, *, gear_ratios: Optional[Sequence[float]] = None,
              gear_efficiencies: Optional[Sequence[float]] = None,
              fuel_supplies: Sequence[float] = (0.25, 0.5, 0.75, 1.0), downshift_fraction: float = 0.8,
              plot: Optional[PathLike] = None):
    """The acceleration-optimal shift schedule of a data set (its gears, or `gear_ratios`), written
    to `out` as a schedule file (replaced only once the new one loads) and drawn to `plot`."""
    from .studies.shift_map import write_shift_map

    return write_shift_map(Path(data), Path(out), ratios=gear_ratios, efficiencies=gear_efficiencies,
                           fuel_supplies=fuel_supplies, downshift_fraction=downshift_fraction,
                           plot=None if plot is None else Path(plot))


def coupling_study(scenario: PathLike, steps: Sequence[float], repeats: int = 3, out=print) -> List[dict]:
    """Metric error against communication step for each coupling scheme."""
    from .studies.coupling_study import coupling_study as study

    return study(Path(scenario), steps=steps, repeats=repeats, out=out)


def libcosim(system: PathLike, kind: str, step: float, stop: float, out: PathLike) -> Path:
    """Run an exported OSP or SSP system in libcosim; its vehicle trace as CSV in `out`."""
    import numpy as np

    from .core.files import atomic_write
    from .interop.libcosim_run import run
    from .results.files import series_csv

    system = Path(system)
    if not system.exists():
        raise ScenarioError(f"{system}: no such system structure")
    if kind == "osp" and not (system / "OspSystemStructure.xml").is_file():
        raise ScenarioError(f"{system}: no OspSystemStructure.xml in this folder (--kind osp wants the folder)")
    if kind == "ssp" and not (system.is_dir() or system.suffix in (".ssp", ".ssd")) or (
            system.exists() and not system.is_dir() and not system.is_file()):
        raise ScenarioError(f"{system}: not an SSP system (a .ssp or .ssd file, or a folder with SystemStructure.ssd)")
    if step > stop:
        raise ScenarioError(f"--step {step:g} s is longer than --stop {stop:g} s")
    try:
        trace = run(system, kind, step, stop)
    except AssertionError as error:  # libcosimpy reports every failure by assert
        raise FmuFileError(f"{system}: libcosim cannot run this system: {one_line(error)}") from None
    return atomic_write(Path(out), series_csv({k: np.asarray(v) for k, v in trace.items()}))

