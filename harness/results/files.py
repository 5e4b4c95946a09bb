"""A run's results folder: series (CSV and Parquet), metrics.json, report.md and plots, as one unit.

* ``series.csv``: a header of names, ``time`` first, then numbers only (SI), so that
  ``pandas.read_csv`` and ``fmpy.util.read_csv`` read it with no options;
* ``series_columns.csv``: the sidecar with each column's unit and description;
* ``series.parquet``: the same series, each field's unit and description in its metadata;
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

from ..core.files import atomic_write, folder_transaction
from .columns import column_info
from .report import run_report

SERIES_CSV = "series.csv"
COLUMNS_CSV = "series_columns.csv"
SERIES_PARQUET = "series.parquet"
METRICS_JSON = "metrics.json"
REPORT = "report.md"


def series_csv(series: Mapping[str, np.ndarray]) -> bytes:
    """CSV with one header row of names and rows of numbers (repr: round-trips exactly)."""
    names = list(series)
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(names)
    columns = [np.asarray(series[name], dtype=float) for name in names]
    for row in zip(*columns):
        writer.writerow([repr(float(v)) for v in row])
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

    fields = []
    for name in series:
        info = column_info(name)
        fields.append(pa.field(name, pa.float64(), metadata={"unit": info["unit"], "description": info["description"]}))
    schema = pa.schema(fields, metadata={"hdtc": json.dumps(metadata)})
    # arrays from their buffers: pa.array() would import pandas only to check for a pandas type
    columns = [np.ascontiguousarray(values, dtype=float) for values in series.values()]
    arrays = [pa.Array.from_buffers(pa.float64(), len(c), [None, pa.py_buffer(c)]) for c in columns]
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
