"""The ShiftControl FMU: the transmission control unit's shift schedule, discrete-time.

It samples its inputs at t = m T (T = `sample_period`) and puts each decision on its output at
that sample (`hdtc_physics.shift_control`; `decision_delay` later, where a TCU latency is wanted).
At a sample instant its outputs are those of the sample taken with the inputs as they are set
now (direct feedthrough at the communication point, declared in the model structure); the step
from the instant then takes the sample its outputs last showed there (what the host was told is
what was decided, even where a Gauss-Seidel host sets the next instant's inputs before the
step), or, where they were not read there, the sample on the inputs at the step. A communication step may be of any length: samples
within a step see the inputs of the step's start, held, or, for vehicle speed and speed ratio,
along the Taylor polynomials of their derivative inputs (FMI's input derivatives), and an output
changes only at a sample instant. So a master that sets the inputs at every sample instant and
reads the outputs before stepping the plant sees every decision when it acts; one that steps past
instants (with the inputs' polynomials over the step) learns from `decision_time` the first
instant within the step at which a command changed.
"""
import math

from pythonfmu.default_experiment import DefaultExperiment

from hdtc_physics.data import load_shift_schedule
from hdtc_physics.numerics import InputPolynomial
from hdtc_physics.parameters import ParameterError
from hdtc_physics.shift_control import ControllerState, ShiftController, delay_samples

from .slave import HdtcSlave
from .variables import SHIFT_CONTROL_VARIABLES


class ShiftControlSlave(HdtcSlave):
    """Inputs vehicle speed, fuel supply and the plant's shift and lock-up state; output the gear
    command. Alone, with a vehicle-speed input, it shows the schedule's shift points."""

    VARIABLES = SHIFT_CONTROL_VARIABLES
    STATE_NAMES = ("state", "decision_time")
    STATE_TYPES = {"state": ControllerState}
    description = ("Automatic transmission shift control: shift schedule with hysteresis, "
                   "minimum time in gear, kick-down and the lock-up schedule; outputs gear and lock-up commands")
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=60.0, step_size=0.1)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._shown = None  # (the state, the sample at its instant that the outputs showed)

    def build_model(self, parameters: dict):
        schedule = load_shift_schedule(parameters["schedule_file"])
        if parameters["initial_gear"] > schedule.gear_count:
            raise ParameterError(f"initial_gear = {parameters['initial_gear']}: the schedule "
                                 f"{parameters['schedule_file']} has {schedule.gear_count} gears")
        try:
            delay = delay_samples(parameters["decision_delay"], parameters["sample_period"])
        except ValueError as error:
            raise ParameterError(str(error)) from None
        return ShiftController(schedule, parameters["sample_period"], delay)

    def initial_state(self) -> tuple:
        return (self.model.initial_state(self.initial_gear, self.start_fuel_supply(), self.initial_lockup_command), -1.0)

    def substeps(self, step: float):
        controller = self.model
        period = controller.sample_period
        samples = math.ceil((self.time + step - controller.sample_time(self.state.sample)) / period)
        return samples, f"samples of sample_period = {period:g} s"

    def _polynomials(self):
        """Vehicle speed and speed ratio over the step from now, along their derivative inputs."""
        return (InputPolynomial(self.vehicle_speed, self.vehicle_acceleration, self.vehicle_jerk, self.vehicle_jerk_rate),
                InputPolynomial(self.speed_ratio, self.speed_ratio_rate, self.speed_ratio_second_derivative,
                                self.speed_ratio_third_derivative))

    def _sampled(self, state: ControllerState, elapsed: float, speed, ratio) -> ControllerState:
        return self.model.sample(state, speed.at(elapsed), self.fuel_supply, bool(self.shift_in_progress),
                                 self.lockup_engagement, ratio.at(elapsed))

    def _due(self, state: ControllerState, time: float) -> bool:
        """Whether the sample of `state` is at `time` or before (to round-off): taken from there."""
        return self.model.sample_time(state.sample) <= time + 1e-9 * max(1.0, time)

    def advance(self, step: float) -> tuple:
        """The samples in [start, end) of the step, each on the inputs there; (the state, the first
        of those instants at which a command changed, -1 if none)."""
        start, end = self.time, self.time + step
        state, (speed, ratio) = self.state, self._polynomials()
        shown, self._shown = self._shown, None
        decision_time = -1.0
        while self.model.sample_time(state.sample) < end - 1e-9 * max(1.0, end):
            instant = self.model.sample_time(state.sample)
            before = (state.output_gear, state.output_lockup)
            if shown is not None and shown[0] is state:  # the sample at the start, as its outputs showed it
                state = shown[1]
            else:
                state = self._sampled(state, instant - start, speed, ratio)
            if decision_time < 0.0 and (state.output_gear, state.output_lockup) != before:
                decision_time = instant
        return state, decision_time

    def compute_outputs(self) -> dict:
        state = self.state
        if self._due(state, self.time):  # at a sample instant: its sample, on the inputs set now
            speed, ratio = self._polynomials()
            state = self._sampled(state, 0.0, speed, ratio)
            self._shown = (self.state, state)  # the step from here takes this sample
        return {"gear_command": state.output_gear, "lockup_command": state.output_lockup,
                **self.compute_state_outputs()}

    def compute_state_outputs(self) -> dict:
        return {"decision_time": self.decision_time}
