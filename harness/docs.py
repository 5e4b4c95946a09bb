"""Generated parts of the documentation, kept in marked blocks so they cannot drift.

A block in a Markdown file looks like::

    <!-- BEGIN GENERATED: engine-variables -->
    ...
    <!-- END GENERATED: engine-variables -->

`hdtc docs` rewrites every block from its generator; the tests check that the committed blocks
equal what the generators give now.
"""
import re
from pathlib import Path
from typing import Callable, Dict

from hdtc_fmi.variables import ENGINE_VARIABLES, SHIFT_CONTROL_VARIABLES, VEHICLE_VARIABLES, start_values
from hdtc_physics.data import load_powertrain

from .core.errors import ArgumentError
from .core.files import atomic_write
from .core.project import DOCS, PAPER_DATA, ROOT
from .core.tables import markdown_table
_BLOCK = re.compile(r"(<!-- BEGIN GENERATED: (?P<name>[\w-]+) -->\n)(?P<body>.*?)(<!-- END GENERATED: (?P=name) -->)",
                    re.DOTALL)


def _format_start(value) -> str:
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, bool):
        return "true" if value else "false"
    return f"{value:.6g}"


def variable_table(variables) -> str:
    """name, causality, unit, start, description: the FMU's variables as registered."""
    parameters = load_powertrain(PAPER_DATA).parameters
    starts = start_values(variables, parameters, PAPER_DATA.parent)
    rows = []
    for variable in variables:
        unit = variable.unit or "-"
        if variable.display_unit:
            unit += f" (display {variable.display_unit})"
        depends = f"; depends directly on {', '.join(variable.depends_on)}" if variable.depends_on else ""
        rows.append([f"`{variable.name}`", variable.causality, unit,
                     _format_start(starts[variable.name]) if variable.name in starts else "-",
                     variable.description + depends])
    return markdown_table(["name", "causality", "unit", "start", "description"], rows)


def _paper_cases():
    """The paper's cases, run once for every block that shows them."""
    from .studies.paper import run_paper_cases

    if "cases" not in _CACHE:
        _CACHE["cases"] = run_paper_cases()
    return _CACHE["cases"]


_CACHE: Dict[str, object] = {}


def paper_table() -> str:
    from .studies.paper import comparison_markdown

    return comparison_markdown(_paper_cases())


def road_test_table() -> str:
    from .studies.paper import road_test_markdown

    return road_test_markdown(_paper_cases())


def parameter_ranges() -> str:
    """Every model parameter: where it is in a data file, its unit and its allowed values."""
    from hdtc_physics.parameters import PARAMETERS

    rows = [[f"`{spec.name}`", f"`[{spec.section}] {spec.key}`", spec.display_unit or spec.unit,
             spec.allowed(spec.file_scale), spec.description.replace("|", "\\|")] for spec in PARAMETERS]
    return markdown_table(["parameter", "data file key", "unit", "allowed", "meaning"], rows)


MATCHED = (("paper/fuel100_im1", "matched_reducer_im1"), ("paper/fuel100_im1.5", "matched_reducer"))


def matched_table() -> str:
    """The paper's reducer against eq. (56)'s, from the scenarios' expected values (the reference)."""
    from hdtc_physics.outputs import QUANTITIES

    from .core.project import SCENARIOS
    from .core.tables import format_value
    from .scenarios.scenario import load_scenario

    keys = ("dynamic_factor_max", "speed_at_dynamic_factor_max", "max_speed", "time_0_100_kmh", "time_0_400_m",
            "speed_at_400_m", "time_0_1000_m", "time_80_120_kmh", "cruise_fuel_supply_80_kmh",
            "max_start_grade_percent")
    header = ["scenario", "i_m", "i_r"] + [f"{QUANTITIES[k].label} [{QUANTITIES[k].unit}]" for k in keys]
    rows = []
    for pair in MATCHED:
        for name in pair:
            scenario = load_scenario(SCENARIOS / f"{name}.toml", require_fmus=False)
            parameters, expected = scenario.model_parameters, scenario.expected.metrics
            rows.append([f"`{name}`", f"{parameters.planetary_ratio:g}", f"{parameters.reducer_ratio:.4g}"]
                        + [format_value(expected.get(k), 4) for k in keys])
    return markdown_table(header, rows)


LOCKUP_GEARS = (("paper car, i_m = 1.0", 1.0), ("paper car, i_m = 1.5", 1.5), ("four-speed, 4th (0.75)", 0.75))


def lockup_table() -> str:
    """Top speed at full fuel, and the fuel supply, engine speed and engine power that hold 80 and
    120 km/h, with the converter open (the paper's car) and locked up, from the model alone."""
    from hdtc_physics.assembly import make_powertrain
    from hdtc_physics.equilibrium import pump_equilibrium_speed, steady_state
    from hdtc_physics.road_tests import KMH, cruise_fuel_supply, locked_top_speed
    from hdtc_physics.units import rad_s_to_rpm

    from .core.tables import format_value

    data = load_powertrain(PAPER_DATA)
    rows = []
    for label, ratio in LOCKUP_GEARS:
        parameters = data.parameters.replaced({"planetary_ratio": ratio}, "lock-up table")
        model = make_powertrain(type(data)(data.path, parameters, data.full_load, data.characteristic,
                                           data.test_conditions))
        side = model.engine_side
        for locked in (False, True):
            top = locked_top_speed(model, 1.0) if locked else steady_state(model, 1.0).vehicle_speed
            cells = [label, "locked" if locked else "open", format_value(top / KMH, 5)]
            for speed_kmh in (80.0, 120.0):
                speed = speed_kmh * KMH
                fuel = cruise_fuel_supply(model, speed, locked=locked)
                turbine_speed = model.vehicle_side.driveline.turbine_speed(speed)
                pump_speed = turbine_speed if locked else pump_equilibrium_speed(side, turbine_speed, fuel)
                engine_speed = side.reducer.engine_speed(pump_speed)
                power = side.engine.torque(engine_speed, fuel) * engine_speed
                cells += [format_value(fuel, 4), f"{rad_s_to_rpm(engine_speed):.0f}",
                          format_value(power / 1000.0, 4)]
            rows.append(cells)
    header = ["car", "converter", "top speed [km/h]", "fuel at 80 km/h [1]", "engine at 80 km/h [rpm]",
              "engine power at 80 km/h [kW]", "fuel at 120 km/h [1]", "engine at 120 km/h [rpm]",
              "engine power at 120 km/h [kW]"]
    return markdown_table(header, rows)


GENERATORS: Dict[str, Callable[[], str]] = {
    "engine-variables": lambda: variable_table(ENGINE_VARIABLES),
    "vehicle-variables": lambda: variable_table(VEHICLE_VARIABLES),
    "shift-control-variables": lambda: variable_table(SHIFT_CONTROL_VARIABLES),
    "paper-table": paper_table,
    "road-test-table": road_test_table,
    "matched-table": matched_table,
    "parameter-ranges": parameter_ranges,
    "lockup-table": lockup_table,
}


def generated_blocks(path: Path) -> Dict[str, str]:
    return {m.group("name"): m.group("body") for m in _BLOCK.finditer(path.read_text())}


def regenerate(path: Path, names=None, contents: Dict[str, str] = None) -> list:
    """Rewrite the generated blocks of one file (all, or those in `names`) from their generators,
    or from `contents` (name → text) where given; returns the names rewritten."""
    text = path.read_text()
    contents = contents or {}
    done = []

    def replace(match):
        name = match.group("name")
        if names is not None and name not in names:
            return match.group(0)
        if name in contents:
            body = contents[name]
        elif name in GENERATORS:
            body = GENERATORS[name]()
        else:  # a block only a slow study command writes (coupling-study)
            return match.group(0)
        done.append(name)
        return match.group(1) + body.rstrip("\n") + "\n" + match.group(4)

    new = _BLOCK.sub(replace, text)
    if new != text:
        atomic_write(path, new.encode())
    return done


def regenerate_all(names=None, out=print) -> None:
    """Rewrite the generated blocks of every page (all, or those in `names`, each one of GENERATORS')."""
    unknown = sorted(set(names or ()) - set(GENERATORS))
    if unknown:
        raise ArgumentError(f"--block {unknown[0]!r}: no such block; the blocks are {', '.join(GENERATORS)}")
    for path in sorted(DOCS.glob("*.md")) + [ROOT / "README.md"]:
        if path.is_file():
            for name in regenerate(path, names):
                out(f"{path.relative_to(ROOT)}: regenerated {name}")
