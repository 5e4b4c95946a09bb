"""The co-simulation master: steps a system of FMUs together (docs/coupling.md, docs/architecture.md).

It composes libcosim's roles, each in its own module: the slaves (`fmus.FmuInstance`, with their
variables, ports and FMU state save/restore; `sampled.Sampled` for a discrete-time FMU stepped
from its sample instants), the power bond's coupling algorithm (`algorithms`: one class per
scheme behind `step(t, h)`), the step control (`step_control`: fixed, or adaptive under the
bond's error estimate), the observers (`observers`: the recorder, the shift and lock-up logs) and
the stop criteria (`stopping`). `run_cosimulation` assembles them from the system a scenario
describes (`system.scenario_system`); `Master.run` is the loop that steps them and names no model
variable: what it needs to know of a connection (that a new value starts a shift, that it feeds
the bond's engine) the system says.

At a sample instant of a sampled FMU the master sets its inputs from the outputs of that instant,
passes its outputs (its decision there, which holds from that instant on) to their targets, steps
it over its period, and only then steps the plant; adaptive steps may pass instants, which it then
samples on the step's dense output (`Sampled.within`). Time is t_k = k·h from the integer step
count k with fixed steps.
"""
import time as wallclock
from dataclasses import dataclass, field
from typing import Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from hdtc_physics.metrics import compute_metrics, segment_times
from hdtc_physics.outputs import GEARBOX_COLUMNS, INPUT_COLUMNS, LOCKUP_COLUMNS

from ..core import interrupts
from ..core.progress import RunProgress
from ..core.errors import FmuFileError, SimulationError
from ..scenarios.scenario import Scenario
from .algorithms import SCHEMES, BondCoupling
from .fmus import FmuInstance
from .observers import Log, Recorder, system_logs
from .sampled import Sampled
from .step_control import AdaptiveSteps, FixedSteps, on_time
from .stopping import StopCriteria
from .system import (BOND_RAMP, BOND_RAMP_UNITS, BOND_VEHICLE_READS, DECISION_TIME, INPUT_DERIVATIVES,
                     OUTPUT_RATES, System, scenario_system)

STOP_RETAKES = 8     # at most this many retakes of the step in which a stop criterion is met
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
                     instances: Optional[object] = None, carry_inertia: bool = True,
                     system: Optional[System] = None) -> CosimResult:
    """Co-simulate one scenario with fresh FMU instances (or the given ones: a dict by instance name,
    or an (engine, vehicle) pair, anything with `FmuInstance`'s interface). `carry_inertia=False`
    keeps the engine's inertia term from the vehicle in the Jacobian schemes (the locked-mode
    study's ablation, docs/coupling.md). `system`: another system than the scenario's own
    (`scenario_system`), such as one with another sampled FMU; the scenario gives the run's
    settings, coupling and recording."""
    started = wallclock.perf_counter()
    system = system or scenario_system(scenario)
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
    bond = SCHEMES[system.bond.scheme](fmus[system.bond.engine], fmus[system.bond.vehicle], scenario.coupling,
                                       carry_inertia)
    shift_log, lockup_log = system_logs(system, fmus)
    try:
        with interrupts.deferred():  # a signal stops the run at the next communication point
            master = Master(scenario, system, fmus, Recorder(fmus, recorded, rows), bond,
                            StopCriteria(scenario.run, fmus[system.bond.vehicle].port(["vehicle_speed"])),
                            [log for log in (shift_log, lockup_log) if log is not None])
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
    shifts = shift_log.records if shift_log is not None else []
    if len(rows) >= 3:
        first_gear = scenario.model.in_gear(1).vehicle_side
        metrics = compute_metrics(
            series,
            rolling_resistance_coefficient=first_gear.rolling_resistance_coefficient,
            rotating_mass_coefficient=first_gear.rotating_mass_coefficient,
            gravity=first_gear.gravity,
            break_times=segment_times(shifts),
        )
    if metrics.get("locked_time_share") and not bond.uses_jacobian:
        warnings.append(f"the lock-up clutch was stuck for {100.0 * metrics['locked_time_share']:.0f} % of the run "
                        f"with the {system.bond.scheme} scheme, which passes the engine's inertia torque a step late: "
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
    lockups = lockup_log.records if lockup_log is not None else []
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


class Master:
    """The stepping loop; one instance per run. It composes the bond's coupling algorithm
    (`bond`), the step control, the sampled FMUs, the recorder and logs, and the stop criteria."""

    def __init__(self, scenario: Scenario, system: System, fmus: Dict[str, FmuInstance], recorder: Recorder,
                 bond: BondCoupling, stop: StopCriteria, logs: Sequence[Log] = ()):
        self.scenario, self.system, self.fmus, self.recorder = scenario, system, fmus, recorder
        self.bond, self.stop, self.logs = bond, stop, list(logs)
        # the run's inputs in INPUT_COLUMNS' order (RunSettings.inputs_at's): (instance, port) of each FMU input
        self.driven = [[(role, fmus[role].port([name])) for input_name, role, name, _ in system.driven
                        if input_name == column] for column in INPUT_COLUMNS]
        self.dense = bool(system.sampled) and scenario.coupling.adaptive
        self.sampled = [Sampled(i, fmus, system.connections, self.dense) for i in system.sampled]
        coupling, periods = scenario.coupling, [i.sample_period for i in system.sampled]
        self.control = (AdaptiveSteps(coupling.communication_step, coupling.min_step, coupling.max_step,
                                      scenario.run, periods) if coupling.adaptive
                        else FixedSteps(coupling.communication_step))
        self.tolerance = coupling.tolerance
        self.events: list = []
        self.iterations = 0  # FMU step passes of the bond, retakes included
        # the bond's relative miss, each step's (the adaptive control's estimate, also for fixed
        # steps), integrated over time: its mean is the run's coupling error estimate
        self.missed = 0.0

    # -- initialization -------------------------------------------------------------------------
    def write_inputs(self, values: Sequence[float], roles: Sequence[str], old: Optional[Sequence[float]] = None):
        """The run's inputs `values` to the FMU inputs they drive in the instances `roles` (only those
        that differ from `old`, where given)."""
        for k, (ports, value) in enumerate(zip(self.driven, values)):
            if old is None or value != old[k]:
                for role, port in ports:
                    if role in roles:
                        port.write((value,))

    def initialize(self, inputs: Sequence[float]):
        """The bond's vehicle first (the engine's initial state, a stall start, needs its turbine
        speed), at the inputs the initial state is found at; then the others; then the run's inputs."""
        system, bond = self.system, self.bond
        vehicle, others = system.bond.vehicle, [i.name for i in system.instances if i.name != system.bond.vehicle]
        start = self.scenario.run.inputs_at_start()
        self.fmus[vehicle].instantiate(system.instance(vehicle).parameters)
        self.write_inputs(start, [vehicle])
        self.fmus[vehicle].exit_initialization()
        bond.read_turbine_speed()
        for role in others:
            self.fmus[role].instantiate(system.instance(role).parameters)
        self.write_inputs(start, others)
        bond.hold_turbine_speed()  # a stall start settles the pump at this speed
        self.fmus[system.bond.engine].exit_initialization()
        for sampled in self.sampled:
            sampled.inputs.write(sampled.sources.read())
            sampled.fmu.exit_initialization()
        self.write_inputs(inputs, [i.name for i in system.instances], start)
        bond.exchange()

    def apply_inputs(self, new, old):
        """The run's inputs changed at an event: to the FMUs, and the bond's rates restart; an input
        of the bond's engine moves its torque at once (re-exchanged)."""
        if new != old:
            self.bond.restart()
        self.write_inputs(new, [i.name for i in self.system.instances], old)
        engine = self.system.bond.engine
        if any(a != b and any(role == engine for role, _ in ports) for ports, a, b in zip(self.driven, new, old)):
            self.bond.exchange()
        return new

    # -- stepping -------------------------------------------------------------------------------
    def run(self, bar: RunProgress, step_callback) -> tuple:
        """Step to the end, a stop criterion or the step limit; returns (steps, steady, FMU step passes).

        An adaptive step is taken from saved FMU states: one whose error estimate exceeds the
        tolerance is retaken shorter (counted in `rejected`), one within which a sampled FMU's
        command changes is retaken to end before it (`_sample_within`, not counted), and the step
        in which a stop criterion is met is retaken to the criterion's crossing (regula falsi, to
        STOP_SLACK), so the run ends on it."""
        settings, control, bond = self.scenario.run, self.control, self.bond
        inputs = settings.inputs_at(0.0)
        self.initialize(inputs)
        self.events = [e for e in settings.sorted_events if e.time > 0.0 and not on_time(0.0, e.time)]
        acceleration = self.recorder.record(0.0, inputs)
        steady = False
        t = 0.0
        stop_value = self._stop_value(t, acceleration) if control.adaptive else None
        while control.count < self.scenario.steps_limit and not on_time(t, settings.max_time) and t < settings.max_time:
            self._sample_due(t)
            taken = self._step(t, inputs, stop_value)
            if taken is None:  # rejected: retaken shorter
                continue
            t, inputs, acceleration, stop_value = taken
            control.advance()
            bond.engine.time = bond.vehicle.time = t
            if any([log.stepped() for log in self.logs]):  # every log sees the step
                bond.restart()
            stop, steady = self.stop.met(t, acceleration, bond.pump_acceleration)
            if step_callback is not None:
                step_callback(t)
            bar.update(t, acceleration, bond.pump_acceleration)
            interrupts.check()
            if stop:
                break
        return control.count, steady, self.iterations

    def _sample_due(self, t: float):
        """The sampled FMUs with a sample instant at `t`: their decisions there act there. With a
        scheme that reads every output before it sets any input (textbook Jacobi, as libcosim's
        fixed-step algorithm), a decision at t is on the inputs of the communication point before
        (what such a host has passed it by then), and a command into the engine reaches the vehicle's
        torque a step later."""
        textbook = self.bond.outputs_before_inputs
        for sampled in self.sampled:
            if sampled.due(t):
                sampled.present(sampled.earlier if textbook else None)
                changed = sampled.deliver(lambda connection, value: [log.commanded(connection, t, value)
                                                                     for log in self.logs])
                if any(connection.starts_shift for connection in changed):
                    self.bond.restart()  # a new gear starts a shift: the turbine's rate jumps
                if not textbook and any(connection.target == self.system.bond.engine for connection in changed):
                    self.bond.exchange()  # a new command to the engine moves the torque's rate at once
                sampled.sample(t)
            if textbook:
                sampled.earlier = sampled.sources.read()

    def _step(self, t: float, inputs: tuple, stop_value: Optional[float]) -> Optional[tuple]:
        """One communication step from t: (its end, the inputs, the acceleration and stop value
        there), or None where the step control rejected it (the FMUs are back at t)."""
        control, bond, settings = self.control, self.bond, self.scenario.run
        bound = not self.dense or self._sample_bound()
        h = control.propose(t, bound)
        saved = self._save(() if bound else self.sampled) if control.adaptive else None
        start = bond.values() if bond.has_estimate and saved is None else None
        starts = [sampled.ends() for sampled in self.sampled] if self.dense else None
        try:
            self.iterations += bond.step(t, h)
            if saved is not None:
                miss = bond.miss(saved[2], h)
                if not control.judge(miss / self.tolerance, h):
                    self._restore(saved)
                    return None
                self.missed += miss * h
            elif start is not None:
                self.missed += bond.miss(start, h) * h
            t_next = control.end_of(t, h, bound)
            if starts is not None:
                t_next = self._sample_within(t, t_next, saved, starts)
                h = t_next - t
            cuts = [cut for cut in (log.cut_before(t_next) for log in self.logs) if cut is not None] if saved else []
            if cuts:  # end the step there (a shift's synchronisation)
                self._restore(saved)
                h = min(cuts) - t
                self.iterations += bond.step(t, h)
                t_next = t + h
            event = bool(self.events) and on_time(t_next, self.events[0].time)
            if event:
                self.events.pop(0)
                inputs = self.apply_inputs(settings.inputs_at(t_next), inputs)
                control.restart()
            acceleration = self.recorder.record(t_next, inputs)  # every step: the metrics need full resolution
            value = self._stop_value(t_next, acceleration) if saved is not None else None
            if value is not None and stop_value is not None and value <= 0.0 < stop_value and not event:
                t_next, acceleration, value = self._retake_to_stop(t, h, saved, starts, inputs, stop_value,
                                                                   (t_next, acceleration, value))
        finally:
            if saved is not None:
                self._free(saved)
        return t_next, inputs, acceleration, value

    def _retake_to_stop(self, t: float, h: float, saved: tuple, starts, inputs, stop_value: float,
                        taken: tuple) -> tuple:
        """Retake the step from t, in which the stop criterion crossed (from `stop_value` > 0 to
        `taken`'s value <= 0), to the crossing by regula falsi; (its end, the acceleration and stop
        value there)."""
        control = self.control
        t_next, acceleration, value = taken
        high, value_high = h, value
        for _ in range(STOP_RETAKES):
            shorter = max(control.min_step, high * stop_value / (stop_value - value_high))
            if value_high >= -STOP_SLACK or shorter >= high * (1.0 - 1e-6):
                break
            self.recorder.rows.pop()
            self._restore(saved)
            h = shorter
            self.iterations += self.bond.step(t, h)
            t_next = t + h
            if starts is not None:  # the sampled FMUs again, within the shorter step
                t_next = self._sample_within(t, t_next, saved, starts)
                h = t_next - t
            acceleration = self.recorder.record(t_next, inputs)
            value = self._stop_value(t_next, acceleration)
            if value > 0.0:  # not met yet: this step stands, the next one meets it
                break
            high, value_high = h, value
        return t_next, acceleration, value

    def _stop_value(self, time: float, acceleration: float) -> Optional[float]:
        return self.stop.value(time, acceleration, self.bond.pump_acceleration)

    # -- adaptive steps ---------------------------------------------------------------------------
    def _save(self, sampled: Sequence[Sampled]) -> tuple:
        """The bond's FMU states (and those of the `sampled` FMUs, with their last sample instants) and
        its coupling values at the start of a step."""
        bond = self.bond
        return (bond.vehicle.get_state(), bond.engine.get_state(), bond.values(),
                [(s, s.fmu.get_state(), s.last_sample) for s in sampled])

    def _restore(self, saved: tuple):
        vehicle_state, engine_state, values, sampled_states = saved
        self.bond.vehicle.set_state(vehicle_state)
        self.bond.engine.set_state(engine_state)
        self.bond.restore(values)
        for sampled, state, last_sample in sampled_states:
            sampled.fmu.set_state(state)
            sampled.last_sample = last_sample

    def _free(self, saved: tuple):
        self.bond.vehicle.free_state(saved[0])
        self.bond.engine.free_state(saved[1])
        for sampled, state, _ in saved[3]:
            sampled.fmu.free_state(state)

    def _sample_bound(self) -> bool:
        """Whether the next step is to end at the next sample instant rather than pass it: an input a
        sampled FMU holds changed over the last step, or the step's ends lack exact rates (the engine
        reports its speed ratio's rate along the turbine speed it was given: exact only at the end of
        a step along the cubic)."""
        return (self.bond.start_rate is None or not self.bond.along_cubic
                or any(sampled.held_changed for sampled in self.sampled))

    def _sample_within(self, t: float, end: float, saved: tuple, starts: list) -> float:
        """Sample the sampled FMUs within the step [t, end] (`Sampled.within`); where one asks for it,
        retake the step from the saved states to end earlier, and sample again within the shorter
        step. Returns the step's end."""
        while True:
            retake = None
            for sampled, start in zip(self.sampled, starts):
                instant = sampled.within(t, end, start)
                if instant is not None and (retake is None or instant < retake):
                    retake = instant
            if retake is None:
                return end
            self._restore(saved)
            end = retake
            self.iterations += self.bond.step(t, end - t)

    def coupling_error(self) -> Optional[float]:
        """The run's coupling error estimate: the steps' relative misses (`InterfaceJacobian.miss`),
        their mean over the run's time (None for a scheme without the estimate). An adaptive run holds
        each step's within the tolerance, so its mean too; the figures' errors are of that order or smaller."""
        end = self.bond.engine.time
        return self.missed / end if self.bond.has_estimate and end > 0.0 else None
