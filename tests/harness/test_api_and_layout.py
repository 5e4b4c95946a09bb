"""The Python API, the package's layering, start-up cost, help texts and progress output."""
import ast
import io
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import hdtc
from hdtc.cli import parser

from support import ROOT

PACKAGE = ROOT / "harness"
# Rooms of the package, bottom up: a module may import from its own room or from rooms below it.
ROOMS = ["core", "fmu", "scenarios", "cosim", "results", "interop", "studies", "api", "docs", "cli", "__init__",
         "__main__"]


def room_of(path: Path) -> str:
    relative = path.relative_to(PACKAGE)
    return relative.parts[0] if len(relative.parts) > 1 else relative.stem


def imported_rooms(path: Path):
    """(room, line) of every import of another part of the package, relative or absolute."""
    tree = ast.parse(path.read_text())
    here = path.relative_to(PACKAGE).parts[:-1]
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = list(here[: len(here) - (node.level - 1)])
                target = base + (node.module.split(".") if node.module else [])
            elif node.module and node.module.startswith("hdtc."):
                target = node.module.split(".")[1:]
            else:
                continue
            if target:
                yield target[0], node.lineno
            else:  # `from . import x`
                for alias in node.names:
                    yield alias.name, node.lineno


def test_imports_only_go_down_the_rooms():
    wrong = []
    for path in sorted(PACKAGE.rglob("*.py")):
        mine = ROOMS.index(room_of(path))
        for room, line in imported_rooms(path):
            if room in ROOMS and ROOMS.index(room) > mine:
                wrong.append(f"{path.relative_to(ROOT)}:{line} imports {room} (above {room_of(path)})")
    assert wrong == []


def module_imports(path: Path, modules: set) -> set:
    """The package's modules (dotted, under harness) that `path` imports anywhere in it, function
    bodies included: `from .x import y`, `from . import x`, `from hdtc.x import y`."""
    here = list(path.relative_to(PACKAGE).with_suffix("").parts)
    package = here[:-1] if here[-1] != "__init__" else here[:-1]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if not isinstance(node, ast.ImportFrom):
            continue
        if node.level:
            base = package[: len(package) - (node.level - 1)] + (node.module.split(".") if node.module else [])
        elif node.module and node.module.startswith("hdtc."):
            base = node.module.split(".")[1:]
        else:
            continue
        for candidate in [base] + [base + [alias.name] for alias in node.names]:
            name = ".".join(candidate)
            if name in modules:
                found.add(name)
    return found


def test_no_import_circles():
    """No module imports (at any depth of the call graph, lazily or not) a module that imports it
    back: the results of a run, the master, the studies each depend one way."""
    paths = {".".join(path.relative_to(PACKAGE).with_suffix("").parts): path for path in PACKAGE.rglob("*.py")}
    graph = {name: module_imports(path, set(paths)) - {name} for name, path in paths.items()}
    circles = []

    def visit(name, trail):
        for target in sorted(graph[name]):
            if target in trail:
                circles.append(" -> ".join(trail[trail.index(target):] + [target]))
            elif target not in done:
                visit(target, trail + [target])
        done.add(name)

    done = set()
    for name in sorted(graph):
        if name not in done:
            visit(name, [name])
    assert circles == [], "\n".join(circles)


def test_the_series_columns_are_those_the_master_records():
    from hdtc.cosim.master import COLUMNS
    from hdtc_physics.outputs import SERIES_NAMES

    assert COLUMNS == SERIES_NAMES


def test_the_cli_schemes_are_the_scenario_schemes():
    from hdtc.cli import SCHEMES
    from hdtc.scenarios.scenario import SCHEMES as SCENARIO_SCHEMES

    assert SCHEMES == SCENARIO_SCHEMES


MODULES_AFTER = r"""
import sys
from hdtc.cli import main
code = main(sys.argv[1:])
heavy = sorted({m.split(".")[0] for m in sys.modules} & {"scipy", "matplotlib", "pandas", "dask", "distributed"})
print(code, " ".join(heavy) or "-")
"""


@pytest.mark.parametrize("arguments, allowed", [
    (["run", "scenarios/tip_in.toml", "--no-plots", "--quiet"], "-"),
    (["--help"], "-"),
    (["check", "scenarios/tip_in.toml"], "-"),
])
def test_a_command_loads_only_what_it_uses(fmus, tmp_path, arguments, allowed):
    command = [sys.executable, "-c", MODULES_AFTER, *arguments]
    if arguments[0] == "run":
        command += ["--out", str(tmp_path)]
    completed = subprocess.run(command, capture_output=True, text=True, timeout=300, cwd=ROOT)
    code, heavy = completed.stdout.split()[-2:]
    assert code == "0", completed.stderr
    assert heavy == allowed, f"`hdtc {' '.join(arguments)}` imported {heavy}"


def test_every_argument_has_help():
    main = parser()
    missing = []
    for action in main._actions:
        if hasattr(action, "choices") and isinstance(action.choices, dict):  # the subcommands
            for name, sub in action.choices.items():
                missing += [f"{name} {a.dest}" for a in sub._actions if not a.help]
    assert missing == []


def test_help_shows_no_path_of_this_machine():
    """Defaults in the help are the project's folders as a user reads them (build/fmus), not the
    absolute path of the machine the tool was installed on."""
    for command in ("build", "match", "coupling-study"):
        text = parser()._subparsers._group_actions[0].choices[command].format_help()
        assert str(ROOT) not in text, f"hdtc {command} --help shows {ROOT}"


def test_version():
    completed = subprocess.run([sys.executable, "-m", "hdtc", "--version"], capture_output=True, text=True, timeout=60)
    assert completed.returncode == 0 and completed.stdout.strip() == f"hdtc-fmu {hdtc.__version__}"


def test_the_api_runs_a_scenario_with_overrides_and_hands_out_a_dataframe(fmus):
    run = hdtc.cosimulate(ROOT / "scenarios" / "paper" / "fuel100_im1.5.toml", communication_step=0.1,
                          planetary_ratio=1.0)
    assert run.complete and isinstance(run, hdtc.Run)
    assert run.scenario.coupling.communication_step == 0.1 and run.scenario.model_parameters.planetary_ratio == 1.0
    frame = run.series
    assert list(frame.columns[:2]) == ["time", "fuel_supply"]
    assert frame.attrs["units"]["vehicle_speed"] == "m/s"
    assert np.array_equal(frame["vehicle_speed"].to_numpy(), run.data["vehicle_speed"])
    reference = hdtc.reference(ROOT / "scenarios" / "paper" / "fuel100_im1.toml")
    assert abs(run.metrics["dynamic_factor_max"] / reference.metrics["dynamic_factor_max"] - 1) < 1e-3
    with pytest.raises(hdtc.errors.ScenarioError, match="communication_step = -1: must be >= 1e-05 s"):
        hdtc.load_scenario(ROOT / "scenarios" / "tip_in.toml", communication_step=-1.0)


def test_run_plots_draw_into_given_axes(fmus):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    run = hdtc.cosimulate(ROOT / "scenarios" / "tip_in.toml")
    figure, axes = plt.subplots(1, 5)
    for axis, method in zip(axes, ("plot_dynamic_factor", "plot_speed", "plot_acceleration", "plot_engine",
                                   "plot_converter")):
        assert getattr(run, method)(axis) is axis
        assert axis.lines, method
    plt.close(figure)


def test_progress_counts_simulated_time_and_shows_the_distance_to_the_stop():
    from hdtc.core.progress import RunProgress

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    scenario = hdtc.load_scenario(ROOT / "scenarios" / "tip_in.toml")
    stream = Terminal()
    previous, sys.stderr = sys.stderr, stream
    try:
        bar = RunProgress(True, "tip_in", scenario.run, "co-simulation")
        bar.update(42.0, 2e-3, 0.0)
        bar.drawn = 0.0
        bar.update(50.0, 2e-3, 0.0)
        bar.close()
    finally:
        sys.stderr = previous
    text = stream.getvalue()
    assert "s simulated" in text and "/900" not in text, "no total: a steady-state stop has no known end"
    assert "rates at 20x the steady-state threshold" in text
