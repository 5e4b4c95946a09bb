"""Scenario files: every scenario in the repository loads; bad ones fail with a clear message."""
import shutil

import pytest

from harness.fmus import FmuInstance
from harness.master import connection_problems
from harness.regression import all_scenario_files
from harness.scenario import ScenarioError, load_scenario

from support import DATA, ROOT

BASE = f"""
[scenario]
name = "probe"
data = "{DATA / 'powertrain.toml'}"

[parameters]
planetary_ratio = 1.5

[inputs]
fuel_supply = 1.0

[coupling]
communication_step = 0.05

[[events]]
time = 10.0
fuel_supply = 0.5
"""


def test_every_repository_scenario_loads():
    files = all_scenario_files()
    assert len(files) >= 10
    for path in files:
        scenario = load_scenario(path)
        assert scenario.expected is not None, f"{path} has no [expected] metrics"
        assert "hdtc regen" in scenario.expected.source


def write(tmp_path, text, name="probe.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


CASES = [
    ("[inputs]\nfuel_supply = 1.0", "[inputs]\nfuel_supply = 1.0\nfuel = 2", "[inputs] unknown key 'fuel'"),
    ("fuel_supply = 1.0\n\n[coupling]", 'fuel_supply = "full"\n\n[coupling]', "[inputs] fuel_supply = 'full': must be a number"),
    ("fuel_supply = 1.0\n\n[coupling]", "fuel_supply = 1.2\n\n[coupling]", "[inputs] fuel_supply = 1.2: must be <= 1"),
    ("communication_step = 0.05", "communication_step = 0.0", "[coupling] communication_step = 0: must be > 0 s"),
    ("communication_step = 0.05", "communication_step = -0.01", "[coupling] communication_step = -0.01: must be > 0 s"),
    ("communication_step = 0.05", 'communication_step = 0.05\nscheme = "magic"',
     "[coupling] scheme = 'magic': must be one of 'interface-jacobian', 'gauss-seidel', 'jacobi', 'iterative'"),
    ("time = 10.0", "time = 10.01", "[events[0]] time = 10.01 s is not on the communication grid of step 0.05 s"),
    ("planetary_ratio = 1.5", "planetary_ratio = 1.5\nplanetary_gear = 2.0",
     "[parameters] planetary_gear is not a model parameter"),
    ("planetary_ratio = 1.5", "planetary_ratio = -1.5", "[parameters] planetary_ratio = -1.5: must be > 0"),
    ("planetary_ratio = 1.5", "planetary_ratio = 1.5\ncoupling_start_speed_ratio = 0.95",
     "coupling_start_speed_ratio = 0.95: must be <= 0.9"),
    ('name = "probe"', 'name = "probe"\nengine_fmu = "missing/Engine.fmu"', "[scenario] engine_fmu: no such file"),
    ("[[events]]", "[extras]\nx = 1\n[[events]]", "unknown table [extras]"),
    ('name = "probe"\n', "", "[scenario] missing key 'name'"),
    ("fuel_supply = 0.5\n", "", "[events[0]] time = 10: the event changes nothing"),
    ("[[events]]", '[record]\nvariables = ["engine.torque_of_doom"]\n[[events]]',
     "[record] variables entry 'engine.torque_of_doom' is not an FMU output; allowed: engine.reducer_torque"),
    ("[[events]]", '[record]\nvariables = ["vehicle.vehicle_speed"]\n[[events]]',
     "[record] variables entry 'vehicle.vehicle_speed' is recorded already"),
    ("[[events]]", "[record]\ninterval = 0.07\n[[events]]", "[record] interval = 0.07 s is not on the communication grid"),
]


@pytest.mark.parametrize("old, new, message", CASES)
def test_bad_scenarios_name_file_key_and_what_is_allowed(tmp_path, old, new, message):
    assert old in BASE, "test setup"
    path = write(tmp_path, BASE.replace(old, new, 1))
    with pytest.raises(ScenarioError) as caught:
        load_scenario(path)
    text = str(caught.value)
    assert text.startswith(str(path)), text
    assert message in text, text


def test_missing_scenario_and_bad_toml(tmp_path):
    with pytest.raises(ScenarioError, match="no such scenario file"):
        load_scenario(tmp_path / "none.toml")
    with pytest.raises(ScenarioError, match="not valid TOML"):
        load_scenario(write(tmp_path, "[scenario\nname = 1"))


def test_bad_data_file_named_through_the_scenario(tmp_path):
    folder = tmp_path / "data"
    shutil.copytree(DATA, folder)
    (folder / "powertrain.toml").write_text((folder / "powertrain.toml").read_text().replace(
        "mass_kg = 1200.0", "mass_kg = 0.0"))
    path = write(tmp_path, BASE.replace(str(DATA / "powertrain.toml"), str(folder / "powertrain.toml")))
    with pytest.raises(ScenarioError, match=r"\[vehicle\] mass_kg = 0: must be > 0 kg"):
        load_scenario(path)


def test_connection_with_incompatible_causality_or_unit_is_reported(fmus):
    """The Vehicle FMU where the Engine FMU should be: causality and units cannot match."""
    engine, vehicle = FmuInstance(fmus[1], "wrong"), FmuInstance(fmus[1], "vehicle")
    problems = connection_problems(engine, vehicle)
    text = "\n".join(problems)
    assert "engine.turbine_speed has causality 'output', the connection needs 'input'" in text
    assert "engine.turbine_torque has causality 'input', the connection needs 'output'" in text
    assert "engine FMU Vehicle.fmu has no variable 'fuel_supply'" in text
    assert connection_problems(FmuInstance(fmus[0], "e"), FmuInstance(fmus[1], "v")) == []


def test_relative_paths_resolve_against_the_scenario_file():
    scenario = load_scenario(ROOT / "scenarios" / "j643_converter.toml")
    assert scenario.model_parameters.converter_file == str(DATA / "converter_j643.toml")
    assert scenario.model_data.test_conditions is not None, "the J643 file was loaded for the reference"


def test_extra_recorded_outputs_reach_the_series(fmus):
    from harness.runs import cosimulate

    scenario = load_scenario(ROOT / "scenarios" / "coast_down_overrun.toml")
    series = cosimulate(scenario).series
    after_cut = series["time"] > 70.0  # the pump has run down to the turbine speed
    assert series["reducer_torque"][after_cut] == pytest.approx(-20.0 * 0.35 / 0.96), "motored engine in overrun"
    assert (series["speed_ratio"][after_cut] > 1.0).all()
