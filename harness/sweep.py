"""Design-space sweeps on Dask: one co-simulation (or reference solve) per point (docs/sweeps.md).

A sweep file names a base scenario and the parameters to vary:

    [sweep]
    name = "reducer_and_diameter"
    scenario = "../paper/fuel100_im1.5.toml"
    method = "grid"                 # "grid" (every combination), "list" (zipped), "latin-hypercube"
    samples = 20                    # latin-hypercube only
    seed = 1                        # latin-hypercube only

    [parameters.reducer_ratio]      # any model parameter, or fuel_supply
    values = [0.30, 0.35, 0.40]     # grid/list; or start, stop, count (grid); lower, upper (LHS)

Points run as Dask tasks, on a local cluster of one worker process per core or on an existing
cluster (`scheduler`). Each worker process extracts (or, where the FMU files are missing, builds)
the FMUs once and reuses them for all its points. Every finished point is appended at once to
``<out>/<name>.csv`` (the journal), so a sweep that was stopped resumes with the missing points
only; ``<name>.parquet`` holds the whole table when the sweep ends. A point that fails (an invalid
parameter, an FMU error) is recorded with its message; the others go on.
"""
import csv
import hashlib
import itertools
import json
import math
import os
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Dict, List, Optional, Sequence

from hdtc_physics.metrics import METRIC_KEYS
from hdtc_physics.parameters import PARAMETERS_BY_NAME, ParameterError
from hdtc_physics.tomlfile import MISSING, StrictTable, read_toml

from .scenario import Scenario, ScenarioError, load_scenario

METHODS = ("grid", "list", "latin-hypercube")
SOLVERS = ("cosimulation", "reference")
INPUT_PARAMETERS = ("fuel_supply",)  # run inputs that can be swept besides the model parameters
RESULT_FIELDS = ("point", "key", "status", "error") + METRIC_KEYS + (
    "simulated_time", "wall_time", "steady_state_reached", "worker", "finished_at")


@dataclass(frozen=True)
class Sweep:
    path: Path
    name: str
    scenario_path: Path
    method: str
    parameters: Dict[str, tuple]  # name → values (grid/list), or (lower, upper) for LHS
    samples: int
    seed: int

    def points(self) -> List[Dict[str, float]]:
        """The points of the sweep, in a fixed order."""
        names = list(self.parameters)
        if self.method == "grid":
            return [dict(zip(names, combination)) for combination in itertools.product(*self.parameters.values())]
        if self.method == "list":
            return [dict(zip(names, values)) for values in zip(*self.parameters.values())]
        return latin_hypercube(self.parameters, self.samples, self.seed)


def latin_hypercube(bounds: Dict[str, tuple], samples: int, seed: int) -> List[Dict[str, float]]:
    """`samples` points, one in each of `samples` equal strata of every parameter (scipy's LHS)."""
    from scipy.stats import qmc

    unit = qmc.LatinHypercube(d=len(bounds), seed=seed).random(samples)
    lower = [b[0] for b in bounds.values()]
    upper = [b[1] for b in bounds.values()]
    scaled = qmc.scale(unit, lower, upper)
    return [dict(zip(bounds, (float(v) for v in row))) for row in scaled]


def point_key(point: Dict[str, float]) -> str:
    """A short digest of a point's values: a resumed sweep only reuses rows of the same points."""
    return hashlib.sha256(json.dumps(point, sort_keys=True).encode()).hexdigest()[:12]


def _table(path, name, table) -> StrictTable:
    return StrictTable(path, name, table, ScenarioError)


def load_sweep(path) -> Sweep:
    path = Path(path).resolve()
    document = read_toml(path, ScenarioError, "sweep file")
    unknown = sorted(set(document) - {"sweep", "parameters"})
    if unknown:
        raise ScenarioError(f"{path}: unknown table [{unknown[0]}]; allowed: sweep, parameters")
    head = _table(path, "sweep", document.get("sweep", {}))
    name = head.text("name")
    scenario_path = (path.parent / head.text("scenario")).resolve()
    method = head.text("method", "grid", choices=METHODS)
    lhs = method == "latin-hypercube"
    samples = head.get("samples", MISSING if lhs else 0)
    seed = head.get("seed", MISSING if lhs else 0)
    for key, value in (("samples", samples), ("seed", seed)):
        if isinstance(value, bool) or not isinstance(value, int) or value < (1 if key == "samples" and lhs else 0):
            head.fail(key, f"= {value!r}: must be an integer >= {1 if key == 'samples' else 0}")
    head.finish()
    load_scenario(scenario_path)  # the base must be valid on its own
    tables = document.get("parameters", {})
    if not isinstance(tables, dict) or not tables:
        raise ScenarioError(f"{path}: [parameters] must name at least one parameter to vary")
    parameters = {}
    for parameter, table in tables.items():
        if parameter not in PARAMETERS_BY_NAME and parameter not in INPUT_PARAMETERS:
            allowed = ", ".join(sorted(n for n, s in PARAMETERS_BY_NAME.items() if not s.is_text) + list(INPUT_PARAMETERS))
            raise ScenarioError(f"{path}: [parameters.{parameter}] is not a sweepable parameter; allowed: {allowed}")
        parameters[parameter] = _parameter_values(_table(path, f"parameters.{parameter}", table), method)
    if method == "list" and len({len(v) for v in parameters.values()}) > 1:
        raise ScenarioError(f"{path}: method = \"list\" zips the parameters: their value lists must have one length, "
                            f"got {', '.join(f'{k}: {len(v)}' for k, v in parameters.items())}")
    return Sweep(path, name, scenario_path, method, parameters, samples, seed)


def _parameter_values(table: StrictTable, method: str) -> tuple:
    if method == "latin-hypercube":
        lower, upper = table.number("lower"), table.number("upper")
        if not upper > lower:
            table.fail("upper", f"= {upper:g}: must be greater than lower = {lower:g}")
        table.finish()
        return (lower, upper)
    if "values" in table.table:
        values = table.numbers("values", "the values to run")
    else:
        start, stop = table.number("start"), table.number("stop")
        count = table.get("count", what="the number of values from start to stop")
        if isinstance(count, bool) or not isinstance(count, int) or count < 2:
            table.fail("count", f"= {count!r}: must be an integer >= 2")
        values = tuple(start + (stop - start) * k / (count - 1) for k in range(count))
    table.finish()
    return values


def scenario_for(base: Scenario, point: Dict[str, float]) -> Scenario:
    """The base scenario with a point's values; an invalid value raises ParameterError/ScenarioError."""
    parameters = dict(base.parameters)
    run = base.run
    for name, value in point.items():
        if name == "fuel_supply":
            if not 0.0 <= value <= 1.0:
                raise ParameterError(f"fuel_supply = {value:g}: must be in [0, 1]")
            run = replace(run, fuel_supply=value)
        else:
            parameters[name] = PARAMETERS_BY_NAME[name].check(value, name)
    variant = replace(base, parameters=parameters, run=run)
    from hdtc_physics.assembly import make_powertrain

    make_powertrain(variant.model_data)  # invalid combinations (i_c beyond the data, ...) fail here
    return variant


# -- on the workers --------------------------------------------------------------------------------
_WORKER_FMUS: Dict[str, Path] = {}


def _worker_fmus(scenario: Scenario) -> Scenario:
    """The scenario with FMU files this worker can open: as named, or, where they are missing
    (a worker on another machine), built once per worker process into a folder of its own."""
    if scenario.engine_fmu.is_file() and scenario.vehicle_fmu.is_file():
        return scenario
    if "folder" not in _WORKER_FMUS:
        import tempfile

        from .fmu_build import build_all

        folder = Path(tempfile.mkdtemp(prefix="hdtc_worker_fmus_"))
        build_all(folder, out=lambda message: None)
        _WORKER_FMUS["folder"] = folder
    folder = _WORKER_FMUS["folder"]
    return replace(scenario, engine_fmu=folder / "Engine.fmu", vehicle_fmu=folder / "Vehicle.fmu")


def run_point(scenario_path: str, index: int, point: Dict[str, float], solver: str) -> dict:
    """One point, as a result row; failures become rows with status "failed" and the message."""
    from .runs import cosimulate, solve

    started = time.perf_counter()
    row = {"point": index, "key": point_key(point), **point, "worker": os.getpid()}
    try:
        scenario = scenario_for(load_scenario(scenario_path, require_fmus=False), point)
        record = cosimulate(_worker_fmus(scenario)) if solver == "cosimulation" else solve(scenario)
        if not record.complete:
            raise RuntimeError(record.error)
        row.update(status="ok", error="", simulated_time=record.simulated_time,
                   steady_state_reached=record.steady_state_reached,
                   **{key: record.metrics[key] for key in METRIC_KEYS})
    except (ParameterError, ScenarioError, ValueError, RuntimeError) as error:
        row.update(status="failed", error=str(error))
    row["wall_time"] = time.perf_counter() - started
    return row


# -- the client: journal, resume, progress ------------------------------------------------------------
def fieldnames(sweep: Sweep) -> List[str]:
    return ["point", "key", *sweep.parameters, *RESULT_FIELDS[2:]]


def read_journal(path: Path) -> List[dict]:
    """Rows of a journal; a last line cut off by an interruption is dropped (and rewritten away)."""
    if not path.is_file():
        return []
    text = path.read_text()
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
        path.write_text(text)
    return list(csv.DictReader(text.splitlines()))


def run_sweep(sweep: Sweep, out: Path, *, solver: str = "cosimulation", scheduler: Optional[str] = None,
              workers: Optional[int] = None, resume: bool = False, progress: bool = True) -> List[dict]:
    """Run the sweep's missing points on Dask; returns all result rows (done before and now)."""
    from distributed import Client, LocalCluster, as_completed

    out.mkdir(parents=True, exist_ok=True)
    journal = out / f"{sweep.name}.csv"
    points = sweep.points()
    done = read_journal(journal) if resume else []
    if not resume and journal.exists():
        journal.unlink()
    finished = {(int(r["point"]), r["key"]) for r in done}
    missing = [(k, p) for k, p in enumerate(points) if (k, point_key(p)) not in finished]
    names = fieldnames(sweep)
    rows = list(done)
    cluster = None
    if scheduler:
        client = Client(scheduler)
    else:
        cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1, processes=True,
                               dashboard_address=None)
        client = Client(cluster)
    bar = _progress(progress, len(points), len(points) - len(missing))
    try:
        futures = [client.submit(run_point, str(sweep.scenario_path), k, p, solver, pure=False) for k, p in missing]
        with open(journal, "a", newline="") as handle:
            writer = csv.DictWriter(handle, fieldnames=names, extrasaction="ignore")
            if handle.tell() == 0:
                writer.writeheader()
            failed = sum(r["status"] == "failed" for r in done)
            for future in as_completed(futures):
                row = {**future.result(), "finished_at": time.time()}  # UNIX time the client got it
                writer.writerow(row)
                handle.flush()
                rows.append(row)
                failed += row["status"] == "failed"
                if bar is not None:
                    bar.set_postfix(failed=failed)
                    bar.update(1)
    finally:
        if bar is not None:
            bar.close()
        client.close()
        if cluster is not None:
            cluster.close()
    rows.sort(key=lambda r: int(r["point"]))
    write_parquet(out / f"{sweep.name}.parquet", rows, names)
    return rows


def _progress(enabled: bool, total: int, initial: int):
    import sys

    if not enabled or not sys.stderr.isatty():
        return None
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, unit="point", desc="sweep")


def typed(row: dict) -> dict:
    """A journal row (strings) with numbers as floats again."""
    result = {}
    for key, value in row.items():
        if key in ("status", "error", "key"):
            result[key] = value
        elif key == "steady_state_reached":
            result[key] = value in (True, "True")
        elif value in ("", None):
            result[key] = math.nan
        else:
            result[key] = float(value) if key != "point" else int(value)
    return result


def write_parquet(path: Path, rows: Sequence[dict], names: Sequence[str]) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pylist([{name: typed(row).get(name) for name in names} for row in rows])
    temporary = path.with_suffix(".parquet.tmp")
    pq.write_table(table, temporary)
    os.replace(temporary, path)
