"""The transmission control unit's shift logic (docs/transmission.md), pure and discrete-time.

The ShiftControl FMU and the monolithic reference run this same code at the same sample
instants s_m = m T (T = `sample_period`), so both decide the same shifts at the same times.

At each sample the controller reads vehicle speed v, fuel supply φ, `shift_in_progress` and the
lock-up engagement, and decides a gear; the decision is on its output from that sample on (it
acts at its sample: the FMU's outputs at a sample instant depend on its inputs there), or, with a
`decision_delay` of d samples (a TCU's latency, 0 by default), from the sample d later. The
decision, from the gear last decided, k:

* kick-down (unless the schedule sets `kick_down = false`): φ rose by at least
  `kick_down_fuel_rise` since the previous sample, and v is below
  the downshift line of gear k: shift down at once, past the minimum time in gear, to the
  highest gear j < k with v ≥ v_down,j−1(φ) (gear 1 at the bottom);
* otherwise, once the last shift has ended (the first sample at which the vehicle no longer
  reports it in progress) at least `min_time_in_gear` ago: up to k+1 if v > v_up,k(φ), down to
  k−1 if v < v_down,k−1(φ);
* no decision while a shift is commanded or in progress. A shift starts with the lock-up open:
  a shift decided while the lock-up clutch has capacity (or is commanded closed) first commands
  it open and waits, the shift pending, for the first sample at which its engagement is 0 (that
  sample commands the shift).

The lock-up schedule (optional, docs/transmission.md), decided at samples with no shift wanted or
pending: close in one of its `gears` above `close_speed` and `close_speed_ratio`; open below
`open_speed` or `open_speed_ratio`, or in another gear; between them the command is held
(hysteresis). The lock-up command reaches its output with the same delay as a gear.

The lines v_up,k(φ) > v_down,k(φ) (hysteresis) are piecewise linear in φ, held beyond the ends.
"""
import math
from dataclasses import dataclass, replace
from typing import NamedTuple, Optional, Sequence, Tuple


@dataclass(frozen=True)
class LockupSchedule:
    """Where the lock-up clutch closes and opens (SI speeds)."""

    gears: Tuple[int, ...]    # the gears it closes in (the others keep it open)
    close_speed: float        # m/s: closes above, with the speed ratio above close_speed_ratio
    open_speed: float         # m/s: opens below (< close_speed)
    close_speed_ratio: float  # [1]
    open_speed_ratio: float   # [1] (< close_speed_ratio)

    def command(self, current: float, gear: int, speed: float, speed_ratio: float) -> float:
        """The lock-up command after a sample: 1 closed, 0 open, else `current` (hysteresis)."""
        if gear in self.gears and speed > self.close_speed and speed_ratio > self.close_speed_ratio:
            return 1.0
        if gear not in self.gears or speed < self.open_speed or speed_ratio < self.open_speed_ratio:
            return 0.0
        return current


@dataclass(frozen=True)
class ShiftSchedule:
    """Upshift and downshift lines per gear pair (k, k+1), SI speeds against fuel supply."""

    fuel_supply: Tuple[float, ...]              # φ points, strictly increasing in [0, 1]
    upshift: Tuple[Tuple[float, ...], ...]      # [k − 1][p]: v_up,k at φ_p [m/s], k = 1..N−1
    downshift: Tuple[Tuple[float, ...], ...]    # [k − 1][p]: v_down,k at φ_p [m/s]
    min_time_in_gear: float = 1.0               # s, counted from the end of the last shift
    kick_down_fuel_rise: float = 0.3            # rise of φ within one sample that kicks down
    kick_down: bool = True                      # False: no separate kick-down rule (the lines alone)
    source: str = ""
    lockup: Optional[LockupSchedule] = None     # None: the lock-up stays open

    @property
    def gear_count(self) -> int:
        return len(self.upshift) + 1

    def _line(self, rows, pair: int, fuel: float) -> float:
        values, points = rows[pair - 1], self.fuel_supply
        if fuel <= points[0]:
            return values[0]
        for p in range(1, len(points)):
            if fuel <= points[p]:
                s = (fuel - points[p - 1]) / (points[p] - points[p - 1])
                return values[p - 1] + s * (values[p] - values[p - 1])
        return values[-1]

    def upshift_speed(self, gear: int, fuel: float) -> float:
        """v_up,gear(φ) [m/s]: above it, shift from `gear` to gear + 1."""
        return self._line(self.upshift, gear, fuel)

    def downshift_speed(self, gear: int, fuel: float) -> float:
        """v_down,gear(φ) [m/s]: below it, shift from gear + 1 to `gear`."""
        return self._line(self.downshift, gear, fuel)

    def scaled(self, factor: float) -> "ShiftSchedule":
        """Every line's speeds times `factor` (uniformly earlier or later shifts)."""
        scale = lambda rows: tuple(tuple(v * factor for v in row) for row in rows)  # noqa: E731
        return replace(self, upshift=scale(self.upshift), downshift=scale(self.downshift))

    def problems(self) -> Sequence[str]:
        """What makes the lines unusable: hysteresis and ordering between gear pairs."""
        found = []
        for pair in range(1, self.gear_count):
            for p, fuel in enumerate(self.fuel_supply):
                up, down = self.upshift[pair - 1][p], self.downshift[pair - 1][p]
                if not down < up:
                    found.append(f"gear pair {pair}-{pair + 1} at fuel supply {fuel:g}: the downshift speed "
                                 f"{down * 3.6:g} km/h must be below the upshift speed {up * 3.6:g} km/h (hysteresis)")
                if pair > 1 and not self.upshift[pair - 2][p] < up:
                    found.append(f"gear pair {pair}-{pair + 1} at fuel supply {fuel:g}: the upshift speed "
                                 f"{up * 3.6:g} km/h must be above that of pair {pair - 1}-{pair} "
                                 f"({self.upshift[pair - 2][p] * 3.6:g} km/h)")
                if pair > 1 and not self.downshift[pair - 2][p] < down:
                    found.append(f"gear pair {pair}-{pair + 1} at fuel supply {fuel:g}: the downshift speed "
                                 f"{down * 3.6:g} km/h must be above that of pair {pair - 1}-{pair} "
                                 f"({self.downshift[pair - 2][p] * 3.6:g} km/h)")
        return found


class ControllerState(NamedTuple):
    """The controller between samples."""

    sample: int                # index m of the next sample
    output_gear: int           # on the gear_command output now
    decided_gear: int          # decided at the last sample
    awaiting_shift_end: bool   # a commanded shift has not been seen to end yet
    commanded_at: int          # sample index of the last shift decision
    last_shift_end: float      # s; −inf before the first shift
    previous_fuel: Optional[float]
    output_lockup: float = 0.0   # on the lockup_command output now
    decided_lockup: float = 0.0  # decided at the last sample
    pending_gear: int = 0        # a shift waiting for the lock-up to open (0: none)
    queued: Tuple[Tuple[int, float], ...] = ()  # the last `delay` decisions (gear, lock-up), oldest first


def initial_controller_state(gear: int, fuel_supply: Optional[float] = None, lockup: float = 0.0,
                             delay: int = 0) -> ControllerState:
    """Before the first sample, in `gear`, the fuel supply last seen `fuel_supply` (a run from a
    steady state: the cruise fuel, so that a step at t = 0 is a kick-down), the lock-up
    commanded `lockup`; with a decision delay of `delay` samples, those commands fill the queue."""
    return ControllerState(0, gear, gear, False, 0, -math.inf, fuel_supply, lockup, lockup,
                           queued=((gear, lockup),) * delay)


def delay_samples(decision_delay: float, sample_period: float) -> int:
    """A decision delay [s] as a whole number of sample periods; ValueError where it is not one."""
    samples = round(decision_delay / sample_period)
    if decision_delay < 0.0 or abs(decision_delay - samples * sample_period) > 1e-9 * max(1.0, decision_delay):
        raise ValueError(f"decision_delay = {decision_delay:g} s: must be a whole number of sample periods "
                         f"(sample_period = {sample_period:g} s), 0 or more")
    return samples


@dataclass(frozen=True)
class ShiftController:
    schedule: ShiftSchedule
    sample_period: float = 0.1
    decision_delay: int = 0  # samples from a decision to its output (0: at its own sample)

    def sample_time(self, index: int) -> float:
        return index * self.sample_period

    def initial_state(self, gear: int, fuel_supply: Optional[float] = None, lockup: float = 0.0) -> ControllerState:
        return initial_controller_state(gear, fuel_supply, lockup, self.decision_delay)

    def sample(self, state: ControllerState, vehicle_speed: float, fuel_supply: float, shift_in_progress: bool,
               lockup_engagement: float = 0.0, speed_ratio: float = 0.0) -> ControllerState:
        """The controller at sample `state.sample`: a decision is made, and the one `decision_delay`
        samples old (this one's at no delay) goes on the output."""
        state = self._decided(state, vehicle_speed, fuel_supply, shift_in_progress, lockup_engagement, speed_ratio)
        decisions = tuple(tuple(pair) for pair in state.queued) + ((state.decided_gear, state.decided_lockup),)
        (gear, lockup), queued = decisions[0], decisions[1:]
        return state._replace(output_gear=gear, output_lockup=lockup, queued=queued)

    def _decided(self, state: ControllerState, vehicle_speed: float, fuel_supply: float, shift_in_progress: bool,
                 lockup_engagement: float, speed_ratio: float) -> ControllerState:
        """The state after sample m's decision (its outputs not yet moved)."""
        m = state.sample
        time = self.sample_time(m)
        previous_fuel = state.previous_fuel
        state = state._replace(sample=m + 1, previous_fuel=fuel_supply)
        if state.awaiting_shift_end:
            # the command reaches the vehicle `decision_delay` samples after its decision and its
            # shift starts there: the shift has ended at the first later sample that finds it no
            # longer in progress
            if m >= state.commanded_at + self.decision_delay + 1 and not shift_in_progress:
                state = state._replace(awaiting_shift_end=False, last_shift_end=time)
            else:
                return state
        if shift_in_progress:
            return state
        gear = state.pending_gear or self.target_gear(state.decided_gear, vehicle_speed, fuel_supply,
                                                      time - state.last_shift_end, previous_fuel)
        if gear != state.decided_gear:
            commanded = (state.output_lockup, state.decided_lockup, *(lockup for _, lockup in state.queued))
            if lockup_engagement > 0.0 or any(lockup > 0.0 for lockup in commanded):  # open the lock-up first
                return state._replace(decided_lockup=0.0, pending_gear=gear)
            return state._replace(decided_gear=gear, awaiting_shift_end=True, commanded_at=m, pending_gear=0)
        lockup = self.schedule.lockup
        if lockup is None:
            return state
        return state._replace(decided_lockup=lockup.command(state.decided_lockup, gear, vehicle_speed, speed_ratio))

    def target_gear(self, gear: int, speed: float, fuel: float, time_in_gear: float,
                    previous_fuel: Optional[float]) -> int:
        schedule = self.schedule
        kick = (schedule.kick_down and previous_fuel is not None
                and fuel - previous_fuel >= schedule.kick_down_fuel_rise - 1e-12)
        if kick and gear > 1 and speed < schedule.downshift_speed(gear - 1, fuel):
            target = gear - 1
            while target > 1 and speed < schedule.downshift_speed(target - 1, fuel):
                target -= 1
            return target
        if time_in_gear < schedule.min_time_in_gear - 1e-9:
            return gear
        if gear < schedule.gear_count and speed > schedule.upshift_speed(gear, fuel):
            return gear + 1
        if gear > 1 and speed < schedule.downshift_speed(gear - 1, fuel):
            return gear - 1
        return gear
