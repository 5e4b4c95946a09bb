"""The ShiftControl FMU: the transmission control unit's shift schedule, discrete-time.

It samples its inputs at t = m T (T = `sample_period`) and puts each decision on its output one
sample later (`hdtc_physics.shift_control`). A communication step may be of any length: samples
within a step see the inputs of the step's start, held, or, for vehicle speed and speed ratio,
along the Taylor polynomials of their derivative inputs (FMI's input derivatives), and an output
changes only at a sample instant. So a master that hits every sample instant sees every decision
when it is made; one that steps past them (with the inputs' polynomials over the step) learns
from `decision_time` the first instant within the step whose decision changed a command.
"""
import math

from pythonfmu.default_experiment import DefaultExperiment

from hdtc_physics.data import load_shift_schedule
from hdtc_physics.numerics import InputPolynomial
from hdtc_physics.parameters import ParameterError
from hdtc_physics.shift_control import ControllerState, ShiftController, initial_controller_state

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

    def build_model(self, parameters: dict):
        schedule = load_shift_schedule(parameters["schedule_file"])
        if parameters["initial_gear"] > schedule.gear_count:
            raise ParameterError(f"initial_gear = {parameters['initial_gear']}: the schedule "
                                 f"{parameters['schedule_file']} has {schedule.gear_count} gears")
        return ShiftController(schedule, parameters["sample_period"])

    def initial_state(self) -> tuple:
        return (initial_controller_state(self.initial_gear, self.fuel_supply, self.initial_lockup_command), -1.0)

    def substeps(self, step: float):
        controller = self.model
        period = controller.sample_period
        samples = math.ceil((self.time + step - controller.sample_time(self.state.sample)) / period)
        return samples, f"samples of sample_period = {period:g} s"

    def advance(self, step: float) -> tuple:
        start, end = self.time, self.time + step
        controller, state = self.model, self.state
        speed = InputPolynomial(self.vehicle_speed, self.vehicle_acceleration, self.vehicle_jerk, self.vehicle_jerk_rate)
        ratio = InputPolynomial(self.speed_ratio, self.speed_ratio_rate, self.speed_ratio_second_derivative,
                                self.speed_ratio_third_derivative)
        decision_time = -1.0
        while controller.sample_time(state.sample) < end - 1e-9 * max(1.0, end):
            instant = controller.sample_time(state.sample)
            before = (state.decided_gear, state.decided_lockup)
            state = controller.sample(state, speed.at(instant - start), self.fuel_supply, bool(self.shift_in_progress),
                                      self.lockup_engagement, ratio.at(instant - start))
            if decision_time < 0.0 and (state.decided_gear, state.decided_lockup) != before:
                decision_time = instant
        return controller.finish_step(state, end), decision_time

    def compute_outputs(self) -> dict:
        return {"gear_command": self.state.output_gear, "lockup_command": self.state.output_lockup,
                "decision_time": self.decision_time}

    compute_state_outputs = compute_outputs
