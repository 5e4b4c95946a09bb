"""When a run stops (libcosim's stop criteria): the steady state after the earliest stop, and the
stop speed, from the run's settings (`RunSettings`), the recorded acceleration, the bond's pump
acceleration and the vehicle's speed."""
from typing import Optional, Tuple

from hdtc_physics.run import RunSettings

from .fmus import Port


class StopCriteria:
    def __init__(self, settings: RunSettings, vehicle_speed: Port):
        self.settings, self.vehicle_speed = settings, vehicle_speed

    def value(self, time: float, acceleration: float, pump_acceleration: float) -> Optional[float]:
        """The stop criteria as one number, > 0 while the run goes on, <= 0 where one is met; None
        where the run cannot stop yet (before the earliest stop). What an adaptive master retakes
        the step of a crossing to."""
        settings = self.settings
        values = []
        if settings.stop_on_steady_state and time >= settings.earliest_stop - 1e-9 * max(1.0, time):
            values.append(settings.steadiness(acceleration, pump_acceleration))
        if settings.stop_speed is not None:
            values.append((settings.stop_speed - self.vehicle_speed.read()[0]) / max(settings.stop_speed, 1.0))
        return min(values) if values else None

    def met(self, time: float, acceleration: float, pump_acceleration: float) -> Tuple[bool, bool]:
        """After a step: (whether the run stops here, whether it is steady)."""
        settings = self.settings
        steady = settings.is_steady(time, acceleration, pump_acceleration)
        return steady or (settings.stop_speed is not None
                          and settings.reached_stop_speed(self.vehicle_speed.read()[0])), steady
