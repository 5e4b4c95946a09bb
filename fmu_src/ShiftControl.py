"""FMU script for pythonfmu: the ShiftControl FMU (see hdtc_fmi.shift_control)."""
from hdtc_fmi.shift_control import ShiftControlSlave


class ShiftControl(ShiftControlSlave):
    """Automatic transmission shift control: schedule, hysteresis, minimum time in gear, kick-down."""
