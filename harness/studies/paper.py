"""The paper's Table 5 cases: co-simulated, by the monolithic reference, and as printed."""
from pathlib import Path
from typing import List

from hdtc_physics.outputs import ROAD_TEST_FIGURES

from ..core.project import SCENARIOS
from ..core.tables import format_value, markdown_table, text_table
from ..results.run import Run
from ..results.runs import cosimulate, solve
from ..scenarios.scenario import Scenario, load_scenario

PAPER_FOLDER = SCENARIOS / "paper"
# Table 5's row order, then the case the paper leaves out.
PAPER_CASES = ("fuel100_im1", "fuel50_im1", "fuel100_im1.5", "fuel75_im1.5", "fuel50_im1.5", "fuel75_im1")
TABLE5_COLUMNS = (
    ("dynamic_factor_max", "D_max [1]"),
    ("speed_at_dynamic_factor_max", "V_Dmax [m/s]"),
    ("max_speed", "v_max [m/s]"),
    ("max_acceleration", "j_max [m/s2]"),
    ("max_grade_percent_paper", "u_max [%]"),
)


def paper_scenarios(**overrides) -> List[Scenario]:
    return [load_scenario(PAPER_FOLDER / f"{case}.toml", **overrides) for case in PAPER_CASES]


class PaperResults(list):
    """[(scenario, co-simulation record, reference record)] for the six cases, and the seconds it
    took to load the FMUs' code before the first run (`master.load_fmu_code`: once per process,
    not in the runs' wall times, as the reference's import of scipy is not in its)."""

    fmu_load_time = 0.0


def run_paper_cases(progress: bool = False, out=None, **overrides) -> PaperResults:
    """The six cases co-simulated and by the reference; `overrides` set the co-simulation's
    coupling (the reference solves the case as its file has it)."""
    from ..cosim.master import load_fmu_code

    results = PaperResults()
    scenarios = paper_scenarios(**overrides)
    results.fmu_load_time = load_fmu_code(scenarios[0])
    for scenario in scenarios:
        if out:
            out(f"  {scenario.name}: co-simulating and solving the reference ...")
        results.append((scenario, cosimulate(scenario, progress=progress), solve(scenario, progress=progress)))
    return results


def coupling_label(coupling) -> str:
    if coupling.adaptive:
        return f"{coupling.scheme}, adaptive steps, tolerance {coupling.tolerance:g}"
    return f"{coupling.scheme}, communication step {coupling.communication_step:g} s"


def wall_time_line(results) -> str:
    """The six runs' wall times, co-simulation against reference, measured in this run (each
    case's own run; the kick-down runs of the road tests not counted)."""
    cosim = sum(c.wall_time for _, c, _ in results)
    reference = sum(r.wall_time for _, _, r in results)
    steps = sum(c.communication_steps or 0 for _, c, _ in results)
    loading = getattr(results, "fmu_load_time", 0.0)
    return (f"wall time of the six runs: co-simulation {cosim:.2f} s ({steps} communication steps), reference "
            f"{reference:.2f} s: ratio {cosim / reference:.2f} (kick-down runs not counted; the FMUs' code was "
            f"loaded once before, in {loading:.2f} s, as scipy was for the reference)")


def _deviation(value, reference) -> str:
    if value is None or reference in (None, 0):
        return "-"
    return f"{100.0 * (value - reference) / abs(reference):+.3f}%"


def comparison_rows(results) -> List[list]:
    rows = []
    for scenario, cosim, reference in results:
        for key, label in TABLE5_COLUMNS:
            paper = scenario.paper.get(key)
            rows.append([
                scenario.name if key == TABLE5_COLUMNS[0][0] else "", label,
                format_value(paper, 4), format_value(reference.metrics.get(key), 6),
                format_value(cosim.metrics.get(key), 6),
                _deviation(cosim.metrics.get(key), reference.metrics.get(key)),
                _deviation(reference.metrics.get(key), paper),
            ])
    return rows


HEADER = ["case", "metric", "paper", "reference", "co-sim", "co-sim vs ref", "ref vs paper"]


ROAD_TEST_COLUMNS = tuple((q.name, f"{q.label} [{q.unit}]") for q in ROAD_TEST_FIGURES)


def largest_cosim_deviation(results, columns=TABLE5_COLUMNS):
    """(relative deviation, metric, case) of the co-simulation from the reference, worst first."""
    worst = (0.0, "", "")
    for scenario, cosim, reference in results:
        for key, _ in columns:
            ref, co = reference.metrics.get(key), cosim.metrics.get(key)
            if ref and co is not None:
                worst = max(worst, (abs(co - ref) / abs(ref), key, scenario.name))
    return worst


def road_test_rows(results) -> List[list]:
    """One row per case: each road-test figure by the reference, and the co-simulation's deviation."""
    rows = []
    for scenario, cosim, reference in results:
        row = [scenario.name]
        for key, _ in ROAD_TEST_COLUMNS:
            ref, co = reference.metrics.get(key), cosim.metrics.get(key)
            deviation = "" if ref in (None, 0) or co is None else f" ({(co - ref) / abs(ref):+.0e})"
            row.append(format_value(ref, 5) + deviation)
        rows.append(row)
    return rows


ROAD_TEST_HEADER = ["case"] + [label for _, label in ROAD_TEST_COLUMNS]


def comparison_text(results) -> str:
    scenario = results[0][0]
    coupling = scenario.coupling
    deviation, key, case = largest_cosim_deviation(results)
    lines = [
        "Paper Table 5 | monolithic reference (scipy LSODA, rtol 1e-10) | co-simulated Engine + Vehicle FMUs "
        f"({coupling_label(coupling)})",
        "",
        text_table(HEADER, comparison_rows(results)),
        "",
        f"largest co-simulation deviation from the reference: {deviation:.2e} ({key}, {case}); target 1e-3",
        "deviations from the paper: see docs/paper-comparison.md",
        "",
        "Road-test figures (docs/vehicle-tests.md; the paper gives none): the reference's value, the co-simulation's "
        "relative deviation in brackets",
        "",
        text_table(ROAD_TEST_HEADER, road_test_rows(results)),
        "",
        "largest co-simulation deviation of the road-test figures: {:.2e} ({}, {})".format(
            *largest_cosim_deviation(results, ROAD_TEST_COLUMNS)),
        wall_time_line(results),
    ]
    return "\n".join(lines)


def comparison_markdown(results) -> str:
    return markdown_table(HEADER, comparison_rows(results))


def road_test_markdown(results) -> str:
    return markdown_table(ROAD_TEST_HEADER, road_test_rows(results))


def comparison_json(results) -> list:
    entries = []
    for scenario, cosim, reference in results:
        summary = cosim.summary()
        entries.append({
            "scenario": scenario.name,
            "fuel_supply": scenario.run.fuel_supply,
            "planetary_ratio": summary["planetary_ratio"],
            "cosim": cosim.summary(),
            "reference": reference.summary(),
            "paper": dict(scenario.paper),
        })
    return entries


def records(results) -> List[Run]:
    return [record for _, cosim, reference in results for record in (cosim, reference)]


def comparison_frame(results):
    """The comparison as a pandas DataFrame: one row per case and metric (SI), the paper's value,
    the reference's, the co-simulation's and their relative deviations."""
    import pandas

    from hdtc_physics.outputs import QUANTITIES

    rows = []
    for scenario, cosim, reference in results:
        for key, _ in TABLE5_COLUMNS:
            ref, co, printed = reference.metrics.get(key), cosim.metrics.get(key), scenario.paper.get(key)
            rows.append({
                "case": scenario.name, "fuel_supply": scenario.run.fuel_supply,
                "planetary_ratio": scenario.model_parameters.planetary_ratio, "metric": key,
                "unit": QUANTITIES[key].unit, "paper": printed, "reference": ref, "cosimulation": co,
                "cosim_vs_reference": (co - ref) / abs(ref) if ref else None,
                "reference_vs_paper": (ref - printed) / abs(printed) if printed else None,
            })
    return pandas.DataFrame(rows)
