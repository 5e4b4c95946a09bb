"""The built FMUs: validators, completeness of modelDescription.xml, reproducibility."""
import hashlib
import re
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


@pytest.mark.parametrize("name", ["Powertrain", "AutomaticPowertrain"])
def test_the_containers_are_validated_and_described_like_the_fmus(fmus, name):
    """Each container passes both validators, names the project as author with its licence (the
    toolbox wrote "Proprietary"), and gives every Real variable a defined unit and a description."""
    from support import built_container

    container = built_container(name)
    assert validation_problems(container) == [], name
    root = model_description(container)
    assert (root.get("author"), root.get("license")) == ("hdtc-fmu", "MIT")
    units = {unit.get("name") for unit in root.find("UnitDefinitions")}
    for variable in root.find("ModelVariables"):
        real = variable.find("Real")
        if real is not None:
            assert real.get("unit") in units, f"{name}: {variable.get('name')} has unit {real.get('unit')!r}"
        if variable.get("causality") != "independent":
            assert variable.get("description"), f"{name}: {variable.get('name')} has no description"
    speed = next(v for v in root.find("ModelVariables") if v.get("name") == "vehicle_speed").find("Real")
    assert (speed.get("unit"), speed.get("displayUnit")) == ("m/s", "km/h")


@pytest.mark.parametrize("model", ["Engine", "Vehicle", "ShiftControl"])
def test_model_description_is_complete(fmus, model):
    root = model_description(fmus[("Engine", "Vehicle", "ShiftControl").index(model)])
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
    display = {"rad/s": "rpm", "m/s": "km/h"}
    for unit in root.find("UnitDefinitions"):
        if unit.get("name") in display:
            assert unit.find("DisplayUnit").get("name") == display[unit.get("name")], unit.get("name")


def _dependencies(root, name):
    index = {v.get("name"): k for k, v in enumerate(root.find("ModelVariables"), start=1)}
    names = {k: n for n, k in index.items()}
    for unknown in root.find("ModelStructure/Outputs"):
        if int(unknown.get("index")) == index[name]:
            return {names[int(i)] for i in unknown.get("dependencies").split()}
    raise AssertionError(f"{name} is not listed in ModelStructure/Outputs")


def test_dependencies_of_the_exchanged_variables(fmus):
    engine, vehicle, shift_control = (model_description(p) for p in fmus)
    assert _dependencies(vehicle, "turbine_speed") == set(), "turbine_speed depends on the state only"
    assert _dependencies(vehicle, "gear") == set() and _dependencies(vehicle, "shift_in_progress") == set()
    decision_inputs = {"vehicle_speed", "fuel_supply", "speed_ratio", "shift_in_progress", "lockup_engagement"}
    for command in ("gear_command", "lockup_command"):  # a decision acts at its sample: feedthrough there
        assert _dependencies(shift_control, command) == decision_inputs, command
    assert _dependencies(shift_control, "decision_time") == set()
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
    guids = [model_description(p).get("guid") for p in first]
    assert len(set(guids)) == len(guids) == 3, guids


def altered_copy(source, target, edit):
    """A copy of an FMU with its modelDescription.xml passed through `edit` (text → text)."""
    with zipfile.ZipFile(source) as archive, zipfile.ZipFile(target, "w") as copy:
        for info in archive.infolist():
            data = archive.read(info)
            if info.filename == "modelDescription.xml":
                data = edit(data.decode()).encode()
            copy.writestr(info, data)
    return target


def test_the_built_fmus_conform_to_these_sources(fmus):
    from hdtc.fmu.build import conformance_problems

    assert conformance_problems(fmus[0], "Engine") == []
    assert conformance_problems(fmus[1], "Vehicle") == []


@pytest.mark.parametrize("edit, problem", [
    (lambda text: text.replace('guid="{', 'guid="{0', 1), "is not the one `hdtc build` gives Engine from these sources"),
    (lambda text: text.replace('valueReference="1"', 'valueReference="2"', 1),
     "value reference 2 (Real) is used by both 'friction_torque' and 'flywheel_inertia'"),
    (lambda text: text.replace('name="turbine_torque"', 'name="turbine_moment"', 1),
     "variable 'turbine_torque' (output) is missing"),
    (lambda text: re.sub(r'(name="fuel_supply"[^>]*)causality="input"', r'\1causality="parameter"', text),
     "variable 'fuel_supply' has causality 'parameter', the variable table 'input'"),
])
def test_hdtc_check_catches_fmus_that_differ_from_what_the_build_writes(fmus, tmp_path, edit, problem):
    from hdtc.fmu.build import conformance_problems

    copy = altered_copy(fmus[0], tmp_path / "Engine.fmu", edit)
    problems = conformance_problems(copy, "Engine")
    assert any(problem in p for p in problems), problems


def test_each_python_source_ships_its_hash_checked_bytecode(fmus):
    """Every resources/*.py has a __pycache__ entry for this interpreter whose PEP 552 header is
    "hash-based, checked" with the hash of that very source, so an import after a fresh unpack
    reads it instead of compiling (and a stale one would be recompiled, never used)."""
    import importlib.util
    import sys

    for path in fmus:
        with zipfile.ZipFile(path) as archive:
            names = set(archive.namelist())
            sources = [n for n in names if n.startswith("resources/") and n.endswith(".py")]
            assert sources, path.name
            for name in sources:
                folder, _, file_name = name.rpartition("/")
                cached = f"{folder}/__pycache__/{file_name[:-3]}.{sys.implementation.cache_tag}.pyc"
                assert cached in names, f"{path.name}: no {cached}"
                header = archive.read(cached)[:16]
                assert header[:4] == importlib.util.MAGIC_NUMBER, f"{path.name}: {cached} is for another Python"
                assert int.from_bytes(header[4:8], "little") == 0b11, f"{path.name}: {cached} is not hash-checked"
                assert header[8:16] == importlib.util.source_hash(archive.read(name)), f"{path.name}: {cached} is stale"


@pytest.mark.parametrize("model, absent", [
    ("Engine", ("physics/reference.py", "physics/metrics.py", "physics/fixed_step.py", "fmi/vehicle.py",
                "fmi/shift_control.py")),
    ("Vehicle", ("physics/reference.py", "physics/metrics.py", "physics/fixed_step.py", "fmi/engine.py",
                 "physics/lockup_stepping.py")),
    ("ShiftControl", ("physics/reference.py", "physics/metrics.py", "physics/stepping.py", "fmi/engine.py",
                      "fmi/vehicle.py")),
])
def test_an_fmu_archive_carries_only_the_modules_its_script_imports(fmus, model, absent):
    """The bundled packages are cut to what the FMU's script imports (docs/fmus.md): the Engine does
    not carry the monolithic reference, the metrics or the other FMUs' slaves."""
    import re
    import zipfile

    with zipfile.ZipFile(fmus[("Engine", "Vehicle", "ShiftControl").index(model)]) as archive:
        modules = set()
        for name in archive.namelist():  # resources/_hdtc_<package>_<model>_<digest>/<module>.py
            found = re.fullmatch(r"resources/_hdtc_(physics|fmi)_[a-z]+_[0-9a-f]+/([a-z_]+\.py)", name)
            if found:
                modules.add(f"{found.group(1)}/{found.group(2)}")
    assert {"fmi/slave.py", "fmi/variables.py", "physics/units.py"} <= modules, sorted(modules)
    assert not modules & set(absent), sorted(modules & set(absent))
