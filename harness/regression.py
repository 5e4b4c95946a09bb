"""Scenario regression: every scenario against its expected metrics, and their regeneration.

Expected metrics come from the monolithic reference (`hdtc regen`, never run by CI); `hdtc
regress` co-simulates each scenario and compares. A metric passes when
|got − expected| ≤ tolerance · |expected| (absolute tolerance where the expected value is 0).
"""
import datetime
import re
from pathlib import Path
from typing import List, Tuple

from hdtc_physics.metrics import METRIC_KEYS

from .report import text_table
from .results import atomic_write
from .runs import cosimulate, solve
from .scenario import DEFAULT_RELATIVE_TOLERANCE, ROOT, Scenario, load_scenario

SCENARIO_FOLDER = ROOT / "scenarios"


def all_scenario_files(folder: Path = SCENARIO_FOLDER) -> List[Path]:
    return sorted(p for p in folder.rglob("*.toml") if "sweeps" not in p.relative_to(folder).parts)


def compare(scenario: Scenario, metrics: dict) -> List[Tuple[str, float, float, float, float, bool]]:
    """(metric, expected, got, error, tolerance, passed) for each expected metric."""
    rows = []
    for key, expected in scenario.expected.metrics.items():
        tolerance = scenario.expected.tolerances[key]
        got = metrics.get(key)
        if got is None:
            rows.append((key, expected, float("nan"), float("nan"), tolerance, False))
            continue
        error = abs(got - expected) / abs(expected) if expected != 0.0 else abs(got)
        rows.append((key, expected, got, error, tolerance, error <= tolerance))
    return rows


def regress(files: List[Path], out=print, progress: bool = False) -> int:
    """Co-simulate each scenario and compare with its expectations; returns the number of failures."""
    table, failures = [], 0
    for path in files:
        scenario = load_scenario(path)
        if scenario.expected is None:
            out(f"{scenario.name}: no [expected] metrics, skipped (generate them with `hdtc regen {path}`)")
            continue
        record = cosimulate(scenario, progress=progress)
        if not record.complete:
            failures += 1
            table.append([scenario.name, "(run)", "-", "-", "-", "-", f"FAIL: {record.error}"])
            continue
        for key, expected, got, error, tolerance, passed in compare(scenario, record.metrics):
            failures += not passed
            table.append([scenario.name, key, f"{expected:.6g}", f"{got:.6g}", f"{error:.2e}",
                          f"{tolerance:.1e}", "ok" if passed else "FAIL"])
    out(text_table(["scenario", "metric", "expected", "got", "error", "tolerance", "result"], table))
    out(f"{failures} failure(s)")
    return failures


def expected_block(scenario: Scenario, metrics: dict, source: str) -> str:
    tolerances = scenario.expected.tolerances if scenario.expected else {}
    lines = [
        "[expected]",
        f'source = "{source}"',
        f"relative_tolerance = {DEFAULT_RELATIVE_TOLERANCE!r}",
        "",
        "[expected.metrics]",
    ]
    lines += [f"{key} = {float(metrics[key])!r}" for key in METRIC_KEYS if metrics.get(key) is not None]
    special = {k: v for k, v in tolerances.items() if v != DEFAULT_RELATIVE_TOLERANCE}
    if special:
        lines += ["", "[expected.tolerances]"] + [f"{k} = {v!r}" for k, v in special.items()]
    return "\n".join(lines) + "\n"


_HEADER = re.compile(r"^\s*\[\[?\s*([A-Za-z0-9_.\"-]+)\s*\]\]?\s*(#.*)?$")


def replace_expected(text: str, block: str) -> str:
    """The TOML text with its [expected] tables replaced by `block` (appended at the end)."""
    kept, skipping = [], False
    for line in text.splitlines():
        match = _HEADER.match(line)
        if match:
            skipping = match.group(1).split(".")[0] == "expected"
        if not skipping:
            kept.append(line)
    while kept and not kept[-1].strip():
        kept.pop()
    return "\n".join(kept) + "\n\n" + block


def regenerate(path: Path, out=print) -> dict:
    """Solve the scenario with the monolithic reference and write its [expected] metrics."""
    scenario = load_scenario(path)
    record = solve(scenario)
    if not record.steady_state_reached and scenario.run.stop_on_steady_state:
        out(f"{scenario.name}: warning: the reference did not reach steady state by {scenario.run.max_time:g} s")
    today = datetime.date.today().isoformat()
    source = (f"monolithic reference (scipy LSODA, rtol 1e-10), `hdtc regen {path.relative_to(ROOT)}`, {today}"
              if path.is_relative_to(ROOT) else f"monolithic reference (scipy LSODA, rtol 1e-10), {today}")
    atomic_write(path, replace_expected(path.read_text(), expected_block(scenario, record.metrics, source)).encode())
    load_scenario(path)  # the rewritten file must still be a valid scenario
    out(f"{path}: expected metrics regenerated ({record.simulated_time:.1f} s simulated)")
    return record.metrics
