"""Progress of a run on stderr, honest about when it will end (a terminal only; nothing otherwise).

A run that stops on its steady state has no known end: the bar counts simulated seconds (no
total, no time left) and shows how far the run is from the stop criterion, the larger of
|dv/dt| and |dω_p/dt| over its threshold (the run stops when it falls below 1). A run to a
fixed end has that end as its total.
"""
import sys
import time as wallclock
from typing import Optional

UPDATE_EVERY = 0.2  # s of wall time between redraws


class RunProgress:
    def __init__(self, enabled: bool, label: str, settings, solver: str = ""):
        self.bar = None
        self.settings = settings
        self.shown = 0.0
        self.drawn = 0.0
        if enabled and sys.stderr.isatty():
            from tqdm import tqdm

            total = None if settings.stop_on_steady_state else settings.max_time
            self.bar = tqdm(total=total, unit="s sim", desc=f"{label} {solver}".strip(), leave=False, mininterval=0,
                            bar_format=None if total else "{desc}: {n:.1f} s simulated [{elapsed}, {rate_fmt}{postfix}]")

    def update(self, time: float, acceleration: Optional[float] = None, pump_acceleration: Optional[float] = None):
        if self.bar is None:
            return
        now = wallclock.perf_counter()
        if now - self.drawn < UPDATE_EVERY:
            return
        self.drawn = now
        if acceleration is not None and self.settings.stop_on_steady_state:
            distance = self.settings.steadiness(acceleration, pump_acceleration or 0.0) + 1.0
            self.bar.set_postfix_str(f"rates at {distance:.3g}x the steady-state threshold (stops below 1x)",
                                     refresh=False)
        self.bar.update(time - self.shown)
        self.shown = time

    def close(self):
        if self.bar is not None:
            self.bar.close()
