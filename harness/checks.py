"""`hdtc check`: validate scenarios, their data and their FMUs without running anything."""
from pathlib import Path
from typing import List, Optional

from .fmu_build import validation_problems
from .fmus import FmuInstance
from .master import connection_problems
from .regression import all_scenario_files
from .scenario import ScenarioError, load_scenario


def check_all(files: Optional[List[Path]] = None, out=print) -> int:
    """Check each scenario file (all under scenarios/ by default); returns the number of problems."""
    files = files or all_scenario_files()
    problems = 0
    validated = {}
    for path in files:
        try:
            scenario = load_scenario(path)
        except ScenarioError as error:
            out(f"FAIL {path}: {error}")
            problems += 1
            continue
        found = []
        for fmu in (scenario.engine_fmu, scenario.vehicle_fmu):
            if fmu not in validated:
                validated[fmu] = validation_problems(fmu)
            found += [f"{fmu.name}: {p}" for p in validated[fmu]]
        engine = FmuInstance(scenario.engine_fmu, "check-engine")
        vehicle = FmuInstance(scenario.vehicle_fmu, "check-vehicle")
        found += connection_problems(engine, vehicle)
        for problem in found:
            out(f"FAIL {path}: {problem}")
        if not found:
            out(f"ok   {path}")
        problems += len(found)
    out(f"{len(files)} scenario(s) checked, {problems} problem(s)")
    return problems
