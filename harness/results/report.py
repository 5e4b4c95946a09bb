"""The Markdown report of one run (report.md); paths in it are relative to the results folder."""
import os
from pathlib import Path
from typing import Dict

from hdtc_physics.outputs import shown_metrics

from ..core.tables import format_value, markdown_table


def _relative(path: Path, folder: Path) -> str:
    return Path(os.path.relpath(Path(path).resolve(), Path(folder).resolve())).as_posix()


def _inputs_line(run) -> str:
    parts = []
    for name, entries in run.scenario.input_schedule().items():
        if len(entries) == 1 and entries[0]["value"] == 0.0 and name != "fuel_supply":
            continue
        parts.append(f"{name} " + ", ".join(f"{e['value']:g} from {e['time']:g} s" for e in entries))
    return "; ".join(parts)


def gradeability_section(run, step_kmh: float = 10.0) -> list:
    """The gradeability curve as a table: every `step_kmh` up to the top speed (steady states)."""
    from hdtc_physics.road_tests import KMH

    curve = run.gradeability()
    if not curve:
        return []
    top = curve[-1].speed
    points = run.gradeability(step=step_kmh * KMH)
    rows = [[f"{p.speed / KMH:.0f}", f"{p.dynamic_factor:.4f}", f"{p.grade_percent:.2f}"] for p in points]
    return ["## Gradeability", "",
            f"The steepest grade held at each steady speed at fuel supply {run.scenario.run.fuel_supply:g} "
            "(pump in equilibrium: sin u + f cos u = D_ss(v)); top speed on a level road "
            f"{top:.2f} m/s ({top / KMH:.1f} km/h).", "",
            markdown_table(["steady speed [km/h]", "D_ss [1]", "grade 100 tan u [%]"], rows), ""]


def transmission_section(summary: dict, folder: Path) -> list:
    """The gearset, the shifts and D_max per gear of a multi-speed run (the schedule's path relative
    to the results `folder`, as the report's other paths)."""
    gearset = summary.get("transmission")
    if gearset is None:
        return []
    schedule = f"`{_relative(Path(gearset['schedule']), folder)}`" if gearset["schedule"] else "none (the gear is held)"
    lines = ["## Transmission", "",
             f"{gearset['gear_count']} gears, ratios {', '.join(f'{r:g}' for r in gearset['gear_ratios'])}; "
             f"shift schedule {schedule}.", ""]
    by_gear = gearset["dynamic_factor_max_by_gear"]
    lines += [markdown_table(["gear", "D_max in gear [1]"], [[k, format_value(v, 5)] for k, v in by_gear.items()]),
              "", f"Maximum of the envelope of the gears' steady-state D curves: "
              f"{format_value(gearset['steady_dynamic_factor_envelope_max'], 5)}.", ""]
    shifts = summary["shifts"]
    if shifts:
        rows = [[format_value(s["time"], 5), f"{s['from']} -> {s['to']}", format_value(s["vehicle_speed"] * 3.6, 5),
                 format_value(s["duration"], 4), format_value(s["clutch_heat"] / 1000.0, 4)] for s in shifts]
        lines += [markdown_table(["start [s]", "shift", "speed [km/h]", "duration [s]", "clutch heat [kJ]"], rows), ""]
    else:
        lines += ["No shift in this run.", ""]
    lockups = summary.get("lockups", [])
    if lockups or summary.get("locked_time_share"):
        rows = [[format_value(e["time"], 6), "stuck" if e["event"] == "lock" else "released"] for e in lockups]
        lines += [f"Lock-up clutch: stuck {100.0 * summary['locked_time_share']:.1f} % of the run.", ""]
        if rows:
            lines += [markdown_table(["time [s]", "lock-up clutch"], rows), ""]
    return lines


def run_report(run, images: Dict[str, str], folder: Path) -> str:
    """report.md of `run`, to be written in `folder`; `images` maps plot kinds to file names."""
    scenario = run.scenario
    summary = run.summary()
    lines = [f"# {scenario.name} ({run.solver})", ""]
    if scenario.description:
        lines += [scenario.description, ""]
    if not run.complete:
        lines += ["**INCOMPLETE RUN**: the simulation stopped on an error; the results below cover the "
                  f"run up to t = {run.simulated_time:.6g} s.", "", f"Error: `{run.error}`", ""]
    overrides = ", ".join(f"{k} = {v}" for k, v in scenario.parameters.items()) or "none"
    settings = [
        f"- scenario file: `{_relative(scenario.path, folder)}`",
        f"- data: `{_relative(scenario.data.path, folder)}`; overrides: {overrides}",
        f"- inputs (SI): {_inputs_line(run)}; planetary ratio {summary['planetary_ratio']:g}",
    ]
    if run.solver == "cosimulation":
        coupling = scenario.coupling
        steps = (f"adaptive steps (tolerance {coupling.tolerance:g}), {run.communication_steps} steps, "
                 f"{run.rejected_steps} retaken" if coupling.adaptive else
                 f"communication step {coupling.communication_step:g} s, {run.communication_steps} steps")
        settings.append(f"- coupling: {coupling.scheme}, {steps}")
    settings.append(f"- simulated {run.simulated_time:.2f} s in {run.wall_time:.2f} s wall time; "
                    f"steady state {'reached' if run.steady_state_reached else 'not reached'}")
    lines += settings + ["", "## Metrics", ""]
    expected = scenario.expected.metrics if scenario.expected else {}
    header = ["metric", "unit", "value"] + (["expected", "relative error (value − expected) / expected"]
                                            if expected else []) + (
        ["paper"] if scenario.paper else [])
    rows = []
    for quantity in shown_metrics(bool(run.shifts)):
        value = run.metrics.get(quantity.name)
        row = [quantity.label, quantity.unit, format_value(value, 6)]
        if expected:
            target = expected.get(quantity.name)
            error = (value - target) / abs(target) if (target and value is not None) else None
            row += [format_value(target, 6), "-" if error is None else f"{error:+.2e}"]
        if scenario.paper:
            row.append(format_value(scenario.paper.get(quantity.name), 4))
        rows.append(row)
    lines += [markdown_table(header, rows), ""]
    lines += transmission_section(summary, folder)
    lines += gradeability_section(run)
    lines += ["Series: `series.csv` (SI; units and descriptions in `series_columns.csv`), `series.parquet`; "
              "everything above as data in `metrics.json`.", ""]
    if run.warnings:
        lines += ["## Warnings", ""] + [f"- {w}" for w in run.warnings[:20]] + [""]
    if images:
        lines += ["## Plots", ""] + [f"![{kind}]({name})" for kind, name in images.items()] + [""]
    return "\n".join(lines)
