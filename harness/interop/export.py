"""System structure files for other FMI tools, generated from a scenario (docs/interop.md).

* ``OspSystemStructure.xml`` for the Open Simulation Platform's libcosim: the FMUs (two, or three
  with an automatic transmission's ShiftControl, stepped at its sample period) with their start
  values, the connections, the fixed-step algorithm and the scenario's communication step;
* SSP 1.0: ``SystemStructure.ssd`` referencing the FMUs, and a zipped ``<name>.ssp`` that holds
  the .ssd and the FMUs themselves (``resources/``).

The connections are the power bond, torque forward and speed back (the interface Jacobian and
torque rate of the harness's default scheme need its turbine-speed ramp to pay off, which a
fixed-step master cannot send: docs/interop.md), and the shift control's signals
(`cosim.system.SHIFT_CONNECTIONS`, Integer and Boolean among them). Start values are every FMU
parameter of the scenario (its data set with its overrides) and the inputs at t = 0. A scenario
with timed events cannot be exported (these files hold start values only).
"""
import os
import zipfile
from dataclasses import replace
from pathlib import Path
from typing import Dict, List, Optional
from xml.dom import minidom
from xml.etree import ElementTree

from hdtc_fmi.variables import BUNDLED_DATA_FOLDER, FMU_VARIABLES

from ..fmu.build import DATA_FILES, DEFAULT_DATA, FIXED_TIMESTAMP, PROJECT_VERSION
from ..cosim.fmus import read_fmu_description
from ..cosim.system import System, scenario_system
from ..core.errors import ScenarioError
from ..scenarios.scenario import Scenario

OSP_NAMESPACE = "http://opensimulationplatform.com/MSMI/OSPSystemStructure"
SSD = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
HOST_TARGET = 1e-3  # the D_max error the export's note names a fixed-step host's step for


def _portable(value, variable) -> object:
    """A bundled default data file becomes the FMU-relative path the FMU resolves itself."""
    if variable.spec is not None and variable.spec.unit == "path":
        path = Path(value)
        if path.parent == DEFAULT_DATA and path.name in DATA_FILES:
            return f"{BUNDLED_DATA_FOLDER}/{path.name}"
    return value


def _variables(system: System, role: str) -> dict:
    return {v.name: v for v in FMU_VARIABLES[system.instance(role).model]}


def start_values(scenario: Scenario, system: System) -> Dict[str, Dict[str, object]]:
    """For each FMU instance, the start value of every parameter and driven input of the scenario."""
    if scenario.run.events:
        raise ScenarioError(f"{scenario.path}: has {len(scenario.run.events)} timed event(s); an exported system "
                            "structure holds start values only (run it with `hdtc run`)")
    at_start = dict(zip(("fuel_supply", "road_grade", "brake_force"), scenario.run.inputs_at(0.0)))
    values = {i.name: dict(i.parameters) for i in system.instances}
    for input_name, role, name, _ in system.driven:
        values[role][name] = at_start[input_name]
    return {role: {name: _portable(value, _variables(system, role)[name]) for name, value in entries.items()}
            for role, entries in values.items()}


def links(system: System):
    """The connections a fixed-step master passes: turbine speed back, turbine torque forward, the signals."""
    return system.bond.connections()[:2] + system.connections


def _pretty(root: ElementTree.Element) -> bytes:
    return minidom.parseString(ElementTree.tostring(root, encoding="utf-8")).toprettyxml(indent="  ", encoding="UTF-8")


def _value_text(kind: str, value) -> str:
    """A start value as SSP and OSP write it for a variable of type `kind`."""
    if kind == "String":
        return str(value)
    if kind == "Integer":
        return str(int(value))
    if kind == "Boolean":
        return "true" if value else "false"
    return repr(float(value))


def osp_document(scenario: Scenario, sources: Dict[str, str], note: str = "") -> bytes:
    """OspSystemStructure.xml (libcosimpy 0.0.6 wants `<Algorithm>fixedStep</Algorithm>`), `note`
    as a comment at its top (the format has no description)."""
    ElementTree.register_namespace("", OSP_NAMESPACE)
    system = scenario_system(fixed_steps(scenario))

    def element(parent, tag, text=None, **attributes):
        node = ElementTree.SubElement(parent, f"{{{OSP_NAMESPACE}}}{tag}", attributes)
        if text is not None:
            node.text = text
        return node

    root = ElementTree.Element(f"{{{OSP_NAMESPACE}}}OspSystemStructure", version="0.1")
    if note:
        root.append(ElementTree.Comment(f" {note} "))
    step = repr(scenario.coupling.communication_step)
    element(root, "StartTime", "0.0")
    element(root, "BaseStepSize", step)
    element(root, "Algorithm", "fixedStep")
    simulators = element(root, "Simulators")
    for role, values in start_values(scenario, system).items():
        # every simulator at the base step, the ShiftControl too (it takes any step): libcosim passes
        # outputs on after all have stepped, so a decision at a sample instant sees the plant one
        # base step before it, not a sample period before
        simulator = element(simulators, "Simulator", name=role, source=sources[role], stepSize=step)
        initial = element(simulator, "InitialValues")
        variables = _variables(system, role)
        for name, value in values.items():
            entry = element(initial, "InitialValue", variable=name)
            element(entry, variables[name].type, value=_value_text(variables[name].type, value))
    connections = element(root, "Connections")
    for link in links(system):
        connection = element(connections, "VariableConnection")
        element(connection, "Variable", simulator=link.source, name=link.output)
        element(connection, "Variable", simulator=link.target, name=link.input)
    return _pretty(root)


def ssd_document(scenario: Scenario, sources: Dict[str, str], note: str = "") -> bytes:
    """SystemStructure.ssd (SSP 1.0): components, connectors, parameter bindings, connections;
    `note` after the scenario's description in the system's."""
    for prefix, uri in (("ssd", SSD), ("ssc", SSC), ("ssv", SSV)):
        ElementTree.register_namespace(prefix, uri)
    system = scenario_system(fixed_steps(scenario))

    def element(parent, namespace, tag, **attributes):
        return ElementTree.SubElement(parent, f"{{{namespace}}}{tag}", attributes)

    root = ElementTree.Element(f"{{{SSD}}}SystemStructureDescription", version="1.0", name=scenario.name,
                               generationTool=f"hdtc-fmu {PROJECT_VERSION} (hdtc export)")
    ssd_system = element(root, SSD, "System", name="powertrain",
                         description=" ".join(filter(None, (scenario.description or scenario.name, note))))
    elements = element(ssd_system, SSD, "Elements")
    wired = links(system)
    exchanged = {(r, n) for link in wired for r, n in ((link.source, link.output), (link.target, link.input))}
    for role, values in start_values(scenario, system).items():
        component = element(elements, SSD, "Component", name=role, source=sources[role],
                            type="application/x-fmu-sharedlibrary")
        connectors = element(component, SSD, "Connectors")
        variables = _variables(system, role)
        for variable in variables.values():
            if variable.name in values or (role, variable.name) in exchanged:
                kind = "parameter" if variable.causality == "parameter" else variable.causality
                connector = element(connectors, SSD, "Connector", name=variable.name, kind=kind)
                element(connector, SSC, variable.type)
        bindings = element(component, SSD, "ParameterBindings")
        binding = element(bindings, SSD, "ParameterBinding")
        holder = element(binding, SSD, "ParameterValues")
        parameter_set = element(holder, SSV, "ParameterSet", version="1.0", name=f"{role}_start_values")
        parameters = element(parameter_set, SSV, "Parameters")
        for name, value in values.items():
            parameter = element(parameters, SSV, "Parameter", name=name)
            kind = variables[name].type
            element(parameter, SSV, kind, value=_value_text(kind, value))
    wires = element(ssd_system, SSD, "Connections")
    for link in wired:
        element(wires, SSD, "Connection", startElement=link.source, startConnector=link.output,
                endElement=link.target, endConnector=link.input)
    element(root, SSD, "DefaultExperiment", startTime="0.0", stopTime=repr(scenario.run.max_time))
    return _pretty(root)


def _fmu_files(scenario: Scenario) -> Dict[str, Path]:
    return {i.name: i.fmu for i in scenario_system(scenario).instances}


def relative_sources(scenario: Scenario, folder: Path) -> Dict[str, str]:
    """The scenario's FMU files as seen from `folder` (system files refer to them relatively)."""
    return {role: Path(os.path.relpath(path, folder.resolve())).as_posix()
            for role, path in _fmu_files(scenario).items()}


def fixed_steps(scenario: Scenario) -> Scenario:
    """The scenario as a fixed-step host runs it: its communication step, the FMUs' own RK4
    sub-steps (tolerance 0), whatever coupling the scenario has for the harness."""
    return replace(scenario, coupling=replace(scenario.coupling, step_control="fixed"))


def host_coupling_note(scenario: Scenario) -> str:
    """What a fixed-step host running the exported system with libcosim's algorithm (Jacobi) should
    expect at its step: D_max's relative error, measured by the harness's `jacobi` at that step (the
    same scheme, equal to libcosim to rounding) against the monolithic reference, and the step that
    keeps it within 1e-3 (the scheme is first order: the error falls as the step)."""
    from ..results.runs import cosimulate, solve

    step = scenario.coupling.communication_step
    jacobi = replace(scenario, coupling=replace(scenario.coupling, scheme="jacobi", step_control="fixed"))
    runs = (cosimulate(jacobi), solve(scenario))
    found, exact = (run.metrics.get("dynamic_factor_max") for run in runs)
    if found is None or not exact:  # a run that failed or has no D_max: nothing to measure the error by
        reasons = "; ".join(run.error for run in runs if run.error) or "no D_max"
        return (f"A fixed-step Jacobi host (libcosim's algorithm) at {step:g} s: its coupling error could not be "
                f"measured here ({reasons}).")
    error = (found - exact) / abs(exact)
    within = step * min(1.0, HOST_TARGET / abs(error)) if error else step
    return (f"A fixed-step Jacobi host (libcosim's algorithm) at {step:g} s: D_max {error:+.1e} relative to the "
            f"monolithic reference; the scheme is first order, so steps of {within:.2g} s or less keep D_max "
            f"within {HOST_TARGET:g} (or run it in hdtc, whose default coupling holds 1e-4).")


def export(scenario: Scenario, form: str, folder: Path, note: Optional[str] = None) -> List[Path]:
    """Write the system structure of `scenario` in `folder` (fixed steps of its communication step:
    `fixed_steps`), with `note` (default `host_coupling_note`) in its description; returns the files
    written."""
    from ..core.files import atomic_write

    fmus = _fmu_files(scenario)
    for path in fmus.values():  # a system of files that are not FMUs runs nowhere
        read_fmu_description(path)
    note = host_coupling_note(scenario) if note is None else note
    folder.mkdir(parents=True, exist_ok=True)
    relative = relative_sources(scenario, folder)
    if form == "osp":
        target = folder / "OspSystemStructure.xml"
        atomic_write(target, osp_document(scenario, relative, note))
        return [target]
    ssd = folder / "SystemStructure.ssd"
    atomic_write(ssd, ssd_document(scenario, relative, note))
    inside = {role: f"resources/{path.name}" for role, path in fmus.items()}
    archive = folder / f"{scenario.name}.ssp"
    temporary = archive.with_suffix(".ssp.tmp")
    with zipfile.ZipFile(temporary, "w", compression=zipfile.ZIP_DEFLATED) as ssp:
        ssp.writestr(zipfile.ZipInfo("SystemStructure.ssd", FIXED_TIMESTAMP),
                     ssd_document(scenario, inside, note))
        for role, path in fmus.items():
            ssp.writestr(zipfile.ZipInfo(inside[role], FIXED_TIMESTAMP), path.read_bytes())
    temporary.replace(archive)
    return [ssd, archive]
