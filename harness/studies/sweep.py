"""Design-space sweeps on Dask: one co-simulation (or reference solve) per point (docs/sweeps.md).

A sweep file names a base scenario and the parameters to vary:

    [sweep]
    name = "reducer_and_diameter"
    scenario = "../paper/fuel100_im1.5.toml"
    method = "grid"                 # "grid" (every combination), "list" (zipped), "latin-hypercube"
    samples = 20                    # latin-hypercube only
    seed = 1                        # latin-hypercube only

    [parameters.reducer_ratio]      # any numeric model parameter, or fuel_supply
    values = [0.30, 0.35, 0.40]     # grid/list; or start, stop, count (grid); lower, upper (LHS)

Everything is checked when the file loads: the base scenario, the names and types of the values,
the number of points (at most `DEFAULT_MAX_POINTS` unless allowed). Points run as Dask tasks on
a local cluster of one worker process per core or on an existing scheduler; each worker process
extracts (or, where the FMU files are missing, builds) the FMUs once and reuses them. Every
finished point goes to the journal at once (`journal.Journal`), so a stopped sweep resumes with
the missing points only; a point that fails (an invalid value, an FMU error) is recorded with
its message and the others go on.
"""
import hashlib
import itertools
import json
import math
import os
import time
from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple

from hdtc_physics.outputs import METRIC_KEYS
from hdtc_physics.parameters import PARAMETERS_BY_NAME
from hdtc_physics.tomlfile import MISSING, StrictTable, read_toml

from ..core import interrupts
from ..core.errors import HdtcError, ScenarioError
from ..core.files import StagedFiles, atomic_write, resolved, safe_name_problem
from ..scenarios.scenario import Scenario, kind_hint, load_scenario
from .cluster import DEFAULT_TIMEOUT, check_address, dask_client
from .journal import Journal, typed

METHODS = ("grid", "list", "latin-hypercube")
INPUT_PARAMETERS = ("fuel_supply",)  # run inputs that can be swept besides the model parameters
DEFAULT_MAX_POINTS = 2000
DEFAULT_PLOTS = ("dynamic_factor_max", "speed_at_dynamic_factor_max", "max_speed")
FIGURES = METRIC_KEYS + ("locked_time_share",)  # what each point reports, and the plots can show
RESULT_FIELDS = ("point", "key", "status", "error") + FIGURES + (
    "simulated_time", "wall_time", "steady_state_reached", "worker", "finished_at")


def sweepable() -> List[str]:
    return sorted(n for n, s in PARAMETERS_BY_NAME.items()
                  if not s.is_text and s.section != "initial_state") + list(INPUT_PARAMETERS)


@dataclass(frozen=True)
class Sweep:
    path: Path
    name: str
    scenario_path: Path
    method: str
    parameters: Dict[str, tuple]  # name → values (grid/list), or (lower, upper) for LHS
    samples: int
    seed: int
    plots: Tuple[str, ...] = DEFAULT_PLOTS  # the metrics the plots show

    @property
    def size(self) -> int:
        if self.method == "grid":
            return math.prod(len(v) for v in self.parameters.values())
        if self.method == "list":
            return len(next(iter(self.parameters.values())))
        return self.samples

    def points(self) -> List[Dict[str, float]]:
        """The points of the sweep, in a fixed order."""
        names = list(self.parameters)
        if self.method == "grid":
            return [dict(zip(names, combination)) for combination in itertools.product(*self.parameters.values())]
        if self.method == "list":
            return [dict(zip(names, values)) for values in zip(*self.parameters.values())]
        return latin_hypercube(self.parameters, self.samples, self.seed)

    def digest(self, solver: str) -> str:
        """What the results depend on: the definition, the solver, the base scenario and data files."""
        return study_digest({"method": self.method, "parameters": {k: list(v) for k, v in self.parameters.items()},
                             "samples": self.samples, "seed": self.seed, "solver": solver}, self.scenario_path)


def study_digest(content: dict, scenario_path: Path) -> str:
    """The digest of a study (sweep or optimisation): its definition `content` and the base
    scenario's files (the scenario, its data set and curve files, its shift schedule)."""
    scenario = load_scenario(scenario_path, require_fmus=False)
    digest = hashlib.sha256(json.dumps(content, sort_keys=True).encode())
    schedule = () if scenario.transmission is None else (scenario.transmission.schedule_file,)
    for path in (scenario_path, scenario.data.path, scenario.data.parameters.full_load_curve_file,
                 scenario.data.parameters.converter_file, *schedule):
        digest.update(Path(path).read_bytes())
    return digest.hexdigest()


def latin_hypercube(bounds: Dict[str, tuple], samples: int, seed: int) -> List[Dict[str, float]]:
    """`samples` points, one in each of `samples` equal strata of every parameter (scipy's LHS)."""
    from scipy.stats import qmc

    unit = qmc.LatinHypercube(d=len(bounds), seed=seed).random(samples)
    lower = [b[0] for b in bounds.values()]
    upper = [b[1] for b in bounds.values()]
    scaled = qmc.scale(unit, lower, upper)
    return [dict(zip(bounds, (float(v) for v in row))) for row in scaled]


def point_key(point: Dict[str, float]) -> str:
    """A short digest of a point's values: a resumed study only reuses rows of its own points."""
    return hashlib.sha256(json.dumps(point, sort_keys=True).encode()).hexdigest()[:12]


def check_row(row: dict, point: Dict[str, float]) -> None:
    """Refuse (ValueError) a journal row that is not a result of `point`: its status, key or values."""
    if row["status"] not in ("ok", "failed"):
        raise ValueError(f"status = {row['status']!r}: must be ok or failed")
    if any(float(row[name]) != float(value) for name, value in point.items()):
        given = ", ".join(f"{name} = {row[name]}" for name in point)
        raise ValueError(f"{given} is not the study's point {row['point']} "
                         f"({', '.join(f'{name} = {value!r}' for name, value in point.items())})")
    if row["key"] != point_key(point):
        raise ValueError(f"key = {row['key']!r} is not that of the point's values ({point_key(point)!r})")


def check_sweep_row(points: Sequence[Dict[str, float]], row: dict) -> None:
    """The journal's check of a resumed sweep's row: one of the sweep's points, with its values."""
    index = int(row["point"])
    if index >= len(points):
        raise ValueError(f"point {index}: the sweep has points 0 to {len(points) - 1}")
    check_row(row, points[index])


def _table(path, name, table) -> StrictTable:
    return StrictTable(path, name, table, ScenarioError)


def _integer(head: StrictTable, key: str, lowest: int, required: bool) -> int:
    value = head.get(key, MISSING if required else lowest)
    if isinstance(value, bool) or not isinstance(value, int) or not lowest <= value <= 10**9:
        head.fail(key, f"= {value!r}: must be an integer >= {lowest}")
    return value


def open_study_file(path, kind: str, tables: Tuple[str, str], what: str):
    """(path, document, head table, name, base scenario path) of a study file whose tables are
    `tables` (the head first, e.g. "sweep" and "parameters"); the name and the scenario checked."""
    path = resolved(path, ScenarioError)
    document = read_toml(path, ScenarioError, what)
    unknown = sorted(set(document) - set(tables))
    if unknown:
        raise ScenarioError(f"{path}: unknown table [{unknown[0]}]; allowed: {', '.join(tables)}"
                            f"{kind_hint(document, kind)}")
    head = _table(path, tables[0], document.get(tables[0], {}))
    name = head.text("name")
    problem = safe_name_problem(name)
    if problem:
        head.fail("name", f"= {name!r}: {problem} (it names the result files)")
    return path, document, head, name, resolved(path.parent / head.text("scenario"), ScenarioError)


def load_sweep(path, max_points: int = DEFAULT_MAX_POINTS) -> Sweep:
    path, document, head, name, scenario_path = open_study_file(path, "sweep", ("sweep", "parameters"), "sweep file")
    method = head.text("method", "grid", choices=METHODS)
    lhs = method == "latin-hypercube"
    samples = _integer(head, "samples", 1 if lhs else 0, required=lhs)
    seed = _integer(head, "seed", 0, required=lhs)
    plots = head.get("plots", list(DEFAULT_PLOTS), what=f"metrics to plot, of {', '.join(FIGURES)}")
    if not isinstance(plots, list) or not plots or any(p not in FIGURES for p in plots):
        head.fail("plots", f"= {plots!r}: must be a non-empty array of metric keys, of {', '.join(FIGURES)}")
    head.finish()
    load_scenario(scenario_path, require_fmus=False)  # the base must be valid on its own
    tables = document.get("parameters", {})
    if not isinstance(tables, dict) or not tables:
        raise ScenarioError(f"{path}: [parameters] must name at least one parameter to vary")
    parameters = {}
    for parameter, table in tables.items():
        if parameter not in sweepable():
            raise ScenarioError(f"{path}: [parameters.{parameter}] is not a sweepable parameter; "
                                f"allowed: {', '.join(sweepable())}")
        parameters[parameter] = _parameter_values(_table(path, f"parameters.{parameter}", table), method)
    if method == "list" and len({len(v) for v in parameters.values()}) > 1:
        raise ScenarioError(f"{path}: method = \"list\" zips the parameters: their value lists must have one length, "
                            f"got {', '.join(f'{k}: {len(v)}' for k, v in parameters.items())}")
    sweep = Sweep(path, name, scenario_path, method, parameters, samples, seed, tuple(plots))
    if sweep.size > max_points:
        raise ScenarioError(f"{path}: the sweep has {sweep.size:,} points, more than the {max_points:,} allowed; "
                            f"give --max-points {sweep.size} to run it anyway")
    return sweep


def bounds(table: StrictTable) -> Tuple[float, float]:
    """(lower, upper) of a parameter table with only those two keys, upper above lower."""
    lower, upper = table.number("lower"), table.number("upper")
    if not upper > lower:
        table.fail("upper", f"= {upper:g}: must be greater than lower = {lower:g}")
    table.finish()
    return (lower, upper)


def _parameter_values(table: StrictTable, method: str) -> tuple:
    if method == "latin-hypercube":
        return bounds(table)
    if table.has("values"):
        values = table.numbers("values", "the values to run")
    else:
        start, stop = table.number("start"), table.number("stop")
        count = _integer(table, "count", 2, required=True)
        values = tuple(start + (stop - start) * k / (count - 1) for k in range(count))
    table.finish()
    return values


# -- on the workers --------------------------------------------------------------------------------
_WORKER_FMUS: Dict[str, Path] = {}


def worker_fmus(scenario: Scenario) -> Scenario:
    """The scenario with FMU files this worker can open: as named, or, where they are missing
    (a worker on another machine), built once per worker process into a folder of its own."""
    if scenario.engine_fmu.is_file() and scenario.vehicle_fmu.is_file():
        return scenario
    if "folder" not in _WORKER_FMUS:
        import atexit
        import shutil
        import tempfile

        from ..fmu.build import build_all

        folder = Path(tempfile.mkdtemp(prefix="hdtc_worker_fmus_"))
        atexit.register(shutil.rmtree, folder, True)
        build_all(folder, out=lambda message: None)
        _WORKER_FMUS["folder"] = folder
    folder = _WORKER_FMUS["folder"]
    return replace(scenario, engine_fmu=folder / "Engine.fmu", vehicle_fmu=folder / "Vehicle.fmu")


def run_point(scenario_path: str, index: int, point: Dict[str, float], solver: str) -> dict:
    """One point, as a result row; failures become rows with status "failed" and the message."""
    from ..results.runs import cosimulate, solve

    started = time.perf_counter()
    row = {"point": index, "key": point_key(point), **point, "worker": os.getpid()}
    try:
        scenario = load_scenario(scenario_path, require_fmus=False, **point)
        run = cosimulate(worker_fmus(scenario)) if solver == "cosimulation" else solve(scenario)
        if not run.complete:
            raise ScenarioError(run.error)
        row.update(status="ok", error="", simulated_time=run.simulated_time,
                   steady_state_reached=run.steady_state_reached,
                   **{key: run.metrics[key] for key in FIGURES})
    except (HdtcError, ValueError, ArithmeticError) as error:  # the physics raises ValueErrors
        row.update(status="failed", error=" ".join(str(error).split()))
    row["wall_time"] = time.perf_counter() - started
    return row


# -- the client: journal, resume, progress ------------------------------------------------------------
def fieldnames(sweep: Sweep) -> List[str]:
    return ["point", "key", *sweep.parameters, *RESULT_FIELDS[2:]]


@dataclass
class SweepResult:
    sweep: Sweep
    rows: List[dict]
    table: Path          # the complete journal (CSV)
    parquet: Path
    plots: List[Path]    # the plots drawn (none with plots=False)
    ran: int = 0         # the points run now (the rest were done before: --resume)

    @property
    def failed(self) -> List[dict]:
        return [r for r in self.rows if r["status"] != "ok"]


def run_sweep(sweep: Sweep, out: Path, *, solver: str = "cosimulation", scheduler: Optional[str] = None,
              workers: Optional[int] = None, resume: bool = False, progress: bool = True,
              timeout: float = DEFAULT_TIMEOUT, plots: bool = True) -> SweepResult:
    """Run the sweep's missing points on Dask and write its tables and plots; returns all result
    rows (done before and now).

    Nothing in `out` changes before the cluster is reached; the previous results are replaced
    only when this sweep has finished, all at once (`Journal.finish`)."""
    if scheduler:
        check_address(scheduler)
    points = sweep.points()
    journal = Journal(Path(out), sweep.name, fieldnames(sweep), sweep.digest(solver), partial(check_sweep_row, points))
    if resume:
        journal.rows_to_resume()  # a journal of another sweep is refused before anything starts
    with dask_client(scheduler, workers, timeout) as client:
        journal.lock()
        try:
            rows, missing = _to_run(journal, points, resume)
            return _run_points(sweep, journal, client, rows, missing, solver, progress, plots)
        finally:
            journal.unlock()


def _to_run(journal: Journal, points, resume: bool):
    """(rows kept from the journal, (index, point) still to run)."""
    done = journal.rows_to_resume() if resume else []
    finished = {int(r["point"]) for r in done}
    return done, [(k, p) for k, p in enumerate(points) if k not in finished]


def _run_points(sweep: Sweep, journal: Journal, client, rows, missing, solver, progress, plots) -> SweepResult:
    """Submit the missing points, journal each result as it comes, then write the tables and plots."""
    from distributed import as_completed

    from .sweep_plots import write_sweep_plots

    total = len(rows) + len(missing)
    journal.start(rows)
    bar = progress_bar(progress, total, len(rows))
    futures = []
    try:
        futures = [client.submit(run_point, str(sweep.scenario_path), k, p, solver, pure=False) for k, p in missing]
        failed = sum(r["status"] != "ok" for r in rows)
        for future in as_completed(futures):
            row = {**future.result(), "finished_at": time.time()}  # UNIX time the client got it
            journal.append(row)
            rows.append(row)
            failed += row["status"] != "ok"
            if bar is not None:
                bar.set_postfix(failed=failed)
                bar.update(1)
            interrupts.check()
    finally:
        if bar is not None:
            bar.close()
        journal.close()
        for future in futures:
            future.cancel()
    rows.sort(key=lambda r: int(r["point"]))
    parquet = journal.folder / f"{sweep.name}.parquet"
    staged = StagedFiles()
    try:
        atomic_write(staged.stage(parquet), parquet_bytes(rows, journal.fields))
        drawn = write_sweep_plots(sweep, rows, journal.folder, staged) if plots else []
        table = journal.finish({"points": len(rows), "failed": sum(r["status"] != "ok" for r in rows),
                                "solver": solver, "sweep_file": str(sweep.path)}, staged, [p.name for p in drawn])
    finally:
        staged.discard()
    return SweepResult(sweep, rows, table, parquet, drawn, len(missing))


def progress_bar(enabled: bool, total: int, initial: int, unit: str = "point", desc: str = "sweep"):
    """A tqdm bar on a terminal's stderr; None when disabled or not on a terminal."""
    import sys

    if not enabled or not sys.stderr.isatty():
        return None
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, unit=unit, desc=desc)


def parquet_bytes(rows: Sequence[dict], names: Sequence[str]) -> bytes:
    import io

    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pylist([{name: typed(row).get(name) for name in names} for row in rows])
    sink = io.BytesIO()
    pq.write_table(table, sink)
    return sink.getvalue()
