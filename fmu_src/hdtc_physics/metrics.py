"""Performance metrics of a run from its time series (monolithic or co-simulated alike).

Metric keys (SI) are those of `metrics.json`:

* ``dynamic_factor_max`` D_max and ``speed_at_dynamic_factor_max`` V_Dmax: the maximum of
  D(t) = (F_o − R_v)/(m g) (eq. 57), refined between samples by the polynomial through the
  largest sample and its four neighbours; V_Dmax is v interpolated at the same instant;
* ``max_speed``: the largest speed of the run (the steady speed v_max of an acceleration run);
* ``max_acceleration`` j_max: the largest dv/dt, refined the same way;
* ``max_acceleration_paper``: the paper's derived form (D_max − f) g / δ_m;
* ``max_grade_percent_paper``: the paper's u_max = 100 (D_max − f);
* ``max_grade_percent_exact``: 100 tan u with sin u + f cos u = D_max.
"""
import math
from typing import Mapping, Tuple

import numpy as np

METRIC_KEYS = (
    "dynamic_factor_max",
    "speed_at_dynamic_factor_max",
    "max_speed",
    "max_acceleration",
    "max_acceleration_paper",
    "max_grade_percent_paper",
    "max_grade_percent_exact",
)


PEAK_POINTS = 5  # samples around the largest one that define the interpolating polynomial


def _window(index: int, length: int) -> slice:
    half = PEAK_POINTS // 2
    low = min(max(index - half, 0), max(length - PEAK_POINTS, 0))
    return slice(low, min(low + PEAK_POINTS, length))


def refine_peak(time: np.ndarray, values: np.ndarray) -> Tuple[float, float, int]:
    """(time, value) of the maximum of sampled `values`, refined between samples; and the index.

    The polynomial through the largest sample and its neighbours (five points, so the error
    falls as the sampling interval to the fifth power) is maximised between the two
    neighbouring samples. At the ends of the series the largest sample itself is returned.
    """
    index = int(np.argmax(values))
    if index == 0 or index == len(values) - 1:
        return float(time[index]), float(values[index]), index
    window = _window(index, len(values))
    origin, scale = float(time[index]), float(time[index + 1] - time[index - 1])
    x = (time[window] - origin) / scale
    polynomial = np.polynomial.Polynomial.fit(x, values[window], len(x) - 1, domain=[-1, 1], window=[-1, 1])
    low, high = (time[index - 1] - origin) / scale, (time[index + 1] - origin) / scale
    candidates = [0.0] + [r.real for r in polynomial.deriv().roots()
                          if abs(r.imag) < 1e-12 and low <= r.real <= high]
    best = max(candidates, key=polynomial)
    return float(origin + best * scale), float(polynomial(best)), index


def value_at(time: np.ndarray, values: np.ndarray, at: float, index: int) -> float:
    """`values` interpolated at time `at` by the polynomial through the samples around `index`."""
    if index == 0 or index == len(values) - 1:
        return float(values[index])
    window = _window(index, len(values))
    origin, scale = float(time[index]), float(time[index + 1] - time[index - 1])
    x = (time[window] - origin) / scale
    polynomial = np.polynomial.Polynomial.fit(x, values[window], len(x) - 1, domain=[-1, 1], window=[-1, 1])
    return float(polynomial((at - origin) / scale))


def exact_grade_percent(dynamic_factor: float, rolling_resistance_coefficient: float) -> float:
    """100 tan u for the grade u that a dynamic factor D can hold: sin u + f cos u = D.

    sin u + f cos u = √(1 + f²) sin(u + atan f); NaN where |D| > √(1 + f²) (no such grade)."""
    f = rolling_resistance_coefficient
    ratio = dynamic_factor / math.hypot(1.0, f)
    if abs(ratio) > 1.0:
        return math.nan
    return 100.0 * math.tan(math.asin(ratio) - math.atan(f))


def compute_metrics(
    series: Mapping[str, np.ndarray],
    *,
    rolling_resistance_coefficient: float,
    rotating_mass_coefficient: float,
    gravity: float,
) -> dict:
    """Metrics of a run from columns ``time``, ``vehicle_speed``, ``acceleration``, ``dynamic_factor``."""
    time = np.asarray(series["time"], dtype=float)
    speed = np.asarray(series["vehicle_speed"], dtype=float)
    acceleration = np.asarray(series["acceleration"], dtype=float)
    dynamic_factor = np.asarray(series["dynamic_factor"], dtype=float)
    if len(time) < 3:
        raise ValueError(f"a run needs at least three samples for its metrics, got {len(time)}")
    f = rolling_resistance_coefficient
    t_peak, d_max, index = refine_peak(time, dynamic_factor)
    _, v_max, _ = refine_peak(time, speed)
    _, j_max, _ = refine_peak(time, acceleration)
    return {
        "dynamic_factor_max": d_max,
        "speed_at_dynamic_factor_max": value_at(time, speed, t_peak, index),
        "max_speed": v_max,
        "max_acceleration": j_max,
        "max_acceleration_paper": (d_max - f) * gravity / rotating_mass_coefficient,
        "max_grade_percent_paper": 100.0 * (d_max - f),
        "max_grade_percent_exact": exact_grade_percent(d_max, f),
        "time_at_dynamic_factor_max": t_peak,
        "final_speed": float(speed[-1]),
    }
