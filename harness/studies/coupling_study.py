"""The coupling study: metric error against communication step for each scheme (docs/coupling.md).

For one scenario, every scheme is run at several communication steps; each run's metrics are
compared with the monolithic reference, and its wall time recorded (a median over repeats, as
the machine is shared). Writes a Markdown table and a PNG of error against step and against
wall time, so a user can pick settings.
"""
import statistics
from pathlib import Path
from typing import List, Sequence

from hdtc_physics.outputs import METRIC_KEYS

from ..core.tables import markdown_table
from ..results.runs import cosimulate, solve
from ..scenarios.scenario import SCHEMES, load_scenario

DEFAULT_STEPS = (0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5)
STUDY_METRICS = ("dynamic_factor_max", "speed_at_dynamic_factor_max", "max_speed", "max_acceleration",
                 "time_80_120_kmh")
WITHOUT_PUMP_MODEL = "interface-jacobian, expansion only"  # the bond's torque expansion without the pump model


def study_variants(schemes: Sequence[str]):
    """(label, overrides) of every coupling studied: each scheme, and the interface-Jacobian scheme
    also without the Engine's pump model (the expansion alone), to show what the model buys."""
    variants = []
    for scheme in schemes:
        variants.append((scheme, dict(scheme=scheme)))
        if scheme == "interface-jacobian":
            variants.append((WITHOUT_PUMP_MODEL, dict(scheme=scheme, pump_model=False)))
    return variants


def relative_errors(metrics: dict, reference: dict) -> dict:
    """|metric − reference| / |reference| of every metric both runs have (the 80–120 km/h time is
    None where the car cannot do it)."""
    return {key: abs(metrics[key] - reference[key]) / abs(reference[key]) for key in METRIC_KEYS
            if metrics.get(key) is not None and reference.get(key)}


def coupling_study(scenario_path: Path, steps: Sequence[float] = DEFAULT_STEPS, schemes: Sequence[str] = SCHEMES,
                   repeats: int = 3, out=print) -> List[dict]:
    """One row per (coupling, step): errors of the metrics, median wall time, steps, passes."""
    # Every setting is loaded (and so checked, as `hdtc run --step` checks it) before any runs.
    variants = [(label, load_scenario(scenario_path, communication_step=step, **overrides))
                for label, overrides in study_variants(schemes) for step in steps]
    reference = solve(load_scenario(scenario_path)).metrics
    rows = []
    for label, variant in variants:
        step = variant.coupling.communication_step
        records = [cosimulate(variant) for _ in range(repeats)]
        record = records[0]
        errors = relative_errors(record.metrics, reference)
        row = {"scheme": label, "step": step, "wall_time": statistics.median(r.wall_time for r in records),
               "communication_steps": record.communication_steps, "complete": record.complete,
               "max_error": max(errors.get(key, 0.0) for key in STUDY_METRICS), **errors}
        rows.append(row)
        out(f"  {label:<36} h = {step:<6g} max error {row['max_error']:.2e}  wall {row['wall_time']:.2f} s")
    return rows


def study_markdown(rows: List[dict]) -> str:
    header = ["coupling", "step [s]", "D_max", "V_Dmax", "v_max", "j_max", "t 80–120 km/h",
              "wall time [s] (median)", "steps"]
    body = [[r["scheme"], f"{r['step']:g}", *(f"{r[k]:.1e}" if k in r else "-" for k in STUDY_METRICS),
             f"{r['wall_time']:.2f}", str(r["communication_steps"])] for r in rows]
    return markdown_table(header, body)


def study_plot(rows: List[dict], path: Path, title: str) -> Path:
    from ..results.plots import new_figure, save_figure

    figure, (left, right) = new_figure(1, 2, size=(11, 4.5))
    for scheme in dict.fromkeys(r["scheme"] for r in rows):
        mine = [r for r in rows if r["scheme"] == scheme]
        errors = [max(r["max_error"], 1e-12) for r in mine]
        left.loglog([r["step"] for r in mine], errors, "o-", label=scheme)
        right.loglog([r["wall_time"] for r in mine], errors, "o-", label=scheme)
    for axis in (left, right):
        axis.axhline(1e-3, color="gray", linestyle="--", linewidth=0.8)
        axis.grid(True, which="both", alpha=0.3)
        axis.set_ylabel("largest relative error of D_max, V_Dmax, v_max, j_max, t 80–120")
    left.set_xlabel("communication step [s]")
    right.set_xlabel("wall time per run [s] (median)")
    left.legend(loc="best")
    left.set_title(title)
    right.set_title("accuracy per cost (0.1 % target dashed)")
    return save_figure(figure, path, dpi=100)
