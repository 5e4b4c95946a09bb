"""FMU script for pythonfmu: the Vehicle FMU (see hdtc_fmi.vehicle)."""
from hdtc_fmi.vehicle import VehicleSlave


class Vehicle(VehicleSlave):
    """Vehicle with planetary gearset, final drive and road loads."""
