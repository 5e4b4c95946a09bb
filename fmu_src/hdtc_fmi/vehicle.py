"""The Vehicle FMU: turbine shaft, N-speed gearset, final drive, wheels, body.

State: speed and distance; during the inertia phase of a shift also the turbine speed and the
clutch heat (`stepping.GearboxState`). With one gear (the default) it is the paper's vehicle.
"""
from pythonfmu.default_experiment import DefaultExperiment

from hdtc_physics.assembly import make_transmission, side_parameters
from hdtc_physics.parameters import ParameterError
from hdtc_physics.road import aero_drag
from hdtc_physics.stepping import GearboxState, advance_transmission, initial_gearbox_state, shift_ahead

from .slave import HdtcSlave, StepRejected
from .variables import VEHICLE_VARIABLES


class VehicleSlave(HdtcSlave):
    """Input turbine torque (with the engine's interface Jacobian and torque rate, both 0 for
    a plain zero-order hold) and the gear command, output turbine speed. Alone, under the
    default constant turbine torque, it accelerates to the speed where that torque balances the
    road loads."""

    VARIABLES = VEHICLE_VARIABLES
    STATE_NAMES = ("state",)
    STATE_TYPES = {"state": GearboxState}
    description = ("Vehicle with an N-speed gearset (one gear: the paper's planetary) and final drive (Demić); "
                   "input turbine torque and gear command, output turbine speed")
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=500.0, step_size=0.5)

    def build_model(self, parameters: dict):
        transmission = make_transmission(**side_parameters(parameters, "vehicle"))
        if parameters["initial_gear"] > transmission.count:
            raise ParameterError(f"initial_gear = {parameters['initial_gear']}: must be <= gear_count = "
                                 f"{transmission.count}")
        return transmission

    def initial_state(self) -> tuple:
        return (initial_gearbox_state(self.model, self.initial_gear, self.initial_speed),)

    def _command(self) -> int:
        command = self.gear_command
        if command == 0:
            return self.state.gear if not self.state.shifting else self.state.target_gear
        if not 1 <= command <= self.model.count:
            raise StepRejected(f"input gear_command = {command}: must be 0 (hold) or a gear 1 to {self.model.count}")
        return command

    def substeps(self, step: float):
        return self.rk4_substeps(step, "a shift's inertia phase" if shift_ahead(self.state, self._command()) else None)

    def advance(self, step: float) -> tuple:
        state = advance_transmission(
            self.model, self.state, self._command(), self.turbine_torque, self.turbine_torque_speed_derivative,
            self.turbine_torque_rate, self.road_grade, self.brake_force, step, self.max_substep,
            self.turbine_torque_acceleration_derivative, self.tolerance,
            (self.turbine_torque_rate_decay, self.turbine_torque_rate_turbine_derivative),
            (self.turbine_torque_pump_curvature, self.turbine_torque_cross_curvature,
             self.turbine_torque_speed_curvature),
        )
        return (state,)

    def _gear_outputs(self) -> dict:
        state = self.state
        return {"gear": state.gear, "shift_in_progress": state.shifting, "clutch_heat": state.clutch_heat,
                "last_shift_duration": state.last_shift_duration, "distance": state.distance,
                "turbine_torque_pump_change": state.pump_torque_change,
                "turbine_acceleration": state.turbine_acceleration}

    def compute_state_outputs(self) -> dict:
        state = self.state
        side = self.model.side(state.gear)
        return {"turbine_speed": state.turbine_speed, "vehicle_speed": state.speed,
                "aero_drag": aero_drag(side.aero_drag_factor, state.speed), **self._gear_outputs()}

    def compute_outputs(self) -> dict:
        state = self.state
        if state.shifting:
            out = self.model.shift_outputs(state.gear, state.target_gear, state.turbine_speed, state.speed,
                                           self.turbine_torque, self.road_grade, self.brake_force)
        else:  # with the engine's inertia on the turbine (lock-up stuck) its torque term is solved for
            by_acceleration = self.turbine_torque_acceleration_derivative
            out = self.model.side(state.gear).outputs(
                state.speed, self.turbine_torque - by_acceleration * state.turbine_ramp, self.road_grade,
                self.brake_force, -by_acceleration)
        return {
            "turbine_speed": out.turbine_speed,
            "vehicle_speed": out.speed,
            "acceleration": out.acceleration,
            "tractive_force": out.tractive_force,
            "aero_drag": out.aero_drag,
            "resistance_force": out.resistance_force,
            "grade_resistance": out.grade_resistance,
            "dynamic_factor": out.dynamic_factor,
            **self._gear_outputs(),
        }
