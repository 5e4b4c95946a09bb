"""Plots of an optimisation (an `optimize.Optimization`): the objective over the trials, each design
variable against the objective, and the optimum's D(v) against the base scenario's."""
from pathlib import Path
from typing import List

import numpy as np

from ..results.plots import new_figure, save_figure
from .shift_variables import shift_pair
from .sweep_plots import metric_label, parameter_label


def objective_label(optimization) -> str:
    """The figure with its unit for a single-figure objective, else the weighted sum as written."""
    (figure, weight), = optimization.objective.items() if len(optimization.objective) == 1 else ((None, None),)
    if figure is not None and weight == 1.0:
        return metric_label(figure)
    return f"objective {optimization.objective_text}"


def _feasible(rows, flag):
    """The trials with an objective that meet the constraints (flag True) or break them (False)."""
    return [r for r in rows if r["status"] == "ok" and r["feasible"] is flag and np.isfinite(r["objective"])]


def history_plot(optimization, rows: List[dict], path: Path) -> Path:
    """Objective per trial (feasible, infeasible), and the best feasible so far."""
    figure, ax = new_figure()
    for flag, style, label in ((True, "o", "feasible"), (False, "x", "breaks a constraint")):
        chosen = _feasible(rows, flag)
        if chosen:
            ax.plot([r["point"] for r in chosen], [r["objective"] for r in chosen], style, label=label,
                    color="tab:blue" if flag else "tab:red", markersize=4)
    best, trace = np.inf, []
    ordered = sorted(rows, key=lambda r: r["point"])  # trial numbers may have gaps (an interrupted study)
    for row in ordered:
        if row["status"] == "ok" and row["feasible"] is True:
            best = min(best, row["objective"])
        trace.append(best)
    if np.isfinite(trace).any():
        ax.step([r["point"] for r in ordered], trace, where="post", color="tab:green", label="best feasible so far")
    failed = sum(r["status"] != "ok" for r in rows)
    ax.set_xlabel("trial")
    ax.set_ylabel(objective_label(optimization))
    ax.set_title(f"{optimization.name}: {len(rows)} trials ({failed} failed, not shown), {optimization.sampler}")
    ax.grid(True, alpha=0.3)
    _legend(ax)
    return save_figure(figure, path)


def _legend(ax) -> None:
    """A legend where the axes have labelled artists (a study of failed trials has none)."""
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="best", fontsize=8)


def variables_plot(optimization, rows: List[dict], best: dict, base: dict, path: Path) -> Path:
    """Each design variable against the objective; the base scenario's value and the optimum marked."""
    names = list(optimization.variables)
    figure, axes = new_figure(1, len(names), size=(4.5 * len(names), 4.0), squeeze=False)
    for ax, name in zip(axes[0], names):
        for flag, style, label in ((True, "o", "feasible"), (False, "x", "breaks a constraint")):
            chosen = _feasible(rows, flag)
            if chosen:
                ax.plot([r[name] for r in chosen], [r["objective"] for r in chosen], style, markersize=4, label=label,
                        color="tab:blue" if flag else "tab:red")
        if base.get(name) is not None:
            ax.axvline(base[name], color="tab:gray", linestyle="--", linewidth=1.0, label="base scenario")
        if best is not None:
            ax.plot([best[name]], [best["objective"]], "*", color="tab:green", markersize=12, label="optimum")
        ax.set_xlim(*optimization.variables[name])
        pair = shift_pair(name)
        ax.set_xlabel(parameter_label(name) if pair is None else f"upshift {pair}-{pair + 1} at full fuel [km/h]")
        ax.set_ylabel(objective_label(optimization))
        ax.grid(True, alpha=0.3)
    _legend(axes[0][0])
    return save_figure(figure, path)


def dynamic_factor_plot(optimization, base_run, best_run, path: Path) -> Path:
    """D(v) of the optimum's run over the base scenario's."""
    figure, ax = new_figure()
    for run, colour, label in ((base_run, "tab:gray", "base scenario"), (best_run, "tab:green", "optimum")):
        ax.plot(run.data["vehicle_speed"] * 3.6, run.data["dynamic_factor"], color=colour, label=label)
    ax.set_xlabel("vehicle speed v [km/h]")
    ax.set_ylabel("dynamic factor D = (F_o - R_v)/(m g) [1]")
    ax.set_title(f"{optimization.name}: D(v), optimum against the base")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")
    return save_figure(figure, path)
