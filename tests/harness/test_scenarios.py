"""Scenario files: every scenario in the repository loads; bad ones fail with a clear message."""
import shutil

import pytest

from hdtc.cosim.fmus import FmuInstance
from hdtc.cosim.master import connection_problems
from hdtc.cosim.system import scenario_system
from hdtc.studies.regression import scenario_files
from hdtc.scenarios.scenario import load_scenario
from hdtc.core.errors import ScenarioError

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
    files = scenario_files(ROOT / "scenarios")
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
    ("communication_step = 0.05", "communication_step = 0.0", "[coupling] communication_step = 0: must be >= 1e-05 s"),
    ("communication_step = 0.05", "communication_step = -0.01", "[coupling] communication_step = -0.01: must be >= 1e-05 s"),
    ("communication_step = 0.05", "communication_step = nan", "[coupling] communication_step = nan: must be finite"),
    ("communication_step = 0.05", "communication_step = 1e-4",
     "a run of max_time = 900 s at communication step 0.0001 s takes 9,000,000 steps, more than the 2,000,000 allowed"),
    ('name = "probe"', 'name = "../escape"', "[scenario] name = '../escape': must not be \".\" or contain \"..\""),
    ('name = "probe"', 'name = "a/b"', "[scenario] name = 'a/b': may contain only letters, digits"),
    ('name = "probe"', 'name = ""', "[scenario] name = '': must not be empty"),
    ('name = "probe"', f'name = "{"x" * 101}"', "is 101 characters long: at most 100"),
    ("fuel_supply = 1.0\n\n[coupling]", "fuel_supply = 1.0\nroad_grade_percent = 150.0\n\n[coupling]",
     "[inputs] road_grade_percent = 150: must be <= 100 % (100 tan u, at most 45 degrees either way)"),
    ("fuel_supply = 1.0\n\n[coupling]", "fuel_supply = 1.0\nbrake_force = 1e12\n\n[coupling]",
     "[inputs] brake_force = 1e+12: must be <= 100000 N"),
    ("[[events]]", "[initial]\nspeed = -5.0\n[[events]]", "[initial] speed = -5: must be >= 0 m/s"),
    ("[[events]]", "[stop]\nmax_time = 5.0\n[[events]]",
     "[events[0]] time = 10 s: must be before the end of the run, max_time = 5 s"),
    ("[[events]]", "[stop]\nmax_time = 100.0\nmin_time = 200.0\n[[events]]", "[stop] min_time = 200: must be <= 100 s"),
    ("[[events]]", "[stop]\nmax_time = 100.0\n[record]\ninterval = 200.0\n[[events]]",
     "[record] interval = 200: must be <= 100 s (at most the run's max_time = 100 s)"),
    ("fuel_supply = 0.5\n", "fuel_supply = 0.5\n[[events]]\ntime = 10.0\nbrake_force = 10.0\n",
     "[events[1]] time = 10 s: events[0] is at the same time; give both changes in one event"),
    ("[[events]]", "[stop]\nmax_time = 1e9\n[[events]]", "[stop] max_time = 1e+09: must be <= 36000 s"),
    ("communication_step = 0.05", 'communication_step = 0.05\nscheme = "magic"',
     "[coupling] scheme = 'magic': must be one of 'interface-jacobian', 'gauss-seidel', 'jacobi', 'iterative'"),
    ("time = 10.0", "time = 10.01", "[events[0]] time = 10.01 s is not on the communication grid of step 0.05 s"),
    ("planetary_ratio = 1.5", "planetary_ratio = 1.5\nplanetary_gear = 2.0",
     "[parameters] planetary_gear is not a model parameter"),
    ("planetary_ratio = 1.5", "planetary_ratio = -1.5", "[parameters] planetary_ratio = -1.5: must be in [0.2, 10]"),
    ("planetary_ratio = 1.5", "planetary_ratio = 1.5\ncoupling_start_speed_ratio = 0.95",
     "coupling_start_speed_ratio = 0.95: must be <= 0.9"),
    ('name = "probe"', 'name = "probe"\nengine_fmu = "missing/Engine.fmu"', "[scenario] engine_fmu: no such file"),
    ("[[events]]", "[extras]\nx = 1\n[[events]]", "unknown table [extras]"),
    ('name = "probe"\n', "", "[scenario] missing key 'name'"),
    ("fuel_supply = 1.0\n\n[coupling]", "fuel_suply = 1.0\n\n[coupling]",
     "[inputs] missing key 'fuel_supply' (the table has 'fuel_suply': did you mean 'fuel_supply'?)"),
    ("[inputs]\nfuel_supply = 1.0", "[inputs]\nfuel_supply = 1.0\nroad_grade_percnt = 2",
     "[inputs] unknown key 'road_grade_percnt' (did you mean 'road_grade_percent'?); allowed keys:"),
    ("fuel_supply = 0.5\n", "", "[events[0]] time = 10: the event changes nothing"),
    ("[[events]]", '[record]\nvariables = ["engine.torque_of_doom"]\n[[events]]',
     "[record] variables entry 'engine.torque_of_doom' is not an FMU output; allowed: engine.lockup_change_time"),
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
    with pytest.raises(ScenarioError, match=r"\[vehicle\] mass_kg = 0: must be in \[100, 100000\] kg"):
        load_scenario(path)


def test_connection_with_incompatible_causality_or_unit_is_reported(fmus):
    """The Vehicle FMU where the Engine FMU should be: causality and units cannot match; the
    Engine where the ShiftControl should be: its variables are missing."""
    system = scenario_system(load_scenario(ROOT / "scenarios" / "automatic" / "two_speed.toml"))
    right = {"engine": FmuInstance(fmus[0], "e"), "vehicle": FmuInstance(fmus[1], "v"),
             "shift_control": FmuInstance(fmus[2], "s")}
    assert connection_problems(system, right) == []
    text = "\n".join(connection_problems(system, {**right, "engine": FmuInstance(fmus[1], "wrong")}))
    assert "engine.turbine_speed has causality 'output', the connection needs 'input'" in text
    assert "engine.turbine_torque has causality 'input', the connection needs 'output'" in text
    assert "engine FMU Vehicle.fmu has no variable 'fuel_supply'" in text
    text = "\n".join(connection_problems(system, {**right, "shift_control": FmuInstance(fmus[0], "wrong")}))
    assert "shift_control FMU Engine.fmu has no variable 'gear_command'" in text
    assert "shift_control.speed_ratio has causality 'output', the connection needs 'input'" in text


def test_relative_paths_resolve_against_the_scenario_file():
    scenario = load_scenario(ROOT / "scenarios" / "j643_converter.toml")
    assert scenario.model_parameters.converter_file == str(DATA / "converter_j643.toml")
    assert scenario.model_data.test_conditions is not None, "the J643 file was loaded for the reference"


def test_extra_recorded_outputs_reach_the_series(fmus):
    from hdtc.results.runs import cosimulate

    scenario = load_scenario(ROOT / "scenarios" / "coast_down_overrun.toml")
    series = cosimulate(scenario).data
    after_cut = series["time"] > 70.0  # the pump has run down to the turbine speed
    assert series["reducer_torque"][after_cut] == pytest.approx(-20.0 * 0.35 / 0.96), "motored engine in overrun"
    assert (series["speed_ratio"][after_cut] > 1.0).all()


def test_overrides_get_the_checks_of_the_file_itself(tmp_path):
    path = write(tmp_path, BASE)
    scenario = load_scenario(path, planetary_ratio=1.0, fuel_supply=0.75, communication_step=0.1, name="other")
    assert (scenario.model_parameters.planetary_ratio, scenario.run.fuel_supply) == (1.0, 0.75)
    assert (scenario.coupling.communication_step, scenario.name, scenario.record_every) == (0.1, "other", 1)
    with pytest.raises(ScenarioError, match=r"\[events\[0\]\] time = 10 s is not on the communication grid of step 0.3 s"):
        load_scenario(path, communication_step=0.3)
    with pytest.raises(ScenarioError, match=r"\[inputs\] fuel_supply = 2: must be <= 1"):
        load_scenario(path, fuel_supply=2.0)
    with pytest.raises(ScenarioError, match="unknown override 'fuel'; allowed: brake_force, communication_step"):
        load_scenario(path, fuel=1.0)


@pytest.mark.parametrize("solver", ["cosimulate", "solve"])
def test_a_coarse_record_interval_thins_the_series_not_the_figures(fmus, tmp_path, solver):
    """Every run is recorded at every communication step; `[record] interval` only thins what is
    kept. The figures of a 7.5 s interval equal those of every step (1e-12: the same numbers)."""
    from hdtc.results import runs

    text = BASE.replace("[[events]]", "[stop]\nmax_time = 60.0\nsteady_state = false\n[[events]]")
    fine = getattr(runs, solver)(load_scenario(write(tmp_path, text)))
    coarse = getattr(runs, solver)(load_scenario(write(tmp_path, text + "[record]\ninterval = 7.5\n")))
    for key in ("dynamic_factor_max", "speed_at_dynamic_factor_max", "max_acceleration", "time_0_400_m"):
        assert coarse.metrics[key] == pytest.approx(fine.metrics[key], rel=1e-12, abs=1e-12), key
    assert list(coarse.data["time"]) == pytest.approx([0.0, 7.5, 15.0, 22.5, 30.0, 37.5, 45.0, 52.5, 60.0])
    assert len(fine.data["time"]) == 1201


def test_a_scenario_is_read_once_and_its_variants_derived_from_it(tmp_path):
    """The kick-down run of the road tests and any other variant come from the tables the scenario
    was loaded from: with the file gone (or changed) after loading, they are still the scenario's."""
    source = (ROOT / "scenarios" / "tip_in.toml").read_text().replace('"../data/', f'"{(ROOT / "data").as_posix()}/')
    path = tmp_path / "tip_in.toml"
    path.write_text(source)
    scenario = load_scenario(path)
    expected = scenario.kick_down_variant()
    path.unlink()
    variant = scenario.kick_down_variant()
    assert variant is not None and variant.run == expected.run and variant.initial_speed == pytest.approx(80 / 3.6)
    assert scenario.with_overrides(mass=1500.0).model_parameters.mass == 1500.0
