"""The paper's Figs. 8–9 as the paper draws them: D(v) of every fuel supply on one chart per
planetary ratio, with the maxima of the model and the paper's Table 5 points overlaid."""
from pathlib import Path
from typing import Dict, List

import numpy as np

from ..results.plots import KMH_PER_M_S, new_figure, save_figure

SPEED_UNITS = {"m/s": 1.0, "km/h": KMH_PER_M_S}
COLOURS = {1.0: "tab:red", 0.75: "tab:blue", 0.5: "tab:green"}


def _by_ratio(results) -> Dict[float, list]:
    groups: Dict[float, list] = {}
    for scenario, cosim, reference in results:
        groups.setdefault(scenario.model_parameters.planetary_ratio, []).append((scenario, cosim, reference))
    return dict(sorted(groups.items()))


def figure_name(ratio: float) -> str:
    return f"paper_dynamic_factor_im{ratio:g}.png"


def write_paper_figures(results, out: Path, speed_unit: str = "m/s") -> List[Path]:
    """One PNG per planetary ratio in `out`; returns the files."""
    scale = SPEED_UNITS[speed_unit]
    written = []
    for ratio, cases in _by_ratio(results).items():
        figure, axis = new_figure(size=(8, 5.2))
        cases = sorted(cases, key=lambda case: -case[0].run.fuel_supply)
        for scenario, cosim, reference in cases:
            fuel = scenario.run.fuel_supply
            colour = COLOURS.get(fuel, None)
            axis.plot(np.asarray(cosim.data["vehicle_speed"]) * scale, cosim.data["dynamic_factor"], color=colour,
                      linewidth=1.6, label=f"{fuel:.0%} fuel: model (co-simulation)")
            d_max, v_d = cosim.metrics["dynamic_factor_max"], cosim.metrics["speed_at_dynamic_factor_max"]
            axis.plot([v_d * scale], [d_max], "o", color=colour, markersize=6)
            printed = scenario.paper
            if "dynamic_factor_max" in printed and "speed_at_dynamic_factor_max" in printed:
                axis.plot([printed["speed_at_dynamic_factor_max"] * scale], [printed["dynamic_factor_max"]], "X",
                          color=colour, markersize=9, markeredgecolor="black", markeredgewidth=0.6,
                          label=f"{fuel:.0%} fuel: paper's Table 5 (V_Dmax, D_max)")
            if "max_speed" in printed:
                axis.axvline(printed["max_speed"] * scale, color=colour, linestyle=":", linewidth=0.9)
        axis.plot([], [], "o", color="gray", label="model's maximum (D_max at V_Dmax)")
        axis.plot([], [], ":", color="gray", label="paper's v_max")
        axis.set_xlabel(f"vehicle speed v [{speed_unit}]")
        axis.set_ylabel("dynamic factor D = (F_o - R_v)/(m g) [1]")
        axis.set_title(f"Dynamic factor, planetary ratio i_m = {ratio:g} "
                       f"(the paper's Fig. {8 if ratio == 1.0 else 9} shows one of these curves)")
        axis.set_ylim(bottom=0.0)
        axis.set_xlim(left=0.0)
        axis.grid(True, alpha=0.3)
        axis.legend(loc="upper right", fontsize=8)
        written.append(save_figure(figure, Path(out) / figure_name(ratio)))
    return written
