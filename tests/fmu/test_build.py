"""The built FMUs: validators, completeness of modelDescription.xml, reproducibility."""
import hashlib
import zipfile
from xml.etree import ElementTree

import pytest

from hdtc.fmu.build import build_all, validation_problems
from hdtc_fmi.variables import FMU_VARIABLES


def model_description(path):
    with zipfile.ZipFile(path) as archive:
        return ElementTree.fromstring(archive.read("modelDescription.xml"))


def test_both_validators_report_no_problem(fmus):
    for path in fmus:
        problems = validation_problems(path)
        assert problems == [], f"{path.name}: {problems}"


@pytest.mark.parametrize("model", ["Engine", "Vehicle"])
def test_model_description_is_complete(fmus, model):
    root = model_description(fmus[0] if model == "Engine" else fmus[1])
    assert "generationDateAndTime" not in root.attrib, "no build date: same sources, same file"
    units = {unit.get("name") for unit in root.find("UnitDefinitions")}
    experiment = root.find("DefaultExperiment")
    assert float(experiment.get("stopTime")) > 0 and float(experiment.get("stepSize")) > 0
    assert float(experiment.get("stopTime")) / float(experiment.get("stepSize")) <= 1000, (
        "fmpy would coarsen the step beyond 1000 steps")
    variables = list(root.find("ModelVariables"))
    assert [v.get("name") for v in variables] == [v.name for v in FMU_VARIABLES[model]]
    for element in variables:
        assert element.get("description"), f"{element.get('name')} has no description"
        real = element.find("Real")
        if real is not None:
            assert real.get("unit") in units, f"{element.get('name')}: unit {real.get('unit')!r} not defined"
    speed_units = root.find("UnitDefinitions/Unit[@name='rad/s']")
    assert speed_units.find("DisplayUnit").get("name") == "rpm"


def _dependencies(root, name):
    index = {v.get("name"): k for k, v in enumerate(root.find("ModelVariables"), start=1)}
    names = {k: n for n, k in index.items()}
    for unknown in root.find("ModelStructure/Outputs"):
        if int(unknown.get("index")) == index[name]:
            return {names[int(i)] for i in unknown.get("dependencies").split()}
    raise AssertionError(f"{name} is not listed in ModelStructure/Outputs")


def test_dependencies_of_the_exchanged_variables(fmus):
    engine, vehicle = (model_description(p) for p in fmus)
    assert _dependencies(vehicle, "turbine_speed") == set(), "turbine_speed depends on the state only"
    assert _dependencies(engine, "turbine_torque") == {"turbine_speed"}
    assert _dependencies(vehicle, "dynamic_factor") == {"turbine_torque"}
    assert _dependencies(engine, "pump_speed") == set()


def test_fuel_supply_is_bounded(fmus):
    root = model_description(fmus[0])
    fuel = root.find("ModelVariables/ScalarVariable[@name='fuel_supply']/Real")
    assert (float(fuel.get("min")), float(fuel.get("max"))) == (0.0, 1.0)


def test_same_sources_give_the_same_bytes(tmp_path):
    first = build_all(tmp_path / "a", validate=False, out=lambda m: None)
    second = build_all(tmp_path / "b", validate=False, out=lambda m: None)
    for a, b in zip(first, second):
        assert hashlib.sha256(a.read_bytes()).hexdigest() == hashlib.sha256(b.read_bytes()).hexdigest(), a.name
    engine, vehicle = (model_description(p) for p in first)
    assert engine.get("guid") != vehicle.get("guid")
