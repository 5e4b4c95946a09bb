"""The variable table of each FMU: one definition for registration, XML, docs and harness checks.

Pure data (no pythonfmu import), so the harness and the doc generator can read it too.
Parameters come from the physics parameter table (`hdtc_physics.parameters.PARAMETERS`); their
start values are the bundled default data set's, read when an FMU is built or instantiated.
"""
import math
from dataclasses import dataclass
from typing import Optional, Tuple

from hdtc_physics.parameters import MAX_GEARS, PARAMETERS, ParameterSpec


@dataclass(frozen=True)
class FmuVariable:
    """One FMI scalar variable.

    `depends_on` lists, for an output, the inputs it depends on directly (feedthrough); an output
    with none depends on the FMU's state and parameters only. `start` of a parameter is None when
    it comes from the default data set.
    """

    name: str
    causality: str  # "parameter", "input" or "output"
    unit: str  # FMI unit name, "1" dimensionless; "" for String, Integer and Boolean
    description: str
    type: str = "Real"  # "Real", "Integer", "Boolean" or "String"
    start: object = None
    depends_on: Tuple[str, ...] = ()
    min: Optional[float] = None
    max: Optional[float] = None
    display_unit: Optional[str] = None
    spec: Optional[ParameterSpec] = None  # parameters: the allowed values, checked at initialization


def _parameter(spec: ParameterSpec, start=None) -> FmuVariable:
    text = spec.is_text
    description = spec.description
    if spec.choices:
        description += f" (one of: {', '.join(spec.choices)})"
    kind = "String" if text else "Integer" if spec.integer else "Real"
    return FmuVariable(
        name=spec.name, causality="parameter", unit="" if kind != "Real" else spec.unit,
        description=description, type=kind, start=start,
        min=None if text else spec.lower, max=None if text else spec.upper,
        display_unit=spec.display_unit, spec=spec,
    )


def _parameters(side: str, starts: dict = None) -> Tuple[FmuVariable, ...]:
    """The physics parameters of one side; `starts` overrides the data set's start values."""
    starts = starts or {}
    return tuple(_parameter(spec, starts.get(spec.name)) for spec in PARAMETERS if spec.side == side)


def _fmu_only(name, side, unit, description, start, **bounds) -> FmuVariable:
    """A parameter of the FMU itself (numerics, initial condition), not of the data set."""
    return _parameter(ParameterSpec(name, side, "", "", unit, description, **bounds), start)


def _max_substep(side: str, start: float) -> FmuVariable:
    return _fmu_only("max_substep", side, "s",
                     "Longest internal RK4 sub-step (with tolerance = 0, and in the event phases: a slipping "
                     "lock-up clutch, a shift's inertia phase); each step is split into equal sub-steps",
                     start, lower=0.0, lower_open=True)


DEFAULT_INTEGRATION_TOLERANCE = 0.0  # fixed RK4 sub-steps, as a fixed-step master expects


def _tolerance(side: str) -> FmuVariable:
    return _fmu_only("tolerance", side, "1",
                     "Relative local error tolerance of the error-controlled integration (RODAS4, L-stable "
                     "Rosenbrock) within each communication step, of any length; 0: fixed RK4 sub-steps of "
                     "max_substep",
                     DEFAULT_INTEGRATION_TOLERANCE, lower=0.0, upper=0.1)


RPM = "rpm"
KMH = "km/h"
# |omega_T| beyond which the Engine refuses a turbine speed (95,000 rpm): no converter turns that fast (about five
# times the paper's pump speed at the engine's governed 6913 rpm), while the paper's car turns it at 2800 rad/s at
# 60 m/s, and at 5800 rad/s at 77 m/s (its terminal speed down a 30 % grade, fuel cut) in a 2.4 first gear.
TURBINE_SPEED_LIMIT = 1.0e4  # rad/s
AUTHOR = "hdtc-fmu"  # every FMU's and container's author
BUNDLED_DATA_FOLDER = "data"  # where an FMU carries the default data files, inside its resources

def _initial_fuel_supply(side: str, what: str) -> FmuVariable:
    """The fuel supply before t = 0, where a run starts from a steady cruise and its fuel steps at
    t = 0 (a host that sets no input before initialization can still give it)."""
    return _fmu_only("initial_fuel_supply", side, "1", f"Fuel supply {what} (a run from a steady cruise: the "
                     "cruise fuel, the fuel_supply input stepping at t = 0); -1: the fuel_supply input at "
                     "initialization", -1.0, lower=-1.0, upper=1.0)


# Alone, the Engine FMU starts at the data set's initial mode, "stall": with its default turbine speed
# 0 it is a stall test (start it at "idle" to watch the pump run up to the stall speed).
ENGINE_VARIABLES: Tuple[FmuVariable, ...] = _parameters("engine") + (
    _max_substep("engine", 0.01),
    _tolerance("engine"),
    _initial_fuel_supply("engine", "the initial state is found at"),
    FmuVariable("fuel_supply", "input", "1", "Fuel supply phi, fraction of full load", start=1.0, min=0.0, max=1.0),
    FmuVariable("turbine_speed", "input", "rad/s", "Turbine speed omega_T at the start of the step",
                start=0.0, min=-TURBINE_SPEED_LIMIT, max=TURBINE_SPEED_LIMIT, display_unit=RPM),
    FmuVariable("turbine_acceleration", "input", "rad/s2",
                "Rate of change of turbine speed at the step's start (0: turbine speed held constant)", start=0.0),
    FmuVariable("turbine_jerk", "input", "rad/s3",
                "Second time derivative of the turbine speed at the step's start (0: a ramp); with "
                "turbine_jerk_rate, omega_T(t) = omega_T0 + alpha t + j t^2/2 + r t^3/6 over the step", start=0.0),
    FmuVariable("turbine_jerk_rate", "input", "rad/s4",
                "Third time derivative of the turbine speed over the step (0: none)", start=0.0),
    FmuVariable("lockup_command", "input", "1",
                "Lock-up clutch command, 0 open to 1 closed; the capacity follows it at the engage rate",
                start=0.0, min=0.0, max=1.0),
    FmuVariable("turbine_torque", "output", "N.m",
                "Turbine torque M_T = k M_p + M_c (eq. 12 with the lock-up clutch torque M_c)",
                depends_on=("turbine_speed",)),
    FmuVariable("turbine_torque_speed_derivative", "output", "N.m.s/rad",
                "Interface Jacobian dM_T/d(omega_T) at constant pump speed", depends_on=("turbine_speed",)),
    FmuVariable("turbine_torque_rate", "output", "N.m/s",
                "Rate of change of M_T from the pump's own acceleration, dM_T/d(omega_p) * d(omega_p)/dt",
                depends_on=("fuel_supply", "turbine_speed")),
    FmuVariable("turbine_torque_rate_decay", "output", "1/s",
                "Pump model for the vehicle: d(alpha_p)/d(omega_p), the rate at which the pump part of M_T "
                "settles (0 with the lock-up stuck)", depends_on=("fuel_supply", "turbine_speed")),
    FmuVariable("turbine_torque_rate_turbine_derivative", "output", "N.m/rad",
                "Pump model for the vehicle: dM_T/d(omega_p) * d(alpha_p)/d(omega_T), how the turbine speed "
                "drives the pump part of M_T (0 with the lock-up stuck)", depends_on=("fuel_supply", "turbine_speed")),
    FmuVariable("turbine_torque_pump_curvature", "output", "1/(N.m)",
                "Second-order expansion for the vehicle: A = (d2M_T/d(omega_p)2)/2 / (dM_T/d(omega_p))^2, the "
                "term A tau^2 of the pump part tau (0 with the lock-up stuck)", depends_on=("turbine_speed",)),
    FmuVariable("turbine_torque_cross_curvature", "output", "s/rad",
                "Second-order expansion for the vehicle: B = d2M_T/d(omega_p)d(omega_T) / (dM_T/d(omega_p)), the "
                "term B tau (omega_T - omega_T0) (0 with the lock-up stuck)", depends_on=("turbine_speed",)),
    FmuVariable("turbine_torque_speed_curvature", "output", "N.m.s2/rad2",
                "Second-order expansion for the vehicle: C = (d2M_T/d(omega_T)2)/2, the term C (omega_T - "
                "omega_T0)^2 (0 with the lock-up stuck)", depends_on=("turbine_speed",)),
    FmuVariable("pump_speed", "output", "rad/s", "Pump speed omega_p (state)", display_unit=RPM),
    FmuVariable("engine_speed", "output", "rad/s", "Engine speed omega_e = i_r omega_p", display_unit=RPM),
    FmuVariable("engine_torque", "output", "N.m", "Engine torque M_e at the current fuel supply",
                depends_on=("fuel_supply",)),
    FmuVariable("reducer_torque", "output", "N.m", "Engine torque delivered to the pump shaft, M_r (eq. 15)",
                depends_on=("fuel_supply",)),
    FmuVariable("pump_torque", "output", "N.m", "Pump load torque M_p (eq. 4)", depends_on=("turbine_speed",)),
    FmuVariable("speed_ratio", "output", "1", "Converter speed ratio i = omega_T/omega_p (0 with the pump at rest)",
                depends_on=("turbine_speed",)),
    FmuVariable("speed_ratio_rate", "output", "1/s",
                "di/dt = (alpha_T - i alpha_p)/omega_p at the end of the last step, alpha_T along the turbine "
                "speed inputs (for a master that interpolates speed_ratio between communication points; 0 "
                "with the pump at rest)",
                depends_on=("fuel_supply", "turbine_speed", "turbine_acceleration", "turbine_jerk",
                            "turbine_jerk_rate")),
    FmuVariable("torque_ratio", "output", "1", "Converter torque ratio k (1 in overrun)",
                depends_on=("turbine_speed",)),
    FmuVariable("converter_efficiency", "output", "1",
                "Converter efficiency: k*i, or 1/i in overrun (power from turbine to pump)",
                depends_on=("turbine_speed",)),
    FmuVariable("pump_acceleration", "output", "rad/s2", "d(omega_p)/dt = (M_r - M_p - M_c)/J1 (eq. 16)",
                depends_on=("fuel_supply", "turbine_speed")),
    FmuVariable("turbine_torque_acceleration_derivative", "output", "N.m.s2/rad",
                "Interface Jacobian dM_T/d(alpha_T): -J1 with the lock-up clutch stuck (the engine's inertia "
                "rides on the turbine), 0 slipping", depends_on=("turbine_speed",)),
    FmuVariable("lockup_engagement", "output", "1", "Lock-up capacity as a fraction of lockup_torque_capacity"),
    FmuVariable("lockup_locked", "output", "", "True while the lock-up clutch is stuck (pump and turbine as one)",
                type="Boolean"),
    FmuVariable("lockup_torque", "output", "N.m", "Lock-up clutch torque M_c, from pump to turbine",
                depends_on=("fuel_supply", "turbine_speed")),
    FmuVariable("lockup_slip", "output", "rad/s", "Lock-up clutch slip omega_p - omega_T",
                depends_on=("turbine_speed",), display_unit=RPM),
    FmuVariable("lockup_clutch_heat", "output", "J", "Heat of the lock-up clutch since t = 0 (integral of M_c "
                "times slip)"),
    FmuVariable("lockup_change_time", "output", "s", "Time of the last stick or release of the lock-up clutch, "
                "found within the step (-1 before the first)"),
)

VEHICLE_VARIABLES: Tuple[FmuVariable, ...] = _parameters("vehicle") + (
    _fmu_only("initial_speed", "vehicle", "m/s", "Vehicle speed at t = 0", 0.0, display_unit=KMH),
    _max_substep("vehicle", 0.05),
    _tolerance("vehicle"),
    FmuVariable("turbine_torque", "input", "N.m", "Turbine torque M_T at the start of the step", start=70.0),
    FmuVariable("road_grade", "input", "rad", "Road grade angle u (uphill positive; 100 tan u in %)",
                start=0.0, min=-math.pi / 2, max=math.pi / 2, display_unit="deg"),
    FmuVariable("brake_force", "input", "N",
                "Brake force: opposes motion, and holds the car at rest together with rolling resistance",
                start=0.0, min=0.0),
    FmuVariable("turbine_torque_speed_derivative", "input", "N.m.s/rad",
                "Interface Jacobian dM_T/d(omega_T) from the engine (0: torque held)", start=0.0),
    FmuVariable("turbine_torque_rate", "input", "N.m/s",
                "Rate of change of M_T over the step from the engine side (0: torque held)", start=0.0),
    FmuVariable("turbine_torque_rate_decay", "input", "1/s",
                "Pump model from the engine: the pump part tau of M_T follows d(tau)/dt = rate + decay tau + "
                "turbine_derivative (omega_T - omega_T0) over the step (0 and 0: tau = rate t)", start=0.0),
    FmuVariable("turbine_torque_rate_turbine_derivative", "input", "N.m/rad",
                "Pump model from the engine: how the turbine speed drives the pump part of M_T (see "
                "turbine_torque_rate_decay)", start=0.0),
    FmuVariable("turbine_torque_pump_curvature", "input", "1/(N.m)",
                "Second-order expansion from the engine: the torque over the step is M_T0 + J d + tau + "
                "tau (A tau + B d) + C d^2 with d = omega_T - omega_T0; this is A (0: first order)", start=0.0),
    FmuVariable("turbine_torque_cross_curvature", "input", "s/rad",
                "Second-order expansion from the engine: B (see turbine_torque_pump_curvature; 0: first order)",
                start=0.0),
    FmuVariable("turbine_torque_speed_curvature", "input", "N.m.s2/rad2",
                "Second-order expansion from the engine: C (see turbine_torque_pump_curvature; 0: first order)",
                start=0.0),
    FmuVariable("turbine_torque_acceleration_derivative", "input", "N.m.s2/rad",
                "Interface Jacobian dM_T/d(alpha_T) from the engine, -J1 with its lock-up stuck: the vehicle "
                "carries that inertia within its step, about its previous step's turbine acceleration (0: none)",
                start=0.0, max=0.0),
    FmuVariable("gear_command", "input", "", "Gear to engage, 1 to gear_count (0: stay in the engaged gear); "
                "a change starts a shift at the next step", type="Integer", start=0, min=0, max=MAX_GEARS),
    FmuVariable("turbine_speed", "output", "rad/s",
                "Turbine speed omega_T = v i_o i_k / r_d in gear k (eq. 39); a state of its own during a shift",
                display_unit=RPM),
    FmuVariable("vehicle_speed", "output", "m/s", "Vehicle speed v (state)", display_unit=KMH),
    FmuVariable("acceleration", "output", "m/s2", "Vehicle acceleration dv/dt",
                depends_on=("turbine_torque", "road_grade", "brake_force")),
    FmuVariable("tractive_force", "output", "N", "Tractive force at the wheels F_o (eq. 13)",
                depends_on=("turbine_torque",)),
    FmuVariable("aero_drag", "output", "N", "Aerodynamic drag R_v = K*A v|v|"),
    FmuVariable("resistance_force", "output", "N",
                "Rolling resistance plus brake force acting against motion (a reaction at standstill)",
                depends_on=("turbine_torque", "road_grade", "brake_force")),
    FmuVariable("grade_resistance", "output", "N", "Grade resistance R_u = m g sin u", depends_on=("road_grade",)),
    FmuVariable("dynamic_factor", "output", "1", "Dynamic factor D = (F_o - R_v)/(m g) (eq. 57)",
                depends_on=("turbine_torque",)),
    FmuVariable("distance", "output", "m", "Distance travelled (state)"),
    FmuVariable("gear", "output", "", "Gear engaged (during a shift: the gear being left)", type="Integer"),
    FmuVariable("shift_in_progress", "output", "", "True during the inertia phase of a shift", type="Boolean"),
    FmuVariable("clutch_heat", "output", "J", "Heat of the shift clutches since t = 0 (integral of T_s times slip)"),
    FmuVariable("last_shift_duration", "output", "s", "Duration of the last completed shift's inertia phase"),
    FmuVariable("turbine_torque_pump_change", "output", "N.m",
                "The pump part of M_T the vehicle integrated with, at the end of the last step: "
                "turbine_torque_rate times the step without the pump model"),
    FmuVariable("turbine_acceleration", "output", "rad/s2",
                "Turbine acceleration d(omega_T)/dt at the end of the last step, with the turbine torque the step "
                "integrated with (a shift, or the engine's inertia carried: the step's mean rate)"),
)

def _input_derivatives(name: str, derivatives: Tuple[str, ...], units: Tuple[str, ...]) -> Tuple[FmuVariable, ...]:
    """The first three time derivatives of input `name` at the step's start (FMI's input derivatives,
    which pythonfmu does not export): within a step the FMU takes the input as their Taylor
    polynomial, x0 + x1 t + x2 t^2/2 + x3 t^3/6; 0 holds it."""
    orders = ("First", "Second", "Third")
    return tuple(FmuVariable(derivative, "input", unit, f"{order} time derivative of {name} at the step's start "
                             "(0: held over the step)", start=0.0)
                 for derivative, unit, order in zip(derivatives, units, orders))


# The ShiftControl's inputs that a master may pass with their time derivatives (sampling within a step)
SHIFT_CONTROL_INPUT_DERIVATIVES = {
    "vehicle_speed": ("vehicle_acceleration", "vehicle_jerk", "vehicle_jerk_rate"),
    "speed_ratio": ("speed_ratio_rate", "speed_ratio_second_derivative", "speed_ratio_third_derivative"),
}


# The transmission control unit (docs/transmission.md): discrete-time; a decision acts at its sample,
# so at a sample instant the commands depend on the inputs there (direct feedthrough).
SHIFT_CONTROL_DECISION_INPUTS = ("vehicle_speed", "fuel_supply", "speed_ratio", "shift_in_progress", "lockup_engagement")
SHIFT_CONTROL_VARIABLES: Tuple[FmuVariable, ...] = (
    _fmu_only("schedule_file", "shift", "path",
              "Shift schedule (hdtc-shift-schedule TOML): absolute, file:// URI, or relative to the FMU's resources",
              f"{BUNDLED_DATA_FOLDER}/shift_schedule.toml"),
    _fmu_only("sample_period", "shift", "s", "Sample period T of the shift logic: it samples its inputs at t = m T",
              0.1, lower=1e-3, upper=10.0),
    _fmu_only("decision_delay", "shift", "s", "Latency of the shift logic: a decision reaches the outputs this long "
              "after its sample (a whole number of sample periods; 0: at its own sample)", 0.0, lower=0.0, upper=10.0),
    _parameter(ParameterSpec("initial_gear", "shift", "", "", "1", "Gear engaged at t = 0 (as the Vehicle's)",
                             lower=1, upper=MAX_GEARS, integer=True), 1),
    _fmu_only("initial_lockup_command", "shift", "1", "Lock-up command at t = 0 (1: closed, as the Engine's "
              "initial_lockup_engagement)", 0.0, lower=0.0, upper=1.0),
    _initial_fuel_supply("shift", "seen before t = 0, for the kick-down's rise at the first sample"),
    FmuVariable("vehicle_speed", "input", "m/s", "Vehicle speed v at the step's start, sampled at t = m T (within "
                "a step along its derivative inputs)", start=0.0, display_unit=KMH),
    *_input_derivatives("vehicle_speed", SHIFT_CONTROL_INPUT_DERIVATIVES["vehicle_speed"], ("m/s2", "m/s3", "m/s4")),
    FmuVariable("fuel_supply", "input", "1", "Fuel supply phi (the throttle), sampled at t = m T", start=1.0,
                min=0.0, max=1.0),
    FmuVariable("speed_ratio", "input", "1", "Converter speed ratio at the step's start (for the lock-up schedule; "
                "within a step along its derivative inputs)", start=0.0),
    *_input_derivatives("speed_ratio", SHIFT_CONTROL_INPUT_DERIVATIVES["speed_ratio"], ("1/s", "1/s2", "1/s3")),
    FmuVariable("shift_in_progress", "input", "", "From the Vehicle: true during a shift's inertia phase",
                type="Boolean", start=False),
    FmuVariable("lockup_engagement", "input", "1",
                "From the Engine: lock-up capacity fraction (a shift waits until it is 0)", start=0.0, min=0.0, max=1.0),
    FmuVariable("gear_command", "output", "", "Gear decided at the last sample instant (at one: on the inputs set "
                "there), decision_delay earlier with a latency", type="Integer", depends_on=SHIFT_CONTROL_DECISION_INPUTS),
    FmuVariable("lockup_command", "output", "1", "Lock-up clutch command decided as gear_command is, 0 open to 1 "
                "closed (always 0 without a [lockup] table in the schedule)", depends_on=SHIFT_CONTROL_DECISION_INPUTS),
    FmuVariable("decision_time", "output", "s", "The first sample instant within the last step at which a command "
                "changed (a step from a sample instant includes it); -1 if none did"),
)

FMU_VARIABLES = {"Engine": ENGINE_VARIABLES, "Vehicle": VEHICLE_VARIABLES, "ShiftControl": SHIFT_CONTROL_VARIABLES}

# Dimensions of the units used above: exponents of kg, m, s, rad; and display units (factor).
UNITS = {
    "1": {},
    "s": {"s": 1},
    "m": {"m": 1},
    "kg": {"kg": 1},
    "rad": {"rad": 1},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "m/s3": {"m": 1, "s": -3},
    "m/s4": {"m": 1, "s": -4},
    "rad/s": {"rad": 1, "s": -1},
    "rad/s2": {"rad": 1, "s": -2},
    "rad/s3": {"rad": 1, "s": -3},
    "rad/s4": {"rad": 1, "s": -4},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "J": {"kg": 1, "m": 2, "s": -2},
    "N.m/s": {"kg": 1, "m": 2, "s": -3},
    "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
    "N.m.s2/rad": {"kg": 1, "m": 2, "rad": -1},
    "N.m.s2/rad2": {"kg": 1, "m": 2, "rad": -2},
    "1/(N.m)": {"kg": -1, "m": -2, "s": 2},
    "s/rad": {"s": 1, "rad": -1},
    "N.m/rad": {"kg": 1, "m": 2, "s": -2, "rad": -1},
    "1/s": {"s": -1},
    "1/s2": {"s": -2},
    "1/s3": {"s": -3},
    "N.s2/m2": {"kg": 1, "m": -1},
    "kg.m2": {"kg": 1, "m": 2},
    "kg/m3": {"kg": 1, "m": -3},
}
DISPLAY_UNITS = {
    "rad/s": {RPM: 30.0 / math.pi},
    "m/s": {KMH: 3.6},
    "rad": {"deg": 180.0 / math.pi},
}



def start_values(variables, parameters, data_folder) -> dict:
    """Start value of every non-output variable: the table's own, else the data set's.

    `parameters` are the default data set's (`PowertrainParameters`), loaded from
    `data_folder`; data-file paths become `data/<file>`, relative to the FMU's resources folder,
    where the FMU resolves them.
    """
    from pathlib import Path

    values = {}
    for variable in variables:
        if variable.causality == "output":
            continue
        if variable.start is not None:
            values[variable.name] = variable.start
        else:
            value = getattr(parameters, variable.name)
            if variable.spec.unit == "path":
                value = f"{BUNDLED_DATA_FOLDER}/{Path(value).relative_to(data_folder).as_posix()}"
            values[variable.name] = value
    return values
