"""Design sweeps on Dask: same numbers as point by point, resume, failed points, file errors."""
import json
import signal
import subprocess
import sys

import pytest

from hdtc.studies.journal import read_journal
from hdtc.studies.sweep import fieldnames, load_sweep, point_key, run_point, run_sweep
from hdtc.core.errors import ScenarioError

from support import ROOT, hdtc_in_process, kill_when_journaled, rewrite_journal, signal_when, visible_files

BASE = ROOT / "scenarios" / "paper" / "fuel100_im1.5.toml"


def sweep_file(tmp_path, body, name="probe"):
    path = tmp_path / f"{name}.toml"
    path.write_text(f'[sweep]\nname = "{name}"\nscenario = "{BASE}"\n{body}')
    return path


GRID = """method = "grid"
[parameters.reducer_ratio]
values = [0.35, 0.45]
[parameters.fuel_supply]
values = [0.75, 1.0]
"""


def test_two_workers_give_the_numbers_of_one_by_one(fmus, tmp_path):
    sweep = load_sweep(sweep_file(tmp_path, GRID))
    rows = run_sweep(sweep, tmp_path / "out", workers=2, progress=False, plots=False).rows
    assert len(rows) == 4 and {r["status"] for r in rows} == {"ok"}
    assert len({r["worker"] for r in rows}) == 2, "both workers took points"
    for row, (index, point) in zip(rows, enumerate(sweep.points())):
        alone = run_point(str(sweep.scenario_path), index, point, "cosimulation")
        for key in ("dynamic_factor_max", "speed_at_dynamic_factor_max", "max_speed", "max_acceleration"):
            assert row[key] == alone[key], f"point {index} {key}: {row[key]} on Dask, {alone[key]} alone"
    parquet = tmp_path / "out" / "probe.parquet"
    import pyarrow.parquet as pq

    table = pq.read_table(parquet).to_pylist()
    assert [r["dynamic_factor_max"] for r in table] == [r["dynamic_factor_max"] for r in rows]


def test_an_invalid_point_fails_with_its_message_and_the_rest_complete(fmus, tmp_path):
    sweep = load_sweep(sweep_file(tmp_path, 'method = "list"\n[parameters.planetary_efficiency]\nvalues = [0.98, 1.2, 0.95]\n'))
    rows = run_sweep(sweep, tmp_path / "out", workers=2, progress=False, plots=False).rows
    assert [r["status"] for r in rows] == ["ok", "failed", "ok"]
    assert "planetary_efficiency = 1.2: must be in (0, 1]" in rows[1]["error"]


def test_resume_after_a_killed_sweep_runs_exactly_the_missing_points(fmus, tmp_path):
    path = sweep_file(tmp_path, 'method = "grid"\n[parameters.reducer_ratio]\nstart = 0.30\nstop = 0.44\ncount = 8\n')
    out = tmp_path / "out"
    journal = out / ".probe.journal.csv"  # the journal of a sweep still running
    fields = fieldnames(load_sweep(path))
    kill_when_journaled([sys.executable, "-m", "hdtc", "sweep", str(path), "--out", str(out), "--workers", "1",
                         "--quiet"], journal, fields)
    before = read_journal(journal, fields)
    assert 3 <= len(before) < 8, f"{len(before)} points were done when the sweep was killed"
    assert not (out / "probe.csv").exists(), "no complete table before the sweep is complete"
    sweep = load_sweep(path)
    rows = run_sweep(sweep, out, workers=1, resume=True, progress=False, plots=False).rows
    assert sorted(int(r["point"]) for r in rows) == list(range(8)), "every point exactly once"
    after = read_journal(out / "probe.csv", fields)
    assert after[:len(before)] == before, "the rows of the first run are kept as they were"
    resumed = {int(r["point"]) for r in after[len(before):]}
    assert resumed == set(range(8)) - {int(r["point"]) for r in before}, "only the missing points ran"
    assert not journal.exists(), "the journal became the complete table"


ONE_POINT = 'method = "list"\n[parameters.reducer_ratio]\nvalues = [0.35]\n'


def test_a_sweep_named_s_keeps_the_results_of_one_named_s_partial(fmus, tmp_path):
    """A running sweep's journal is hidden (.s.journal.csv): a sweep named "s" in the same --out
    leaves the table and summary of one named "s.partial" as they were."""
    out = tmp_path / "out"
    for name in ("s.partial", "s"):
        run_sweep(load_sweep(sweep_file(tmp_path, ONE_POINT, name=name)), out, solver="reference", workers=1,
                  progress=False, plots=False)
    fields = fieldnames(load_sweep(tmp_path / "s.partial.toml"))
    assert [r["status"] for r in read_journal(out / "s.partial.csv", fields)] == ["ok"]
    assert json.loads((out / "s.partial.json").read_text())["name"] == "s.partial"
    assert sorted(p.name for p in out.iterdir()) == ["s.csv", "s.json", "s.parquet", "s.partial.csv",
                                                     "s.partial.json", "s.partial.parquet"]


def test_a_changed_journal_is_refused_naming_its_line(fmus, tmp_path):
    """--resume refuses (exit 2, one line naming the file and line) a table with a point twice, a
    point whose values are not the sweep's, or a point the sweep does not have."""
    path = sweep_file(tmp_path, 'method = "list"\n[parameters.reducer_ratio]\nvalues = [0.35, 0.40]\n')
    out = tmp_path / "out"
    run_sweep(load_sweep(path), out, solver="reference", workers=1, progress=False, plots=False)
    table = out / "probe.csv"
    original = table.read_text()

    def moved(rows):
        rows[1]["point"] = "2"
        return rows

    def changed(rows):
        rows[1]["reducer_ratio"] = "0.45"
        return rows

    for change, message in ((lambda rows: rows + rows[:1], "line 4: point 0 again (first on line 2)"),
                            (changed, "line 3: reducer_ratio = 0.45 is not the study's point 1 (reducer_ratio = 0.4)"),
                            (moved, "line 3: point 2: the sweep has points 0 to 1")):
        table.write_text(original)
        rewrite_journal(table, change)
        code, _, stderr = hdtc_in_process(["sweep", path, "--out", out, "--resume", "--solver", "reference",
                                           "--workers", "1", "--no-plots"], tmp_path)
        assert code == 2 and f"{table}: {message}" in stderr and stderr.count("\n") == 1, stderr


def test_a_sweep_terminated_while_its_plots_are_drawn_leaves_the_previous_results(fmus, tmp_path):
    """SIGTERM once the table is staged (the plots being drawn): exit 143, the previous sweep's
    table, summary and plots as they were, its journal complete; --resume puts the new ones in place."""
    path = sweep_file(tmp_path, ONE_POINT)
    out = tmp_path / "out"
    run_sweep(load_sweep(path), out, solver="reference", workers=1, progress=False)
    previous = visible_files(out)
    assert "probe_reducer_ratio.png" in previous
    code, stderr = signal_when([sys.executable, "-m", "hdtc", "sweep", str(path), "--out", str(out), "--solver",
                                "reference", "--workers", "1", "--quiet"], (out / ".probe.parquet.staged").is_file,
                               signal.SIGTERM)
    assert code == 143 and stderr == "hdtc sweep: terminated\n", stderr
    assert visible_files(out) == previous, "the previous results are untouched"
    fields = fieldnames(load_sweep(path))
    assert len(read_journal(out / ".probe.journal.csv", fields)) == 1
    again = run_sweep(load_sweep(path), out, solver="reference", workers=1, resume=True, progress=False)
    assert [p.name for p in again.plots] == ["probe_reducer_ratio.png"]
    assert json.loads((out / "probe.json").read_text())["outputs"] == ["probe_reducer_ratio.png"]
    assert not (out / ".probe.journal.csv").exists()


def test_latin_hypercube_is_reproducible_and_within_bounds(tmp_path):
    body = 'method = "latin-hypercube"\nsamples = 6\nseed = 7\n[parameters.mass]\nlower = 1000.0\nupper = 1400.0\n'
    first, second = (load_sweep(sweep_file(tmp_path, body)).points() for _ in range(2))
    assert first == second
    masses = sorted(p["mass"] for p in first)
    assert 1000.0 <= masses[0] and masses[-1] <= 1400.0
    strata = {int((m - 1000.0) / (400.0 / 6)) for m in masses}
    assert strata == set(range(6)), "one sample in each stratum"
    assert point_key(first[0]) != point_key(first[1])


@pytest.mark.parametrize("body, message", [
    ('[parameters.planetary_gear]\nvalues = [1.0]\n', "[parameters.planetary_gear] is not a sweepable parameter"),
    ('method = "list"\n[parameters.mass]\nvalues = [1.0, 2.0]\n[parameters.gravity]\nvalues = [9.81]\n',
     "their value lists must have one length"),
    ('method = "latin-hypercube"\n[parameters.mass]\nlower = 1.0\nupper = 2.0\n', "[sweep] missing key 'samples'"),
    ('method = "grid"\n[parameters.mass]\nstart = 1.0\nstop = 2.0\ncount = 1\n', "[parameters.mass] count = 1: must be an integer >= 2"),
    ('method = "random"\n[parameters.mass]\nvalues = [1.0]\n', "[sweep] method = 'random': must be one of"),
    ('[parameters.mass]\nvalues = ["heavy"]\n', "[parameters.mass] values[0] = 'heavy': must be a number"),
    ('[parameters.rotating_mass]\nvalues = [1.0]\n', "[parameters.rotating_mass] is not a sweepable parameter"),
    ('[parameters.mass]\nstart = 1000.0\nstop = 2000.0\ncount = 3000\n',
     "the sweep has 3,000 points, more than the 2,000 allowed; give --max-points 3000 to run it anyway"),
])
def test_bad_sweep_files(tmp_path, body, message):
    with pytest.raises(ScenarioError) as caught:
        load_sweep(sweep_file(tmp_path, body))
    assert message in str(caught.value)


def test_match_command_reproduces_eq56(tmp_path):
    completed = subprocess.run([sys.executable, "-m", "hdtc", "match", "--fraction", "0.8", "--out", str(tmp_path)],
                               capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert completed.returncode == 0, completed.stderr
    # eq. (56) by hand: i_r = (0.972 * 870 * 0.11^5 * n^2 / (M_full(n) * 0.96))^(1/3), n = 0.8 * 4977/60 rev/s
    assert "0.80                         0.5632" in completed.stdout
    assert "stalls the engine at 1373 rpm" in completed.stdout
    assert (tmp_path / "matching_chart.png").read_bytes()[:4] == b"\x89PNG"


WORKER = r"""
import json, sys
from hdtc.studies import sweep
first = sweep.run_point(sys.argv[1], 0, {"reducer_ratio": 0.35}, "cosimulation")
folder = str(sweep._WORKER_FMUS["folder"])
second = sweep.run_point(sys.argv[1], 1, {"reducer_ratio": 0.35}, "cosimulation")
print(json.dumps([first, second, folder, str(sweep._WORKER_FMUS["folder"])]))
"""


def test_a_worker_without_the_fmu_files_builds_its_own_once(fmus, tmp_path):
    """A scenario whose FMU files do not exist where the worker runs (a remote cluster): the
    worker process builds them once and reuses them. Run as a fresh process, as a worker is."""
    scenario = tmp_path / "remote.toml"
    scenario.write_text(BASE.read_text().replace(
        'data = "../../data/paper/powertrain.toml"',
        f'data = "{ROOT / "data" / "paper" / "powertrain.toml"}"\nengine_fmu = "nowhere/Engine.fmu"\n'
        'vehicle_fmu = "nowhere/Vehicle.fmu"'))
    completed = subprocess.run([sys.executable, "-c", WORKER, str(scenario)], capture_output=True, text=True,
                               timeout=300, cwd=ROOT)
    assert completed.returncode == 0, completed.stderr
    first, second, folder, folder_after = json.loads(completed.stdout.splitlines()[-1])
    assert first["status"] == second["status"] == "ok", first["error"]
    assert folder == folder_after and "hdtc_worker_fmus_" in folder, "built once, then reused"
    assert first["dynamic_factor_max"] == second["dynamic_factor_max"]


def test_sweep_command_writes_table_and_plots(fmus, tmp_path):
    path = sweep_file(tmp_path, GRID.replace("values = [0.75, 1.0]", "values = [1.0]"))
    out = tmp_path / "out"
    completed = subprocess.run([sys.executable, "-m", "hdtc", "sweep", str(path), "--out", str(out), "--workers", "2",
                                "--quiet"], capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert completed.returncode == 0, completed.stderr
    assert "2 point(s), 0 failed" in completed.stdout
    for name in ("probe.csv", "probe.parquet", "probe_map.png", "probe_reducer_ratio.png", "probe_fuel_supply.png"):
        assert (out / name).stat().st_size > 0, name
    # resumed once complete: it says that it ran nothing and kept what was done
    resumed = subprocess.run([sys.executable, "-m", "hdtc", "sweep", str(path), "--out", str(out), "--workers", "1",
                              "--quiet", "--resume"], capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert resumed.returncode == 0, resumed.stderr
    assert "2 point(s) (0 run now, 2 done before and kept), 0 failed" in resumed.stdout, resumed.stdout
    # A rerun of the same name over fewer parameters, then without plots: no plot of the earlier
    # results is left beside the new table (the user's own files in the folder stay).
    (out / "notes.png").write_bytes(b"the user's")
    path = sweep_file(tmp_path, GRID.split("[parameters.fuel_supply]")[0])
    for options, left in (([], ["notes.png", "probe_reducer_ratio.png"]), (["--no-plots", "--resume"], ["notes.png"])):
        completed = subprocess.run([sys.executable, "-m", "hdtc", "sweep", str(path), "--out", str(out), "--workers",
                                    "1", "--quiet", *options], capture_output=True, text=True, timeout=600, cwd=ROOT)
        assert completed.returncode == 0, completed.stderr
        assert sorted(p.name for p in out.glob("*.png")) == left, options


def test_the_locked_time_share_is_a_sweep_column_and_plot_choice(tmp_path):
    sweep = load_sweep(sweep_file(tmp_path, 'plots = ["locked_time_share"]\n[parameters.lockup_torque_capacity]\n'
                                            'values = [100.0, 200.0]\n'))
    assert sweep.plots == ("locked_time_share",) and "locked_time_share" in fieldnames(sweep)


def test_journal_rows_keep_point_and_worker_whole():
    """A journal row read back: the point and the worker's process id are integers (the worker was
    a float column), the figures floats, an empty figure NaN and an empty worker None."""
    import math

    from hdtc.studies.journal import typed

    row = typed({"point": "3", "key": "k", "status": "ok", "error": "", "worker": "1234", "max_speed": "51.5",
                 "dynamic_factor_max": ""})
    assert (row["point"], row["worker"]) == (3, 1234) and all(isinstance(row[k], int) for k in ("point", "worker"))
    assert row["max_speed"] == 51.5 and math.isnan(row["dynamic_factor_max"])
    assert typed({"point": "4", "worker": ""})["worker"] is None
