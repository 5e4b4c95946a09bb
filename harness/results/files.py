"""A run's results folder: series (CSV and Parquet), metrics.json, report.md and plots, as one unit.

* ``series.csv``: a header of names, ``time`` first, then numbers only (SI), so that
  ``pandas.read_csv`` and ``fmpy.util.read_csv`` read it with no options; `gear` as integers and
  `shift_in_progress` as 0/1, every other column a float;
* ``series_columns.csv``: the sidecar with each column's unit and description;
* ``series.parquet``: the same series (`gear` int64, `shift_in_progress` boolean), each field's
  unit and description in its metadata, and for pandas the units, descriptions and the run's
  identity in ``pandas.read_parquet(...).attrs``;
* ``metrics.json``: the metrics with their units, how the run went, the inputs over time, the
  columns, and where it came from (versions, file digests, FMU GUIDs);
* ``report.md`` and the PNG plots.

The folder is written through `core.files.folder_transaction`: a new result replaces the
previous one only when it is complete. An incomplete run (stopped by an FMU error) is written
too, whole, with ``"complete": false`` and the error in metrics.json and the report.
"""
import csv
import io
import json
from pathlib import Path
from typing import Dict, Mapping

import numpy as np

from hdtc_physics.outputs import BOOLEAN_COLUMNS, INTEGER_COLUMNS

from ..core.files import atomic_write, folder_transaction
from .columns import column_info
from .report import run_report

SERIES_CSV = "series.csv"
COLUMNS_CSV = "series_columns.csv"
SERIES_PARQUET = "series.parquet"
METRICS_JSON = "metrics.json"
REPORT = "report.md"


def _whole(name: str, values: np.ndarray) -> bool:
    """Whether a series column holds whole numbers (a gear, a flag), not reals (all finite)."""
    return (name in INTEGER_COLUMNS or name in BOOLEAN_COLUMNS) and bool(np.all(np.isfinite(values)))


def series_csv(series: Mapping[str, np.ndarray]) -> bytes:
    """CSV with one header row of names and rows of numbers (repr: round-trips exactly; the
    whole-number columns as integers)."""
    names = list(series)
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(names)
    columns = [np.asarray(series[name], dtype=float) for name in names]
    formats = [(lambda v: str(int(v))) if _whole(name, c) else (lambda v: repr(float(v))) for name, c in zip(names, columns)]
    for row in zip(*columns):
        writer.writerow([form(v) for form, v in zip(formats, row)])
    return buffer.getvalue().encode()


def columns_csv(names) -> bytes:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(["name", "unit", "description"])
    for name in names:
        info = column_info(name)
        writer.writerow([name, info["unit"], info["description"]])
    return buffer.getvalue().encode()


def series_parquet(series: Mapping[str, np.ndarray], metadata: dict) -> bytes:
    """Parquet bytes; each field carries {unit, description}, the schema the run's identity."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    fields, arrays, infos = [], [], {name: column_info(name) for name in series}
    for name, values in series.items():
        # arrays from their buffers: pa.array() would import pandas only to check for a pandas type
        values = np.asarray(values, dtype=float)
        if not _whole(name, values):
            kind, data = pa.float64(), np.ascontiguousarray(values)
        elif name in BOOLEAN_COLUMNS:
            kind, data = pa.bool_(), np.packbits(values != 0.0, bitorder="little")
        elif name in INTEGER_COLUMNS:
            kind, data = pa.int64(), np.ascontiguousarray(values, dtype=np.int64)
        else:
            kind, data = pa.float64(), np.ascontiguousarray(values)
        info = infos[name]
        fields.append(pa.field(name, kind, metadata={"unit": info["unit"], "description": info["description"]}))
        arrays.append(pa.Array.from_buffers(kind, len(values), [None, pa.py_buffer(data)]))
    attrs = {**metadata, "units": {name: info["unit"] for name, info in infos.items()},
             "descriptions": {name: info["description"] for name, info in infos.items()}}
    schema = pa.schema(fields, metadata={"hdtc": json.dumps(metadata), "PANDAS_ATTRS": json.dumps(attrs)})
    table = pa.Table.from_arrays(arrays, schema=schema)
    sink = io.BytesIO()
    pq.write_table(table, sink)
    return sink.getvalue()


def read_series_csv(path: Path) -> Dict[str, np.ndarray]:
    """Read a series CSV written by `series_csv`."""
    with open(path, newline="") as handle:
        rows = list(csv.reader(handle))
    names, values = rows[0], np.array(rows[1:], dtype=float)
    return {name: values[:, k] if len(values) else np.array([]) for k, name in enumerate(names)}


def metrics_document(run) -> dict:
    """The metrics.json content of `run` (a `results.run.Run`): its summary, columns and provenance."""
    return {**run.summary(), "columns": run.columns(), "provenance": run.provenance()}


def write_run(run, folder: Path, plots: bool = True) -> Dict[str, Path]:
    """All result files of one run, in `folder` (replacing what was there); returns them by kind."""
    names = {"series": SERIES_CSV, "columns": COLUMNS_CSV, "parquet": SERIES_PARQUET,
             "metrics": METRICS_JSON, "report": REPORT}
    with folder_transaction(folder) as staging:
        atomic_write(staging / SERIES_CSV, series_csv(run.data))
        atomic_write(staging / COLUMNS_CSV, columns_csv(run.data))
        atomic_write(staging / SERIES_PARQUET, series_parquet(run.data, {"scenario": run.name, "solver": run.solver}))
        atomic_write(staging / METRICS_JSON, (json.dumps(metrics_document(run), indent=2) + "\n").encode())
        images = {}
        if plots and len(run.data.get("time", ())) > 1:
            from .plots import write_plots

            images = {kind: path.name for kind, path in write_plots(run, staging).items()}
        names.update(images)
        atomic_write(staging / REPORT, run_report(run, images, folder).encode())
    return {kind: folder / name for kind, name in names.items()}
