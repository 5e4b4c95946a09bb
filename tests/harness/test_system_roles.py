"""A system of FMUs from its description alone (docs/architecture.md): a sampled FMU the master has
never seen, a constant-pedal Driver built here with pythonfmu (tests/fmu_sources/Driver.py), joins
a scenario's system through its instance and connection only and drives the engine's fuel supply."""
import subprocess
import sys
import zipfile
from dataclasses import replace
from pathlib import Path
from xml.etree import ElementTree

import pytest

from hdtc.cosim.master import run_cosimulation
from hdtc.cosim.system import Connection, Instance, scenario_system
from hdtc.scenarios.scenario import load_scenario

from support import ROOT, relative_error

PAPER = ROOT / "scenarios" / "paper"
COMPARED = ("dynamic_factor_max", "speed_at_dynamic_factor_max", "max_speed", "max_acceleration", "time_0_100_kmh")


@pytest.fixture(scope="module")
def driver_fmu(tmp_path_factory):
    """Driver.fmu, built with pythonfmu, its two outputs given the units the connections need
    (pythonfmu writes none)."""
    folder = tmp_path_factory.mktemp("driver")
    completed = subprocess.run([str(Path(sys.executable).with_name("pythonfmu")), "build", "-f",
                                str(ROOT / "tests" / "fmu_sources" / "Driver.py"), "-d", str(folder)],
                               capture_output=True, text=True, timeout=300)
    assert completed.returncode == 0, completed.stderr
    fmu = folder / "Driver.fmu"
    with zipfile.ZipFile(fmu) as archive:
        members = {info: archive.read(info.filename) for info in archive.infolist()}
    for info in members:
        if info.filename == "modelDescription.xml":
            root = ElementTree.fromstring(members[info])
            units = ElementTree.Element("UnitDefinitions")
            for name in ("1", "s"):
                ElementTree.SubElement(units, "Unit", name=name)
            root.insert(list(root).index(root.find("CoSimulation")) + 1, units)
            for variable in root.find("ModelVariables"):
                unit = {"fuel_supply": "1", "decision_time": "s", "pedal": "1"}[variable.get("name")]
                variable.find("Real").set("unit", unit)
            members[info] = ElementTree.tostring(root, encoding="utf-8", xml_declaration=True)
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as archive:
        for info, data in members.items():
            archive.writestr(info, data)
    return fmu


def driven_system(scenario, fmu, pedal):
    """The scenario's system with the Driver sampled every 0.1 s feeding the engine's fuel supply
    (instead of the run's input), the engine starting at that fuel supply."""
    system = scenario_system(scenario)
    engine = system.instance("engine")
    start = {"fuel_supply": pedal, "initial_fuel_supply": pedal}
    instances = tuple(replace(i, parameters={**i.parameters, **start}) if i is engine else i
                      for i in system.instances)
    return replace(system, instances=instances + (Instance("driver", "Driver", fmu, {"pedal": pedal}, 0.1),),
                   connections=system.connections + (Connection("driver", "fuel_supply", "engine", "fuel_supply"),),
                   driven=tuple(d for d in system.driven if (d[0], d[1]) != ("fuel_supply", "engine")))


@pytest.mark.parametrize("pedal, like", [(0.75, "fuel75_im1.5"), (0.5, "fuel50_im1.5")])
def test_a_sampled_driver_joins_the_system_through_its_description(fmus, driver_fmu, pedal, like):
    """On the 75 % case's scenario, the Driver's pedal, not the scenario's fuel supply, drives the
    engine: at 0.75 the run gives that case's figures, at 0.5 the 50 % case's, each within 1e-4 (the
    tolerance; the sampled FMU changes where the adaptive steps fall, not the physics)."""
    scenario = load_scenario(PAPER / "fuel75_im1.5.toml")
    run = run_cosimulation(scenario, system=driven_system(scenario, driver_fmu, pedal))
    assert run.complete, run.error
    expected = run_cosimulation(load_scenario(PAPER / f"{like}.toml")).metrics
    for key in COMPARED:
        error = relative_error(run.metrics[key], expected[key])
        assert error < 1e-4, f"{key}: {run.metrics[key]!r} driven at {pedal} against {like}'s {expected[key]!r} ({error:.1e})"
