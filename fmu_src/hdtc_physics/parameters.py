"""The scalar parameters of the model: one table for names, units, data-file keys and ranges.

The ranges are those of a plausible car (a wheel radius of 0.1-1.5 m, a converter of 0.05-1 m, an
oil of 500-2000 kg/m3, ...): beyond them a run would "complete" with a meaningless result.

This table is the single definition used by the data-file loader (`data.py`), by the FMUs (their
parameter variables, min/max and start values) and by scenario overrides. A value outside its
range is an error that names where it came from, the value and the allowed range; nothing is
clamped.
"""
import math
from dataclasses import dataclass, fields, make_dataclass
from typing import Optional, Tuple

from .units import RAD_S_PER_RPM


class ParameterError(ValueError):
    """A parameter value outside its allowed range (the message says where, what, and what is allowed)."""


@dataclass(frozen=True)
class ParameterSpec:
    """One tunable scalar.

    `name` is the SI name in code and the FMU variable name; `section`/`key` locate it in a
    powertrain data file, whose value times `file_scale` is the SI value (rpm → rad/s).
    Numbers must lie in the interval given by `lower`/`upper` (open where `*_open`).
    """

    name: str
    side: str  # "engine" or "vehicle": which FMU owns it
    section: str
    key: str
    unit: str
    description: str
    lower: Optional[float] = None
    upper: Optional[float] = None
    lower_open: bool = False
    upper_open: bool = False
    choices: Tuple[str, ...] = ()
    file_scale: float = 1.0
    display_unit: Optional[str] = None
    integer: bool = False  # a whole number (an FMI Integer)
    default: object = None  # the value where a data file leaves it out (None: the key is required)

    @property
    def is_text(self) -> bool:
        return bool(self.choices) or self.unit == "path"

    def allowed(self, scale: float = 1.0) -> str:
        """The allowed range in words, for error messages; with `scale` (a file's unit per SI
        unit, see `check`) in that unit."""
        if self.choices:
            return "one of " + ", ".join(f'"{c}"' for c in self.choices)
        if self.unit == "path":
            return "a path to a TOML data file"
        unit_name = self.display_unit if scale != 1.0 and self.display_unit else self.unit
        unit = "" if unit_name == "1" else f" {unit_name}"
        lower = None if self.lower is None else self.lower / scale
        upper = None if self.upper is None else self.upper / scale
        if lower is not None and upper is not None:
            left = "(" if self.lower_open else "["
            right = ")" if self.upper_open else "]"
            return f"in {left}{lower:.6g}, {upper:.6g}{right}{unit}"
        if lower is not None:
            return f"{'>' if self.lower_open else '>='} {lower:.6g}{unit}"
        if upper is not None:
            return f"{'<' if self.upper_open else '<='} {upper:.6g}{unit}"
        return "finite"

    def check(self, value, where: str, scale: float = 1.0):
        """Return the SI value (`value`·`scale`) if allowed, else raise ParameterError naming `where`.

        `scale` converts a value given in other units (rpm in a data file) to SI; the message
        shows the value as given."""
        if self.is_text:
            if not isinstance(value, str) or (self.choices and value not in self.choices):
                raise ParameterError(f"{where} = {value!r}: must be {self.allowed()}")
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(f"{where} = {value!r}: must be a number {self.allowed(scale)}")
        if self.integer:
            if float(value) != int(value):
                raise ParameterError(f"{where} = {value!r}: must be a whole number {self.allowed(scale)}")
            value = int(value)
        given = float(value)
        if not math.isfinite(given):
            raise ParameterError(f"{where} = {given}: must be finite, {self.allowed(scale)}")
        value = int(given) if self.integer else given * scale
        low, high = self.lower, self.upper
        tolerance = 1e-12 * max(abs(low or 0.0), abs(high or 0.0))  # bounds given in another unit
        if (low is not None and (value < low - tolerance or (self.lower_open and value == low))) or (
            high is not None and (value > high + tolerance or (self.upper_open and value == high))
        ):
            raise ParameterError(f"{where} = {given:g}: must be {self.allowed(scale)}")
        return value


def _spec(name, side, section, key, unit, description, **kw):
    return ParameterSpec(name, side, section, key, unit, description, **kw)


DERIVED = "derived"  # default of a parameter computed from the others when a data file leaves it out
EFFICIENCY = dict(lower=0.0, upper=1.0, lower_open=True)
IDLE_RPM_RANGE = (100.0, 5000.0)
MAX_GEARS = 6

PARAMETERS: Tuple[ParameterSpec, ...] = (
    # vehicle body and road
    _spec("mass", "vehicle", "vehicle", "mass_kg", "kg", "Vehicle mass m", lower=100.0, upper=100000.0),
    _spec("wheel_radius", "vehicle", "vehicle", "dynamic_wheel_radius_m", "m", "Dynamic wheel radius r_d", lower=0.1, upper=1.5),
    _spec("rolling_resistance_coefficient", "vehicle", "vehicle", "rolling_resistance_coefficient", "1",
          "Rolling resistance coefficient f", lower=0.0, upper=0.3),
    _spec("aero_drag_factor", "vehicle", "vehicle", "aero_drag_factor_N_s2_per_m2", "N.s2/m2",
          "Aerodynamic drag factor K*A (R_v = K*A*v*|v|)", lower=0.0, upper=10.0),
    _spec("gravity", "vehicle", "vehicle", "gravity_m_per_s2", "m/s2", "Gravitational acceleration g", lower=1.0, upper=30.0),
    _spec("rotating_mass", "vehicle", "vehicle", "rotating_mass", "1",
          'Rotating-mass coefficient variant: "physical" (docs/model.md) or "paper" (eq. 44 as printed)',
          choices=("physical", "paper")),
    # driveline
    _spec("planetary_ratio", "vehicle", "driveline", "planetary_ratio", "1",
          "Planetary gearset ratio i_m = turbine speed / propeller-shaft speed", lower=0.2, upper=10.0),
    _spec("planetary_efficiency", "vehicle", "driveline", "planetary_efficiency", "1",
          "Planetary gearset efficiency eta_m", **EFFICIENCY),
    _spec("final_drive_ratio", "vehicle", "driveline", "final_drive_ratio", "1",
          "Final drive ratio i_o = propeller-shaft speed / wheel speed", lower=1.0, upper=20.0),
    _spec("final_drive_efficiency", "vehicle", "driveline", "final_drive_efficiency", "1",
          "Final drive efficiency eta_o", **EFFICIENCY),
    _spec("turbine_inertia", "vehicle", "driveline", "turbine_inertia_kg_m2", "kg.m2",
          "Turbine wheel and shaft inertia J_t", lower=0.0, upper=50.0),
    _spec("transmission_inertia", "vehicle", "driveline", "transmission_inertia_kg_m2", "kg.m2",
          "Inertia J_transm of the shaft after the planetary gearset", lower=0.0, upper=500.0),
    _spec("wheels_inertia", "vehicle", "driveline", "wheels_inertia_kg_m2", "kg.m2",
          "Inertia of all wheels together, sum J_w", lower=0.0, upper=5000.0),
    # engine and reducer
    _spec("full_load_curve_file", "engine", "engine", "full_load_curve", "path",
          "Engine full-load torque curve (TOML; relative paths are taken in the FMU resources)"),
    _spec("friction_torque", "engine", "engine", "friction_torque_N_m", "N.m",
          "Engine friction torque M_fr of the fuel model M_e = phi*(M_full + M_fr) - M_fr (0: proportional)",
          lower=0.0, upper=2000.0),
    _spec("flywheel_inertia", "engine", "engine", "flywheel_inertia_kg_m2", "kg.m2",
          "Engine flywheel inertia J_z", lower=0.0, upper=50.0),
    _spec("reducer_ratio", "engine", "reducer", "ratio", "1",
          "Reducer ratio i_r = engine speed / pump speed", lower=0.05, upper=20.0),
    _spec("reducer_efficiency", "engine", "reducer", "efficiency", "1", "Reducer efficiency eta_r", **EFFICIENCY),
    # converter
    _spec("converter_file", "engine", "converter", "characteristic", "path",
          "Converter characteristic, lambda form or SAE J643 form (TOML; relative paths are taken in the FMU resources)"),
    _spec("active_diameter", "engine", "converter", "active_diameter_m", "m", "Converter active diameter D",
          lower=0.05, upper=1.0),
    _spec("fluid_density", "engine", "converter", "fluid_density_kg_per_m3", "kg/m3",
          "Converter fluid density rho", lower=500.0, upper=2000.0),
    _spec("coupling_start_speed_ratio", "engine", "converter", "coupling_start_speed_ratio", "1",
          "Speed ratio i_c where the regularised coupling region starts", lower=0.0, upper=1.0,
          lower_open=True, upper_open=True),
    _spec("pump_inertia", "engine", "converter", "pump_inertia_kg_m2", "kg.m2", "Pump wheel inertia J_p",
          lower=0.0, upper=50.0, lower_open=True),
    # initial state
    _spec("initial_mode", "engine", "initial_state", "mode", "1",
          'Initial state: "stall" (pump settled with the turbine held at its initial speed) or "idle"',
          choices=("stall", "idle")),
    _spec("idle_speed", "engine", "initial_state", "idle_speed_rpm", "rad/s",
          "Engine speed at t = 0 in idle mode (100 to 5000 rpm)", file_scale=RAD_S_PER_RPM, display_unit="rpm",
          lower=IDLE_RPM_RANGE[0] * RAD_S_PER_RPM, upper=IDLE_RPM_RANGE[1] * RAD_S_PER_RPM),
    # the automatic transmission (docs/transmission.md): gear 1 is the planetary ratio above; optional in data files
    _spec("gear_count", "vehicle", "gearset", "gear_count", "1",
          "Number of forward gears N (1: the planetary gearset alone, as the paper)", lower=1, upper=MAX_GEARS,
          integer=True, default=1),
    *(_spec(f"gear_ratio_{k}", "vehicle", "gearset", f"gear_ratio_{k}", "1",
            f"Ratio i_{k} of gear {k} (turbine speed / propeller-shaft speed; used when gear_count >= {k})",
            lower=0.2, upper=10.0, default=1.0) for k in range(2, MAX_GEARS + 1)),
    *(_spec(f"gear_efficiency_{k}", "vehicle", "gearset", f"gear_efficiency_{k}", "1",
            f"Efficiency eta_{k} of gear {k} (used when gear_count >= {k})", lower=0.0, upper=1.0, lower_open=True,
            default=0.98) for k in range(2, MAX_GEARS + 1)),
    _spec("upshift_torque_rise", "vehicle", "gearset", "upshift_torque_rise", "1",
          "Upshift: the oncoming clutch carries T_s = M_T + max(kappa_up M_T, shift_min_torque)", lower=0.0,
          upper=5.0, default=0.3),
    _spec("downshift_torque_dip", "vehicle", "gearset", "downshift_torque_dip", "1",
          "Downshift: the off-going clutch carries T_s = M_T - max(kappa_down M_T, shift_min_torque)", lower=0.0,
          upper=1.0, default=0.5),
    _spec("shift_min_torque", "vehicle", "gearset", "shift_min_torque_N_m", "N.m",
          "Least torque difference that moves the turbine to its new speed in a shift, Delta T_min", lower=0.0,
          upper=1000.0, default=20.0),
    _spec("initial_gear", "vehicle", "initial_state", "gear", "1", "Gear engaged at t = 0", lower=1,
          upper=MAX_GEARS, integer=True, default=1),
    # the lock-up clutch (docs/lockup.md): optional in data files
    _spec("lockup_torque_capacity", "engine", "lockup", "torque_capacity_N_m", "N.m",
          "Lock-up clutch torque capacity C_max at the turbine shaft (default: 1.5 times the engine's largest "
          "torque at the pump shaft, 1.5 M_e,max i_r eta_r)", lower=0.0, upper=20000.0, default=DERIVED),
    _spec("lockup_engage_time", "engine", "lockup", "engage_time_s", "s",
          "Lock-up clutch: time from open to full capacity (the capacity follows the command linearly)",
          lower=0.01, upper=10.0, default=0.5),
    _spec("initial_lockup_engagement", "engine", "initial_state", "lockup_engagement", "1",
          "Lock-up engagement at t = 0 (1: closed, the pump starting at the turbine's speed)", lower=0.0,
          upper=1.0, default=0.0),
)

PARAMETERS_BY_NAME = {spec.name: spec for spec in PARAMETERS}


class _Parameters:
    """All scalar parameters, SI (field names and meanings: `PARAMETERS`)."""

    def replaced(self, overrides: dict, where: str) -> "PowertrainParameters":
        """A copy with `overrides` (name → SI value) checked and applied."""
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        for name, value in overrides.items():
            spec = PARAMETERS_BY_NAME.get(name)
            if spec is None:
                raise ParameterError(
                    f"{where}: unknown parameter {name!r}; known: {', '.join(sorted(PARAMETERS_BY_NAME))}"
                )
            values[name] = spec.check(value, f"{where} {name}")
        return PowertrainParameters(**values)


PowertrainParameters = make_dataclass(
    "PowertrainParameters", [(spec.name, object) for spec in PARAMETERS], bases=(_Parameters,), frozen=True)
PowertrainParameters.__doc__ = _Parameters.__doc__
