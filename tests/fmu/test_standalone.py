"""Each FMU alone: through the `fmpy simulate` command line, and in a fresh interpreter."""
import csv
import math
import subprocess
import sys
from pathlib import Path

import pytest

from hdtc_physics.equilibrium import stall_pump_speed

from support import build_paper_model, csv_number, relative_error

# fmpy's own command line, with the exit-time guard docs/fmus.md gives Python hosts: pythonfmu 0.7.0's
# library destructor frees a static twice at process exit, which, depending on the heap's layout,
# aborts a process that has already written all its results ("corrupted double-linked list").
FMPY_GUARDED = """
import sys
import fmpy.fmi1
from fmpy.cli import main
from hdtc.cosim.fmus import finalize_at_exit

loaded = fmpy.fmi1._FMU.__init__


def guarded(self, *args, **kwargs):
    loaded(self, *args, **kwargs)
    finalize_at_exit(self.dll)


fmpy.fmi1._FMU.__init__ = guarded
sys.argv[0] = "fmpy"
sys.exit(main())
"""


def simulate(fmu: Path, output: Path, *options) -> dict:
    """Run `fmpy simulate` in a subprocess; returns the last row of the result CSV."""
    completed = subprocess.run([sys.executable, "-c", FMPY_GUARDED, "simulate", str(fmu), "--output-file",
                                str(output), *options], capture_output=True, text=True, timeout=300)
    assert completed.returncode == 0, completed.stderr
    with open(output, newline="") as handle:
        rows = list(csv.DictReader(handle))
    return {k: csv_number(v) for k, v in rows[-1].items()}


@pytest.mark.parametrize("mode", ["stall", "idle"])
def test_engine_alone_settles_at_the_stall_speed(fmus, tmp_path, mode):
    """Defaults: turbine_speed = 0, full fuel, a stall start (it holds the stall speed); from an
    idle start the pump runs up to the same speed. After 60 s the pump is at stall."""
    options = ("--start-values", "initial_mode", "idle") if mode == "idle" else ()
    last = simulate(fmus[0], tmp_path / "engine.csv", *options)
    model, _ = build_paper_model()
    expected = stall_pump_speed(model.engine_side, 1.0)
    assert last["time"] == 60.0
    assert relative_error(last["pump_speed"], expected) < 1e-4, f"pump {last['pump_speed']} vs stall {expected}"
    assert abs(last["pump_acceleration"]) < 1e-2


def test_vehicle_alone_reaches_the_steady_speed_of_its_torque(fmus, tmp_path):
    """Defaults: constant turbine torque 70 N·m on a level road; after 500 s v is steady."""
    last = simulate(fmus[1], tmp_path / "vehicle.csv")
    model, _ = build_paper_model()
    expected = model.vehicle_side.steady_speed(70.0, 0.0)
    assert last["time"] == 500.0
    assert relative_error(last["vehicle_speed"], expected) < 2e-4, f"v {last['vehicle_speed']} vs {expected}"


def test_start_values_from_the_command_line(fmus, tmp_path):
    """`--start-values` reach the FMU: a planetary ratio of 1.5 turns the turbine 1.5 times faster."""
    last = simulate(fmus[1], tmp_path / "vehicle.csv", "--start-values", "planetary_ratio", "1.5",
                    "--stop-time", "50", "--output-interval", "0.5")
    assert relative_error(last["turbine_speed"], last["vehicle_speed"] * 8.5 * 1.5 / 0.273) < 1e-12


SMOKE = r"""
import sys
from fmpy import simulate_fmu
result = simulate_fmu(sys.argv[1], stop_time=1.0, output_interval=0.1)
bundled = [m for m in sys.modules if m.startswith("_hdtc_physics_") and "." not in m]
assert "hdtc_physics" not in sys.modules, "the host's package was imported"
assert len(bundled) == 1, bundled
print(bundled[0], sys.modules[bundled[0]].__file__, float(result[result.dtype.names[1]][-1]))
"""


def test_each_fmu_in_a_fresh_interpreter_uses_its_bundled_code(fmus):
    """No hdtc_physics in the host: the FMU runs on the renamed copy it carries in its resources."""
    for fmu in fmus:
        completed = subprocess.run([sys.executable, "-c", SMOKE, str(fmu)],
                                   capture_output=True, text=True, timeout=120)
        assert completed.returncode == 0, completed.stderr
        module, location, _ = completed.stdout.split()
        assert "/resources/" in location, f"{fmu.name} imported {module} from {location}"


SHADOWED = r"""
import sys, types
# a host process with an unrelated module of the physics package's name
fake = types.ModuleType("hdtc_physics")
fake.__path__ = []
sys.modules["hdtc_physics"] = fake
from fmpy import simulate_fmu
result = simulate_fmu(sys.argv[1], stop_time=60.0, output_interval=0.1)
print(float(result["pump_speed"][-1]))
"""


def test_a_same_named_host_module_cannot_replace_the_bundled_one(fmus):
    completed = subprocess.run([sys.executable, "-c", SHADOWED, str(fmus[0])], capture_output=True, text=True,
                               timeout=120)
    assert completed.returncode == 0, completed.stderr
    model, _ = build_paper_model()
    assert relative_error(float(completed.stdout), stall_pump_speed(model.engine_side, 1.0)) < 1e-4


BOTH = r"""
import sys
from fmpy import simulate_fmu
# each call unpacks its FMU into a temporary folder and deletes it afterwards
engine = simulate_fmu(sys.argv[1], stop_time=1.0, output_interval=0.1)
vehicle = simulate_fmu(sys.argv[2], stop_time=1.0, output_interval=0.1)
again = simulate_fmu(sys.argv[1], stop_time=1.0, output_interval=0.1)
print(float(engine["pump_speed"][-1]), float(vehicle["vehicle_speed"][-1]), float(again["pump_speed"][-1]))
"""


def test_both_fmus_one_after_the_other_in_one_process(fmus):
    """The second FMU loads although the first one's unpacked folder is gone: each carries its
    own copy of the packages, named for its model."""
    completed = subprocess.run([sys.executable, "-c", BOTH, str(fmus[0]), str(fmus[1])], capture_output=True,
                               text=True, timeout=120)
    assert completed.returncode == 0, completed.stderr
    engine, vehicle, again = map(float, completed.stdout.split())
    assert engine == again and vehicle > 0.0


@pytest.mark.parametrize("name", ["Engine", "Vehicle", "ShiftControl", "Powertrain", "AutomaticPowertrain"])
def test_every_shipped_fmu_passes_its_default_experiment(fmus, tmp_path, name):
    """`fmpy simulate NAME.fmu` with no options at all, as a user's first try: it runs to its
    default experiment's stop time with finite outputs (the automatic container shifts up with
    its bundled two-speed schedule, which its Vehicle's start values match)."""
    from xml.etree import ElementTree
    import zipfile

    from support import built_container

    fmu = built_container(name) if name.endswith("Powertrain") else fmus[0].with_name(f"{name}.fmu")
    with zipfile.ZipFile(fmu) as archive:
        stop = float(ElementTree.fromstring(archive.read("modelDescription.xml")).find("DefaultExperiment")
                     .get("stopTime"))
    last = simulate(fmu, tmp_path / f"{name}.csv")
    assert last["time"] == pytest.approx(stop), f"stopped at {last['time']} s, not at {stop} s"
    assert all(math.isfinite(value) for value in last.values()), last
    if name == "AutomaticPowertrain":
        assert last["gear"] == 2.0, "shifted into the second gear"
