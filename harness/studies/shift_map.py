"""`hdtc shift-map`: the acceleration-optimal shift schedule of a data set and its chart.

The schedule comes from `hdtc_physics.shift_map` (crossings of adjacent gears' steady-state D
curves); it is written as an ``hdtc-shift-schedule`` file that ShiftControl.fmu and scenarios'
[transmission] schedule read, and drawn as the paper's Figs. 8–9 with every gear on one chart:
each gear's D_ss(v) at full fuel (and the other fuel supplies, thinner), their envelope, and
the upshift points.
"""
import dataclasses
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from hdtc_physics.assembly import make_powertrain
from hdtc_physics.data import format_shift_schedule, load_powertrain, load_shift_schedule
from hdtc_physics.parameters import ParameterError
from hdtc_physics.shift_control import ShiftSchedule
from hdtc_physics.shift_map import dynamic_factor_curve, gear_speed_limit, shift_map

from ..core.errors import ScenarioError
from ..core.files import atomic_write
from ..results.plots import KMH_PER_M_S, new_figure, save_figure

CURVE_POINTS = 120


def gear_parameters(ratios: Sequence[float], efficiencies: Optional[Sequence[float]], efficiency: float) -> dict:
    """The model parameters of a gearset given as ratios (gear 1 first) and efficiencies (one
    per ratio, as `hdtc.shift_map` checks; default: `efficiency` for all)."""
    efficiencies = list(efficiencies) if efficiencies else [efficiency] * len(ratios)
    values = {"gear_count": len(ratios), "planetary_ratio": ratios[0], "planetary_efficiency": efficiencies[0]}
    for k, (ratio, eta) in enumerate(zip(ratios[1:], efficiencies[1:]), start=2):
        values[f"gear_ratio_{k}"], values[f"gear_efficiency_{k}"] = ratio, eta
    return values


def shift_map_model(data_file: Path, ratios: Optional[Sequence[float]] = None,
                    efficiencies: Optional[Sequence[float]] = None):
    """The data set's powertrain, with the gearset given here (default: the data file's own)."""
    data = load_powertrain(data_file)
    if ratios:
        try:
            parameters = data.parameters.replaced(
                gear_parameters(ratios, efficiencies, data.parameters.planetary_efficiency), "--gear-ratios")
            data = dataclasses.replace(data, parameters=parameters)
        except ParameterError as error:
            raise ScenarioError(str(error)) from None
    model = make_powertrain(data)
    if model.transmission.count < 2:
        raise ScenarioError(f"{data_file}: has one gear; give the gears with --gear-ratios (gear 1 first)")
    return model


def write_shift_map(data_file: Path, out: Path, *, ratios=None, efficiencies=None,
                    fuel_supplies: Sequence[float] = (0.25, 0.5, 0.75, 1.0), downshift_fraction: float = 0.8,
                    plot: Optional[Path] = None) -> ShiftSchedule:
    """Compute, write (whole, and read back to be sure it loads) and plot the schedule."""
    model = shift_map_model(data_file, ratios, efficiencies)
    schedule = shift_map(model, sorted(set(fuel_supplies)), downshift_fraction)
    problems = schedule.problems()
    if problems:
        raise ScenarioError(f"the shift map of {data_file} is not a usable schedule: {problems[0]}")
    ratios_text = ", ".join(f"{side.driveline.planetary_ratio:g}" for side in model.transmission.gears)
    text = format_shift_schedule(schedule, f"hdtc shift-map of {data_file} with gear ratios {ratios_text}, "
                                           f"downshift at {downshift_fraction:g} x upshift")
    atomic_write(Path(out), text.encode(), check=load_shift_schedule)
    if plot is not None:
        shift_map_plot(model, schedule, Path(plot))
    return schedule


def shift_map_plot(model, schedule: ShiftSchedule, path: Path) -> Path:
    """Every gear's D_ss(v) (full fuel bold, the schedule's other fuel supplies thin), the envelope
    at full fuel, and the upshift speeds."""
    figure, axis = new_figure(size=(8.5, 5.2))
    count = model.transmission.count
    colours = [f"C{k}" for k in range(count)]
    top = max(gear_speed_limit(model, k) for k in range(1, count + 1))
    speeds = np.linspace(0.0, top, CURVE_POINTS)
    full = None
    for fuel in sorted(schedule.fuel_supply, reverse=True):
        curves = []
        for gear in range(1, count + 1):
            limit = gear_speed_limit(model, gear)
            within = speeds[speeds <= limit]
            curve = np.full(speeds.shape, np.nan)
            curve[: len(within)] = dynamic_factor_curve(model, gear, fuel, within)
            curves.append(curve)
            bold = fuel == max(schedule.fuel_supply)
            axis.plot(speeds * KMH_PER_M_S, curve, color=colours[gear - 1], linewidth=1.8 if bold else 0.7,
                      alpha=1.0 if bold else 0.5, label=f"gear {gear} (i = {model.transmission.side(gear).driveline.planetary_ratio:g})"
                      if bold else None)
        if full is None:
            full = (fuel, np.nanmax(np.vstack(curves), axis=0))
    fuel, envelope = full
    axis.plot(speeds * KMH_PER_M_S, envelope, color="black", linestyle="--", linewidth=1.0,
              label=f"envelope at fuel {fuel:g}")
    for pair in range(1, count):
        speed = schedule.upshift_speed(pair, fuel)
        axis.axvline(speed * KMH_PER_M_S, color=colours[pair - 1], linestyle=":", linewidth=1.0)
        axis.annotate(f"{pair}->{pair + 1}\n{speed * KMH_PER_M_S:.0f} km/h", (speed * KMH_PER_M_S, 0.0),
                      textcoords="offset points", xytext=(3, 8), fontsize=8)
    axis.set_xlabel("vehicle speed v [km/h]")
    axis.set_ylabel("steady-state dynamic factor D_ss [1]")
    axis.set_title("Dynamic factor of every gear (fuel supplies of the schedule) and the upshift speeds")
    axis.set_xlim(left=0.0)
    axis.set_ylim(bottom=-0.05)
    axis.grid(True, alpha=0.3)
    axis.legend(loc="upper right", fontsize=8)
    return save_figure(figure, path)
