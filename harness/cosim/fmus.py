"""Driving one FMU instance through fmpy's FMI 2.0 bindings, with the master's fast paths.

`FmuInstance` wraps `fmpy.fmi2.FMU2Slave`: it keeps the FMU's log messages (so an error names
what the FMU said), checks every status, and offers `Port`s, value-reference groups of one type with
preallocated ctypes buffers, so a get or set in the master loop costs one C call.

Log messages reach the instance that logged them: every instance registers the same logger,
with its own id as the FMI `componentEnvironment`, which the FMU hands back with every message.
fmpy's logging proxy (which formats printf arguments) is not used: it keeps a single logger per
process, and pythonfmu passes its messages as format strings without arguments, so a "%s" in a
message (a path, say) would crash it. A message is shown as printf would with no arguments
("%%" as "%").
"""
import atexit
import ctypes
import itertools
import shutil
import tempfile
from collections import deque
from pathlib import Path
from typing import Dict, Iterable, List, Sequence, Tuple

from fmpy import extract, platform, read_model_description
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2Boolean,
    fmi2FMUstate,
    fmi2Integer,
    fmi2Real,
    fmi2True,
    fmi2ValueReference,
)
from fmpy.fmi1 import FMICallException, calloc, free

from hdtc_physics.tomlfile import file_version

from ..core.errors import FmuFileError, OutputError, SimulationError

DISCARD_STATUS = 2
FATAL_STATUS = 4
WARNING_STATUS = 1
# One extraction per version of an FMU file (`file_version`: a rebuilt file is unpacked afresh) and
# process. The binaries stay loaded for the life of the process:
# unloading pythonfmu's library finalises its Python bridge, after which it cannot be loaded again.
_EXTRACTED: Dict[tuple, str] = {}
_DESCRIPTIONS: Dict[tuple, object] = {}  # the parsed model description per FMU file and process (read-only)
# fmpy's FMU2Slave of each file whose instance was freed, for the next instance: binding the library's
# functions costs ~8 ms (fmpy inspects each wrapper's signature), the library stays loaded anyway
_FREE_SLAVES: Dict[tuple, List[FMU2Slave]] = {}
_INSTANCES: Dict[int, "FmuInstance"] = {}  # componentEnvironment id → the instance, for the logger
_IDS = itertools.count(1)


def _needed_here(name: str) -> bool:
    """What an instance on this machine reads from an FMU: all but the other platforms' binaries."""
    return not name.startswith("binaries/") or name.startswith(f"binaries/{platform}/")


def extracted_folder(path: Path) -> str:
    """The folder where `path` is unpacked (without the other platforms' binaries), shared by all
    its instances in this process."""
    key = file_version(path)
    if key not in _EXTRACTED:
        temporary = tempfile.gettempdir()
        try:
            folder = tempfile.mkdtemp(prefix=f"hdtc-{Path(path).stem}-")
        except OSError as error:
            raise _unpack_error(path, temporary, error) from None
        try:
            extract(str(path), unzipdir=folder, include=_needed_here)
        except BaseException as error:  # a full temporary folder, a broken archive, a signal: nothing half-unpacked stays
            shutil.rmtree(folder, ignore_errors=True)
            if isinstance(error, OSError):  # the archive was read once already: writing its files failed
                raise _unpack_error(path, temporary, error) from None
            raise
        _EXTRACTED[key] = folder
        if len(_EXTRACTED) == 1:
            atexit.register(remove_extracted)
    return _EXTRACTED[key]


def remove_extracted():
    """Delete the unpacked FMU folders (at exit, and on SIGINT/SIGTERM through the unwinding)."""
    for folder in _EXTRACTED.values():
        shutil.rmtree(folder, ignore_errors=True)


@fmi2CallbackLoggerTYPE
def _dispatch_log(environment, _instance_name, status, _category, message):
    instance = _INSTANCES.get(environment or 0)
    if instance is not None:
        instance.note(status, message.decode("utf-8", "replace").replace("%%", "%") if message else "")


class Port:
    """A fixed group of variables of one type with preallocated value buffers."""

    _BUFFERS = {"Real": fmi2Real, "Integer": fmi2Integer, "Boolean": fmi2Boolean}

    def __init__(self, instance: "FmuInstance", names: Sequence[str], kind: str = "Real"):
        self.names = tuple(names)
        self.instance = instance
        self.kind = kind
        count = len(self.names)
        self.references = (fmi2ValueReference * count)(*(instance.value_reference(n) for n in self.names))
        self.values = (self._BUFFERS[kind] * count)()
        self.count = count
        self._get_name, self._set_name = f"fmi2Get{kind}", f"fmi2Set{kind}"
        self._get = instance.slave._functions[self._get_name]
        self._set = instance.slave._functions[self._set_name]

    def read(self):
        """The current values (the buffer itself: copy what you keep)."""
        status = self._get(self.instance.component, self.references, self.count, self.values)
        if status > WARNING_STATUS:
            self.instance.fail(self._get_name, status)
        return self.values

    def write(self, values: Iterable[float]):
        buffer = self.values
        for k, value in enumerate(values):
            buffer[k] = value
        status = self._set(self.instance.component, self.references, self.count, buffer)
        if status > WARNING_STATUS:
            self.instance.fail(self._set_name, status)


class PortGroup:
    """Variables of several instances read or written as one list, in the given order: one port
    per instance and type (each port is one FMI call)."""

    def __init__(self, fmus: Dict[str, "FmuInstance"], variables: Sequence[Tuple[str, str]]):
        groups: Dict[Tuple[str, str], Tuple[List[str], List[int]]] = {}
        for position, (role, name) in enumerate(variables):
            names, positions = groups.setdefault((role, fmus[role].variables[name].type), ([], []))
            names.append(name)
            positions.append(position)
        self.ports = [(fmus[role].port(names, kind), positions) for (role, kind), (names, positions) in groups.items()]
        self.count = len(variables)

    def read(self) -> list:
        values = [None] * self.count
        for port, positions in self.ports:
            for position, value in zip(positions, port.read()):
                values[position] = value
        return values

    def write(self, values: Sequence) -> None:
        for port, positions in self.ports:
            port.write([values[position] for position in positions])


_FINALIZED: set = set()  # the FMU libraries whose pythonfmu bridge is reset at exit


def finalize_at_exit(library) -> None:
    """pythonfmu 0.7.0's library destructor resets a static that C++ has already destroyed when a
    process exits (a double free: the heap is corrupted and the process may abort as it exits,
    "corrupted double-linked list"). Calling the library's own exported `finalizePythonInterpreter`
    at Python's exit, first, empties that static cleanly, so the late call finds nothing to free."""
    finalize = getattr(library, "finalizePythonInterpreter", None)
    if finalize is not None and library._name not in _FINALIZED:
        _FINALIZED.add(library._name)
        atexit.register(finalize)


def _unpack_error(path: Path, temporary: str, error: OSError) -> OutputError:
    """The temporary folder cannot take an FMU's unpacked files (full, read-only, not writable):
    the machine's fault (exit 2), not the FMU's."""
    return OutputError(f"{path}: cannot unpack the FMU into the temporary folder {temporary} "
                       f"({error.strerror or error}); free some space there or set TMPDIR to another folder")


def _not_usable(path: Path, error: Exception) -> FmuFileError:
    reason = str(error).splitlines()[0] if str(error) else type(error).__name__
    return FmuFileError(f"{path}: not a usable FMU ({type(error).__name__}: {reason})")


def read_fmu_description(path: Path):
    """The model description of a co-simulation FMU file; FmuFileError if it is not one."""
    path = Path(path)
    if not path.is_file():
        raise FmuFileError(f"{path}: no such FMU file")
    try:
        description = read_model_description(str(path), validate=False)
    except Exception as error:  # fmpy raises bare Exceptions, zipfile and lxml their own
        raise _not_usable(path, error) from None
    if description.coSimulation is None:
        raise FmuFileError(f"{path}: not a co-simulation FMU")
    return description


def _load(path: Path, instance_name: str):
    """(model description, unzip folder, FMU2Slave) of an FMU file; FmuFileError if it is not one.
    The description is parsed once per file and process (the XML of ours takes ~15 ms to read)."""
    key = file_version(path) if path.is_file() else None  # not a file: read_fmu_description says so
    description = _DESCRIPTIONS.get(key)
    if description is None:
        description = _DESCRIPTIONS[key] = read_fmu_description(path)
    try:
        folder = extracted_folder(path)
        free = _FREE_SLAVES.get(key)
        if free:
            slave = free.pop()
            slave.instanceName = instance_name
        else:
            slave = FMU2Slave(guid=description.guid, unzipDirectory=folder,
                              modelIdentifier=description.coSimulation.modelIdentifier, instanceName=instance_name)
            finalize_at_exit(slave.dll)
    except OutputError:
        raise
    except Exception as error:  # fmpy raises bare Exceptions, zipfile and lxml their own
        raise _not_usable(path, error) from None
    return key, description, folder, slave


class FmuInstance:
    """One instance of an FMU file, set up for co-simulation."""

    def __init__(self, path: Path, instance_name: str, keep_messages: int = 200):
        self.path = Path(path)
        self.name = instance_name
        self._file, self.description, self.folder, self.slave = _load(self.path, instance_name)
        self.variables = {v.name: v for v in self.description.modelVariables}
        self.messages: deque = deque(maxlen=keep_messages)
        self.warnings: List[str] = []
        self.time = 0.0
        self.id = next(_IDS)
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = _dispatch_log
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self._callbacks.componentEnvironment = self.id
        self.component = None
        self.fatal = False
        self._do_step = self.slave._functions["fmi2DoStep"]

    def note(self, status: int, text: str):
        """A message the FMU logged."""
        self.messages.append(text)
        if status == WARNING_STATUS:
            self.warnings.append(text)

    # -- variables -------------------------------------------------------------------------------
    def value_reference(self, name: str) -> int:
        if name not in self.variables:
            raise KeyError(f"{self.path.name} has no variable {name!r}")
        return self.variables[name].valueReference

    def port(self, names: Sequence[str], kind: str = "Real") -> Port:
        return Port(self, names, kind)

    def set_values(self, values: Dict[str, object]):
        """Set parameters or inputs by name, each by its variable's type."""
        for name, value in values.items():
            variable = self.variables[name]
            setter, convert = self._SETTERS[variable.type]
            try:
                getattr(self.slave, setter)([variable.valueReference], [convert(value)])
            except FMICallException as error:
                self.fail(f"fmi2{setter[3:]}", error.status, detail=f"{name} = {value!r}")

    _SETTERS = {"Real": ("setReal", float), "Integer": ("setInteger", int), "Boolean": ("setBoolean", bool),
                "String": ("setString", str)}

    def get_value(self, name: str):
        """The value of one variable by name, of its own type."""
        variable = self.variables[name]
        getter = {"Real": "getReal", "Integer": "getInteger", "Boolean": "getBoolean", "String": "getString"}
        try:
            return getattr(self.slave, getter[variable.type])([variable.valueReference])[0]
        except FMICallException as error:
            self.fail(f"fmi2{getter[variable.type][3:]}", error.status, detail=name)

    def get_real(self, name: str) -> float:
        return self.port([name]).read()[0]

    # -- life cycle ------------------------------------------------------------------------------
    def fail(self, call: str, status: int, detail: str = ""):
        if status >= FATAL_STATUS:
            self.fatal = True
        messages = list(self.messages)
        if detail:
            messages.append(detail)
        raise SimulationError(self.name, self.time, call, status, messages)

    def _checked(self, call: str, function, *args):
        try:
            function(*args)
        except FMICallException as error:
            self.fail(call, error.status)

    def instantiate(self, parameters: Dict[str, object], start_time: float = 0.0):
        """Instantiate, set `parameters` and enter initialization mode."""
        _INSTANCES[self.id] = self
        # logging on: without it pythonfmu does not pass the FMU's messages (errors included) to the logger
        try:
            self.slave.instantiate(False, self._callbacks, True)
        except Exception:  # fmpy raises a bare Exception when fmi2Instantiate returns NULL
            said = "; ".join(list(self.messages)[-2:]) or "no message"
            raise FmuFileError(f"{self.path}: the FMU could not be instantiated (it said: {said})") from None
        self.component = self.slave.component
        self.set_values(parameters)
        self._checked("fmi2SetupExperiment", self.slave.setupExperiment, None, start_time)
        self._checked("fmi2EnterInitializationMode", self.slave.enterInitializationMode)
        self.time = start_time

    def exit_initialization(self):
        self._checked("fmi2ExitInitializationMode", self.slave.exitInitializationMode)

    def do_step(self, time: float, step: float):
        status = self._do_step(self.component, time, step, fmi2True)
        if status > WARNING_STATUS:
            self.time = time
            self.fail("fmi2DoStep", status)

    def get_state(self):
        state = fmi2FMUstate()
        status = self.slave._functions["fmi2GetFMUstate"](self.component, ctypes.byref(state))
        if status > WARNING_STATUS:
            self.fail("fmi2GetFMUstate", status)
        return state

    def set_state(self, state):
        status = self.slave._functions["fmi2SetFMUstate"](self.component, state)
        if status > WARNING_STATUS:
            self.fail("fmi2SetFMUstate", status)

    def free_state(self, state):
        self.slave._functions["fmi2FreeFMUstate"](self.component, ctypes.byref(state))

    def close(self):
        """Terminate and free the instance, once (the library stays loaded, see `extracted_folder`).

        An instance that returned fmi2Fatal is left alone: pythonfmu 0.7.0 has already released
        its Python objects when it reported the exception, and freeing the instance would
        release them a second time and corrupt the interpreter."""
        if self.fatal:
            self.component = None
        if self.component is not None:
            try:
                self.slave.terminate()
            except FMICallException:  # an instance that failed cannot always terminate
                pass
            self.slave.fmi2FreeInstance(self.component)
            self.component = None
            _FREE_SLAVES.setdefault(self._file, []).append(self.slave)
        _INSTANCES.pop(self.id, None)
