"""One-dimensional characteristic curves: polynomials and tables.

Both kinds offer `value(x)` and `derivative(x)` on plain floats, because they sit in the
per-step hot path of the FMUs. Tables are interpolated with the shape-preserving piecewise
cubic Hermite scheme of Fritsch and Carlson (the slopes of scipy's `PchipInterpolator`), so a
monotone table stays monotone and the curve is C1, which the integrators need. Outside the
table the curve continues along its end tangent (linear extrapolation): nothing is clamped.
"""
from bisect import bisect_right
from typing import Sequence


class Polynomial:
    """y(x) = c0 + c1 x + c2 x² + …, evaluated by Horner's rule."""

    __slots__ = ("coefficients", "_derivative_coefficients")

    def __init__(self, coefficients: Sequence[float]):
        if not coefficients:
            raise ValueError("a polynomial needs at least one coefficient")
        self.coefficients = tuple(float(c) for c in coefficients)
        self._derivative_coefficients = tuple(
            k * c for k, c in enumerate(self.coefficients) if k > 0
        ) or (0.0,)

    def value(self, x: float) -> float:
        result = 0.0
        for c in reversed(self.coefficients):
            result = result * x + c
        return result

    def derivative(self, x: float) -> float:
        result = 0.0
        for c in reversed(self._derivative_coefficients):
            result = result * x + c
        return result

    def scaled_argument(self, factor: float) -> "Polynomial":
        """The same curve of a new argument x' = factor·x (a change of units)."""
        return Polynomial([c / factor**k for k, c in enumerate(self.coefficients)])

    def __repr__(self) -> str:
        return f"Polynomial({list(self.coefficients)})"


def _pchip_slopes(x: Sequence[float], y: Sequence[float]) -> list:
    """Fritsch–Carlson slopes at the knots (the same formulas as scipy's PchipInterpolator)."""
    n = len(x)
    h = [x[k + 1] - x[k] for k in range(n - 1)]
    delta = [(y[k + 1] - y[k]) / h[k] for k in range(n - 1)]
    if n == 2:
        return [delta[0], delta[0]]
    slopes = [0.0] * n
    for k in range(1, n - 1):
        d0, d1 = delta[k - 1], delta[k]
        if d0 * d1 <= 0.0:
            slopes[k] = 0.0
        else:
            w1 = 2.0 * h[k] + h[k - 1]
            w2 = h[k] + 2.0 * h[k - 1]
            slopes[k] = (w1 + w2) / (w1 / d0 + w2 / d1)
    slopes[0] = _pchip_end_slope(h[0], h[1], delta[0], delta[1])
    slopes[-1] = _pchip_end_slope(h[-1], h[-2], delta[-1], delta[-2])
    return slopes


def _pchip_end_slope(h0: float, h1: float, d0: float, d1: float) -> float:
    slope = ((2.0 * h0 + h1) * d0 - h0 * d1) / (h0 + h1)
    if slope * d0 <= 0.0:
        return 0.0
    if d0 * d1 < 0.0 and abs(slope) > abs(3.0 * d0):
        return 3.0 * d0
    return slope


class Table:
    """Monotone piecewise-cubic interpolation of (x, y) points, linear beyond the ends."""

    __slots__ = ("x", "y", "slopes")

    def __init__(self, x: Sequence[float], y: Sequence[float]):
        if len(x) != len(y):
            raise ValueError("x and y must have the same length")
        if len(x) < 2:
            raise ValueError("a table needs at least two points")
        if any(b <= a for a, b in zip(x, x[1:])):
            raise ValueError("table abscissae must be strictly increasing")
        self.x = tuple(float(v) for v in x)
        self.y = tuple(float(v) for v in y)
        self.slopes = tuple(_pchip_slopes(self.x, self.y))

    def _locate(self, x: float) -> int:
        return min(max(bisect_right(self.x, x) - 1, 0), len(self.x) - 2)

    def value(self, x: float) -> float:
        xs = self.x
        if x <= xs[0]:
            return self.y[0] + self.slopes[0] * (x - xs[0])
        if x >= xs[-1]:
            return self.y[-1] + self.slopes[-1] * (x - xs[-1])
        k = self._locate(x)
        h = xs[k + 1] - xs[k]
        t = (x - xs[k]) / h
        t2 = t * t
        t3 = t2 * t
        return (
            (2.0 * t3 - 3.0 * t2 + 1.0) * self.y[k]
            + (t3 - 2.0 * t2 + t) * h * self.slopes[k]
            + (-2.0 * t3 + 3.0 * t2) * self.y[k + 1]
            + (t3 - t2) * h * self.slopes[k + 1]
        )

    def derivative(self, x: float) -> float:
        xs = self.x
        if x <= xs[0]:
            return self.slopes[0]
        if x >= xs[-1]:
            return self.slopes[-1]
        k = self._locate(x)
        h = xs[k + 1] - xs[k]
        t = (x - xs[k]) / h
        t2 = t * t
        return (
            (6.0 * t2 - 6.0 * t) * self.y[k] / h
            + (3.0 * t2 - 4.0 * t + 1.0) * self.slopes[k]
            + (-6.0 * t2 + 6.0 * t) * self.y[k + 1] / h
            + (3.0 * t2 - 2.0 * t) * self.slopes[k + 1]
        )

    def scaled_argument(self, factor: float) -> "Table":
        """The same curve of a new argument x' = factor·x (a change of units)."""
        return Table([v * factor for v in self.x], self.y)

    def __repr__(self) -> str:
        return f"Table({len(self.x)} points on [{self.x[0]}, {self.x[-1]}])"
