"""Plots of a sweep's table: metrics against one swept parameter (lines) or two (heat maps).

The base scenario's own values, the design point, are marked.
"""
import math
from pathlib import Path
from typing import List

from hdtc_physics.outputs import QUANTITIES

from ..scenarios.scenario import load_scenario
from .sweep import Sweep, typed

PLOTTED = ("dynamic_factor_max", "speed_at_dynamic_factor_max", "max_speed")


def design_point(sweep: Sweep) -> dict:
    scenario = load_scenario(sweep.scenario_path)
    parameters = scenario.model_parameters
    return {name: scenario.run.fuel_supply if name == "fuel_supply" else getattr(parameters, name)
            for name in sweep.parameters}


def write_sweep_plots(sweep: Sweep, rows: List[dict], out: Path) -> List[Path]:
    import numpy as np

    from ..results.plots import new_figure, save_figure

    rows = [typed(r) for r in rows if r["status"] == "ok"]
    if not rows:
        return []
    names = list(sweep.parameters)
    design = design_point(sweep)
    written = []
    if len(names) == 2 and sweep.method == "grid":
        x_name, y_name = names
        xs, ys = sorted({r[x_name] for r in rows}), sorted({r[y_name] for r in rows})
        figure, axes = new_figure(1, len(PLOTTED), size=(5 * len(PLOTTED), 4.2))
        for axis, key in zip(axes, PLOTTED):
            grid = np.full((len(ys), len(xs)), math.nan)
            for r in rows:
                grid[ys.index(r[y_name]), xs.index(r[x_name])] = r[key]
            image = axis.pcolormesh(xs, ys, grid, shading="nearest", cmap="viridis")
            figure.colorbar(image, ax=axis)
            axis.plot([design[x_name]], [design[y_name]], "r*", markersize=14, label="design point")
            label, unit = QUANTITIES[key].label, QUANTITIES[key].unit
            axis.set_title(f"{label} [{unit}]")
            axis.set_xlabel(x_name)
            axis.set_ylabel(y_name)
            axis.legend(loc="upper right", fontsize=8)
        written.append(save_figure(figure, out / f"{sweep.name}_map.png", dpi=100))
    for x_name in names:
        figure, axes = new_figure(1, len(PLOTTED), size=(5 * len(PLOTTED), 4))
        others = [n for n in names if n != x_name]
        for axis, key in zip(axes, PLOTTED):
            groups = {}
            for r in rows:
                groups.setdefault(tuple(r[n] for n in others), []).append((r[x_name], r[key]))
            line = sweep.method == "grid"
            for group, values in sorted(groups.items()):
                values.sort()
                tag = ", ".join(f"{n} = {v:.4g}" for n, v in zip(others, group))
                axis.plot(*zip(*values), "o-" if line else "o", markersize=4, label=tag or None)
            axis.axvline(design[x_name], color="red", linestyle=":", label="design point")
            label, unit = QUANTITIES[key].label, QUANTITIES[key].unit
            axis.set_xlabel(x_name)
            axis.set_ylabel(f"{label} [{unit}]")
            axis.grid(True, alpha=0.3)
        if len(groups) <= 8:
            axes[0].legend(fontsize=7)
        written.append(save_figure(figure, out / f"{sweep.name}_{x_name}.png", dpi=100))
    return written
