"""Road loads on the vehicle (paper eq. 7): rolling, aerodynamic and grade resistance [N]."""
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
