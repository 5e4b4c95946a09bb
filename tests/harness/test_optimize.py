"""`hdtc optimize` (docs/optimize.md): Optuna finds a known optimum, beats a grid on the example,
resumes after a kill, records failed points, refuses bad files naming the field and changed
journals naming the line, and keeps the previous results whole when interrupted."""
import json
import os
import signal
import subprocess
import sys

import pytest

from hdtc import api
from hdtc.core.errors import ScenarioError
from hdtc.results.runs import solve
from hdtc.scenarios.scenario import load_scenario
from hdtc.studies import optimize
from hdtc.studies.journal import journal_names, read_journal
from hdtc.studies.optimize import OUTPUT_SUFFIXES, fieldnames, load_optimization, run_optimization
from hdtc.studies.sweep import load_sweep, run_sweep, sweepable

from support import (ROOT, hdtc_in_process, kill_when_journaled, relative_error, rewrite_journal, signal_when,
                     visible_files)

BASE = ROOT / "scenarios" / "paper" / "fuel100_im1.5.toml"
EXAMPLE = ROOT / "scenarios" / "optimize" / "quickest_0_100.toml"


def stand_in(scenario_path, index, point, solver):
    """A smooth stand-in for a run: 0-100 km/h time with its minimum 30 s at i_r = 0.5, D = 0.115 m;
    top speed 40 + 100 (0.55 − i_r) m/s; no solution above i_r = 0.65."""
    ratio, diameter = point["reducer_ratio"], point["active_diameter"]
    row = {"point": index, "key": "", **point, "worker": os.getpid(), "wall_time": 0.0, "simulated_time": 0.0,
           "steady_state_reached": True}
    if ratio > 0.65:
        return {**row, "status": "failed", "error": "the stand-in has no solution there"}
    return {**row, "status": "ok", "error": "", "time_0_100_kmh": 30.0 + 100.0 * (ratio - 0.5) ** 2
            + 1e4 * (diameter - 0.115) ** 2, "max_speed": 40.0 + 100.0 * (0.55 - ratio)}


def failing(scenario_path, index, point, solver):
    """A stand-in whose every trial fails: trial 1 for one reason, the others for another."""
    return {"point": index, **point, "status": "failed",
            "error": "the FMU stopped" if index == 1 else "the stand-in has no solution there"}


@pytest.fixture(autouse=True)
def _stand_in_by_value():
    """The Dask workers get the stand-in by value (this test module is not importable there)."""
    import cloudpickle

    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    yield
    cloudpickle.unregister_pickle_by_value(sys.modules[__name__])


def optimization_file(tmp_path, body="", name="probe", sampler="tpe", solver="reference", trials=40):
    path = tmp_path / f"{name}.toml"
    path.write_text(f'[optimize]\nname = "{name}"\nscenario = "{BASE}"\nobjective = "time_0_100_kmh"\n'
                    f'constraints = ["max_speed >= 40"]\ntrials = {trials}\nseed = 3\nsampler = "{sampler}"\n'
                    f'solver = "{solver}"\n{body}'
                    '[variables.reducer_ratio]\nlower = 0.30\nupper = 0.70\n'
                    '[variables.active_diameter]\nlower = 0.10\nupper = 0.13\n')
    return path


@pytest.mark.parametrize("sampler", ["tpe", "cmaes"])
def test_the_optimiser_finds_a_known_optimum(tmp_path, sampler):
    """40 trials on 2 workers find the stand-in's minimum (30 s at 0.5, 0.115) to within 10 % of each
    range and 0.5 s; the failing region's trials are recorded with their message, not fatal."""
    optimization = load_optimization(optimization_file(tmp_path, sampler=sampler))
    result = run_optimization(optimization, tmp_path / "out", workers=2, progress=False, plots=False,
                              evaluate=stand_in)
    assert len(result.rows) == 40 and [r["point"] for r in result.rows] == list(range(40))
    best = result.best
    assert abs(best["reducer_ratio"] - 0.5) < 0.04 and abs(best["active_diameter"] - 0.115) < 0.003, best
    assert best["objective"] < 30.5 and best["max_speed"] >= 40.0
    for row in result.failed:
        assert row["reducer_ratio"] > 0.65 and row["error"] == "the stand-in has no solution there"
    journal = read_journal(tmp_path / "out" / "probe.csv", fieldnames(optimization))
    assert len(journal) == 40 and sum(r["status"] == "failed" for r in journal) == len(result.failed)


def test_the_example_beats_a_five_by_five_grid_and_keeps_its_constraint(fmus, tmp_path):
    """scenarios/optimize/quickest_0_100.toml (with the reference solver, for time): the optimum's
    0-100 km/h time is below that of every point of a 5 × 5 grid over the same bounds that keeps
    v_max >= 40 m/s; the optimum keeps it too, and its scenario file reproduces its figures."""
    text = EXAMPLE.read_text().replace('solver = "cosimulation"', 'solver = "reference"').replace(
        '"../paper/fuel100_im1.5.toml"', f'"{BASE}"')
    path = tmp_path / "quickest_0_100.toml"
    path.write_text(text)
    summary = api.optimize(path, tmp_path / "out", workers=2, plots=False)
    best = summary["best"]
    assert best["figures"]["max_speed"] >= 40.0
    grid = tmp_path / "grid.toml"
    grid.write_text(f'[sweep]\nname = "grid"\nscenario = "{BASE}"\nmethod = "grid"\n'
                    '[parameters.reducer_ratio]\nstart = 0.30\nstop = 0.70\ncount = 5\n'
                    '[parameters.active_diameter]\nstart = 0.10\nstop = 0.13\ncount = 5\n')
    rows = run_sweep(load_sweep(grid), tmp_path / "grid", solver="reference", workers=2, progress=False,
                     plots=False).rows
    feasible = [float(r["time_0_100_kmh"]) for r in rows
                if r["status"] == "ok" and r["time_0_100_kmh"] != "" and float(r["max_speed"]) >= 40.0]
    assert feasible, "no grid point keeps the constraint"
    assert best["objective"] < min(feasible), f"optimum {best['objective']:.4f} s, grid best {min(feasible):.4f} s"
    assert best["objective"] < summary["base"]["objective"]
    again = solve(load_scenario(best["scenario"]))
    for key in ("time_0_100_kmh", "max_speed", "dynamic_factor_max"):
        assert relative_error(again.metrics[key], best["figures"][key]) < 1e-9, key


def test_resume_after_a_kill_continues_the_study(fmus, tmp_path):
    path = optimization_file(tmp_path, trials=8)
    out = tmp_path / "out"
    journal = out / ".probe.journal.csv"
    fields = fieldnames(load_optimization(path))
    kill_when_journaled([sys.executable, "-m", "hdtc", "optimize", str(path), "--out", str(out), "--workers", "1",
                         "--quiet"], journal, fields)
    before = read_journal(journal, fields)
    assert 3 <= len(before) < 8, f"{len(before)} trials were done when the study was killed"
    completed = subprocess.run([sys.executable, "-m", "hdtc", "optimize", str(path), "--out", str(out), "--workers",
                                "1", "--resume", "--json", "--no-plots"], cwd=ROOT, capture_output=True, text=True,
                               timeout=600)
    assert completed.returncode == 0, completed.stderr
    summary = json.loads(completed.stdout)
    after = read_journal(out / "probe.csv", fields)
    assert [int(r["point"]) for r in after] == list(range(8)), "every trial once, in order"
    assert after[:len(before)] == before, "the trials before the kill are kept as they were"
    failures = [r for r in after if r["status"] != "ok"]
    assert summary["evaluations"] == 8 and summary["failed"] == len(failures)
    assert all(r["error"] for r in failures), "a failed trial keeps its message"
    assert set(summary) >= {"best", "base", "evaluations", "failed"}
    assert set(summary["best"]) >= {"parameters", "objective", "figures", "scenario"}
    assert set(summary["best"]["parameters"]) == {"reducer_ratio", "active_diameter"}
    assert set(summary["base"]) == {"objective", "figures"}
    best_row = min((r for r in after if r["feasible"] == "True"), key=lambda r: float(r["objective"]))
    assert summary["best"]["objective"] == float(best_row["objective"])


@pytest.mark.parametrize("body, message", [
    ('objective = "top_speed"\n', "[optimize] objective names 'top_speed', not a figure"),
    ('objective = "--max_speed"\n', "[optimize] objective names '-max_speed', not a figure"),
    ('constraints = ["max_speed > 40"]\n', 'must read "<figure> >= <number>"'),
    ('constraints = ["max_speed >= 1e999"]\n', "'1e999' is not a finite number"),
])
def test_bad_heads_are_refused_naming_the_field(tmp_path, body, message):
    text = optimization_file(tmp_path).read_text()
    key = body.split(" = ")[0]
    lines = [line for line in text.splitlines() if not line.startswith(key + " = ")]
    path = tmp_path / "bad.toml"
    path.write_text("\n".join(lines[:1] + [body.strip()] + lines[1:]) + "\n")
    with pytest.raises(ScenarioError) as failure:
        load_optimization(path)
    assert message in str(failure.value) and str(path) in str(failure.value)


@pytest.mark.parametrize("variables, message", [
    ("[variables.planetary_efficiency]\nlower = 0.9\nupper = 1.2\n", "[variables.planetary_efficiency] upper = 1.2"),
    ("[variables.gearbox]\nlower = 1.0\nupper = 2.0\n", "[variables.gearbox] is not a design variable"),
    ("[variables.mass]\nlower = 1400.0\nupper = 1000.0\n", "upper = 1000: must be greater than lower = 1400"),
    ("[variables.gear_count]\nlower = 1\nupper = 6\n", "[variables.gear_count] changes the gearset's structure"),
])
def test_bad_variables_are_refused_naming_the_field(tmp_path, variables, message):
    path = tmp_path / "bad.toml"
    path.write_text(f'[optimize]\nname = "bad"\nscenario = "{BASE}"\nobjective = "time_0_100_kmh"\n{variables}')
    with pytest.raises(ScenarioError) as failure:
        load_optimization(path)
    assert message in str(failure.value)


def test_shift_speeds_are_design_variables(fmus, tmp_path):
    """two_speed.toml over the 1-2 upshift at full fuel (8 trials, reference solver): the optimum's
    schedule file has that speed, its scenario file reproduces the objective, the car upshifts
    there (within 1 km/h: the shift control samples every 0.1 s), and an earlier upshift than the
    base's 134 km/h is quicker to 100 km/h (docs/transmission.md explains why)."""
    path = tmp_path / "shift.toml"
    path.write_text(f'[optimize]\nname = "shift"\nscenario = "{ROOT / "scenarios" / "automatic" / "two_speed.toml"}"\n'
                    'objective = "time_0_100_kmh"\ntrials = 8\nseed = 2\nsolver = "reference"\n'
                    '[variables.upshift_kmh_1]\nlower = 60.0\nupper = 140.0\n')
    summary = api.optimize(path, tmp_path / "out", workers=2, plots=False)
    best = summary["best"]
    speed = best["parameters"]["upshift_kmh_1"]
    from hdtc_physics.data import load_shift_schedule

    schedule = load_shift_schedule(summary["files"]["schedule"])
    assert schedule.upshift[0][-1] * 3.6 == pytest.approx(speed, rel=1e-12)
    again = solve(load_scenario(best["scenario"]))
    assert relative_error(again.metrics["time_0_100_kmh"], best["objective"]) < 1e-9
    assert abs(again.shifts[0]["vehicle_speed"] * 3.6 - speed) < 1.0, again.shifts
    assert best["objective"] < summary["base"]["objective"] and speed < 134.0


def test_a_shift_speed_needs_a_schedule(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(f'[optimize]\nname = "bad"\nscenario = "{BASE}"\nobjective = "time_0_100_kmh"\n'
                    '[variables.upshift_kmh_1]\nlower = 60.0\nupper = 140.0\n')
    with pytest.raises(ScenarioError) as failure:
        load_optimization(path)
    assert "[variables.upshift_kmh_1] needs a base scenario with a shift schedule" in str(failure.value)


@pytest.mark.parametrize("objective, figures, expected", [
    ('"-dynamic_factor_max"', {"dynamic_factor_max": 0.3}, -0.3),
    ("{ time_0_100_kmh = 1.0, time_0_400_m = 0.5 }", {"time_0_100_kmh": 40.0, "time_0_400_m": 30.0}, 55.0),
])
def test_objectives_by_hand(tmp_path, objective, figures, expected):
    path = tmp_path / "o.toml"
    path.write_text(f'[optimize]\nname = "o"\nscenario = "{BASE}"\nobjective = {objective}\n'
                    '[variables.mass]\nlower = 1000.0\nupper = 1400.0\n')
    assert load_optimization(path).objective_of(figures) == pytest.approx(expected, rel=1e-15)


def test_results_never_overwrite_an_input_and_a_planted_lock_link_is_refused(tmp_path):
    """An optimisation file named like the optimum's scenario in --out is refused before anything
    runs; a symbolic link planted as the journal's lock is refused, its target untouched."""
    from hdtc.core.errors import OutputError
    from hdtc.studies.journal import Journal

    out = tmp_path / "out"
    out.mkdir()
    path = optimization_file(out, name="probe_best")
    path.write_text(path.read_text().replace('name = "probe_best"', 'name = "probe"'))
    with pytest.raises(OutputError) as failure:
        run_optimization(load_optimization(path), out, progress=False, evaluate=stand_in)
    assert "is one of the command's input files" in str(failure.value)
    victim = tmp_path / "victim.txt"
    victim.write_text("keep")
    (out / ".probe.lock").symlink_to(victim)
    with pytest.raises(ScenarioError) as failure:
        Journal(out, "probe", ["point"], "digest").lock()
    assert "a link is refused" in str(failure.value) and victim.read_text() == "keep"


def test_the_optimum_of_gear_ratios_is_written_into_the_transmission_table(tmp_path):
    """two_speed.toml gives its gears in [transmission] gear_ratios: the optimum's ratios go there
    (not into [parameters], which that scenario refuses), and the file loads with them."""
    from hdtc.studies.optimize import best_scenario_text

    path = tmp_path / "gears.toml"
    path.write_text(f'[optimize]\nname = "gears"\nscenario = "{ROOT / "scenarios" / "automatic" / "two_speed.toml"}"\n'
                    'objective = "time_0_100_kmh"\n[variables.planetary_ratio]\nlower = 1.2\nupper = 2.0\n'
                    '[variables.gear_ratio_2]\nlower = 0.8\nupper = 1.1\n')
    optimization = load_optimization(path)
    best = {"point": 3, "objective": 40.0, "planetary_ratio": 1.7, "gear_ratio_2": 0.9}
    scenario_file = tmp_path / "gears_best.toml"
    scenario_file.write_text(best_scenario_text(optimization, best, tmp_path))
    parameters = load_scenario(scenario_file, require_fmus=False).model_parameters
    assert (parameters.planetary_ratio, parameters.gear_ratio_2) == (1.7, 0.9)


def test_no_two_studies_write_a_file_of_one_name(tmp_path):
    """A study writes its name followed by a suffix (tables, optimum, plots), and hidden files, "."
    and its name followed by a suffix (journal, digest, lock, staged results); names do not begin
    with ".". So two studies of different names in one --out never write one file (a study named
    "s.partial" once lost its results to the journal of one named "s") as long as no suffix ends
    with another one, which this checks for every sweep and optimisation output."""
    visible = {".csv", ".json", ".parquet", "_map.png", *(f"_{p}.png" for p in sweepable()), *OUTPUT_SUFFIXES}
    hidden = {name.removeprefix(".s") for name in journal_names("s")} | {f"{suffix}.staged" for suffix in visible}
    for suffixes in (visible, hidden):
        clashes = [(a, b) for a in suffixes for b in suffixes if a != b and a.endswith(b)]
        assert not clashes, clashes
    path = optimization_file(tmp_path, name=".s")
    with pytest.raises(ScenarioError) as failure:
        load_optimization(path)
    assert 'name = \'.s\': must not begin with "."' in str(failure.value)


def test_an_optimisation_named_a_keeps_the_results_of_one_named_a_partial(tmp_path):
    """A running study's journal is hidden (.a.journal.csv): a study named "a" in the same --out
    leaves the table and summary of one named "a.partial" as they were."""
    out = tmp_path / "out"
    for name in ("a.partial", "a"):
        api.optimize(optimization_file(tmp_path, name=name, trials=2), out, workers=1, plots=False, evaluate=stand_in)
    fields = fieldnames(load_optimization(tmp_path / "a.partial.toml"))
    assert [r["point"] for r in read_journal(out / "a.partial.csv", fields)] == ["0", "1"]
    assert json.loads((out / "a.partial.json").read_text())["name"] == "a.partial"


def test_a_changed_journal_is_refused_naming_its_line_and_a_gap_is_not_a_change(tmp_path):
    """--resume refuses (exit 2, one line naming the file and line) a table with a trial twice, a
    trial whose values are not those of its key, whose objective is not its figures', or whose
    status is neither ok nor failed. Trials unfinished at an interruption leave gaps: a journal
    without trial 0 resumes, its new trials numbered on from the highest."""
    path = optimization_file(tmp_path, trials=2)
    out = tmp_path / "out"
    api.optimize(path, out, workers=1, plots=False, evaluate=stand_in)
    table = out / "probe.csv"
    original = table.read_text()

    def changed(key, value):
        def change(rows):
            rows[1][key] = value
            return rows
        return change

    for change, message in ((lambda rows: rows + rows[:1], "line 4: point 0 again (first on line 2)"),
                            (changed("reducer_ratio", "0.5"), "line 3: key = "),
                            (changed("objective", "1.0"), "line 3: objective = '1.0', but the trial's figures give"),
                            (changed("status", "done"), "line 3: status = 'done': must be ok or failed")):
        table.write_text(original)
        rewrite_journal(table, change)
        code, _, stderr = hdtc_in_process(["optimize", path, "--out", out, "--resume", "--trials", "3", "--workers",
                                           "1", "--no-plots"], tmp_path)
        assert code == 2 and f"{table}: {message}" in stderr and stderr.count("\n") == 1, stderr
    table.write_text(original)
    rewrite_journal(table, lambda rows: rows[1:])
    api.optimize(path, out, workers=1, resume=True, plots=False, evaluate=stand_in)
    assert [r["point"] for r in read_journal(table, fieldnames(load_optimization(path)))] == ["1", "2"]


def test_every_trial_failed_says_why(fmus, tmp_path, monkeypatch):
    """Exit 3 and one line with each distinct error and its count, the first trial's first."""
    monkeypatch.setattr(optimize, "run_design_point", failing)
    code, _, stderr = hdtc_in_process(["optimize", optimization_file(tmp_path, trials=3), "--out", tmp_path / "out",
                                       "--workers", "1", "--quiet", "--no-plots"], tmp_path)
    assert code == 3 and stderr == ("hdtc optimize: error: every one of the 3 trial(s) failed: 2 × the stand-in has "
                                    "no solution there; 1 × the FMU stopped\n"), stderr


@pytest.mark.parametrize("moment", ["trials", "results"])
def test_an_interrupted_study_leaves_its_journal_and_the_previous_results(fmus, tmp_path, moment):
    """SIGTERM while the trials run (once one is journaled) or while the results are made (once
    they are staged: the base and the optimum run again, the plots): exit 143, the previous
    study's table, summary and optimum as they were, its journal resumable; --resume then puts
    the table and its optimum in place together."""
    path = optimization_file(tmp_path, trials=3)
    out = tmp_path / "out"
    api.optimize(path, out, trials=8, workers=1, plots=False, evaluate=stand_in)
    previous = visible_files(out)
    assert "probe_best.toml" in previous
    journal = out / ".probe.journal.csv"
    fields = fieldnames(load_optimization(path))
    reached = {"trials": lambda: journal.is_file() and len(read_journal(journal, fields)) >= 1,
               "results": (out / ".probe.parquet.staged").is_file}[moment]
    code, stderr = signal_when([sys.executable, "-m", "hdtc", "optimize", str(path), "--out", str(out), "--workers",
                                "1", "--quiet"], reached, signal.SIGTERM)
    assert code == 143 and stderr == "hdtc optimize: terminated\n", stderr
    assert visible_files(out) == previous, "the previous results are untouched"
    assert sorted(p.name for p in out.iterdir() if p.name.startswith(".")) == [".probe.journal.csv",
                                                                              ".probe.journal.json"]
    done = len(read_journal(journal, fields))
    assert (done == 3) if moment == "results" else (1 <= done < 3), done
    summary = api.optimize(path, out, workers=1, resume=True, plots=False)
    table = read_journal(out / "probe.csv", fields)
    assert sorted(int(r["point"]) for r in table) == [0, 1, 2] and summary["evaluations"] == 3
    best = summary["best"]
    assert (out / "probe_best.toml").is_file() == (best is not None)
    if best is not None:
        assert f"(trial {best['trial']})" in (out / "probe_best.toml").read_text()
        assert json.loads((out / "probe.json").read_text())["best_point"] == best["trial"]
