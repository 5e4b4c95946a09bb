"""Machine-readable output for CI: JUnit from `hdtc regress`, JSON from regress/check/sweep/match,
and the CI examples in examples/ci/, whose commands run here on a user's repository."""
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from junitparser import JUnitXml

from support import DATA, ROOT

HDTC_BIN = Path(sys.executable).parent
EXAMPLES = ROOT / "examples" / "ci"


def user_repository(folder: Path, cases=("fuel100_im1.5", "fuel50_im1.5")) -> Path:
    """A repository of the user's own: ./scenarios with copies of paper cases (data referred to
    by absolute path), as the CI examples expect."""
    scenarios = folder / "scenarios"
    scenarios.mkdir(parents=True)
    for case in cases:
        text = (ROOT / "scenarios" / "paper" / f"{case}.toml").read_text()
        (scenarios / f"{case}.toml").write_text(text.replace('"../../data/paper/powertrain.toml"',
                                                             f'"{DATA / "powertrain.toml"}"'))
    return folder


def run_example_script(repository: Path):
    environment = {**os.environ, "PATH": f"{HDTC_BIN}{os.pathsep}{os.environ['PATH']}"}
    return subprocess.run(["bash", str(EXAMPLES / "regress.sh"), "results"], cwd=repository, env=environment,
                          capture_output=True, text=True, timeout=600)


def test_the_ci_examples_call_the_script_this_test_runs():
    github = yaml.safe_load((EXAMPLES / "github-actions.yml").read_text())
    steps = " ".join(step.get("run", "") for step in github["jobs"]["regress"]["steps"])
    assert "examples/ci/regress.sh results" in steps and "make -C .hdtc fmus" in steps
    assert any("junit" in json.dumps(step) for step in github["jobs"]["regress"]["steps"])
    gitlab = yaml.safe_load((EXAMPLES / "gitlab-ci.yml").read_text())
    script = " ".join(gitlab["hdtc-regress"]["script"])
    assert "examples/ci/regress.sh results" in script and "make -C .hdtc fmus" in script
    assert gitlab["hdtc-regress"]["artifacts"]["reports"]["junit"] == "results/junit.xml"


def test_the_example_regression_passes_and_reports_junit(fmus, tmp_path):
    repository = user_repository(tmp_path / "repo")
    completed = run_example_script(repository)
    assert completed.returncode == 0, completed.stdout + completed.stderr
    checks = 2 * 15  # two scenarios, each with its 7 paper metrics and 8 road-test figures
    assert f"{checks} of {checks} checks passed" in completed.stdout
    results = repository / "results"
    xml = JUnitXml.fromfile(str(results / "junit.xml"))
    suites = {suite.name: suite for suite in xml}
    assert set(suites) == {"fuel100_im1.5", "fuel50_im1.5"}
    cases = [case for suite in xml for case in suite]
    assert len(cases) == checks and all(case.is_passed for case in cases)
    assert json.loads((results / "check.json").read_text())["problems"] == 0
    assert json.loads((results / "regress.json").read_text())["failures"] == 0
    assert (results / "runs" / "fuel100_im1.5" / "cosimulation" / "report.md").is_file()


def test_a_failing_metric_is_a_junit_failure_with_expected_got_and_tolerance(fmus, tmp_path):
    repository = user_repository(tmp_path / "repo", cases=("fuel100_im1.5",))
    path = repository / "scenarios" / "fuel100_im1.5.toml"
    head, expected = path.read_text().split("[expected.metrics]")
    line = next(l for l in expected.splitlines() if l.startswith("max_speed = "))
    path.write_text(head + "[expected.metrics]" + expected.replace(line, "max_speed = 40.0"))
    completed = run_example_script(repository)
    assert completed.returncode == 1, completed.stdout + completed.stderr
    assert "FAIL fuel100_im1.5 max_speed" in completed.stdout
    xml = JUnitXml.fromfile(str(repository / "results" / "junit.xml"))
    failed = [case for suite in xml for case in suite if not case.is_passed]
    assert [case.name for case in failed] == ["max_speed"]
    message = failed[0].result[0].message
    assert "expected 40, got 42.36" in message and "tolerance 1.0e-03" in message


def hdtc_json(*arguments, cwd=ROOT):
    completed = subprocess.run([sys.executable, "-m", "hdtc", *map(str, arguments)], capture_output=True,
                               text=True, timeout=600, cwd=cwd)
    assert completed.returncode in (0, 1), completed.stderr
    return json.loads(completed.stdout)


def test_json_of_check_and_match(fmus, tmp_path):
    check = hdtc_json("check", "--json", ROOT / "scenarios" / "tip_in.toml")
    assert check["problems"] == 0 and check["files"][0]["ok"] is True
    match = hdtc_json("match", "--json", "--fraction", "0.8", "--out", tmp_path)
    assert match["matched"][0]["reducer_ratio"] == pytest.approx(0.5632, abs=1e-4)
    assert Path(match["chart"]).is_file()


def test_check_and_regress_without_arguments_look_in_the_working_folder(fmus, tmp_path):
    repository = user_repository(tmp_path / "repo", cases=("fuel100_im1.5",))
    check = hdtc_json("check", "--json", cwd=repository)
    assert [Path(f["path"]).name for f in check["files"]] == ["fuel100_im1.5.toml"]
    empty = tmp_path / "empty"
    empty.mkdir()
    completed = subprocess.run([sys.executable, "-m", "hdtc", "regress"], capture_output=True, text=True,
                               timeout=60, cwd=empty)
    assert completed.returncode == 2 and "no folder" in completed.stderr and "scenarios" in completed.stderr


def test_sweep_json_summary(fmus, tmp_path):
    sweep = tmp_path / "two.toml"
    sweep.write_text(f'[sweep]\nname = "two"\nscenario = "{ROOT / "scenarios" / "paper" / "fuel100_im1.5.toml"}"\n'
                     'method = "list"\nplots = ["time_0_100_kmh"]\n[parameters.reducer_ratio]\nvalues = [0.35, 0.4]\n')
    summary = hdtc_json("sweep", sweep, "--json", "--workers", "1", "--out", tmp_path / "out")
    assert (summary["name"], summary["points"], summary["failed"]) == ("two", 2, 0)
    assert Path(summary["files"]["parquet"]).is_file() and summary["failures"] == []
    assert [Path(p).name for p in summary["files"]["plots"]] == ["two_reducer_ratio.png"]
    import pyarrow.parquet as pq

    table = pq.read_table(summary["files"]["parquet"]).to_pylist()
    assert [row["reducer_ratio"] for row in table] == [0.35, 0.4]
    assert all(20.0 < row["time_0_100_kmh"] < 200.0 for row in table), "the road-test figures are columns"
