"""The locked-mode coupling study (docs/coupling.md): the lock-up clutch stuck, the engine's inertia
riding on the turbine, coupled with and without the Vehicle carrying it within its step.

For a scenario that runs locked, each variant (the interface-Jacobian scheme with its inertia term
dM_T/dα_T, the same without it, plain Gauss–Seidel and classic Jacobi) is run at several
communication steps, for the scenario's engine and for a heavier flywheel that puts the added-mass
ratio r = J1 c² η/(m δ) above 1; errors against the monolithic reference, or "diverged".
"""
import math
from pathlib import Path
from typing import List, Optional, Sequence

from hdtc_physics.lockup import added_mass_ratio

from ..core.tables import markdown_table
from ..cosim.master import run_cosimulation
from ..results.runs import solve
from ..scenarios.scenario import load_scenario

VARIANTS = (("interface-jacobian", True, "interface Jacobian with dM_T/dα_T (default)"),
            ("interface-jacobian", False, "interface Jacobian without dM_T/dα_T"),
            ("gauss-seidel", True, "Gauss–Seidel"),
            ("jacobi", True, "Jacobi"))
STEPS = (0.025, 0.05, 0.1, 0.2)
FLYWHEELS = (None, 5.0)  # kg·m²: the scenario's own, and a heavy flywheel (r > 1)
METRICS = ("dynamic_factor_max", "max_speed", "max_acceleration")
DIVERGED = 10.0  # a relative error this large, a failed step or a non-finite value: the coupling diverged


def locked_coupling_study(scenario_path: Path, steps: Sequence[float] = STEPS,
                          flywheels: Sequence[Optional[float]] = FLYWHEELS, out=print) -> List[dict]:
    """One row per (flywheel, variant, step): the added-mass ratio, whether the run held, the errors."""
    rows = []
    for flywheel in flywheels:
        overrides = {} if flywheel is None else {"flywheel_inertia": flywheel}
        base = load_scenario(scenario_path, **overrides)
        model = base.model
        ratio = added_mass_ratio(model.engine_side, model.vehicle_side)
        variants = [(variant, load_scenario(scenario_path, scheme=variant[0], communication_step=step, **overrides))
                    for variant in VARIANTS for step in steps]  # every setting checked before any runs
        reference = solve(base).metrics
        for (scheme, carry, label), scenario in variants:
            result = run_cosimulation(scenario, carry_inertia=carry)
            errors = {key: _error(result.metrics.get(key), reference[key]) for key in METRICS}
            worst = max(errors.values())
            row = {"flywheel_inertia": base.model_parameters.flywheel_inertia, "added_mass_ratio": ratio,
                   "variant": label, "step": scenario.coupling.communication_step,
                   "diverged": not result.complete or worst >= DIVERGED, "max_error": worst, **errors}
            rows.append(row)
            out(f"  J_z = {row['flywheel_inertia']:g} kg.m2 (r = {ratio:.2f}) {label:<44} h = {row['step']:<6g} "
                + ("diverged" if row["diverged"] else f"max error {worst:.2e}"))
    return rows


def _error(value, reference: float) -> float:
    if value is None or not math.isfinite(value):
        return math.inf
    return abs(value - reference) / abs(reference)


def locked_study_markdown(rows: List[dict]) -> str:
    header = ["flywheel J_z [kg·m²]", "r", "coupling", "step [s]", "D_max", "v_max", "j_max"]
    body = [[f"{r['flywheel_inertia']:g}", f"{r['added_mass_ratio']:.2f}", r["variant"], f"{r['step']:g}",
             *(("diverged",) * 3 if r["diverged"] else tuple(f"{r[k]:.1e}" for k in METRICS))] for r in rows]
    return markdown_table(header, body)
