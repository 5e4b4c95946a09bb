"""Data files: the paper set loads; every kind of bad input raises one clear DataError."""
import shutil

import pytest

from hdtc_physics.data import DataError, load_converter_characteristic, load_full_load_curve, load_powertrain
from hdtc_physics.units import rpm_to_rad_s

from support import DATA


def test_paper_data_set_loads_in_si(paper_data):
    p = paper_data.parameters
    assert (p.mass, p.wheel_radius, p.final_drive_ratio, p.reducer_ratio) == (1200.0, 0.273, 8.5, 0.35)
    assert p.idle_speed == pytest.approx(rpm_to_rad_s(800.0), rel=1e-15), "idle speed converted from rpm"
    assert p.full_load_curve_file.endswith("engine_full_load.toml")
    assert paper_data.test_conditions is None


@pytest.fixture
def data_copy(tmp_path):
    """A writable copy of data/paper and a function that edits one of its files."""
    folder = tmp_path / "data"
    shutil.copytree(DATA, folder)

    def edit(name, old, new):
        path = folder / name
        text = path.read_text()
        assert old in text, f"test setup: {old!r} not in {name}"
        path.write_text(text.replace(old, new, 1))
        return path

    return folder, edit


POWERTRAIN_CASES = [
    # (old text, new text, words the message must contain)
    ("mass_kg = 1200.0", "mass_kg = -1200.0", ["[vehicle] mass_kg", "-1200", "must be in [100, 100000] kg"]),
    ("mass_kg = 1200.0", "mass_kg = 1e9", ["[vehicle] mass_kg", "must be in [100, 100000] kg"]),
    ("mass_kg = 1200.0", 'mass_kg = "heavy"', ["[vehicle] mass_kg", "'heavy'", "must be a number"]),
    ("mass_kg = 1200.0", "mass_kg = nan", ["[vehicle] mass_kg", "nan", "finite"]),
    ("mass_kg = 1200.0", "mass_kg = inf", ["[vehicle] mass_kg", "inf", "finite"]),
    ("planetary_efficiency = 0.98", "planetary_efficiency = 1.02",
     ["[driveline] planetary_efficiency", "1.02", "in (0, 1]"]),
    ("efficiency = 0.96", "efficiency = 0.0", ["[reducer] efficiency", "in (0, 1]"]),
    ("coupling_start_speed_ratio = 0.9", "coupling_start_speed_ratio = 1.0",
     ["coupling_start_speed_ratio", "in (0, 1)"]),
    ('rotating_mass = "physical"', 'rotating_mass = "double"', ["rotating_mass", "'double'", '"physical"', '"paper"']),
    ('mode = "stall"', 'mode = "parked"', ["[initial_state] mode", '"stall"', '"idle"']),
    ("idle_speed_rpm = 800.0", "idle_speed_rpm = -800.0", ["[initial_state] idle_speed_rpm", "-800",
                                                           "must be in [100, 5000] rpm"]),
    ("mass_kg = 1200.0", "mass_kg = 1200.0\nmas_kg = 1.0", ["[vehicle] unknown key 'mas_kg'", "allowed keys"]),
    ("mass_kg = 1200.0\n", "", ["[vehicle] missing key 'mass_kg'", "Vehicle mass"]),
    ("[reducer]", "[reducr]", ["unknown table [reducr]"]),
    ('kind = "hdtc-powertrain"', 'kind = "hdtc-converter"', ["[meta] kind", "must be of kind 'hdtc-powertrain'"]),
    ("schema_version = 1", "schema_version = 2", ["[meta] schema_version", "must be 1"]),
    ("mass_kg = 1200.0", "mass_kg = = 1200", ["not valid TOML"]),
    ('full_load_curve = "engine_full_load.toml"', 'full_load_curve = "missing.toml"', ["missing.toml", "no such data file"]),
]


@pytest.mark.parametrize("old, new, words", POWERTRAIN_CASES)
def test_bad_powertrain_file(data_copy, old, new, words):
    folder, edit = data_copy
    path = edit("powertrain.toml", old, new)
    with pytest.raises(DataError) as caught:
        load_powertrain(path)
    message = str(caught.value)
    assert (str(path) in message) or ("missing.toml" in message), f"file not named in: {message}"
    for word in words:
        assert word in message, f"{word!r} not in: {message}"


CONVERTER_CASES = [
    ("coefficients = [1.167, -0.1161, 9.779e-4]", "coefficients = [1.167, 0.1161, 9.779e-4]",
     "converter_lambda.toml", ["efficiency k*i", "must be <= 1"]),
    ("coefficients = [0.972, 5.073e-14, 3.313e-5]", "coefficients = [-0.972, 5.073e-14, 3.313e-5]",
     "converter_lambda.toml", ["lambda_p(0) = -0.972", "must be > 0"]),
    ('lambda_speed_unit = "rev/s"', 'lambda_speed_unit = "rpm/s"', "converter_lambda.toml",
     ["[converter] lambda_speed_unit", "'rpm/s'", "'rev/s'"]),
    ("valid_speed_ratio = [0.0, 0.9]", "valid_speed_ratio = [0.1, 0.9]", "converter_lambda.toml",
     ["start at speed ratio 0.1", "must cover 0"]),
    ("[0.05, 1.16119744475, 514.1345152446108]", "[0.0, 1.16119744475, 514.1345152446108]", "converter_j643.toml",
     ["[converter] points[1]", "must be greater than the previous row's 0", "strictly increasing"]),
    ("[0.05, 1.16119744475, 514.1345152446108]", "[0.05, 1.16119744475, 0.0]", "converter_j643.toml",
     ["[converter] points[1]", "capacity factor must be > 0 rpm/sqrt(N.m)"]),
    ("[0.05, 1.16119744475, 514.1345152446108]", "[0.05, 1.16119744475]", "converter_j643.toml",
     ["[converter] points[1]", "must be [speed ratio, torque ratio, capacity factor"]),
    ('capacity_factor_unit = "rpm/sqrt(N.m)"', 'capacity_factor_unit = "rpm/sqrt(lbf.ft)"', "converter_j643.toml",
     ["capacity_factor_unit", "'rpm/sqrt(lbf.ft)'", "'rad/s/sqrt(N.m)'"]),
    ("test_diameter_m = 0.11", "test_diameter_m = -0.11", "converter_j643.toml",
     ["[converter] test_diameter_m", "-0.11", "must be > 0"]),
]


ENGINE_CASES = [
    ("[1000, 136.5]", "[700, 136.5]", "engine_full_load_table.toml",
     ["[full_load] points[2]", "700 must be greater than the previous row's 800"]),
    ('speed_unit = "rpm"', 'speed_unit = "rps"', "engine_full_load_table.toml", ["speed_unit", "'rps'"]),
    ('torque_unit = "N.m"', 'torque_unit = "lbf.ft"', "engine_full_load.toml", ["torque_unit", "'N.m'"]),
    ("coefficients = [43.37, 5.064, 4.351e-2, -7.163e-4, -6.173e-7]", "coefficients = []",
     "engine_full_load.toml", ["[full_load] coefficients", "non-empty array"]),
    ("coefficients = [43.37, 5.064, 4.351e-2, -7.163e-4, -6.173e-7]", "coefficients = [-43.37]",
     "engine_full_load.toml", ["no positive torque"]),
]


CURVE_CASES = ([(load_converter_characteristic, *case) for case in CONVERTER_CASES]
               + [(load_full_load_curve, *case) for case in ENGINE_CASES])


@pytest.mark.parametrize("loader, old, new, name, words", CURVE_CASES)
def test_bad_curve_file(data_copy, loader, old, new, name, words):
    _, edit = data_copy
    path = edit(name, old, new)
    with pytest.raises(DataError) as caught:
        loader(path)
    message = str(caught.value)
    assert str(path) in message
    for word in words:
        assert word in message, f"{word!r} not in: {message}"


def test_missing_meta_table(tmp_path):
    path = tmp_path / "bare.toml"
    path.write_text("[full_load]\nform = 'table'\n")
    with pytest.raises(DataError, match=r"missing \[meta\] table with kind = 'hdtc-full-load'"):
        load_full_load_curve(path)
