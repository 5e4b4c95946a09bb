"""Scenario regression: every scenario against its expected metrics, and their regeneration.

Expected metrics come from the monolithic reference (`hdtc regen`, never run by CI); `hdtc
regress` co-simulates each scenario and compares. A metric passes when
|got − expected| ≤ tolerance · |expected| (absolute tolerance where the expected value is 0).
A scenario with nothing to compare, or whose run stops on an error, fails. The outcome is one
`Check` per scenario and metric, which the text table, `--json` and `--junit` all report.
"""
import datetime
import math
import re
import tempfile
import tomllib
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import List, Optional, Sequence
from xml.etree import ElementTree

from hdtc_physics.outputs import METRIC_KEYS
from hdtc_physics.tomlfile import read_toml

from ..core.errors import OutputError, ScenarioError, SimulationError
from ..core.files import atomic_write, file_mode, inside
from ..core.project import ROOT
from ..core.tables import text_table
from ..results.runs import cosimulate, solve
from ..scenarios.scenario import DEFAULT_RELATIVE_TOLERANCE, Scenario, load_scenario

NOT_SCENARIOS = ("sweep", "optimize")  # files of these kinds live beside scenarios


def scenario_files(folder: Path) -> List[Path]:
    """The scenario files under `folder` (sweep and optimisation files left out)."""
    if not folder.is_dir():
        raise ScenarioError(f"no scenario files given and no folder {folder} to look in")
    found = []
    for path in sorted(folder.rglob("*.toml")):
        try:
            document = read_toml(path, ScenarioError, "scenario file")
        except ScenarioError:
            found.append(path)  # broken: loading it reports why
            continue
        if "scenario" in document or not any(kind in document for kind in NOT_SCENARIOS):
            found.append(path)
    return found


def load_unique(files: Sequence[Path], **options) -> List[Scenario]:
    """Load every scenario before anything runs; two with one name are refused (they would share
    a results folder and a test case name)."""
    scenarios, names = [], {}
    for path in files:
        scenario = load_scenario(path, **options)
        if scenario.name in names:
            raise ScenarioError(f"{scenario.path}: [scenario] name = {scenario.name!r} is also the name of "
                                f"{names[scenario.name]}; scenarios run together need distinct names")
        names[scenario.name] = scenario.path
        scenarios.append(scenario)
    return scenarios


@dataclass(frozen=True)
class Check:
    """One comparison: a metric of a scenario, or the scenario itself where it could not be compared."""

    scenario: str
    metric: str  # "(run)" where the run failed, "(expected)" where nothing is expected
    expected: Optional[float]
    got: Optional[float]
    error: Optional[float]
    tolerance: Optional[float]
    passed: bool
    message: str
    wall_time: float = 0.0


def _number(value) -> Optional[float]:
    return None if value is None or not math.isfinite(value) else float(value)


def compare(scenario: Scenario, metrics: dict) -> List[Check]:
    """One check per expected metric."""
    checks = []
    for key, expected in scenario.expected.metrics.items():
        tolerance = scenario.expected.tolerances[key]
        got = _number(metrics.get(key))
        if got is None:
            checks.append(Check(scenario.name, key, expected, None, None, tolerance, False,
                                f"{key}: expected {expected:.6g}, the run gave no value"))
            continue
        error = abs(got - expected) / abs(expected) if expected != 0.0 else abs(got)
        passed = error <= tolerance
        checks.append(Check(scenario.name, key, expected, got, error, tolerance, passed,
                            f"{key}: expected {expected:.6g}, got {got:.6g}, relative error {error:.2e} "
                            f"{'<=' if passed else '>'} tolerance {tolerance:.1e}"))
    return checks


def regress(scenarios: Sequence[Scenario], progress: bool = False, log=None, results: Optional[Path] = None,
            plots: bool = True) -> List[Check]:
    """Co-simulate each scenario and compare with its expectations; with `results`, each run's
    folder is written there too (results/<scenario>/cosimulation)."""
    checks: List[Check] = []
    folders = {s.name: inside(results, s.name, "cosimulation") for s in scenarios} if results else {}
    for scenario in scenarios:
        if scenario.expected is None or not scenario.expected.metrics:
            checks.append(Check(scenario.name, "(expected)", None, None, None, None, False,
                                f"no [expected] metrics to compare with (write them with `hdtc regen {scenario.path}`)"))
            continue
        if log:
            log(f"  {scenario.name}: co-simulating ...")
        run = cosimulate(scenario, progress=progress)
        if results:
            run.save(folders[scenario.name], plots=plots)
        if not run.complete:
            checks.append(Check(scenario.name, "(run)", None, None, None, None, False,
                                f"the run stopped: {run.error}", run.wall_time))
            continue
        share = run.wall_time / max(len(scenario.expected.metrics), 1)
        checks += [Check(**{**asdict(check), "wall_time": share}) for check in compare(scenario, run.metrics)]
    return checks


def failures(checks: Sequence[Check]) -> int:
    return sum(not check.passed for check in checks)


def regression_table(checks: Sequence[Check]) -> str:
    def cell(value, spec):
        return "-" if value is None else format(value, spec)

    rows = [[c.scenario, c.metric, cell(c.expected, ".6g"), cell(c.got, ".6g"), cell(c.error, ".2e"),
             cell(c.tolerance, ".1e"), "ok" if c.passed else f"FAIL{'' if c.error is not None else ': ' + c.message}"]
            for c in checks]
    table = text_table(["scenario", "metric", "expected", "got", "error", "tolerance", "result"], rows)
    return f"{table}\n{failures(checks)} failure(s)"


def regression_json(checks: Sequence[Check]) -> dict:
    return {"checks": [asdict(c) for c in checks], "failures": failures(checks), "total": len(checks)}


def junit_xml(checks: Sequence[Check]) -> bytes:
    """JUnit XML: one test suite per scenario, one test case per metric (expected, got and
    tolerance in the failure message), as CI test reporters and junitparser read it."""
    root = ElementTree.Element("testsuites", name="hdtc regress", tests=str(len(checks)),
                               failures=str(failures(checks)))
    for scenario in dict.fromkeys(c.scenario for c in checks):
        mine = [c for c in checks if c.scenario == scenario]
        suite = ElementTree.SubElement(root, "testsuite", name=scenario, tests=str(len(mine)),
                                       failures=str(failures(mine)), errors="0", skipped="0",
                                       time=f"{sum(c.wall_time for c in mine):.3f}")
        for check in mine:
            case = ElementTree.SubElement(suite, "testcase", name=check.metric, classname=f"hdtc.regress.{scenario}",
                                          time=f"{check.wall_time:.3f}")
            if not check.passed:
                failure = ElementTree.SubElement(case, "failure", message=check.message, type="regression")
                failure.text = check.message
            else:
                ElementTree.SubElement(case, "system-out").text = check.message
    ElementTree.indent(root)
    return ElementTree.tostring(root, encoding="utf-8", xml_declaration=True)


# -- regeneration -------------------------------------------------------------------------------------
def expected_block(scenario: Scenario, metrics: dict, source: str) -> str:
    tolerances = scenario.expected.tolerances if scenario.expected else {}
    lines = [
        "[expected]",
        f'source = "{source}"',
        f"relative_tolerance = {DEFAULT_RELATIVE_TOLERANCE!r}",
        "",
        "[expected.metrics]",
    ]
    lines += [f"{key} = {float(metrics[key])!r}" for key in METRIC_KEYS if _number(metrics.get(key)) is not None]
    special = {k: v for k, v in tolerances.items() if v != DEFAULT_RELATIVE_TOLERANCE}
    if special:
        lines += ["", "[expected.tolerances]"] + [f"{k} = {v!r}" for k, v in special.items()]
    return "\n".join(lines) + "\n"


_HEADER = re.compile(r"^\s*\[\[?\s*([A-Za-z0-9_.\"-]+)\s*\]\]?\s*(#.*)?$")


def replace_expected(text: str, block: str, path: Path = Path("scenario")) -> str:
    """The TOML text with its [expected] tables replaced by `block` (appended at the end)."""
    return without_expected(text, path) + "\n" + block


def without_expected(text: str, path: Path) -> str:
    """The TOML text without its [expected] tables. Expected values written another way (an
    inline `expected = {...}`, dotted keys) are refused: those lines cannot be rewritten
    without touching the rest of the file."""
    kept, skipping = [], False
    for line in text.splitlines():
        match = _HEADER.match(line)
        if match:
            skipping = match.group(1).split(".")[0] == "expected"
        if not skipping:
            kept.append(line)
    while kept and not kept[-1].strip():
        kept.pop()
    remainder = "\n".join(kept) + "\n"
    try:
        inline = "expected" in tomllib.loads(remainder.lstrip("\ufeff"))
    except tomllib.TOMLDecodeError:
        inline = False  # not this function's to report: the rewritten file is loaded and checked next
    if inline:
        raise ScenarioError(f"{path}: its expected values are not in an [expected] table (an inline "
                            "`expected = {...}` or dotted `expected.` keys): move them into [expected] and "
                            "[expected.metrics] tables, which regen rewrites; the file is unchanged")
    return remainder


def _checked_rewrite(path: Path, text: str) -> None:
    """Replace the scenario file with `text` only once `text` loads as a valid scenario (checked
    as a file in the same folder, where its relative paths resolve the same way)."""
    try:
        handle = tempfile.NamedTemporaryFile("w", dir=path.parent, prefix=f".{path.stem}.", suffix=".toml",
                                             delete=False)
    except OSError as error:
        raise OutputError(f"cannot write beside {path}: {error.strerror or error}") from None
    candidate = Path(handle.name)
    try:
        with handle:
            handle.write(text)
        try:
            load_scenario(candidate)
        except ScenarioError as error:  # name the user's file, not the temporary one
            raise ScenarioError(f"{str(error).replace(str(candidate), str(path))}; {path} is unchanged") from None
        candidate.chmod(file_mode())
        atomic_write(path, text.encode())
    finally:
        candidate.unlink(missing_ok=True)


def regenerate(scenario: Scenario, out=print) -> dict:
    """Solve the scenario with the monolithic reference and write its [expected] metrics."""
    path = scenario.path
    try:
        raw = path.read_bytes()
        text = raw.decode("utf-8")
    except (OSError, UnicodeDecodeError) as error:
        raise ScenarioError(f"{path}: cannot read the scenario file: {error}") from None
    crlf = b"\r\n" in raw  # the file keeps its line endings
    kept = without_expected(text.replace("\r\n", "\n"), path)  # refused before the solve if it cannot be done
    run = solve(scenario)
    if not run.complete:
        raise SimulationError("reference", run.simulated_time, "solve", 3,
                              [f"{run.error}; {path} is unchanged"])
    if not run.steady_state_reached and scenario.run.stop_on_steady_state:
        out(f"{scenario.name}: warning: the reference did not reach steady state by {scenario.run.max_time:g} s")
    today = datetime.date.today().isoformat()
    command = f"`hdtc regen {path.relative_to(ROOT)}`, " if path.is_relative_to(ROOT) else ""
    source = f"monolithic reference (scipy LSODA, rtol 1e-10), {command}{today}"
    rewritten = kept + "\n" + expected_block(scenario, run.metrics, source)
    _checked_rewrite(path, rewritten.replace("\n", "\r\n") if crlf else rewritten)
    out(f"{path}: expected metrics regenerated ({run.simulated_time:.1f} s simulated)")
    return run.metrics
