"""The exported OSP and SSP system structures in libcosim, against the fmpy harness.

libcosim runs in a subprocess (it loads and unloads the pythonfmu binaries itself). Its
fixed-step algorithm is classic Jacobi, as the harness's `jacobi` scheme: the vehicle speed must
agree to rounding. libcosim samples outputs before passing the connections on, so its dynamic
factor at t_k+1 is the harness's at t_k up to the drag change over one step.
"""
import subprocess
import sys

import numpy as np
import pytest
from fmpy.ssp.ssd import read_ssd, validate_tree
from lxml import etree

from hdtc.interop.export import export, osp_document, relative_sources, ssd_document
from hdtc.studies.paper import PAPER_CASES, PAPER_FOLDER
from hdtc.results.files import read_series_csv
from hdtc.results.runs import cosimulate
from hdtc.scenarios.scenario import load_scenario
from hdtc.core.errors import ScenarioError
from hdtc_physics.assembly import make_powertrain
from hdtc_physics.metrics import compute_metrics
from hdtc_physics.outputs import PAPER_METRIC_KEYS

from support import ROOT, relative_error

CASE = ROOT / "scenarios" / "paper" / "fuel100_im1.5.toml"
STEP = 0.05


@pytest.fixture(scope="module")
def harness_jacobi(fmus):
    scenario = load_scenario(CASE, scheme="jacobi", communication_step=STEP)
    return scenario, cosimulate(scenario)


def libcosim(system, kind, stop, tmp_path):
    out = tmp_path / f"{kind}.csv"
    completed = subprocess.run([sys.executable, "-m", "hdtc", "libcosim", str(system), "--kind", kind,
                                "--step", str(STEP), "--stop", str(stop), "--out", str(out)],
                               capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert completed.returncode == 0, completed.stderr
    return read_series_csv(out)


@pytest.mark.parametrize("kind", ["osp", "ssp"])
def test_libcosim_matches_the_harness_jacobi_run(harness_jacobi, tmp_path, kind):
    scenario, record = harness_jacobi
    files = export(scenario, kind, tmp_path / "system")
    system = files[0].parent if kind == "osp" else files[1]  # the folder, or the zipped .ssp
    trace = libcosim(system, kind, record.simulated_time, tmp_path)
    ours = record.data
    assert np.allclose(trace["time"], ours["time"][1:len(trace["time"]) + 1], rtol=0, atol=1e-9)
    speed = ours["vehicle_speed"][1:len(trace["time"]) + 1]
    speed_error = np.max(np.abs(trace["vehicle_speed"] - speed) / np.maximum(speed, 1.0))
    assert speed_error < 1e-6, f"vehicle speed differs by {speed_error:.2e} (relative)"
    # libcosim's D at t_k+1 is made of the torque of t_k and the drag of t_k+1:
    # the harness's D at t_k minus the drag change over the step, over m g
    count = len(trace["time"])
    weight = scenario.model_parameters.mass * scenario.model_parameters.gravity
    drag = ours["aero_drag"]
    expected = ours["dynamic_factor"][:count] - (drag[1:count + 1] - drag[:count]) / weight
    d_error = np.max(np.abs(trace["dynamic_factor"] - expected))
    assert d_error < 1e-9, f"dynamic factor differs by {d_error:.2e}"
    # metrics from libcosim's own trace, its feedthrough outputs put back to the step they belong to
    retimed = {"time": np.asarray(trace["time"][:-1]), "vehicle_speed": np.asarray(trace["vehicle_speed"][:-1]),
               "dynamic_factor": np.asarray(trace["dynamic_factor"][1:]),
               "acceleration": np.asarray(trace["acceleration"][1:])}
    side = make_powertrain(scenario.model_data).vehicle_side
    metrics = compute_metrics(retimed, rolling_resistance_coefficient=side.rolling_resistance_coefficient,
                              rotating_mass_coefficient=side.rotating_mass_coefficient, gravity=side.gravity)
    for key in PAPER_METRIC_KEYS:
        error = relative_error(metrics[key], record.metrics[key])
        assert error < 1e-3, f"{kind} {key}: libcosim {metrics[key]:.6g}, harness {record.metrics[key]:.6g}"


def test_shipped_systems_are_current_and_valid(fmus, tmp_path):
    """systems/<case>/ holds what `hdtc export` writes now (with the note on a fixed-step host's
    coupling error that it carries, checked on its own below); the .ssd and .ssp validate against SSP 1.0."""
    for case in PAPER_CASES:
        folder = ROOT / "systems" / case
        scenario = load_scenario(PAPER_FOLDER / f"{case}.toml")
        sources = relative_sources(scenario, folder)
        shipped = (folder / "OspSystemStructure.xml").read_text()
        note = shipped.split("<!-- ", 1)[1].split(" -->", 1)[0]
        assert note.startswith("A fixed-step Jacobi host (libcosim's algorithm) at 0.05 s: D_max +"), note
        assert shipped.encode() == osp_document(scenario, sources, note), (
            f"systems/{case}/OspSystemStructure.xml is out of date: `hdtc export ... --format osp`")
        assert (folder / "SystemStructure.ssd").read_bytes() == ssd_document(scenario, sources, note), (
            f"systems/{case}/SystemStructure.ssd is out of date: `hdtc export ... --format ssp`")
        validate_tree(etree.parse(str(folder / "SystemStructure.ssd")).getroot(), "SystemStructureDescription.xsd")
    archive = export(load_scenario(CASE), "ssp", tmp_path, note="")[1]
    read_ssd(str(archive), validate=True)


def test_scenarios_with_events_cannot_be_exported(tmp_path):
    with pytest.raises(ScenarioError, match="has 1 timed event"):
        export(load_scenario(ROOT / "scenarios" / "tip_in.toml"), "osp", tmp_path)


def test_the_export_states_the_coupling_error_a_fixed_step_host_should_expect(fmus):
    """`host_coupling_note` on fuel100_im1.5 at 0.05 s: D_max's error of the harness's jacobi (what
    libcosim runs, to rounding) against the reference, and the step that keeps it within 1e-3; the
    scheme is first order, so at half the step the error is half (measured: 6.06e-2 and 3.03e-2, ratio 2.00)."""
    from dataclasses import replace

    from hdtc.interop.export import host_coupling_note
    from hdtc.results.runs import cosimulate, solve

    scenario = load_scenario(PAPER_FOLDER / "fuel100_im1.5.toml")
    exact = solve(scenario).metrics["dynamic_factor_max"]
    errors = {}
    for step in (0.05, 0.025):
        jacobi = replace(scenario, coupling=replace(scenario.coupling, scheme="jacobi", step_control="fixed",
                                                    communication_step=step))
        errors[step] = (cosimulate(jacobi).metrics["dynamic_factor_max"] - exact) / exact
    assert 1.7 < errors[0.05] / errors[0.025] < 2.3, errors
    note = host_coupling_note(scenario)
    assert f"at 0.05 s: D_max {errors[0.05]:+.1e} relative to the monolithic reference" in note, note
    assert f"steps of {0.05 * 1e-3 / abs(errors[0.05]):.2g} s or less keep D_max within 0.001" in note, note


def test_an_export_whose_jacobi_run_fails_says_so_in_its_note(fmus, monkeypatch):
    """Where the harness cannot measure the host's coupling error (its jacobi run failed), the note
    says why instead of a number, and the export is still written."""
    from dataclasses import replace

    import hdtc.results.runs as runs
    from hdtc.interop.export import host_coupling_note

    cosimulate = runs.cosimulate
    monkeypatch.setattr(runs, "cosimulate", lambda scenario, progress=False: replace(
        cosimulate(scenario), metrics={}, complete=False, error="fmi2DoStep at t = 1 s returned Discard"))
    note = host_coupling_note(load_scenario(CASE))
    assert note == ("A fixed-step Jacobi host (libcosim's algorithm) at 0.05 s: its coupling error could not be "
                    "measured here (fmi2DoStep at t = 1 s returned Discard)."), note
