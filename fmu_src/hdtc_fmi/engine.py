"""The Engine FMU: ICE + reducer + hydrodynamic torque converter + lock-up clutch.

State: pump speed ω_p and the lock-up clutch (`lockup_stepping.LockupState`). With the clutch
open (no capacity, none commanded: the default) it is the paper's engine and converter.
"""
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Status

from hdtc_physics.assembly import initial_pump_speed, make_engine_side, side_parameters
from hdtc_physics.data import load_converter_characteristic, load_full_load_curve
from hdtc_physics.lockup import locked_torque_by_speed, slip_direction, static_locked_torque
from hdtc_physics.lockup_stepping import LockupState, advance_engine_lockup, clutch_open, initial_lockup_state
from hdtc_physics.numerics import InputPolynomial
from hdtc_physics.powertrain import speed_ratio_rate

from .slave import HdtcSlave, Outputs
from .variables import ENGINE_VARIABLES

PUMP_MODEL = ("turbine_torque_rate_decay", "turbine_torque_rate_turbine_derivative")
CURVATURES = ("turbine_torque_pump_curvature", "turbine_torque_cross_curvature", "turbine_torque_speed_curvature")


class EngineSlave(HdtcSlave):
    """Input turbine speed (and its rate over the step) and the lock-up command, output turbine
    torque: the engine and converter as one aggregate (paper, introduction). Alone, with
    turbine_speed = 0 and the default idle start, it runs a stall test: the pump settles at the
    stall speed."""

    VARIABLES = ENGINE_VARIABLES
    STATE_NAMES = ("state", "last_step")  # the last step's length: the rates it reports use it
    STATE_TYPES = {"state": LockupState}
    description = ("ICE + reducer + hydrodynamic torque converter (Demić) with a lock-up clutch; input turbine "
                   "speed, output turbine torque")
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
        """A closed lock-up at t = 0 starts the pump at the turbine's speed, the clutch stuck."""
        engagement = self.initial_lockup_engagement
        if engagement > 0.0:
            pump_speed = self.turbine_speed
        else:
            pump_speed = initial_pump_speed(self.model, self.initial_mode, self.idle_speed, self.start_fuel_supply(),
                                            self.turbine_speed)
        return initial_lockup_state(pump_speed, self.turbine_speed, engagement), 0.0

    def substeps(self, step: float):
        in_use = not clutch_open(self.state, self.lockup_command)
        return self.rk4_substeps(step, "the lock-up clutch in use" if in_use else None)

    def advance(self, step: float) -> tuple:
        state = advance_engine_lockup(
            self.model, self.model.lockup, self.state, self.turbine_speed, self.turbine_acceleration,
            self.fuel_supply, self.lockup_command, step, self.max_substep, self.time, self.tolerance,
            self.turbine_jerk, self.turbine_jerk_rate,
        )
        return state, step

    def _clutch_outputs(self) -> dict:
        state = self.state
        return {"pump_speed": state.pump_speed, "engine_speed": self.model.reducer.engine_speed(state.pump_speed),
                "lockup_engagement": state.engagement, "lockup_locked": state.locked,
                "lockup_clutch_heat": state.clutch_heat, "lockup_change_time": state.changed_at}

    def compute_state_outputs(self) -> dict:
        return self._clutch_outputs()

    def compute_outputs(self) -> dict:
        side, state, fuel = self.model, self.state, self.fuel_supply
        clutch = side.lockup
        if state.locked:  # the pump rides on the turbine: M_T = M_r - (1 - k) M_p - J1 alpha_T
            speed = state.pump_speed
            out = side.outputs(speed, speed, fuel)
            turbine_torque = static_locked_torque(side, speed, fuel) - side.inertia * state.turbine_acceleration
            by_speed, rate, by_acceleration = locked_torque_by_speed(side, speed, fuel), 0.0, -side.inertia
            clutch_torque, pump_acceleration = turbine_torque - out.turbine_torque, state.turbine_acceleration
            # stuck: no pump model, no curvatures, and i = 1 (its rate 0)
            values, later = dict.fromkeys(PUMP_MODEL + CURVATURES + ("speed_ratio_rate",), 0.0), {}
        else:
            out = side.outputs(state.pump_speed, self.turbine_speed, fuel)
            capacity = clutch.capacity(state.engagement)
            direction = slip_direction(state.pump_speed, self.turbine_speed)
            clutch_torque = capacity * direction
            turbine_torque = out.turbine_torque + clutch_torque
            pump_acceleration = out.pump_acceleration - clutch_torque / side.inertia
            # the capacity's mean rate over a step as long as the last one: exact along the ramp, and
            # bounded where the ramp ends within the step (a short engage time)
            horizon = self.last_step or clutch.engage_time
            ahead = clutch.engagement_after(state.engagement, self.lockup_command, horizon)
            capacity_rate = clutch.capacity(ahead - state.engagement) / horizon
            by_speed, by_acceleration = out.turbine_torque_by_turbine_speed, 0.0
            rate = out.turbine_torque_by_pump_speed * pump_acceleration + capacity_rate * direction
            values = {}
            later = self._interface_terms(out, pump_acceleration)
        return Outputs({
            **values,
            "turbine_torque": turbine_torque,
            "turbine_torque_speed_derivative": by_speed,
            "turbine_torque_rate": rate,
            "turbine_torque_acceleration_derivative": by_acceleration,
            "engine_torque": out.engine_torque,
            "reducer_torque": out.reducer_torque,
            "pump_torque": out.pump_torque,
            "speed_ratio": out.speed_ratio,
            "torque_ratio": out.torque_ratio,
            "converter_efficiency": out.converter_efficiency,
            "pump_acceleration": pump_acceleration,
            "lockup_torque": clutch_torque,
            "lockup_slip": state.pump_speed - self.turbine_speed,
            **self._clutch_outputs(),
        }, later)

    def _interface_terms(self, out, pump_acceleration: float) -> dict:
        """The open converter's interface terms as groups computed on their first read (`Outputs`):
        the linear pump model, the turbine torque's curvatures, and the speed ratio's rate along
        the turbine speed's inputs (its rate at the end of the last step: the Hermite's, the vehicle's)."""
        side, pump_speed, turbine_speed, fuel = self.model, self.state.pump_speed, self.turbine_speed, self.fuel_supply

        def pump_model():
            return dict(zip(PUMP_MODEL, side.pump_model(pump_speed, turbine_speed, fuel, out.turbine_torque_by_pump_speed)))

        def curvatures():
            return dict(zip(CURVATURES, side.turbine_torque_curvatures(pump_speed, turbine_speed,
                                                                       out.turbine_torque_by_pump_speed)))

        def ratio_rate():
            turbine_rate = InputPolynomial(turbine_speed, self.turbine_acceleration, self.turbine_jerk,
                                           self.turbine_jerk_rate).derivative(self.last_step)
            return {"speed_ratio_rate": speed_ratio_rate(pump_speed, turbine_speed, pump_acceleration, turbine_rate)}

        return {**dict.fromkeys(PUMP_MODEL, pump_model), **dict.fromkeys(CURVATURES, curvatures),
                "speed_ratio_rate": ratio_rate}
