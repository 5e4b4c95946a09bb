"""The Engine FMU: ICE + reducer + hydrodynamic torque converter; state: pump speed ω_p."""
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Status

from hdtc_physics.assembly import initial_pump_speed, make_engine_side, side_parameters
from hdtc_physics.data import load_converter_characteristic, load_full_load_curve
from hdtc_physics.stepping import advance_engine

from .slave import HdtcSlave
from .variables import ENGINE_VARIABLES


class EngineSlave(HdtcSlave):
    """Input turbine speed (and its rate over the step), output turbine torque: the engine and
    converter as one aggregate (paper, introduction). Alone, with turbine_speed = 0 and the
    default idle start, it runs a stall test: the pump settles at the stall speed."""

    VARIABLES = ENGINE_VARIABLES
    STATE_NAMES = ("state_pump_speed",)
    description = "ICE + reducer + hydrodynamic torque converter (Demić); input turbine speed, output turbine torque"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=60.0, step_size=0.1)

    def build_model(self, parameters: dict):
        full_load = load_full_load_curve(parameters["full_load_curve_file"])
        characteristic, conditions = load_converter_characteristic(parameters["converter_file"])
        if conditions is not None and (conditions.active_diameter, conditions.fluid_density) != (
            parameters["active_diameter"], parameters["fluid_density"]
        ):
            self.log(
                f"{self.instance_name}: converter data measured at D = {conditions.active_diameter:g} m, "
                f"rho = {conditions.fluid_density:g} kg/m3 are scaled by similarity (M ~ rho D^5) to "
                f"active_diameter = {parameters['active_diameter']:g} m, fluid_density = {parameters['fluid_density']:g} kg/m3",
                Fmi2Status.warning,
            )
        return make_engine_side(full_load, characteristic, **side_parameters(parameters, "engine"))

    def initial_state(self) -> tuple:
        return (initial_pump_speed(self.model, self.initial_mode, self.idle_speed, self.fuel_supply,
                                   self.turbine_speed),)

    def advance(self, step: float) -> None:
        self.state_pump_speed = advance_engine(
            self.model, self.state_pump_speed, self.turbine_speed, self.turbine_acceleration,
            self.fuel_supply, step, self.max_substep,
        )

    def compute_state_outputs(self) -> dict:
        return {"pump_speed": self.state_pump_speed,
                "engine_speed": self.model.reducer.engine_speed(self.state_pump_speed)}

    def compute_outputs(self) -> dict:
        out = self.model.outputs(self.state_pump_speed, self.turbine_speed, self.fuel_supply)
        return {
            "turbine_torque": out.turbine_torque,
            "turbine_torque_speed_derivative": out.turbine_torque_by_turbine_speed,
            "turbine_torque_rate": out.turbine_torque_by_pump_speed * out.pump_acceleration,
            "pump_speed": out.pump_speed,
            "engine_speed": out.engine_speed,
            "engine_torque": out.engine_torque,
            "reducer_torque": out.reducer_torque,
            "pump_torque": out.pump_torque,
            "speed_ratio": out.speed_ratio,
            "torque_ratio": out.torque_ratio,
            "converter_efficiency": out.converter_efficiency,
            "pump_acceleration": out.pump_acceleration,
        }
