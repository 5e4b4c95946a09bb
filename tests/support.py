"""Helpers shared by the tests (importable because pytest puts tests/ on sys.path)."""
import contextlib
import dataclasses
import io
import os
import re
import signal
import subprocess
import time
from pathlib import Path

from hdtc_physics.assembly import make_powertrain
from hdtc_physics.data import load_powertrain

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "data" / "paper"
PAPER_DATA = DATA / "powertrain.toml"
# a 2 s full-fuel start of the paper's car: the smallest scenario a test can run or vary
SHORT = f"""[scenario]
name = "short"
data = "{PAPER_DATA}"
[inputs]
fuel_supply = 1.0
[stop]
max_time = 2.0
steady_state = false
"""


def build_paper_model(planetary_ratio: float = 1.0, **overrides):
    """(Powertrain, PowertrainParameters) of the paper data with parameter overrides (SI)."""
    data = load_powertrain(PAPER_DATA)
    parameters = data.parameters.replaced({"planetary_ratio": planetary_ratio, **overrides}, "test")
    return make_powertrain(dataclasses.replace(data, parameters=parameters)), parameters


# Figures of the monolithic reference (LSODA, rtol 1e-10) compared with values stored on another
# machine: bit for bit only where they were made; elsewhere the solver's step sequence follows the
# last-digit differences of CPU and libm. 1e-9 is about the solver's own global error at that rtol,
# a thousand times the differences seen between machines, far below any change of the model.
REFERENCE_ROUND_OFF = 1e-9


def relative_error(got: float, expected: float) -> float:
    return abs(got - expected) / abs(expected)


def built_fmus():
    """build/fmus/Engine.fmu, Vehicle.fmu and ShiftControl.fmu, rebuilt first if missing or not built
    from the current sources (so no test runs against stale FMUs; `make test` builds them anyway)."""
    import fcntl

    from hdtc.fmu.build import BUILD_DIR, build_all, is_up_to_date

    BUILD_DIR.mkdir(parents=True, exist_ok=True)
    with open(BUILD_DIR / ".test-build.lock", "w") as lock:  # test processes in parallel build once
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not is_up_to_date(BUILD_DIR):
            build_all(BUILD_DIR, out=lambda message: None)
    return BUILD_DIR / "Engine.fmu", BUILD_DIR / "Vehicle.fmu", BUILD_DIR / "ShiftControl.fmu"


def built_container(name: str = "Powertrain"):
    """build/fmus/<name>.fmu (Powertrain or AutomaticPowertrain), rebuilt if missing or older than
    the FMUs it holds."""
    from hdtc.fmu.build import BUILD_DIR, build_container

    import fcntl

    fmus = built_fmus()
    container = BUILD_DIR / f"{name}.fmu"
    with open(BUILD_DIR / ".test-build.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not container.is_file() or container.stat().st_mtime < max(fmu.stat().st_mtime for fmu in fmus):
            build_container(BUILD_DIR, name=name)
    return container


def hdtc_in_process(argv, cwd: Path):
    """`hdtc ARGV` run in this process through `hdtc.cli.main` (the `hdtc` script's own error
    boundary) from the folder `cwd`: (exit code, stdout, stderr)."""
    from hdtc.cli import main

    stdout, stderr = io.StringIO(), io.StringIO()
    previous = os.getcwd()
    os.chdir(cwd)
    try:
        with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
            code = main([str(a) for a in argv])
    finally:
        os.chdir(previous)
    return code, stdout.getvalue(), stderr.getvalue()


def csv_number(text: str) -> float:
    """A value of an fmpy result CSV as a number (fmpy writes Boolean outputs as True/False)."""
    booleans = {"True": 1.0, "False": 0.0}
    return booleans[text] if text in booleans else float(text)


@contextlib.contextmanager
def session(command, **options):
    """`command` started in a session of its own; on the way out, whatever the test's outcome, the
    session is killed (SIGKILL) and reaped, so a failing test leaves nothing running. (A study's
    local Dask cluster has a session of its own: it ends itself when the study's process dies.)"""
    process = subprocess.Popen(command, start_new_session=True, **options)
    try:
        yield process
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(process.pid, signal.SIGKILL)
        process.communicate()


def wait_until(condition, timeout: float, what: str, poll: float = 0.05) -> None:
    """Poll `condition()` until it is true; AssertionError naming `what` after `timeout` s (generous:
    a loaded machine is slow, and the wait ends as soon as the condition holds)."""
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, f"{what}: not within {timeout:g} s"
        time.sleep(poll)


def kill_when_journaled(command, journal, fields, rows: int = 3, timeout: float = 300.0):
    """Run a study's `command` in a session of its own and SIGKILL it once its partial `journal`
    holds `rows` rows (or after `timeout` s)."""
    from hdtc.studies.journal import read_journal

    with session(command, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and (not journal.is_file() or len(read_journal(journal, fields)) < rows):
            time.sleep(0.2)


def rewrite_journal(path: Path, change) -> None:
    """Rewrite a study's journal or table (CSV) with its rows `change(rows)`: a user's edit."""
    import csv

    with open(path, newline="") as stream:
        reader = csv.DictReader(stream)
        fields, rows = reader.fieldnames, list(reader)
    with open(path, "w", newline="") as stream:
        writer = csv.DictWriter(stream, fieldnames=fields, lineterminator="\n")
        writer.writeheader()
        writer.writerows(change(rows))


def signal_when(command, reached, signum, timeout: float = 300.0):
    """Run `command` (an hdtc process) in a session of its own, send it `signum` once `reached()`
    is true, and return (exit code, stderr); AssertionError if it ended first. The process and all
    it started are killed on the way out."""
    with session(command, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True) as process:
        wait_until(lambda: process.poll() is not None or reached(), timeout, "the moment to signal")
        assert reached(), f"{command[3]} ended (exit {process.poll()}) before the moment to signal it"
        process.send_signal(signum)
        _, stderr = process.communicate(timeout=120)
    return process.returncode, stderr


def visible_files(folder: Path) -> dict:
    """{name: content} of the files in `folder` that are not hidden (a study's results)."""
    return {path.name: path.read_bytes() for path in folder.iterdir() if not path.name.startswith(".")}


# the warnings about a car's data and shifts far from real cars' (docs/model.md, "Making your own
# car"; tests/harness/test_run_warnings.py tests them): left out where a test looks at another warning
DATA_WARNING = re.compile(r": (the turbine holds \d+% of the car's kinetic energy|the engine stalls at "
                          r"|the \d-\d shift at [0-9.]+ s lasted )")


def run_warnings(stderr: str, data: bool = False) -> list:
    """The warning lines of a command's stderr; without `data`, the data warnings left out."""
    lines = [line for line in stderr.splitlines() if ": warning: " in line]
    return lines if data else [line for line in lines if not DATA_WARNING.search(line)]
