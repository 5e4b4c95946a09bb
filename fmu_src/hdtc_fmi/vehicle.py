"""The Vehicle FMU: turbine shaft, planetary, final drive, wheels, body; state: speed and distance."""
from pythonfmu.default_experiment import DefaultExperiment

from hdtc_physics.assembly import make_vehicle_side, side_parameters
from hdtc_physics.road import aero_drag
from hdtc_physics.stepping import advance_vehicle

from .slave import HdtcSlave
from .variables import VEHICLE_VARIABLES


class VehicleSlave(HdtcSlave):
    """Input turbine torque (with the engine's interface Jacobian and torque rate, both 0 for
    a plain zero-order hold), output turbine speed. Alone, under the default constant turbine
    torque, it accelerates to the speed where that torque balances the road loads."""

    VARIABLES = VEHICLE_VARIABLES
    STATE_NAMES = ("state_speed", "state_distance")
    description = "Vehicle with planetary gearset and final drive (Demić); input turbine torque, output turbine speed"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=500.0, step_size=0.5)

    def build_model(self, parameters: dict):
        return make_vehicle_side(**side_parameters(parameters, "vehicle"))

    def initial_state(self) -> tuple:
        return (self.initial_speed, 0.0)

    def advance(self, step: float) -> None:
        self.state_speed, self.state_distance = advance_vehicle(
            self.model, self.state_speed, self.state_distance, self.turbine_torque,
            self.turbine_torque_speed_derivative, self.turbine_torque_rate, self.road_grade,
            self.brake_force, step, self.max_substep,
        )

    def compute_state_outputs(self) -> dict:
        speed = self.state_speed
        return {"turbine_speed": self.model.driveline.turbine_speed(speed), "vehicle_speed": speed,
                "aero_drag": aero_drag(self.model.aero_drag_factor, speed), "distance": self.state_distance}

    def compute_outputs(self) -> dict:
        out = self.model.outputs(self.state_speed, self.turbine_torque, self.road_grade, self.brake_force)
        return {
            "turbine_speed": out.turbine_speed,
            "vehicle_speed": out.speed,
            "acceleration": out.acceleration,
            "tractive_force": out.tractive_force,
            "aero_drag": out.aero_drag,
            "resistance_force": out.resistance_force,
            "grade_resistance": out.grade_resistance,
            "dynamic_factor": out.dynamic_factor,
            "distance": self.state_distance,
        }
