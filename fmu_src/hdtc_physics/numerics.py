"""Small pure-Python numerical kernels shared by the FMUs and the fixed-step reference.

The FMUs must run with nothing but the standard library, so the root finder and the
Runge–Kutta step are written here on plain floats (cf. scipy's `rk_step`: a small pure kernel).
"""
import math
from operator import mul
from typing import Callable, NamedTuple, Optional, Sequence, Tuple, Union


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


def hermite(s: float, y0: float, y1: float, d0: float, d1: float) -> float:
    """The cubic Hermite on s ∈ [0, 1] with ends y0, y1 and end slopes d0, d1 (per unit s)."""
    s2, s3 = s * s, s * s * s
    return (2 * s3 - 3 * s2 + 1) * y0 + (s3 - 2 * s2 + s) * d0 + (-2 * s3 + 3 * s2) * y1 + (s3 - s2) * d1


class InputPolynomial(NamedTuple):
    """An input over a step as its value and first three time derivatives at the step's start
    (FMI's input derivatives of order 1 to 3): x(t) = x0 + x1 t + x2 t²/2 + x3 t³/6."""

    value: float
    first: float
    second: float = 0.0
    third: float = 0.0

    def at(self, elapsed: float) -> float:
        return self.value + elapsed * (self.first + elapsed * (0.5 * self.second + elapsed * self.third / 6.0))

    def derivative(self, elapsed: float) -> float:
        """dx/dt at `elapsed` into the step."""
        return self.first + elapsed * (self.second + 0.5 * elapsed * self.third)

    def mean_rate(self, step: float) -> float:
        """(x(step) − x0)/step: the ramp with the same end value."""
        return (self.at(step) - self.value) / step

    @classmethod
    def from_ends(cls, value: float, rate: float, end_value: float, end_rate: float, step: float,
                  elapsed: float = 0.0) -> "InputPolynomial":
        """The cubic Hermite with these values and rates at the ends of a step of `step` seconds (as
        `hermite`), as its value and derivatives `elapsed` seconds into the step."""
        start_slope, end_slope = rate * step, end_rate * step  # the cubic in s = t/step is
        second = 3.0 * (end_value - value) - 2.0 * start_slope - end_slope  # x0 + m0 s + c2 s² + c3 s³
        third = 2.0 * (value - end_value) + start_slope + end_slope
        s = elapsed / step
        return cls(value + s * (start_slope + s * (second + s * third)),
                   (start_slope + s * (2.0 * second + 3.0 * s * third)) / step,
                   (2.0 * second + 6.0 * s * third) / (step * step), 6.0 * third / (step * step * step))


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



# RODAS4 (Hairer and Wanner, Solving ODEs II, section IV.7, their code RODAS): an L-stable,
# stiffly accurate Rosenbrock method of order 4 with an embedded order-3 solution, in the form of
# Sandu et al. (1997): with W = I/(γ h) − ∂f/∂y at the step's start, stage i solves
#   W k_i = f(t + α_i h, y + Σ_j a_ij k_j) + Σ_j c_ij k_j / h + γ_i h ∂f/∂t,
# and y(h) = y + Σ_j a_6j k_j + k_6 (stiffly accurate: the last stage's point plus k_6), with k_6
# the local error estimate (order 3 against 4).
RODAS_GAMMA = 0.25
RODAS_NODES = (0.0, 0.386, 0.21, 0.63, 1.0, 1.0)
RODAS_RATE_GAMMAS = (0.25, -0.1043, 0.1035, -0.0362, 0.0, 0.0)
RODAS_POINT = (  # a_ij: each stage's point from the earlier stages
    (), (1.544,), (0.9466785280815826, 0.2557011698983284),
    (3.314825187068521, 2.896124015972201, 0.9986419139977817),
    (1.221224509226641, 6.019134481288629, 12.53708332932087, -0.687886036105895),
    (1.221224509226641, 6.019134481288629, 12.53708332932087, -0.687886036105895, 1.0))
RODAS_COUPLING = (  # c_ij
    (), (-5.6688,), (-2.430093356833875, -0.2063599157091915),
    (-0.1073529058151375, -9.594562251023355, -20.47028614809616),
    (7.496443313967647, -10.24680431464352, -33.99990352819905, 11.7089089320616),
    (8.083246795921522, -7.981132988064893, -31.52159432874371, 16.31930543123136, -6.058818238834054))
GROWTH_LIMITS = (0.2, 5.0)  # smallest and largest factor from one sub-step's length to the next's
# The most sub-steps one communication step takes: the controlled integration gives up beyond it, and
# the FMUs refuse a step that would take more RK4 sub-steps (or samples), so no step runs for long.
MAX_SUBSTEPS = 100_000
DIFFERENCE_STEP = 1.4901161193847656e-08  # √ε: the relative step of the difference quotients


def inverse(matrix) -> list:
    """The inverse of a 1×1, 2×2 or 3×3 matrix (a list of rows) in closed form (the adjugate over
    the determinant: a tenth of the cost of an elimination in pure Python, and these are the sizes
    the FMUs integrate); ArithmeticError where it is singular."""
    n = len(matrix)
    if n == 1:
        determinant = matrix[0][0]
    elif n == 2:
        (a, b), (c, d) = matrix
        determinant = a * d - b * c
        adjugate = [[d, -b], [-c, a]]
    elif n == 3:
        (a, b, c), (d, e, f), (g, h, i) = matrix
        cofactors = (e * i - f * h, f * g - d * i, d * h - e * g)
        determinant = a * cofactors[0] + b * cofactors[1] + c * cofactors[2]
        adjugate = [[cofactors[0], c * h - b * i, b * f - c * e],
                    [cofactors[1], a * i - c * g, c * d - a * f],
                    [cofactors[2], b * g - a * h, a * e - b * d]]
    else:
        raise ValueError(f"inverse is for 1×1 to 3×3 matrices, not {n}×{n}")
    if determinant == 0.0 or not math.isfinite(determinant):
        raise ArithmeticError(f"the Rosenbrock matrix is singular (determinant {determinant!r})")
    if n == 1:
        return [[1.0 / determinant]]
    return [[value / determinant for value in row] for row in adjugate]


def rodas4_step(rate, time: float, state: Tuple[float, ...], step: float, first_rate: Tuple[float, ...],
                jacobian, time_rate: Optional[Tuple[float, ...]]):
    """One RODAS4 step from (time, state) with rate(time, state) = `first_rate`, the Jacobian
    ∂f/∂y there (rows) and ∂f/∂t (None: the rates do not depend on time): (y at the end, the
    embedded error estimate). The stages k_j are kept per component, so each combination is one
    C-level `sum(map(mul, ...))`."""
    n = len(state)
    diagonal = 1.0 / (RODAS_GAMMA * step)
    solver = inverse([[(diagonal if i == j else 0.0) - jacobian[i][j] for j in range(n)] for i in range(n)])
    stages = [[] for _ in range(n)]  # stages[i][j]: component i of k_j
    rates, point = first_rate, state
    slopes = None if time_rate is None else [step * d for d in time_rate]
    for s in range(6):
        if s:
            weights = RODAS_POINT[s]
            point = tuple([y + sum(map(mul, weights, k)) for y, k in zip(state, stages)])
            rates = rate(time + RODAS_NODES[s] * step, point)
        coupling = RODAS_COUPLING[s]
        right = [f + sum(map(mul, coupling, k)) / step for f, k in zip(rates, stages)]
        if slopes is not None and RODAS_RATE_GAMMAS[s]:
            right = [r + RODAS_RATE_GAMMAS[s] * d for r, d in zip(right, slopes)]
        for k, row in zip(stages, solver):
            k.append(sum(map(mul, row, right)))
    last = tuple([k[-1] for k in stages])
    return tuple([y + k for y, k in zip(point, last)]), last


def rodas4_scalar_step(rate, time: float, state: Tuple[float], step: float, first_rate: Tuple[float],
                       jacobian, time_rate: Optional[Tuple[float]]):
    """`rodas4_step` for a single state (the engine's pump speed), the same arithmetic on plain
    floats: six times cheaper than the per-component lists (11 against 65 µs a step, 2026-12-17)."""
    y = state[0]
    solver = 1.0 / (1.0 / (RODAS_GAMMA * step) - jacobian[0][0])
    slope = 0.0 if time_rate is None else step * time_rate[0]
    stages: list = []
    rates, point = first_rate[0], y
    for s in range(6):
        if s:
            point = y + sum(map(mul, RODAS_POINT[s], stages))
            rates = rate(time + RODAS_NODES[s] * step, (point,))[0]
        right = rates + sum(map(mul, RODAS_COUPLING[s], stages)) / step + RODAS_RATE_GAMMAS[s] * slope
        stages.append(solver * right)
    last = stages[-1]
    return (point + last,), (last,)


def difference_jacobian(rate, time: float, state: Tuple[float, ...], rates: Tuple[float, ...],
                        scales: Tuple[float, ...], columns: Sequence[int], autonomous: bool):
    """(∂f/∂y as rows, ∂f/∂t or None) at (time, state) by forward differences; only the `columns`
    the rates depend on are evaluated (the others are zero)."""
    n = len(state)
    jacobian = [[0.0] * n for _ in range(n)]
    for j in columns:
        delta = DIFFERENCE_STEP * max(abs(state[j]), scales[j])
        moved = rate(time, tuple(y + delta if i == j else y for i, y in enumerate(state)))
        for i in range(n):
            jacobian[i][j] = (moved[i] - rates[i]) / delta
    if autonomous:
        return jacobian, None
    delta = DIFFERENCE_STEP * max(abs(time), 1.0)
    later = rate(time + delta, state)
    return jacobian, tuple((b - a) / delta for a, b in zip(rates, later))


def integrate_controlled(rate: Callable[[float, Tuple[float, ...]], Tuple[float, ...]], state: Tuple[float, ...],
                         step: float, tolerance: float, scales: Tuple[float, ...],
                         after: Optional[Callable] = None,
                         relative: Optional[Tuple[float, ...]] = None,
                         columns: Union[None, Sequence[int], Callable] = None,
                         autonomous: bool = False) -> Tuple[float, ...]:
    """y(step) of dy/dt = rate(t, y), y(0) = state, by RODAS4 sub-steps under local error control:
    each accepted sub-step has max_i |error_i| / (tolerance (relative_i |y_i| + scale_i)) <= 1
    (`relative` 1 for every component by default). L-stable, so the stiff pump (|∂f/∂ω_p| up to
    about 13 /s for the paper's car) does not bound the sub-step: its length follows the accuracy
    alone, and the whole step is tried first. Per sub-step: six rate evaluations, one per
    Jacobian column the rates depend on (`columns`, default all) and one for ∂f/∂t unless
    `autonomous`; `columns` may also be a function of the sub-step's start state (a car at rest,
    where the rates' kink in v would give a friction stiffness of −10⁵ /s that holds a breakaway
    back, leaves its v column out). `after(elapsed, length, start, end)` may amend each accepted
    sub-step's end (a car stopping)."""
    if callable(columns):
        columns_at = columns
    else:
        fixed = range(len(state)) if columns is None else columns

        def columns_at(_state):
            return fixed
    kernel = rodas4_scalar_step if len(state) == 1 else rodas4_step
    relative = relative or (1.0,) * len(state)
    first = rate(0.0, state)
    elapsed, length, smallest = 0.0, step, 1e-10 * step
    shrink, grow = GROWTH_LIMITS
    jacobian = None
    for _ in range(MAX_SUBSTEPS):
        length = min(length, step - elapsed)
        if jacobian is None:
            jacobian = difference_jacobian(rate, elapsed, state, first, scales, columns_at(state), autonomous)
        end, error = kernel(rate, elapsed, state, length, first, *jacobian)
        ratio = max(abs(e) / (tolerance * (r * abs(y) + s)) for e, y, s, r in zip(error, end, scales, relative))
        if not math.isfinite(ratio):
            ratio = 1e10  # an unstable trial: retry far shorter
            if length <= smallest:
                raise ArithmeticError(f"the controlled integration met a non-finite state over {length:g} s")
        if ratio <= 1.0 or length <= smallest:
            if after is not None:
                end = after(elapsed, length, state, end)
            elapsed = step if step - elapsed - length <= smallest else elapsed + length
            if elapsed >= step:
                return end
            state, first, jacobian = end, rate(elapsed, end), None
        exponent = -0.25 if ratio <= 1.0 else -0.5
        length *= min(grow, max(shrink, 0.9 * ratio ** exponent)) if ratio > 0.0 else grow
    raise ArithmeticError(f"the controlled integration took more than {MAX_SUBSTEPS} sub-steps "
                          f"over {step:g} s")
