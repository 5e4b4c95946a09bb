"""The generated parts of the docs equal what their generators give now (they cannot drift)."""
import re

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


CITED_FILE = re.compile(r"(?<![\w/.:-])((?:[\w.-]+/)*[\w-]+\.md)\b")
WRITTEN = {"report.md"}  # a file the tool writes into a results folder, not one it cites


def test_every_cited_markdown_file_is_in_the_repository():
    """A Markdown file the docs, the code, the FMUs' descriptions or the tests name is a file of the
    repository (relative to the root, to docs/, or to the citing file), never a note a user does
    not have (the design notes the project was built from)."""
    missing = []
    for folder in ("docs", "harness", "fmu_src", "tests", "examples", "scenarios", "data", "bench"):
        for path in sorted((ROOT / folder).rglob("*")):
            if path.suffix not in (".md", ".py", ".toml") or not path.is_file():
                continue
            for number, line in enumerate(path.read_text().splitlines(), start=1):
                for cited in set(CITED_FILE.findall(line)) - WRITTEN:
                    if not any((base / cited).is_file() for base in (ROOT, ROOT / "docs", path.parent)):
                        missing.append(f"{path.relative_to(ROOT)}:{number}: {cited}")
    readme = (ROOT / "README.md").read_text()
    missing += [f"README.md: {cited}" for cited in set(CITED_FILE.findall(readme)) - WRITTEN
                if not (ROOT / cited).is_file()]
    assert missing == [], "citations of files that are not in the repository:\n" + "\n".join(missing)


def test_the_docs_command_names_its_blocks_and_refuses_others(tmp_path):
    """`hdtc docs --help` lists the blocks (the same as the generators'), and an unknown one is an
    error (exit 2) naming them, where it used to do nothing and exit 0."""
    from hdtc.cli import DOC_BLOCKS

    from support import hdtc_in_process

    assert DOC_BLOCKS == tuple(GENERATORS)
    code, _, stderr = hdtc_in_process(["docs", "--block", "nope"], tmp_path)
    assert code == 2 and "--block 'nope': no such block; the blocks are engine-variables" in stderr, stderr
