"""The co-simulation master: steps a system of FMUs together (docs/coupling.md).

The system (`system.System`) is the Engine and Vehicle FMUs joined by the power bond, and for
an automatic transmission the ShiftControl FMU. An FMU with a sample period is stepped from each
of its sample instants: at a communication point there its inputs are set from the outputs of
that instant, then its outputs (its decision there, which holds from that instant on) are passed
to their targets, then it steps over the period, before the plant steps; adaptive steps may pass instants, which it then samples on the step's
dense output (`Sampled.within`). Recording (`Recorder`, libcosim's observer) is separate from
stepping (`Master`).

The power bond, torque forward, speed back: the vehicle's `turbine_speed` (no direct feedthrough) feeds the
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
from dataclasses import dataclass, field
from typing import Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from hdtc_physics.assembly import make_powertrain
from hdtc_physics.metrics import compute_metrics, segment_times
from hdtc_physics.outputs import GEARBOX_COLUMNS, INPUT_COLUMNS, LOCKUP_COLUMNS
from hdtc_physics.numerics import InputPolynomial
from hdtc_physics.stepping import expanded_torque

from ..core import interrupts
from ..core.progress import RunProgress
from ..core.errors import FmuFileError, SimulationError
from ..scenarios.scenario import ADAPTIVE_SCHEMES, Scenario
from .fmus import FmuInstance, PortGroup
from .step_control import AdaptiveSteps, FixedSteps, on_time
from .system import (BOND_RAMP, BOND_RAMP_UNITS, BOND_TORQUE, BOND_VEHICLE_READS, DECISION_TIME, INPUT_DERIVATIVES,
                     OUTPUT_RATES, Connection, System, scenario_system)

STOP_RETAKES = 8     # at most this many retakes of the step in which a stop criterion is met
# s: an adaptive step in which a shift synchronises is retaken to end this long after it, so that the
# run has a sample at the new gear's start (its figures' limit there), not one a step later
SYNC_CUT = 1e-9
STOP_SLACK = 1e-4    # ... until the criterion's measure is within this of its crossing
VEHICLE_RECORD = ("vehicle_speed", "acceleration", "dynamic_factor", "tractive_force", "aero_drag",
                  "distance", "turbine_speed")
ENGINE_RECORD = ("turbine_torque", "pump_speed", "engine_speed", "engine_torque", "pump_torque",
                 "speed_ratio", "torque_ratio", "converter_efficiency", "pump_acceleration")
# = outputs.SERIES_NAMES (a test checks): (instance, output) of each recorded column after the inputs
RECORD = tuple(("vehicle", n) for n in VEHICLE_RECORD) + tuple(("engine", n) for n in ENGINE_RECORD) + tuple(
    ("vehicle", n) for n in GEARBOX_COLUMNS) + tuple(("engine", n) for n in LOCKUP_COLUMNS)
COLUMNS = ("time",) + INPUT_COLUMNS + tuple(name for _, name in RECORD)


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
    shifts: List[dict] = field(default_factory=list)
    lockups: List[dict] = field(default_factory=list)  # {time, event: "lock" or "release"}
    rejected_steps: int = 0  # adaptive: steps retaken shorter from saved FMU states
    coupling_error: Optional[float] = None  # the steps' relative torque miss, its mean over the run; None: no estimate


def connection_problems(system: System, fmus: Dict[str, FmuInstance],
                        recorded: Sequence[Tuple[str, str]] = RECORD, within_steps: bool = False) -> List[str]:
    """What the FMU files lack for the system's connections (names, causality, types, units), and
    with `within_steps` for sampling the sampled FMUs within a step."""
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

    for link in system.bond.connections() + system.connections:
        a, b = variable(link.source, link.output, "output"), variable(link.target, link.input, "input")
        if a is not None and b is not None and (a.type, a.unit) != (b.type, b.unit):
            problems.append(f"{link.source}.{link.output} [{a.type}, {a.unit or '-'}] -> {link.target}.{link.input} "
                            f"[{b.type}, {b.unit or '-'}]: types or units differ")
    driven = [(role, name, unit) for _, role, name, unit in system.driven] + [
        (system.bond.engine, name, unit) for name, unit in zip(BOND_RAMP, BOND_RAMP_UNITS)]
    for role, name, unit in driven:
        found = variable(role, name, "input")
        if found is not None and found.unit != unit:
            problems.append(f"{role}.{name} has unit {found.unit!r}, the master drives it in {unit!r}")
    for role, name in tuple(recorded) + tuple((system.bond.vehicle, n) for n in BOND_VEHICLE_READS):
        variable(role, name, "output")
    for link in system.connections if within_steps else ():
        if (link.source, link.output) in OUTPUT_RATES:
            variable(link.source, OUTPUT_RATES[link.source, link.output], "output")
        for name in INPUT_DERIVATIVES.get((link.target, link.input), ()):
            variable(link.target, name, "input")
    for instance in system.sampled if within_steps else ():
        variable(instance.name, DECISION_TIME, "output")
    return problems


def bond_values(*values: float) -> tuple:
    """The values of BOND_TORQUE in its order, from the first; those not given are 0 (not sent)."""
    return values + (0.0,) * (len(BOND_TORQUE) - len(values))


def load_fmu_code(scenario: Scenario) -> float:
    """Load the scenario's FMUs into this process once (unpack them, and instantiate and free each,
    which imports its Python code): the seconds it took. A one-time cost per process, like the
    reference's import of scipy; every run still instantiates its own FMUs within its wall time."""
    started = wallclock.perf_counter()
    for instance in scenario_system(scenario).instances:
        fmu = FmuInstance(instance.fmu, f"{instance.name}[load]")
        try:
            fmu.instantiate(instance.parameters)
            fmu.exit_initialization()
        finally:
            fmu.close()
    return wallclock.perf_counter() - started


def run_cosimulation(scenario: Scenario, *, progress: bool = False,
                     step_callback: Optional[Callable[[float], None]] = None,
                     instances: Optional[object] = None, carry_inertia: bool = True) -> CosimResult:
    """Co-simulate one scenario with fresh FMU instances (or the given ones: a dict by instance name,
    or an (engine, vehicle) pair, anything with `FmuInstance`'s interface). `carry_inertia=False`
    keeps the engine's inertia term from the vehicle in the Jacobian schemes (the locked-mode
    study's ablation, docs/coupling.md)."""
    started = wallclock.perf_counter()
    system = scenario_system(scenario)
    if isinstance(instances, tuple):
        instances = dict(zip(("engine", "vehicle"), instances))
    fmus = instances or {}
    try:
        for instance in system.instances:
            if instance.name not in fmus:
                fmus[instance.name] = FmuInstance(instance.fmu, f"{instance.name}[{scenario.name}]")
    except FmuFileError:
        for fmu in fmus.values():
            fmu.close()
        raise
    rows: List[tuple] = []
    error = None
    steps = 0
    steady = False
    iterations = 0
    rejected = 0
    coupling_error = None
    recorded = RECORD + scenario.record_variables
    problems = connection_problems(system, fmus, recorded, scenario.coupling.adaptive)
    if problems:
        for fmu in fmus.values():
            fmu.close()
        raise FmuFileError(f"{scenario.path}: the FMUs do not fit the master's connections: {'; '.join(problems)}")
    bar = RunProgress(progress, scenario.name, scenario.run, "co-simulation")
    master = None
    try:
        with interrupts.deferred():  # a signal stops the run at the next communication point
            master = Master(scenario, system, fmus, Recorder(fmus, recorded, rows), carry_inertia)
            steps, steady, iterations = master.run(bar, step_callback)
            rejected = master.control.rejected
            coupling_error = master.coupling_error()
    except SimulationError as failure:
        error = str(failure)
    finally:
        bar.close()
        warnings = [w for fmu in fmus.values() for w in fmu.warnings]
        for fmu in fmus.values():
            fmu.close()
    columns = ("time",) + INPUT_COLUMNS + tuple(name for _, name in recorded)
    series = {name: np.array([row[k] for row in rows], dtype=float) for k, name in enumerate(columns)}
    metrics = {}
    shifts = master.shifts.records if master is not None and master.shifts is not None else []
    if len(rows) >= 3:
        first_gear = make_powertrain(scenario.model_data).in_gear(1).vehicle_side
        metrics = compute_metrics(
            series,
            rolling_resistance_coefficient=first_gear.rolling_resistance_coefficient,
            rotating_mass_coefficient=first_gear.rotating_mass_coefficient,
            gravity=first_gear.gravity,
            break_times=segment_times(shifts),
        )
    if master is not None and metrics.get("locked_time_share") and not master.uses_jacobian:
        warnings.append(f"the lock-up clutch was stuck for {100.0 * metrics['locked_time_share']:.0f} % of the run "
                        f"with the {master.scheme} scheme, which passes the engine's inertia torque a step late: "
                        "D_max and j_max can be far off (docs/coupling.md, locked mode); use interface-jacobian")
    if coupling_error is not None and not scenario.coupling.adaptive and coupling_error > scenario.coupling.tolerance:
        warnings.append(f"the fixed {scenario.coupling.communication_step:g} s communication steps miss the turbine "
                        f"torque by {coupling_error:.1e} (relative, the mean over the run), above the "
                        f"{scenario.coupling.tolerance:g} an error-controlled run holds: its figures may be off by about as "
                        "much; leave out communication_step (or --step) for error-controlled steps, or take shorter ones")
    synchronisation = _synchronisation_between_steps(scenario, series["time"], shifts)
    if synchronisation is not None:
        warnings.append(f"the shift at {synchronisation:.3f} s synchronises between the fixed "
                        f"{scenario.coupling.communication_step:g} s steps: the new gear's D and acceleration there, "
                        "often D_max and j_max in gear, are extrapolated from the samples after it and can be far off "
                        "(V_Dmax and j_max by tens of percent where another peak then wins); error-controlled steps "
                        "(leave out communication_step or --step) take a sample there")
    end_time = float(series["time"][-1]) if rows else 0.0
    lockups = master.lockups.records if master is not None and master.lockups is not None else []
    return CosimResult(scenario.name, series, metrics, steady, error is None, error, end_time, steps,
                       wallclock.perf_counter() - started, iterations, warnings, shifts, lockups, rejected,
                       coupling_error)


def _synchronisation_between_steps(scenario: Scenario, time: np.ndarray, shifts: Sequence[dict]) -> Optional[float]:
    """The first synchronisation of a fixed-step run's shifts that falls between its samples (its
    figures are extrapolated there), or None."""
    if scenario.coupling.adaptive or len(time) == 0:
        return None
    for shift in shifts:
        if shift.get("duration"):
            sync = shift["time"] + shift["duration"]
            nearest = time[min(int(np.searchsorted(time, sync)), len(time) - 1)]
            if not on_time(float(nearest), sync):
                return sync
    return None


class Recorder:
    """The observer: reads the recorded outputs, one port per instance and type, into rows."""

    def __init__(self, fmus: Dict[str, FmuInstance], recorded: Sequence[Tuple[str, str]], rows: List[tuple]):
        self.rows = rows
        self.outputs = PortGroup(fmus, recorded)
        self.acceleration = list(recorded).index(("vehicle", "acceleration"))

    def record(self, time: float, inputs) -> float:
        """Append a row; returns the vehicle's acceleration (for the stop test)."""
        values = self.outputs.read()
        self.rows.append((time, *inputs, *values))
        return values[self.acceleration]


class ShiftLog:
    """The shifts of a run, from what the master passes to the vehicle and what the vehicle reports."""

    def __init__(self, vehicle: FmuInstance):
        self.gear = vehicle.port(["gear"], "Integer")
        self.state = vehicle.port(["vehicle_speed", "clutch_heat", "last_shift_duration"])
        self.records: List[dict] = []
        self.pending: Optional[dict] = None

    def commanded(self, time: float, command: int):
        """The gear command reaching the vehicle at `time` (a communication point)."""
        gear = self.gear.read()[0]
        if self.pending is None and command not in (0, gear):
            speed, heat, _ = self.state.read()
            self.pending = {"time": time, "from": gear, "to": command, "vehicle_speed": speed, "heat": heat}

    def synchronised_before(self, end: float) -> Optional[float]:
        """After a step to `end`: the instant SYNC_CUT after the pending shift's synchronisation, where
        it synchronised within the step and that instant lies before its end; else None."""
        if self.pending is None or self.gear.read()[0] != self.pending["to"]:
            return None
        cut = self.pending["time"] + self.state.read()[2] + SYNC_CUT
        return cut if cut < end - SYNC_CUT else None

    def stepped(self) -> bool:
        """After a step: a pending shift that has synchronised is complete (True)."""
        if self.pending is not None and self.gear.read()[0] == self.pending["to"]:
            _, heat, duration = self.state.read()
            shift = self.pending
            self.records.append({"time": shift["time"], "from": shift["from"], "to": shift["to"],
                                 "vehicle_speed": shift["vehicle_speed"], "duration": duration,
                                 "clutch_heat": heat - shift["heat"]})
            self.pending = None
            return True
        return False


class LockupLog:
    """The lock-up clutch's sticks and releases, at the instants the Engine found within its steps."""

    def __init__(self, engine: FmuInstance):
        self.port = engine.port(["lockup_change_time"])
        self.locked = engine.port(["lockup_locked"], "Boolean")
        self.records: List[dict] = []
        self.last = -1.0

    def stepped(self):
        changed = self.port.read()[0]
        if changed != self.last:
            self.last = changed
            self.records.append({"time": changed, "event": "lock" if self.locked.read()[0] else "release"})


class Sampled:
    """An FMU stepped from each of its sample instants, with the ports of its connections. It
    samples its inputs as they are at a sample instant, or, within an adaptive step that passes
    instants, along the step's dense output (`within`, with `within_steps`)."""

    def __init__(self, instance, fmus: Dict[str, FmuInstance], connections, within_steps: bool = False):
        self.instance, self.fmu, self.period = instance, fmus[instance.name], instance.sample_period
        self.last_sample = -1  # the index of the last sample instant it was stepped from
        feeds = [c for c in connections if c.target == instance.name]
        self.sources = PortGroup(fmus, [(c.source, c.output) for c in feeds])
        self.inputs = PortGroup(fmus, [(instance.name, c.input) for c in feeds])
        # the inputs placed within a step: the source reports a rate, the FMU takes derivatives
        self.rated = [k for k, c in enumerate(feeds) if within_steps and (c.source, c.output) in OUTPUT_RATES
                      and (instance.name, c.input) in INPUT_DERIVATIVES]
        self.held = [k for k in range(len(feeds)) if k not in self.rated]  # must not change within a step
        self.rates = PortGroup(fmus, [(feeds[k].source, OUTPUT_RATES[feeds[k].source, feeds[k].output])
                                      for k in self.rated])
        self.derivatives = PortGroup(fmus, [(instance.name, name) for k in self.rated
                                            for name in INPUT_DERIVATIVES[instance.name, feeds[k].input]])
        self.decision = self.fmu.port([DECISION_TIME]) if within_steps else None
        self.extrapolating = False  # its derivative inputs are not 0
        self.links = [c for c in connections if c.source == instance.name]
        self.commands = PortGroup(fmus, [(instance.name, c.output) for c in self.links])
        self.targets = [fmus[c.target].port([c.input], self.fmu.variables[c.output].type) for c in self.links]
        self.delivered: List[object] = [None] * len(self.links)
        self.held_changed = False  # an input that is not placed within a step changed over the last step

    def deliver(self, shifts: Optional[ShiftLog], time: float) -> List[Connection]:
        """Its outputs at this sample instant (`present` gave it the inputs there; they hold from
        here on) to their targets; the connections whose value changed."""
        values = self.commands.read()
        changed = [c for c, value, old in zip(self.links, values, self.delivered) if value != old]
        for connection, target, value in zip(self.links, self.targets, values):
            if shifts is not None and connection.input == "gear_command":
                shifts.commanded(time, value)
            target.write((value,))
        self.delivered = values
        return changed

    def due(self, time: float) -> bool:
        """Whether `time` is a sample instant it has not yet been stepped from."""
        index = round(time / self.period)
        return index > self.last_sample and on_time(time, index * self.period)

    def present(self):
        """Its inputs at a sample instant: their sources as they are now (held over its step), on
        which its outputs there depend."""
        self.inputs.write(self.sources.read())
        if self.extrapolating:
            self.derivatives.write([0.0] * self.derivatives.count)
            self.extrapolating = False

    def sample(self, time: float):
        """Step from the sample instant `time` (after `present` and `deliver`): it takes its sample there."""
        self.last_sample = round(time / self.period)
        self.fmu.do_step(time, self.period)

    def ends(self) -> tuple:
        """Its inputs' sources now, and the rates of those placed within a step: one end of a step."""
        return self.sources.read(), self.rates.read()

    def within(self, start_time: float, end_time: float, start: tuple) -> Optional[float]:
        """Sample at its instants strictly inside the step from `start_time` (where `ends` gave
        `start`) to `end_time` (now), in one FMU step from the first: the inputs with a rate as the
        cubic Hermite through their values and rates at the step's ends (its derivatives at the
        first instant), the others held, which they must be (the same at both ends). None if no
        decision changed a command; else the instant the step is to be retaken to end at, so that
        the master samples there on the FMUs' own values: the one before the decision (a guard
        against the interpolation's error; the decision's own if it is the first), or the first,
        where an input that is held changed within the step."""
        index = self.last_sample + 1  # every instant before it was sampled: the FMU's next one
        first = index * self.period
        count = 0
        while (index + count) * self.period < end_time and not on_time((index + count) * self.period, end_time):
            count += 1
        (values, rates), (end_values, end_rates) = start, self.ends()
        self.held_changed = any(values[k] != end_values[k] for k in self.held)
        if count == 0:
            return None
        if self.held_changed:
            return first
        step = end_time - start_time
        values, derivatives = list(values), []
        for k, rate, end_rate in zip(self.rated, rates, end_rates):
            cubic = InputPolynomial.from_ends(values[k], rate, end_values[k], end_rate, step, first - start_time)
            values[k] = cubic.value
            derivatives += cubic[1:]
        self.inputs.write(values)
        self.derivatives.write(derivatives)
        self.extrapolating = True
        self.last_sample = index + count - 1
        self.fmu.do_step(first, count * self.period)
        decided = self.decision.read()[0]
        if decided < 0.0:
            return None
        return first if on_time(decided, first) else (round(decided / self.period) - 1) * self.period


class Master:
    """The stepping loop (libcosim's algorithm role); one instance per run."""

    def __init__(self, scenario: Scenario, system: System, fmus: Dict[str, FmuInstance], recorder: Recorder,
                 carry_inertia: bool = True):
        self.scenario, self.system, self.recorder = scenario, system, recorder
        self.fmus = fmus
        self.engine, self.vehicle = engine, vehicle = fmus[system.bond.engine], fmus[system.bond.vehicle]
        self.scheme = system.bond.scheme
        self.engine_speed_in = engine.port(["turbine_speed"])
        self.engine_ramp_in = engine.port(list(BOND_RAMP))
        self.engine_out = engine.port(list(BOND_TORQUE) + ["pump_acceleration"])
        self.vehicle_torque_in = vehicle.port(list(BOND_TORQUE))
        self.vehicle_speed_out = vehicle.port(["turbine_speed"])
        self.vehicle_rate_out = vehicle.port(["turbine_speed", "turbine_acceleration"])
        self.vehicle_state_out = vehicle.port(["vehicle_speed"])
        # the run's inputs: one port per (input, FMU) they drive
        self.driven = {}
        for input_name, role, name, _ in system.driven:
            self.driven.setdefault(input_name, []).append(fmus[role].port([name]))
        self.dense = bool(system.sampled) and scenario.coupling.adaptive
        self.sampled = [Sampled(i, fmus, system.connections, self.dense) for i in system.sampled]
        coupling, periods = scenario.coupling, [i.sample_period for i in system.sampled]
        self.control = (AdaptiveSteps(coupling.communication_step, coupling.min_step, coupling.max_step,
                                      scenario.run, periods) if coupling.adaptive
                        else FixedSteps(coupling.communication_step))
        self.tolerance = coupling.tolerance
        self.pump_model = coupling.pump_model  # the engine's linear pump model reaches the vehicle
        self.cubic = coupling.speed_interpolation == "cubic"  # the engine steps along the Hermite cubic
        self.start_rate = None  # dω_T/dt at the step's start (the vehicle's last end rate); None: a ramp
        self.vehicle_pump_part = vehicle.port(["turbine_torque_pump_change"])
        self.ramp = 0.0  # the turbine speed's mean rate over the last step: the vehicle's α_0
        self.torque_scale = 1.0  # N·m: the largest turbine torque so far, the error test's floor

        self.along_cubic = False  # the last step was along the Hermite cubic (the engine's rates exact at its end)
        self.shifts = ShiftLog(vehicle) if self.sampled else None
        self.lockups = LockupLog(engine) if self.sampled else None
        self.uses_jacobian = self.scheme in ("interface-jacobian", "iterative")
        # the interface prediction's relative miss, each step's (the adaptive control's estimate, also
        # for fixed steps), integrated over time: its mean is the run's coupling error estimate
        self.estimates = self.scheme in ADAPTIVE_SCHEMES
        self.missed = 0.0
        self.carry_inertia = carry_inertia

    # -- initialization -------------------------------------------------------------------------
    def write_input(self, name: str, value: float):
        for port in self.driven[name]:
            port.write((value,))

    def initialize(self, inputs):
        scenario, engine, vehicle, system = self.scenario, self.engine, self.vehicle, self.system
        fuel, grade, brake = inputs
        vehicle.instantiate(system.instance(system.bond.vehicle).parameters)
        self.write_input("road_grade", grade)
        self.write_input("brake_force", brake)
        vehicle.exit_initialization()
        turbine_speed = self.vehicle_speed_out.read()[0]
        engine.instantiate(system.instance(system.bond.engine).parameters)
        for sampled in self.sampled:
            sampled.fmu.instantiate(sampled.instance.parameters)
        # the pump's initial state (and a controller's last fuel) is found at the fuel of the start
        # (a steady start: the cruise fuel)
        self.write_input("fuel_supply", scenario.run.fuel_supply_at_start)
        self.engine_speed_in.write((turbine_speed,))  # a stall start settles the pump at this speed
        self.engine_ramp_in.write((0.0, 0.0, 0.0))  # plain schemes hold the turbine speed over each step
        engine.exit_initialization()
        for sampled in self.sampled:
            sampled.inputs.write(sampled.sources.read())
            sampled.fmu.exit_initialization()
        if fuel != scenario.run.fuel_supply_at_start:
            self.write_input("fuel_supply", fuel)
        self.turbine_speed = turbine_speed
        self.exchange_torque()

    def exchange_torque(self):
        """Engine outputs at the current turbine speed → vehicle inputs; keeps the torque and the
        pump acceleration for the step and the stop test."""
        torque, jacobian, rate, by_acceleration, decay, by_turbine, *curvatures, pump_acceleration = \
            self.engine_out.read()
        self.torque, self.by_acceleration = torque, by_acceleration
        if not self.uses_jacobian:
            self.sent = bond_values(torque)
        elif self.pump_model:  # the pump model and the second-order expansion (docs/coupling.md)
            self.sent = bond_values(torque, jacobian, rate, by_acceleration if self.carry_inertia else 0.0, decay,
                                    by_turbine, *curvatures)
        else:
            self.sent = bond_values(torque, jacobian, rate, by_acceleration if self.carry_inertia else 0.0)
        self.vehicle_torque_in.write(self.sent)
        self.pump_acceleration = pump_acceleration

    # -- stepping -------------------------------------------------------------------------------
    def run(self, bar: RunProgress, step_callback) -> tuple:
        """Step to the end, a stop criterion or MAX_STEPS; returns (steps, steady, FMU step passes).

        An adaptive step is taken from saved FMU states: one whose error estimate exceeds the
        tolerance is retaken shorter (counted in `rejected`), one within which a sampled FMU's
        decision changes a command is retaken to end before it (`_sample_within`, not counted),
        and the step in which a stop criterion is met is retaken to the criterion's crossing
        (regula falsi, to STOP_SLACK), so the run ends on it."""
        scenario, settings, control = self.scenario, self.scenario.run, self.control
        inputs = settings.inputs_at(0.0)
        self.initialize(inputs)
        events = [e for e in settings.sorted_events if e.time > 0.0 and not on_time(0.0, e.time)]
        record = self.recorder.record
        acceleration = record(0.0, inputs)
        take_step = {"gauss-seidel": self._gauss_seidel, "jacobi": self._jacobi,
                     "interface-jacobian": self._interface_jacobian, "iterative": self._iterative}[self.scheme]
        iterations = 0
        steady = False
        t = 0.0
        stop_value = self._stop_value(t, acceleration) if control.adaptive else None
        while control.count < scenario.steps_limit and not on_time(t, settings.max_time) and t < settings.max_time:
            for sampled in self.sampled:
                if sampled.due(t):  # its decision there acts there: inputs, outputs, then the plant's step
                    sampled.present()
                    changed = sampled.deliver(self.shifts, t)
                    if any(connection.input == "gear_command" for connection in changed):
                        self.start_rate = None  # a new gear starts a shift: the turbine's rate jumps
                    if any(connection.target == self.system.bond.engine for connection in changed):
                        self.exchange_torque()  # a new lock-up command moves the torque's rate at once
                    sampled.sample(t)
            bound = not self.dense or self._sample_bound()
            h = control.propose(t, bound)
            saved = self._save(() if bound else self.sampled) if control.adaptive else None
            start = self._coupling_values() if self.estimates and saved is None else None
            starts = [sampled.ends() for sampled in self.sampled] if self.dense else None
            try:
                iterations += take_step(t, h)
                if saved is not None:
                    miss = self._miss(saved[2], h)
                    if not control.judge(miss / self.tolerance, h):
                        self._restore(saved)
                        continue
                    self.missed += miss * h
                elif start is not None:
                    self.missed += self._miss(start, h) * h
                t_next = control.end_of(t, h, bound)
                if starts is not None:
                    t_next, passes = self._sample_within(t, t_next, saved, starts, take_step)
                    iterations += passes
                    h = t_next - t
                cut = self.shifts.synchronised_before(t_next) if saved is not None and self.shifts else None
                if cut is not None:  # end the step at the synchronisation
                    self._restore(saved)
                    h = cut - t
                    iterations += take_step(t, h)
                    t_next = t + h
                event = bool(events) and on_time(t_next, events[0].time)
                if event:
                    events.pop(0)
                    inputs = self.apply_inputs(settings.inputs_at(t_next), inputs)
                    control.restart()
                acceleration = record(t_next, inputs)  # every step: the metrics need full resolution
                value = self._stop_value(t_next, acceleration) if saved is not None else None
                crossed = value is not None and stop_value is not None and value <= 0.0 < stop_value
                if crossed and not event:
                    # retake the step to the stop criterion's crossing (regula falsi within it)
                    high, value_high = h, value
                    for _ in range(STOP_RETAKES):
                        shorter = max(control.min_step, high * stop_value / (stop_value - value_high))
                        if value_high >= -STOP_SLACK or shorter >= high * (1.0 - 1e-6):
                            break
                        self.recorder.rows.pop()
                        self._restore(saved)
                        h = shorter
                        iterations += take_step(t, h)
                        t_next = t + h
                        if starts is not None:  # the sampled FMUs again, within the shorter step
                            t_next, passes = self._sample_within(t, t_next, saved, starts, take_step)
                            iterations += passes
                            h = t_next - t
                        acceleration = record(t_next, inputs)
                        value = self._stop_value(t_next, acceleration)
                        if value > 0.0:  # not met yet: this step stands, the next one meets it
                            break
                        high, value_high = h, value
            finally:
                if saved is not None:
                    self._free(saved)
            control.advance()
            t = t_next
            self.engine.time = self.vehicle.time = t
            if self.shifts is not None:
                if self.shifts.stepped():
                    self.start_rate = None  # the rate after a shift is not the one the vehicle reported
                self.lockups.stepped()
            stop_value = value
            steady = settings.is_steady(t, acceleration, self.pump_acceleration)
            stop = steady or (settings.stop_speed is not None
                              and settings.reached_stop_speed(self.vehicle_state_out.read()[0]))
            if step_callback is not None:
                step_callback(t)
            bar.update(t, acceleration, self.pump_acceleration)
            interrupts.check()
            if stop:
                break
        return control.count, steady, iterations

    def _stop_value(self, time: float, acceleration: float) -> Optional[float]:
        """The stop criteria as one number, > 0 while the run goes on, <= 0 where one is met;
        None where the run cannot stop yet (before the earliest stop)."""
        settings = self.scenario.run
        values = []
        if settings.stop_on_steady_state and time >= settings.earliest_stop - 1e-9 * max(1.0, time):
            values.append(settings.steadiness(acceleration, self.pump_acceleration))
        if settings.stop_speed is not None:
            values.append((settings.stop_speed - self.vehicle_state_out.read()[0]) / max(settings.stop_speed, 1.0))
        return min(values) if values else None

    # -- adaptive steps ---------------------------------------------------------------------------
    def _save(self, sampled: Sequence[Sampled]) -> tuple:
        """The FMU states (and those of the `sampled` FMUs, with their last sample instants) and the
        master's coupling values at the start of a step."""
        return (self.vehicle.get_state(), self.engine.get_state(), self._coupling_values(),
                [(s, s.fmu.get_state(), s.last_sample) for s in sampled])

    def _coupling_values(self) -> tuple:
        """The master's coupling values at the start of a step (what `_restore` and `_miss` need)."""
        return (self.turbine_speed, self.torque, self.by_acceleration, self.pump_acceleration, self.sent,
                self.ramp, self.start_rate, self.along_cubic)

    def _restore(self, saved: tuple):
        vehicle_state, engine_state, values, sampled_states = saved
        self.vehicle.set_state(vehicle_state)
        self.engine.set_state(engine_state)
        (self.turbine_speed, self.torque, self.by_acceleration, self.pump_acceleration, self.sent,
         self.ramp, self.start_rate, self.along_cubic) = values
        for sampled, state, last_sample in sampled_states:
            sampled.fmu.set_state(state)
            sampled.last_sample = last_sample

    def _free(self, saved: tuple):
        self.vehicle.free_state(saved[0])
        self.engine.free_state(saved[1])
        for sampled, state, _ in saved[3]:
            sampled.fmu.free_state(state)

    def _sample_bound(self) -> bool:
        """Whether the next step is to end at the next sample instant rather than pass it: an input a
        sampled FMU holds changed over the last step, or the step's ends
        lack exact rates (the engine reports its speed ratio's rate along the turbine speed it was
        given: exact only at the end of a step along the cubic)."""
        return (self.start_rate is None or not self.along_cubic
                or any(sampled.held_changed for sampled in self.sampled))

    def _sample_within(self, t: float, end: float, saved: tuple, starts: list, take_step) -> tuple:
        """Sample the sampled FMUs within the step [t, end] (`Sampled.within`); where one asks for it,
        retake the step from the saved states to end earlier, and sample again within the shorter
        step. Returns (the step's end, the FMU step passes of the retakes)."""
        passes = 0
        while True:
            retake = None
            for sampled, start in zip(self.sampled, starts):
                instant = sampled.within(t, end, start)
                if instant is not None and (retake is None or instant < retake):
                    retake = instant
            if retake is None:
                return end, passes
            self._restore(saved)
            end = retake
            passes += take_step(t, end - t)

    def coupling_error(self) -> Optional[float]:
        """The run's coupling error estimate: the steps' relative misses (`_miss`), their mean over
        the run's time (None for a scheme without the estimate). An adaptive run holds each step's
        within the tolerance, so its mean too; the figures' errors are of that order or smaller."""
        end = self.engine.time
        return self.missed / end if self.estimates and end > 0.0 else None

    def _miss(self, start: tuple, h: float) -> float:
        """The step's error estimate: how far the turbine torque the engine now reports is from the
        torque the vehicle integrated with at the step's end (`expanded_torque` of Δω_T and the
        vehicle's pump part τ, + ∂M_T/∂α_T·Δα_T), relative to the torque (at least a tenth of the
        largest so far); `start`: the coupling values at the step's start. The miss is O(h²) at
        least: the expansion is exact to first order (to second in the speeds with the curvatures;
        the pump model is linear)."""
        turbine_speed, _, _, _, (torque, by_speed, _, by_acceleration, _, _, *curvatures), ramp, _, _ = start
        change = self.turbine_speed - turbine_speed
        pump_part = self.vehicle_pump_part.read()[0]
        predicted = expanded_torque(torque, by_speed, curvatures, change, pump_part) + by_acceleration * (
            change / h - ramp)
        self.torque_scale = max(self.torque_scale, abs(self.torque))
        return abs(self.torque - predicted) / max(abs(self.torque), 0.1 * self.torque_scale)

    def apply_inputs(self, new, old):
        if new != old:
            self.start_rate = None  # the turbine's rate jumps with the road or the brake
        if new[0] != old[0]:
            self.write_input("fuel_supply", new[0])
            self.exchange_torque()  # engine outputs depend on the fuel supply
        if new[1] != old[1]:
            self.write_input("road_grade", new[1])
        if new[2] != old[2]:
            self.write_input("brake_force", new[2])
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
        end_speed, end_rate = self.vehicle_rate_out.read()
        self.turbine_speed = end_speed
        self.ramp = ramp = (end_speed - start_speed) / h  # the vehicle's α_0 of the next step
        start_rate = self.start_rate
        self.along_cubic = start_rate is not None
        if self.along_cubic:
            # the cubic Hermite through (ω_T, dω_T/dt) at both ends, as its derivatives at the start
            self.engine_ramp_in.write((start_rate, 2.0 * (3.0 * ramp - 2.0 * start_rate - end_rate) / h,
                                       6.0 * (start_rate + end_rate - 2.0 * ramp) / (h * h)))
        else:
            self.engine_ramp_in.write((ramp, 0.0, 0.0))
        self.start_rate = end_rate if self.cubic else None
        self.engine.do_step(t, h)
        self.engine_speed_in.write((end_speed,))
        self.exchange_torque()
        return 1

    def _iterative(self, t: float, h: float) -> int:
        """Predict with the interface-Jacobian step, then correct with torque and speed ramps. With
        the lock-up stuck (the engine's inertia on the turbine) the prediction is kept: a torque
        ramp would carry the inertia torque a second time beside the inertia the Vehicle carries."""
        if self.by_acceleration != 0.0:
            return self._interface_jacobian(t, h)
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
                self.vehicle_torque_in.write(bond_values(start_torque, 0.0, (previous - start_torque) / h))
                vehicle.do_step(t, h)
                end_speed = self.vehicle_speed_out.read()[0]
                engine.set_state(engine_state)
                self.engine_speed_in.write((start_speed,))
                self.engine_ramp_in.write(((end_speed - start_speed) / h, 0.0, 0.0))
                engine.do_step(t, h)
                self.engine_speed_in.write((end_speed,))
                self.turbine_speed = end_speed
                self.exchange_torque()
                self.along_cubic = False  # the corrector steps the Engine along the ramp
                passes += 1
                if abs(self.torque - previous) <= coupling.iteration_tolerance * (abs(self.torque) + 1.0):
                    break
        finally:
            vehicle.free_state(vehicle_state)
            engine.free_state(engine_state)
        return passes
