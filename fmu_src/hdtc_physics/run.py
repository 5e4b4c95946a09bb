"""What a run is, independently of how it is solved: inputs over time and when to stop.

Both the monolithic reference and the co-simulation harness execute a `RunSettings`, and both
stop with the same `is_steady` test, so their results describe the same run.
"""
from dataclasses import dataclass, field
from typing import Optional, Tuple


@dataclass(frozen=True)
class Event:
    """A change of the driver's or the road's input at `time` [s] (None: unchanged)."""

    time: float
    fuel_supply: Optional[float] = None
    grade_angle: Optional[float] = None  # rad
    brake_force: Optional[float] = None  # N


@dataclass(frozen=True)
class RunSettings:
    """Inputs and stop criterion of one run (SI).

    The run ends at `max_time`, or earlier at the first time t ≥ `min_time` at which the vehicle
    and the pump are steady: |dv/dt| < `steady_acceleration` and |dω_p/dt| <
    `steady_pump_acceleration` (without an explicit `min_time`, 1 s after the last event), or
    when the speed reaches `stop_speed` [m/s] (a kick-down run to 120 km/h).

    The pump's initial state is found at `initial_fuel_supply` where one is given (a start from a
    steady speed: the fuel that holds it), else at the fuel supply at t = 0.
    """

    fuel_supply: float
    grade_angle: float = 0.0
    brake_force: float = 0.0
    events: Tuple[Event, ...] = ()
    initial_speed: float = 0.0
    max_time: float = 900.0
    steady_acceleration: float = 1e-4
    steady_pump_acceleration: float = 1e-2
    min_time: Optional[float] = None
    stop_on_steady_state: bool = True
    output_interval: float = 0.01
    initial_fuel_supply: Optional[float] = None
    stop_speed: Optional[float] = None
    sorted_events: Tuple[Event, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        object.__setattr__(self, "sorted_events", tuple(sorted(self.events, key=lambda e: e.time)))

    @property
    def earliest_stop(self) -> float:
        if self.min_time is not None:
            return self.min_time
        return (self.sorted_events[-1].time if self.sorted_events else 0.0) + 1.0

    def inputs_at(self, time: float) -> Tuple[float, float, float]:
        """(fuel supply, grade angle, brake force) in force at `time`; an event acts from its time on."""
        fuel, grade, brake = self.fuel_supply, self.grade_angle, self.brake_force
        for event in self.sorted_events:
            if event.time > time:
                break
            if event.fuel_supply is not None:
                fuel = event.fuel_supply
            if event.grade_angle is not None:
                grade = event.grade_angle
            if event.brake_force is not None:
                brake = event.brake_force
        return fuel, grade, brake

    @property
    def fuel_supply_at_start(self) -> float:
        """The fuel supply the initial state is found at."""
        return self.fuel_supply if self.initial_fuel_supply is None else self.initial_fuel_supply

    def inputs_at_start(self) -> Tuple[float, float, float]:
        """The inputs the initial state is found at: those at t = 0, with the fuel supply at start."""
        _, grade, brake = self.inputs_at(0.0)
        return self.fuel_supply_at_start, grade, brake

    def reached_stop_speed(self, speed: float) -> bool:
        return self.stop_speed is not None and speed >= self.stop_speed

    def is_steady(self, time: float, acceleration: float, pump_acceleration: float) -> bool:
        return (
            self.stop_on_steady_state
            and time >= self.earliest_stop
            and abs(acceleration) < self.steady_acceleration
            and abs(pump_acceleration) < self.steady_pump_acceleration
        )

    def steadiness(self, acceleration: float, pump_acceleration: float) -> float:
        """Continuous form of the steady test: negative exactly when both rates are below tolerance."""
        return max(abs(acceleration) / self.steady_acceleration,
                   abs(pump_acceleration) / self.steady_pump_acceleration) - 1.0

    def segment_times(self) -> Tuple[float, ...]:
        """Times at which the inputs change, within (0, max_time)."""
        return tuple(sorted({e.time for e in self.sorted_events if 0.0 < e.time < self.max_time}))

