"""The container FMU under `fmpy simulate`, the FMUs in a C host, and the README's fmpy commands."""
import csv
import os
import re
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
import pytest

import fmpy
from hdtc.results.runs import solve
from hdtc.scenarios.scenario import load_scenario
from hdtc_physics.metrics import compute_metrics

from support import ROOT, build_paper_model, built_container, csv_number, relative_error

FMPY = str(Path(sys.executable).with_name("fmpy"))


def read_csv(path):
    with open(path, newline="") as handle:
        rows = list(csv.DictReader(handle))
    return {name: np.array([csv_number(row[name]) for row in rows]) for name in rows[0]}


PAPER_CASES = ("fuel100_im1", "fuel50_im1", "fuel75_im1", "fuel100_im1.5", "fuel75_im1.5", "fuel50_im1.5")


def simulate_container(container, scenario, stop: float, output: Path) -> dict:
    """`fmpy simulate` of Powertrain.fmu with a paper case's planetary ratio and fuel supply as start
    values, at the reference's 0.05 s output grid: its result columns."""
    completed = subprocess.run([FMPY, "simulate", str(container), "--output-interval", "0.05", "--stop-time", str(stop),
                                "--start-values", "vehicle.planetary_ratio", str(scenario.model_parameters.planetary_ratio),
                                "fuel_supply", str(scenario.run.fuel_supply), "--output-file", str(output)],
                               capture_output=True, text=True, timeout=900)
    assert completed.returncode == 0, completed.stderr
    return read_csv(output)


def paper_case(case):
    return load_scenario(ROOT / "scenarios" / "paper" / f"{case}.toml")


@pytest.mark.parametrize("case", PAPER_CASES)
def test_container_fmu_follows_the_reference_on_each_paper_case(fmus, tmp_path, case):
    """Powertrain.fmu (its defaults: the paper data, stall start) through `fmpy simulate` with each
    case's fuel supply and planetary ratio as start values, over the first 10 s (the stall start
    and the steepest acceleration): speed, acceleration, dynamic factor, engine speed and turbine
    torque within 1e-4 of the monolithic reference at every output instant, relative to their
    largest values (measured: at most 8.4e-6, the acceleration at i_m = 1.5). A start value that
    did not arrive would be off by percents."""
    scenario = paper_case(case)
    reference = solve(scenario).data
    series = simulate_container(built_container(), scenario, 10.0, tmp_path / f"{case}.csv")
    count = len(series["time"])
    assert np.allclose(series["time"], reference["time"][:count], rtol=0, atol=1e-9), "the same output instants"
    for key in ("vehicle_speed", "acceleration", "dynamic_factor", "engine_speed", "turbine_torque"):
        expected = reference[key][:count]
        error = np.max(np.abs(series[key] - expected)) / np.max(np.abs(expected))
        assert error < 1e-4, f"{case} {key}: the container is {error:.2e} off the reference"


def test_container_fmu_matches_the_reference_over_a_whole_run(fmus, tmp_path):
    """The whole of fuel100_im1.5 (to the reference's end, 145 s) through the container: every figure
    of Table 5 (D_max, V_Dmax, v_max, j_max) within 1e-3 of the reference. The container steps
    Gauss–Seidel at 1 ms with the torque rate linked: D_max about 6e-4 high (docs/interop.md)."""
    scenario = paper_case("fuel100_im1.5")
    reference = solve(scenario)
    series = simulate_container(built_container(), scenario, np.ceil(reference.simulated_time / 0.05) * 0.05,
                                tmp_path / "run.csv")
    side = build_paper_model(scenario.model_parameters.planetary_ratio)[0].vehicle_side
    metrics = compute_metrics(series, rolling_resistance_coefficient=side.rolling_resistance_coefficient,
                              rotating_mass_coefficient=side.rotating_mass_coefficient, gravity=side.gravity)
    for key in ("dynamic_factor_max", "speed_at_dynamic_factor_max", "max_speed", "max_acceleration"):
        error = relative_error(metrics[key], reference.metrics[key])
        assert error < 1e-3, f"{key}: container {metrics[key]:.6g}, reference {reference.metrics[key]:.6g}, " \
                             f"error {error:.2e}"


def test_automatic_container_shifts_as_the_hybrid_reference(fmus, tmp_path):
    """AutomaticPowertrain.fmu with the paper's two gears as start values (its ShiftControl carries
    the paper's two-speed schedule): the shift of the hybrid reference of
    scenarios/automatic/two_speed.toml, begun within a sample of it (the container's first-order
    coupling puts the slowly rising speed across the line one sample, 0.1 s, early: commanded at
    59.0 s against 59.1 s, first seen in progress at the 59.05 s output), the 0-100 km/h time within
    2e-3 (measured 1.1e-3, the container's first-order coupling error in gear 1), the inertia
    phase's D peak, the clutch torque's rise at the end of the upshift and so sensitive to when the
    shift began, within 5e-3 (measured 2.5e-3), and D_max in gear, gear 2's limit at the
    synchronisation, which the 0.05 s output samples up to 0.05 s late, within 1e-2 (8.7e-3)."""
    from hdtc.results.runs import solve
    from hdtc.scenarios.scenario import load_scenario

    container = built_container("AutomaticPowertrain")
    reference = solve(load_scenario(ROOT / "scenarios" / "automatic" / "two_speed.toml"))
    output = tmp_path / "automatic.csv"
    completed = subprocess.run([FMPY, "simulate", str(container), "--output-interval", "0.05", "--stop-time", "120",
                                "--start-values", "vehicle.gear_count", "2", "vehicle.planetary_ratio", "1.5",
                                "vehicle.gear_ratio_2", "1.0", "--output-file", str(output)],
                               capture_output=True, text=True, timeout=900)
    assert completed.returncode == 0, completed.stderr
    series = read_csv(output)
    shifting = series["time"][series["shift_in_progress"] == 1.0]
    [shift] = reference.shifts
    assert abs(shifting[0] - shift["time"]) <= 0.1 + 1e-9, (shifting[0], shift)
    assert shifting[-1] - shifting[0] == pytest.approx(shift["duration"], abs=0.1)
    side = build_paper_model(1.5)[0].vehicle_side
    metrics = compute_metrics(series, rolling_resistance_coefficient=side.rolling_resistance_coefficient,
                              rotating_mass_coefficient=side.rotating_mass_coefficient, gravity=side.gravity)
    assert relative_error(metrics["time_0_100_kmh"], reference.metrics["time_0_100_kmh"]) < 2e-3
    # the inertia phase's peak within 5e-3; the figure in gear is gear 2's limit at the
    # synchronisation, which the container's 0.05 s output grid samples up to 0.05 s after it
    assert relative_error(metrics["dynamic_factor_max_in_shifts"],
                          reference.metrics["dynamic_factor_max_in_shifts"]) < 5e-3
    assert relative_error(metrics["dynamic_factor_max"], reference.metrics["dynamic_factor_max"]) < 1e-2


def test_container_start_values_work_before_and_after_setup_experiment(fmus):
    """A master may set start values before or after fmi2SetupExperiment (FMI 2.0): the XML start
    of engine.initial_mode is exactly "stall", applying every start value after setupExperiment
    initialises, and "idle" set either side of it puts the engine at its idle speed."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    container = built_container()
    description = read_model_description(str(container))
    variables = {v.name: v for v in description.modelVariables}
    assert variables["engine.initial_mode"].start == "stall"
    folder = extract(str(container))
    try:
        for when in ("before", "after"):
            slave = FMU2Slave(guid=description.guid, unzipDirectory=folder,
                              modelIdentifier=description.coSimulation.modelIdentifier, instanceName=f"c_{when}")
            slave.instantiate()
            mode = variables["engine.initial_mode"].valueReference
            if when == "before":
                slave.setString([mode], ["idle"])
            slave.setupExperiment(startTime=0.0)
            for variable in description.modelVariables:  # every start value, as a master may apply them
                if variable.causality == "parameter" and variable.type == "Real" and variable.start is not None:
                    slave.setReal([variable.valueReference], [float(variable.start)])
            if when == "after":
                slave.setString([mode], ["idle"])
            slave.enterInitializationMode()
            slave.exitInitializationMode()
            engine_speed = slave.getReal([variables["engine_speed"].valueReference])[0]
            slave.terminate()
            slave.freeInstance()
            assert engine_speed == pytest.approx(800 * np.pi / 30, rel=1e-9), f"idle set {when} setupExperiment"
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def test_container_exposes_inputs_outputs_and_parameters(fmus):
    with zipfile.ZipFile(built_container()) as archive:
        root = ElementTree.fromstring(archive.read("modelDescription.xml"))
    causality = {v.get("name"): v.get("causality") for v in root.find("ModelVariables")}
    assert {causality[n] for n in ("fuel_supply", "road_grade", "brake_force")} == {"input"}
    assert {causality[n] for n in ("vehicle_speed", "dynamic_factor", "engine_speed", "speed_ratio")} == {"output"}
    assert causality["vehicle.planetary_ratio"] == "parameter" and causality["engine.initial_mode"] == "parameter"


@pytest.mark.skipif(shutil.which("gcc") is None, reason="no C compiler (gcc) on this machine")
def test_vehicle_fmu_in_a_c_host(fmus, tmp_path):
    """interop/fmu_host.c dlopens Vehicle.fmu's binary, runs its default experiment and prints the
    vehicle speed: equal to fmpy's run. It needs libpython preloaded: without, the load fails."""
    host = tmp_path / "fmu_host"
    include = Path(fmpy.__file__).parent / "c-code"
    subprocess.run(["gcc", "-O2", "-Wall", "-Werror", "-I", str(include), "-o", str(host),
                    str(ROOT / "interop" / "fmu_host.c"), "-ldl", "-lm"], check=True, timeout=120)
    folder = tmp_path / "Vehicle"
    with zipfile.ZipFile(fmus[1]) as archive:
        archive.extractall(folder)
        root = ElementTree.fromstring(archive.read("modelDescription.xml"))
    reference = next(v.get("valueReference") for v in root.find("ModelVariables") if v.get("name") == "vehicle_speed")
    experiment = root.find("DefaultExperiment")
    arguments = [str(host), str(folder / "binaries" / "linux64" / "Vehicle.so"), (folder / "resources").as_uri(),
                 root.get("guid"), reference, experiment.get("startTime"), experiment.get("stopTime"),
                 experiment.get("stepSize")]
    libpython = Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("INSTSONAME")
    python_bin = str(Path(sys.base_prefix) / "bin")
    environment = {**os.environ, "LD_PRELOAD": str(libpython), "PATH": python_bin + os.pathsep + os.environ["PATH"]}
    environment.pop("PYTHONPATH", None)
    completed = subprocess.run(arguments, capture_output=True, text=True, timeout=300, env=environment)
    assert completed.returncode == 0, completed.stderr
    c_speed = float(completed.stdout)
    result = fmpy.simulate_fmu(str(fmus[1]), output_interval=float(experiment.get("stepSize")))
    assert c_speed == pytest.approx(float(result["vehicle_speed"][-1]), rel=1e-12)
    without = subprocess.run(arguments, capture_output=True, text=True, timeout=60,
                             env={k: v for k, v in environment.items() if k != "LD_PRELOAD"})
    assert without.returncode != 0 and "undefined symbol: _Py" in without.stderr


def readme_fmpy_commands():
    text = (ROOT / "README.md").read_text()
    return [line.strip() for line in text.splitlines() if re.match(r"\s*\.venv/bin/fmpy simulate ", line)]


def test_readme_shows_fmpy_commands_for_each_fmu():
    commands = " ".join(readme_fmpy_commands())
    for name in ("Engine.fmu", "Vehicle.fmu", "Powertrain.fmu"):
        assert name in commands
    for option in ("--output-interval", "--start-values", "--input-file"):
        assert option in commands


@pytest.mark.parametrize("command", readme_fmpy_commands())
def test_each_readme_fmpy_command_runs(fmus, tmp_path, command):
    """As the README shows it, in a fresh folder after its `mkdir -p out`: the output lands under
    out/, and fmpy warns of nothing (the container's runtime messages are the documented ones)."""
    built_container()
    assert "mkdir -p out" in (ROOT / "README.md").read_text()
    (tmp_path / "out").mkdir()
    words = command.split("#")[0].split()
    words[0] = FMPY
    words = [str(ROOT / w) if w.startswith(("build/", "interop/")) else w for w in words]
    completed = subprocess.run(words, capture_output=True, text=True, timeout=900, cwd=tmp_path)
    assert completed.returncode == 0, completed.stderr
    documented = ("[WARNING] FMUContainer 'V2.0'", "[ERROR] Solver configure....", "[WARNING] Container use SEQUENTIAL mode.")
    unexplained = [line for line in (completed.stdout + completed.stderr).splitlines() if line not in documented]
    assert unexplained == [], unexplained
    assert words[words.index("--output-file") + 1].startswith("out/")
    output = tmp_path / words[words.index("--output-file") + 1]
    series = read_csv(output)
    assert len(series["time"]) > 10 and np.isfinite(np.concatenate(list(series.values()))).all()
