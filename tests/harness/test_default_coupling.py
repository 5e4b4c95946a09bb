"""Error-controlled co-simulation is the default of every command and of the API (docs/coupling.md,
"The default"); fixed steps are what a scenario or a command asks for, and a fixed-step run says
when its coupling error estimate exceeds the tolerance."""
import json

import pytest

import hdtc
from hdtc.scenarios.scenario import DEFAULT_TOLERANCE, load_scenario
from hdtc_physics.outputs import METRIC_KEYS, SHIFT_METRIC_KEYS

from support import ROOT, SHORT, hdtc_in_process, relative_error, run_warnings

PAPER = ROOT / "scenarios" / "paper" / "fuel100_im1.5.toml"


def with_coupling(folder, table: str):
    path = folder / "short.toml"
    path.write_text(SHORT + table)
    return path


@pytest.mark.parametrize("table, adaptive", [
    ("", True),
    ("[coupling]\ncommunication_step = 0.1\n", False),
    ("[coupling]\ncommunication_step = 0.1\ntolerance = 1e-3\n", True),
    ("[coupling]\nscheme = \"gauss-seidel\"\n", False),
    ("[coupling]\nstep_control = \"fixed\"\n", False),
], ids=["no table", "a step alone", "a step and a tolerance", "a scheme without the estimate", "fixed by name"])
def test_a_scenario_steps_under_error_control_unless_it_asks_for_fixed_steps(tmp_path, table, adaptive):
    coupling = load_scenario(with_coupling(tmp_path, table), require_fmus=False).coupling
    assert coupling.adaptive is adaptive, coupling
    if adaptive and "tolerance" not in table:
        assert coupling.tolerance == DEFAULT_TOLERANCE == 1e-4


@pytest.mark.parametrize("overrides, adaptive", [({}, True), ({"communication_step": 0.05}, False),
                                                 ({"tolerance": 1e-3}, True), ({"scheme": "jacobi"}, False),
                                                 ({"reducer_ratio": 0.4}, True)],
                         ids=["none", "--step", "--tolerance", "--scheme jacobi", "a sweep's point"])
def test_overrides_keep_the_default_unless_they_name_the_coupling(overrides, adaptive):
    """The command line's --step/--tolerance/--scheme and the parameters a sweep or an optimisation
    varies are overrides of the same loading."""
    assert load_scenario(PAPER, require_fmus=False, **overrides).coupling.adaptive is adaptive


def test_run_and_the_api_default_to_error_controlled_steps(fmus, tmp_path):
    code, stdout, stderr = hdtc_in_process(["run", with_coupling(tmp_path, ""), "--json", "--no-plots",
                                            "--out", tmp_path / "o"], tmp_path)
    assert code == 0, stderr
    [summary] = json.loads(stdout)
    assert (summary["step_control"], summary["tolerance"]) == ("adaptive", 1e-4)
    assert 0.0 < summary["coupling_error_estimate"] <= 1e-4, "each step within the tolerance, so their mean"
    run = hdtc.cosimulate(with_coupling(tmp_path, ""))
    assert run.summary()["step_control"] == "adaptive" and run.rejected_steps is not None


def test_paper_and_regress_default_to_error_controlled_steps(fmus, tmp_path):
    code, stdout, stderr = hdtc_in_process(["regress", PAPER, "--quiet", "--no-plots", "--out", tmp_path / "r"],
                                           tmp_path)
    assert code == 0, stderr
    metrics = json.loads((tmp_path / "r" / "fuel100_im1.5" / "cosimulation" / "metrics.json").read_text())
    assert metrics["step_control"] == "adaptive"
    code, stdout, stderr = hdtc_in_process(["regress", PAPER, "--quiet", "--step", "0.05", "--no-plots", "--out",
                                            tmp_path / "f"], tmp_path)
    assert code == 0, stderr
    metrics = json.loads((tmp_path / "f" / "fuel100_im1.5" / "cosimulation" / "metrics.json").read_text())
    assert (metrics["step_control"], metrics["communication_step"]) == ("fixed", 0.05), "regress takes --step"


def test_check_takes_the_coupling_of_the_command_line(fmus, tmp_path):
    code, _, stderr = hdtc_in_process(["check", ROOT / "scenarios" / "tip_in.toml", "--step", "0.07"], tmp_path)
    assert code == 1 and "is not on the communication grid of step 0.07 s" in stderr + _, stderr
    code, _, stderr = hdtc_in_process(["check", ROOT / "scenarios" / "tip_in.toml"], tmp_path)
    assert code == 0, stderr


def test_the_notebook_uses_the_defaults():
    """The example notebook shows the product as it comes: no coupling chosen for it."""
    cells = json.loads((ROOT / "examples" / "paper.ipynb").read_text())["cells"]
    code = "".join("".join(c["source"]) for c in cells if c["cell_type"] == "code")
    assert "communication_step" not in code and "tolerance=" not in code


def test_a_fixed_step_run_warns_where_its_coupling_error_exceeds_the_tolerance(fmus, tmp_path):
    """The paper case at 0.05 s estimates about 1.7e-6 (its figures are within 1.4e-5): no warning;
    the kick-down from a locked cruise at 0.05 s estimates 1.9e-4, above the 1e-4 an error-controlled
    run holds: one warning line, and the estimate in metrics.json."""
    code, stdout, stderr = hdtc_in_process(["run", PAPER, "--step", "0.05", "--json", "--no-plots", "--out",
                                            tmp_path / "p"], tmp_path)
    assert code == 0 and stderr == "", stderr
    [paper] = json.loads(stdout)
    assert 0.0 < paper["coupling_error_estimate"] < 1e-5, paper["coupling_error_estimate"]
    locked = ROOT / "scenarios" / "automatic" / "kick_down_lockup.toml"
    code, stdout, stderr = hdtc_in_process(["run", locked, "--step", "0.05", "--json", "--no-plots", "--out",
                                            tmp_path / "k"], tmp_path)
    assert code == 0, stderr
    [run] = json.loads(stdout)
    assert run["coupling_error_estimate"] > 1e-4, run["coupling_error_estimate"]
    # and the second warning: a shift synchronises between its steps
    [warning, extrapolated] = run_warnings(stderr)
    assert "the fixed 0.05 s communication steps miss the turbine torque by" in warning, warning
    assert "synchronises between the fixed 0.05 s steps" in extrapolated, extrapolated


def test_the_default_holds_the_tolerance_on_a_car_that_is_not_the_papers(fmus):
    """The five-speed sedan (examples/, realistic inertias, shifts, lock-up, tip-ins, a lift-off, a
    6 % hill) at the defaults: every figure within 1e-4 of the reference but the inertia phases'
    peaks, within 3e-4 (measured: D_max 2.0e-5, the 36 ms 1-2 upshift's peak 1.3e-4)."""
    path = ROOT / "examples" / "sedan_five_speed.toml"
    run, reference = hdtc.cosimulate(path), hdtc.reference(path)
    assert run.complete, run.error
    assert run.metrics["max_grade_percent_exact"] is None, "D_max 1.77 > sqrt(1 + f^2): no grade, and no NaN"
    assert any(w.startswith("u_max (exact) is null: D_max = 1.768 exceeds sqrt(1 + f^2) = 1.00007") for w in run.warnings), \
        run.warnings
    for key in METRIC_KEYS + ("final_speed", "locked_time_share"):
        if reference.metrics[key] is None:
            assert run.metrics[key] is None, key
            continue
        error = relative_error(run.metrics[key], reference.metrics[key])
        target = 3e-4 if key in SHIFT_METRIC_KEYS else 1e-4
        assert error < target, f"{key}: {run.metrics[key]!r} against the reference's {reference.metrics[key]!r} ({error:.1e})"


def test_regen_then_regress_passes_on_the_sedan_at_the_defaults(fmus, tmp_path):
    """The round trip a user makes for a car of their own: `hdtc regen` writes the expected metrics
    with the reference, `hdtc regress` then passes with the defaults (every figure within the
    1e-3 that regen writes)."""
    source = ROOT / "examples" / "sedan_five_speed.toml"
    scenario = tmp_path / "sedan.toml"
    text = source.read_text().split("[expected]")[0]
    scenario.write_text(text.replace('"../data/sedan/', f'"{(ROOT / "data" / "sedan").as_posix()}/'))
    code, _, stderr = hdtc_in_process(["regen", str(scenario)], tmp_path)
    assert code == 0, stderr
    assert "[expected.metrics]" in scenario.read_text()
    code, stdout, stderr = hdtc_in_process(["regress", str(scenario), "--no-plots"], tmp_path)
    assert code == 0, stdout + stderr
    assert "FAIL" not in stdout, stdout


def test_an_adaptive_run_has_a_sample_at_each_synchronisation(fmus):
    """The step in which a shift synchronises is retaken to end 1e-9 s after it: two_speed's D_max
    in gear, gear 2's value at the synchronisation, then agrees with the reference within 5e-5
    (measured 1.1e-5; it was 6.3e-5 when extrapolated from the samples after it)."""
    path = ROOT / "scenarios" / "automatic" / "two_speed.toml"
    run, reference = hdtc.cosimulate(path), hdtc.reference(path)
    time, tied = run.series["time"].to_numpy(), run.series["shift_in_progress"].to_numpy() == 0.0
    [shift] = run.shifts
    sync = shift["time"] + shift["duration"]
    after = time[(time > sync) & tied]
    assert after[0] - sync == pytest.approx(1e-9, abs=1e-10), f"first tied sample {after[0] - sync:.3g} s after it"
    error = relative_error(run.metrics["dynamic_factor_max"], reference.metrics["dynamic_factor_max"])
    assert error < 5e-5, f"D_max in gear {run.metrics['dynamic_factor_max']!r} against {reference.metrics['dynamic_factor_max']!r}"
    assert run.metrics["time_at_dynamic_factor_max"] == pytest.approx(sync, abs=1e-6)
