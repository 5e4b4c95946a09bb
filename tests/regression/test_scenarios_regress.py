"""CI scenario regression: `hdtc regress` over every scenario, and the regeneration's file handling."""
import tomllib

from harness.regression import all_scenario_files, expected_block, regress, replace_expected
from harness.scenario import load_scenario


def test_every_scenario_matches_its_expected_metrics(fmus):
    lines = []
    failures = regress(all_scenario_files(), out=lines.append)
    assert failures == 0, "\n".join(lines)


def test_regeneration_rewrites_only_the_expected_tables():
    source = all_scenario_files()[0]
    scenario = load_scenario(source)
    metrics = {key: value * 2 for key, value in scenario.expected.metrics.items()}
    text = replace_expected(source.read_text(), expected_block(scenario, metrics, "test"))
    before = source.read_text().split("[expected]")[0].rstrip()
    assert text.startswith(before), "everything before [expected] is kept"
    assert text.count("[expected]") == 1 and text.count("[expected.metrics]") == 1
    assert tomllib.loads(text)["expected"]["metrics"] == metrics
