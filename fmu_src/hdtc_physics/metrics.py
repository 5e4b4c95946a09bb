"""Performance metrics of a run from its time series (monolithic or co-simulated alike).

Metric keys (SI) are those of `metrics.json`:

* ``dynamic_factor_max`` D_max and ``speed_at_dynamic_factor_max`` V_Dmax: the maximum of
  D(t) = (F_o − R_v)/(m g) (eq. 57) with a gear engaged, refined between samples by the polynomial
  through the largest sample and its four neighbours, or the exact limit at a segment's end (a
  shift's start or synchronisation); V_Dmax is v interpolated at the same instant;
* ``max_speed``: the largest speed of the run (the steady speed v_max of an acceleration run);
* ``max_acceleration`` j_max: the largest dv/dt with a gear engaged, refined the same way;
* ``max_acceleration_paper``: the paper's derived form (D_max − f) g / δ_m;
* ``max_grade_percent_paper``: the paper's u_max = 100 (D_max − f);
* ``max_grade_percent_exact``: 100 tan u with sin u + f cos u = D_max (None where no grade can
  take D_max: D_max > √(1 + f²));
* ``dynamic_factor_max_in_shifts``, ``speed_at_dynamic_factor_max_in_shifts`` and
  ``max_acceleration_in_shifts``: the same peaks within the shifts' inertia phases, where the
  turbine's stored energy surges through the shift clutch (None without shifts). They are kept
  apart because the car's traction capability, which D_max describes, is what it has in gear;
* the standing-start figures of `road_tests.standing_start` (``time_0_100_kmh``, ...), where the
  series has a distance column.
"""
import math
from typing import Mapping, Optional, Sequence, Tuple

import numpy as np

from .outputs import INPUT_COLUMNS
from .road import exact_grade_percent
from .road_tests import standing_start

PEAK_POINTS = 5  # samples around the largest one that define the interpolating polynomial
# s: the least half-width of the polynomial's window. Samples closer than a fifth of it (an adaptive
# run's short steps) are fitted by least squares over the window: a flat maximum's location would
# otherwise follow the samples' last digits.
PEAK_HALF_WIDTH = 0.1
STUCK_SLIP = 1e-9  # rad/s: a lock-up clutch with less slip than this is stuck (to round-off)
FIT_TOLERANCE = 1e-6  # the least-squares fit's largest miss of a sample, relative to the samples' size


def input_breaks(series: Mapping[str, np.ndarray]) -> Tuple[int, ...]:
    """Sample indices k at which the series is not smooth: an input or the gearset's state changed
    since sample k−1, the lock-up clutch stuck or slipped again, or its engagement's ramp starts
    or ends at sample k (a kink: the sample belongs to both stretches, the limit of each)."""
    changed = np.zeros(len(series["time"]), dtype=bool)
    for name in INPUT_COLUMNS + ("gear", "shift_in_progress"):  # a shift's start and end break it too
        if name in series and len(series[name]) > 1:
            changed[1:] |= np.diff(np.asarray(series[name], dtype=float)) != 0.0
    if "lockup_slip" in series and len(series["lockup_slip"]) > 2:
        stuck = np.abs(np.asarray(series["lockup_slip"], dtype=float)) < STUCK_SLIP
        changed[1:] |= stuck[1:] != stuck[:-1]
        with np.errstate(divide="ignore", invalid="ignore"):  # two samples at one instant: no rate
            rate = np.diff(np.asarray(series["lockup_engagement"], dtype=float)) / np.diff(
                np.asarray(series["time"], dtype=float))
        changed[1:-1] |= np.abs(np.diff(rate)) > 1e-6 * max(1.0, float(np.max(np.abs(rate))))
    return tuple(int(k) for k in np.nonzero(changed)[0])


class _Piece:
    """The smooth stretch of samples [start, end) between input changes that holds a sample."""

    def __init__(self, time: np.ndarray, index: int, breaks: Sequence[int]):
        self.start = max([0] + [b for b in breaks if b <= index])
        self.end = min([len(time)] + [b for b in breaks if b > index])
        self.time, self.index = time, index

    def polynomial(self, values: np.ndarray):
        """The polynomial of degree PEAK_POINTS − 1 through PEAK_POINTS samples of the piece around
        the index (fewer where the piece is shorter), or fitted by least squares to all the piece's
        samples within a half-width of the index where they are closer: PEAK_HALF_WIDTH, halved
        until the fit follows the samples to FIT_TOLERANCE (a shift's transient of milliseconds
        is not a flat maximum). In a scaled time x = (t − t_index)/scale. Returns (polynomial,
        origin, scale)."""
        count = min(PEAK_POINTS, self.end - self.start)
        first = min(max(self.index - PEAK_POINTS // 2, self.start), self.end - count)
        time = self.time
        origin = float(time[self.index])
        half_width = PEAK_HALF_WIDTH
        while True:
            low, high = first, first + count
            while low > self.start and origin - time[low - 1] <= half_width * (1.0 + 1e-9):
                low -= 1
            while high < self.end and time[high] - origin <= half_width * (1.0 + 1e-9):
                high += 1
            window = slice(low, high)
            scale = float(time[window][-1] - time[window][0])
            x = (time[window] - origin) / scale
            fit = np.polynomial.Polynomial.fit(x, values[window], count - 1, domain=[-1, 1], window=[-1, 1])
            if high - low == count or np.max(np.abs(fit(x) - values[window])) <= FIT_TOLERANCE * np.max(
                    np.abs(values[window])):
                return fit, origin, scale
            half_width /= 2.0


def refine_peak(time: np.ndarray, values: np.ndarray, breaks: Sequence[int] = (),
                break_times: Sequence[float] = (), within: Optional[np.ndarray] = None) -> Tuple[float, float, int]:
    """(time, value) of the maximum of sampled `values`, refined between samples; and the index.

    Within a smooth stretch (no input change), the polynomial through the largest sample and
    its neighbours (five points: the error falls as the sampling interval to the fifth power)
    is maximised between the neighbouring samples. A maximum at an end of a stretch that a
    change cuts off is the stretch's limit at the change: its polynomial extrapolated to the
    change's time, one of `break_times` (instants where the series changes, such as a shift's
    start or synchronisation, that need not be sample times) between the stretch's last sample
    and the next (its first sample and the previous), or else the first sample after it. At the
    ends of the series the largest sample itself is returned. `within` (a mask of samples, all by
    default) limits the search to those samples; the breaks must separate them from the others.
    """
    searched = values if within is None else np.where(within, values, -np.inf)
    # the largest sample, and each stretch's ends: a stretch's limit at its change can exceed it
    candidates = {int(np.argmax(searched))} | {k for b in breaks for k in (b - 1, b) if np.isfinite(searched[k])}
    return max((_refined(time, values, k, breaks, break_times) for k in sorted(candidates)), key=lambda p: p[1])


def _refined(time: np.ndarray, values: np.ndarray, index: int, breaks: Sequence[int],
             break_times: Sequence[float]) -> Tuple[float, float, int]:
    """`refine_peak` about the sample `index`."""
    piece = _Piece(time, index, breaks)
    if piece.end - piece.start < 3:
        return float(time[index]), float(values[index]), index
    polynomial, origin, scale = piece.polynomial(values)
    if index == piece.start or index == piece.end - 1:
        if index == piece.start:
            if index == 0:
                return float(time[index]), float(values[index]), index
            change = max((b for b in break_times if time[index - 1] < b <= time[index]), default=time[index])
        else:
            if piece.end == len(time):
                return float(time[index]), float(values[index]), index
            change = min((b for b in break_times if time[index] <= b <= time[piece.end]), default=time[piece.end])
        if change == time[index]:
            return float(time[index]), float(values[index]), index
        limit = float(polynomial((change - origin) / scale))  # the stretch's limit at the change
        if limit > values[index]:
            return float(change), limit, index
        return float(time[index]), float(values[index]), index
    low, high = (time[index - 1] - origin) / scale, (time[index + 1] - origin) / scale
    candidates = [0.0] + [r.real for r in polynomial.deriv().roots()
                          if abs(r.imag) < 1e-12 and low <= r.real <= high]
    best = max(candidates, key=polynomial)
    return float(origin + best * scale), float(polynomial(best)), index


def value_at(time: np.ndarray, values: np.ndarray, at: float, index: int, breaks: Sequence[int] = ()) -> float:
    """`values` interpolated at time `at` by the polynomial through the samples around `index`
    (the sample itself where `at` is a sample time)."""
    exact = np.nonzero(time == at)[0]
    if exact.size:
        return float(values[exact[0]])
    piece = _Piece(time, index, breaks)
    if piece.end - piece.start < 3:
        return float(values[index])
    polynomial, origin, scale = piece.polynomial(values)
    return float(polynomial((at - origin) / scale))


def compute_metrics(
    series: Mapping[str, np.ndarray],
    *,
    rolling_resistance_coefficient: float,
    rotating_mass_coefficient: float,
    gravity: float,
    break_times: Sequence[float] = (),
) -> dict:
    """Metrics of a run from columns ``time``, ``vehicle_speed``, ``acceleration``, ``dynamic_factor``
    (and the input and gearset columns, whose changes mark where the series is not smooth);
    `break_times`: the instants between samples where it is not smooth either (`segment_times`)."""
    time = np.asarray(series["time"], dtype=float)
    speed = np.asarray(series["vehicle_speed"], dtype=float)
    acceleration = np.asarray(series["acceleration"], dtype=float)
    dynamic_factor = np.asarray(series["dynamic_factor"], dtype=float)
    if len(time) < 3:
        raise ValueError(f"a run needs at least three samples for its metrics, got {len(time)}")
    f = rolling_resistance_coefficient
    breaks = input_breaks(series)
    in_shift = np.asarray(series.get("shift_in_progress", np.zeros_like(time)), dtype=float) != 0.0
    _, v_max, _ = refine_peak(time, speed, breaks, break_times)

    def peaks(within: np.ndarray) -> tuple:
        """(D_max, V_Dmax, t(D_max), j_max) over the samples `within`; Nones where there are none."""
        if not within.any():
            return None, None, None, None
        t_peak, d_max, index = refine_peak(time, dynamic_factor, breaks, break_times, within)
        _, j_max, _ = refine_peak(time, acceleration, breaks, break_times, within)
        return d_max, value_at(time, speed, t_peak, index, breaks), t_peak, j_max

    d_max, speed_at_d_max, t_peak, j_max = peaks(~in_shift)
    d_shifts, speed_at_d_shifts, _, j_shifts = peaks(in_shift)
    figures = {}
    if "distance" in series:
        figures = standing_start(time, speed, acceleration, np.asarray(series["distance"], dtype=float))
    grade = exact_grade_percent(d_max, f)
    return {
        **figures,
        "dynamic_factor_max": d_max,
        "speed_at_dynamic_factor_max": speed_at_d_max,
        "max_speed": v_max,
        "max_acceleration": j_max,
        "max_acceleration_paper": (d_max - f) * gravity / rotating_mass_coefficient,
        "max_grade_percent_paper": 100.0 * (d_max - f),
        "max_grade_percent_exact": None if math.isnan(grade) else grade,
        "dynamic_factor_max_in_shifts": d_shifts,
        "speed_at_dynamic_factor_max_in_shifts": speed_at_d_shifts,
        "max_acceleration_in_shifts": j_shifts,
        "time_at_dynamic_factor_max": t_peak,
        "final_speed": float(speed[-1]),
        "locked_time_share": locked_time_share(series),
    }


LOCKED_SLIP = 0.1  # rad/s (about 1 rpm): the lock-up clutch counts as stuck below this slip with capacity


def segment_times(shifts: Sequence[Mapping]) -> Tuple[float, ...]:
    """The instants the shifts of a run (`outputs.SHIFT_FIELDS` records) started and ended their
    inertia phase (synchronised): the series changes there, between samples or at one."""
    return tuple(sorted([shift["time"] for shift in shifts]
                        + [shift["time"] + shift["duration"] for shift in shifts if shift.get("duration")]))


def locked_time_share(series: Mapping[str, np.ndarray]) -> float:
    """The share of the run's time with the lock-up clutch stuck (capacity and slip below
    LOCKED_SLIP at both ends of a sample interval); 0 without the lock-up columns."""
    if "lockup_engagement" not in series:
        return 0.0
    time = np.asarray(series["time"], dtype=float)
    locked = (np.asarray(series["lockup_engagement"], dtype=float) > 0.0) & (
        np.abs(np.asarray(series["lockup_slip"], dtype=float)) < LOCKED_SLIP)
    if time[-1] <= time[0]:
        return float(locked[0])
    both = locked[1:] & locked[:-1]
    return float(np.sum(np.diff(time)[both]) / (time[-1] - time[0]))


def dynamic_factor_by_gear(series: Mapping[str, np.ndarray], shifts: Sequence[Mapping] = ()) -> dict:
    """{gear: the largest D while tied in that gear} of a run with a `gear` column (inertia phases
    left out), refined as `refine_peak` does, so a peak at a segment's end (`shifts`' starts and
    synchronisations) is the stretch's limit there."""
    gear = np.asarray(series.get("gear", ()), dtype=float)
    if gear.size == 0:
        return {}
    time = np.asarray(series["time"], dtype=float)
    tied = np.asarray(series.get("shift_in_progress", np.zeros_like(gear)), dtype=float) == 0.0
    dynamic_factor = np.asarray(series["dynamic_factor"], dtype=float)
    breaks, break_times = input_breaks(series), segment_times(shifts)
    return {int(k): refine_peak(time, dynamic_factor, breaks, break_times, tied & (gear == k))[1]
            for k in np.unique(gear[tied])}
