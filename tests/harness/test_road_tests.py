"""Road-test figures through the harness: the steady start, the kick-down run, where they appear."""
import json
import subprocess
import sys

import numpy as np
import pytest

import hdtc
from hdtc.studies.paper import PAPER_FOLDER
from hdtc_physics.road_tests import SPEED_80_KMH, SPEED_120_KMH

from support import ROOT

CASE = PAPER_FOLDER / "fuel100_im1.5.toml"


@pytest.mark.parametrize("solver", ["reference", "cosimulation"])
def test_the_steady_state_at_80_kmh_is_stationary(fmus, solver):
    """Started steady at 80 km/h and kept at the cruise fuel, the car stays at 80 km/h."""
    steady = hdtc.load_scenario(CASE, initial_mode="steady", initial_speed=SPEED_80_KMH)
    cruise = steady.run.initial_fuel_supply
    run = (hdtc.reference if solver == "reference" else hdtc.cosimulate)(
        CASE, initial_mode="steady", initial_speed=SPEED_80_KMH, fuel_supply=cruise, max_time=60.0)
    speed = run.data["vehicle_speed"]
    assert np.max(np.abs(speed - SPEED_80_KMH)) < 1e-9 * SPEED_80_KMH, np.max(np.abs(speed - SPEED_80_KMH))
    assert np.max(np.abs(run.data["pump_acceleration"])) < 1e-6
    assert run.metrics["cruise_fuel_supply_80_kmh"] == pytest.approx(cruise, rel=1e-12)


def test_the_kick_down_run_starts_steady_at_80_and_stops_at_120(fmus):
    scenario = hdtc.load_scenario(CASE)
    kick = scenario.kick_down_variant()
    assert kick.run.events == () and kick.run.stop_speed == SPEED_120_KMH
    assert kick.run.fuel_supply == 1.0 and 0.0 < kick.run.initial_fuel_supply < 1.0
    run = hdtc.reference(scenario)
    elastic = run.kick_down
    assert elastic.data["vehicle_speed"][0] == pytest.approx(SPEED_80_KMH, rel=1e-12)
    assert elastic.data["vehicle_speed"][-1] == pytest.approx(SPEED_120_KMH, rel=1e-9)
    assert run.metrics["time_80_120_kmh"] == pytest.approx(elastic.simulated_time, rel=1e-9)


def test_more_fuel_gives_shorter_times_and_a_steeper_start(fmus):
    """From the paper cases' expected values (the reference): at each planetary ratio."""
    for ratio in ("1", "1.5"):
        figures = [hdtc.load_scenario(PAPER_FOLDER / f"fuel{fuel}_im{ratio}.toml").expected.metrics
                   for fuel in (50, 75, 100)]
        for key in ("time_0_100_kmh", "time_0_400_m", "time_0_1000_m", "time_80_120_kmh"):
            values = [f[key] for f in figures]
            assert values[0] > values[1] > values[2], f"i_m {ratio} {key}: {values}"
        grades = [f["max_start_grade_percent"] for f in figures]
        assert grades[0] < grades[1] < grades[2]


def test_the_paper_car_reaches_400_m_before_100_kmh(fmus):
    for case in ("fuel100_im1", "fuel100_im1.5"):
        metrics = hdtc.load_scenario(PAPER_FOLDER / f"{case}.toml").expected.metrics
        assert metrics["time_0_400_m"] < metrics["time_0_100_kmh"]


def test_json_has_null_where_a_figure_is_not_reached(fmus, tmp_path):
    scenario = tmp_path / "short.toml"
    scenario.write_text(CASE.read_text().replace('data = "../../data/paper/powertrain.toml"',
                                                 f'data = "{ROOT / "data" / "paper" / "powertrain.toml"}"')
                        .replace("max_time = 900.0", "max_time = 20.0"))
    completed = subprocess.run([sys.executable, "-m", "hdtc", "reference", scenario, "--json", "--no-plots", "--out",
                                tmp_path / "out"], capture_output=True, text=True, timeout=300)
    assert completed.returncode == 0, completed.stderr
    entry = json.loads(completed.stdout)[0]
    assert entry["time_0_100_kmh"] is None and entry["time_0_1000_m"] is None
    assert isinstance(entry["time_80_120_kmh"], float) and entry["units"]["time_0_100_kmh"] == "s"
