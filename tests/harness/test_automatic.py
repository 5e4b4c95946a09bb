"""The automatic transmission through the harness: the three-FMU system against the hybrid
reference, the reports, the shift map, each new FMU alone, and the system in libcosim."""
import csv
import json
import os
import subprocess
import sys
import zipfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from hdtc.interop.export import export
from hdtc.results.files import read_series_csv
from hdtc.results.runs import cosimulate, solve
from hdtc.scenarios.scenario import load_scenario
from hdtc_physics.data import load_shift_schedule
from hdtc_physics.reference import solve_reference
from hdtc_physics.shift_control import ShiftController

from support import DATA, ROOT, build_paper_model, csv_number, relative_error

AUTOMATIC = sorted((ROOT / "scenarios" / "automatic").glob("*.toml"))
FMPY = str(Path(sys.executable).with_name("fmpy"))
COMPARED = ("dynamic_factor_max", "max_speed", "time_0_100_kmh")


@pytest.fixture(scope="module", params=AUTOMATIC, ids=lambda p: p.stem)
def both(request, fmus):
    scenario = load_scenario(request.param)
    return scenario, cosimulate(scenario), solve(scenario)


def test_the_automatic_scenarios_shift_or_lock_up(both):
    scenario, cosim, reference = both
    assert scenario.transmission is not None
    assert reference.shifts or reference.metrics["locked_time_share"] > 0.0
    assert cosim.complete and reference.complete


def test_cosimulation_agrees_with_the_hybrid_reference(both):
    """Within 1e-3 on D_max, v_max, the 0-100 km/h time and the shift times (they lie on the
    controller's samples: exactly); the shifts' durations and clutch heat within 2e-3 (measured:
    up to 1.1e-3, the four-speed car's 1-2 shift)."""
    scenario, cosim, reference = both
    for key in COMPARED:
        if reference.metrics[key] is None:
            assert cosim.metrics[key] is None, key
            continue
        error = relative_error(cosim.metrics[key], reference.metrics[key])
        assert error < 1e-3, f"{scenario.name} {key}: {cosim.metrics[key]:.6g} vs {reference.metrics[key]:.6g}"
    assert [(s["from"], s["to"]) for s in cosim.shifts] == [(s["from"], s["to"]) for s in reference.shifts]
    for ours, theirs in zip(cosim.shifts, reference.shifts):
        assert ours["time"] == pytest.approx(theirs["time"], abs=1e-9), (ours, theirs)
        assert relative_error(ours["vehicle_speed"], theirs["vehicle_speed"]) < 1e-3, (ours, theirs)
        for key in ("duration", "clutch_heat"):
            assert relative_error(ours[key], theirs[key]) < 2e-3, (key, ours, theirs)


def test_lockup_agrees_with_the_hybrid_reference(both):
    """The lock-up clutch sticks and releases the same number of times, each within 1e-3 (relative)
    of the reference's event (measured: within 2e-6), and the locked time share within 1e-3; while
    stuck the slip stays below 1 rpm (the FMU carries the pump on the turbine: 0 to rounding)."""
    scenario, cosim, reference = both
    assert [e["event"] for e in cosim.lockups] == [e["event"] for e in reference.lockups]
    for ours, theirs in zip(cosim.lockups, reference.lockups):
        assert relative_error(ours["time"], theirs["time"]) < 1e-3, (ours, theirs)
    assert cosim.metrics["locked_time_share"] == pytest.approx(reference.metrics["locked_time_share"], abs=1e-3)
    data, time = cosim.data, cosim.data["time"]
    locked_from = 0.0 if scenario.model_parameters.initial_lockup_engagement > 0.0 else None
    intervals = []
    for event in cosim.lockups:  # stuck from each lock event to the next release (or the end)
        if event["event"] == "lock":
            locked_from = event["time"]
        elif locked_from is not None:
            intervals.append((locked_from, event["time"]))
            locked_from = None
    if locked_from is not None:
        intervals.append((locked_from, time[-1] + 1.0))
    for start, end in intervals:
        inside = (time > start + 0.05) & (time < end - 0.05)  # the samples a step clear of the events
        assert inside.any()
        slip_rpm = np.max(np.abs(data["lockup_slip"][inside])) * 30.0 / np.pi
        assert slip_rpm < 1.0, (scenario.name, start, end, slip_rpm)


def test_shift_times_do_not_depend_on_the_communication_step(fmus):
    """The controller's samples are communication points at any step that divides its period."""
    path = ROOT / "scenarios" / "automatic" / "kick_down.toml"
    times = {}
    for step in (0.025, 0.05, 0.1):
        run = cosimulate(load_scenario(path, communication_step=step))
        times[step] = [(s["time"], s["from"], s["to"]) for s in run.shifts]
    assert times[0.025] == times[0.05] == times[0.1]


def test_a_sample_period_off_the_grid_is_refused():
    from hdtc.core.errors import ScenarioError

    with pytest.raises(ScenarioError, match=r"\[transmission\] sample_period = 0.1 s is not on the communication grid"):
        load_scenario(ROOT / "scenarios" / "automatic" / "two_speed.toml", communication_step=0.03)


def test_a_decision_delay_that_is_no_whole_number_of_samples_is_refused(tmp_path):
    from hdtc.core.errors import ScenarioError

    path = tmp_path / "delayed.toml"
    path.write_text((ROOT / "scenarios" / "automatic" / "two_speed.toml").read_text().replace(
        "../../", str(ROOT) + "/").replace("[transmission]\n", "[transmission]\ndecision_delay = 0.15\n"))
    with pytest.raises(ScenarioError, match=r"delayed.toml: \[transmission\] decision_delay = 0.15 s: must be a whole "
                                            r"number of sample periods \(sample_period = 0.1 s\), 0 or more"):
        load_scenario(path)


def test_a_schedule_for_other_gears_is_refused(tmp_path):
    from hdtc.core.errors import ScenarioError

    text = (ROOT / "scenarios" / "automatic" / "two_speed.toml").read_text().replace(
        "data/paper/shift_schedule.toml", "data/paper/four_speed_shift_schedule.toml").replace(
        "../../", str(ROOT) + "/")
    (tmp_path / "s.toml").write_text(text)
    with pytest.raises(ScenarioError, match="the schedule is for 4 gears, the transmission has 2"):
        load_scenario(tmp_path / "s.toml")


def test_run_json_and_results_report_the_shifts(fmus, tmp_path):
    completed = subprocess.run([sys.executable, "-m", "hdtc", "run", str(ROOT / "scenarios/automatic/kick_down.toml"),
                                "--out", str(tmp_path), "--json", "--no-plots"], capture_output=True, text=True,
                               timeout=600)
    assert completed.returncode == 0, completed.stderr
    [summary] = json.loads(completed.stdout)
    assert [set(s) for s in summary["shifts"]] == [{"time", "from", "to", "vehicle_speed", "duration",
                                                    "clutch_heat"}] * len(summary["shifts"])
    assert (summary["shifts"][0]["from"], summary["shifts"][0]["to"]) == (4, 2), "the kick-down"
    gearset = summary["transmission"]
    assert gearset["gear_count"] == 4 and set(gearset["dynamic_factor_max_by_gear"]) == {"2", "3", "4"}
    assert gearset["steady_dynamic_factor_envelope_max"] > max(gearset["dynamic_factor_max_by_gear"].values())
    folder = tmp_path / "kick_down" / "cosimulation"
    assert json.loads((folder / "metrics.json").read_text())["shifts"] == summary["shifts"]
    series = read_series_csv(folder / "series.csv")
    assert set(np.unique(series["gear"])) == {2.0, 3.0, 4.0}
    report = (folder / "report.md").read_text()
    assert "## Transmission" in report
    # the schedule's path relative to the results folder, as the report's other paths are
    schedule = (ROOT / "data" / "paper" / "four_speed_comfort_schedule.toml").resolve()
    assert f"shift schedule `{os.path.relpath(schedule, folder.resolve())}`" in report, report


def test_one_gear_runs_report_no_shifts(fmus):
    run = cosimulate(load_scenario(ROOT / "scenarios" / "paper" / "fuel100_im1.5.toml"))
    assert run.shifts == [] and "transmission" not in run.summary()
    assert set(run.data["gear"]) == {1.0} and set(run.data["shift_in_progress"]) == {0.0}


def test_shift_map_command_writes_a_schedule_and_its_chart(tmp_path):
    out = tmp_path / "map.toml"
    completed = subprocess.run([sys.executable, "-m", "hdtc", "shift-map", str(DATA / "powertrain.toml"),
                                "--gear-ratios", "2.4", "1.5", "1.0", "0.75", "--out", str(out), "--json"],
                               capture_output=True, text=True, timeout=600)
    assert completed.returncode == 0, completed.stderr
    printed = json.loads(completed.stdout)
    schedule = load_shift_schedule(out)
    assert schedule.gear_count == 4 and Path(printed["plot"]).stat().st_size > 10_000
    shipped = load_shift_schedule(DATA / "four_speed_shift_schedule.toml")
    assert np.allclose(schedule.upshift, shipped.upshift, rtol=1e-6), "the shipped schedule is current"
    assert printed["upshift_kmh"][0][-1] == pytest.approx(85.341, abs=1e-3)


def test_shift_map_of_one_gear_is_refused(tmp_path):
    completed = subprocess.run([sys.executable, "-m", "hdtc", "shift-map", str(DATA / "powertrain.toml"),
                                "--out", str(tmp_path / "m.toml")], capture_output=True, text=True, timeout=600)
    assert completed.returncode == 2 and "has one gear; give the gears with --gear-ratios" in completed.stderr
    assert not (tmp_path / "m.toml").exists()


def _time_0_100(model, parameters, schedule):
    from hdtc_physics.run import RunSettings

    result = solve_reference(model, RunSettings(fuel_supply=1.0, max_time=90.0, stop_on_steady_state=False),
                             initial_mode="stall", idle_speed=parameters.idle_speed,
                             controller=ShiftController(schedule, 0.1))
    return result.metrics["time_0_100_kmh"]


def test_the_shift_map_against_uniformly_earlier_and_later_schedules():
    """The four-speed car to 100 km/h with the shift map's schedule scaled by a factor: a later
    schedule is slower (the D-curve crossing is the latest useful upshift); an earlier one is
    *faster* for this car, because each upshift's inertia phase hands the turbine's kinetic energy
    (J_t = 0.9 kg m2 at up to 1800 rad/s, more than the car's own) to the wheels through the
    clutch: the steady-state D curves do not see it (docs/model.md, section 9)."""
    model, parameters = build_paper_model(2.4, gear_count=4, gear_ratio_2=1.5, gear_ratio_3=1.0, gear_ratio_4=0.75)
    schedule = load_shift_schedule(DATA / "four_speed_shift_schedule.toml")
    at = {factor: _time_0_100(model, parameters, schedule.scaled(factor)) for factor in (0.9, 1.0, 1.05)}
    assert at[1.05] > at[1.0] + 1.0, at
    assert at[0.9] < at[1.0] - 1.0, at


def test_shift_control_alone_in_fmpy_simulate(fmus, tmp_path):
    """docs/fmus.md's example: with interop/shift_control_speed_ramp.csv (every input; the vehicle
    speed ramping 0 -> 60 m/s over 60 s at full fuel) the paper two-speed schedule upshifts at
    37.24 m/s; fmpy records a step's outputs before it sets the next inputs, so the decision on the
    speed of 37.3 s shows at 37.4 s. No input is missing, so fmpy warns of none."""
    out = tmp_path / "out.csv"
    completed = subprocess.run([FMPY, "simulate", str(fmus[2]), "--input-file",
                                str(ROOT / "interop" / "shift_control_speed_ramp.csv"), "--output-file", str(out)],
                               capture_output=True, text=True, timeout=300)
    assert completed.returncode == 0, completed.stderr
    assert "missing input" not in completed.stdout + completed.stderr, completed.stdout
    with open(out, newline="") as handle:
        rows = list(csv.DictReader(handle))
    first = next(float(r["time"]) for r in rows if csv_number(r["gear_command"]) == 2)
    assert first == pytest.approx(37.4, abs=1e-9)
    assert all(csv_number(r["lockup_command"]) == 0.0 for r in rows)


def test_vehicle_alone_shifts_on_its_gear_command(fmus, tmp_path):
    """Two gears, a constant 150 N.m, gear 2 commanded at 10 s: one inertia phase, then gear 2."""
    commands = tmp_path / "gear.csv"
    commands.write_text('"time","gear_command"\n0,1\n10,1\n10,2\n30,2\n')
    out = tmp_path / "out.csv"
    completed = subprocess.run([FMPY, "simulate", str(fmus[1]), "--input-file", str(commands), "--stop-time", "30",
                                "--output-interval", "0.05", "--start-values", "gear_count", "2", "planetary_ratio",
                                "1.5", "gear_ratio_2", "1.0", "turbine_torque", "150", "--output-file", str(out)],
                               capture_output=True, text=True, timeout=300)
    assert completed.returncode == 0, completed.stderr
    with open(out, newline="") as handle:
        rows = [{k: csv_number(v) for k, v in r.items()} for r in csv.DictReader(handle)]
    shifting = [r["time"] for r in rows if r["shift_in_progress"]]
    assert shifting[0] == pytest.approx(10.05) and rows[-1]["gear"] == 2
    assert rows[-1]["last_shift_duration"] == pytest.approx(shifting[-1] - 10.0, abs=0.05)
    assert rows[-1]["clutch_heat"] > 0.0


AUTOMATIC = sorted(p.stem for p in (ROOT / "scenarios" / "automatic").glob("*.toml"))


@pytest.mark.parametrize("name, kind", [(name, "osp") for name in AUTOMATIC]
                         + [("two_speed", "ssp"), ("four_speed_lockup", "ssp")])
def test_the_three_fmu_system_in_libcosim(fmus, tmp_path, name, kind):
    """Every automatic scenario exported with the ShiftControl FMU: libcosim's fixed-step Jacobi run
    (every output read before any input changes) equals the harness's `jacobi` run to rounding,
    over its shifts, lock-ups and kick-downs (the first 90 s of each)."""
    scenario = load_scenario(ROOT / "scenarios" / "automatic" / f"{name}.toml")
    stop = min(scenario.run.max_time, 90.0)
    scenario = replace(scenario, coupling=replace(scenario.coupling, scheme="jacobi", step_control="fixed"),
                       run=replace(scenario.run, max_time=stop))
    record = cosimulate(scenario)
    files = export(scenario, kind, tmp_path / "system")
    system = files[0].parent if kind == "osp" else files[1]
    out = tmp_path / "trace.csv"
    completed = subprocess.run([sys.executable, "-m", "hdtc", "libcosim", str(system), "--kind", kind, "--step",
                                "0.05", "--stop", repr(stop), "--out", str(out)], capture_output=True, text=True,
                               timeout=600, cwd=ROOT)
    assert completed.returncode == 0, completed.stderr
    trace = read_series_csv(out)
    for column in ("vehicle_speed", "turbine_speed"):
        harness = record.data[column][1:len(trace["time"]) + 1]
        error = np.max(np.abs(trace[column] - harness) / np.maximum(np.abs(harness), 1.0))
        assert error < 1e-9, f"{name} ({kind}): {column} differs by {error:.2e}"
    if name == "two_speed":
        ratio = trace["turbine_speed"] / np.maximum(trace["vehicle_speed"], 1e-9)
        assert len(record.shifts) == 1 and ratio[0] > 1.4 * ratio[-1], "libcosim shifted too"


def test_an_exported_ssp_of_a_shipped_scenario_travels(fmus, tmp_path):
    """The .ssp of four_speed_lockup refers to its lock-up schedule inside the ShiftControl FMU it
    carries (every shipped schedule is bundled), so moved to another folder, with the export's
    folder gone, it runs in libcosim as it did: the harness's jacobi to rounding."""
    import shutil

    scenario = load_scenario(ROOT / "scenarios" / "automatic" / "four_speed_lockup.toml")
    scenario = replace(scenario, coupling=replace(scenario.coupling, scheme="jacobi", step_control="fixed"),
                       run=replace(scenario.run, max_time=90.0))
    archive = export(scenario, "ssp", tmp_path / "exported", note="")[1]
    with zipfile.ZipFile(archive) as ssp:
        ssd = ssp.read("SystemStructure.ssd").decode()
    assert "data/four_speed_lockup_schedule.toml" in ssd and str(ROOT) not in ssd, "no absolute path"
    moved = tmp_path / "elsewhere" / "moved.ssp"
    moved.parent.mkdir()
    shutil.move(archive, moved)
    shutil.rmtree(tmp_path / "exported")
    out = tmp_path / "trace.csv"
    completed = subprocess.run([sys.executable, "-m", "hdtc", "libcosim", str(moved), "--kind", "ssp", "--step",
                                "0.05", "--stop", "90", "--out", str(out)], capture_output=True, text=True,
                               timeout=600, cwd=tmp_path)
    assert completed.returncode == 0, completed.stderr
    trace = read_series_csv(out)
    harness = cosimulate(scenario).data["vehicle_speed"][1:len(trace["time"]) + 1]
    error = np.max(np.abs(trace["vehicle_speed"] - harness) / np.maximum(harness, 1.0))
    assert error < 1e-9, f"the moved system differs by {error:.2e}"
