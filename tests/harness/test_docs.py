"""The generated parts of the docs equal what their generators give now (they cannot drift)."""
import pytest

from hdtc.docs import DOCS, GENERATORS, generated_blocks
from hdtc.studies.paper import PAPER_CASES

from support import ROOT


@pytest.mark.parametrize("name, page", [("engine-variables", "fmus.md"), ("vehicle-variables", "fmus.md"),
                                        ("shift-control-variables", "fmus.md"),
                                        ("parameter-ranges", "data-files.md")])
def test_variable_tables_are_current(name, page):
    blocks = generated_blocks(DOCS / page)
    assert blocks[name].strip() == GENERATORS[name]().strip(), f"run `hdtc docs` to update docs/{page} ({name})"


def test_paper_table_holds_the_current_reference_numbers(fmus):
    """The reference columns of docs/paper-comparison.md match a fresh solve (co-sim columns
    too: they are deterministic); regenerate with `hdtc docs --block paper-table`."""
    committed = generated_blocks(DOCS / "paper-comparison.md")["paper-table"]
    assert committed.strip() == GENERATORS["paper-table"]().strip()
    for case in PAPER_CASES:
        assert f"| {case} |" in committed


def test_road_test_tables_are_current(fmus):
    """docs/vehicle-tests.md: the paper cases' road-test figures (fresh runs) and the matched
    reducer beside the paper's (the scenarios' expected values); `hdtc docs` regenerates them."""
    blocks = generated_blocks(DOCS / "vehicle-tests.md")
    for name in ("road-test-table", "matched-table"):
        assert blocks[name].strip() == GENERATORS[name]().strip(), f"run `hdtc docs --block {name}`"


def test_readme_and_ci_run_the_same_test_command():
    readme = (ROOT / "README.md").read_text()
    assert "make run" in readme and "make test" in readme
    assert "make test" in (ROOT / ".ci" / "run").read_text()
