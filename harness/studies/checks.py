"""`hdtc check`: validate scenarios, their data and their FMUs without running anything.

For each scenario file: it loads (every check of the scenario and its data files; with
`--data-only` that is all, in a fraction of the time); its FMU files pass fmpy's validator and
fmutool -check, are what `hdtc build` writes for these sources (GUID,
value references, the variable table's names and causalities), and have the variables the
master's connections need. Each problem is one line; the command exits with their number. Data
far from what real cars have (`plausibility`) are warnings beside them, not problems.
"""
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, List, Sequence

from ..core.errors import FmuFileError, ScenarioError
from ..cosim.fmus import FmuInstance
from ..cosim.master import RECORD, connection_problems
from ..cosim.system import scenario_system
from ..fmu.build import conformance_problems, validation_problems
from ..results.runs import data_warnings
from ..scenarios.scenario import load_scenario

@dataclass
class FileCheck:
    path: Path
    problems: List[str] = field(default_factory=list)
    warnings: List[str] = field(default_factory=list)  # the car's data far from real cars' (not problems)

    @property
    def ok(self) -> bool:
        return not self.problems


def _fmu_problems(path: Path, model: str) -> List[str]:
    try:
        return validation_problems(path) + conformance_problems(path, model)
    except FmuFileError as error:
        return [str(error)]


def check_files(files: Sequence[Path], data_only: bool = False, **overrides) -> List[FileCheck]:
    """One `FileCheck` per scenario file, loaded with `overrides` (a coupling given on the command
    line is checked as the file's own would be: its events on the step's grid, ...); with
    `data_only` the scenario and its data files alone (no FMU file is opened: an editor's loop)."""
    results = []
    fmu_cache: Dict[tuple, List[str]] = {}
    for path in files:
        result = FileCheck(Path(path))
        results.append(result)
        try:
            scenario = load_scenario(path, require_fmus=not data_only, **overrides)
        except ScenarioError as error:
            result.problems.append(str(error))
            continue
        result.warnings += data_warnings(scenario)
        if data_only:
            continue
        system = scenario_system(scenario)
        for instance in system.instances:
            key = (instance.fmu, instance.model)
            if key not in fmu_cache:
                fmu_cache[key] = _fmu_problems(instance.fmu, instance.model)
            result.problems += [f"{instance.fmu.name}: {p}" for p in fmu_cache[key]]
        try:
            fmus = {i.name: FmuInstance(i.fmu, f"check-{i.name}") for i in system.instances}
        except FmuFileError as error:
            result.problems.append(str(error))
            continue
        result.problems += connection_problems(system, fmus, RECORD + scenario.record_variables,
                                               scenario.coupling.adaptive)
    return results


def check_text(results: Sequence[FileCheck]) -> str:
    lines = []
    for result in results:
        lines += [f"FAIL {result.path}: {p}" for p in result.problems] or [f"ok   {result.path}"]
        lines += [f"warn {result.path}: {w}" for w in result.warnings]
    total = sum(len(r.problems) for r in results)
    lines.append(f"{len(results)} scenario(s) checked, {total} problem(s)")
    return "\n".join(lines)


def check_json(results: Sequence[FileCheck]) -> dict:
    return {"files": [{"path": str(r.path), "ok": r.ok, "problems": r.problems, "warnings": r.warnings}
                      for r in results],
            "problems": sum(len(r.problems) for r in results)}
