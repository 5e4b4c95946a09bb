"""Plots of a run: D(v) as in the paper's Figs. 8–9, speed and acceleration, engine and converter,
and with an automatic transmission the shifts and D(v) over every gear's steady-state curve.

Each `*_axes` function draws into the axes it is given (or into a new pyplot figure, for
notebooks: `Run.plot_dynamic_factor()`) and returns them. The PNG files are drawn on figures
made without pyplot (`new_figure`), so writing results never touches a GUI backend, and saved
through `save_figure`, the one writer every plot of the project goes through.
"""
import io
from pathlib import Path
from typing import Dict

import numpy as np
from matplotlib.figure import Figure

from hdtc_physics.units import rad_s_to_rpm

from ..core.files import atomic_write

KMH_PER_M_S = 3.6


def new_figure(rows: int = 1, columns: int = 1, size=(7, 4.5), **options):
    """(figure, axes) for a file, without pyplot."""
    figure = Figure(figsize=size)
    axes = figure.subplots(rows, columns, **options)
    return figure, axes


def save_figure(figure, path: Path, dpi: int = 110) -> Path:
    """Write a figure as PNG atomically."""
    buffer = io.BytesIO()
    figure.tight_layout()
    figure.savefig(buffer, format="png", dpi=dpi)
    return atomic_write(path, buffer.getvalue())


def _axes(ax):
    if ax is not None:
        return ax
    import matplotlib.pyplot as plt

    return plt.subplots(figsize=(7, 4.5))[1]


def _title(run) -> str:
    state = "" if run.complete else " (INCOMPLETE)"
    return f"{run.name}: {run.solver}{state}"


def dynamic_factor_axes(run, ax=None):
    ax = _axes(ax)
    data, metrics = run.data, run.metrics
    ax.plot(data["vehicle_speed"], data["dynamic_factor"], color="tab:blue", label="D(v)")
    if metrics.get("dynamic_factor_max") is not None:
        d_max, v_d = metrics["dynamic_factor_max"], metrics["speed_at_dynamic_factor_max"]
        ax.plot([v_d], [d_max], "o", color="tab:red", label=f"D_max = {d_max:.4f} at {v_d:.2f} m/s")
        ax.axvline(v_d, color="tab:red", linewidth=0.6, linestyle=":")
    ax.set_xlabel("vehicle speed v [m/s]")
    ax.set_ylabel("dynamic factor D = (F_o - R_v)/(m g) [1]")
    ax.set_title(_title(run))
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")
    return ax


def steady_dynamic_factor_axes(run, ax=None, curve=None):
    """D(v) of the run over the steady-state D_ss(v), pump in equilibrium at each speed."""
    ax = dynamic_factor_axes(run, ax)
    curve = run.gradeability() if curve is None else curve
    if curve:
        ax.plot([p.speed for p in curve], [p.dynamic_factor for p in curve], "--", color="tab:gray", linewidth=1.0,
                label="steady state D_ss(v)")
        ax.legend(loc="best", fontsize=8)
    return ax


def gradeability_axes(run, ax=None, curve=None):
    """The steepest grade held at each steady speed, and the start grade."""
    ax = _axes(ax)
    curve = run.gradeability() if curve is None else curve
    ax.plot([p.speed for p in curve], [p.grade_percent for p in curve], color="tab:brown", label="steady speed")
    start = run.metrics.get("max_start_grade_percent")
    if start is not None:
        ax.plot([0.0], [start], "o", color="tab:brown", label=f"moving off from rest: {start:.1f} %")
    ax.set_xlabel("vehicle speed v [m/s]")
    ax.set_ylabel("steepest grade held, 100 tan u [%]")
    ax.set_title("gradeability (sin u + f cos u = D_ss(v))")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    return ax


def _mark(ax, time, level, text, colour):
    if time is not None:
        ax.axhline(level, color=colour, linestyle=":", linewidth=0.8)
        ax.axvline(time, color=colour, linestyle=":", linewidth=0.8)
        ax.plot([time], [level], "o", color=colour, label=f"{text} at {time:.2f} s")


def road_test_speed_axes(run, ax=None):
    """Speed [km/h] against time, the 100 km/h mark."""
    ax = _axes(ax)
    ax.plot(run.data["time"], np.asarray(run.data["vehicle_speed"]) * KMH_PER_M_S, color="tab:blue")
    _mark(ax, run.metrics.get("time_0_100_kmh"), 100.0, "100 km/h", "tab:red")
    ax.set_ylabel("speed v [km/h]")
    ax.set_xlabel("time [s]")
    ax.set_title(_title(run))
    ax.grid(True, alpha=0.3)
    _legend(ax, "lower right")
    return ax


def distance_axes(run, ax=None):
    """Distance against time, the 400 m and 1000 m marks."""
    ax = _axes(ax)
    ax.plot(run.data["time"], run.data["distance"], color="tab:green")
    for metres, colour in ((400, "tab:orange"), (1000, "tab:purple")):
        _mark(ax, run.metrics.get(f"time_0_{metres}_m"), float(metres), f"{metres} m", colour)
    ax.set_ylabel("distance [m]")
    ax.set_xlabel("time [s]")
    ax.grid(True, alpha=0.3)
    _legend(ax, "upper left")
    return ax


def _legend(ax, loc: str):
    """The marks' legend, where there are marks (a run from a cruise reaches none of them)."""
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc=loc, fontsize=8)


def speed_axes(run, ax=None):
    ax = _axes(ax)
    ax.plot(run.data["time"], run.data["vehicle_speed"], color="tab:blue", label="speed")
    ax.set_ylabel("speed v [m/s]")
    ax.set_xlabel("time [s]")
    ax.set_title(_title(run))
    ax.grid(True, alpha=0.3)
    return ax


def acceleration_axes(run, ax=None):
    ax = _axes(ax)
    ax.plot(run.data["time"], run.data["acceleration"], color="tab:green")
    ax.set_ylabel("acceleration dv/dt [m/s²]")
    ax.set_xlabel("time [s]")
    ax.grid(True, alpha=0.3)
    return ax


def engine_axes(run, ax=None):
    ax = _axes(ax)
    data = run.data
    ax.plot(data["time"], rad_s_to_rpm(np.asarray(data["engine_speed"])), color="tab:orange", label="engine")
    ax.plot(data["time"], rad_s_to_rpm(np.asarray(data["pump_speed"])), color="tab:purple", linewidth=0.8,
            label="pump")
    ax.set_ylabel("speed [rpm]")
    ax.set_xlabel("time [s]")
    ax.set_title(_title(run))
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")
    return ax


def converter_axes(run, ax=None):
    ax = _axes(ax)
    data = run.data
    ax.plot(data["time"], data["speed_ratio"], color="tab:red", label="speed ratio i")
    ax.plot(data["time"], data["converter_efficiency"], color="tab:gray", linewidth=0.8,
            label="converter efficiency")
    ax.set_ylabel("speed ratio, efficiency [1]")
    ax.set_xlabel("time [s]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")
    return ax


def _shift_marks(run, ax):
    for shift in run.shifts:
        ax.axvspan(shift["time"], shift["time"] + shift["duration"], color="tab:gray", alpha=0.15, linewidth=0)


def shifts_axes(run, axes=None):
    """Speed, gear and engine speed against time (three axes), each shift's inertia phase shaded;
    with a lock-up clutch, its engagement over the gear (stick and release dotted)."""
    if axes is None:
        import matplotlib.pyplot as plt

        axes = plt.subplots(3, 1, figsize=(7, 7.5), sharex=True)[1]
    speed_ax, gear_ax, engine_ax = axes
    data = run.data
    time = np.asarray(data["time"])
    speed_ax.plot(time, np.asarray(data["vehicle_speed"]) * KMH_PER_M_S, color="tab:blue")
    speed_ax.set_ylabel("vehicle speed [km/h]")
    speed_ax.set_title(f"{_title(run)}: shifts (inertia phases shaded)")
    gear_ax.step(time, data["gear"], where="post", color="tab:green")
    gear_ax.set_ylabel("gear")
    gear_ax.set_yticks(range(1, int(max(data["gear"])) + 1))
    for shift in run.shifts:
        gear_ax.annotate(f"{shift['from']}->{shift['to']}", (shift["time"], shift["to"]), textcoords="offset points",
                         xytext=(3, 3), fontsize=8)
    engagement = np.asarray(data.get("lockup_engagement", np.zeros_like(time)))
    if engagement.any():  # the lock-up's capacity on a second scale of the gear axis
        lockup_ax = gear_ax.twinx()
        lockup_ax.fill_between(time, engagement, step="post", color="tab:red", alpha=0.15)
        lockup_ax.plot(time, engagement, color="tab:red", linewidth=0.8)
        lockup_ax.set_ylim(0.0, 1.05)
        lockup_ax.set_ylabel("lock-up engagement [1]", color="tab:red")
        for event in run.lockups:
            lockup_ax.axvline(event["time"], color="tab:red", linestyle=":", linewidth=0.8)
    engine_ax.plot(time, rad_s_to_rpm(np.asarray(data["engine_speed"])), color="tab:orange", label="engine")
    engine_ax.plot(time, rad_s_to_rpm(np.asarray(data["turbine_speed"])) * run.scenario.model_parameters.reducer_ratio,
                   color="tab:purple", linewidth=0.8, label="turbine x i_r (engine speed at a locked converter)")
    engine_ax.set_ylabel("speed [rpm]")
    engine_ax.set_xlabel("time [s]")
    engine_ax.legend(loc="best", fontsize=8)
    for ax in axes:
        _shift_marks(run, ax)
        ax.grid(True, alpha=0.3)
    return axes


def gears_dynamic_factor_axes(run, ax=None):
    """D(v) of the run over every gear's steady-state D_ss(v) at the run's fuel supply."""
    from hdtc_physics.shift_map import dynamic_factor_curve, gear_speed_limit

    ax = _axes(ax)
    data = run.data
    model = run.scenario.model
    fuel = run.scenario.run.fuel_supply
    top = max(np.max(data["vehicle_speed"]), 1.0) * 1.1
    for gear in range(1, model.transmission.count + 1):
        speeds = np.linspace(0.0, min(top, gear_speed_limit(model, gear)), 80)
        ratio = model.transmission.side(gear).driveline.planetary_ratio
        ax.plot(speeds, dynamic_factor_curve(model, gear, fuel, speeds), "--", color=f"C{gear - 1}", linewidth=1.0,
                label=f"gear {gear} (i = {ratio:g}): steady state D_ss")
    ax.plot(data["vehicle_speed"], data["dynamic_factor"], color="black", linewidth=1.4, label="D(v) of the run")
    for shift in run.shifts:
        ax.axvline(shift["vehicle_speed"], color="tab:gray", linewidth=0.6, linestyle=":")
    ax.set_xlabel("vehicle speed v [m/s]")
    ax.set_ylabel("dynamic factor D [1]")
    ax.set_title(f"{_title(run)}: D(v) over every gear's D_ss at fuel {fuel:g}")
    ax.set_ylim(bottom=min(0.0, float(np.min(data["dynamic_factor"]))))
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    return ax


def write_plots(run, folder: Path) -> Dict[str, Path]:
    """The run's PNGs in `folder`, by kind."""
    written = {}
    curve = run.gradeability()
    figure, (left, right) = new_figure(1, 2, size=(13, 4.8))
    steady_dynamic_factor_axes(run, left, curve)
    gradeability_axes(run, right, curve)
    written["dynamic_factor_plot"] = save_figure(figure, folder / "dynamic_factor.png")
    figure, (top, bottom) = new_figure(2, 1, size=(7, 6.5), sharex=True)
    road_test_speed_axes(run, top).set_xlabel("")
    distance_axes(run, bottom)
    written["road_test_plot"] = save_figure(figure, folder / "road_test.png")
    figure, (top, bottom) = new_figure(2, 1, size=(7, 6), sharex=True)
    speed_axes(run, top).set_xlabel("")
    acceleration_axes(run, bottom)
    written["speed_plot"] = save_figure(figure, folder / "speed_acceleration.png")
    figure, (top, bottom) = new_figure(2, 1, size=(7, 6), sharex=True)
    engine_axes(run, top).set_xlabel("")
    converter_axes(run, bottom)
    written["engine_plot"] = save_figure(figure, folder / "engine_converter.png")
    if run.scenario.model_parameters.gear_count > 1:
        figure, axes = new_figure(3, 1, size=(7, 7.5), sharex=True)
        shifts_axes(run, axes)
        written["shifts_plot"] = save_figure(figure, folder / "shifts.png")
        figure, axis = new_figure(size=(8, 5))
        gears_dynamic_factor_axes(run, axis)
        written["gears_dynamic_factor_plot"] = save_figure(figure, folder / "gears_dynamic_factor.png")
    return written
