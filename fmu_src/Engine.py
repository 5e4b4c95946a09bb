"""FMU script for pythonfmu: the Engine FMU (see hdtc_fmi.engine)."""
from hdtc_fmi.engine import EngineSlave


class Engine(EngineSlave):
    """ICE + reducer + hydrodynamic torque converter."""
