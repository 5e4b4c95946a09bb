"""Build the Engine and Vehicle FMUs with pythonfmu, complete their modelDescription, validate.

Steps for each FMU:

1. stage the sources: the physics package and the FMI glue are copied under names that carry the
   model and a digest of their content (``_hdtc_physics_engine_<digest>``), and their imports
   rewritten, so a host process that imported its own ``hdtc_physics`` can never replace the
   bundled code, and each FMU's Python code is its own: a host that ran one FMU from a folder it has
   since deleted (fmpy's `simulate_fmu` on a .fmu file does) can still load the other; the default
   data files go to ``resources/data``;
2. build with pythonfmu (state get/set and serialisation enabled);
3. rewrite ``modelDescription.xml`` from the variable table: units and display units, min/max,
   descriptions, ``ModelStructure`` (outputs with their direct dependencies, initial unknowns), a
   GUID derived from the bundled content, no build date;
4. rewrite the archive with sorted entries and fixed timestamps: the same sources give the same
   bytes;
5. validate with ``fmpy validate`` and ``fmutool -check``: every problem is listed and the build
   fails if there is any.
"""
import ast
import hashlib
import importlib.util
import logging
import marshal
import re
import shutil
import subprocess
import sys
import tempfile
import uuid
import zipfile
from pathlib import Path
from typing import Dict, Iterable, List, Optional, Sequence
from xml.dom import minidom
from xml.etree import ElementTree

from hdtc_fmi.variables import (AUTHOR, BUNDLED_DATA_FOLDER, DISPLAY_UNITS, FMU_VARIABLES,
                                SHIFT_CONTROL_INPUT_DERIVATIVES, UNITS)

from ..core.errors import BuildError
from ..core.project import BUILD_DIR, ROOT, licence, version

FMU_SOURCES = ROOT / "fmu_src"
DEFAULT_DATA = ROOT / "data" / "paper"
PACKAGES = ("hdtc_physics", "hdtc_fmi")
# the data every FMU carries in resources/data: the paper's data set, curves and every shipped schedule,
# so that a system exported from a shipped scenario refers to them relatively and travels
DATA_FILES = ("powertrain.toml", "engine_full_load.toml", "engine_full_load_table.toml",
              "converter_lambda.toml", "converter_j643.toml", "shift_schedule.toml",
              "four_speed_shift_schedule.toml", "four_speed_comfort_schedule.toml",
              "four_speed_comfort_lockup_schedule.toml", "four_speed_lockup_schedule.toml",
              "two_speed_lockup_schedule.toml", "locked_first_gear_schedule.toml")
FIXED_TIMESTAMP = (1980, 1, 1, 0, 0, 0)
GUID_NAMESPACE = uuid.UUID("6f1c2a52-3b55-4f0e-9a4c-8d3e2b7a91c0")
PROJECT_VERSION = version()
PROJECT_LICENSE = licence()
MODELS = ("Engine", "Vehicle", "ShiftControl")
STAMP_NAME = ".build-inputs"  # digest of the inputs of the last successful build


def _source_files(folder: Path) -> List[Path]:
    return sorted(p for p in folder.rglob("*") if p.is_file() and "__pycache__" not in p.parts
                  and p.suffix in (".py", ".toml"))


def _module_file(name: str) -> Path:
    """The source file of a module of the bundled packages (`hdtc_physics.units`, `hdtc_fmi`)."""
    path = FMU_SOURCES.joinpath(*name.split("."))
    return path / "__init__.py" if path.is_dir() else path.with_suffix(".py")


def imported_sources(model: str) -> List[Path]:
    """The bundled packages' files an FMU's script imports, directly or through each other, lazily
    or not (read from the sources: every import statement), with the packages' __init__.py and the
    packages' TOML files: what its archive needs, and no more (the Engine does not carry the
    monolithic reference)."""
    wanted, pending = set(), [FMU_SOURCES / f"{model}.py"]
    while pending:
        path = pending.pop()
        package = path.parent.relative_to(FMU_SOURCES).parts
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = ".".join(package[:len(package) - node.level + 1] + ((node.module,) if node.module else ()))
                base = base if node.level else node.module
                names = [base] + [f"{base}.{alias.name}" for alias in node.names]
            else:
                continue
            for name in names:
                if name.split(".")[0] not in PACKAGES:
                    continue
                parts = name.split(".")
                for depth in range(1, len(parts) + 1):  # the packages on the way are imported too
                    found = _module_file(".".join(parts[:depth]))
                    if found.is_file() and found not in wanted:
                        wanted.add(found)
                        pending.append(found)
    data = [p for package in PACKAGES for p in _source_files(FMU_SOURCES / package) if p.suffix == ".toml"]
    return sorted(wanted | set(data))


def source_digest() -> str:
    """Digest of everything bundled besides the FMU script: both packages and the data files."""
    digest = hashlib.sha256()
    for package in PACKAGES:
        for path in _source_files(FMU_SOURCES / package):
            digest.update(str(path.relative_to(FMU_SOURCES)).encode() + b"\0" + path.read_bytes() + b"\0")
    for name in DATA_FILES:
        digest.update(name.encode() + b"\0" + (DEFAULT_DATA / name).read_bytes() + b"\0")
    return digest.hexdigest()


def build_inputs_digest() -> str:
    """Digest of everything a build depends on (bundled sources, FMU scripts, this builder)."""
    digest = hashlib.sha256(source_digest().encode())
    for path in [FMU_SOURCES / "Engine.py", FMU_SOURCES / "Vehicle.py", Path(__file__)]:
        digest.update(path.read_bytes())
    return digest.hexdigest()


def is_up_to_date(destination: Path = BUILD_DIR) -> bool:
    """True if `destination` holds both FMUs built from the current sources."""
    stamp = destination / STAMP_NAME
    return (stamp.is_file() and stamp.read_text() == build_inputs_digest()
            and all((destination / f"{m}.fmu").is_file() for m in MODELS))


def bundled_name(package: str, model: str, digest: str) -> str:
    return f"_{package}_{model.lower()}_{digest[:12]}"


def _rewrite_imports(text: str, model: str, digest: str) -> str:
    for package in PACKAGES:
        text = re.sub(rf"^(\s*)(from|import)\s+{package}\b", rf"\1\2 {bundled_name(package, model, digest)}",
                      text, flags=re.MULTILINE)
    return text


def stage(model: str, digest: str, folder: Path) -> List[Path]:
    """Copy the FMU script, the renamed packages and the data into `folder`; returns project files."""
    script = folder / f"{model}.py"
    script.write_text(_rewrite_imports((FMU_SOURCES / f"{model}.py").read_text(), model, digest))
    project_files = []
    for package in PACKAGES:
        target = folder / bundled_name(package, model, digest)
        for path in [p for p in imported_sources(model) if FMU_SOURCES / package in p.parents]:
            destination = target / path.relative_to(FMU_SOURCES / package)
            destination.parent.mkdir(parents=True, exist_ok=True)
            destination.write_text(_rewrite_imports(path.read_text(), model, digest))
        project_files.append(target)
    data = folder / BUNDLED_DATA_FOLDER
    data.mkdir()
    for name in DATA_FILES:
        shutil.copy2(DEFAULT_DATA / name, data / name)
    project_files.append(data)
    return project_files


# -- modelDescription.xml -------------------------------------------------------------------------
def _format_number(value: float) -> str:
    return repr(float(value))


def _insert_units(root: ElementTree.Element, used_units: Iterable[str]) -> None:
    """The UnitDefinitions of `used_units` (base units, display units), after CoSimulation."""
    unit_definitions = ElementTree.Element("UnitDefinitions")
    for name in sorted(set(used_units)):
        unit = ElementTree.SubElement(unit_definitions, "Unit", name=name)
        ElementTree.SubElement(unit, "BaseUnit", {k: str(e) for k, e in UNITS[name].items()})
        for display, factor in DISPLAY_UNITS.get(name, {}).items():
            ElementTree.SubElement(unit, "DisplayUnit", name=display, factor=_format_number(factor))
    children = list(root)
    position = next(k for k, child in enumerate(children) if child.tag == "CoSimulation") + 1
    root.insert(position, unit_definitions)


def _identify(root: ElementTree.Element, description: Optional[str] = None) -> None:
    """The project as author, its version and licence (pyproject.toml's) on a model description."""
    root.set("author", AUTHOR)
    root.set("version", PROJECT_VERSION)
    root.set("license", PROJECT_LICENSE)
    root.set("copyright", f"{AUTHOR} contributors, {PROJECT_LICENSE} licence")
    if description is not None:
        root.set("description", description)


def complete_model_description(xml_bytes: bytes, model: str, guid: str) -> bytes:
    """Units, bounds, descriptions and model structure from the variable table; fixed GUID."""
    root = ElementTree.fromstring(xml_bytes)
    variables = {v.name: v for v in FMU_VARIABLES[model]}
    root.set("guid", "{" + guid + "}")
    root.attrib.pop("generationDateAndTime", None)
    root.set("generationTool", f"PythonFMU 0.7.0, completed by hdtc-fmu {PROJECT_VERSION} build_fmu.py")
    _identify(root)
    _insert_units(root, (v.unit for v in variables.values() if v.type == "Real"))

    index_of: Dict[str, int] = {}
    for index, element in enumerate(root.find("ModelVariables"), start=1):
        name = element.get("name")
        spec = variables[name]
        index_of[name] = index
        element.set("description", spec.description)
        typed = element.find(spec.type)
        if spec.type == "Real":
            typed.set("unit", spec.unit)
            if spec.display_unit:
                typed.set("displayUnit", spec.display_unit)
        if spec.type in ("Real", "Integer"):
            number = _format_number if spec.type == "Real" else lambda value: str(int(value))
            if spec.min is not None:
                typed.set("min", number(spec.min))
            if spec.max is not None:
                typed.set("max", number(spec.max))
    missing = set(variables) - set(index_of)
    if missing:
        raise BuildError(f"{model}: variables not registered by the FMU: {sorted(missing)}")

    structure = root.find("ModelStructure")
    for child in list(structure):
        structure.remove(child)
    outputs = ElementTree.SubElement(structure, "Outputs")
    initial = ElementTree.SubElement(structure, "InitialUnknowns")
    for spec in FMU_VARIABLES[model]:
        if spec.causality != "output":
            continue
        dependencies = " ".join(str(index_of[name]) for name in spec.depends_on)
        ElementTree.SubElement(outputs, "Unknown", index=str(index_of[spec.name]), dependencies=dependencies)
        # at initialization outputs depend on inputs and parameters alike: no dependencies listed
        ElementTree.SubElement(initial, "Unknown", index=str(index_of[spec.name]))
    for element in root.iter():  # drop pythonfmu's indentation before pretty-printing again
        if element.text is not None and not element.text.strip():
            element.text = None
        element.tail = None
    return minidom.parseString(ElementTree.tostring(root, encoding="utf-8")).toprettyxml(indent="  ", encoding="UTF-8")


def bytecode_entries(entries: Dict[str, bytes]) -> Dict[str, bytes]:
    """Hash-checked bytecode (PEP 552) of the FMU's Python sources under resources/, for the
    interpreter that builds: unpacked afresh by every tool, the sources would otherwise be compiled
    at each first instantiation (about 0.1 s per FMU). Valid whatever the files' times, checked
    against the source's hash at import, ignored by other Python versions."""
    tag = sys.implementation.cache_tag
    compiled = {}
    for name, source in entries.items():
        if name.startswith("resources/") and name.endswith(".py"):
            folder, _, file_name = name.rpartition("/")
            code = compile(source, name, "exec", dont_inherit=True)
            header = importlib.util.MAGIC_NUMBER + (0b11).to_bytes(4, "little") + importlib.util.source_hash(source)
            compiled[f"{folder}/__pycache__/{file_name[:-3]}.{tag}.pyc"] = header + marshal.dumps(code)
    return compiled


def _normalised_archive(source: Path, destination: Path, model: str, guid: str) -> None:
    with zipfile.ZipFile(source) as archive:
        entries = {info.filename: archive.read(info) for info in archive.infolist() if not info.is_dir()}
    entries["modelDescription.xml"] = complete_model_description(entries["modelDescription.xml"], model, guid)
    entries.update(bytecode_entries(entries))
    temporary = destination.with_suffix(".fmu.tmp")
    with zipfile.ZipFile(temporary, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for name in sorted(entries):
            info = zipfile.ZipInfo(name, date_time=FIXED_TIMESTAMP)
            info.external_attr = (0o755 if name.endswith((".so", ".dll")) else 0o644) << 16
            info.compress_type = zipfile.ZIP_DEFLATED
            archive.writestr(info, entries[name])
    temporary.replace(destination)


# -- validation -------------------------------------------------------------------------------------
def validation_problems(fmu: Path) -> List[str]:
    """Problems reported by fmpy's validator and by fmutool -check (FMI XSD and semantic rules)."""
    from fmpy.validation import validate_fmu

    if not Path(fmu).is_file():
        return [f"{fmu}: no such FMU file"]
    try:
        problems = [f"fmpy validate: {p}" for p in validate_fmu(str(fmu))]
    except Exception as error:  # fmpy and zipfile raise bare or their own exceptions for broken files
        return [f"not a valid FMU: {type(error).__name__}: {error}"]
    fmutool = Path(sys.executable).with_name("fmutool")
    completed = subprocess.run([str(fmutool), "-input", str(fmu), "-check"], capture_output=True, text=True)
    for line in (completed.stdout + completed.stderr).splitlines():
        if line.startswith(("ERROR", "CRITICAL", "WARNING")):
            problems.append(f"fmutool -check: {line.split('|', 1)[-1].strip()}")
    if completed.returncode != 0:
        problems.append(f"fmutool -check exited with status {completed.returncode}")
    return problems


def expected_guid(model: str, digest: str = None) -> str:
    """The GUID `hdtc build` gives `model` built from the current sources (or from `digest`)."""
    return str(uuid.uuid5(GUID_NAMESPACE, f"{model}:{digest or source_digest()}"))


def conformance_problems(fmu: Path, model: str) -> List[str]:
    """How an FMU file differs from what `hdtc build` writes for `model` from these sources: its
    GUID, duplicate value references, the names and causalities of the variable table."""
    try:
        with zipfile.ZipFile(fmu) as archive:
            root = ElementTree.fromstring(archive.read("modelDescription.xml"))
    except (OSError, KeyError, zipfile.BadZipFile, ElementTree.ParseError) as error:
        return [f"not a readable FMU: {error}"]
    problems = []
    guid = (root.get("guid") or "").strip("{}")
    wanted = expected_guid(model)
    if guid != wanted:
        problems.append(f"GUID {guid or '(none)'} is not the one `hdtc build` gives {model} from these sources "
                        f"({wanted}): rebuild with `hdtc build`")
    variables = root.find("ModelVariables")
    found = [(v.get("name"), v.get("causality") or "local", v.get("valueReference"),
              next((child.tag for child in v), "?")) for v in (variables if variables is not None else [])]
    seen = {}
    for name, _, reference, kind in found:
        if (kind, reference) in seen:
            problems.append(f"value reference {reference} ({kind}) is used by both {seen[(kind, reference)]!r} "
                            f"and {name!r}")
        seen[(kind, reference)] = name
    table = {v.name: v.causality for v in FMU_VARIABLES[model]}
    present = {name: causality for name, causality, _, _ in found}
    for name, causality in table.items():
        if name not in present:
            problems.append(f"variable {name!r} ({causality}) is missing")
        elif present[name] != causality:
            problems.append(f"variable {name!r} has causality {present[name]!r}, the variable table {causality!r}")
    problems += [f"variable {name!r} is not in the {model} variable table" for name in present if name not in table]
    return problems


# -- the build --------------------------------------------------------------------------------------
def build_fmu(model: str, destination: Path, digest: str) -> Path:
    from pythonfmu import FmuBuilder

    destination.mkdir(parents=True, exist_ok=True)
    guid = expected_guid(model, digest)
    with tempfile.TemporaryDirectory(prefix=f"hdtc_{model}_") as folder:
        folder = Path(folder)
        staging = folder / "staging"
        staging.mkdir()
        project_files = stage(model, digest, staging)
        sys.dont_write_bytecode, previous = True, sys.dont_write_bytecode
        try:
            built = FmuBuilder.build_FMU(staging / f"{model}.py", dest=folder / "out",
                                         project_files=project_files,
                                         canGetAndSetFMUstate=True, canSerializeFMUstate=True)
        finally:
            sys.dont_write_bytecode = previous
            for name in [m for m in sys.modules if m == model or m.startswith(tuple(
                    bundled_name(p, model, digest) for p in PACKAGES))]:
                del sys.modules[name]  # the staged copies are deleted with the temporary folder
            if str(staging) in sys.path:
                sys.path.remove(str(staging))
        target = destination / f"{model}.fmu"
        _normalised_archive(Path(built), target, model, guid)
    return target


def build_all(destination: Path = BUILD_DIR, models: Iterable[str] = MODELS,
              validate: bool = True, out=print) -> List[Path]:
    digest = source_digest()
    built = []
    problems = []
    for model in models:
        path = build_fmu(model, destination, digest)
        out(f"built {path} ({path.stat().st_size / 1024:.0f} KiB, sources {digest[:12]})")
        if validate:
            found = validation_problems(path)
            problems += [f"{path.name}: {p}" for p in found]
            out(f"validated {path.name}: fmpy validate and fmutool -check, {len(found)} problem(s)")
        built.append(path)
    if problems:
        raise BuildError("\n".join(problems))
    if validate and tuple(models) == MODELS:
        (destination / STAMP_NAME).write_text(build_inputs_digest())
    return built


CONTAINER_STEP = 0.001  # s: the container steps its FMUs at this fixed rate (docs/interop.md)
CONTAINER_INPUTS = (("fuel_supply", "Engine"), ("road_grade", "Vehicle"), ("brake_force", "Vehicle"))
# The power bond, the rate of the turbine torque from the pump's own acceleration, which the
# Vehicle carries over each step (halves the coupling error for 3 % more time), and the engine's
# inertia on the turbine while the lock-up is stuck (without it the sequential coupling passes
# that inertia's torque a step late: the added-mass instability, docs/coupling.md). The speed
# Jacobian is left out: without the turbine-speed ramp, which a container cannot form, it makes
# the coupling worse (docs/interop.md).
CONTAINER_LINKS = (("Vehicle", "turbine_speed", "Engine", "turbine_speed"),
                   ("Engine", "turbine_torque", "Vehicle", "turbine_torque"),
                   ("Engine", "turbine_torque_rate", "Vehicle", "turbine_torque_rate"),
                   ("Engine", "turbine_torque_acceleration_derivative", "Vehicle",
                    "turbine_torque_acceleration_derivative"))
# The pump model (docs/coupling.md, adaptive steps) is left out with the speed Jacobian it extends.
PUMP_MODEL_INPUTS = ("Vehicle.fmu/turbine_torque_rate_decay", "Vehicle.fmu/turbine_torque_rate_turbine_derivative",
                     "Vehicle.fmu/turbine_torque_pump_curvature", "Vehicle.fmu/turbine_torque_cross_curvature",
                     "Vehicle.fmu/turbine_torque_speed_curvature")
SPEED_CUBIC_INPUTS = ("Engine.fmu/turbine_jerk", "Engine.fmu/turbine_jerk_rate")  # 0: the speed as a ramp
UNLINKED_INPUTS = ("Vehicle.fmu/turbine_torque_speed_derivative", "Engine.fmu/turbine_acceleration",
                   "Vehicle.fmu/gear_command",  # 0: the Vehicle holds its gear
                   "Engine.fmu/lockup_command",  # 0: the lock-up stays open
                   ) + PUMP_MODEL_INPUTS + SPEED_CUBIC_INPUTS
# The automatic container adds the shift control, stepped last: its gear command, which changes at
# its sample instants, reaches the Vehicle at the next internal step, which begins there.
AUTOMATIC_INPUTS = CONTAINER_INPUTS + (("fuel_supply", "ShiftControl"),)
AUTOMATIC_LINKS = CONTAINER_LINKS + (("Vehicle", "vehicle_speed", "ShiftControl", "vehicle_speed"),
                                     ("Vehicle", "shift_in_progress", "ShiftControl", "shift_in_progress"),
                                     ("Engine", "speed_ratio", "ShiftControl", "speed_ratio"),
                                     ("Engine", "lockup_engagement", "ShiftControl", "lockup_engagement"),
                                     ("ShiftControl", "gear_command", "Vehicle", "gear_command"),
                                     ("ShiftControl", "lockup_command", "Engine", "lockup_command"))
# the ShiftControl's input derivatives (for a master that samples it within a step) stay 0: it holds its
# inputs over the container's 1 ms steps, whose ends are its sample instants
SHIFT_CONTROL_DERIVATIVES = tuple(f"ShiftControl.fmu/{name}" for names in SHIFT_CONTROL_INPUT_DERIVATIVES.values()
                                  for name in names)
AUTOMATIC_UNLINKED = UNLINKED_INPUTS[:2] + PUMP_MODEL_INPUTS + SPEED_CUBIC_INPUTS + SHIFT_CONTROL_DERIVATIVES
# The ShiftControl's bundled schedule is the paper's two-speed one (i_1 = 1.5, i_2 = 1.0): the
# automatic container starts its Vehicle with those two gears, or its own default run would command
# a gear the one-gear Vehicle lacks. The toolbox's runtime applies these start values inside
# fmi2SetupExperiment: a host changes them after it (docs/interop.md).
AUTOMATIC_START_VALUES = (("Vehicle", "gear_count", "2"), ("Vehicle", "planetary_ratio", "1.5"),
                          ("Vehicle", "gear_ratio_2", "1.0"))
CONTAINERS = {  # name: (embedded models in stepping order, inputs, links, inputs left unlinked on purpose,
    #                  start values of embedded FMUs)
    "Powertrain": (("Vehicle", "Engine"), CONTAINER_INPUTS, CONTAINER_LINKS, UNLINKED_INPUTS, ()),
    "AutomaticPowertrain": (("Vehicle", "Engine", "ShiftControl"), AUTOMATIC_INPUTS, AUTOMATIC_LINKS,
                            AUTOMATIC_UNLINKED, AUTOMATIC_START_VALUES),
}
# Outputs a container neither links nor exposes: the Engine's interface terms for a master's pump
# model, second-order expansion and sampling within steps (docs/coupling.md); the Engine computes
# them only when read, so a container that does not read them steps about a quarter faster.
MASTER_ONLY_OUTPUTS = ("turbine_torque_rate_decay", "turbine_torque_rate_turbine_derivative",
                       "turbine_torque_pump_curvature", "turbine_torque_cross_curvature",
                       "turbine_torque_speed_curvature", "speed_ratio_rate")
CONTAINER_STOP_TIME = 120.0  # s: the default experiment, past 0-100 km/h and the two-speed upshift


class _ExpectedContainerMessages(logging.Filter):
    """The toolbox's build messages this design expects: the inputs left at their start value on
    purpose and the loop of the power bond (the Vehicle's initial state does not depend on the
    Engine's torque, and the first step uses the Engine's initial torque)."""

    def __init__(self, unlinked):
        super().__init__()
        self.unlinked = unlinked

    def filter(self, record):
        message = record.getMessage()
        if message.startswith("Loop of links through the embedded FMU"):
            return False
        return not any(f"Input 'Port {name}' is not connected" in message for name in self.unlinked)


def build_container(destination: Path = BUILD_DIR, step: float = CONTAINER_STEP, name: str = "Powertrain") -> Path:
    """build/fmus/<name>.fmu, made with fmucontainer (FMU Manipulation Toolbox), sequential order
    at a fixed internal step: Powertrain.fmu (Vehicle, then Engine) or AutomaticPowertrain.fmu
    (Vehicle, Engine, then ShiftControl). Inputs fuel_supply, road_grade and brake_force; every
    output of the FMUs; their parameters as "<fmu>.<name>" (engine., vehicle., shiftcontrol.),
    with the FMUs' own defaults (AutomaticPowertrain: the Vehicle with the schedule's two gears)."""
    from fmu_manipulation_toolbox.container import FMUContainer

    models, inputs, links, unlinked, start_values = CONTAINERS[name]
    toolbox = logging.getLogger("fmu_manipulation_toolbox")
    expected = _ExpectedContainerMessages(unlinked)
    toolbox.addFilter(expected)
    try:
        container = FMUContainer(name, destination, fmi_version=2)
        for model in models:  # the order is the stepping order in sequential mode
            container.get_fmu(f"{model}.fmu")
        for port, model in inputs:
            container.add_input(port, f"{model}.fmu", port)
        exposed = set()
        for source_role, source, target_role, target in links:
            container.add_link(f"{source_role}.fmu", source, f"{target_role}.fmu", target)
            if (source_role, source) not in exposed:  # a linked output stays an output of the container
                container.add_output(f"{source_role}.fmu", source, source)
                exposed.add((source_role, source))
        for output in MASTER_ONLY_OUTPUTS:
            container.drop_port("Engine.fmu", output)
        container.add_implicit_rule(auto_input=False, auto_output=True, auto_link=False, auto_parameter=True)
        for model, parameter, value in start_values:
            container.add_start_value(f"{model}.fmu", parameter, value)
        container.stop_time = CONTAINER_STOP_TIME
        container.make_fmu(f"{name}.fmu", step_size=step, sequential=True)
    finally:
        toolbox.removeFilter(expected)
    _complete_container(destination / f"{name}.fmu", models)
    return destination / f"{name}.fmu"


def _container_variable(name: str, causality: str, models: Sequence[str]):
    """The variable table entry behind a container's variable: `engine.mass`-style names are an
    embedded FMU's parameter or local, plain names an output (or a driven input) of the first
    embedded FMU that has one of that name and causality; None for the container's `time`."""
    prefix, _, rest = name.partition(".")
    for model in models:
        table = {v.name: v for v in FMU_VARIABLES[model]}
        if rest and prefix == model.lower() and rest in table:
            return table[rest]
        if not rest and name in table and table[name].causality == causality:
            return table[name]
    return None


def _complete_container(fmu: Path, models: Sequence[str]) -> None:
    """The container's model description as the FMUs' own: the project as author with its licence
    (the toolbox writes "Proprietary"), a description that says what it holds, and every Real
    variable's unit with the unit definitions (the toolbox copies descriptions but no units)."""
    with zipfile.ZipFile(fmu) as archive:
        entries = {info.filename: archive.read(info) for info in archive.infolist() if not info.is_dir()}
    root = ElementTree.fromstring(entries["modelDescription.xml"])
    _identify(root, f"The {', '.join(models[:-1])} and {models[-1]} FMUs of hdtc-fmu in one container "
                    "(FMU Manipulation Toolbox), stepped in that order at a fixed internal step")
    used = []
    for element in root.find("ModelVariables"):
        real = element.find("Real")
        if element.get("causality") == "independent":
            if real is not None:
                real.set("unit", "s")
                used.append("s")
            continue
        spec = _container_variable(element.get("name"), element.get("causality"), models)
        if real is not None and spec is not None:
            real.set("unit", spec.unit)
            if spec.display_unit:
                real.set("displayUnit", spec.display_unit)
            used.append(spec.unit)
    _insert_units(root, used)
    entries["modelDescription.xml"] = ElementTree.tostring(root, encoding="UTF-8", xml_declaration=True)
    temporary = fmu.with_suffix(".fmu.tmp")
    with zipfile.ZipFile(temporary, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for name, data in entries.items():
            archive.writestr(name, data)
    temporary.replace(fmu)
