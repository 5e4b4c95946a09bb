"""The co-simulation master: steps the Engine and Vehicle FMUs together (docs/coupling.md).

Torque forward, speed back: the vehicle's `turbine_speed` (no direct feedthrough) feeds the
engine, the engine's `turbine_torque` (direct feedthrough on turbine speed) feeds the vehicle.
Time is t_k = k·h from the integer step count k. Coupling schemes, per step t_k → t_k+1:

* ``gauss-seidel``: vehicle steps with M_T(t_k) held; engine steps with the new ω_T(t_k+1) held;
* ``jacobi``: both step with the values of t_k, then exchange the outputs both have at t_k+1
  (the engine's torque still from the turbine speed of t_k, as in libcosim's fixed-step algorithm);
* ``interface-jacobian`` (default): Gauss–Seidel, where the vehicle expands the turbine torque
  within its step, M_T ≈ M_T(t_k) + ∂M_T/∂ω_T·(ω_T − ω_T(t_k)) + (dM_T/dt)_pump·(t − t_k), from
  two extra engine outputs, and the engine ramps ω_T linearly from ω_T(t_k) to ω_T(t_k+1). The
  stiff dependence of the converter torque on the turbine speed is then inside the vehicle's
  integrator rather than in the coupling: second order instead of first;
* ``iterative``: the step is repeated from saved FMU states (fmi2Get/SetFMUstate) with the
  torque and speed ramps of the previous pass, until the turbine torque at t_k+1 settles.
"""
import time as wallclock
from dataclasses import dataclass
from typing import Callable, Dict, List, Optional

import numpy as np

from hdtc_physics.assembly import make_powertrain, side_parameters
from hdtc_physics.metrics import compute_metrics
from hdtc_physics.outputs import INPUT_COLUMNS

from ..core import interrupts
from ..core.progress import RunProgress
from ..core.errors import FmuFileError, SimulationError
from ..scenarios.scenario import Scenario
from .fmus import FmuInstance

VEHICLE_RECORD = ("vehicle_speed", "acceleration", "dynamic_factor", "tractive_force", "aero_drag",
                  "distance", "turbine_speed")
ENGINE_RECORD = ("turbine_torque", "pump_speed", "engine_speed", "engine_torque", "pump_torque",
                 "speed_ratio", "torque_ratio", "converter_efficiency", "pump_acceleration")
COLUMNS = ("time",) + INPUT_COLUMNS + VEHICLE_RECORD + ENGINE_RECORD  # = outputs.SERIES_NAMES (a test checks)
ACCELERATION_COLUMN = VEHICLE_RECORD.index("acceleration")
# The exchanged variables: (from FMU, output) → (to FMU, input), and the inputs the master drives.
CONNECTIONS = (
    ("vehicle", "turbine_speed", "engine", "turbine_speed"),
    ("engine", "turbine_torque", "vehicle", "turbine_torque"),
    ("engine", "turbine_torque_speed_derivative", "vehicle", "turbine_torque_speed_derivative"),
    ("engine", "turbine_torque_rate", "vehicle", "turbine_torque_rate"),
)
DRIVEN_INPUTS = (("engine", "fuel_supply", "1"), ("engine", "turbine_acceleration", "rad/s2"),
                 ("vehicle", "road_grade", "rad"), ("vehicle", "brake_force", "N"))


@dataclass
class CosimResult:
    scenario: str
    series: Dict[str, np.ndarray]
    metrics: dict
    steady_state_reached: bool
    complete: bool
    error: Optional[str]
    end_time: float
    communication_steps: int
    wall_time: float
    iterations: int
    warnings: List[str]


def connection_problems(engine: FmuInstance, vehicle: FmuInstance) -> List[str]:
    """What the two FMU files lack for the master's connections (names, causality, units)."""
    fmus = {"engine": engine, "vehicle": vehicle}
    problems = []

    def variable(role, name, causality):
        found = fmus[role].variables.get(name)
        if found is None:
            problems.append(f"{role} FMU {fmus[role].path.name} has no variable {name!r}")
        elif found.causality != causality:
            problems.append(f"{role}.{name} has causality {found.causality!r}, the connection needs {causality!r}")
        else:
            return found
        return None

    for source_role, source, target_role, target in CONNECTIONS:
        a, b = variable(source_role, source, "output"), variable(target_role, target, "input")
        if a is not None and b is not None and a.unit != b.unit:
            problems.append(f"{source_role}.{source} [{a.unit}] -> {target_role}.{target} [{b.unit}]: units differ")
    for role, name, unit in DRIVEN_INPUTS:
        found = variable(role, name, "input")
        if found is not None and found.unit != unit:
            problems.append(f"{role}.{name} has unit {found.unit!r}, the master drives it in {unit!r}")
    for role, names in (("vehicle", VEHICLE_RECORD), ("engine", ENGINE_RECORD)):
        for name in names:
            variable(role, name, "output")
    return problems


def fmu_parameters(scenario: Scenario, role: str) -> Dict[str, object]:
    """Values of the scenario's data set and overrides for the parameters of one FMU."""
    parameters = scenario.model_parameters
    values = {name: getattr(parameters, name) for name in side_parameters(parameters.__dict__, role)}
    coupling = scenario.coupling
    if role == "engine":
        values.update(full_load_curve_file=parameters.full_load_curve_file,
                      converter_file=parameters.converter_file, initial_mode=parameters.initial_mode,
                      idle_speed=parameters.idle_speed, max_substep=coupling.engine_max_substep)
    else:
        values.update(initial_speed=scenario.initial_speed, initial_gear=parameters.initial_gear,
                      max_substep=coupling.vehicle_max_substep)
    return values


def run_cosimulation(scenario: Scenario, *, progress: bool = False,
                     step_callback: Optional[Callable[[float], None]] = None,
                     instances: Optional[tuple] = None) -> CosimResult:
    """Co-simulate one scenario with fresh FMU instances (or the given (engine, vehicle) pair,
    anything with `FmuInstance`'s interface)."""
    started = wallclock.perf_counter()
    engine, vehicle = instances or (FmuInstance(scenario.engine_fmu, f"engine[{scenario.name}]"),
                                    FmuInstance(scenario.vehicle_fmu, f"vehicle[{scenario.name}]"))
    rows: List[tuple] = []
    error = None
    steps = 0
    steady = False
    iterations = 0
    problems = connection_problems(engine, vehicle)
    if problems:
        raise FmuFileError(f"{scenario.path}: the FMUs do not fit the master's connections: {'; '.join(problems)}")
    bar = RunProgress(progress, scenario.name, scenario.run, "co-simulation")
    try:
        with interrupts.deferred():  # a signal stops the run at the next communication point
            master = Master(scenario, engine, vehicle, rows)
            steps, steady, iterations = master.run(bar, step_callback)
    except SimulationError as failure:
        error = str(failure)
    finally:
        bar.close()
        warnings = engine.warnings + vehicle.warnings
        engine.close()
        vehicle.close()
    columns = COLUMNS + tuple(name for _, name in scenario.record_variables)
    series = {name: np.array([row[k] for row in rows]) for k, name in enumerate(columns)}
    metrics = {}
    if len(rows) >= 3:
        vehicle_side = make_powertrain(scenario.model_data).transmission.side(1)
        metrics = compute_metrics(
            series,
            rolling_resistance_coefficient=vehicle_side.rolling_resistance_coefficient,
            rotating_mass_coefficient=vehicle_side.rotating_mass_coefficient,
            gravity=vehicle_side.gravity,
        )
    end_time = float(series["time"][-1]) if rows else 0.0
    return CosimResult(scenario.name, series, metrics, steady, error is None, error, end_time, steps,
                       wallclock.perf_counter() - started, iterations, warnings)


class Master:
    """The stepping loop; one instance per run."""

    def __init__(self, scenario: Scenario, engine: FmuInstance, vehicle: FmuInstance, rows: List[tuple]):
        self.scenario, self.engine, self.vehicle, self.rows = scenario, engine, vehicle, rows
        self.step = scenario.coupling.communication_step
        self.scheme = scenario.coupling.scheme
        self.engine_speed_in = engine.port(["turbine_speed"])
        self.engine_ramp_in = engine.port(["turbine_acceleration"])
        self.engine_fuel_in = engine.port(["fuel_supply"])
        self.engine_out = engine.port(["turbine_torque", "turbine_torque_speed_derivative",
                                       "turbine_torque_rate", "pump_acceleration"])
        self.engine_record = engine.port(ENGINE_RECORD)
        self.vehicle_torque_in = vehicle.port(["turbine_torque", "turbine_torque_speed_derivative",
                                               "turbine_torque_rate"])
        self.vehicle_road_in = vehicle.port(["road_grade", "brake_force"])
        self.vehicle_speed_out = vehicle.port(["turbine_speed"])
        self.vehicle_state_out = vehicle.port(["vehicle_speed"])
        self.vehicle_acceleration_out = vehicle.port(["acceleration"])
        self.vehicle_record = vehicle.port(VEHICLE_RECORD)
        # extra recorded outputs: one port per FMU, read back in the scenario's order
        extra = scenario.record_variables
        names = {role: [n for r, n in extra if r == role] for role in ("engine", "vehicle")}
        self.extra_ports = {role: fmu.port(names[role]) for role, fmu in (("engine", engine), ("vehicle", vehicle))
                            if names[role]}
        self.extra_positions = [(role, names[role].index(name)) for role, name in extra]
        self.uses_jacobian = self.scheme in ("interface-jacobian", "iterative")

    # -- initialization -------------------------------------------------------------------------
    def initialize(self, inputs):
        scenario, engine, vehicle = self.scenario, self.engine, self.vehicle
        fuel, grade, brake = inputs
        vehicle.instantiate(fmu_parameters(scenario, "vehicle"))
        self.vehicle_road_in.write((grade, brake))
        vehicle.exit_initialization()
        turbine_speed = self.vehicle_speed_out.read()[0]
        engine.instantiate(fmu_parameters(scenario, "engine"))
        # the pump's initial state is found at the fuel of the start (a steady start: the cruise fuel)
        self.engine_fuel_in.write((scenario.run.fuel_supply_at_start,))
        self.engine_speed_in.write((turbine_speed,))  # a stall start settles the pump at this speed
        self.engine_ramp_in.write((0.0,))  # plain schemes hold the turbine speed over each step
        engine.exit_initialization()
        if fuel != scenario.run.fuel_supply_at_start:
            self.engine_fuel_in.write((fuel,))
        self.turbine_speed = turbine_speed
        self.exchange_torque()

    def exchange_torque(self):
        """Engine outputs at the current turbine speed → vehicle inputs; keeps the torque and the
        pump acceleration for the step and the stop test."""
        torque, jacobian, rate, pump_acceleration = self.engine_out.read()
        self.torque = torque
        if self.uses_jacobian:
            self.vehicle_torque_in.write((torque, jacobian, rate))
        else:
            self.vehicle_torque_in.write((torque, 0.0, 0.0))
        self.pump_acceleration = pump_acceleration

    def record(self, time: float, inputs):
        """Append a row of the series; returns the vehicle's acceleration (for the stop test)."""
        vehicle_values = tuple(self.vehicle_record.read())
        engine_values = tuple(self.engine_record.read())
        extra = {role: tuple(port.read()) for role, port in self.extra_ports.items()}
        self.rows.append((time, *inputs, *vehicle_values, *engine_values,
                          *(extra[role][k] for role, k in self.extra_positions)))
        return vehicle_values[ACCELERATION_COLUMN]

    # -- stepping -------------------------------------------------------------------------------
    def run(self, bar: RunProgress, step_callback) -> tuple:
        scenario, settings = self.scenario, self.scenario.run
        h = self.step
        inputs = settings.inputs_at(0.0)
        self.initialize(inputs)
        event_steps = {int(round(e.time / h)) for e in settings.sorted_events}
        record_every = scenario.record_every
        self.record(0.0, inputs)
        take_step = {"gauss-seidel": self._gauss_seidel, "jacobi": self._jacobi,
                     "interface-jacobian": self._interface_jacobian, "iterative": self._iterative}[self.scheme]
        iterations = 0
        steady = False
        last = scenario.steps_limit
        k = 0
        while k < last:
            t = k * h
            iterations += take_step(t, h)
            k += 1
            t_next = k * h
            self.engine.time = self.vehicle.time = t_next
            if k in event_steps:
                inputs = self.apply_inputs(settings.inputs_at(t_next), inputs)
            recorded = k % record_every == 0
            acceleration = self.record(t_next, inputs) if recorded else self.vehicle_acceleration_out.read()[0]
            steady = settings.is_steady(t_next, acceleration, self.pump_acceleration)
            stop = steady or (settings.stop_speed is not None
                              and settings.reached_stop_speed(self.vehicle_state_out.read()[0]))
            if not recorded and (stop or k == last):
                self.record(t_next, inputs)
            if step_callback is not None:
                step_callback(t_next)
            bar.update(t_next, acceleration, self.pump_acceleration)
            interrupts.check()
            if stop:
                break
        return k, steady, iterations

    def apply_inputs(self, new, old):
        if new[0] != old[0]:
            self.engine_fuel_in.write((new[0],))
            self.exchange_torque()  # engine outputs depend on the fuel supply
        if new[1:] != old[1:]:
            self.vehicle_road_in.write(new[1:])
        return new

    def _gauss_seidel(self, t: float, h: float) -> int:
        self.vehicle.do_step(t, h)
        self.turbine_speed = self.vehicle_speed_out.read()[0]
        self.engine_speed_in.write((self.turbine_speed,))
        self.engine.do_step(t, h)
        self.exchange_torque()
        return 1

    def _jacobi(self, t: float, h: float) -> int:
        """Both step from t_k; then all outputs are read before any input changes, so the
        engine's torque at t_k+1 still reflects the turbine speed of t_k (classic Jacobi, as
        libcosim's fixed-step algorithm)."""
        self.vehicle.do_step(t, h)
        self.engine.do_step(t, h)
        self.turbine_speed = self.vehicle_speed_out.read()[0]
        self.exchange_torque()
        self.engine_speed_in.write((self.turbine_speed,))
        return 1

    def _interface_jacobian(self, t: float, h: float) -> int:
        start_speed = self.turbine_speed
        self.vehicle.do_step(t, h)
        self.turbine_speed = end_speed = self.vehicle_speed_out.read()[0]
        self.engine_ramp_in.write(((end_speed - start_speed) / h,))
        self.engine.do_step(t, h)
        self.engine_speed_in.write((end_speed,))
        self.exchange_torque()
        return 1

    def _iterative(self, t: float, h: float) -> int:
        """Predict with the interface-Jacobian step, then correct with torque and speed ramps."""
        engine, vehicle = self.engine, self.vehicle
        coupling = self.scenario.coupling
        start_speed, start_torque = self.turbine_speed, self.torque
        vehicle_state, engine_state = vehicle.get_state(), engine.get_state()
        try:
            self._interface_jacobian(t, h)
            passes = 1
            for _ in range(coupling.max_iterations - 1):
                previous = self.torque
                vehicle.set_state(vehicle_state)
                self.vehicle_torque_in.write((start_torque, 0.0, (previous - start_torque) / h))
                vehicle.do_step(t, h)
                end_speed = self.vehicle_speed_out.read()[0]
                engine.set_state(engine_state)
                self.engine_speed_in.write((start_speed,))
                self.engine_ramp_in.write(((end_speed - start_speed) / h,))
                engine.do_step(t, h)
                self.engine_speed_in.write((end_speed,))
                self.turbine_speed = end_speed
                self.exchange_torque()
                passes += 1
                if abs(self.torque - previous) <= coupling.tolerance * (abs(self.torque) + 1.0):
                    break
        finally:
            vehicle.free_state(vehicle_state)
            engine.free_state(engine_state)
        return passes
