"""Misuse of the Python API (issue 24): every bad argument is refused before any work starts.

Each case calls an `hdtc` function with one bad argument and expects a TypeError (wrong type) or
a ValueError (bad value) naming the argument and what it accepts, the command line's range.
The other inputs are files that do not exist, so a check that came too late would fail on them
at once instead of running; no study may start a Dask cluster (the guard below fails the test
if one does), and nothing may be written. The sweeps and optimisations of workers=-1 that used
to hang are also run in a process of their own, killed if they take longer than a refusal can.
"""
import math
import os
import signal
import subprocess
import sys

import numpy as np
import pytest

import hdtc
from hdtc import api
from hdtc.cli import parser
from hdtc.core import arguments
from hdtc.core.errors import InputError

from support import DATA, ROOT

SWEEP = ROOT / "scenarios" / "sweeps" / "reducer_and_diameter.toml"
OPTIMIZATION = ROOT / "scenarios" / "optimize" / "quickest_0_100.toml"
CONVERTER = DATA / "converter_lambda.toml"
RATIOS = [2.4, 1.5]


@pytest.fixture(autouse=True)
def no_cluster(monkeypatch):
    """A study that got past its checks fails here instead of starting a local cluster."""
    def refuse(*_, **__):
        raise AssertionError("a Dask cluster was started before the arguments were checked")

    for module in ("hdtc.studies.sweep", "hdtc.studies.optimize"):
        monkeypatch.setattr(f"{module}.dask_client", refuse)


def none(t):
    """A file that does not exist: the input of a call whose other argument is the bad one."""
    return t / "none.toml"


# (id, call of tmp_path, exception, fragments of its message)
CASES = [
    ("load_scenario path", lambda t: hdtc.load_scenario(5), TypeError, ["path = 5", "a path"]),
    ("cosimulate scenario", lambda t: hdtc.cosimulate(3.5), TypeError, ["scenario = 3.5"]),
    ("cosimulate progress", lambda t: hdtc.cosimulate(none(t), progress="yes"), TypeError,
     ["progress = 'yes'", "True or False"]),
    ("reference rtol negative", lambda t: hdtc.reference(none(t), rtol=-1), ValueError, ["rtol = -1", "[1e-13, 0.1]"]),
    ("reference rtol zero", lambda t: hdtc.reference(none(t), rtol=0), ValueError, ["rtol = 0", "[1e-13, 0.1]"]),
    ("reference rtol text", lambda t: hdtc.reference(none(t), rtol="1e-6"), TypeError, ["rtol = '1e-6'", "number"]),
    ("reference rtol bool", lambda t: hdtc.reference(none(t), rtol=True), TypeError, ["rtol = True", "not bool"]),
    ("reference method", lambda t: hdtc.reference(none(t), method="RK99"), ValueError,
     ["method = 'RK99'", "'LSODA'", "'RK45'"]),
    ("reference atol negative", lambda t: hdtc.reference(none(t), atol=-1), ValueError, ["atol = -1", "[1e-15, 1]"]),
    ("reference atol nan", lambda t: hdtc.reference(none(t), atol=math.nan), ValueError, ["atol = nan", "finite"]),
    ("paper_cases override", lambda t: hdtc.paper_cases(mass=1000.0), TypeError, ["'mass'", "communication_step"]),
    ("paper_cases out", lambda t: hdtc.paper_cases(out="log.txt"), TypeError, ["out = 'log.txt'", "function"]),
    ("paper cases", lambda t: hdtc.paper(cases=5), TypeError, ["cases = 5", "paper_cases()"]),
    ("paper cases text", lambda t: hdtc.paper(cases="abc"), TypeError, ["cases = 'abc'"]),
    ("sweep workers -1", lambda t: hdtc.sweep(SWEEP, t / "out", workers=-1), ValueError, ["workers = -1", "[1, 256]"]),
    ("sweep workers 0", lambda t: hdtc.sweep(SWEEP, t / "out", workers=0), ValueError, ["workers = 0", "[1, 256]"]),
    ("sweep workers float", lambda t: hdtc.sweep(SWEEP, t / "out", workers=2.5), TypeError, ["workers = 2.5", "whole"]),
    ("sweep workers bool", lambda t: hdtc.sweep(SWEEP, t / "out", workers=True), TypeError, ["workers = True"]),
    ("sweep timeout", lambda t: hdtc.sweep(SWEEP, t / "out", timeout=-5), ValueError, ["timeout = -5", "[0.1, 3600] s"]),
    ("sweep timeout inf", lambda t: hdtc.sweep(SWEEP, t / "out", timeout=math.inf), ValueError,
     ["timeout = inf", "finite"]),
    ("sweep solver", lambda t: hdtc.sweep(SWEEP, t / "out", solver="euler"), ValueError,
     ["solver = 'euler'", "'cosimulation', 'reference'"]),
    ("sweep scheduler type", lambda t: hdtc.sweep(SWEEP, t / "out", scheduler=8786), TypeError, ["scheduler = 8786"]),
    ("sweep scheduler address", lambda t: hdtc.sweep(SWEEP, t / "out", scheduler="tcp://host:port"), ValueError,
     ["scheduler", "tcp://HOST:PORT"]),
    ("sweep max_points", lambda t: hdtc.sweep(SWEEP, t / "out", max_points=0), ValueError,
     ["max_points = 0", "[1, 10000000]"]),
    ("sweep resume", lambda t: hdtc.sweep(SWEEP, t / "out", resume="no"), TypeError, ["resume = 'no'"]),
    ("sweep plots", lambda t: hdtc.sweep(SWEEP, t / "out", plots=None), TypeError, ["plots = None"]),
    ("sweep file", lambda t: hdtc.sweep(None, t / "out"), TypeError, ["sweep_file = None", "a path"]),
    ("sweep out", lambda t: hdtc.sweep(SWEEP, ""), ValueError, ["out = ''", "not empty"]),
    ("optimize workers -1", lambda t: hdtc.optimize(OPTIMIZATION, t / "out", workers=-1), ValueError,
     ["workers = -1", "[1, 256]"]),
    ("optimize trials 0", lambda t: hdtc.optimize(OPTIMIZATION, t / "out", trials=0), ValueError,
     ["trials = 0", "[1, 100000]"]),
    ("optimize trials text", lambda t: hdtc.optimize(OPTIMIZATION, t / "out", trials="5"), TypeError,
     ["trials = '5'", "whole number"]),
    ("optimize timeout", lambda t: hdtc.optimize(OPTIMIZATION, t / "out", timeout=-5), ValueError,
     ["timeout = -5", "[0.1, 3600] s"]),
    ("optimize evaluate", lambda t: hdtc.optimize(OPTIMIZATION, t / "out", evaluate="fast"), TypeError,
     ["evaluate = 'fast'", "function"]),
    ("scenario_files type", lambda t: hdtc.scenario_files(5), TypeError, ["paths = 5", "sequence of paths"]),
    ("check element", lambda t: hdtc.check([none(t), 5]), TypeError, ["paths[1] = 5"]),
    ("regress results", lambda t: hdtc.regress([none(t)], results=3), TypeError, ["results = 3"]),
    ("regress plots", lambda t: hdtc.regress([none(t)], plots="no"), TypeError, ["plots = 'no'"]),
    ("regen nothing", lambda t: hdtc.regen([]), ValueError, ["paths = []", "at least one path"]),
    ("regen out", lambda t: hdtc.regen(none(t), out=3), TypeError, ["out = 3", "function"]),
    ("build out", lambda t: hdtc.build(3), TypeError, ["out = 3", "a path"]),
    ("build container", lambda t: hdtc.build(t / "fmus", container="yes"), TypeError, ["container = 'yes'"]),
    ("build log", lambda t: hdtc.build(t / "fmus", log=None), TypeError, ["log = None", "function"]),
    ("export form", lambda t: hdtc.export(none(t), "fmu", t / "out"), ValueError, ["form = 'fmu'", "'osp', 'ssp'"]),
    ("export out", lambda t: hdtc.export(none(t), "osp", None), TypeError, ["out = None"]),
    ("match fuel 2", lambda t: hdtc.match(fuel=2), ValueError, ["fuel = 2", "(0, 1]"]),
    ("match fuel 0", lambda t: hdtc.match(fuel=0), ValueError, ["fuel = 0", "(0, 1]"]),
    ("match fuel negative", lambda t: hdtc.match(fuel=-0.5), ValueError, ["fuel = -0.5", "(0, 1]"]),
    ("match fuel nan", lambda t: hdtc.match(fuel=math.nan), ValueError, ["fuel = nan", "finite"]),
    ("match fuel text", lambda t: hdtc.match(fuel="1"), TypeError, ["fuel = '1'", "(0, 1]"]),
    ("match fuel bool", lambda t: hdtc.match(fuel=True), TypeError, ["fuel = True"]),
    ("match fractions text", lambda t: hdtc.match(fractions="0.8"), TypeError,
     ["fractions = '0.8'", "sequence of numbers"]),
    ("match fractions number", lambda t: hdtc.match(fractions=0.8), TypeError, ["fractions = 0.8", "sequence"]),
    ("match fractions range", lambda t: hdtc.match(fractions=[0.8, 7]), ValueError,
     ["fractions[1] = 7", "[0.05, 1.5]"]),
    ("match fraction without torque", lambda t: hdtc.match(fractions=[0.8, 1.5]), ValueError,
     ["fractions[1] = 1.5", "no stall point", "max-power speed"]),
    ("match fractions empty", lambda t: hdtc.match(fractions=[]), ValueError, ["fractions = []", "at least 1"]),
    ("match data", lambda t: hdtc.match(data=3), TypeError, ["data = 3"]),
    ("j643 diameter text", lambda t: hdtc.j643(CONVERTER, t / "j.toml", diameter="0.11", density=870), TypeError,
     ["diameter = '0.11'", "[0.01, 5] m"]),
    ("j643 diameter nan", lambda t: hdtc.j643(CONVERTER, t / "j.toml", diameter=math.nan, density=870), ValueError,
     ["diameter = nan", "finite"]),
    ("j643 density", lambda t: hdtc.j643(CONVERTER, t / "j.toml", diameter=0.11, density=0), ValueError,
     ["density = 0", "[100, 30000] kg/m3"]),
    ("j643 unit", lambda t: hdtc.j643(CONVERTER, t / "j.toml", diameter=0.11, density=870, unit="rpm"), ValueError,
     ["unit = 'rpm'", "'rpm/sqrt(N.m)'"]),
    ("j643 step", lambda t: hdtc.j643(CONVERTER, t / "j.toml", diameter=0.11, density=870, speed_ratio_step=0),
     ValueError, ["speed_ratio_step = 0", "[0.001, 1]"]),
    ("j643 step beyond the data", lambda t: hdtc.j643(CONVERTER, t / "j.toml", diameter=0.11, density=870,
                                                      speed_ratio_step=1.0),
     ValueError, ["speed_ratio_step = 1", "range of speed ratios"]),
    ("shift_map ratios text", lambda t: hdtc.shift_map(DATA / "powertrain.toml", t / "s.toml", gear_ratios="2.4 1.5"),
     TypeError, ["gear_ratios = '2.4 1.5'", "sequence of numbers"]),
    ("shift_map one ratio", lambda t: hdtc.shift_map(DATA / "powertrain.toml", t / "s.toml", gear_ratios=[2.4]),
     ValueError, ["gear_ratios = [2.4]", "2 to 6"]),
    ("shift_map ratio range", lambda t: hdtc.shift_map(DATA / "powertrain.toml", t / "s.toml", gear_ratios=[2.4, 20]),
     ValueError, ["gear_ratios[1] = 20", "[0.2, 10]"]),
    ("shift_map efficiencies count", lambda t: hdtc.shift_map(DATA / "powertrain.toml", t / "s.toml",
                                                             gear_ratios=RATIOS, gear_efficiencies=[0.9]),
     ValueError, ["gear_efficiencies = [0.9]", "2 of them"]),
    ("shift_map efficiencies alone", lambda t: hdtc.shift_map(DATA / "powertrain.toml", t / "s.toml",
                                                             gear_efficiencies=[0.9, 0.9]),
     ValueError, ["gear_efficiencies", "gear_ratios"]),
    ("shift_map fuel range", lambda t: hdtc.shift_map(DATA / "powertrain.toml", t / "s.toml", fuel_supplies=[1.5]),
     ValueError, ["fuel_supplies[0] = 1.5", "(0, 1]"]),
    ("shift_map fuel text", lambda t: hdtc.shift_map(DATA / "powertrain.toml", t / "s.toml", fuel_supplies="1"),
     TypeError, ["fuel_supplies = '1'"]),
    ("shift_map downshift", lambda t: hdtc.shift_map(DATA / "powertrain.toml", t / "s.toml", downshift_fraction=1),
     ValueError, ["downshift_fraction = 1", "[0.3, 0.99]"]),
    ("shift_map plot", lambda t: hdtc.shift_map(DATA / "powertrain.toml", t / "s.toml", plot=1), TypeError,
     ["plot = 1"]),
    ("coupling_study steps text", lambda t: hdtc.coupling_study(none(t), "0.1"), TypeError,
     ["steps = '0.1'", "[0.0001, 10] s"]),
    ("coupling_study step range", lambda t: hdtc.coupling_study(none(t), [0.1, 0]), ValueError,
     ["steps[1] = 0", "[0.0001, 10] s"]),
    ("coupling_study repeats", lambda t: hdtc.coupling_study(none(t), [0.1], repeats=0), ValueError,
     ["repeats = 0", "[1, 100]"]),
    ("coupling_study repeats float", lambda t: hdtc.coupling_study(none(t), [0.1], repeats=1.5), TypeError,
     ["repeats = 1.5"]),
    ("libcosim kind", lambda t: hdtc.libcosim(t / "none", "fmu", 0.05, 1.0, t / "x.csv"), ValueError,
     ["kind = 'fmu'", "'osp', 'ssp'"]),
    ("libcosim step", lambda t: hdtc.libcosim(t / "none", "osp", -1, 1.0, t / "x.csv"), ValueError,
     ["step = -1", "[0.0001, 10] s"]),
    ("libcosim stop", lambda t: hdtc.libcosim(t / "none", "osp", 0.05, math.inf, t / "x.csv"), ValueError,
     ["stop = inf", "finite"]),
    ("libcosim step beyond stop", lambda t: hdtc.libcosim(t / "none", "osp", 0.5, 0.1, t / "x.csv"), ValueError,
     ["step", "longer than", "stop"]),
    ("libcosim system", lambda t: hdtc.libcosim(None, "osp", 0.05, 1.0, t / "x.csv"), TypeError, ["system = None"]),
]


@pytest.mark.parametrize("call, exception, fragments", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_a_bad_argument_is_refused_by_name_before_any_work(tmp_path, call, exception, fragments):
    with pytest.raises(exception) as raised:
        call(tmp_path)
    message = str(raised.value)
    assert all(fragment in message for fragment in fragments), message
    assert isinstance(raised.value, InputError)  # the command line's exit code 2, bad input
    assert "\n" not in message
    assert list(tmp_path.iterdir()) == []


REFUSALS_IN_A_PROCESS = f"""
import hdtc
for study, path in ((hdtc.sweep, {str(SWEEP)!r}), (hdtc.optimize, {str(OPTIMIZATION)!r})):
    try:
        study(path, {{out!r}}, workers=-1)
    except ValueError as error:
        print(type(error).__name__, error)
"""


def test_studies_of_workers_minus_one_are_refused_at_once_not_hung(tmp_path):
    """The issue's case as it was met: each call used to hang until killed (90 s); a refusal takes
    an import's time. The process (and anything it started) is killed if it outlasts 120 s."""
    out = tmp_path / "out"
    process = subprocess.Popen([sys.executable, "-c", REFUSALS_IN_A_PROCESS.format(out=str(out))], cwd=ROOT,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        stdout, stderr = process.communicate(timeout=120)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        process.communicate()
        pytest.fail("hdtc.sweep or hdtc.optimize with workers=-1 did not return within 120 s")
    assert process.returncode == 0, stderr
    assert stdout.splitlines() == ["ArgumentError workers = -1: must be in [1, 256] or None"] * 2
    assert not out.exists()


def test_good_values_of_other_types_are_taken():
    """NumPy scalars and arrays are numbers and sequences; one path stands for a list of it."""
    assert arguments.WORKERS.check("workers", np.int64(2)) == 2
    assert arguments.FUEL.check("fuel", np.float64(0.5)) == 0.5
    assert arguments.numbers_of("fractions", np.array([0.8, 0.85]), arguments.SPEED_FRACTION) == (0.8, 0.85)
    tip_in = ROOT / "scenarios" / "tip_in.toml"
    assert hdtc.scenario_files(str(tip_in)) == hdtc.scenario_files([tip_in]) == [tip_in]
    data, points = hdtc.match(fractions=np.array([0.8]), fuel=np.float64(1.0))
    assert [p.fraction for p in points] == [0.8]


def test_the_command_line_takes_its_ranges_from_the_shared_table():
    """One place for each range: every typed option of the CLI parses with a range of core.arguments."""
    ranges = {value for value in vars(arguments).values() if isinstance(value, (arguments.Number, arguments.Count))}
    commands = next(a for a in parser()._actions if isinstance(getattr(a, "choices", None), dict)).choices
    typed = [(name, action) for name, command in commands.items() for action in command._actions if action.type]
    assert typed
    assert [f"{name} {action.dest}" for name, action in typed if getattr(action.type, "__self__", None) not in ranges] \
        == []


def test_every_function_the_docs_document_is_in_hdtc():
    table = (ROOT / "docs" / "api.md").read_text().split("## Functions")[1].split("\n## ")[0]
    documented = [line.split("`")[1].split("(")[0] for line in table.splitlines() if line.startswith("| `")]
    assert "optimize" in documented and "shift_map" in documented
    assert [name for name in documented if not callable(getattr(hdtc, name, None))] == []
    assert set(api.__all__) <= set(hdtc.__all__)
