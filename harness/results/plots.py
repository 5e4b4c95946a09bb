"""Plots of a run: D(v) as in the paper's Figs. 8–9, speed and acceleration, engine and converter.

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


def write_plots(run, folder: Path) -> Dict[str, Path]:
    """The run's PNGs in `folder`, by kind."""
    written = {}
    figure, ax = new_figure()
    dynamic_factor_axes(run, ax)
    written["dynamic_factor_plot"] = save_figure(figure, folder / "dynamic_factor.png")
    figure, (top, bottom) = new_figure(2, 1, size=(7, 6), sharex=True)
    speed_axes(run, top).set_xlabel("")
    acceleration_axes(run, bottom)
    written["speed_plot"] = save_figure(figure, folder / "speed_acceleration.png")
    figure, (top, bottom) = new_figure(2, 1, size=(7, 6), sharex=True)
    engine_axes(run, top).set_xlabel("")
    converter_axes(run, bottom)
    written["engine_plot"] = save_figure(figure, folder / "engine_converter.png")
    return written
