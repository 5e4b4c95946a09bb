"""Scenario files: what to run, how to couple, when to stop, and what to expect (docs/scenarios.md).

A scenario is validated completely when it is loaded, before time 0: unknown keys, wrong types,
values out of range, event times off the communication grid, missing files. Every problem is a
`ScenarioError` naming the file, the key and what is allowed. Checks that need the FMUs
(variables, causality, units) are in `harness.fmus.check_connections`.
"""
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Dict, Optional, Tuple

from hdtc_physics.data import (
    DataError,
    PowertrainData,
    load_converter_characteristic,
    load_full_load_curve,
    load_powertrain,
)
from hdtc_physics.assembly import make_powertrain
from hdtc_physics.metrics import METRIC_KEYS
from hdtc_physics.parameters import PARAMETERS_BY_NAME, ParameterError
from hdtc_physics.run import Event, RunSettings
from hdtc_physics.tomlfile import MISSING, StrictTable, read_toml
from hdtc_physics.units import RAD_S_PER_RPM, grade_percent_to_angle

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_FMU_FOLDER = ROOT / "build" / "fmus"
SCHEMES = ("interface-jacobian", "gauss-seidel", "jacobi", "iterative")
DEFAULT_SCHEME = "interface-jacobian"
DEFAULT_COMMUNICATION_STEP = 0.05  # s; the coupling study (docs/coupling.md) behind this choice
DEFAULT_RELATIVE_TOLERANCE = 1e-3


class ScenarioError(ValueError):
    """A scenario that cannot be run; the message names file, key and what is allowed."""


@dataclass(frozen=True)
class Coupling:
    scheme: str = DEFAULT_SCHEME
    communication_step: float = DEFAULT_COMMUNICATION_STEP
    max_iterations: int = 4
    tolerance: float = 1e-9  # iterative: relative change of the turbine torque that ends the iteration
    engine_max_substep: float = 0.025
    vehicle_max_substep: float = 0.05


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
    def steps_limit(self) -> int:
        return int(round(self.run.max_time / self.coupling.communication_step))


def _table(path: Path, name: str, table) -> StrictTable:
    return StrictTable(path, name, table, ScenarioError)


TABLES = ("scenario", "parameters", "initial", "inputs", "events", "coupling", "stop", "record", "expected", "paper")


def load_scenario(path, require_fmus: bool = True) -> Scenario:
    """Load and check a scenario file; `require_fmus=False` lets the FMU files be missing (a sweep
    worker that builds its own)."""
    path = Path(path).resolve()
    document = read_toml(path, ScenarioError, "scenario file")
    unknown = sorted(set(document) - set(TABLES))
    if unknown:
        raise ScenarioError(f"{path}: unknown table [{unknown[0]}]; allowed: {', '.join(TABLES)}")

    head = _table(path, "scenario", document.get("scenario", {}))
    name = head.text("name")
    description = head.text("description", "")
    data_file = _existing_file(path, head, "data", required=True)
    engine_fmu = _existing_file(path, head, "engine_fmu", DEFAULT_FMU_FOLDER / "Engine.fmu", must_exist=require_fmus)
    vehicle_fmu = _existing_file(path, head, "vehicle_fmu", DEFAULT_FMU_FOLDER / "Vehicle.fmu",
                                 must_exist=require_fmus)
    head.finish()
    try:
        data = load_powertrain(data_file)
    except DataError as error:
        raise ScenarioError(f"{path}: [scenario] data: {error}") from None

    parameters = _parameters(path, document.get("parameters", {}))
    initial = _table(path, "initial", document.get("initial", {}))
    mode = initial.text("mode", None, choices=PARAMETERS_BY_NAME["initial_mode"].choices)
    if mode is not None:
        parameters["initial_mode"] = mode
    idle = initial.number("idle_speed_rpm", None, lower=0.0, lower_open=True, unit="rpm")
    if idle is not None:
        parameters["idle_speed"] = idle * RAD_S_PER_RPM
    initial_speed = initial.number("speed", 0.0, unit="m/s")
    initial.finish()
    try:
        data.parameters.replaced(parameters, f"{path}: [parameters]")
    except ParameterError as error:
        raise ScenarioError(str(error)) from None

    coupling = _coupling(path, document.get("coupling", {}))
    step = coupling.communication_step
    inputs = _table(path, "inputs", document.get("inputs", {}))
    fuel = inputs.number("fuel_supply", lower=0.0, upper=1.0)
    grade = inputs.number("road_grade_percent", 0.0, unit="%")
    brake = inputs.number("brake_force", 0.0, lower=0.0, unit="N")
    inputs.finish()
    events = _events(path, document.get("events", []), step)

    stop = _table(path, "stop", document.get("stop", {}))
    max_time = stop.number("max_time", 900.0, lower=0.0, lower_open=True, unit="s")
    settings = RunSettings(
        fuel_supply=fuel, grade_angle=grade_percent_to_angle(grade), brake_force=brake, events=events,
        initial_speed=initial_speed, max_time=max_time,
        stop_on_steady_state=stop.boolean("steady_state", True),
        steady_acceleration=stop.number("steady_acceleration", 1e-4, lower=0.0, lower_open=True, unit="m/s2"),
        steady_pump_acceleration=stop.number("steady_pump_acceleration", 1e-2, lower=0.0, lower_open=True,
                                             unit="rad/s2"),
        min_time=stop.number("min_time", None, lower=0.0, unit="s"),
    )
    stop.finish()
    _on_grid(path, "stop", "max_time", max_time, step)

    record = _table(path, "record", document.get("record", {}))
    interval = record.number("interval", step, lower=0.0, lower_open=True, unit="s")
    extra = _record_variables(record, record.get("variables", []))
    record.finish()
    _on_grid(path, "record", "interval", interval, step)

    expected = _expected(path, document.get("expected")) if "expected" in document else None
    paper = _paper(path, document.get("paper", {}))
    scenario = Scenario(path=path, name=name, description=description, data=data, engine_fmu=engine_fmu,
                        vehicle_fmu=vehicle_fmu, parameters=parameters, initial_speed=initial_speed,
                        run=replace(settings, output_interval=interval), coupling=coupling,
                        record_every=int(round(interval / step)), expected=expected, paper=paper,
                        record_variables=extra)
    try:  # the combination must make a model: curve files load, i_c within the converter data, ...
        make_powertrain(scenario.model_data)
    except (DataError, ParameterError) as error:
        raise ScenarioError(f"{path}: {error}") from None
    return scenario


def _existing_file(path: Path, table: StrictTable, key: str, default: Path = None, required=False,
                   must_exist: bool = True) -> Path:
    value = table.text(key, MISSING if required else None)
    target = default if value is None else (path.parent / value).resolve()
    if must_exist and not target.is_file():
        hint = " (build them with `hdtc build`)" if key.endswith("_fmu") else ""
        raise ScenarioError(f"{path}: [scenario] {key}: no such file {target}{hint}")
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
            target = (path.parent / value).resolve()
            if not target.is_file():
                reader.fail(key, f"= {value!r}: no such file {target}")
            values[key] = str(target)
    return values


def _coupling(path: Path, table) -> Coupling:
    reader = _table(path, "coupling", table)
    scheme = reader.text("scheme", DEFAULT_SCHEME, choices=SCHEMES)
    step = reader.number("communication_step", DEFAULT_COMMUNICATION_STEP, lower=0.0, lower_open=True, unit="s")
    iterations = reader.get("max_iterations", Coupling.max_iterations)
    if isinstance(iterations, bool) or not isinstance(iterations, int) or iterations < 1:
        reader.fail("max_iterations", f"= {iterations!r}: must be an integer >= 1")
    coupling = Coupling(
        scheme=scheme, communication_step=step, max_iterations=iterations,
        tolerance=reader.number("tolerance", Coupling.tolerance, lower=0.0, lower_open=True),
        engine_max_substep=reader.number("engine_max_substep", Coupling.engine_max_substep, lower=0.0,
                                         lower_open=True, unit="s"),
        vehicle_max_substep=reader.number("vehicle_max_substep", Coupling.vehicle_max_substep, lower=0.0,
                                          lower_open=True, unit="s"),
    )
    reader.finish()
    return coupling


def _on_grid(path: Path, table: str, key: str, value: float, step: float):
    count = value / step
    if abs(count - round(count)) > 1e-9 * max(1.0, count):
        raise ScenarioError(
            f"{path}: [{table}] {key} = {value:g} s is not on the communication grid of step {step:g} s "
            f"(must be a multiple, e.g. {round(count) * step:g} s)"
        )


def _record_variables(reader: _table, names) -> Tuple[Tuple[str, str], ...]:
    """Extra outputs to record, as "engine.<output>" or "vehicle.<output>"."""
    from hdtc_fmi.variables import FMU_VARIABLES

    from .master import COLUMNS

    if not isinstance(names, list):
        reader.fail("variables", f"= {names!r}: must be an array of names like \"engine.reducer_torque\"")
    outputs = {role: {v.name for v in FMU_VARIABLES[model] if v.causality == "output"}
               for role, model in (("engine", "Engine"), ("vehicle", "Vehicle"))}
    result = []
    for name in names:
        role, _, variable = name.partition(".") if isinstance(name, str) else ("", "", "")
        if role not in outputs or variable not in outputs[role]:
            known = ", ".join(f"{r}.{v}" for r in outputs for v in sorted(outputs[r]) if v not in COLUMNS)
            reader.fail("variables", f"entry {name!r} is not an FMU output; allowed: {known}")
        if variable in COLUMNS or (role, variable) in result:
            reader.fail("variables", f"entry {name!r} is recorded already")
        result.append((role, variable))
    return tuple(result)


def _events(path: Path, events, step: float) -> Tuple[Event, ...]:
    if not isinstance(events, list):
        raise ScenarioError(f"{path}: [[events]] must be an array of tables")
    result = []
    for k, table in enumerate(events):
        reader = _table(path, f"events[{k}]", table)
        time = reader.number("time", lower=0.0, lower_open=True, unit="s")
        _on_grid(path, f"events[{k}]", "time", time, step)
        grade = reader.number("road_grade_percent", None, unit="%")
        event = Event(
            time=time,
            fuel_supply=reader.number("fuel_supply", None, lower=0.0, upper=1.0),
            grade_angle=None if grade is None else grade_percent_to_angle(grade),
            brake_force=reader.number("brake_force", None, lower=0.0, unit="N"),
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
    default = reader.number("relative_tolerance", DEFAULT_RELATIVE_TOLERANCE, lower=0.0, lower_open=True)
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
            tolerance_table.fail(key, f"has no expected value in [expected.metrics]")
        tolerances[key] = tolerance_table.number(key, lower=0.0, lower_open=True)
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
