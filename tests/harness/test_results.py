"""Result files: readable by pandas and fmpy as they are, metadata in metrics.json, whole or absent."""
import json
import os
import re
import stat

import numpy as np
import pytest

from hdtc.core.errors import OutputError
from hdtc.core.files import INCOMPLETE_MARKER, atomic_write, folder_transaction
from hdtc.results.files import read_series_csv, series_csv, write_run
from hdtc.results.runs import cosimulate
from hdtc.scenarios.scenario import load_scenario

from support import ROOT

METRICS_JSON_KEYS = {"scenario", "dynamic_factor_max", "speed_at_dynamic_factor_max", "max_speed",
                     "max_acceleration", "max_acceleration_paper", "max_grade_percent_paper",
                     "max_grade_percent_exact", "simulated_time", "communication_steps", "wall_time", "units",
                     "inputs", "columns", "provenance"}


@pytest.fixture(scope="module")
def tip_in_run(fmus):
    return cosimulate(load_scenario(ROOT / "scenarios" / "tip_in.toml"))


def test_atomic_write_replaces_and_leaves_no_temporary_file(tmp_path):
    target = tmp_path / "out" / "file.txt"
    atomic_write(target, b"first")
    atomic_write(target, b"second")
    assert target.read_bytes() == b"second"
    assert [p.name for p in target.parent.iterdir()] == ["file.txt"]


def test_interrupted_write_keeps_the_old_file(tmp_path, monkeypatch):
    target = tmp_path / "file.txt"
    atomic_write(target, b"complete")

    def broken_replace(source, destination):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr("hdtc.core.files.os.replace", broken_replace)
    with pytest.raises(OutputError, match="cannot write .*file.txt: No space left on device"):
        atomic_write(target, b"half")
    assert target.read_bytes() == b"complete"
    assert [p.name for p in tmp_path.iterdir()] == ["file.txt"]


def test_result_files_follow_the_umask(tmp_path):
    previous = os.umask(0o027)
    try:
        atomic_write(tmp_path / "a.txt", b"x")
        with folder_transaction(tmp_path / "results") as staging:
            atomic_write(staging / "b.txt", b"y")
    finally:
        os.umask(previous)
    assert stat.S_IMODE((tmp_path / "a.txt").stat().st_mode) == 0o640
    assert stat.S_IMODE((tmp_path / "results").stat().st_mode) == 0o750
    assert stat.S_IMODE((tmp_path / "results" / "b.txt").stat().st_mode) == 0o640


def test_series_csv_round_trip(tmp_path):
    series = {"time": np.array([0.0, 0.5]), "vehicle_speed": np.array([0.0, 1.25]), "turbine_torque": np.array([1.0, 2.0])}
    path = tmp_path / "series.csv"
    atomic_write(path, series_csv(series))
    assert path.read_text().splitlines()[0] == "time,vehicle_speed,turbine_torque"
    back = read_series_csv(path)
    assert all(np.array_equal(back[k], series[k]) for k in series)


def test_series_reads_in_pandas_and_fmpy_with_no_options(tip_in_run, tmp_path):
    import pandas
    import pyarrow.parquet as pq
    from fmpy.util import read_csv

    written = write_run(tip_in_run, tmp_path / "run")
    frame = pandas.read_csv(written["series"])
    assert list(frame.columns)[0] == "time"
    whole = ["gear", "shift_in_progress"]
    reals = frame.drop(columns=whole)
    assert all(dtype == np.float64 for dtype in reals.dtypes), reals.dtypes[reals.dtypes != np.float64]
    assert all(frame[name].dtype == np.int64 for name in whole), frame[whole].dtypes
    assert np.array_equal(frame["vehicle_speed"].to_numpy(), tip_in_run.data["vehicle_speed"])
    parquet = pandas.read_parquet(written["parquet"])
    assert (parquet["gear"].dtype, parquet["shift_in_progress"].dtype) == (np.int64, np.bool_)
    assert parquet.attrs["units"]["vehicle_speed"] == "m/s" and parquet.attrs["scenario"] == "tip_in"
    assert "Gear engaged" in parquet.attrs["descriptions"]["gear"]
    fmpy_table = read_csv(str(written["series"]))
    assert np.array_equal(fmpy_table["time"], tip_in_run.data["time"])
    columns = pandas.read_csv(written["columns"])
    assert dict(zip(columns["name"], columns["unit"]))["turbine_torque"] == "N.m"
    schema = pq.read_schema(written["parquet"])
    assert schema.field("vehicle_speed").metadata[b"unit"] == b"m/s"
    assert pq.read_table(written["parquet"]).num_rows == len(frame)


def test_metrics_json_has_units_inputs_columns_and_provenance(tip_in_run, tmp_path):
    written = write_run(tip_in_run, tmp_path / "run", plots=False)
    summary = json.loads(written["metrics"].read_text())
    assert METRICS_JSON_KEYS <= set(summary), METRICS_JSON_KEYS - set(summary)
    assert summary["units"]["dynamic_factor_max"] == "1" and summary["units"]["max_speed"] == "m/s"
    assert summary["inputs"]["fuel_supply"] == [{"time": 0.0, "value": 0.5}, {"time": 30.0, "value": 1.0}]
    assert summary["columns"]["pump_speed"]["unit"] == "rad/s"
    provenance = summary["provenance"]
    assert set(provenance["versions"]) == {"python", "hdtc-fmu", "fmpy", "pythonfmu"}
    assert all(provenance["versions"].values())
    engine = provenance["fmus"]["engine"]
    assert engine["guid"].startswith("{") and len(engine["sha256"]) == 64
    assert len(provenance["scenario_file"]["sha256"]) == 64


def test_report_uses_paths_relative_to_its_folder(tip_in_run, tmp_path):
    written = write_run(tip_in_run, tmp_path / "a" / "b")
    report = written["report"].read_text()
    assert "`/" not in report and str(tmp_path) not in report, "no absolute paths"
    assert "![dynamic_factor_plot](dynamic_factor.png)" in report
    assert "fuel_supply 0.5 from 0 s, 1 from 30 s" in report


def test_report_labels_its_error_column_and_prints_no_nan(tip_in_run, tmp_path):
    """The comparison with the scenario's expected figures says what its signed number is; a
    figure the run does not give is "-", as null is in metrics.json, never nan."""
    report = write_run(tip_in_run, tmp_path / "r", plots=False)["report"].read_text()
    assert "| relative error (value − expected) / expected |" in report
    assert not re.search(r"\bnan\b", report, re.IGNORECASE), "a nan in report.md"


def test_a_rerun_replaces_the_folder_as_a_whole(tip_in_run, tmp_path):
    folder = tmp_path / "run"
    write_run(tip_in_run, folder)
    assert (folder / "dynamic_factor.png").is_file()
    write_run(tip_in_run, folder, plots=False)
    assert not list(folder.glob("*.png")), "no plots of the previous run beside the new series"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"], "nothing left beside it"


def test_a_failure_while_writing_keeps_the_previous_results(tip_in_run, tmp_path, monkeypatch):
    folder = tmp_path / "run"
    write_run(tip_in_run, folder, plots=False)
    before = {p.name: p.read_bytes() for p in folder.iterdir()}

    def full_disk(*_):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr("hdtc.results.plots.save_figure", full_disk)
    with pytest.raises(OutputError, match="No space left on device"):
        write_run(tip_in_run, folder)
    assert {p.name: p.read_bytes() for p in folder.iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_a_killed_write_leaves_a_folder_marked_incomplete_that_the_next_run_removes(tip_in_run, tmp_path):
    stale = tmp_path / ".run.partial-abc"
    stale.mkdir()
    (stale / INCOMPLETE_MARKER).write_text("pid 999999999\n")  # a process that is gone
    write_run(tip_in_run, tmp_path / "run", plots=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]
