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


GENERATORS: Dict[str, Callable[[], str]] = {
    "engine-variables": lambda: variable_table(ENGINE_VARIABLES),
    "vehicle-variables": lambda: variable_table(VEHICLE_VARIABLES),
    "shift-control-variables": lambda: variable_table(SHIFT_CONTROL_VARIABLES),
    "paper-table": paper_table,
    "road-test-table": road_test_table,
    "matched-table": matched_table,
    "parameter-ranges": parameter_ranges,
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
    for path in sorted(DOCS.glob("*.md")) + [ROOT / "README.md"]:
        if path.is_file():
            for name in regenerate(path, names):
                out(f"{path.relative_to(ROOT)}: regenerated {name}")
