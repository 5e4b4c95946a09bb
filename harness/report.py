"""Markdown reports and text tables (run reports, the paper comparison, regression tables)."""
from typing import Dict, List, Sequence

from hdtc_physics.metrics import METRIC_KEYS

from .results import METRIC_LABELS


def text_table(header: Sequence[str], rows: List[Sequence[str]]) -> str:
    """A plain aligned table for the terminal."""
    widths = [max(len(str(cell)) for cell in column) for column in zip(header, *rows)]
    lines = ["  ".join(str(cell).ljust(width) for cell, width in zip(header, widths)).rstrip()]
    lines.append("  ".join("-" * width for width in widths))
    for row in rows:
        lines.append("  ".join(str(cell).ljust(width) for cell, width in zip(row, widths)).rstrip())
    return "\n".join(lines)


def markdown_table(header: Sequence[str], rows: List[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(str(cell) for cell in row) + " |" for row in rows]
    return "\n".join(lines)


def format_value(value, digits: int = 5) -> str:
    if value is None:
        return "-"
    return f"{value:.{digits}g}"


def run_report(record, images: Dict[str, object]) -> str:
    scenario = record.scenario
    summary = record.summary()
    lines = [f"# {scenario.name} ({record.solver})", ""]
    if scenario.description:
        lines += [scenario.description, ""]
    if not record.complete:
        lines += ["**INCOMPLETE RUN**: the simulation stopped on an error; the results below cover the "
                  f"run up to t = {record.simulated_time:.6g} s.", "", f"Error: `{record.error}`", ""]
    settings = [
        f"- scenario file: `{scenario.path}`",
        f"- data: `{scenario.data.path}`; overrides: "
        + (", ".join(f"{k} = {v}" for k, v in scenario.parameters.items()) or "none"),
        f"- fuel supply {scenario.run.fuel_supply:g}, planetary ratio {summary['planetary_ratio']:g}, "
        f"{len(scenario.run.events)} event(s)",
    ]
    if record.solver == "cosimulation":
        settings.append(f"- coupling: {scenario.coupling.scheme}, communication step "
                        f"{scenario.coupling.communication_step:g} s, {record.communication_steps} steps")
    settings.append(f"- simulated {record.simulated_time:.2f} s in {record.wall_time:.2f} s wall time; "
                    f"steady state {'reached' if record.steady_state_reached else 'not reached'}")
    lines += settings + ["", "## Metrics", ""]
    expected = scenario.expected.metrics if scenario.expected else {}
    header = ["metric", "unit", "value"] + (["expected", "error"] if expected else []) + (
        ["paper"] if scenario.paper else [])
    rows = []
    for key in METRIC_KEYS:
        label, unit = METRIC_LABELS[key]
        value = record.metrics.get(key)
        row = [label, unit, format_value(value, 6)]
        if expected:
            target = expected.get(key)
            error = (value - target) / abs(target) if (target and value is not None) else None
            row += [format_value(target, 6), "-" if error is None else f"{error:+.2e}"]
        if scenario.paper:
            row.append(format_value(scenario.paper.get(key), 4))
        rows.append(row)
    lines += [markdown_table(header, rows), ""]
    if record.warnings:
        lines += ["## FMU warnings", ""] + [f"- {w}" for w in record.warnings[:20]] + [""]
    if images:
        lines += ["## Plots", ""] + [f"![{kind}]({path.name})" for kind, path in images.items()] + [""]
    return "\n".join(lines)
