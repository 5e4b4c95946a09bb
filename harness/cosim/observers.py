"""What watches a run without stepping it (libcosim's observer role): the recorder, and the logs of
the shifts and of the lock-up clutch's sticks and releases.

The master calls every log the same way: `commanded` when a sampled FMU's output reaches its target,
`cut_before` after a step (an instant it wants the step to end at instead), and `stepped` after an
accepted step (True where the power bond's rates jumped within it, so that its interpolation
restarts). The model's variable names live here and in `system.py`, not in the master.
"""
from typing import Dict, List, Optional, Sequence, Tuple

from .fmus import FmuInstance, PortGroup
from .system import Connection, System

# s: an adaptive step in which a shift synchronises is retaken to end this long after it, so that the
# run has a sample at the new gear's start (its figures' limit there), not one a step later
SYNC_CUT = 1e-9


class Recorder:
    """The observer of every step: reads the recorded outputs, one port per instance and type, into rows."""

    def __init__(self, fmus: Dict[str, FmuInstance], recorded: Sequence[Tuple[str, str]], rows: List[tuple]):
        self.rows = rows
        self.outputs = PortGroup(fmus, recorded)
        self.acceleration = list(recorded).index(("vehicle", "acceleration"))

    def record(self, time: float, inputs) -> float:
        """Append a row; returns the vehicle's acceleration (for the stop test)."""
        values = self.outputs.read()
        self.rows.append((time, *inputs, *values))
        return values[self.acceleration]


class Log:
    """A log's hooks, each a no-op here."""

    def commanded(self, connection: Connection, time: float, value) -> None:
        """`value` of a sampled FMU's `connection` reaches its target at `time` (a communication point)."""

    def cut_before(self, end: float) -> Optional[float]:
        """After a step to `end`: an instant within it at which the step is to end instead, or None."""
        return None

    def stepped(self) -> bool:
        """After an accepted step: whether the bond's rates jumped within it."""
        return False


class ShiftLog(Log):
    """The shifts of a run, from the gear commands the master passes to the vehicle (`command`, a
    connection) and what the vehicle reports."""

    def __init__(self, vehicle: FmuInstance, command: Connection):
        self.command = command
        self.gear = vehicle.port(["gear"], "Integer")
        self.state = vehicle.port(["vehicle_speed", "clutch_heat", "last_shift_duration"])
        self.records: List[dict] = []
        self.pending: Optional[dict] = None

    def commanded(self, connection: Connection, time: float, value):
        if connection != self.command or self.pending is not None:
            return
        gear = self.gear.read()[0]
        if value not in (0, gear):
            speed, heat, _ = self.state.read()
            self.pending = {"time": time, "from": gear, "to": value, "vehicle_speed": speed, "heat": heat}

    def cut_before(self, end: float) -> Optional[float]:
        """The instant SYNC_CUT after the pending shift's synchronisation, where it synchronised
        within the step and that instant lies before its end."""
        if self.pending is None or self.gear.read()[0] != self.pending["to"]:
            return None
        cut = self.pending["time"] + self.state.read()[2] + SYNC_CUT
        return cut if cut < end - SYNC_CUT else None

    def stepped(self) -> bool:
        """A pending shift that has synchronised is complete: the turbine's rate after it is not the
        one the vehicle reported (True)."""
        if self.pending is not None and self.gear.read()[0] == self.pending["to"]:
            _, heat, duration = self.state.read()
            shift = self.pending
            self.records.append({"time": shift["time"], "from": shift["from"], "to": shift["to"],
                                 "vehicle_speed": shift["vehicle_speed"], "duration": duration,
                                 "clutch_heat": heat - shift["heat"]})
            self.pending = None
            return True
        return False


class LockupLog(Log):
    """The lock-up clutch's sticks and releases, at the instants the Engine found within its steps."""

    def __init__(self, engine: FmuInstance):
        self.port = engine.port(["lockup_change_time"])
        self.locked = engine.port(["lockup_locked"], "Boolean")
        self.records: List[dict] = []
        self.last = -1.0

    def stepped(self) -> bool:
        changed = self.port.read()[0]
        if changed != self.last:
            self.last = changed
            self.records.append({"time": changed, "event": "lock" if self.locked.read()[0] else "release"})
        return False


def system_logs(system: System, fmus: Dict[str, FmuInstance]) -> Tuple[Optional[ShiftLog], Optional[LockupLog]]:
    """The shift log (where a sampled FMU commands the vehicle's gear: the connection that starts
    a shift) and the lock-up log (where a sampled FMU is in the system) of a system; None each
    where there is none."""
    command = next((c for c in system.connections if c.starts_shift), None)
    shifts = ShiftLog(fmus[command.target], command) if command is not None else None
    lockups = LockupLog(fmus[system.bond.engine]) if system.sampled else None
    return shifts, lockups
