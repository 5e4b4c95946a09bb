"""Loading and validating the TOML data files (the project's own schema, see docs/data-files.md).

Four kinds of file, each with `[meta] kind = ...` and `schema_version = 1`:

* ``hdtc-powertrain``: every scalar parameter (the `PARAMETERS` table), and the paths of the two
  curve files, relative to the powertrain file;
* ``hdtc-full-load``: the engine's full-load torque curve, polynomial or table;
* ``hdtc-converter``: the converter characteristic, in the paper's λ form or as SAE J643 test
  data (speed ratio, torque ratio, capacity factor K = n_P/√M_P);
* ``hdtc-shift-schedule``: the automatic transmission's shift lines (`shift_control`).

Every problem raises one `DataError` naming the file, the key, the value and what is allowed:
unknown or missing keys, wrong types, non-finite numbers, values out of range, tables whose
abscissa does not increase. Nothing is clamped; only the automatic transmission's keys have defaults
(left out: the one gear of the paper).
"""
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Sequence, Tuple, Union

from .converter import (
    CAPACITY_FACTOR_UNITS,
    ConverterCharacteristic,
    capacity_factor_from_pump_torque_coefficient,
    pump_torque_coefficient_from_capacity_factor,
)
from .curves import Polynomial, Table
from .engine import FullLoadCurve
from .lockup import default_lockup_capacity
from .parameters import DERIVED, MAX_GEARS, PARAMETERS, ParameterError, PowertrainParameters
from .shift_control import LockupSchedule, ShiftSchedule
from .tomlfile import StrictTable, file_cached, read_toml
from .units import RAD_S_PER_REV_S, RAD_S_PER_RPM

SCHEMA_VERSION = 1
ENGINE_SPEED_UNITS = {"rad/s": 1.0, "rev/s": RAD_S_PER_REV_S, "rpm": RAD_S_PER_RPM}
# λ conventions: M_p = λ ρ D⁵ n² with n in this unit; the factor converts to the rev/s reading.
LAMBDA_SPEED_UNITS = {"rev/s": 1.0, "rad/s": RAD_S_PER_REV_S**2, "rpm": 3600.0}
CHECK_POINTS = 1000  # grid for the curve checks (positivity, k·i ≤ 1)
MAX_ENGINE_TORQUE = 20000.0  # N·m: a large truck engine gives 3000


class DataError(ValueError):
    """A data file that cannot be used; the message names file, key, value and what is allowed."""


def _section(path: Path, name: str, table) -> StrictTable:
    return StrictTable(path, name, table, DataError)


def _read_toml(path: Union[str, Path], kind: str) -> Tuple[Path, dict]:
    path = Path(path)
    document = read_toml(path, DataError, "data file")
    meta = document.get("meta")
    if not isinstance(meta, dict):
        raise DataError(f"{path}: missing [meta] table with kind = {kind!r} and schema_version = {SCHEMA_VERSION}")
    section = _section(path, "meta", meta)
    found = section.text("kind")
    if found != kind:
        section.fail("kind", f"= {found!r}: this file must be of kind {kind!r}")
    version = section.get("schema_version", what=f"the integer {SCHEMA_VERSION}")
    if version != SCHEMA_VERSION or isinstance(version, bool):
        section.fail("schema_version", f"= {version!r}: must be {SCHEMA_VERSION}")
    if "source" in meta:
        section.text("source")
    section.finish()
    return path, document


def _top_sections(path: Path, document: dict, names: Sequence[str], optional: Sequence[str] = ()):
    unknown = sorted(set(document) - set(names) - {"meta"})
    if unknown:
        raise DataError(f"{path}: unknown table [{unknown[0]}]; allowed tables: meta, {', '.join(names)}")
    sections = {}
    for name in names:
        if name not in document and name in optional:
            sections[name] = _section(path, name, {})
        elif name not in document or not isinstance(document[name], dict):
            raise DataError(f"{path}: missing table [{name}]")
        else:
            sections[name] = _section(path, name, document[name])
    return sections


# -- engine full-load curve ---------------------------------------------------------------------
@file_cached
def load_full_load_curve(path: Union[str, Path]) -> FullLoadCurve:
    """Read an ``hdtc-full-load`` file; the curve is converted exactly to ω_e in rad/s."""
    path, document = _read_toml(path, "hdtc-full-load")
    section = _top_sections(path, document, ["full_load"])["full_load"]
    form = section.text("form", choices=("polynomial", "table"))
    unit = section.text("speed_unit", choices=tuple(ENGINE_SPEED_UNITS))
    section.text("torque_unit", choices=("N.m",))
    scale = ENGINE_SPEED_UNITS[unit]
    if form == "polynomial":
        curve = Polynomial(section.numbers("coefficients", "torque polynomial coefficients c0, c1, ... [N.m]"))
        curve = curve.scaled_argument(scale)
    else:
        rows = section.rows("points", (f"speed [{unit}]", "torque [N.m]"))
        if rows[0][0] < 0.0:
            section.fail("points[0]", f"= {list(rows[0])}: engine speed must be >= 0")
        curve = Table([r[0] for r in rows], [r[1] for r in rows]).scaled_argument(scale)
    section.finish()
    full_load = FullLoadCurve(curve, source=str(path))
    peak = max(full_load.torque(w) for w in range(0, 1000, 5))
    if peak <= 0.0:
        raise DataError(f"{path}: [full_load] gives no positive torque between 0 and 1000 rad/s")
    if peak > MAX_ENGINE_TORQUE:
        raise DataError(f"{path}: [full_load] gives {peak:.4g} N.m between 0 and 1000 rad/s: at most "
                        f"{MAX_ENGINE_TORQUE:g} N.m is plausible for a vehicle engine")
    return full_load


# -- converter characteristic -------------------------------------------------------------------
@dataclass(frozen=True)
class TestConditions:
    """The converter a J643 data set was measured on: its active diameter [m] and fluid density."""

    active_diameter: float
    fluid_density: float


def _converter_curve(section: StrictTable, value_name: str):
    """A λ or k curve: polynomial with its valid range, or a table of [speed ratio, value]."""
    form = section.text("form", choices=("polynomial", "table"))
    if form == "polynomial":
        curve = Polynomial(section.numbers("coefficients", f"{value_name} polynomial coefficients in i"))
        lower, upper = section.numbers("valid_speed_ratio", "[lowest, highest] speed ratio of the fit")
        valid = (lower, upper)
    else:
        rows = section.rows("points", ("speed ratio i", value_name))
        curve = Table([r[0] for r in rows], [r[1] for r in rows])
        valid = (rows[0][0], rows[-1][0])
    section.finish()
    return curve, valid


@file_cached
def load_converter_characteristic(path: Union[str, Path]):
    """Read an ``hdtc-converter`` file; returns (ConverterCharacteristic, TestConditions or None).

    J643 data are converted exactly, point by point, to λ = (speed units per rev/s)²/(K² ρ D⁵)
    with the diameter and density of the test; the model then scales the converter to its
    own D and ρ by the similarity law M ∝ ρ D⁵.
    """
    path, document = _read_toml(path, "hdtc-converter")
    section = _top_sections(path, document, ["converter"])["converter"]
    form = section.text("form", choices=("lambda", "j643"))
    conditions = None
    if form == "lambda":
        factor = LAMBDA_SPEED_UNITS[section.text("lambda_speed_unit", choices=tuple(LAMBDA_SPEED_UNITS))]
        lam, lam_range = _converter_curve(section.section("pump_torque_coefficient"), "lambda_p")
        k, k_range = _converter_curve(section.section("torque_ratio"), "torque ratio k")
        if factor != 1.0:
            lam = _scaled_values(lam, factor)
        valid = (max(lam_range[0], k_range[0]), min(lam_range[1], k_range[1]))
    else:
        unit = section.text("capacity_factor_unit", choices=CAPACITY_FACTOR_UNITS)
        diameter = section.number("test_diameter_m", what="the active diameter of the tested converter [m]",
                                  lower=0.0, lower_open=True)
        density = section.number("test_fluid_density_kg_per_m3", what="the fluid density of the test [kg/m3]",
                                 lower=0.0, lower_open=True)
        rows = section.rows("points", ("speed ratio", "torque ratio", f"capacity factor [{unit}]"))
        for k, row in enumerate(rows):
            if row[2] <= 0.0:
                section.fail(f"points[{k}]", f"= {list(row)}: capacity factor must be > 0 {unit}")
        ratios = [r[0] for r in rows]
        lam = Table(ratios, [pump_torque_coefficient_from_capacity_factor(r[2], unit, density, diameter)
                             for r in rows])
        k = Table(ratios, [r[1] for r in rows])
        valid = (ratios[0], ratios[-1])
        conditions = TestConditions(diameter, density)
    section.finish()
    characteristic = ConverterCharacteristic(lam, k, valid_speed_ratio=valid[1], source=str(path))
    _check_characteristic(path, characteristic, valid[0])
    return characteristic, conditions


def _scaled_values(curve, factor: float):
    if isinstance(curve, Polynomial):
        return Polynomial([c * factor for c in curve.coefficients])
    return Table(curve.x, [y * factor for y in curve.y])


def _check_characteristic(path: Path, characteristic: ConverterCharacteristic, lowest: float):
    upper = characteristic.valid_speed_ratio
    if lowest > 0.0:
        raise DataError(f"{path}: [converter] the data start at speed ratio {lowest:g}; they must cover 0 (stall)")
    if not 0.0 < upper <= 1.0:
        raise DataError(f"{path}: [converter] the data end at speed ratio {upper:g}; must be in (0, 1]")
    lam, k = characteristic.pump_torque_coefficient, characteristic.torque_ratio
    for n in range(CHECK_POINTS + 1):
        i = upper * n / CHECK_POINTS
        if lam.value(i) <= 0.0:
            raise DataError(f"{path}: [converter] lambda_p({i:.4g}) = {lam.value(i):.4g}: must be > 0 up to i = {upper:g}")
        if k.value(i) <= 0.0:
            raise DataError(f"{path}: [converter] k({i:.4g}) = {k.value(i):.4g}: must be > 0 up to i = {upper:g}")
        if k.value(i) * i > 1.0:
            raise DataError(
                f"{path}: [converter] efficiency k*i = {k.value(i) * i:.4g} at i = {i:.4g}: must be <= 1 "
                "(a converter cannot deliver more power than it takes)"
            )


# -- the powertrain parameter file ---------------------------------------------------------------
@dataclass(frozen=True)
class PowertrainData:
    """A complete data set: scalar parameters and the two curves (SI)."""

    path: Path
    parameters: PowertrainParameters
    full_load: FullLoadCurve
    characteristic: ConverterCharacteristic
    test_conditions: Optional[TestConditions]


@file_cached
def load_powertrain(path: Union[str, Path]) -> PowertrainData:
    """Read an ``hdtc-powertrain`` file and the curve files it names."""
    path, document = _read_toml(path, "hdtc-powertrain")
    section_names = list(dict.fromkeys(spec.section for spec in PARAMETERS))
    optional = [name for name in section_names
                if all(spec.default is not None for spec in PARAMETERS if spec.section == name)]
    sections = _top_sections(path, document, section_names, optional)
    values = {}
    for spec in PARAMETERS:
        section = sections[spec.section]
        if spec.default is not None and not section.has(spec.key):
            values[spec.name] = spec.default
            continue
        raw = section.get(spec.key, what=f"{spec.description}, {spec.allowed()}")
        try:
            if spec.unit == "path":
                value = str(path.parent / spec.check(raw, section.where(spec.key)))
            elif spec.is_text:
                value = spec.check(raw, section.where(spec.key))
            else:
                value = spec.check(raw, section.where(spec.key), scale=spec.file_scale)
        except ParameterError as error:
            raise DataError(str(error)) from None
        values[spec.name] = value
    for section in sections.values():
        section.finish()
    full_load = load_full_load_curve(values["full_load_curve_file"])
    if values["lockup_torque_capacity"] == DERIVED:
        values["lockup_torque_capacity"] = default_lockup_capacity(full_load, values["reducer_ratio"],
                                                                   values["reducer_efficiency"])
    parameters = PowertrainParameters(**values)
    characteristic, conditions = load_converter_characteristic(parameters.converter_file)
    return PowertrainData(path, parameters, full_load, characteristic, conditions)


# -- writing J643 test data ----------------------------------------------------------------------
def format_j643_file(
    characteristic: ConverterCharacteristic,
    speed_ratios: Sequence[float],
    *,
    unit: str,
    test_diameter: float,
    test_fluid_density: float,
    source: str,
) -> str:
    """An ``hdtc-converter`` file in J643 form (speed ratio, torque ratio, K) sampled from a
    characteristic at `speed_ratios` (which must lie within its data range)."""
    rows = []
    for i in speed_ratios:
        lam = characteristic.pump_torque_coefficient.value(i)
        k = characteristic.torque_ratio.value(i)
        capacity_factor = capacity_factor_from_pump_torque_coefficient(lam, unit, test_fluid_density, test_diameter)
        rows.append(f"  [{i!r}, {k!r}, {capacity_factor!r}],")
    return "\n".join([
        "# Converter characteristic as SAE J643-style test data: speed ratio i = n_T/n_P,",
        "# torque ratio TR = M_T/M_P, capacity factor K = n_P/sqrt(M_P).",
        "[meta]",
        'kind = "hdtc-converter"',
        f"schema_version = {SCHEMA_VERSION}",
        f"source = {json.dumps(source)}",
        "",
        "[converter]",
        'form = "j643"',
        f'capacity_factor_unit = "{unit}"',
        f"test_diameter_m = {test_diameter!r}",
        f"test_fluid_density_kg_per_m3 = {test_fluid_density!r}",
        "# [speed ratio, torque ratio, capacity factor]",
        "points = [",
        *rows,
        "]",
        "",
    ])


# -- the shift schedule ---------------------------------------------------------------------------
MAX_SHIFT_SPEED_KMH = 500.0


@file_cached
def load_shift_schedule(path: Union[str, Path]) -> ShiftSchedule:
    """Read an ``hdtc-shift-schedule`` file: per gear pair, upshift and downshift speeds [km/h]
    at the listed fuel supplies, the minimum time in gear and the kick-down fuel rise."""
    path, document = _read_toml(path, "hdtc-shift-schedule")
    sections = _top_sections(path, document, ["schedule", "lockup"], optional=["lockup"])
    section = sections["schedule"]
    gear_count = section.get("gear_count", what=f"the number of gears, 2 to {MAX_GEARS}")
    if isinstance(gear_count, bool) or not isinstance(gear_count, int) or not 2 <= gear_count <= MAX_GEARS:
        section.fail("gear_count", f"= {gear_count!r}: must be a whole number from 2 to {MAX_GEARS}")
    fuel = section.numbers("fuel_supply", "fuel supplies in [0, 1], increasing, at which the speeds are given")
    for k, value in enumerate(fuel):
        if not 0.0 <= value <= 1.0 or (k and value <= fuel[k - 1]):
            section.fail(f"fuel_supply[{k}]", f"= {value:g}: must be in [0, 1] and above the previous entry")
    lines = {}
    for key in ("upshift_kmh", "downshift_kmh"):
        rows = section.get(key, what=f"{gear_count - 1} rows (gear pairs 1-2, 2-3, ...) of {len(fuel)} speeds [km/h]")
        if not isinstance(rows, list) or len(rows) != gear_count - 1:
            section.fail(key, f"must hold {gear_count - 1} rows, one per gear pair (1-2 first), for gear_count = "
                              f"{gear_count}")
        checked = []
        for pair, row in enumerate(rows):
            if not isinstance(row, list) or len(row) != len(fuel):
                section.fail(f"{key}[{pair}]", f"= {row!r}: must hold {len(fuel)} speeds, one per fuel_supply entry")
            checked.append(tuple(
                section.check_number(f"{key}[{pair}][{p}]", v, lower=0.0, lower_open=True, upper=MAX_SHIFT_SPEED_KMH,
                                     unit="km/h") / 3.6 for p, v in enumerate(row)))
        lines[key] = tuple(checked)
    schedule = ShiftSchedule(
        fuel_supply=fuel, upshift=lines["upshift_kmh"], downshift=lines["downshift_kmh"],
        min_time_in_gear=section.number("min_time_in_gear_s", 1.0, lower=0.0, upper=60.0, unit="s"),
        kick_down_fuel_rise=section.number("kick_down_fuel_rise", 0.3, lower=0.0, lower_open=True, upper=1.0),
        kick_down=section.boolean("kick_down", True),
        source=str(path), lockup=_lockup_schedule(sections["lockup"], gear_count) if "lockup" in document else None)
    section.finish()
    problems = schedule.problems()
    if problems:
        raise DataError(f"{path}: [schedule] {problems[0]}")
    return schedule


def _lockup_schedule(section: StrictTable, gear_count: int) -> LockupSchedule:
    """The [lockup] table of a shift schedule: where the lock-up clutch closes and opens."""
    gears = _lockup_gears(section, gear_count)
    close_speed = section.number("close_speed_kmh", lower=0.0, upper=MAX_SHIFT_SPEED_KMH, unit="km/h")
    open_speed = section.number("open_speed_kmh", lower=0.0, upper=MAX_SHIFT_SPEED_KMH, unit="km/h")
    close_ratio = section.number("close_speed_ratio", lower=0.0, upper=1.0)
    open_ratio = section.number("open_speed_ratio", lower=0.0, upper=1.0)
    if not open_speed < close_speed:
        section.fail("open_speed_kmh", f"= {open_speed:g}: must be below close_speed_kmh = {close_speed:g} "
                                       "(hysteresis)")
    if not open_ratio < close_ratio:
        section.fail("open_speed_ratio", f"= {open_ratio:g}: must be below close_speed_ratio = {close_ratio:g} "
                                         "(hysteresis)")
    section.finish()
    return LockupSchedule(gears, close_speed / 3.6, open_speed / 3.6, close_ratio, open_ratio)


def _lockup_gears(section: StrictTable, gear_count: int) -> Tuple[int, ...]:
    """The gears the lock-up closes in: `gears = [...]` (any set) or `lowest_gear = k` (k and above)."""
    listed, lowest = section.has("gears"), section.has("lowest_gear")
    if listed == lowest:
        section.fail("gears", "give one of gears = [...] (the gears it closes in) and lowest_gear = k (k and above)")

    def whole(key, value):
        if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= gear_count:
            section.fail(key, f"= {value!r}: must be a whole number from 1 to {gear_count}")
        return value

    if lowest:
        return tuple(range(whole("lowest_gear", section.get("lowest_gear")), gear_count + 1))
    values = section.get("gears")
    if not isinstance(values, list) or not values:
        section.fail("gears", f"= {values!r}: must be a list of gears, each 1 to {gear_count}")
    gears = tuple(whole(f"gears[{k}]", g) for k, g in enumerate(values))
    if len(set(gears)) != len(gears):
        section.fail("gears", f"= {list(gears)}: names a gear twice")
    return tuple(sorted(gears))


def format_shift_schedule(schedule: ShiftSchedule, source: str) -> str:
    """The ``hdtc-shift-schedule`` TOML text of a schedule (`load_shift_schedule` reads it back)."""
    def rows(lines):
        return "[\n" + "".join(f"    [{', '.join(f'{v * 3.6:.6g}' for v in row)}],  # gears {k}-{k + 1}\n"
                               for k, row in enumerate(lines, start=1)) + "]"

    return (
        f'[meta]\nkind = "hdtc-shift-schedule"\nschema_version = {SCHEMA_VERSION}\nsource = {json.dumps(source)}\n\n'
        f"[schedule]\ngear_count = {schedule.gear_count}\n"
        f"fuel_supply = [{', '.join(f'{v:g}' for v in schedule.fuel_supply)}]\n"
        f"# vehicle speeds [km/h] at those fuel supplies, one row per gear pair\n"
        f"upshift_kmh = {rows(schedule.upshift)}\n"
        f"downshift_kmh = {rows(schedule.downshift)}\n"
        f"min_time_in_gear_s = {schedule.min_time_in_gear:g}\n"
        f"kick_down_fuel_rise = {schedule.kick_down_fuel_rise:g}\n"
        f"kick_down = {'true' if schedule.kick_down else 'false'}\n"
        + (_format_lockup(schedule.lockup) if schedule.lockup is not None else "")
    )


def _format_lockup(lockup: LockupSchedule) -> str:
    return (f"\n[lockup]\ngears = [{', '.join(str(g) for g in lockup.gears)}]\nclose_speed_kmh = {lockup.close_speed * 3.6:.6g}\n"
            f"open_speed_kmh = {lockup.open_speed * 3.6:.6g}\nclose_speed_ratio = {lockup.close_speed_ratio:g}\n"
            f"open_speed_ratio = {lockup.open_speed_ratio:g}\n")
