"""Warnings a run earns: one line each on stderr from `hdtc run` / `hdtc reference` (stdout stays
the results, JSON with --json), and in metrics.json; none where nothing is amiss."""
import json

import pytest

from hdtc_physics.units import rad_s_to_rpm

from support import DATA, ROOT, hdtc_in_process, run_warnings

DOWNHILL = f"""[scenario]
name = "downhill"
data = "{DATA / 'powertrain.toml'}"
[initial]
mode = "idle"
[inputs]
fuel_supply = 0.0
road_grade_percent = -100.0
[stop]
max_time = 60.0
steady_state = false
"""


warnings_of = run_warnings


def test_a_lockup_run_under_a_plain_coupling_warns_on_stderr(fmus, tmp_path):
    """Gauss–Seidel passes the locked engine's inertia torque a step late (D_max far off): the
    README promises a warning, so `hdtc run` prints it, not only metrics.json."""
    code, stdout, stderr = hdtc_in_process(["run", ROOT / "scenarios" / "automatic" / "locked_first_gear.toml",
                                            "--scheme", "gauss-seidel", "--json", "--no-plots", "--out",
                                            tmp_path / "o"], tmp_path)
    assert code == 0, stderr
    [warning] = warnings_of(stderr)
    assert warning.startswith("hdtc run: warning: locked_first_gear [cosimulation]: the lock-up clutch was stuck "
                              "for 100 % of the run with the gauss-seidel scheme"), warning
    json.loads(stdout)  # stdout stays JSON
    metrics = json.loads((tmp_path / "o" / "locked_first_gear" / "cosimulation" / "metrics.json").read_text())
    assert any("gauss-seidel" in w for w in metrics["warnings"])


@pytest.mark.parametrize("command", ["run", "reference"])
def test_an_engine_driven_past_its_speed_limit_warns(fmus, tmp_path, command):
    """A 45° descent with the fuel off drives the engine far past 6913 rpm, where the full-load
    torque falls to zero: both solvers say so, with the run's own top engine speed."""
    scenario = tmp_path / "downhill.toml"
    scenario.write_text(DOWNHILL)
    code, _, stderr = hdtc_in_process([command, scenario, "--no-plots", "--out", tmp_path / "o"], tmp_path)
    assert code == 0, stderr
    [warning] = warnings_of(stderr)
    solver = "cosimulation" if command == "run" else "reference"
    series = (tmp_path / "o" / "downhill" / solver / "series.csv").read_text().splitlines()
    column = series[0].split(",").index("engine_speed")
    top = max(float(row.split(",")[column]) for row in series[1:])
    assert f"the engine reached {rad_s_to_rpm(top):,.0f} rpm" in warning, (warning, rad_s_to_rpm(top))
    assert "its speed limit (6,913 rpm" in warning, warning


def test_a_paper_run_warns_of_nothing(fmus, tmp_path):
    code, _, stderr = hdtc_in_process(["run", ROOT / "scenarios" / "paper" / "fuel100_im1.5.toml", "--no-plots",
                                       "--quiet", "--out", tmp_path / "o"], tmp_path)
    assert code == 0 and stderr == "", stderr


def test_fixed_steps_warn_where_a_shift_synchronises_between_them(fmus, tmp_path):
    """kick_down_lockup at fixed 0.05 s: its shifts synchronise between steps (the 4-2 first, at
    17.323 s), and D_max in gear lies at the 2-3's (gear 3's value there, extrapolated), so the run
    says so (and the default, which takes a sample there, does not); a run
    from a cruise, with none of the road-test marks on its plots, raises no Python warning either."""
    import warnings

    scenario = ROOT / "scenarios" / "automatic" / "kick_down_lockup.toml"
    code, _, stderr = hdtc_in_process(["run", scenario, "--step", "0.05", "--no-plots", "--out", tmp_path / "f"],
                                      tmp_path)
    assert code == 0, stderr
    assert any("the shift at 17.323 s synchronises between the fixed 0.05 s steps" in line
               for line in warnings_of(stderr)), stderr
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a matplotlib warning (an empty legend) fails the command
        code, _, stderr = hdtc_in_process(["run", scenario, "--out", tmp_path / "d"], tmp_path)
    assert code == 0, stderr
    assert warnings_of(stderr) == [], stderr


def test_a_car_far_from_real_ones_is_warned_of_its_data_and_shifts(fmus, tmp_path):
    """four_speed (the paper's data in four gears): the turbine's 41 % of the car's kinetic energy,
    the stall at 0.33 of the torque peak's speed and a 5.73 s upshift with 289 kJ of clutch heat,
    one line each with the numbers, by `hdtc run` and (the first two, before running) `hdtc check`;
    the sedan example (realistic data) has none of them, and neither has the paper's own car."""
    four_speed = ROOT / "scenarios" / "automatic" / "four_speed.toml"
    code, _, stderr = hdtc_in_process(["run", four_speed, "--no-plots", "--out", tmp_path / "f"], tmp_path)
    assert code == 0, stderr
    turbine, stall, shift = run_warnings(stderr, data=True)
    assert "the turbine holds 41% of the car's kinetic energy in the top gear (turbine_inertia = 0.9 kg.m2" in turbine
    assert "the engine stalls at 0.33 of the engine speed of its largest torque" in stall
    assert "the 2-3 shift at 51.6 s lasted 5.73 s with 289 kJ of clutch heat" in shift
    report = (tmp_path / "f" / "four_speed" / "cosimulation" / "report.md").read_text()
    assert "## Warnings" in report and "289 kJ" in report
    code, stdout, _ = hdtc_in_process(["check", "--data-only", four_speed], tmp_path)
    assert code == 0 and stdout.count("\nwarn ") == 2, stdout
    for quiet in (ROOT / "examples" / "sedan_five_speed.toml", ROOT / "scenarios" / "paper" / "fuel100_im1.toml"):
        code, stdout, _ = hdtc_in_process(["check", "--data-only", quiet], tmp_path)
        assert code == 0 and "warn " not in stdout, stdout
