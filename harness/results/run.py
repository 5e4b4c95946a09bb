"""`Run`: what one run produced, whichever way it was solved, as the Python API hands it out.

`Run.data` holds the series as NumPy columns (SI); `Run.series` is the same as a pandas
DataFrame (built on first use, units and descriptions in `.attrs`); `Run.metrics` a dict of
the metrics (units: `hdtc_physics.outputs`). `summary()` is the content of metrics.json.
"""
import hashlib
import math
import platform
import zipfile
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Dict, Optional
from xml.etree import ElementTree

import numpy as np

from hdtc_physics.outputs import DIAGNOSTICS, METRIC_KEYS, QUANTITIES

from ..scenarios.scenario import Scenario
from .columns import column_info

PACKAGES = ("hdtc-fmu", "fmpy", "pythonfmu")


def json_number(value):
    """A finite float, or None (JSON has no NaN or infinity)."""
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def versions() -> Dict[str, str]:
    found = {"python": platform.python_version()}
    for package in PACKAGES:
        try:
            found[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            found[package] = None
    return found


def file_digest(path: Path) -> Optional[str]:
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return None


def fmu_identity(path: Path) -> dict:
    """The FMU file's path, GUID and SHA-256: which FMU produced a result."""
    guid = None
    try:
        with zipfile.ZipFile(path) as archive:
            guid = ElementTree.fromstring(archive.read("modelDescription.xml")).get("guid")
    except (OSError, KeyError, zipfile.BadZipFile, ElementTree.ParseError):
        pass
    return {"path": str(path), "guid": guid, "sha256": file_digest(path)}


@dataclass
class Run:
    """One run of a scenario: its series, metrics and how it went."""

    scenario: Scenario
    solver: str  # "cosimulation" or "reference"
    data: Dict[str, np.ndarray]
    metrics: dict
    steady_state_reached: bool
    complete: bool
    error: Optional[str]
    simulated_time: float
    communication_steps: Optional[int]
    wall_time: float
    warnings: tuple = ()
    kick_down: Optional["Run"] = field(default=None, repr=False)  # the elasticity run (80 -> 120 km/h)
    shifts: list = field(default_factory=list)  # {time, from, to, vehicle_speed, duration, clutch_heat}
    lockups: list = field(default_factory=list)  # {time, event}: the lock-up clutch's sticks and releases
    rejected_steps: Optional[int] = None  # adaptive co-simulation: steps retaken shorter
    coupling_error: Optional[float] = None  # co-simulation: the steps' relative torque miss, its mean over the run
    _frame: object = field(default=None, init=False, repr=False, compare=False)

    @property
    def name(self) -> str:
        return self.scenario.name

    @property
    def series(self):
        """The series as a pandas DataFrame (SI; `.attrs["units"]`, `.attrs["descriptions"]`)."""
        if self._frame is None:
            import pandas

            frame = pandas.DataFrame({name: np.asarray(values) for name, values in self.data.items()})
            info = {name: column_info(name) for name in frame.columns}
            frame.attrs["units"] = {name: entry["unit"] for name, entry in info.items()}
            frame.attrs["descriptions"] = {name: entry["description"] for name, entry in info.items()}
            frame.attrs["scenario"], frame.attrs["solver"] = self.name, self.solver
            self._frame = frame
        return self._frame

    def gradeability(self, count: int = 60, step: Optional[float] = None):
        """The gradeability curve at the scenario's fuel supply: [GradePoint(speed, D_ss, grade %)]
        for steady speeds from 0 to the top speed on a level road (`count` intervals, or every
        `step` m/s), in the best gear at each speed when the transmission shifts."""
        from hdtc_physics.equilibrium import NoEquilibriumError
        from hdtc_physics.road_tests import gradeability, top_speed

        model = self.scenario.model
        fuel = self.scenario.run.fuel_supply
        schedule = self.scenario.shift_schedule()
        try:
            top = top_speed(model, fuel, 0.0, schedule)
        except NoEquilibriumError:
            return []
        speeds = [top * k / count for k in range(count + 1)] if step is None else [
            k * step for k in range(int(top / step) + 1)]
        return gradeability(model, fuel, speeds, schedule)

    def columns(self) -> Dict[str, dict]:
        return {name: column_info(name) for name in self.data}

    def summary(self) -> dict:
        """The metrics.json content (SI; units of every metric under "units")."""
        scenario = self.scenario
        cosimulated = self.solver == "cosimulation"
        summary = {"scenario": scenario.name, "planetary_ratio": scenario.model_parameters.planetary_ratio}
        for key in METRIC_KEYS:
            summary[key] = json_number(self.metrics.get(key))
        for quantity in DIAGNOSTICS:
            summary[quantity.name] = json_number(self.metrics.get(quantity.name))
        summary["units"] = {key: QUANTITIES[key].unit for key in METRIC_KEYS + tuple(q.name for q in DIAGNOSTICS)}
        summary.update(
            solver=self.solver,
            complete=self.complete,
            error=self.error,
            steady_state_reached=bool(self.steady_state_reached),
            simulated_time=self.simulated_time,
            communication_steps=self.communication_steps,
            wall_time=self.wall_time,
            coupling_scheme=scenario.coupling.scheme if cosimulated else None,
            communication_step=scenario.coupling.communication_step if cosimulated else None,
            step_control=scenario.coupling.step_control if cosimulated else None,
            tolerance=scenario.coupling.tolerance if cosimulated and scenario.coupling.adaptive else None,
            rejected_steps=self.rejected_steps,
            coupling_error_estimate=self.coupling_error,
            inputs=scenario.input_schedule(),
            warnings=list(self.warnings),
            shifts=[{key: json_number(value) if isinstance(value, float) else value for key, value in shift.items()}
                    for shift in self.shifts],
            lockups=[{"time": json_number(event["time"]), "event": event["event"]} for event in self.lockups],
        )
        transmission = self.transmission()
        if transmission is not None:
            summary["transmission"] = transmission
        return summary

    def transmission(self) -> Optional[dict]:
        """The gearset of a multi-speed run, its schedule, D_max in each gear (from the run) and the
        maximum of the envelope of the gears' steady-state D curves; None with one gear."""
        parameters = self.scenario.model_parameters
        if parameters.gear_count == 1:
            return None
        from hdtc_physics.metrics import dynamic_factor_by_gear
        from hdtc_physics.shift_map import envelope_maximum

        model = self.scenario.model
        setup = self.scenario.transmission
        return {
            "gear_count": parameters.gear_count,
            "gear_ratios": [side.driveline.planetary_ratio for side in model.transmission.gears],
            "schedule": None if setup is None else str(setup.schedule_file),
            "dynamic_factor_max_by_gear": {str(k): json_number(v) for k, v in
                                           dynamic_factor_by_gear(self.data, self.shifts).items()},
            "steady_dynamic_factor_envelope_max": json_number(envelope_maximum(model, self.scenario.run.fuel_supply)),
        }

    def provenance(self) -> dict:
        """Where the run came from: versions, the scenario file, the FMU files (GUID and digest)."""
        scenario = self.scenario
        fmus = None
        if self.solver == "cosimulation":
            fmus = {"engine": fmu_identity(scenario.engine_fmu), "vehicle": fmu_identity(scenario.vehicle_fmu)}
        return {
            "versions": versions(),
            "scenario_file": {"path": str(scenario.path), "sha256": file_digest(scenario.path),
                              "overrides": {k: v for k, v in scenario.overrides.items()}},
            "data_file": {"path": str(scenario.data.path), "sha256": file_digest(scenario.data.path)},
            "fmus": fmus,
        }

    # -- plots (matplotlib is imported when one is drawn) -------------------------------------------
    def _plot(self, kind: str, ax):
        from . import plots

        return getattr(plots, f"{kind}_axes")(self, ax)

    def plot_dynamic_factor(self, ax=None):
        """D against v, as the paper's Figs. 8–9, with D_max marked; returns the axes."""
        return self._plot("dynamic_factor", ax)

    def plot_speed(self, ax=None):
        """Vehicle speed against time."""
        return self._plot("speed", ax)

    def plot_acceleration(self, ax=None):
        """Acceleration dv/dt against time."""
        return self._plot("acceleration", ax)

    def plot_engine(self, ax=None):
        """Engine and pump speed [rpm] against time."""
        return self._plot("engine", ax)

    def plot_converter(self, ax=None):
        """Converter speed ratio and efficiency against time."""
        return self._plot("converter", ax)

    def plot_gradeability(self, ax=None):
        """The steepest grade held at each steady speed, and the start grade."""
        return self._plot("gradeability", ax)

    def plot_road_test(self, ax=None):
        """Speed [km/h] against time with the 100 km/h mark."""
        return self._plot("road_test_speed", ax)

    def plot_distance(self, ax=None):
        """Distance against time with the 400 m and 1000 m marks."""
        return self._plot("distance", ax)

    def plot_shifts(self, axes=None):
        """Speed, gear and engine speed against time with the shifts marked (three axes)."""
        from . import plots

        return plots.shifts_axes(self, axes)

    def plot_gears_dynamic_factor(self, ax=None):
        """D(v) of the run over the steady-state D curve of every gear."""
        return self._plot("gears_dynamic_factor", ax)

    def save(self, folder, plots: bool = True) -> Dict[str, Path]:
        """Write the results folder (series, metrics.json, report, plots) as one unit."""
        from .files import write_run

        return write_run(self, Path(folder), plots=plots)
