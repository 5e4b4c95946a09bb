"""PNG plots of a run: D(v) as in the paper's Figs. 8–9, speed and acceleration, engine and converter."""
import io
from pathlib import Path
from typing import Dict

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (the backend is chosen before pyplot loads)
import numpy as np  # noqa: E402

from hdtc_physics.units import rad_s_to_rpm  # noqa: E402


def save_figure(figure, path: Path, dpi: int = 110) -> Path:
    """Write a figure as PNG atomically (every plot of the project goes through here)."""
    from .results import atomic_write

    buffer = io.BytesIO()
    figure.tight_layout()
    figure.savefig(buffer, format="png", dpi=dpi)
    plt.close(figure)
    atomic_write(path, buffer.getvalue())
    return path


def _title(record) -> str:
    scenario = record.scenario
    state = "" if record.complete else " (INCOMPLETE)"
    return f"{scenario.name}: {record.solver}{state}"


def dynamic_factor_plot(record, path: Path) -> Path:
    series, metrics = record.series, record.metrics
    figure, axis = plt.subplots(figsize=(7, 4.5))
    axis.plot(series["vehicle_speed"], series["dynamic_factor"], color="tab:blue", label="D(v)")
    if "dynamic_factor_max" in metrics:
        d_max, v_d = metrics["dynamic_factor_max"], metrics["speed_at_dynamic_factor_max"]
        axis.plot([v_d], [d_max], "o", color="tab:red", label=f"D_max = {d_max:.4f} at {v_d:.2f} m/s")
        axis.axvline(v_d, color="tab:red", linewidth=0.6, linestyle=":")
    axis.set_xlabel("vehicle speed v [m/s]")
    axis.set_ylabel("dynamic factor D = (F_o - R_v)/(m g) [1]")
    axis.set_title(_title(record))
    axis.grid(True, alpha=0.3)
    axis.legend(loc="best")
    return save_figure(figure, path)


def speed_acceleration_plot(record, path: Path) -> Path:
    series = record.series
    figure, (top, bottom) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    top.plot(series["time"], series["vehicle_speed"], color="tab:blue")
    top.set_ylabel("speed v [m/s]")
    top.set_title(_title(record))
    bottom.plot(series["time"], series["acceleration"], color="tab:green")
    bottom.set_ylabel("acceleration dv/dt [m/s²]")
    bottom.set_xlabel("time [s]")
    for axis in (top, bottom):
        axis.grid(True, alpha=0.3)
    return save_figure(figure, path)


def engine_plot(record, path: Path) -> Path:
    series = record.series
    figure, (top, bottom) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    top.plot(series["time"], rad_s_to_rpm(np.asarray(series["engine_speed"])), color="tab:orange", label="engine")
    top.plot(series["time"], rad_s_to_rpm(np.asarray(series["pump_speed"])), color="tab:purple",
             linewidth=0.8, label="pump")
    top.set_ylabel("speed [rpm]")
    top.legend(loc="best")
    top.set_title(_title(record))
    bottom.plot(series["time"], series["speed_ratio"], color="tab:red", label="speed ratio i")
    bottom.plot(series["time"], series["converter_efficiency"], color="tab:gray", linewidth=0.8,
                label="converter efficiency")
    bottom.set_ylabel("[1]")
    bottom.set_xlabel("time [s]")
    bottom.legend(loc="best")
    for axis in (top, bottom):
        axis.grid(True, alpha=0.3)
    return save_figure(figure, path)


def write_plots(record, folder: Path) -> Dict[str, Path]:
    return {
        "dynamic_factor_plot": dynamic_factor_plot(record, folder / "dynamic_factor.png"),
        "speed_plot": speed_acceleration_plot(record, folder / "speed_acceleration.png"),
        "engine_plot": engine_plot(record, folder / "engine_converter.png"),
    }
