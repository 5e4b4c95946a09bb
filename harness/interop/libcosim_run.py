"""Run an exported system structure with libcosim (libcosimpy): `hdtc libcosim` (docs/interop.md).

    hdtc libcosim SYSTEM --kind osp|ssp --step H --stop T --out trace.csv

SYSTEM is the folder of an OspSystemStructure.xml (kind osp) or a SystemStructure.ssd or .ssp
(kind ssp). The trace holds the vehicle's outputs at every step. libcosim loads and unloads the
pythonfmu binaries itself, so run it in a process of its own (the tests do).

libcosim's fixed-step algorithm samples a step's outputs before it passes the connections on:
outputs with direct feedthrough on a connected input (dynamic_factor, acceleration,
tractive_force) are one step behind the vehicle's state in its trace (docs/interop.md).
"""
from pathlib import Path

VEHICLE_TRACE = ("vehicle_speed", "turbine_speed", "dynamic_factor", "acceleration", "tractive_force")


def run(system: Path, kind: str, step: float, stop: float, names=VEHICLE_TRACE) -> dict:
    """{"time": [...], name: [...]} sampled by libcosim at every step."""
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)  # libcosim is very chatty at its default level
    nanoseconds = int(round(step * 1e9))
    if kind == "osp":
        execution = CosimExecution.from_osp_config_file(str(system))
    else:
        execution = CosimExecution.from_ssp_file(str(system), nanoseconds)
    steps = int(round(stop / step))
    observer = CosimObserver.create_time_series(buffer_size=steps + 10)
    execution.add_observer(observer)
    vehicle = execution.slave_index_from_instance_name("vehicle")
    references = {v.name.decode(): v.reference for v in execution.slave_variables(vehicle)}
    for name in names:
        observer.start_time_series(vehicle, references[name], CosimVariableType.REAL)
    execution.simulate_until(steps * nanoseconds)
    trace = {}
    for name in names:
        times, _, values = observer.time_series_real_samples(vehicle, references[name], 1, steps)
        trace["time"] = [t * 1e-9 for t in times]
        trace[name] = list(values)
    return trace
