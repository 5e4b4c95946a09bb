"""Exact unit conversions used at the edges (files, displays, scenarios).

Everything inside the model is SI: rad/s, N·m, m/s, kg, kg·m², rad.
"""
import math

TWO_PI = 2.0 * math.pi
RAD_S_PER_RPM = math.pi / 30.0
RAD_S_PER_REV_S = TWO_PI


def rpm_to_rad_s(speed_rpm: float) -> float:
    return speed_rpm * RAD_S_PER_RPM


def rad_s_to_rpm(speed: float) -> float:
    return speed / RAD_S_PER_RPM


def grade_percent_to_angle(grade_percent: float) -> float:
    """Road grade angle u [rad] from a grade in percent (100 tan u)."""
    return math.atan(grade_percent / 100.0)
