"""Road loads on the vehicle (paper eq. 7): rolling, aerodynamic and grade resistance [N], and the
grade a dynamic factor can hold."""
import math


def rolling_resistance_limit(coefficient: float, mass: float, gravity: float, grade_angle: float) -> float:
    """f m g cos u [N]: rolling resistance while moving, and the most it can hold at standstill."""
    return coefficient * mass * gravity * math.cos(grade_angle)


def aero_drag(drag_factor: float, speed: float) -> float:
    """R_v = K·A v|v| [N] (against the direction of travel)."""
    return drag_factor * speed * abs(speed)


def grade_resistance(mass: float, gravity: float, grade_angle: float) -> float:
    """R_u = m g sin u [N] (uphill positive)."""
    return mass * gravity * math.sin(grade_angle)


def largest_gradable_dynamic_factor(rolling_resistance_coefficient: float) -> float:
    """√(1 + f²): the most that sin u + f cos u reaches on any grade u, so the largest D a grade can take."""
    return math.hypot(1.0, rolling_resistance_coefficient)


def exact_grade_percent(dynamic_factor: float, rolling_resistance_coefficient: float) -> float:
    """100 tan u for the grade u that a dynamic factor D can hold: sin u + f cos u = D.

    sin u + f cos u = √(1 + f²) sin(u + atan f); NaN where |D| > √(1 + f²) (no such grade)."""
    f = rolling_resistance_coefficient
    ratio = dynamic_factor / largest_gradable_dynamic_factor(f)
    if abs(ratio) > 1.0:
        return math.nan
    return 100.0 * math.tan(math.asin(ratio) - math.atan(f))
