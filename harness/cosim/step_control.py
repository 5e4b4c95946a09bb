"""How long each communication step is: fixed, or adaptive under an error estimate (docs/coupling.md).

Both controls land on the run's events (input changes, the earliest stop, the end) and on the
sample instants of sampled FMUs; a fixed control does so by construction (every time is on its
grid, `check_timing`), an adaptive one shortens the step that would pass one. An adaptive step
may pass sample instants where the master asks it to (`samples=False`): the master then samples
those FMUs within the step on its dense output (`sampled.Sampled.within`).

The adaptive control is the usual error-per-step controller of an embedded pair (cf. scipy's
`RungeKutta._step_impl`): the master's error estimate of a step, divided by the tolerance, is
`ratio`; a step with ratio <= 1 is accepted, a larger one retaken from saved FMU states, and the
next step is h·min(GROW, max(SHRINK, SAFETY·ratio^(−1/(order+1)))), where order + 1 = 2 is the
order of the estimate (the interface-Jacobian prediction misses the torque by O(h²)).
"""
import math
from typing import Sequence

from hdtc_physics.run import RunSettings

SAFETY = 0.9
SHRINK = 0.2
GROW = 3.0
ESTIMATE_ORDER = 2  # the error estimate falls as h to this power
ON_TIME = 1e-9      # relative: a time this close to an event or sample instant is on it


def on_time(time: float, target: float) -> bool:
    return abs(time - target) <= ON_TIME * max(1.0, abs(target))


class FixedSteps:
    """t_k = k·h from the integer step count: the fixed-step master (libcosim's)."""

    adaptive = False

    def __init__(self, step: float):
        self.step, self.count, self.rejected = step, 0, 0

    def propose(self, time: float, samples: bool = True) -> float:
        return self.step

    def end_of(self, time: float, step: float, samples: bool = True) -> float:
        return (self.count + 1) * self.step

    def judge(self, ratio: float, step: float) -> bool:
        return True

    def advance(self):
        self.count += 1

    def restart(self):
        """After an input event: nothing to forget."""


class AdaptiveSteps:
    """Steps between `min_step` and `max_step` from a first step, landing on every boundary."""

    adaptive = True

    def __init__(self, first_step: float, min_step: float, max_step: float, settings: RunSettings,
                 periods: Sequence[float] = ()):
        self.first, self.min_step, self.max_step = first_step, min_step, max_step
        self.next_step = first_step
        self.count, self.rejected = 0, 0
        self.periods = tuple(periods)
        boundaries = {e.time for e in settings.sorted_events if 0.0 < e.time < settings.max_time}
        if settings.stop_on_steady_state and 0.0 < settings.earliest_stop < settings.max_time:
            boundaries.add(settings.earliest_stop)
        self.boundaries = sorted(boundaries) + [settings.max_time]
        self.after_rejection = False

    def _boundary(self, time: float, samples: bool) -> float:
        """The first boundary (event, earliest stop, end, and with `samples` a sample instant) after `time`."""
        nearest = next(b for b in self.boundaries if b > time and not on_time(time, b))
        for period in self.periods if samples else ():  # past `time` by more than on_time's tolerance
            instant = (math.floor((time + ON_TIME * max(1.0, abs(time))) / period) + 1) * period
            nearest = min(nearest, instant)
        return nearest

    def propose(self, time: float, samples: bool = True) -> float:
        return min(self.next_step, self._boundary(time, samples) - time)

    def end_of(self, time: float, step: float, samples: bool = True) -> float:
        boundary = self._boundary(time, samples)
        return boundary if on_time(time + step, boundary) else time + step

    def judge(self, ratio: float, step: float) -> bool:
        """Whether a step of error `ratio` (estimate / tolerance) stands; sets the next step's length."""
        if ratio > 1.0 and step > self.min_step * (1.0 + ON_TIME):
            self.next_step = max(self.min_step, step * max(SHRINK, SAFETY * ratio ** (-1.0 / ESTIMATE_ORDER)))
            self.rejected += 1
            self.after_rejection = True
            return False
        factor = GROW if ratio == 0.0 else min(GROW, max(SHRINK, SAFETY * ratio ** (-1.0 / ESTIMATE_ORDER)))
        if self.after_rejection:
            factor = min(factor, 1.0)
        self.after_rejection = False
        candidate = step * factor
        if factor >= 1.0 and step < self.next_step:  # cut short by a boundary: keep the proposal
            candidate = max(candidate, self.next_step)
        self.next_step = min(self.max_step, max(self.min_step, candidate))
        return True

    def advance(self):
        self.count += 1

    def restart(self):
        """After an input event the dynamics change at once: start again from the first step."""
        self.next_step = min(self.next_step, self.first)
