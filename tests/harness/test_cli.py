"""The `hdtc` command line end to end, in subprocesses: exit codes, output files, JSON."""
import json
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from support import DATA, ROOT

HDTC = [sys.executable, "-m", "hdtc"]
CASE = ROOT / "scenarios" / "paper" / "fuel100_im1.5.toml"
METRIC_KEYS = ["dynamic_factor_max", "speed_at_dynamic_factor_max", "max_speed", "max_acceleration",
               "max_acceleration_paper", "max_grade_percent_paper", "max_grade_percent_exact"]


def hdtc(*arguments, timeout=600):
    return subprocess.run([*HDTC, *map(str, arguments)], capture_output=True, text=True, timeout=timeout, cwd=ROOT)


def png(path: Path) -> bool:
    return path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > 10_000


def test_run_json_and_output_files(fmus, tmp_path):
    completed = hdtc("run", CASE, "--out", tmp_path, "--json")
    assert completed.returncode == 0, completed.stderr
    entries = json.loads(completed.stdout)  # stdout holds only JSON
    assert [e["scenario"] for e in entries] == ["fuel100_im1.5"]
    entry = entries[0]
    assert (entry["inputs"]["fuel_supply"], entry["planetary_ratio"]) == ([{"time": 0.0, "value": 1.0}], 1.5)
    assert all(isinstance(entry[key], float) for key in METRIC_KEYS)
    folder = tmp_path / "fuel100_im1.5" / "cosimulation"
    assert json.loads((folder / "metrics.json").read_text())["dynamic_factor_max"] == entry["dynamic_factor_max"]
    assert (folder / "series.csv").read_text().splitlines()[0].startswith("time,fuel_supply,road_grade")
    assert all(png(folder / name) for name in ("dynamic_factor.png", "speed_acceleration.png", "engine_converter.png"))
    assert "# fuel100_im1.5 (cosimulation)" in (folder / "report.md").read_text()


def test_reference_through_python_m_hdtc(tmp_path):
    completed = hdtc("reference", CASE, "--out", tmp_path, "--json", "--no-plots")
    assert completed.returncode == 0, completed.stderr
    entry = json.loads(completed.stdout)[0]
    assert entry["solver"] == "reference" and entry["communication_steps"] is None


def test_paper_json_has_cosim_reference_and_paper(fmus, tmp_path):
    completed = hdtc("paper", "--out", tmp_path, "--json", "--no-plots")
    assert completed.returncode == 0, completed.stderr
    entries = json.loads(completed.stdout)
    assert [e["scenario"] for e in entries] == ["fuel100_im1", "fuel50_im1", "fuel100_im1.5", "fuel75_im1.5",
                                                "fuel50_im1.5", "fuel75_im1"]
    for entry in entries:
        for part in ("cosim", "reference"):
            assert all(key in entry[part] for key in METRIC_KEYS)
    assert entries[2]["paper"]["dynamic_factor_max"] == 0.292
    assert entries[5]["paper"] == {}, "the paper gives no values for 75 % / i_m = 1"


def test_paper_with_adaptive_steps_reports_both_wall_times(fmus, tmp_path):
    """`hdtc paper --tolerance`: the co-simulation steps adaptively (the reference as always), the
    header says so, and the wall-time line sums the six runs' own wall times (their metrics.json)."""
    completed = hdtc("paper", "--out", tmp_path, "--no-plots", "--quiet", "--tolerance", "1e-3")
    assert completed.returncode == 0, completed.stderr
    assert "(interface-jacobian, adaptive steps, tolerance 0.001)" in completed.stdout
    line = next(l for l in completed.stdout.splitlines() if l.startswith("wall time of the six runs"))
    summaries = {solver: [json.loads(p.read_text()) for p in sorted(tmp_path.glob(f"*/{solver}/metrics.json"))]
                 for solver in ("cosimulation", "reference")}
    assert [len(s) for s in summaries.values()] == [6, 6], summaries
    assert all(s["step_control"] == "adaptive" and s["tolerance"] == 1e-3 for s in summaries["cosimulation"])
    cosim, reference = (sum(s["wall_time"] for s in summaries[k]) for k in ("cosimulation", "reference"))
    steps = sum(s["communication_steps"] for s in summaries["cosimulation"])
    assert f"co-simulation {cosim:.2f} s ({steps} communication steps), reference {reference:.2f} s" in line, line
    assert "the FMUs' code was loaded once before, in " in line, line  # a one-time cost, as scipy's import
    assert hdtc("paper", "--step", "0.1", "--tolerance", "1e-3").returncode == 2


def test_bad_scenario_gives_one_line_and_exit_code_2(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(f'[scenario]\nname = "bad"\ndata = "{DATA / "powertrain.toml"}"\n[inputs]\nfuel_supply = 2.0\n')
    completed = hdtc("run", bad, "--out", tmp_path)
    assert completed.returncode == 2
    assert "Traceback" not in completed.stderr
    assert completed.stderr.strip().count("\n") == 0, completed.stderr
    assert f"{bad}: [inputs] fuel_supply = 2: must be <= 1" in completed.stderr


def test_check_validates_without_running(fmus):
    completed = hdtc("check", CASE, ROOT / "scenarios" / "hill_start_15pct.toml")
    assert completed.returncode == 0, completed.stdout + completed.stderr
    assert "2 scenario(s) checked, 0 problem(s)" in completed.stdout


def test_check_data_only_reads_the_data_and_opens_no_fmu(tmp_path):
    """`hdtc check --data-only`: a scenario whose FMU files do not exist passes (none is opened), a
    data error in one is still found, naming file, field and range; without the flag the missing
    FMU is a problem."""
    text = (ROOT / "scenarios" / "tip_in.toml").read_text().replace('"../data/', f'"{(ROOT / "data").as_posix()}/')
    text = text.replace("[scenario]\n", '[scenario]\nengine_fmu = "nowhere/Engine.fmu"\n', 1)
    good, bad = tmp_path / "good.toml", tmp_path / "bad.toml"
    good.write_text(text)
    bad.write_text(text.replace("[parameters]\n", "[parameters]\nwheel_radius = -5.0\n", 1))
    completed = hdtc("check", "--data-only", good)
    assert completed.returncode == 0, completed.stdout + completed.stderr
    assert "1 scenario(s) checked, 0 problem(s)" in completed.stdout
    completed = hdtc("check", "--data-only", bad)
    assert completed.returncode != 0 and "wheel_radius = -5" in completed.stdout, completed.stdout
    completed = hdtc("check", good)
    assert completed.returncode != 0 and "Engine.fmu" in completed.stdout, completed.stdout


def broken_vehicle(fmus, folder: Path) -> Path:
    """A copy of Vehicle.fmu whose steps fail from t = 1 s (fmi2Discard with a message)."""
    target = folder / "BrokenVehicle.fmu"
    with zipfile.ZipFile(fmus[1]) as source, zipfile.ZipFile(target, "w") as copy:
        for info in source.infolist():
            data = source.read(info)
            if info.filename == "resources/Vehicle.py":
                package = data.decode().split("from ")[1].split(".vehicle")[0]
                data = (f"from {package}.vehicle import VehicleSlave\nfrom {package}.slave import StepRejected\n\n\n"
                        "class Vehicle(VehicleSlave):\n    def advance(self, step):\n"
                        "        if self.time >= 1.0:\n            raise StepRejected('test: the road ends here')\n"
                        "        return super().advance(step)\n").encode()
            copy.writestr(info, data)
    return target


def test_failing_fmu_gives_exit_code_3_and_incomplete_results(fmus, tmp_path):
    vehicle = broken_vehicle(fmus, tmp_path)
    scenario = tmp_path / "broken.toml"
    scenario.write_text(CASE.read_text().replace('data = "../../data/paper/powertrain.toml"',
                                                 f'data = "{DATA / "powertrain.toml"}"\nvehicle_fmu = "{vehicle}"'))
    completed = hdtc("run", scenario, "--out", tmp_path / "out")
    assert completed.returncode == 3, completed.stdout + completed.stderr
    summary = json.loads((tmp_path / "out" / "fuel100_im1.5" / "cosimulation" / "metrics.json").read_text())
    assert summary["complete"] is False
    assert "fmi2DoStep at t = 1 s returned Discard" in summary["error"]
    assert "test: the road ends here" in summary["error"]
    assert "INCOMPLETE RUN" in (tmp_path / "out" / "fuel100_im1.5" / "cosimulation" / "report.md").read_text()


def test_regress_one_scenario(fmus):
    completed = hdtc("regress", CASE, "--quiet")
    assert completed.returncode == 0, completed.stdout + completed.stderr
    assert "0 failure(s)" in completed.stdout


def test_j643_command_reproduces_the_bundled_file(tmp_path):
    out = tmp_path / "converter_j643.toml"
    completed = hdtc("j643", DATA / "converter_lambda.toml", "--out", out, "--diameter", "0.11", "--density", "870")
    assert completed.returncode == 0, completed.stderr
    assert out.read_text() == (DATA / "converter_j643.toml").read_text()
