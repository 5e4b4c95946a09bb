"""Helpers shared by the tests (importable because pytest puts tests/ on sys.path)."""
import dataclasses
from pathlib import Path

from hdtc_physics.assembly import make_powertrain
from hdtc_physics.data import load_powertrain

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "data" / "paper"
PAPER_DATA = DATA / "powertrain.toml"


def build_paper_model(planetary_ratio: float = 1.0, **overrides):
    """(Powertrain, PowertrainParameters) of the paper data with parameter overrides (SI)."""
    data = load_powertrain(PAPER_DATA)
    parameters = data.parameters.replaced({"planetary_ratio": planetary_ratio, **overrides}, "test")
    return make_powertrain(dataclasses.replace(data, parameters=parameters)), parameters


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


def csv_number(text: str) -> float:
    """A value of an fmpy result CSV as a number (fmpy writes Boolean outputs as True/False)."""
    booleans = {"True": 1.0, "False": 0.0}
    return booleans[text] if text in booleans else float(text)


def kill_when_journaled(command, journal, fields, rows: int = 3, timeout: float = 300.0):
    """Run a study's `command` in a session of its own and SIGKILL it (and its workers) once its
    partial `journal` holds `rows` rows (or after `timeout` s)."""
    import os
    import signal
    import subprocess
    import time

    from hdtc.studies.journal import read_journal

    process = subprocess.Popen(command, cwd=ROOT, start_new_session=True, stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL)
    deadline = time.time() + timeout
    while time.time() < deadline and (not journal.is_file() or len(read_journal(journal, fields)) < rows):
        time.sleep(0.2)
    os.killpg(process.pid, signal.SIGKILL)
    process.wait()


def hdtc_in_process(argv, cwd: Path):
    """(exit code, stdout, stderr) of `hdtc argv` run in this process from `cwd` (`hdtc.cli.main`,
    the error boundary of the `hdtc` script)."""
    import io
    import os
    from contextlib import redirect_stderr, redirect_stdout

    from hdtc.cli import main

    stdout, stderr = io.StringIO(), io.StringIO()
    previous = os.getcwd()
    os.chdir(cwd)
    try:
        with redirect_stdout(stdout), redirect_stderr(stderr):
            code = main([str(a) for a in argv])
    finally:
        os.chdir(previous)
    return code, stdout.getvalue(), stderr.getvalue()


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
    is true, and return (exit code, stderr); AssertionError if it ended first. The process and its
    workers are killed if anything goes wrong."""
    import os
    import signal
    import subprocess
    import time

    process = subprocess.Popen(command, cwd=ROOT, start_new_session=True, stdout=subprocess.DEVNULL,
                               stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + timeout
        while process.poll() is None and not reached() and time.monotonic() < deadline:
            time.sleep(0.05)
        assert reached(), f"{command[3]} ended (exit {process.poll()}) before the moment to signal it"
        process.send_signal(signum)
        _, stderr = process.communicate(timeout=120)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
    return process.returncode, stderr


def visible_files(folder: Path) -> dict:
    """{name: content} of the files in `folder` that are not hidden (a study's results)."""
    return {path.name: path.read_bytes() for path in folder.iterdir() if not path.name.startswith(".")}
