"""Small pure-Python numerical kernels shared by the FMUs and the fixed-step reference.

The FMUs must run with nothing but the standard library, so the root finder and the
Runge–Kutta step are written here on plain floats (cf. scipy's `rk_step`: a small pure kernel).
"""
import math
from typing import Callable, Optional, Tuple


class NoRootError(ValueError):
    """A bracketing search found no sign change."""


def brent_root(
    function: Callable[[float], float],
    lower: float,
    upper: float,
    *,
    absolute_tolerance: float = 1e-12,
    relative_tolerance: float = 4.0 * 2.220446049250313e-16,
    max_iterations: int = 200,
) -> float:
    """Root of `function` in [lower, upper] by Brent's method; the ends must bracket a root."""
    a, b = float(lower), float(upper)
    fa, fb = function(a), function(b)
    if fa == 0.0:
        return a
    if fb == 0.0:
        return b
    if fa * fb > 0.0:
        raise NoRootError(f"no sign change on [{a}, {b}]: f = {fa}, {fb}")
    c, fc = a, fa
    d = e = b - a
    for _ in range(max_iterations):
        if fb * fc > 0.0:
            c, fc = a, fa
            d = e = b - a
        if abs(fc) < abs(fb):
            a, b, c = b, c, b
            fa, fb, fc = fb, fc, fb
        tolerance = 2.0 * relative_tolerance * abs(b) + 0.5 * absolute_tolerance
        half_width = 0.5 * (c - b)
        if abs(half_width) <= tolerance or fb == 0.0:
            return b
        if abs(e) >= tolerance and abs(fa) > abs(fb):
            s = fb / fa
            if a == c:
                p, q = 2.0 * half_width * s, 1.0 - s
            else:
                q, r = fa / fc, fb / fc
                p = s * (2.0 * half_width * q * (q - r) - (b - a) * (r - 1.0))
                q = (q - 1.0) * (r - 1.0) * (s - 1.0)
            if p > 0.0:
                q = -q
            p = abs(p)
            if 2.0 * p < min(3.0 * half_width * q - abs(tolerance * q), abs(e * q)):
                e, d = d, p / q
            else:
                d = e = half_width
        else:
            d = e = half_width
        a, fa = b, fb
        b += d if abs(d) > tolerance else math.copysign(tolerance, half_width)
        fb = function(b)
    raise NoRootError(f"Brent's method did not converge on [{lower}, {upper}]")


def first_root_above(
    function: Callable[[float], float],
    start: float,
    stop: float,
    *,
    intervals: int = 400,
    absolute_tolerance: float = 1e-12,
) -> Optional[float]:
    """The first root of `function` on [start, stop], found by a scan then Brent; None if none.

    Used where the physically reached equilibrium is the first one met when the state grows
    from `start` (a stable crossing from positive to negative net torque or force).
    """
    previous_x, previous_f = start, function(start)
    if previous_f == 0.0:
        return start
    step = (stop - start) / intervals
    for k in range(1, intervals + 1):
        x = start + k * step
        f = function(x)
        if previous_f * f <= 0.0:
            return brent_root(function, previous_x, x, absolute_tolerance=absolute_tolerance)
        previous_x, previous_f = x, f
    return None


def rk4_step(
    rate: Callable[[float, float], float], time: float, state: float, step: float
) -> Tuple[float, float]:
    """One classical Runge–Kutta step of dy/dt = rate(t, y) for a scalar y.

    Returns (y at the end of the step, the RK4-weighted mean of y over the step); the mean
    integrates a quantity whose rate is y itself (distance from speed) to the same order.
    """
    half = 0.5 * step
    y1 = state
    k1 = rate(time, y1)
    y2 = state + half * k1
    k2 = rate(time + half, y2)
    y3 = state + half * k2
    k3 = rate(time + half, y3)
    y4 = state + step * k3
    k4 = rate(time + step, y4)
    end = state + step * (k1 + 2.0 * k2 + 2.0 * k3 + k4) / 6.0
    mean = (y1 + 2.0 * y2 + 2.0 * y3 + y4) / 6.0
    return end, mean


def substep_count(step: float, max_substep: float) -> int:
    """Number of equal sub-steps so that none is longer than `max_substep`."""
    return max(1, math.ceil(step / max_substep - 1e-9))


def rk4_vector_step(rate: Callable[[float, Tuple[float, ...]], Tuple[float, ...]], time: float,
                    state: Tuple[float, ...], step: float) -> Tuple[float, ...]:
    """One classical Runge–Kutta step of dy/dt = rate(t, y) for a tuple y (pure Python: the FMU
    path has no numpy)."""
    half = 0.5 * step
    k1 = rate(time, state)
    k2 = rate(time + half, tuple(a + half * b for a, b in zip(state, k1)))
    k3 = rate(time + half, tuple(a + half * b for a, b in zip(state, k2)))
    k4 = rate(time + step, tuple(a + step * b for a, b in zip(state, k3)))
    return tuple(a + step * (b1 + 2.0 * b2 + 2.0 * b3 + b4) / 6.0 for a, b1, b2, b3, b4 in zip(state, k1, k2, k3, k4))


def illinois_crossing(advanced: Callable[[float], Tuple[object, float]], length: float, value_start: float,
                      end: Tuple[object, float], tolerance: float, iterations: int) -> Tuple[float, object]:
    """Where a quantity that changes sign over a step of `length` passes zero: (length to the
    zero, what `advanced(length)` gave there). `advanced(l)` integrates afresh from the start over
    l and returns (state, quantity); `end` is its result over the whole length. Regula falsi with
    the Illinois modification (the end kept twice in a row has its value halved)."""
    result, value = end
    low, value_low, high, value_high = 0.0, value_start, length, value
    kept = 0  # which end the last trial replaced: -1 high, +1 low
    for _ in range(iterations):
        if abs(value) <= tolerance:
            break
        length = (low * value_high - high * value_low) / (value_high - value_low)
        result, value = advanced(length)
        if value * value_high > 0.0:
            high, value_high = length, value
            if kept == -1:
                value_low *= 0.5
            kept = -1
        else:
            low, value_low = length, value
            if kept == 1:
                value_high *= 0.5
            kept = 1
    return length, result



# Dormand–Prince 5(4) (the tableau of scipy's RK45): nodes, stage weights, fifth-order weights,
# and the error weights of the embedded fourth-order solution (the last on the FSAL stage).
DOPRI_NODES = (0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0)
DOPRI_STAGES = ((), (1 / 5,), (3 / 40, 9 / 40), (44 / 45, -56 / 15, 32 / 9),
                (19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729),
                (9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656))
DOPRI_WEIGHTS = (35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84)
DOPRI_ERROR = (-71 / 57600, 0.0, 71 / 16695, -71 / 1920, 17253 / 339200, -22 / 525, 1 / 40)
GROWTH_LIMITS = (0.2, 5.0)  # smallest and largest factor from one sub-step's length to the next's
MAX_CONTROLLED_SUBSTEPS = 100_000


def dopri5_step(rate: Callable[[float, Tuple[float, ...]], Tuple[float, ...]], time: float,
                state: Tuple[float, ...], step: float, first_rate: Tuple[float, ...]):
    """One Dormand–Prince 5(4) step from (time, state) with rate(time, state) = `first_rate`:
    (y at the end, the embedded error estimate, rate at the end: the next step's first rate)."""
    rates = [first_rate]
    for node, weights in zip(DOPRI_NODES[1:], DOPRI_STAGES[1:]):
        stage = tuple(y + step * sum(w * k[i] for w, k in zip(weights, rates)) for i, y in enumerate(state))
        rates.append(rate(time + node * step, stage))
    end = tuple(y + step * sum(w * k[i] for w, k in zip(DOPRI_WEIGHTS, rates)) for i, y in enumerate(state))
    rates.append(rate(time + step, end))
    error = tuple(step * sum(w * k[i] for w, k in zip(DOPRI_ERROR, rates)) for i in range(len(state)))
    return end, error, rates[-1]


def integrate_controlled(rate: Callable[[float, Tuple[float, ...]], Tuple[float, ...]], state: Tuple[float, ...],
                         step: float, tolerance: float, scales: Tuple[float, ...],
                         after: Optional[Callable] = None,
                         relative: Optional[Tuple[float, ...]] = None) -> Tuple[float, ...]:
    """y(step) of dy/dt = rate(t, y), y(0) = state, by Dormand–Prince 5(4) sub-steps under local
    error control (cf. scipy's RK45): each accepted sub-step has max_i |error_i| / (tolerance
    (relative_i |y_i| + scale_i)) <= 1 (`relative` 1 for every component by default). The whole step is tried first, so a smooth stretch costs seven rate
    evaluations; a longer step takes as many sub-steps as its accuracy, and the stability of the
    stiffest state (the pump, |∂f/∂ω_p| up to about 13 /s for the paper's car: 0.25 s), ask.
    `after(elapsed, length, start, end)` may amend each accepted sub-step's end (a car stopping)."""
    first = rate(0.0, state)
    relative = relative or (1.0,) * len(state)
    elapsed, length, smallest = 0.0, step, 1e-10 * step
    shrink, grow = GROWTH_LIMITS
    for _ in range(MAX_CONTROLLED_SUBSTEPS):
        length = min(length, step - elapsed)
        end, error, last = dopri5_step(rate, elapsed, state, length, first)
        ratio = max(abs(e) / (tolerance * (r * abs(y) + s)) for e, y, s, r in zip(error, end, scales, relative))
        if not math.isfinite(ratio):
            ratio = 1e10  # an unstable trial: retry far shorter
            if length <= smallest:
                raise ArithmeticError(f"the controlled integration met a non-finite state over {length:g} s")
        if ratio <= 1.0 or length <= smallest:
            if after is not None:
                amended = after(elapsed, length, state, end)
                if amended != end:
                    end, last = amended, rate(elapsed + length, amended)
            elapsed = step if step - elapsed - length <= smallest else elapsed + length
            state, first = end, last
            if elapsed >= step:
                return state
        length *= min(grow, max(shrink, 0.9 * ratio ** -0.2)) if ratio > 0.0 else grow
    raise ArithmeticError(f"the controlled integration took more than {MAX_CONTROLLED_SUBSTEPS} sub-steps "
                          f"over {step:g} s")
