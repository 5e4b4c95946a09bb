"""CI scenario regression: `hdtc regress` over every scenario, and the regeneration's file handling."""
import tomllib

from hdtc.scenarios.scenario import load_scenario
from hdtc.studies.regression import (expected_block, failures, load_unique, regress, regression_table,
                                     replace_expected, scenario_files)

from support import ROOT


def test_every_scenario_matches_its_expected_metrics(fmus):
    checks = regress(load_unique(scenario_files(ROOT / "scenarios")))
    assert failures(checks) == 0, regression_table(checks)
    assert len({c.scenario for c in checks}) >= 10


def test_regeneration_rewrites_only_the_expected_tables():
    source = scenario_files(ROOT / "scenarios")[0]
    scenario = load_scenario(source)
    metrics = {key: value * 2 for key, value in scenario.expected.metrics.items()}
    text = replace_expected(source.read_text(), expected_block(scenario, metrics, "test"))
    before = source.read_text().split("[expected]")[0].rstrip()
    assert text.startswith(before), "everything before [expected] is kept"
    assert text.count("[expected]") == 1 and text.count("[expected.metrics]") == 1
    assert tomllib.loads(text)["expected"]["metrics"] == metrics
