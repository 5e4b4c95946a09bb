"""A corpus of bad input and faults: every case ends in one clear line and its documented exit code.

Each case is (files to make, command, expected exit code, a fragment of the message). Commands run
in-process through `hdtc.cli.main` (the same error boundary as the `hdtc` script); stderr must be
one line with no traceback, and nothing may appear outside the folder the command was given.
The faults that need a real process (signals, a closed pipe) or a real file system (full, read-only)
follow the table.
"""
import json
import os
import shutil
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest

from hdtc.studies.journal import journal_names

from support import DATA, ROOT, SHORT, hdtc_in_process, session, wait_until

PAPER = ROOT / "scenarios" / "paper" / "fuel100_im1.5.toml"


def broken_fmu(kind: str, folder: Path, fmus) -> Path:
    """A damaged copy of Engine.fmu."""
    target = folder / f"{kind}.fmu"
    if kind == "not_a_zip":
        target.write_bytes(b"PK\x03\x04 this is not really a zip archive")
    elif kind == "empty":
        target.write_bytes(b"")
    else:
        with zipfile.ZipFile(fmus[0]) as source, zipfile.ZipFile(target, "w") as copy:
            for info in source.infolist():
                data = source.read(info)
                if info.filename == "modelDescription.xml" and kind == "broken_xml":
                    data = data[: len(data) // 2]
                if kind == "no_binary" and info.filename.startswith("binaries/"):
                    continue
                if kind == "raises" and info.filename == "resources/Engine.py":
                    data = data.replace(b'"""ICE + reducer + hydrodynamic torque converter."""',
                                        b'def __init__(self, **kwargs):\n        raise RuntimeError("boom in FMU")')
                copy.writestr(info, data)
    return target


def scenario_with(folder: Path, text: str, name="probe.toml") -> Path:
    path = folder / name
    path.write_text(text)
    return path


def sweep_with(folder: Path, body: str, name="probe") -> Path:
    path = folder / f"{name}.toml"
    path.write_text(f'[sweep]\nname = "{name}"\nscenario = "{PAPER}"\n{body}')
    return path


# (id, make(tmp, fmus) -> argv, exit code, fragment of the message)
CASES = [
    ("missing scenario", lambda t, f: ["run", t / "none.toml", "--out", t / "out"], 2, "no such scenario file"),
    ("folder as scenario", lambda t, f: ["run", t, "--out", t / "out"], 2, "is a folder, not a scenario file"),
    ("binary scenario", lambda t, f: ["run", _binary(t), "--out", t / "out"], 2,
     "not a text file (invalid UTF-8"),
    ("device as scenario", lambda t, f: ["run", "/dev/zero", "--out", t / "out"], 2, "not a regular file"),
    ("name too long", lambda t, f: ["run", t / ("x" * 300 + ".toml"), "--out", t / "out"], 2, "File name too long"),
    ("empty scenario", lambda t, f: ["run", scenario_with(t, ""), "--out", t / "out"], 2, "[scenario] missing key 'name'"),
    ("table as array", lambda t, f: ["run", scenario_with(t, "scenario = [1, 2]\n"), "--out", t / "out"], 2,
     "[scenario] must be a table"),
    ("unsafe name", lambda t, f: ["run", scenario_with(t, SHORT.replace('"short"', '"../../etc"')), "--out", t / "out"], 2,
     "must not be \".\" or contain \"..\""),
    ("same name twice", lambda t, f: ["run", scenario_with(t, SHORT, "a.toml"), scenario_with(t, SHORT, "b.toml"),
                                      "--out", t / "out"], 2, "is also the name of"),
    ("step nan", lambda t, f: ["run", PAPER, "--step", "nan", "--out", t / "out"], 2, "argument --step: 'nan': must be a finite"),
    ("step inf", lambda t, f: ["run", PAPER, "--step", "1e999", "--out", t / "out"], 2, "must be a finite number"),
    ("step negative", lambda t, f: ["run", PAPER, "--step", "-0.1", "--out", t / "out"], 2, "must be > 0"),
    ("step tiny", lambda t, f: ["run", PAPER, "--step", "1e-9", "--out", t / "out"], 2,
     "communication_step = 1e-09: must be >= 1e-05 s"),
    ("step off grid", lambda t, f: ["run", ROOT / "scenarios" / "tip_in.toml", "--step", "0.07", "--out", t / "out"], 2,
     "is not on the communication grid of step 0.07 s"),
    ("study step off grid", lambda t, f: ["coupling-study", PAPER, "--steps", "0.05", "0.07", "--out", t / "o"], 2,
     "max_time = 900 s is not on the communication grid of step 0.07 s"),
    ("device as data file", lambda t, f: ["run", scenario_with(t, SHORT.replace(str(DATA / "powertrain.toml"),
                                                                                   "/dev/zero")), "--out", t / "o"], 2,
     "[scenario] data: is not a file /dev/zero"),
    ("just outside a range", lambda t, f: ["run", scenario_with(t, SHORT.replace("fuel_supply = 1.0",
                                                                                 "fuel_supply = 1.0000001")),
                                           "--out", t / "o"], 2, "fuel_supply = 1.0000001: must be <= 1"),
    ("unknown key lists the allowed", lambda t, f: ["run", scenario_with(t, SHORT.replace("[inputs]", "bogus = 1\n[inputs]")),
                                                    "--out", t / "o"], 2,
     "unknown key 'bogus'; allowed keys: data, description, engine_fmu, name, vehicle_fmu"),
    ("sweep file to run", lambda t, f: ["run", ROOT / "scenarios" / "sweeps" / "reducer_and_diameter.toml", "--out",
                                        t / "o"], 2, "it looks like a sweep file: give it to hdtc sweep"),
    ("scenario file to sweep", lambda t, f: ["sweep", PAPER, "--out", t / "o"], 2,
     "it looks like a scenario file: give it to hdtc run"),
    ("locked start without a schedule", lambda t, f: ["run", scenario_with(t, SHORT.replace(
        "[inputs]", "[initial]\nspeed = 20.0\nlockup = true\n[inputs]")), "--out", t / "o"], 2,
     "needs a [transmission] schedule with a [lockup] table"),
    ("locked start with idle", lambda t, f: ["run", _locked_variant(t, 'mode = "steady"', 'mode = "idle"'), "--out",
                                             t / "o"], 2, "= true with mode = 'idle'"),
    ("locked start too slow", lambda t, f: ["run", _locked_variant(t, "speed = 22.22222222222222", "speed = 0.5"),
                                            "--out", t / "o"], 2, "below its idle speed"),
    ("step too many", lambda t, f: ["run", PAPER, "--step", "0.0001", "--out", t / "out"], 2,
     "takes 9,000,000 steps, more than the 2,000,000 allowed"),
    ("step count at the limit", lambda t, f: ["run", scenario_with(t, SHORT.replace("max_time = 2.0", "max_time = 200.0")),
                                              "--step", "0.0001", "--json", "--out", _file(t, "taken")], 2,
     "exists and is not a folder"),  # 2,000,000 steps exactly are allowed: the next check speaks
    ("tolerance negative exponent", lambda t, f: ["run", PAPER, "--tolerance", "-1e-5", "--out", t / "out"], 2,
     "argument --tolerance: '-1e-5': must be in [1e-10, 0.1]"),
    ("scheme unknown", lambda t, f: ["run", PAPER, "--scheme", "magic", "--out", t / "out"], 2,
     "invalid choice: 'magic' (choose from 'interface-jacobian', 'gauss-seidel', 'jacobi', 'iterative')"),
    ("unknown option", lambda t, f: ["run", PAPER, "--fast"], 2, "unrecognized arguments: --fast"),
    ("no command", lambda t, f: [], 2, "the following arguments are required: COMMAND"),
    ("out is a file", lambda t, f: ["run", scenario_with(t, SHORT), "--out", _file(t, "taken")], 2,
     "exists and is not a folder"),
    ("out empty", lambda t, f: ["run", scenario_with(t, SHORT), "--out", ""], 2, "--out: empty; give a folder"),
    ("out a symlink loop", lambda t, f: ["run", scenario_with(t, SHORT), "--out", _loop(t)], 2,
     "a loop of symbolic links"),
    ("scenario a symlink loop", lambda t, f: ["run", _loop(t), "--out", t / "out"], 2, "a loop of symbolic links"),
    ("bom and crlf accepted", lambda t, f: ["check", _bom_crlf(t)], 0, ""),
    ("nested too deep", lambda t, f: ["run", scenario_with(t, "x = " + "[" * 5000 + "]" * 5000 + "\n"), "--out",
                                      t / "out"], 2, "nested too deeply"),
    ("nul in a path", lambda t, f: ["run", scenario_with(t, SHORT.replace('name = "short"',
                                                                          'name = "short"\nengine_fmu = "a\\u0000b"')),
                                    "--out", t / "out"], 2, "not a usable path"),
    ("implausible wheel", lambda t, f: ["run", scenario_with(t, SHORT + "[parameters]\nwheel_radius = 1e6\n"),
                                        "--out", t / "out"], 2, "wheel_radius = 1e+06: must be in [0.1, 1.5] m"),
    ("implausible diameter", lambda t, f: ["run", scenario_with(t, SHORT + "[parameters]\nactive_diameter = 10.0\n"),
                                           "--out", t / "out"], 2, "must be in [0.05, 1] m"),
    ("implausible idle", lambda t, f: ["run", scenario_with(t, SHORT + "[initial]\nmode = \"idle\"\nidle_speed_rpm = 1e9\n"),
                                       "--out", t / "out"], 2, "idle_speed_rpm = 1e+09: must be <= 5000 rpm"),
    ("junit onto a scenario", lambda t, f: ["regress", scenario_with(t, SHORT), "--junit", t / "probe.toml"], 2,
     "is one of the command's input files"),
    ("junit onto a device", lambda t, f: ["regress", scenario_with(t, SHORT), "--junit", _fifo(t)], 2,
     "not a regular file"),
    ("j643 onto a device", lambda t, f: ["j643", DATA / "converter_lambda.toml", "--out", _fifo(t), "--diameter", "0.11",
                                         "--density", "870"], 2, "not a regular file"),
    ("check an empty folder", lambda t, f: ["check", _folder(t, "empty")], 2, "no scenario files in"),
    ("libcosim step beyond stop", lambda t, f: ["libcosim", ROOT / "systems" / "fuel100_im1.5", "--kind", "osp",
                                                "--step", "0.5", "--stop", "0.1", "--out", t / "x.csv"], 2,
     "is longer than --stop"),
    ("libcosim broken osp", lambda t, f: ["libcosim", _broken_osp(t), "--kind", "osp", "--step", "0.05", "--stop", "1",
                                          "--out", t / "x.csv"], 4, "libcosim cannot run this system"),
    ("export a broken fmu", lambda t, f: ["export", _scenario_fmu(t, broken_fmu("not_a_zip", t, f)), "--format", "ssp",
                                          "--out", t / "s"], 4, "not a usable FMU"),
    ("corrupt fmu", lambda t, f: ["run", _scenario_fmu(t, broken_fmu("not_a_zip", t, f)), "--out", t / "out"], 4,
     "not a usable FMU (BadZipFile"),
    ("empty fmu", lambda t, f: ["run", _scenario_fmu(t, broken_fmu("empty", t, f)), "--out", t / "out"], 4,
     "not a usable FMU"),
    ("broken xml", lambda t, f: ["run", _scenario_fmu(t, broken_fmu("broken_xml", t, f)), "--out", t / "out"], 4,
     "not a usable FMU"),
    ("no binary", lambda t, f: ["run", _scenario_fmu(t, broken_fmu("no_binary", t, f)), "--out", t / "out"], 4,
     "not a usable FMU"),
    ("vehicle as engine", lambda t, f: ["run", _scenario_fmu(t, f[1]), "--out", t / "out"], 4,
     "the FMUs do not fit the master's connections"),
    ("regress without expected", lambda t, f: ["regress", scenario_with(t, SHORT)], 1, ""),
    ("check corrupt fmu", lambda t, f: ["check", _scenario_fmu(t, broken_fmu("broken_xml", t, f))], 1, ""),
    ("j643 diameter nan", lambda t, f: ["j643", DATA / "converter_lambda.toml", "--out", t / "j.toml", "--diameter", "nan",
                                        "--density", "870"], 2, "argument --diameter: 'nan': must be a finite number"),
    ("j643 diameter tiny", lambda t, f: ["j643", DATA / "converter_lambda.toml", "--out", t / "j.toml", "--diameter",
                                         "1e-300", "--density", "870"], 2, "must be in [0.01, 5] m"),
    ("j643 step", lambda t, f: ["j643", DATA / "converter_lambda.toml", "--out", t / "j.toml", "--diameter", "0.11",
                                "--density", "870", "--speed-ratio-step", "1e-9"], 2, "must be in [0.001, 1]"),
    ("j643 out is a folder", lambda t, f: ["j643", DATA / "converter_lambda.toml", "--out", t, "--diameter", "0.11",
                                           "--density", "870"], 2, "is a folder"),
    ("j643 not lambda", lambda t, f: ["j643", DATA / "powertrain.toml", "--out", t / "j.toml", "--diameter", "0.11",
                                      "--density", "870"], 2, "must be of kind 'hdtc-converter'"),
    ("match fraction", lambda t, f: ["match", "--fraction", "7", "--out", t], 2, "must be in [0.05, 1.5]"),
    ("match fuel", lambda t, f: ["match", "--fuel", "0", "--out", t], 2, "must be in (0, 1]"),
    ("match data", lambda t, f: ["match", "--data", t / "none.toml", "--out", t], 2, "no such data file"),
    ("sweep bad type", lambda t, f: ["sweep", sweep_with(t, '[parameters.mass]\nvalues = ["heavy"]\n'), "--out", t / "o"],
     2, "values[0] = 'heavy': must be a number"),
    ("sweep too big", lambda t, f: ["sweep", sweep_with(t, '[parameters.mass]\nstart = 1000.0\nstop = 2000.0\ncount = 5000\n'),
                                    "--out", t / "o"], 2, "give --max-points 5000"),
    ("sweep unsafe name", lambda t, f: ["sweep", sweep_with(t, '[parameters.mass]\nvalues = [1000.0]\n', name="a b"),
                                        "--out", t / "o"], 2, "may contain only letters"),
    ("scheduler garbage", lambda t, f: ["sweep", sweep_with(t, '[parameters.mass]\nvalues = [1000.0]\n'), "--scheduler",
                                        "tcp://host:notaport", "--out", t / "o"], 2, "not a scheduler address"),
    ("workers zero", lambda t, f: ["sweep", PAPER, "--workers", "0"], 2, "must be in [1, 256]"),
    ("libcosim missing", lambda t, f: ["libcosim", t / "none", "--kind", "osp", "--step", "0.05", "--stop", "1",
                                       "--out", t / "x.csv"], 2, "no such system structure"),
    ("export with events", lambda t, f: ["export", ROOT / "scenarios" / "tip_in.toml", "--format", "osp", "--out", t / "s"],
     2, "timed event(s)"),
]


def _locked_variant(folder: Path, old: str, new: str) -> Path:
    """kick_down_lockup.toml with one line changed, its relative paths made absolute."""
    source = ROOT / "scenarios" / "automatic" / "kick_down_lockup.toml"
    text = source.read_text().replace("../../", f"{ROOT}/").split("[expected]")[0]
    assert old in text
    return scenario_with(folder, text.replace(old, new), "locked.toml")


def _loop(folder: Path) -> Path:
    link = folder / "loop.toml"
    link.symlink_to(link)
    return link


def _fifo(folder: Path) -> Path:
    path = folder / "pipe"
    os.mkfifo(path)
    return path


def _folder(folder: Path, name: str) -> Path:
    path = folder / name
    path.mkdir()
    return path


def _bom_crlf(folder: Path) -> Path:
    path = folder / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbf" + SHORT.replace("\n", "\r\n").encode())
    return path


def _broken_osp(folder: Path) -> Path:
    system = folder / "sys"
    system.mkdir()
    (system / "OspSystemStructure.xml").write_text("<OspSystemStructure><broken")
    return system


def _binary(folder: Path) -> Path:
    path = folder / "binary.toml"
    path.write_bytes(b"name = 1\n\xff\xfe\x00\x01")
    return path


def _file(folder: Path, name: str) -> Path:
    path = folder / name
    path.write_text("not a folder")
    return path


def _scenario_fmu(folder: Path, engine: Path) -> Path:
    return scenario_with(folder, SHORT.replace('name = "short"', f'name = "short"\nengine_fmu = "{engine}"'), "fmu.toml")


@pytest.mark.parametrize("case, make, code, fragment", CASES, ids=[c[0] for c in CASES])
def test_bad_input_gives_one_line_and_its_exit_code(fmus, tmp_path, case, make, code, fragment):
    work = tmp_path / "work"
    work.mkdir()
    argv = make(work, fmus)
    got, stdout, stderr = hdtc_in_process(argv, work)
    assert "Traceback" not in stderr, stderr
    assert got == code, f"{case}: exit {got}, expected {code}\nstdout: {stdout}\nstderr: {stderr}"
    if code not in (0, 1):
        assert stderr.count("\n") == 1, f"{case}: not one line:\n{stderr}"
        assert fragment in stderr, f"{case}: {fragment!r} not in {stderr!r}"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["work"], "nothing written beside the work folder"


def test_a_rejected_j643_command_leaves_the_existing_file_alone(tmp_path):
    target = tmp_path / "converter.toml"
    target.write_text("precious\n")
    code, _, stderr = hdtc_in_process(["j643", DATA / "powertrain.toml", "--out", target, "--diameter", "0.11",
                                       "--density", "870"], tmp_path)
    assert code == 2 and target.read_text() == "precious\n", stderr
    code, _, stderr = hdtc_in_process(["j643", DATA / "converter_lambda.toml", "--out", target, "--diameter", "0.11",
                                       "--density", "1e9"], tmp_path)
    assert code == 2 and target.read_text() == "precious\n", stderr


def test_regen_keeps_the_file_as_the_user_had_it(tmp_path):
    """Permissions and CRLF line endings survive a regeneration; expected values that regen
    cannot rewrite (inline) are refused naming the user's file, which is unchanged."""
    scenario = scenario_with(tmp_path, "")
    scenario.write_bytes(SHORT.replace("\n", "\r\n").encode())
    scenario.chmod(0o600)
    code, _, stderr = hdtc_in_process(["regen", scenario], tmp_path)
    assert code == 0, stderr
    assert oct(scenario.stat().st_mode & 0o777) == "0o600", "the file's permissions are kept"
    raw = scenario.read_bytes()
    assert b"[expected.metrics]" in raw and raw.count(b"\n") == raw.count(b"\r\n"), "CRLF kept on every line"
    scenario.write_text('expected = { source = "by hand", metrics = { max_speed = 1.0 } }\n' + SHORT)
    before = scenario.read_bytes()
    code, _, stderr = hdtc_in_process(["regen", scenario], tmp_path)
    assert code == 2 and stderr.count("\n") == 1, stderr
    assert f"{scenario}: its expected values are not in an [expected] table" in stderr, stderr
    assert scenario.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["probe.toml"], "no temporary file left"


def test_debug_shows_the_traceback(tmp_path):
    completed = subprocess.run([sys.executable, "-m", "hdtc", "run", tmp_path / "none.toml", "--debug"],
                               capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert completed.returncode == 2 and "Traceback" in completed.stderr
    environment = {**os.environ, "HDTC_DEBUG": "1"}
    completed = subprocess.run([sys.executable, "-m", "hdtc", "run", tmp_path / "none.toml"], env=environment,
                               capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert completed.returncode == 2 and "Traceback" in completed.stderr


def test_an_fmu_that_fails_to_instantiate_is_an_fmu_error(fmus, tmp_path):
    """Its Python raises in the constructor: exit 4 (an FMU that cannot be loaded), one line that
    says what the FMU said; nothing else runs."""
    engine = broken_fmu("raises", tmp_path, fmus)
    scenario = _scenario_fmu(tmp_path, engine)
    completed = subprocess.run([sys.executable, "-m", "hdtc", "run", str(scenario), "--out", str(tmp_path / "o"),
                                "--no-plots"], capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert completed.returncode == 4, completed.stderr
    assert completed.stderr.count("\n") == 1 and "could not be instantiated" in completed.stderr
    assert "boom in FMU" in completed.stderr, completed.stderr


def test_json_into_a_closed_pipe_ends_quietly(fmus, tmp_path):
    # the reader is gone before hdtc writes (it takes a second to check): every write meets a closed pipe
    command = f"{sys.executable} -m hdtc check --json {PAPER} {ROOT / 'scenarios' / 'tip_in.toml'} | head -c 0"
    completed = subprocess.run(["bash", "-o", "pipefail", "-c", command], capture_output=True, text=True, timeout=300,
                               cwd=tmp_path)
    assert completed.stderr == "", completed.stderr
    assert completed.returncode == 141, "128 + SIGPIPE, as any Unix tool cut off by head"


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="no /dev/full on this system")
@pytest.mark.parametrize("argv", [["--version"], ["check", "--json", str(PAPER)]])
def test_a_full_standard_output_is_named(argv, tmp_path):
    with open("/dev/full", "w") as full:
        completed = subprocess.run([sys.executable, "-m", "hdtc", *argv], stdout=full, stderr=subprocess.PIPE,
                                   text=True, timeout=120, cwd=tmp_path)
    assert completed.returncode == 2, completed.stderr
    assert completed.stderr.endswith("error: cannot write to standard output: No space left on device\n"), \
        completed.stderr


def test_a_deleted_current_folder_is_named(tmp_path):
    command = f"mkdir gone && cd gone && rmdir ../gone && exec {sys.executable} -m hdtc check {PAPER}"
    completed = subprocess.run(["bash", "-c", command], capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert completed.returncode == 2, completed.stderr
    assert "the current folder no longer exists" in completed.stderr and completed.stderr.count("\n") == 1


def private_temp(folder: Path) -> dict:
    """An environment whose temporary folder is `folder`/tmp (created): what a process leaves
    there is its own, whatever runs beside it."""
    temp = folder / "tmp"
    temp.mkdir()
    return {**os.environ, "TMPDIR": str(temp)}


@pytest.mark.parametrize("signum, code, word", [(signal.SIGINT, 130, "interrupted"), (signal.SIGTERM, 143, "terminated")])
def test_a_signal_in_the_middle_of_a_run(fmus, tmp_path, signum, code, word):
    """The run stops with 130/143 and one line; the previous results stay as they were; no
    partial folder and no unpacked FMU stays behind."""
    scenario = scenario_with(tmp_path, SHORT.replace("max_time = 2.0", "max_time = 1500.0").replace(
        "[scenario]", "[coupling]\ncommunication_step = 0.001\n[scenario]"))
    out = tmp_path / "out"
    (out / "short" / "cosimulation").mkdir(parents=True)
    (out / "short" / "cosimulation" / "metrics.json").write_text('{"previous": true}')
    environment = private_temp(tmp_path)
    temp = Path(environment["TMPDIR"])
    with session([sys.executable, "-m", "hdtc", "run", scenario, "--out", out], cwd=tmp_path, env=environment,
                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) as process:
        wait_until(lambda: any(temp.iterdir()), 300, "the FMUs unpacked")
        time.sleep(1.0)  # into the stepping (any moment must do)
        process.send_signal(signum)
        _, stderr = process.communicate(timeout=120)
    assert process.returncode == code, stderr
    assert stderr.strip() == f"hdtc run: {word}", stderr
    assert json.loads((out / "short" / "cosimulation" / "metrics.json").read_text()) == {"previous": True}
    assert sorted(p.name for p in (out / "short").iterdir()) == ["cosimulation"], "no partial folder"
    assert list(Path(environment["TMPDIR"]).iterdir()) == [], "the unpacked FMUs were removed"


def mounted_tmpfs(folder: Path, size: str, read_only=False):
    folder.mkdir()
    options = f"size={size}" + (",ro" if read_only else "")
    result = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(folder)], capture_output=True)
    if result.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here (needs root): {result.stderr.decode().strip()}")
    return folder


@pytest.mark.skipif(os.geteuid() != 0, reason="mounting a tiny tmpfs needs root")
@pytest.mark.parametrize("read_only", [False, True], ids=["full disk", "read-only"])
def test_a_full_or_read_only_file_system(fmus, tmp_path, read_only):
    mount = mounted_tmpfs(tmp_path / "disk", "64k", read_only)
    try:
        code, _, stderr = hdtc_in_process(["run", ROOT / "scenarios" / "tip_in.toml", "--out", mount / "out"], tmp_path)
        reason = "Read-only file system" if read_only else "No space left on device"
        assert code == 2 and reason in stderr and stderr.count("\n") == 1, stderr
        assert "Traceback" not in stderr
        if not read_only:
            leftovers = [p for p in (mount / "out").rglob("*")] if (mount / "out").exists() else []
            assert not [p for p in leftovers if p.is_file()], f"partial files left: {leftovers}"
    finally:
        subprocess.run(["umount", str(mount)], check=False)


@pytest.mark.skipif(os.geteuid() != 0, reason="mounting a tiny tmpfs needs root")
def test_a_full_temporary_folder_is_named_not_blamed_on_the_fmu(fmus, tmp_path):
    """TMPDIR with no room for the unpacked FMUs: exit 2 naming the temporary folder (the FMU file
    is fine), and no half-unpacked folder left there."""
    mount = mounted_tmpfs(tmp_path / "temp", "256k")
    try:
        completed = subprocess.run([sys.executable, "-m", "hdtc", "run", ROOT / "scenarios" / "tip_in.toml", "--out",
                                    tmp_path / "out"], capture_output=True, text=True, timeout=300,
                                   env={**os.environ, "TMPDIR": str(mount)})
        assert completed.returncode == 2, completed.stderr
        assert f"cannot unpack the FMU into the temporary folder {mount} (No space left on device)" in \
            completed.stderr and completed.stderr.count("\n") == 1, completed.stderr
        assert list(mount.iterdir()) == [], "nothing half-unpacked left"
    finally:
        subprocess.run(["umount", str(mount)], check=False)


def test_a_changed_sweep_is_not_resumed(fmus, tmp_path):
    path = sweep_with(tmp_path, '[parameters.reducer_ratio]\nvalues = [0.35, 0.40]\n')
    code, _, stderr = hdtc_in_process(["sweep", path, "--out", tmp_path / "o", "--workers", "1", "--no-plots"], tmp_path)
    assert code == 0, stderr
    path.write_text(path.read_text().replace("0.40", "0.45"))
    code, _, stderr = hdtc_in_process(["sweep", path, "--out", tmp_path / "o", "--resume", "--workers", "1"], tmp_path)
    assert code == 2 and "belongs to another definition or base scenario" in stderr, stderr
    assert (tmp_path / "o" / "probe.csv").read_text().count("\n") == 3, "the previous table is untouched"


def test_a_corrupt_journal_names_its_line(fmus, tmp_path):
    path = sweep_with(tmp_path, '[parameters.reducer_ratio]\nvalues = [0.35, 0.40]\n')
    out = tmp_path / "o"
    code, _, stderr = hdtc_in_process(["sweep", path, "--out", out, "--workers", "1", "--no-plots"], tmp_path)
    assert code == 0, stderr
    journal = out / "probe.csv"
    lines = journal.read_text().splitlines(keepends=True)
    journal.write_text(lines[0] + "garbage,,\n" + "".join(lines[1:]))
    code, _, stderr = hdtc_in_process(["sweep", path, "--out", out, "--resume", "--workers", "1"], tmp_path)
    assert code == 2 and "probe.csv: line 2:" in stderr, stderr


def test_a_half_written_last_line_is_dropped_on_resume(fmus, tmp_path):
    path = sweep_with(tmp_path, '[parameters.reducer_ratio]\nvalues = [0.35, 0.40]\n')
    out = tmp_path / "o"
    assert hdtc_in_process(["sweep", path, "--out", out, "--workers", "1", "--no-plots"], tmp_path)[0] == 0
    journal = out / "probe.csv"
    text = journal.read_text()
    journal.write_text(text[: text.rindex("\n", 0, len(text) - 1) + 1] + text.splitlines()[-1][:15])
    code, stdout, stderr = hdtc_in_process(["sweep", path, "--out", out, "--resume", "--workers", "1", "--no-plots"],
                                           tmp_path)
    assert code == 0 and "2 point(s) (1 run now, 1 done before and kept), 0 failed" in stdout, stdout + stderr


def test_every_point_failed_exits_non_zero(fmus, tmp_path):
    path = sweep_with(tmp_path, 'method = "list"\n[parameters.planetary_efficiency]\nvalues = [1.5, 2.0]\n')
    code, _, stderr = hdtc_in_process(["sweep", path, "--out", tmp_path / "o", "--workers", "1", "--no-plots"], tmp_path)
    assert code == 3 and "every one of the 2 point(s) failed" in stderr, stderr


def silent_peer():
    """A TCP server that accepts connections and never says a word."""
    import socket
    import threading

    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(8)
    accepted = []

    def serve():
        while True:
            try:
                accepted.append(server.accept()[0])
            except OSError:
                return

    threading.Thread(target=serve, daemon=True).start()
    return server, accepted


@pytest.mark.parametrize("peer", ["unreachable", "silent"])
def test_a_scheduler_that_does_not_answer(fmus, tmp_path, peer):
    path = sweep_with(tmp_path, '[parameters.reducer_ratio]\nvalues = [0.35]\n')
    out = tmp_path / "o"
    out.mkdir()
    (out / "probe.csv").write_text("previous results\n")
    server = None
    if peer == "silent":
        server, _ = silent_peer()
        address = f"tcp://127.0.0.1:{server.getsockname()[1]}"
    else:
        address = "tcp://127.0.0.1:1"
    started = time.monotonic()
    try:
        code, _, stderr = hdtc_in_process(["sweep", path, "--out", out, "--scheduler", address, "--timeout", "3"],
                                          tmp_path)
    finally:
        if server is not None:
            server.close()
    elapsed = time.monotonic() - started
    assert code == 2 and f"--scheduler {address}: cannot connect within 3 s" in stderr, stderr
    assert stderr.count("\n") == 1, stderr
    assert elapsed < 30, f"took {elapsed:.1f} s"
    assert sorted(p.name for p in out.iterdir()) == ["probe.csv"] and (out / "probe.csv").read_text() == \
        "previous results\n", "nothing in --out touched"


def journal_rows(out: Path) -> int:
    """Rows in the running journal of the study `probe` in `out` (0 before it exists)."""
    journal = out / journal_names("probe")[0]
    return journal.read_text().count("\n") - 1 if journal.is_file() else 0


@pytest.mark.parametrize("command, signum, moment", [("sweep", signal.SIGTERM, "a point journaled"),
                                                     ("sweep", signal.SIGINT, "a point journaled"),
                                                     ("sweep", signal.SIGINT, "the cluster starting"),
                                                     ("sweep", signal.SIGTERM, "the cluster starting"),
                                                     ("reference", signal.SIGINT, "solving")])
def test_a_signal_in_the_middle_of_a_sweep_or_a_reference_solve(fmus, tmp_path, command, signum, moment):
    """Stopped within seconds with 130/143 and one line, the previous table untouched, no worker
    and no Dask scratch left behind: mid-sweep, and while the local cluster starts (the moment its
    scratch folder appears); the reference mid-solve."""
    out = tmp_path / "o"
    out.mkdir()
    (out / "probe.csv").write_text("previous results\n")
    if command == "sweep":
        path = sweep_with(tmp_path, '[parameters.reducer_ratio]\nstart = 0.30\nstop = 0.44\ncount = 400\n')
        argv = ["sweep", path, "--out", out, "--workers", "2"]
    else:
        path = scenario_with(tmp_path, SHORT.replace("max_time = 2.0", "max_time = 36000.0"))
        argv = ["reference", path, "--out", out]
    environment = private_temp(tmp_path)
    temp = Path(environment["TMPDIR"])
    with session([sys.executable, "-m", "hdtc", *map(str, argv)], cwd=tmp_path, env=environment,
                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) as process:
        if moment == "the cluster starting":
            wait_until(lambda: any(temp.glob("hdtc-dask-*")), 300, moment)
        elif moment == "a point journaled":
            wait_until(lambda: journal_rows(out) >= 1, 600, moment)
        else:
            time.sleep(3.0)  # any moment must do
        sent = time.monotonic()
        process.send_signal(signum)
        _, stderr = process.communicate(timeout=120)
        stopped = time.monotonic() - sent
    assert process.returncode == 128 + signum, stderr
    assert stderr.strip().endswith(("interrupted", "terminated")) and stderr.count("\n") == 1, stderr
    assert stopped < 15, f"stopped {stopped:.1f} s after the signal"
    assert (out / "probe.csv").read_text() == "previous results\n"
    assert list(temp.iterdir()) == [], "no Dask scratch or unpacked FMU left behind"
    assert not cluster_processes(temp), "no worker left running"


def cluster_processes(temp: Path) -> list:
    """Processes whose TMPDIR is `temp` (this test's private one) or inside it: a study's cluster
    and its workers."""
    found = []
    for entry in Path("/proc").iterdir():
        try:
            environment = (entry / "environ").read_bytes().split(b"\0") if entry.name.isdigit() else []
        except OSError:
            continue
        if any(variable.startswith(f"TMPDIR={temp}".encode()) for variable in environment):
            found.append(int(entry.name))
    return found
