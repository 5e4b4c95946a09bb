"""Exact unit conversions used at the edges (files, displays, scenarios).

Everything inside the model is SI: rad/s, N·m, m/s, kg, kg·m², rad.
"""
import math

TWO_PI = 2.0 * math.pi
RAD_S_PER_RPM = math.pi / 30.0
RAD_S_PER_REV_S = TWO_PI
M_S_PER_KMH = 1.0 / 3.6


def rpm_to_rad_s(speed_rpm: float) -> float:
    return speed_rpm * RAD_S_PER_RPM


def rad_s_to_rpm(speed: float) -> float:
    return speed / RAD_S_PER_RPM


def kmh_to_m_s(speed_kmh: float) -> float:
    return speed_kmh * M_S_PER_KMH


def m_s_to_kmh(speed: float) -> float:
    return speed / M_S_PER_KMH


def grade_percent_to_angle(grade_percent: float) -> float:
    """Road grade angle u [rad] from a grade in percent (100 tan u)."""
    return math.atan(grade_percent / 100.0)


def angle_to_grade_percent(angle: float) -> float:
    return 100.0 * math.tan(angle)
