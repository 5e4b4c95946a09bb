"""Plots of a sweep's table: each plotted metric against each swept parameter (one line per value of
the others) and, for a two-parameter grid, heat maps with the values written in their cells. Axes
carry the parameter's name, symbol and unit; ticks sit on the swept values; the base scenario's
values (the design point) are marked."""
import math
from pathlib import Path
from typing import List

from hdtc_physics.outputs import QUANTITIES
from hdtc_physics.parameters import PARAMETERS_BY_NAME

from ..core.files import StagedFiles
from ..scenarios.scenario import load_scenario
from .journal import typed

MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")


def design_point(sweep: "Sweep") -> dict:
    scenario = load_scenario(sweep.scenario_path, require_fmus=False)
    parameters = scenario.model_parameters
    return {name: scenario.run.fuel_supply if name == "fuel_supply" else getattr(parameters, name)
            for name in sweep.parameters}


def parameter_label(name: str) -> str:
    """'Converter active diameter D [m]' from the parameter table."""
    if name == "fuel_supply":
        return "fuel supply φ [1]"
    spec = PARAMETERS_BY_NAME[name]
    return f"{spec.description.split(' = ')[0].split(' (')[0]} [{spec.unit}]"


def metric_label(key: str) -> str:
    quantity = QUANTITIES[key]
    return f"{quantity.label} [{quantity.unit}]"


def _ticks(axis, values, which: str):
    values = sorted(set(values))
    if len(values) <= 12:
        getattr(axis, f"set_{which}ticks")(values)
        getattr(axis, f"set_{which}ticklabels")([f"{v:.4g}" for v in values])


def _half_cell(values, value) -> float:
    """Half the width of the heat-map cell of `value` (half the spacing to its neighbours)."""
    k = values.index(value)
    if len(values) == 1:
        return 0.5
    neighbours = values[max(k - 1, 0):k + 2]
    return (neighbours[-1] - neighbours[0]) / (len(neighbours) - 1) / 2


def heat_maps(sweep: "Sweep", rows, design, path: Path) -> Path:
    import numpy as np
    from matplotlib.patches import Rectangle

    from ..results.plots import new_figure, save_figure

    x_name, y_name = sweep.parameters
    xs, ys = sorted({r[x_name] for r in rows}), sorted({r[y_name] for r in rows})
    figure, axes = new_figure(1, len(sweep.plots), size=(5.2 * len(sweep.plots), 4.6), squeeze=False)
    for axis, key in zip(axes[0], sweep.plots):
        grid = np.full((len(ys), len(xs)), math.nan)
        for r in rows:
            grid[ys.index(r[y_name]), xs.index(r[x_name])] = r[key]
        image = axis.pcolormesh(xs, ys, grid, shading="nearest", cmap="viridis")
        figure.colorbar(image, ax=axis, label=metric_label(key))
        if len(xs) * len(ys) <= 64:
            middle = np.nanmean(grid)
            for j, y in enumerate(ys):
                for i, x in enumerate(xs):
                    if math.isfinite(grid[j, i]):
                        axis.text(x, y, f"{grid[j, i]:.3g}", ha="center", va="center", fontsize=7,
                                  color="white" if grid[j, i] < middle else "black")
        if design[x_name] in xs and design[y_name] in ys:  # a red frame around the design point's cell
            half_x, half_y = _half_cell(xs, design[x_name]), _half_cell(ys, design[y_name])
            axis.add_patch(Rectangle((design[x_name] - half_x, design[y_name] - half_y), 2 * half_x, 2 * half_y,
                                     fill=False, edgecolor="red", linewidth=2.0, label="design point"))
        else:
            axis.plot([design[x_name]], [design[y_name]], "r*", markersize=12, label="design point")
        axis.set_title(metric_label(key))
        axis.set_xlabel(parameter_label(x_name))
        axis.set_ylabel(parameter_label(y_name))
        _ticks(axis, xs, "x")
        _ticks(axis, ys, "y")
        axis.legend(loc="upper left", fontsize=7, framealpha=0.8)
    return save_figure(figure, path, dpi=100)


def line_plots(sweep: "Sweep", rows, design, x_name: str, path: Path) -> Path:
    from ..results.plots import new_figure, save_figure

    others = [n for n in sweep.parameters if n != x_name]
    figure, axes = new_figure(1, len(sweep.plots), size=(5.2 * len(sweep.plots), 4.4), squeeze=False)
    groups = {}
    for r in rows:
        groups.setdefault(tuple(r[n] for n in others), []).append(r)
    line = sweep.method == "grid"
    for axis, key in zip(axes[0], sweep.plots):
        for k, (group, members) in enumerate(sorted(groups.items())):
            members.sort(key=lambda r: r[x_name])
            tag = ", ".join(f"{n} = {v:.4g}" for n, v in zip(others, group)) or None
            # lines that coincide stay visible: markers of decreasing size, drawn largest first
            axis.plot([r[x_name] for r in members], [r[key] for r in members], linestyle="-" if line else "none",
                      marker=MARKERS[k % len(MARKERS)], markersize=max(9 - 1.2 * k, 3), linewidth=1.2,
                      alpha=0.85, label=tag)
        axis.axvline(design[x_name], color="red", linestyle=":", label="design point")
        axis.set_xlabel(parameter_label(x_name))
        axis.set_ylabel(metric_label(key))
        _ticks(axis, [r[x_name] for r in rows], "x")
        axis.grid(True, alpha=0.3)
    if len(groups) <= 8:
        axes[0][0].legend(fontsize=7, title=None if not others else "each line:", title_fontsize=7)
    return save_figure(figure, path, dpi=100)


def write_sweep_plots(sweep: "Sweep", rows: List[dict], out: Path, staged: StagedFiles) -> List[Path]:
    """Draw the sweep's plots to their `staged` places; the files in `out` they become."""
    rows = [typed(r) for r in rows if r["status"] == "ok"]
    if not rows:
        return []
    design = design_point(sweep)
    written = []
    if len(sweep.parameters) == 2 and sweep.method == "grid":
        written.append(out / f"{sweep.name}_map.png")
        heat_maps(sweep, rows, design, staged.stage(written[-1]))
    for x_name in sweep.parameters:
        written.append(out / f"{sweep.name}_{x_name}.png")
        line_plots(sweep, rows, design, x_name, staged.stage(written[-1]))
    return written
