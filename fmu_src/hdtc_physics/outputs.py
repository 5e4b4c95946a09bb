"""What a run reports, whichever way it is solved: its series columns and its metrics (pure data).

Every column and metric has one SI unit and one description here; the results files, the
report, the Python API (`Run.series.attrs`) and the docs take them from this table.
"""
from typing import NamedTuple, Tuple


class Quantity(NamedTuple):
    name: str
    unit: str  # SI ("1" dimensionless)
    description: str
    label: str = ""  # short label for tables and plots (default: the name)


SERIES_COLUMNS: Tuple[Quantity, ...] = (
    Quantity("time", "s", "Simulated time"),
    Quantity("fuel_supply", "1", "Fuel supply phi in force (input)"),
    Quantity("road_grade", "rad", "Road grade angle u in force (input)"),
    Quantity("brake_force", "N", "Brake force in force (input)"),
    Quantity("vehicle_speed", "m/s", "Vehicle speed v"),
    Quantity("acceleration", "m/s2", "Vehicle acceleration dv/dt"),
    Quantity("dynamic_factor", "1", "Dynamic factor D = (F_o - R_v)/(m g) (eq. 57)"),
    Quantity("tractive_force", "N", "Tractive force at the wheels F_o (eq. 13)"),
    Quantity("aero_drag", "N", "Aerodynamic drag R_v = K*A v|v|"),
    Quantity("distance", "m", "Distance travelled"),
    Quantity("turbine_speed", "rad/s", "Turbine speed omega_T"),
    Quantity("turbine_torque", "N.m", "Turbine torque M_T = k M_p (eq. 12)"),
    Quantity("pump_speed", "rad/s", "Pump speed omega_p"),
    Quantity("engine_speed", "rad/s", "Engine speed omega_e = i_r omega_p"),
    Quantity("engine_torque", "N.m", "Engine torque M_e at the fuel supply in force"),
    Quantity("pump_torque", "N.m", "Pump load torque M_p (eq. 4)"),
    Quantity("speed_ratio", "1", "Converter speed ratio i = omega_T/omega_p"),
    Quantity("torque_ratio", "1", "Converter torque ratio k"),
    Quantity("converter_efficiency", "1", "Converter efficiency k*i (1/i in overrun)"),
    Quantity("pump_acceleration", "rad/s2", "Pump acceleration d(omega_p)/dt (eq. 16)"),
    Quantity("gear", "1", "Gear engaged (during a shift: the gear being left)"),
    Quantity("shift_in_progress", "1", "1 during the inertia phase of a shift, else 0"),
    Quantity("clutch_heat", "J", "Heat of the shift clutches since t = 0"),
    Quantity("lockup_engagement", "1", "Lock-up clutch capacity as a fraction of its largest (0 open)"),
    Quantity("lockup_slip", "rad/s", "Lock-up clutch slip omega_p - omega_T (0 stuck)"),
)
SERIES_NAMES: Tuple[str, ...] = tuple(q.name for q in SERIES_COLUMNS)
INPUT_COLUMNS: Tuple[str, ...] = ("fuel_supply", "road_grade", "brake_force")
GEARBOX_COLUMNS: Tuple[str, ...] = ("gear", "shift_in_progress", "clutch_heat")
LOCKUP_COLUMNS: Tuple[str, ...] = ("lockup_engagement", "lockup_slip")
# series columns that are not real numbers: written as integers (CSV, Parquet int64) and as 0/1
# (CSV) or booleans (Parquet); every other column is a float
INTEGER_COLUMNS: Tuple[str, ...] = ("gear",)
BOOLEAN_COLUMNS: Tuple[str, ...] = ("shift_in_progress",)
# A shift, as `shifts` lists it in the run's results.
SHIFT_FIELDS: Tuple[Quantity, ...] = (
    Quantity("time", "s", "Start of the shift (the sample at which the command reached the gearset)"),
    Quantity("from", "1", "Gear left"),
    Quantity("to", "1", "Gear engaged"),
    Quantity("vehicle_speed", "m/s", "Vehicle speed at the start of the shift"),
    Quantity("duration", "s", "Duration of the inertia phase, to synchronisation"),
    Quantity("clutch_heat", "J", "Heat of the slipping clutch over the shift"),
)

PAPER_METRICS: Tuple[Quantity, ...] = (
    Quantity("dynamic_factor_max", "1", "Largest dynamic factor D_max along the run, in gear (the inertia "
             "phases of shifts apart)", "D_max"),
    Quantity("speed_at_dynamic_factor_max", "m/s", "Vehicle speed where D_max occurs", "V_Dmax"),
    Quantity("max_speed", "m/s", "Largest speed of the run (the steady top speed of an acceleration run)", "v_max"),
    Quantity("max_acceleration", "m/s2", "Largest acceleration dv/dt along the run, in gear", "j_max"),
    Quantity("max_acceleration_paper", "m/s2", "The paper's derived form (D_max - f) g / delta_m",
             "j_max (paper form)"),
    Quantity("max_grade_percent_paper", "%", "The paper's derived form u_max = 100 (D_max - f)",
             "u_max (paper form)"),
    Quantity("max_grade_percent_exact", "%", "Grade 100 tan u held at D_max: sin u + f cos u = D_max (null "
             "where D_max exceeds sqrt(1 + f^2): no grade takes it)", "u_max (exact)"),
)
# The peaks within the shifts' inertia phases, where the turbine's stored energy surges through the
# shift clutch into the car; None in a run without shifts.
SHIFT_METRICS: Tuple[Quantity, ...] = (
    Quantity("dynamic_factor_max_in_shifts", "1", "Largest dynamic factor within the inertia phases of shifts",
             "D_max in shifts"),
    Quantity("speed_at_dynamic_factor_max_in_shifts", "m/s", "Vehicle speed where the largest D within shifts occurs",
             "V_Dmax in shifts"),
    Quantity("max_acceleration_in_shifts", "m/s2", "Largest acceleration dv/dt within the inertia phases of shifts",
             "j_max in shifts"),
)
# The road-test figures (docs/vehicle-tests.md); None where a run does not reach them.
ROAD_TEST_FIGURES: Tuple[Quantity, ...] = (
    Quantity("time_0_100_kmh", "s", "First time the speed reaches 100 km/h in the run", "0-100 km/h"),
    Quantity("time_0_400_m", "s", "First time the distance reaches 400 m", "0-400 m"),
    Quantity("speed_at_400_m", "m/s", "Speed at 400 m", "v at 400 m"),
    Quantity("time_0_1000_m", "s", "First time the distance reaches 1000 m", "0-1000 m"),
    Quantity("speed_at_1000_m", "m/s", "Speed at 1000 m", "v at 1000 m"),
    Quantity("time_80_120_kmh", "s", "Kick-down: from the steady state at 80 km/h, the fuel stepped to the "
             "scenario's, the time to 120 km/h", "80-120 km/h"),
    Quantity("cruise_fuel_supply_80_kmh", "1", "Fuel supply that holds 80 km/h steady on the scenario's road",
             "cruise fuel at 80 km/h"),
    Quantity("max_start_grade_percent", "%", "Steepest grade 100 tan u the car moves off on from rest at the "
             "scenario's fuel supply", "start grade"),
)
METRICS: Tuple[Quantity, ...] = PAPER_METRICS + SHIFT_METRICS + ROAD_TEST_FIGURES
METRIC_KEYS: Tuple[str, ...] = tuple(q.name for q in METRICS)
PAPER_METRIC_KEYS: Tuple[str, ...] = tuple(q.name for q in PAPER_METRICS)
# Diagnostics reported beside the metrics (not compared by regressions).
DIAGNOSTICS: Tuple[Quantity, ...] = (
    Quantity("time_at_dynamic_factor_max", "s", "Time at which D_max occurs", "t(D_max)"),
    Quantity("final_speed", "m/s", "Vehicle speed at the end of the run", "v_end"),
    Quantity("locked_time_share", "1", "Share of the run's time with the lock-up clutch stuck", "locked"),
)
SHIFT_METRIC_KEYS: Tuple[str, ...] = tuple(q.name for q in SHIFT_METRICS)


def shown_metrics(shifted: bool) -> Tuple[Quantity, ...]:
    """The metrics a table of a run shows: the in-shift peaks only where the run shifted."""
    return METRICS if shifted else tuple(q for q in METRICS if q.name not in SHIFT_METRIC_KEYS)


QUANTITIES = {q.name: q for q in SERIES_COLUMNS + METRICS + DIAGNOSTICS}
