"""Scenario files: what to run, how to couple, when to stop, and what to expect (docs/scenarios.md).

A scenario is validated completely when it is loaded, before time 0: unknown keys, wrong types,
values out of their plausible ranges, times that do not fit the run (events after its end or on
one instant, off the communication grid, too many steps), unsafe names, missing files. Every
problem is a `ScenarioError` naming the file, the key and what is allowed. Overrides (the
Python API's keywords, the command line's `--step` and `--scheme`) are applied to the file's
tables before the checks, so they get exactly the checks the file's own values get. Checks
that need the FMUs (variables, causality, units) are in `cosim.master.connection_problems`.
"""
import copy
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Dict, NamedTuple, Optional, Tuple

from hdtc_physics.assembly import initial_pump_speed, make_powertrain
from hdtc_physics.data import (
    DataError,
    PowertrainData,
    load_converter_characteristic,
    load_full_load_curve,
    load_powertrain,
    load_shift_schedule,
)
from hdtc_physics.equilibrium import NoEquilibriumError
from hdtc_physics.outputs import METRIC_KEYS, SERIES_NAMES
from hdtc_physics.parameters import IDLE_RPM_RANGE, MAX_GEARS, PARAMETERS_BY_NAME, ParameterError
from hdtc_physics.road_tests import SPEED_80_KMH, SPEED_120_KMH, cruise_fuel_supply, cruise_gear, top_speed
from hdtc_physics.run import Event, RunSettings
from hdtc_physics.shift_control import delay_samples
from hdtc_physics.tomlfile import MISSING, StrictTable, read_toml
from hdtc_physics.units import RAD_S_PER_RPM, grade_percent_to_angle, rad_s_to_rpm

from ..core import arguments
from ..core.errors import ScenarioError
from ..core.files import resolved, safe_name_problem
from ..core.project import BUILD_DIR

SCHEMES = ("interface-jacobian", "gauss-seidel", "jacobi", "iterative")
STEADY = "steady"  # [initial] mode: start at the steady state of the initial speed (docs/vehicle-tests.md)
INITIAL_MODES = PARAMETERS_BY_NAME["initial_mode"].choices + (STEADY,)
DEFAULT_SCHEME = "interface-jacobian"
DEFAULT_COMMUNICATION_STEP = 0.05  # s; the coupling study (docs/coupling.md) behind this choice
DEFAULT_RELATIVE_TOLERANCE = 1e-3
# Plausible ranges (docs/scenarios.md): beyond them a run would "complete" with absurd results.
GRADE_PERCENT_RANGE = (-100.0, 100.0)   # ±45°
INITIAL_SPEED_RANGE = (0.0, 100.0)      # m/s (360 km/h)
BRAKE_FORCE_RANGE = (0.0, 1.0e5)        # N
# the inputs as results name them: (name, RunSettings attribute, unit)
INPUT_NAMES = (("fuel_supply", "fuel_supply", "1"), ("road_grade", "grade_angle", "rad"),
               ("brake_force", "brake_force", "N"))
MAX_TIME_LIMIT = 36000.0                # s (10 h of simulated time)
MAX_STEPS = 2_000_000                   # communication steps of one run
SMALLEST_STEP = 1e-5                    # s
LARGEST_STEP = 10.0                     # s
STEP_CONTROLS = ("adaptive", "fixed")
ADAPTIVE_SCHEMES = ("interface-jacobian",)  # the schemes with an error estimate (docs/coupling.md)
PUMP_MODEL_SCHEMES = ("interface-jacobian", "iterative")  # the schemes that pass the Engine's linear pump model
# and the cubic turbine speed
SPEED_INTERPOLATIONS = ("cubic", "linear")
DEFAULT_TOLERANCE = 1e-4                # relative: the adaptive master's error per step (docs/coupling.md,
#                                         "The default"): the paper's figures within 1e-4 of the reference
DEFAULT_MIN_STEP = 1e-3                 # s
DEFAULT_MAX_STEP = 5.0                  # s
INTEGRATION_SHARE = 1.0                 # the FMUs' integration tolerance as a share of the master's


@dataclass(frozen=True)
class Coupling:
    """How the master couples the FMUs (docs/coupling.md). With ``step_control = "adaptive"`` the
    communication step follows an error estimate, between `min_step` and `max_step` from a first
    step of `communication_step`, and the FMUs integrate under error control; "fixed" steps every
    `communication_step` with RK4 sub-steps inside the FMUs (parity with fixed-step masters).
    `pump_model`: the interface-Jacobian step also passes the Engine's linear pump model to the
    Vehicle (ten times less coupling error on a fuel step; off for the expansion alone).
    `speed_interpolation`: the turbine speed the Engine steps along, "cubic" (Hermite between the
    step's end speeds and rates) or "linear" (the ramp)."""

    scheme: str = DEFAULT_SCHEME
    communication_step: float = DEFAULT_COMMUNICATION_STEP
    max_iterations: int = 4
    iteration_tolerance: float = 1e-9  # iterative: relative change of the turbine torque that ends the iteration
    engine_max_substep: float = 0.025
    vehicle_max_substep: float = 0.05
    step_control: str = "adaptive"
    tolerance: float = DEFAULT_TOLERANCE
    min_step: float = DEFAULT_MIN_STEP
    max_step: float = DEFAULT_MAX_STEP
    pump_model: bool = True
    speed_interpolation: str = "cubic"

    def __post_init__(self):
        if self.step_control == "adaptive" and self.scheme not in ADAPTIVE_SCHEMES:
            raise ValueError(f"step_control = 'adaptive' needs the scheme {' or '.join(ADAPTIVE_SCHEMES)}, not "
                             f"{self.scheme!r} (it has no error estimate): give step_control = 'fixed'")

    @property
    def adaptive(self) -> bool:
        return self.step_control == "adaptive"

    @property
    def integration_tolerance(self) -> float:
        """The FMUs' `tolerance` parameter: error-controlled RODAS4 when adaptive, else 0 (RK4 sub-steps)."""
        return INTEGRATION_SHARE * self.tolerance if self.adaptive else 0.0


@dataclass(frozen=True)
class TransmissionSetup:
    """The automatic transmission's controller: the ShiftControl FMU and its schedule."""

    schedule_file: Path
    shift_control_fmu: Path
    sample_period: float
    decision_delay: float = 0.0  # s, a whole number of sample periods

    def controller(self):
        """The same shift logic, for the monolithic reference."""
        from hdtc_physics.data import load_shift_schedule
        from hdtc_physics.shift_control import ShiftController, delay_samples

        return ShiftController(load_shift_schedule(self.schedule_file), self.sample_period,
                               delay_samples(self.decision_delay, self.sample_period))


@dataclass(frozen=True)
class Expected:
    source: str
    metrics: Dict[str, float]
    tolerances: Dict[str, float]  # relative, per metric


@dataclass(frozen=True)
class Scenario:
    path: Path
    name: str
    description: str
    data: PowertrainData
    engine_fmu: Path
    vehicle_fmu: Path
    parameters: Dict[str, object]  # physics parameter overrides, SI, by FMU variable name
    initial_speed: float
    run: RunSettings
    coupling: Coupling
    record_every: int
    expected: Optional[Expected]
    record_variables: Tuple[Tuple[str, str], ...] = ()  # extra FMU outputs to record: (role, name)
    paper: Dict[str, float] = field(default_factory=dict)
    overrides: Dict[str, object] = field(default_factory=dict)  # as given to `load_scenario`
    transmission: Optional[TransmissionSetup] = None  # None: no shift control (the gear is held)
    record_interval: Optional[float] = None  # [record] interval as given (None: every step)
    # the file's tables as read (before the overrides): variants are derived from them, not from the file again
    document: Dict[str, object] = field(default_factory=dict, compare=False, repr=False)

    @property
    def model_parameters(self):
        """The data set's parameters with this scenario's overrides."""
        return self.data.parameters.replaced(self.parameters, f"{self.path}: [parameters]")

    @property
    def model_data(self) -> PowertrainData:
        """The data set with this scenario's overrides, curve files included."""
        parameters = self.model_parameters
        data = replace(self.data, parameters=parameters)
        if parameters.full_load_curve_file != self.data.parameters.full_load_curve_file:
            data = replace(data, full_load=load_full_load_curve(parameters.full_load_curve_file))
        if parameters.converter_file != self.data.parameters.converter_file:
            characteristic, conditions = load_converter_characteristic(parameters.converter_file)
            data = replace(data, characteristic=characteristic, test_conditions=conditions)
        return data

    @property
    def model(self):
        """The monolithic model of the scenario (`make_powertrain` of `model_data`): what the
        reference solves and the road-test figures are found from."""
        return make_powertrain(self.model_data)

    def shift_schedule(self):
        """The shift schedule, or None (no shift control: the gear is held)."""
        return self.transmission.controller().schedule if self.transmission is not None else None

    def input_schedule(self) -> Dict[str, list]:
        """Each input as given over time: [{time, value}, ...] from t = 0, one entry per change (SI)."""
        schedule = {}
        for name, attribute, _ in INPUT_NAMES:
            entries = [{"time": 0.0, "value": getattr(self.run, attribute)}]
            for event in self.run.sorted_events:
                value = getattr(event, attribute)
                if value is not None and value != entries[-1]["value"]:
                    entries.append({"time": event.time, "value": value})
            schedule[name] = entries
        return schedule

    def with_overrides(self, require_fmus: bool = False, **overrides) -> "Scenario":
        """This scenario with more `overrides` (as `load_scenario` takes them), checked as a file
        is; derived from the tables it was loaded from (the file is not read again)."""
        return _scenario_from(self.path, self.document, require_fmus, {**self.overrides, **overrides})

    def kick_down_variant(self) -> Optional["Scenario"]:
        """The elasticity run of the road tests (docs/vehicle-tests.md): steady at 80 km/h on its
        road (the grade at t = 0, no brake; with a shift schedule, in the gear it cruises in), its
        fuel supply at t = 0 from t = 0, no events, until 120 km/h; None where the car cannot hold
        80 km/h or does not reach 120 km/h at that fuel supply."""
        model = self.model
        fuel, grade, _ = self.run.inputs_at(0.0)
        schedule = self.shift_schedule()
        try:
            if top_speed(model, fuel, grade, schedule) < SPEED_120_KMH:
                return None
            overrides = {"initial_mode": STEADY, "initial_speed": SPEED_80_KMH, "brake_force": 0.0}
            if schedule is not None:
                overrides["initial_gear"] = cruise_gear(model, SPEED_80_KMH, grade, schedule).gear
            derived = self.with_overrides(**overrides)
        except (NoEquilibriumError, ScenarioError):  # no steady state, or none at 80 km/h on this road
            return None
        run = replace(derived.run, events=(), stop_speed=SPEED_120_KMH, stop_on_steady_state=False)
        return replace(derived, name=f"{self.name}.kick_down", run=run, engine_fmu=self.engine_fmu,
                       vehicle_fmu=self.vehicle_fmu, transmission=self.transmission)

    @property
    def steps_limit(self) -> int:
        """The fixed-step run's steps; an adaptive run's most (MAX_STEPS)."""
        if self.coupling.adaptive:
            return MAX_STEPS
        return int(round(self.run.max_time / self.coupling.communication_step))


def _table(path: Path, name: str, table) -> StrictTable:
    return StrictTable(path, name, table, ScenarioError)


TABLES = ("scenario", "parameters", "transmission", "initial", "inputs", "events", "coupling", "stop", "record",
          "expected", "paper")
# Overrides that are not model parameters: keyword → (table, key) of the scenario file.
OVERRIDE_KEYS = {
    "name": ("scenario", "name"),
    "initial_mode": ("initial", "mode"),
    "idle_speed_rpm": ("initial", "idle_speed_rpm"),
    "initial_speed": ("initial", "speed"),
    "fuel_supply": ("inputs", "fuel_supply"),
    "road_grade_percent": ("inputs", "road_grade_percent"),
    "brake_force": ("inputs", "brake_force"),
    "scheme": ("coupling", "scheme"),
    "communication_step": ("coupling", "communication_step"),
    "step_control": ("coupling", "step_control"),
    "tolerance": ("coupling", "tolerance"),
    "pump_model": ("coupling", "pump_model"),
    "speed_interpolation": ("coupling", "speed_interpolation"),
    "max_time": ("stop", "max_time"),
    "initial_gear": ("transmission", "initial_gear"),
    "shift_schedule": ("transmission", "schedule"),
}


def overridable() -> Tuple[str, ...]:
    """The keywords `load_scenario` accepts as overrides."""
    parameters = (n for n, s in PARAMETERS_BY_NAME.items() if s.section != "initial_state")
    return tuple(sorted(OVERRIDE_KEYS)) + tuple(sorted(parameters))


def _apply_overrides(path: Path, document: dict, overrides: dict) -> dict:
    document = copy.deepcopy(document)
    for keyword, value in overrides.items():
        if keyword in OVERRIDE_KEYS:
            table, key = OVERRIDE_KEYS[keyword]
        elif keyword in PARAMETERS_BY_NAME and PARAMETERS_BY_NAME[keyword].section != "initial_state":
            table, key = "parameters", keyword
        else:
            raise ScenarioError(f"{path}: unknown override {keyword!r}; allowed: {', '.join(overridable())}")
        target = document.setdefault(table, {})
        if not isinstance(target, dict):
            raise ScenarioError(f"{path}: [{table}] must be a table")
        target[key] = value
    coupling = document.get("coupling")
    if isinstance(coupling, dict):  # a tolerance asks for adaptive steps, a step alone for fixed ones
        if "tolerance" in overrides and "step_control" not in overrides:
            coupling["step_control"] = "adaptive"
        elif "communication_step" in overrides and "step_control" not in overrides and "tolerance" not in overrides:
            coupling["step_control"] = "fixed"
            for key in ("tolerance", "min_step", "max_step"):
                coupling.pop(key, None)
    return document


def load_scenario(path, require_fmus: bool = True, **overrides) -> Scenario:
    """Load and check a scenario file, with `overrides` (see `overridable()`) applied to its
    values first; `require_fmus=False` lets the FMU files be missing (a sweep worker that builds
    its own). The tables are read in the file's order of meaning: what it runs ([scenario],
    [transmission], [parameters], [initial]), how ([coupling]), with which inputs and until when
    ([inputs], [events], [stop]), what it records, and what it expects."""
    path = resolved(arguments.path("path", path), ScenarioError)
    arguments.flag("require_fmus", require_fmus)
    document = read_toml(path, ScenarioError, "scenario file")
    unknown = sorted(set(document) - set(TABLES))
    if unknown:
        raise ScenarioError(f"{path}: unknown table [{unknown[0]}]; allowed: {', '.join(TABLES)}"
                            f"{kind_hint(document, 'scenario')}")
    return _scenario_from(path, document, require_fmus, overrides)


def _scenario_from(path: Path, original: dict, require_fmus: bool, overrides: dict) -> Scenario:
    """The scenario of a file's tables `original` (as read from `path`) with `overrides`."""
    document = _apply_overrides(path, original, overrides) if overrides else original

    head = _head(path, document, require_fmus)
    gearset = _transmission(path, document.get("transmission", {}), original.get("parameters", {}), head.data,
                            require_fmus)
    setup = gearset.get("setup")
    parameters = {**gearset.pop("parameters"), **_parameters(path, document.get("parameters", {}))}
    start = _initial(path, document.get("initial", {}), parameters, setup)
    try:
        head.data.parameters.replaced(parameters, f"{path}: [parameters]")
    except ParameterError as error:
        raise ScenarioError(str(error)) from None

    coupling = _coupling(path, document.get("coupling", {}), shifting=setup is not None)
    settings = _run_settings(path, document, start.speed)
    record_every, record_interval, extra = _recording(path, document.get("record", {}), settings, coupling, setup)
    expected = _expected(path, document.get("expected")) if "expected" in document else None
    paper = _paper(path, document.get("paper", {}))
    scenario = Scenario(path=path, name=head.name, description=head.description, data=head.data,
                        engine_fmu=head.engine_fmu, vehicle_fmu=head.vehicle_fmu, parameters=parameters,
                        initial_speed=start.speed, run=replace(settings, output_interval=coupling.communication_step),
                        coupling=coupling, record_every=record_every, record_interval=record_interval,
                        expected=expected, paper=paper, record_variables=extra, overrides=dict(overrides),
                        transmission=setup, document=copy.deepcopy(original))
    return _with_initial_state(scenario, start)


class _Head(NamedTuple):
    """The [scenario] table: its name, description, data set and FMU files."""
    name: str
    description: str
    data: PowertrainData
    engine_fmu: Path
    vehicle_fmu: Path


def _head(path: Path, document: dict, require_fmus: bool) -> _Head:
    head = _table(path, "scenario", document.get("scenario", {}))
    name = head.text("name")
    problem = safe_name_problem(name)
    if problem:
        head.fail("name", f"= {name!r}: {problem} (it names the results folder)")
    description = head.text("description", "")
    data_file = _existing_file(path, head, "data", required=True)
    engine_fmu = _existing_file(path, head, "engine_fmu", BUILD_DIR / "Engine.fmu", must_exist=require_fmus)
    vehicle_fmu = _existing_file(path, head, "vehicle_fmu", BUILD_DIR / "Vehicle.fmu", must_exist=require_fmus)
    head.finish()
    try:
        data = load_powertrain(data_file)
    except DataError as error:
        raise ScenarioError(f"{path}: [scenario] data: {error}") from None
    return _Head(name, description, data, engine_fmu, vehicle_fmu)


class _Start(NamedTuple):
    """The [initial] table: the start mode as written (None: the data's), speed, lock-up closed."""
    mode: Optional[str]
    speed: float
    locked: bool


def _initial(path: Path, table: dict, parameters: dict, setup) -> _Start:
    """The [initial] table, its parameters put into `parameters`."""
    initial = _table(path, "initial", table)
    mode = initial.text("mode", None, choices=INITIAL_MODES)
    if mode is not None:  # a steady start is the Engine's "stall" mode (pump settled) at the cruise fuel
        parameters["initial_mode"] = "stall" if mode == STEADY else mode
    idle = initial.number("idle_speed_rpm", None, lower=IDLE_RPM_RANGE[0], upper=IDLE_RPM_RANGE[1], unit="rpm")
    if idle is not None:
        parameters["idle_speed"] = idle * RAD_S_PER_RPM
    low, high = INITIAL_SPEED_RANGE
    initial_speed = initial.number("speed", 0.0, lower=low, upper=high, unit="m/s")
    if mode == STEADY and initial_speed <= 0.0:
        initial.fail("speed", f"= {initial_speed:g}: mode = \"steady\" needs a speed > 0 m/s to hold")
    locked_start = initial.boolean("lockup", False)
    if locked_start:  # the lock-up clutch closed at t = 0 (the Engine's and the ShiftControl's initial state)
        if mode in ("stall", "idle"):
            initial.fail("lockup", f"= true with mode = {mode!r}: a closed lock-up starts the pump at the turbine's "
                                   "speed; leave mode out or use \"steady\"")
        if setup is None or setup.controller().schedule.lockup is None:
            initial.fail("lockup", "= true: needs a [transmission] schedule with a [lockup] table, which keeps the "
                                   "clutch closed (without one nothing commands it and it opens at once)")
        parameters["initial_lockup_engagement"] = 1.0
    initial.finish()
    return _Start(mode, initial_speed, locked_start)


def _run_settings(path: Path, document: dict, initial_speed: float) -> RunSettings:
    """The [inputs], [events] and [stop] tables: the run's inputs over time and when it stops."""
    inputs = _table(path, "inputs", document.get("inputs", {}))
    fuel = inputs.number("fuel_supply", lower=0.0, upper=1.0)
    grade = _grade(inputs, 0.0)
    brake = _brake(inputs, 0.0)
    inputs.finish()
    events = _events(path, document.get("events", []))
    stop = _table(path, "stop", document.get("stop", {}))
    max_time = stop.number("max_time", 900.0, lower=0.0, lower_open=True, upper=MAX_TIME_LIMIT, unit="s")
    min_time = stop.number("min_time", None, lower=0.0, upper=max_time, unit="s",
                           what=f"at most max_time = {max_time:g} s")
    settings = RunSettings(
        fuel_supply=fuel, grade_angle=grade_percent_to_angle(grade), brake_force=brake, events=events,
        initial_speed=initial_speed, max_time=max_time,
        stop_on_steady_state=stop.boolean("steady_state", True),
        steady_acceleration=stop.number("steady_acceleration", 1e-4, lower=0.0, lower_open=True, unit="m/s2"),
        steady_pump_acceleration=stop.number("steady_pump_acceleration", 1e-2, lower=0.0, lower_open=True,
                                             unit="rad/s2"),
        min_time=min_time,
    )
    stop.finish()
    return settings


def _recording(path: Path, table: dict, settings: RunSettings, coupling: Coupling, setup) -> tuple:
    """The [record] table: (record every n-th step, the interval as given or None, extra variables);
    fixed steps must land on the record interval, the events and the shift control's samples."""
    record = _table(path, "record", table)
    max_time = settings.max_time
    interval = record.number("interval", None, lower=0.0, lower_open=True, upper=max_time, unit="s",
                             what=f"at most the run's max_time = {max_time:g} s")
    extra = _record_variables(record, record.get("variables", []))
    record.finish()
    record_interval = interval
    if coupling.adaptive:  # the master lands on every event, command change and the end; no grid
        return 1, record_interval, extra
    interval = coupling.communication_step if interval is None else interval
    record_every = check_timing(path, settings, coupling.communication_step, interval)
    if setup is not None:
        _on_grid(path, "transmission", "sample_period", setup.sample_period, coupling.communication_step)
    return record_every, record_interval, extra


def _with_initial_state(scenario: Scenario, start: _Start) -> Scenario:
    """`scenario` once its combination is known to make a model with an initial state (curve files
    load, i_c within the converter data, a locked start above idle, a steady start's cruise fuel)."""
    path, values, settings = scenario.path, scenario.model_parameters, scenario.run
    try:
        model = scenario.model
        if start.locked:
            engine_speed = model.engine_side.reducer.engine_speed(model.vehicle_side.driveline.turbine_speed(start.speed))
            if engine_speed < values.idle_speed:
                raise ScenarioError(
                    f"{path}: [initial] lockup = true at speed = {start.speed:g} m/s: the locked engine would turn at "
                    f"{rad_s_to_rpm(engine_speed):.0f} rpm in gear {values.initial_gear}, below its idle speed "
                    f"{rad_s_to_rpm(values.idle_speed):.0f} rpm; start faster or with the lock-up open")
        if start.mode == STEADY:
            cruise = cruise_fuel_supply(model, start.speed, settings.grade_angle, settings.brake_force,
                                        locked=start.locked)
            scenario = replace(scenario, run=replace(settings, initial_fuel_supply=cruise))
        initial_pump_speed(model.engine_side, values.initial_mode, values.idle_speed,
                           scenario.run.fuel_supply_at_start, model.vehicle_side.driveline.turbine_speed(start.speed))
    except (DataError, ParameterError) as error:
        raise ScenarioError(f"{path}: {error}") from None
    except (NoEquilibriumError, ArithmeticError) as error:
        raise ScenarioError(f"{path}: [initial] mode = {start.mode or values.initial_mode!r}: no initial state: "
                            f"{error}") from None
    return scenario


# The top-level table that tells each kind of file, and the command that takes it.
FILE_KINDS = {"scenario": ("a scenario file", "hdtc run"), "sweep": ("a sweep file", "hdtc sweep"),
              "optimize": ("an optimisation file", "hdtc optimize"),
              "vehicle": ("a data file", "a scenario as its [scenario] data"),
              "schedule": ("a shift schedule", "a scenario as its [transmission] schedule")}


def kind_hint(document: dict, expected: str) -> str:
    """'; it looks like a sweep file: give it to hdtc sweep' where a file of another kind was given."""
    for table, (kind, use) in FILE_KINDS.items():
        if table != expected and table in document:
            return f"; it looks like {kind}: give it to {use}"
    return ""


def check_timing(path: Path, settings: RunSettings, step: float, interval: float) -> int:
    """Every time of the run on the communication grid of `step`, within the run, and the run
    not longer than MAX_STEPS steps; returns the steps per recorded sample."""
    ratio = settings.max_time / step
    steps = round(ratio) if abs(ratio - round(ratio)) <= 1e-9 * ratio else math.ceil(ratio)  # 200 s / 1e-4 s: 2,000,000
    if steps > MAX_STEPS:
        raise ScenarioError(
            f"{path}: a run of max_time = {settings.max_time:g} s at communication step {step:g} s takes "
            f"{steps:,} steps, more than the {MAX_STEPS:,} allowed: use a larger step or a shorter run")
    _on_grid(path, "stop", "max_time", settings.max_time, step)
    _on_grid(path, "record", "interval", interval, step)
    seen = {}
    for k, event in enumerate(settings.events):
        where = f"events[{k}]"
        if event.time >= settings.max_time:
            raise ScenarioError(f"{path}: [{where}] time = {event.time:g} s: must be before the end of the run, "
                                f"max_time = {settings.max_time:g} s")
        if event.time in seen:
            raise ScenarioError(f"{path}: [{where}] time = {event.time:g} s: events[{seen[event.time]}] is at the "
                                "same time; give both changes in one event")
        seen[event.time] = k
        _on_grid(path, where, "time", event.time, step)
    return int(round(interval / step))


def _grade(table: StrictTable, default):
    low, high = GRADE_PERCENT_RANGE
    return table.number("road_grade_percent", default, lower=low, upper=high, unit="%",
                        what="100 tan u, at most 45 degrees either way")


def _brake(table: StrictTable, default):
    low, high = BRAKE_FORCE_RANGE
    return table.number("brake_force", default, lower=low, upper=high, unit="N")


def _existing_file(path: Path, table: StrictTable, key: str, default: Path = None, required=False,
                   must_exist: bool = True, value: Optional[str] = None) -> Path:
    """A file named by `key` (or the `value` already read from it), relative to the scenario."""
    value = table.text(key, MISSING if required else None) if value is None else value
    target = default if value is None else resolved(path.parent / value, ScenarioError)
    if must_exist and not target.is_file():
        hint = " (build them with `hdtc build`)" if key.endswith("_fmu") else ""
        what = "is not a file" if target.exists() else "no such file"
        raise ScenarioError(f"{path}: [{table.name}] {key}: {what} {target}{hint}")
    return target


def _parameters(path: Path, table) -> dict:
    reader = _table(path, "parameters", table)
    values = {}
    for key in list(table):
        spec = PARAMETERS_BY_NAME.get(key)
        if spec is None or spec.section == "initial_state":
            allowed = ", ".join(sorted(n for n, s in PARAMETERS_BY_NAME.items() if s.section != "initial_state"))
            reader.fail(key, f"is not a model parameter; allowed: {allowed} (initial state: table [initial])")
        value = reader.get(key)
        try:
            values[key] = spec.check(value, f"{path}: [parameters] {key}")
        except ParameterError as error:
            raise ScenarioError(str(error)) from None
        if spec.unit == "path":  # data files are named relative to the scenario file
            target = resolved(path.parent / value, ScenarioError)
            if not target.is_file():
                reader.fail(key, f"= {value!r}: no such file {target}")
            values[key] = str(target)
    return values


GEAR_KEYS = ("gear_count", "planetary_ratio", "planetary_efficiency") + tuple(
    f"gear_{what}_{k}" for what in ("ratio", "efficiency") for k in range(2, MAX_GEARS + 1))
SHIFT_KEYS = {"upshift_torque_rise": "upshift_torque_rise", "downshift_torque_dip": "downshift_torque_dip",
              "shift_min_torque_N_m": "shift_min_torque"}


def _transmission(path: Path, table, file_parameters, data: PowertrainData, require_fmus: bool) -> dict:
    """[transmission]: the gears (as model parameters), the initial gear, and the shift control.

    Returns {"parameters": {...}, "setup": TransmissionSetup or None}."""
    if not table:
        return {"parameters": {}, "setup": None}
    reader = _table(path, "transmission", table)
    clash = sorted(set(file_parameters) & set(GEAR_KEYS)) if isinstance(file_parameters, dict) else []
    if clash:
        raise ScenarioError(f"{path}: [parameters] {clash[0]}: the gears are given in [transmission] gear_ratios "
                            "(and gear_efficiencies); give them in one place")
    ratios = reader.numbers("gear_ratios", f"the ratio of each gear, gear 1 first, 1 to {MAX_GEARS} of them")
    if len(ratios) > MAX_GEARS:
        reader.fail("gear_ratios", f"has {len(ratios)} entries: at most {MAX_GEARS} gears")
    efficiencies = reader.get("gear_efficiencies", [data.parameters.planetary_efficiency] * len(ratios))
    if not isinstance(efficiencies, list) or len(efficiencies) != len(ratios):
        reader.fail("gear_efficiencies", f"= {efficiencies!r}: must be an array of {len(ratios)} efficiencies, "
                                         "one per gear")
    names = [("planetary_ratio", "planetary_efficiency")] + [
        (f"gear_ratio_{k}", f"gear_efficiency_{k}") for k in range(2, len(ratios) + 1)]
    values = {"gear_count": len(ratios)}
    for (ratio_name, efficiency_name), ratio, efficiency in zip(names, ratios, efficiencies):
        values[ratio_name], values[efficiency_name] = ratio, efficiency
    for key, name in SHIFT_KEYS.items():
        value = reader.number(key, None)
        if value is not None:
            values[name] = value
    gear = reader.get("initial_gear", 1)
    if isinstance(gear, bool) or not isinstance(gear, int) or not 1 <= gear <= len(ratios):
        reader.fail("initial_gear", f"= {gear!r}: must be a gear from 1 to {len(ratios)}")
    values["initial_gear"] = gear
    for name, value in values.items():
        try:
            values[name] = PARAMETERS_BY_NAME[name].check(value, f"{path}: [transmission] {name}")
        except ParameterError as error:
            raise ScenarioError(str(error)) from None
    setup = None
    schedule = reader.text("schedule", None)
    fmu = reader.text("shift_control_fmu", None)
    period = reader.number("sample_period", 0.1, lower=1e-3, upper=10.0, unit="s")
    delay = reader.number("decision_delay", 0.0, lower=0.0, upper=10.0, unit="s")
    try:
        delay_samples(delay, period)
    except ValueError as error:
        reader.fail("decision_delay", "=" + str(error).split("=", 1)[1])
    if schedule is not None:
        schedule_file = resolved(path.parent / schedule, ScenarioError)
        try:
            loaded = load_shift_schedule(schedule_file)
        except DataError as error:
            raise ScenarioError(f"{path}: [transmission] schedule: {error}") from None
        if loaded.gear_count != len(ratios):
            reader.fail("schedule", f"= {schedule!r}: the schedule is for {loaded.gear_count} gears, the "
                                    f"transmission has {len(ratios)}")
        fmu_file = _existing_file(path, reader, "shift_control_fmu", BUILD_DIR / "ShiftControl.fmu",
                                  must_exist=require_fmus, value=fmu)
        setup = TransmissionSetup(schedule_file, fmu_file, period, delay)
    elif fmu is not None:
        reader.fail("shift_control_fmu", "needs a schedule: give [transmission] schedule = \"<file>\"")
    reader.finish()
    return {"parameters": values, "setup": setup}


def _coupling(path: Path, table, shifting: bool = False) -> Coupling:
    """The [coupling] table. With a shift control (`shifting`) and fixed steps the turbine speed
    stays linear unless the file says otherwise: the cubic's gain is below the error of the shifts'
    coupling there, and the shift decisions at the samples are discontinuous in the speed; adaptive
    steps are cubic, which gives the rates at the steps' ends that sampling within a step needs
    (docs/coupling.md)."""
    reader = _table(path, "coupling", table)
    scheme = reader.text("scheme", DEFAULT_SCHEME, choices=SCHEMES)
    step = reader.number("communication_step", DEFAULT_COMMUNICATION_STEP, lower=SMALLEST_STEP,
                         upper=LARGEST_STEP, unit="s")
    iterations = reader.get("max_iterations", Coupling.max_iterations)
    if isinstance(iterations, bool) or not isinstance(iterations, int) or not 1 <= iterations <= 100:
        reader.fail("max_iterations", f"= {iterations!r}: must be an integer in [1, 100]")
    # adaptive unless the file asks for fixed steps (a communication_step without a tolerance, or
    # a scheme without the error estimate)
    fixed = scheme not in ADAPTIVE_SCHEMES or (reader.has("communication_step") and not reader.has("tolerance"))
    control = reader.text("step_control", "fixed" if fixed else "adaptive", choices=STEP_CONTROLS)
    if control == "adaptive" and scheme not in ADAPTIVE_SCHEMES:
        reader.fail("step_control", f"= \"adaptive\" needs the scheme {' or '.join(ADAPTIVE_SCHEMES)} (its error "
                                    f"estimate); scheme = {scheme!r} steps with step_control = \"fixed\"")
    for key in ("tolerance", "min_step", "max_step"):
        if reader.has(key) and control != "adaptive":
            reader.fail(key, "applies to step_control = \"adaptive\" only")
    for key in ("pump_model", "speed_interpolation"):
        if reader.has(key) and scheme not in PUMP_MODEL_SCHEMES:
            reader.fail(key, f"applies to the schemes {' and '.join(PUMP_MODEL_SCHEMES)} only "
                             f"(scheme = {scheme!r} holds the exchanged values)")
    min_step = reader.number("min_step", DEFAULT_MIN_STEP, lower=SMALLEST_STEP, upper=LARGEST_STEP, unit="s")
    max_step = reader.number("max_step", max(DEFAULT_MAX_STEP, min_step), lower=min_step, upper=MAX_TIME_LIMIT,
                             unit="s", what=f"at least min_step = {min_step:g} s")
    if control == "adaptive" and not min_step <= step <= max_step:
        reader.fail("communication_step", f"= {step:g} s: the first adaptive step must lie in [min_step, max_step] "
                                          f"= [{min_step:g}, {max_step:g}] s")
    coupling = Coupling(
        scheme=scheme, communication_step=step, max_iterations=iterations,
        iteration_tolerance=reader.number("iteration_tolerance", Coupling.iteration_tolerance, lower=0.0,
                                          lower_open=True, upper=1.0),
        step_control=control, min_step=min_step, max_step=max_step,
        pump_model=reader.boolean("pump_model", Coupling.pump_model),
        speed_interpolation=reader.text("speed_interpolation",
                                        "linear" if shifting and control != "adaptive" else Coupling.speed_interpolation,
                                        choices=SPEED_INTERPOLATIONS),
        tolerance=reader.number("tolerance", DEFAULT_TOLERANCE, lower=1e-10, upper=1e-1),
        engine_max_substep=reader.number("engine_max_substep", Coupling.engine_max_substep, lower=SMALLEST_STEP,
                                         upper=LARGEST_STEP, unit="s"),
        vehicle_max_substep=reader.number("vehicle_max_substep", Coupling.vehicle_max_substep, lower=SMALLEST_STEP,
                                          upper=LARGEST_STEP, unit="s"),
    )
    reader.finish()
    return coupling


def _on_grid(path: Path, table: str, key: str, value: float, step: float):
    count = value / step
    if abs(count - round(count)) > 1e-9 * max(1.0, count) or round(count) < 1:
        suggestion = max(round(count), 1) * step
        raise ScenarioError(
            f"{path}: [{table}] {key} = {value:g} s is not on the communication grid of step {step:g} s "
            f"(must be a multiple, e.g. {suggestion:g} s)"
        )


def _record_variables(reader: StrictTable, names) -> Tuple[Tuple[str, str], ...]:
    """Extra outputs to record, as "engine.<output>" or "vehicle.<output>"."""
    from hdtc_fmi.variables import FMU_VARIABLES

    if not isinstance(names, list):
        reader.fail("variables", f"= {names!r}: must be an array of names like \"engine.reducer_torque\"")
    outputs = {role: {v.name for v in FMU_VARIABLES[model] if v.causality == "output"}
               for role, model in (("engine", "Engine"), ("vehicle", "Vehicle"))}
    result = []
    for name in names:
        role, _, variable = name.partition(".") if isinstance(name, str) else ("", "", "")
        if role not in outputs or variable not in outputs[role]:
            known = ", ".join(f"{r}.{v}" for r in outputs for v in sorted(outputs[r]) if v not in SERIES_NAMES)
            reader.fail("variables", f"entry {name!r} is not an FMU output; allowed: {known}")
        if variable in SERIES_NAMES or (role, variable) in result:
            reader.fail("variables", f"entry {name!r} is recorded already")
        result.append((role, variable))
    return tuple(result)


def _events(path: Path, events) -> Tuple[Event, ...]:
    if not isinstance(events, list):
        raise ScenarioError(f"{path}: [[events]] must be an array of tables")
    result = []
    for k, table in enumerate(events):
        reader = _table(path, f"events[{k}]", table)
        time = reader.number("time", lower=0.0, lower_open=True, upper=MAX_TIME_LIMIT, unit="s")
        grade = _grade(reader, None)
        event = Event(
            time=time,
            fuel_supply=reader.number("fuel_supply", None, lower=0.0, upper=1.0),
            grade_angle=None if grade is None else grade_percent_to_angle(grade),
            brake_force=_brake(reader, None),
        )
        reader.finish()
        if event.fuel_supply is None and event.grade_angle is None and event.brake_force is None:
            reader.fail("time", f"= {time:g}: the event changes nothing (give fuel_supply, road_grade_percent "
                                "or brake_force)")
        result.append(event)
    return tuple(result)


def _expected(path: Path, table) -> Expected:
    reader = _table(path, "expected", table)
    source = reader.text("source")
    default = reader.number("relative_tolerance", DEFAULT_RELATIVE_TOLERANCE, lower=0.0, lower_open=True, upper=1.0)
    metrics_table = _table(path, "expected.metrics", reader.get("metrics"))
    metrics = {}
    for key in list(metrics_table.table):
        if key not in METRIC_KEYS:
            metrics_table.fail(key, f"is not a metric; allowed: {', '.join(METRIC_KEYS)}")
        metrics[key] = metrics_table.number(key)
    tolerance_table = _table(path, "expected.tolerances", reader.get("tolerances", {}))
    tolerances = {key: default for key in metrics}
    for key in list(tolerance_table.table):
        if key not in metrics:
            tolerance_table.fail(key, "has no expected value in [expected.metrics]")
        tolerances[key] = tolerance_table.number(key, lower=0.0, lower_open=True, upper=1.0)
    reader.finish()
    return Expected(source, metrics, tolerances)


PAPER_KEYS = ("dynamic_factor_max", "speed_at_dynamic_factor_max", "max_speed", "max_acceleration",
              "max_grade_percent_paper")


def _paper(path: Path, table) -> Dict[str, float]:
    reader = _table(path, "paper", table)
    values = {}
    for key in list(table):
        if key not in PAPER_KEYS:
            reader.fail(key, f"is not a Table 5 column; allowed: {', '.join(PAPER_KEYS)}")
        values[key] = reader.number(key)
    return values
