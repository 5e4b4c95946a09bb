"""Writing a run's results: series CSV, metrics.json, report.md and plots, each atomically.

Every file is written to a temporary name in its folder and renamed into place, so a crash
never leaves a half-written result behind. An incomplete run (the simulation stopped on an
error) is written too, with ``"complete": false`` and the error in metrics.json and the report.
"""
import csv
import io
import json
import math
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Dict, Mapping, Optional

import numpy as np

from hdtc_fmi.variables import FMU_VARIABLES
from hdtc_physics.outputs import METRIC_KEYS
from hdtc_physics.reference import SERIES_UNITS

from .scenario import Scenario

METRIC_LABELS = {
    "dynamic_factor_max": ("D_max", "1"),
    "speed_at_dynamic_factor_max": ("V_Dmax", "m/s"),
    "max_speed": ("v_max", "m/s"),
    "max_acceleration": ("j_max", "m/s2"),
    "max_acceleration_paper": ("j_max (paper form)", "m/s2"),
    "max_grade_percent_paper": ("u_max (paper form)", "%"),
    "max_grade_percent_exact": ("u_max (exact)", "%"),
}


@dataclass
class RunRecord:
    """What one run produced, whichever way it was solved."""

    scenario: Scenario
    solver: str  # "cosimulation" or "reference"
    series: Dict[str, np.ndarray]
    metrics: dict
    steady_state_reached: bool
    complete: bool
    error: Optional[str]
    simulated_time: float
    communication_steps: Optional[int]
    wall_time: float
    warnings: tuple = ()

    def summary(self) -> dict:
        """The metrics.json content (SI units)."""
        scenario = self.scenario
        parameters = scenario.model_parameters
        summary = {
            "scenario": scenario.name,
            "fuel_supply": scenario.run.fuel_supply,
            "planetary_ratio": parameters.planetary_ratio,
        }
        for key in METRIC_KEYS:
            summary[key] = _json_number(self.metrics.get(key))
        summary.update(
            simulated_time=self.simulated_time,
            communication_steps=self.communication_steps,
            wall_time=self.wall_time,
            solver=self.solver,
            complete=self.complete,
            error=self.error,
            steady_state_reached=self.steady_state_reached,
            final_speed=_json_number(self.metrics.get("final_speed")),
            time_at_dynamic_factor_max=_json_number(self.metrics.get("time_at_dynamic_factor_max")),
            coupling_scheme=scenario.coupling.scheme if self.solver == "cosimulation" else None,
            communication_step=scenario.coupling.communication_step if self.solver == "cosimulation" else None,
            warnings=list(self.warnings),
        )
        return summary


def _json_number(value):
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def atomic_write(path: Path, data: bytes) -> None:
    """Write `data` to `path` through a temporary file in the same folder and a rename."""
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(handle, "wb") as stream:
            stream.write(data)
        os.replace(temporary, path)
    except BaseException:
        if os.path.exists(temporary):
            os.unlink(temporary)
        raise


UNITS = {**{v.name: v.unit for table in FMU_VARIABLES.values() for v in table}, **SERIES_UNITS}


def series_csv(series: Mapping[str, np.ndarray]) -> bytes:
    """CSV with a header row of names and a second header row of SI units."""
    names = list(series)
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(names)
    writer.writerow([UNITS.get(name, "") for name in names])
    columns = [np.asarray(series[name]) for name in names]
    for row in zip(*columns):
        writer.writerow([repr(float(v)) for v in row])
    return buffer.getvalue().encode()


def read_series_csv(path: Path) -> Dict[str, np.ndarray]:
    """Read a series CSV written by `series_csv` (names row, units row, values)."""
    with open(path, newline="") as handle:
        rows = list(csv.reader(handle))
    names, values = rows[0], np.array(rows[2:], dtype=float)
    return {name: values[:, k] if len(values) else np.array([]) for k, name in enumerate(names)}


def write_outputs(record: RunRecord, folder: Path, plots: bool = True) -> Dict[str, Path]:
    """All result files of one run in `folder`; returns them by kind."""
    from .plots import write_plots
    from .report import run_report

    folder.mkdir(parents=True, exist_ok=True)
    written = {"series": folder / "series.csv", "metrics": folder / "metrics.json", "report": folder / "report.md"}
    atomic_write(written["series"], series_csv(record.series))
    atomic_write(written["metrics"], (json.dumps(record.summary(), indent=2) + "\n").encode())
    images = write_plots(record, folder) if plots and len(record.series.get("time", ())) > 1 else {}
    written.update(images)
    atomic_write(written["report"], run_report(record, images).encode())
    return written
