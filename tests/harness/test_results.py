"""Result files: atomic writes, the CSV with its units row, metrics.json keys."""
import json

import numpy as np

from harness.results import atomic_write, read_series_csv, series_csv

METRICS_JSON_KEYS = {"scenario", "dynamic_factor_max", "speed_at_dynamic_factor_max", "max_speed",
                     "max_acceleration", "max_acceleration_paper", "max_grade_percent_paper",
                     "max_grade_percent_exact", "simulated_time", "communication_steps", "wall_time"}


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
        raise OSError("disk full")

    monkeypatch.setattr("harness.results.os.replace", broken_replace)
    try:
        atomic_write(target, b"half")
    except OSError:
        pass
    assert target.read_bytes() == b"complete"
    assert [p.name for p in tmp_path.iterdir()] == ["file.txt"]


def test_series_csv_round_trip_with_units_row(tmp_path):
    series = {"time": np.array([0.0, 0.5]), "vehicle_speed": np.array([0.0, 1.25]), "turbine_torque": np.array([1.0, 2.0])}
    path = tmp_path / "series.csv"
    atomic_write(path, series_csv(series))
    lines = path.read_text().splitlines()
    assert lines[0] == "time,vehicle_speed,turbine_torque"
    assert lines[1] == "s,m/s,N.m"
    back = read_series_csv(path)
    assert all(np.array_equal(back[k], series[k]) for k in series)


def test_metrics_json_has_the_required_keys(fmus, tmp_path):
    from harness.results import write_outputs
    from harness.runs import cosimulate
    from harness.scenario import load_scenario
    from support import ROOT

    record = cosimulate(load_scenario(ROOT / "scenarios" / "paper" / "fuel100_im1.5.toml"))
    written = write_outputs(record, tmp_path)
    summary = json.loads(written["metrics"].read_text())
    assert METRICS_JSON_KEYS <= set(summary)
    assert summary["complete"] is True and summary["communication_steps"] == record.communication_steps
    for kind in ("dynamic_factor_plot", "speed_plot", "engine_plot"):
        assert written[kind].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and written[kind].stat().st_size > 10_000
    assert "![dynamic_factor_plot](dynamic_factor.png)" in written["report"].read_text()
