"""The lock-up clutch through the harness: the locked-mode coupling (stable with the engine's
inertia term at the default step and at 4x it; the added-mass instability without it), each FMU
alone with a lock-up command, and what the runs report."""
import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

from hdtc.cosim.master import run_cosimulation
from hdtc.results.runs import cosimulate, solve
from hdtc.scenarios.scenario import load_scenario
from hdtc_physics.assembly import make_powertrain
from hdtc_physics.lockup import added_mass_ratio

from support import DATA, ROOT, csv_number, relative_error

LOCKED = ROOT / "scenarios" / "automatic" / "locked_first_gear.toml"
FMPY = str(Path(sys.executable).with_name("fmpy"))
COMPARED = ("dynamic_factor_max", "max_speed", "max_acceleration")


@pytest.mark.parametrize("scheme, step", [("interface-jacobian", 0.05), ("interface-jacobian", 0.2), ("iterative", 0.2)])
def test_locked_mode_is_stable_and_accurate_at_the_default_step_and_at_four_times_it(fmus, scheme, step):
    """Stuck throughout (no release), every figure within 1e-4 of the reference (measured: 1.2e-5
    on v_max at 0.2 s, round-off on D_max and j_max); the iterative scheme keeps its prediction
    while stuck (its torque ramps would count the inertia twice)."""
    reference = solve(load_scenario(LOCKED)).metrics
    run = cosimulate(load_scenario(LOCKED, communication_step=step, scheme=scheme))
    assert run.complete and run.lockups == [] and run.metrics["locked_time_share"] == pytest.approx(1.0)
    for key in COMPARED:
        assert relative_error(run.metrics[key], reference[key]) < 1e-4, (key, run.metrics[key], reference[key])


def test_without_the_inertia_term_the_coupling_is_wrong_and_past_r_1_unstable(fmus):
    """The study's two findings: for this engine (r = 0.82) leaving dM_T/d(alpha_T) out passes the
    throttle step with no inertia behind it (D_max far too high, > 50 %); with a 5 kg.m2 flywheel
    (r = 1.33 > 1) plain Gauss-Seidel's oscillation grows until the clutch slips, over and over
    (more than 20 sticks and releases), while the scheme with the term stays stuck and exact."""
    reference = solve(load_scenario(LOCKED)).metrics
    plain = run_cosimulation(load_scenario(LOCKED), carry_inertia=False).metrics
    assert relative_error(plain["dynamic_factor_max"], reference["dynamic_factor_max"]) > 0.5
    heavy = load_scenario(LOCKED, flywheel_inertia=5.0)
    model = make_powertrain(heavy.model_data)
    assert added_mass_ratio(model.engine_side, model.vehicle_side) == pytest.approx(1.33, abs=0.01)
    gauss_seidel = cosimulate(load_scenario(LOCKED, flywheel_inertia=5.0, scheme="gauss-seidel"))
    assert len(gauss_seidel.lockups) > 20 and gauss_seidel.metrics["locked_time_share"] < 0.9
    assert any("passes the engine's inertia torque a step late" in w for w in gauss_seidel.warnings)
    carried = cosimulate(heavy)
    assert carried.lockups == []
    heavy_reference = solve(heavy).metrics
    for key in COMPARED:
        assert relative_error(carried.metrics[key], heavy_reference[key]) < 1e-4, key


def simulate(fmu, inputs, tmp_path, *options):
    source = tmp_path / "input.csv"
    source.write_text(inputs)
    out = tmp_path / "out.csv"
    completed = subprocess.run([FMPY, "simulate", str(fmu), "--input-file", str(source), "--output-file", str(out),
                                *options], capture_output=True, text=True, timeout=300)
    assert completed.returncode == 0, completed.stderr
    with open(out, newline="") as handle:
        return [{k: csv_number(v) for k, v in row.items()} for row in csv.DictReader(handle)]


def test_engine_alone_locks_up_on_its_command(fmus, tmp_path):
    """Turbine held at 300 rad/s, 80 % throttle, lock-up commanded at 2 s: the capacity ramps up, the
    pump is pulled down to the turbine and sticks; then it turns at the turbine's speed (< 1 rpm
    slip), the converter carrying nothing, and the clutch heat stays."""
    rows = simulate(fmus[0], '"time","turbine_speed","fuel_supply","lockup_command"\n'
                             '0,300,0.8,0\n2,300,0.8,0\n2,300,0.8,1\n6,300,0.8,1\n', tmp_path,
                    "--stop-time", "6", "--output-interval", "0.05", "--start-values", "initial_mode", "stall")
    before, after = [r for r in rows if r["time"] < 2.0], rows[-1]
    assert all(not r["lockup_locked"] and r["lockup_engagement"] == 0.0 for r in before)
    assert before[-1]["pump_speed"] > 301.0, "the converter slips before the lock-up"
    assert after["lockup_locked"] and after["lockup_engagement"] == 1.0
    assert abs(after["pump_speed"] - 300.0) * 30.0 / 3.141592653589793 < 1.0
    assert 2.0 < after["lockup_change_time"] < 2.5 and after["lockup_clutch_heat"] > 0.0
    assert after["turbine_torque_acceleration_derivative"] < 0.0


def test_shift_control_alone_commands_the_lockup(fmus, tmp_path):
    """The comfort lock-up schedule in 4th (closes above 70 km/h at a speed ratio above 0.8): with a
    vehicle speed ramping 16 -> 30 m/s over 14 s (in 4th throughout: above its downshift lines) and a
    speed ratio of 0.9, the command closes at the first sample above 70 km/h (19.44 m/s: t = 3.5 s),
    on the output one sample later."""
    schedule = DATA / "four_speed_comfort_lockup_schedule.toml"
    rows = simulate(fmus[2], '"time","vehicle_speed","speed_ratio","fuel_supply"\n0,16,0.9,0.3\n14,30,0.9,0.3\n',
                    tmp_path, "--stop-time", "14", "--start-values", "schedule_file", str(schedule),
                    "initial_gear", "4")
    first = next(r["time"] for r in rows if r["lockup_command"] == 1.0)
    assert first == pytest.approx(3.6, abs=1e-9)
    assert all(r["gear_command"] == 4 for r in rows)


def test_run_json_reports_the_lockup(fmus, tmp_path):
    scenario = ROOT / "scenarios" / "automatic" / "kick_down_lockup.toml"
    completed = subprocess.run([sys.executable, "-m", "hdtc", "run", str(scenario), "--out", str(tmp_path / "o"),
                                "--json", "--quiet"], capture_output=True, text=True, timeout=300)
    assert completed.returncode == 0, completed.stderr
    [run] = json.loads(completed.stdout)
    assert [e["event"] for e in run["lockups"]] == ["release"] and 0.3 < run["lockups"][0]["time"] < 0.6
    assert 0.0 < run["locked_time_share"] < 0.02 and run["units"]["locked_time_share"] == "1"
    header = (tmp_path / "o" / "kick_down_lockup" / "cosimulation" / "series.csv").read_text().splitlines()[0]
    assert "lockup_engagement" in header and "lockup_slip" in header
    metrics = json.loads((tmp_path / "o" / "kick_down_lockup" / "cosimulation" / "metrics.json").read_text())
    assert metrics["lockups"] == run["lockups"]


@pytest.mark.parametrize("overrides", [{"lockup_torque_capacity": 1.0}, {"lockup_engage_time": 0.01}],
                         ids=["a clutch that cannot hold", "a 10 ms engagement"])
def test_edge_clutches_agree_with_the_reference(fmus, overrides):
    """A locked start with a clutch that cannot hold releases at t = 0 in both (the reference has
    no crossing to find there); a 10 ms engagement, over within one step, passes the Vehicle its
    capacity's mean rate over the step (not the ramp's own, 50 times too much): the same shifts
    and lock-up events as the reference, D_max, v_max and 0-100 km/h within 1e-3."""
    name = "kick_down_lockup" if "lockup_torque_capacity" in overrides else "four_speed_lockup"
    scenario = load_scenario(ROOT / "scenarios" / "automatic" / f"{name}.toml", **overrides)
    reference, cosim = solve(scenario), cosimulate(scenario)
    assert [s["time"] for s in cosim.shifts] == pytest.approx([s["time"] for s in reference.shifts], abs=1e-9)
    assert [e["event"] for e in cosim.lockups] == [e["event"] for e in reference.lockups]
    for ours, theirs in zip(cosim.lockups, reference.lockups):
        assert ours["time"] == pytest.approx(theirs["time"], rel=1e-3, abs=1e-6)
    for key in ("dynamic_factor_max", "max_speed", "time_0_100_kmh"):  # 0-100 km/h None from a cruise
        if reference.metrics[key] is None:
            assert cosim.metrics[key] is None, key
            continue
        assert relative_error(cosim.metrics[key], reference.metrics[key]) < 1e-3, key


def _with_decision_delay(tmp_path, delay):
    """kick_down_lockup.toml with `decision_delay` in its [transmission] (None: as shipped)."""
    source = ROOT / "scenarios" / "automatic" / "kick_down_lockup.toml"
    if delay is None:
        return source
    text = source.read_text().replace('"../../data/', f'"{(ROOT / "data").as_posix()}/')
    path = tmp_path / f"kick_down_lockup_delay_{delay}.toml"
    path.write_text(text.replace("initial_gear = 4\n", f"initial_gear = 4\ndecision_delay = {delay}\n"))
    return path


@pytest.mark.parametrize("delay, start", [(None, 0.5), (0.1, 0.7)])
def test_a_kick_down_from_locked_cruise_starts_when_the_lockup_has_opened(fmus, tmp_path, delay, start):
    """Decided at t = 0 (the throttle floored from a locked cruise), the lock-up open command acts
    at once and the clutch's engagement reaches 0 after lockup_engage_time = 0.5 s, at a sample:
    the 4-2 shift starts there, at 0.5 s, in the co-simulation (default steps, fixed 0.05 s) and the
    reference alike. A decision delay of one sample (0.1 s) delays the open command and the shift
    command by a sample each: 0.7 s (the controller's timing before 2026-12-22)."""
    path = _with_decision_delay(tmp_path, delay)
    scenario = load_scenario(path)
    runs = {"reference": solve(scenario), "default": cosimulate(scenario),
            "fixed 0.05 s": cosimulate(load_scenario(path, communication_step=0.05))}
    for name, run in runs.items():
        first = run.shifts[0]
        assert (first["from"], first["to"]) == (4, 2), (name, first)
        assert first["time"] == pytest.approx(start, abs=1e-9), f"{name}: the kick-down started at {first['time']} s"
