"""Metrics from sampled series: peak refinement, stretches cut by input events, the grade formula."""
import math

import numpy as np
import pytest

from hdtc_physics.metrics import compute_metrics, dynamic_factor_by_gear, input_breaks, refine_peak, segment_times
from hdtc_physics.outputs import SHIFT_METRIC_KEYS
from hdtc_physics.road import exact_grade_percent


def test_peak_refinement_between_samples():
    """A smooth peak sampled every 0.5 s: refined to 1e-6 of its true place and height."""
    time = np.arange(0.0, 20.0, 0.5)
    values = 0.3 - 0.002 * (time - 7.3) ** 2 + 1e-5 * (time - 7.3) ** 3
    t_peak, peak, index = refine_peak(time, values)
    assert t_peak == pytest.approx(7.3, abs=1e-6)
    assert peak == pytest.approx(0.3, abs=1e-9)
    assert time[index] == 7.5


def test_peak_at_the_end_of_the_series_is_the_last_sample():
    time = np.linspace(0.0, 10.0, 11)
    assert refine_peak(time, time * 2.0)[:2] == (10.0, 20.0)


def test_peak_cut_off_by_an_event_is_the_left_limit():
    """D rises until a fuel cut at t = 6 s: the maximum is the rising stretch's limit at 6 s."""
    time = np.arange(0.0, 12.0, 0.5)
    fuel = np.where(time < 6.0, 1.0, 0.0)
    values = np.where(time < 6.0, 0.1 + 0.01 * time, 0.05 - 0.001 * time)
    breaks = input_breaks({"time": time, "fuel_supply": fuel})
    assert breaks == (12,)
    t_peak, peak, _ = refine_peak(time, values, breaks)
    assert (t_peak, peak) == pytest.approx((6.0, 0.16), abs=1e-12)


def test_peak_cut_off_between_samples_is_the_limit_at_the_synchronisation():
    """An upshift's inertia phase ends (the clutch synchronises) at 64.954 s, between the samples
    at 64.95 and 65.0: D rises at 0.01 /s until then and drops after. The maximum is the rising
    stretch's limit at 64.954 s (0.41230), not its extrapolation to the next sample (0.41270, 1e-3
    too high: the figure then moved with the sampling grid)."""
    time = np.round(np.arange(60.0, 70.0, 0.05), 10)
    sync = 64.954
    gear = np.where(time < sync, 1.0, 2.0)
    values = np.where(time < sync, 0.4123 + 0.01 * (time - sync), 0.22 - 0.001 * (time - sync))
    breaks = input_breaks({"time": time, "gear": gear})
    shifts = [{"time": 59.2, "from": 1, "to": 2, "vehicle_speed": 37.3, "duration": sync - 59.2, "clutch_heat": 1.0}]
    assert segment_times(shifts) == pytest.approx((59.2, sync), abs=1e-12)
    t_peak, peak, _ = refine_peak(time, values, breaks, segment_times(shifts))
    assert (t_peak, peak) == pytest.approx((sync, 0.4123), abs=1e-12)
    assert refine_peak(time, values, breaks)[:2] == pytest.approx((65.0, 0.4123 + 0.01 * 0.046), abs=1e-12)


def test_exact_grade_by_hand():
    """sin u + f cos u = D: for D = 0.2915, f = 0.02: u = asin(D/√(1+f²)) − atan f."""
    u = math.asin(0.2915 / math.sqrt(1 + 0.02**2)) - math.atan(0.02)
    assert exact_grade_percent(0.2915, 0.02) == pytest.approx(100 * math.tan(u), rel=1e-14)
    assert math.sin(u) + 0.02 * math.cos(u) == pytest.approx(0.2915, rel=1e-14)
    assert math.isnan(exact_grade_percent(1.5, 0.02)), "no grade holds D > √(1 + f²)"


def test_paper_forms_of_acceleration_and_grade():
    time = np.linspace(0.0, 10.0, 101)
    d = 0.25 - 0.001 * (time - 5.0) ** 2
    metrics = compute_metrics({"time": time, "vehicle_speed": time, "acceleration": d, "dynamic_factor": d},
                              rolling_resistance_coefficient=0.02, rotating_mass_coefficient=2.5, gravity=9.81)
    assert metrics["dynamic_factor_max"] == pytest.approx(0.25, abs=1e-12)
    assert metrics["speed_at_dynamic_factor_max"] == pytest.approx(5.0, abs=1e-9)
    assert metrics["max_acceleration_paper"] == pytest.approx((0.25 - 0.02) * 9.81 / 2.5, rel=1e-12)
    assert metrics["max_grade_percent_paper"] == pytest.approx(23.0, rel=1e-12)


def _upshift_series():
    """A 1-2 upshift from 10 s whose inertia phase ends (synchronised) at 10.337 s, between samples
    0.05 s apart: in gear 1 D rises to 0.30 at 10 s; in the phase it surges to 0.55 (at 10.2 s);
    in gear 2 it starts at 0.40 (its limit at the synchronisation) and falls at 0.5 /s."""
    time = np.round(np.arange(0.0, 20.0, 0.05), 10)
    sync = 10.337
    shifting = (time >= 10.0) & (time < sync)
    gear = np.where(time < sync, 1.0, 2.0)
    d = np.where(time < 10.0, 0.2 + 0.01 * time,
                 np.where(shifting, 0.55 - 2.0 * (time - 10.2) ** 2, 0.40 - 0.5 * (time - sync)))
    series = {"time": time, "vehicle_speed": 10.0 + time, "acceleration": 2.0 * d, "dynamic_factor": d,
              "gear": gear, "shift_in_progress": shifting.astype(float)}
    shifts = [{"time": 10.0, "from": 1, "to": 2, "vehicle_speed": 20.0, "duration": sync - 10.0, "clutch_heat": 1.0}]
    return series, shifts, sync


def test_headline_figures_are_in_gear_and_the_inertia_phase_peaks_apart():
    """D_max is the car's in gear: the limit of gear 2's stretch at the synchronisation (0.40 at
    10.337 s, extrapolated back from the samples after it), not the inertia phase's 0.55, which is
    reported as dynamic_factor_max_in_shifts (at 10.2 s, v = 20.2 m/s)."""
    series, shifts, sync = _upshift_series()
    metrics = compute_metrics(series, rolling_resistance_coefficient=0.02, rotating_mass_coefficient=1.5,
                              gravity=9.81, break_times=segment_times(shifts))
    assert metrics["dynamic_factor_max"] == pytest.approx(0.40, abs=1e-9)
    assert metrics["time_at_dynamic_factor_max"] == pytest.approx(sync, abs=1e-12)
    assert metrics["speed_at_dynamic_factor_max"] == pytest.approx(10.0 + sync, abs=1e-9)
    assert metrics["max_acceleration"] == pytest.approx(0.80, abs=1e-9)
    assert metrics["dynamic_factor_max_in_shifts"] == pytest.approx(0.55, abs=1e-9)
    assert metrics["speed_at_dynamic_factor_max_in_shifts"] == pytest.approx(20.2, abs=1e-9)
    assert metrics["max_acceleration_in_shifts"] == pytest.approx(1.10, abs=1e-9)
    assert dynamic_factor_by_gear(series, shifts) == pytest.approx({1: 0.30, 2: 0.40}, abs=1e-9)


def test_one_gear_has_no_shift_figures_and_no_nan():
    """Without shifts the in-shift figures are None; a D_max above √(1 + f²) gives no exact grade
    (None, never NaN)."""
    time = np.linspace(0.0, 10.0, 101)
    d = 1.2 - 0.01 * (time - 5.0) ** 2
    metrics = compute_metrics({"time": time, "vehicle_speed": time, "acceleration": d, "dynamic_factor": d},
                              rolling_resistance_coefficient=0.02, rotating_mass_coefficient=2.5, gravity=9.81)
    assert metrics["dynamic_factor_max"] == pytest.approx(1.2, abs=1e-12)
    assert metrics["max_grade_percent_exact"] is None
    assert all(metrics[key] is None for key in SHIFT_METRIC_KEYS)


def test_a_lockup_ramp_end_and_a_stick_break_the_series():
    """The lock-up's capacity ramps up to 1 at sample 5 (a kink) and the clutch sticks at sample 8:
    both are breaks, so D's peak at the ramp's end is that sample itself, not a polynomial across the
    kink (which would overshoot it)."""
    time = np.arange(0.0, 1.2, 0.1)
    engagement = np.minimum(time / 0.5, 1.0)
    slip = np.where(np.arange(time.size) < 8, 10.0 - 5.0 * time, 0.0)
    d = np.where(time <= 0.5, 0.1 + 0.4 * time, 0.3 - 0.2 * (time - 0.5))
    series = {"time": time, "vehicle_speed": time, "acceleration": d, "dynamic_factor": d,
              "lockup_engagement": engagement, "lockup_slip": slip}
    assert input_breaks(series) == (5, 8)
    t_peak, peak, _ = refine_peak(time, d, input_breaks(series))
    assert (t_peak, peak) == pytest.approx((0.5, 0.3), abs=1e-12)
