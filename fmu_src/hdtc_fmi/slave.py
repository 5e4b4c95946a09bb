"""FMI 2.0 co-simulation glue shared by the Engine and Vehicle FMUs (no physics here).

Call order, as FMI 2.0 defines it: instantiate → set parameters and inputs → setup experiment →
enter/exit initialization mode → repeatedly (set inputs → do_step → get outputs) → terminate.
Outputs are computed from the state and the current inputs when first read after a change, so
an output with direct feedthrough (turbine torque on turbine speed) follows a new input at once;
groups that only a co-simulation master reads (the Engine's interface terms) when first read
themselves (`Outputs`).

Errors, with what pythonfmu 0.7.0 makes of them (it can return only OK, Discard or Fatal, and an
exception is always fmi2Fatal and leaves the instance unusable, see docs/fmus.md):

* a bad parameter or data file raises in exit_initialization_mode after logging the reason with
  status Error (variable, value, allowed range): fmi2Fatal;
* a call the FMU cannot honour (an unknown value reference, a set of an output, of a fixed
  parameter after initialization or of a non-finite or out-of-range input, a call after
  fmi2Terminate other than a get, an FMU state or fmi2Reset, a state of another model) never
  raises: it is logged with status Error and ignored (a get returns NaN, "" or 0), and the next
  `do_step` returns False (fmi2Discard) naming it, so the instance stays usable and a master that
  checks the step learns of it;
* a step that cannot be taken (a communication point that does not continue the last step, one
  that would take more than `MAX_SUBSTEPS` internal steps, arithmetic that fails or ends in a
  non-finite state) is logged and `do_step` returns False: fmi2Discard, the state as it was
  before the step. The instance stays usable: step again (shorter), or restore a saved state.

Log messages are FMI format strings: a "%" in a message is written "%%".
"""
import ctypes
import json
import math
import sys
from pathlib import Path
from typing import Dict, Optional, Tuple

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real, String
from pythonfmu.enums import Fmi2Status

from hdtc_physics.data import DataError, load_powertrain
from hdtc_physics.numerics import MAX_SUBSTEPS, substep_count
from hdtc_physics.parameters import ParameterError

from .variables import AUTHOR, BUNDLED_DATA_FOLDER, FmuVariable, start_values

FMI_TYPES = {"Real": Real, "Integer": Integer, "Boolean": Boolean, "String": String}
DEFAULT_DATA = Path(BUNDLED_DATA_FOLDER) / "powertrain.toml"  # inside the FMU's resources folder
AFTER_TERMINATE = "after fmi2Terminate only gets, FMU states, fmi2Reset and fmi2FreeInstance are allowed (FMI 2.0)"


class StepRejected(ValueError):
    """Raised inside a step to end it with fmi2Discard; the message is logged."""


class Outputs(dict):
    """Output values by name, with groups computed on their first read (`later`: name → a function
    returning that name's group): the interface terms only a co-simulation master reads cost most
    of an output evaluation, and a host that reads none of them (a container, `fmpy simulate`)
    does not pay for them."""

    def __init__(self, values: dict, later: dict):
        super().__init__(values)
        self._later = later

    def __missing__(self, name: str):
        self.update(self._later[name]())  # KeyError for a name of no group
        return self[name]


def _numbers(name: str, value) -> list:
    """(name, value) of a state attribute, a NamedTuple's by field."""
    if isinstance(value, tuple):
        return [(f"{name}.{field}", number) for field, number in zip(value._fields, value)]
    return [(name, value)]


def _all_finite(value) -> bool:
    if isinstance(value, tuple):
        return all(not isinstance(number, float) or math.isfinite(number) for number in value)
    return not isinstance(value, float) or math.isfinite(value)


def non_finite(state: dict, before: dict) -> Optional[str]:
    """The first number of a `state` (name → value) that is NaN, or infinite where it was finite `before`
    (a sentinel such as the shift control's "no shift yet", -inf, stays), as "name = value"; None if none.
    (Every step asks: an all-finite state, the rule, is answered without naming its fields.)"""
    if all(_all_finite(value) for value in state.values()):
        return None
    for name, value in state.items():
        for (label, number), (_, earlier) in zip(_numbers(name, value), _numbers(name, before[name])):
            if isinstance(number, float) and (math.isnan(number) or math.isinf(number) and earlier != number):
                return f"{label} = {number!r}"
    return None


def _hold_module_namespace(module_name: str) -> None:
    """Add one reference to a module's namespace dict.

    pythonfmu 0.7.0's binary releases the FMU script module's namespace (a borrowed reference
    from PyModule_GetDict) once each time it instantiates the FMU; without a compensating
    reference the second instance in a process finds the module emptied and fails or crashes
    (PythonFMU issue #228). One reference at import and one per instance keep the balance.
    """
    module = sys.modules.get(module_name)
    if module is not None:
        ctypes.pythonapi.Py_IncRef(ctypes.py_object(module.__dict__))


class HdtcSlave(Fmi2Slave):
    """Base of both FMUs: registers `VARIABLES`, holds parameters, inputs and state.

    Subclasses provide `build_model()`, `initial_state()`, `advance(step)`, `substeps(step)`,
    `compute_outputs()` and `STATE_NAMES` (the attributes that make up their state, with the
    NamedTuple types of structured ones in `STATE_TYPES`).
    """

    VARIABLES: tuple = ()
    STATE_NAMES: tuple = ()
    STATE_TYPES: dict = {}  # state attribute → its NamedTuple type, to restore a serialized state
    author = AUTHOR

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        _hold_module_namespace(cls.__module__)

    def __init__(self, **kwargs):
        _hold_module_namespace(type(self).__module__)
        super().__init__(**kwargs)
        self.resources_folder = Path(self.resources) if self.resources else Path(__file__).parents[1]
        defaults = self._default_values()
        self._input_names = tuple(v.name for v in self.VARIABLES if v.causality == "input")
        self._parameter_names = tuple(v.name for v in self.VARIABLES if v.causality == "parameter")
        self._variables = {v.name: v for v in self.VARIABLES}
        for variable in self.VARIABLES:
            if variable.causality != "output":
                setattr(self, variable.name, defaults[variable.name])
        for name in self.STATE_NAMES:  # from the inputs at initialization (a state saved before holds None)
            setattr(self, name, None)
        self.model = None
        self.time = 0.0
        self.initialized = False
        self.terminated = False
        self._outputs: Optional[Dict[str, float]] = None
        self._refused: Optional[str] = None  # a call refused since the last step (see `refuse`)
        for variable in self.VARIABLES:
            self.register_variable(self._fmi_variable(variable))
        # value reference → (kind, name) of the Real variables, for the fast get_real; outputs that
        # depend on no input (ModelStructure) are "state" outputs, which inputs do not invalidate
        state_outputs = {v.name for v in self.VARIABLES if v.causality == "output" and not v.depends_on}
        self._reals = {
            vr: ("state" if v.name in state_outputs else "output" if v.causality == Fmi2Causality.output
                 else "value", v.name)
            for vr, v in self.vars.items() if isinstance(v, Real)
        }
        self._state_outputs: Optional[Dict[str, float]] = None
        # value reference → name of the Real inputs, for the fast set_real
        self._real_inputs = {vr: name for vr, (kind, name) in self._reals.items() if name in self._input_names}

    # -- registration ---------------------------------------------------------------------------
    def _fmi_variable(self, variable: FmuVariable):
        kind = FMI_TYPES[variable.type]
        name = variable.name
        changing = Fmi2Variability.continuous if variable.type == "Real" else Fmi2Variability.discrete
        if variable.causality == "output":
            return kind(name, causality=Fmi2Causality.output, variability=changing,
                        description=variable.description, getter=lambda: self._output_values()[name])
        causality = Fmi2Causality.parameter if variable.causality == "parameter" else Fmi2Causality.input
        variability = Fmi2Variability.fixed if variable.causality == "parameter" else changing
        return kind(name, causality=causality, variability=variability, description=variable.description,
                    getter=lambda: getattr(self, name), setter=lambda value: self._set(name, value))

    def _default_values(self) -> dict:
        """Start values: the variable table's, else the bundled default data set's."""
        data_file = self.resources_folder / DEFAULT_DATA
        if all(v.start is not None for v in self.VARIABLES if v.causality != "output"):
            return start_values(self.VARIABLES, None, data_file.parent)
        return start_values(self.VARIABLES, load_powertrain(data_file).parameters, data_file.parent)

    def _set(self, name: str, value):
        is_parameter = name in self._parameter_names
        if is_parameter and self.initialized:  # refused before it changes anything
            self.refuse(f"{name}: a fixed parameter cannot change after initialization (set {value!r} ignored)")
            return
        if is_parameter:
            setattr(self, name, value)
        elif not self._set_input(name, value):
            return
        self._inputs_changed()
        if is_parameter:
            self.model = None

    # -- calls the FMU cannot honour ---------------------------------------------------------------
    def log(self, msg: str, status: Fmi2Status = Fmi2Status.ok, category=None, debug=None):
        """Queue a message for the host's logger; "%" escaped, as the message is a format string."""
        super().log(msg.replace("%", "%%"), status, category)

    def refuse(self, message: str) -> None:
        """A call that cannot be honoured: logged with status Error now, reported by the next
        do_step as fmi2Discard (raising would make pythonfmu return fmi2Fatal and drop the instance)."""
        self.log(f"{self.instance_name}: {message}", Fmi2Status.error)
        if self._refused is None:
            self._refused = message

    def _variable(self, vr: int, kind, action: str):
        variable = self.vars.get(vr)
        if variable is None:
            self.refuse(f"{action}: no variable has value reference {vr}")
        elif not isinstance(variable, kind):
            self.refuse(f"{action}: {variable.name} (value reference {vr}) is not of type {kind.__name__}")
        elif action == "set" and variable.causality == Fmi2Causality.output:
            self.refuse(f"set: {variable.name} is an output; outputs cannot be set")
        else:
            return variable
        return None

    def _get_values(self, kind, vrs, empty):
        values = []
        for vr in vrs:
            variable = self._variable(vr, kind, "get")
            values.append(empty if variable is None else type(empty)(variable.getter()))
        return values

    def _set_values(self, kind, vrs, values):
        if self._refused_after_terminate("set"):
            return
        for vr, value in zip(vrs, values):
            variable = self._variable(vr, kind, "set")
            if variable is not None:
                variable.setter(value)

    def get_integer(self, vrs):
        return self._get_values(Integer, vrs, 0)

    def get_boolean(self, vrs):
        return self._get_values(Boolean, vrs, False)

    def get_string(self, vrs):
        return self._get_values(String, vrs, "")

    def set_real(self, vrs, values):
        """Like pythonfmu's, but a request of Real inputs only (a master's every step) sets them
        with one invalidation of the outputs instead of one per value; the same checks."""
        inputs = self._real_inputs
        if self.terminated or any(vr not in inputs for vr in vrs):
            self._set_values(Real, vrs, values)
            return
        for vr, value in zip(vrs, values):
            self._set_input(inputs[vr], value)
        self._inputs_changed()

    def _set_input(self, name: str, value) -> bool:
        """An input set once checked; where the check fails it is refused and stays (False)."""
        try:
            self.check_input(name, value)
        except StepRejected as reason:
            self.refuse(f"set: {reason} (ignored: {name} stays {getattr(self, name)!r})")
            return False
        setattr(self, name, value)
        return True

    def _inputs_changed(self):
        """The outputs follow the inputs; before the first step the initial state does too."""
        self._outputs = None
        if not self.initialized:
            self._state_outputs = None

    def set_integer(self, vrs, values):
        self._set_values(Integer, vrs, values)

    def set_boolean(self, vrs, values):
        self._set_values(Boolean, vrs, values)

    def set_string(self, vrs, values):
        self._set_values(String, vrs, values)

    # -- FMI life cycle -------------------------------------------------------------------------
    def _refused_after_terminate(self, call: str) -> bool:
        if self.terminated:
            self.refuse(f"{call}: {AFTER_TERMINATE}")
        return self.terminated

    def setup_experiment(self, start_time, stop_time, tolerance):
        self._refused_after_terminate("fmi2SetupExperiment")

    def enter_initialization_mode(self):
        self._refused_after_terminate("fmi2EnterInitializationMode")

    def exit_initialization_mode(self):
        if not self._refused_after_terminate("fmi2ExitInitializationMode"):
            self._ensure_ready()
            self.initialized = True

    def terminate(self):
        self.terminated = True

    def start_fuel_supply(self) -> float:
        """The fuel supply before t = 0: `initial_fuel_supply`, or where it is -1 the input now."""
        return self.fuel_supply if self.initial_fuel_supply < 0.0 else self.initial_fuel_supply

    def _ensure_ready(self):
        """Build the model from the parameters if needed; before the first step, (re)compute the
        initial state from the current inputs (a stall start depends on fuel and turbine speed)."""
        try:
            if self.model is None:
                self.model = self._built_model({name: getattr(self, name) for name in self._parameter_names})
            if not self.initialized:
                for name, value in zip(self.STATE_NAMES, self.initial_state()):
                    setattr(self, name, value)
        except (ParameterError, DataError, ValueError) as error:
            self.model = None
            self.log(f"{self.instance_name}: {error}", Fmi2Status.error)
            raise

    def _built_model(self, parameters: dict):
        """The model of these parameter values, each checked (ParameterError, DataError)."""
        return self.build_model({name: self._checked_parameter(name, parameters[name])
                                 for name in self._parameter_names})

    def _checked_parameter(self, name: str, value):
        spec = self._variables[name].spec
        value = spec.check(value, name)
        if spec.unit == "path":
            value = self.resolve_path(value)
        return value

    def resolve_path(self, value: str) -> str:
        """A data file path: absolute, file:// URI, or relative to the FMU's resources folder."""
        if value.startswith("file://"):
            value = value[len("file://"):]
        path = Path(value)
        return str(path if path.is_absolute() else self.resources_folder / path)

    def do_step(self, current_time: float, step_size: float) -> bool:
        """One communication step; on failure (logged, False: fmi2Discard) the state stays as it was."""
        try:
            if self.terminated:
                raise StepRejected(f"fmi2DoStep: {AFTER_TERMINATE}")
            if self._refused is not None:
                refused, self._refused = self._refused, None
                raise StepRejected(f"an earlier call was refused: {refused}")
            if not self.initialized:
                raise StepRejected("do_step before initialization")
            if abs(current_time - self.time) > 1e-9 * max(1.0, abs(self.time)):
                raise StepRejected(
                    f"communication point {current_time:.16g} s does not continue the last step, "
                    f"which ended at {self.time:.16g} s (restore a saved state to go back)"
                )
            if not (step_size > 0.0 and math.isfinite(step_size)):
                raise StepRejected(f"communication step {step_size!r} s: must be > 0")
            work = self.substeps(step_size)
            if work is not None and work[0] > MAX_SUBSTEPS:
                raise StepRejected(f"communication step {step_size:g} s would take {work[0]} {work[1]}, more than "
                                   f"the {MAX_SUBSTEPS} one step may take: take shorter steps")
            ended = dict(zip(self.STATE_NAMES, self.advance(step_size)))
            broken = non_finite(ended, {name: getattr(self, name) for name in self.STATE_NAMES})
            if broken:
                raise ArithmeticError(f"the step would end with {broken}, so it is not taken (an input beyond "
                                      "what the model can integrate?)")
        except (StepRejected, ArithmeticError, ValueError) as reason:  # StepRejected is a ValueError
            self.log(f"{self.instance_name} at t = {current_time:.16g} s: {reason}", Fmi2Status.error)
            return False
        for name, value in ended.items():
            setattr(self, name, value)
        self.time = current_time + step_size
        self._outputs = self._state_outputs = None
        return True

    def rk4_substeps(self, step: float, event_phase: Optional[str]) -> Optional[Tuple[int, str]]:
        """`substeps` of the Engine and Vehicle: RK4 sub-steps of max_substep with tolerance = 0 or in
        an `event_phase` (named, None if the step has none); None where error control bounds them."""
        if self.tolerance > 0.0 and event_phase is None:
            return None
        reason = event_phase or "tolerance = 0; tolerance > 0 takes error-controlled ones of any length"
        return (substep_count(step, self.max_substep),
                f"RK4 sub-steps of max_substep = {self.max_substep:g} s ({reason})")

    def check_input(self, name: str, value: float):
        variable = self._variables[name]
        low, high = variable.min, variable.max
        if not math.isfinite(value) or (low is not None and value < low) or (high is not None and value > high):
            bounds = "".join([f", >= {low:g}" if low is not None else "", f", <= {high:g}" if high is not None else ""])
            unit = f" {variable.unit}" if variable.unit not in ("", "1") else ""
            raise StepRejected(f"input {name} = {value!r}: must be finite{bounds}{unit}")

    def get_real(self, vrs):
        """Like pythonfmu's, but the outputs are computed once for the whole request, and outputs of
        the state alone without the rest when only those are asked for."""
        reals = self._reals
        if any(vr not in reals for vr in vrs):
            return self._get_values(Real, vrs, math.nan)
        kinds = [reals[vr] for vr in vrs]
        if all(kind == "state" for kind, _ in kinds):
            if self._state_outputs is None:
                self._state_outputs = (self._outputs if self._outputs is not None
                                       else self._ensured(self.compute_state_outputs))
            return [self._state_outputs[name] for _, name in kinds]
        outputs = None
        values = []
        for kind, name in kinds:
            if kind == "value":
                values.append(float(getattr(self, name)))
            else:
                if outputs is None:
                    outputs = self._output_values()
                values.append(outputs[name])
        return values

    def _ensured(self, compute):
        self._ensure_ready()
        return compute()

    def _output_values(self) -> Dict[str, float]:
        if self._outputs is None:
            self._ensure_ready()
            self._outputs = self.compute_outputs()
        return self._outputs

    # -- FMU state ------------------------------------------------------------------------------
    # A state is tagged with its model's name; one that is not this model's, or is malformed, is
    # refused with the reason (an exception would be fmi2Fatal), and the instance keeps its own.
    def _get_fmu_state(self) -> dict:
        names = self._parameter_names + self._input_names + self.STATE_NAMES
        return {"model": self.modelName, "values": {name: getattr(self, name) for name in names},
                "time": self.time, "initialized": self.initialized}

    @staticmethod
    def _fmu_state_from_bytes(state: bytes) -> dict:
        """A serialized state; bytes that are not one give a state `_set_fmu_state` refuses, naming why."""
        try:
            return json.loads(state.decode("utf-8"))
        except ValueError as error:  # UnicodeDecodeError and JSONDecodeError are ValueErrors
            return {"unreadable": f"the serialized bytes are not an FMU state ({error})"}

    def _set_fmu_state(self, state: dict):
        try:
            values, time, initialized = self._restorable(state)
            model = self.model
            if model is None or any(values[name] != getattr(self, name) for name in self._parameter_names):
                model = self._built_model(values) if initialized else None  # else built at initialization
        except (ParameterError, DataError, ValueError, TypeError) as reason:
            self.refuse(f"fmi2SetFMUstate: {reason}; the state is ignored")
            return
        for name, value in values.items():
            setattr(self, name, value)
        self.model, self.time, self.initialized = model, time, initialized
        self._outputs = self._state_outputs = None

    def _restorable(self, state) -> Tuple[dict, float, bool]:
        """(values, time, initialized) of a state of this model; ValueError or TypeError why it is not one."""
        if not isinstance(state, dict) or "unreadable" in state:
            raise ValueError(state["unreadable"] if isinstance(state, dict) else f"not an FMU state: {state!r:.80}")
        model = state.get("model")
        if model != self.modelName:
            raise ValueError(f"a state of the {model} FMU, not of this {self.modelName}" if model else
                             f"not a state of the {self.modelName} FMU (it has no model tag)")
        missing = {"values", "time", "initialized"} - set(state)
        if missing:
            raise ValueError(f"a malformed state: no {', '.join(sorted(missing))}")
        values, names = state["values"], set(self._parameter_names + self._input_names + self.STATE_NAMES)
        held = set(values) if isinstance(values, dict) else set()
        if held != names:
            raise ValueError(f"its variables are not those of this {self.modelName} (missing: "
                             f"{sorted(names - held)}, unknown: {sorted(held - names)})")
        restored = {}
        for name in values:
            value, kind = values[name], self.STATE_TYPES.get(name)
            if kind is not None and value is not None and not isinstance(value, kind):  # JSON made it a list
                value = kind(*value)
            restored[name] = value
        for name in self._input_names:
            self.check_input(name, restored[name])
        time, initialized = state["time"], bool(state["initialized"])
        state_values = {name: restored[name] for name in self.STATE_NAMES}
        unset = [name for name, value in state_values.items() if value is None]  # saved before initialization
        if initialized and unset:
            raise ValueError(f"an initialized state without {', '.join(unset)}")
        broken = non_finite(state_values, state_values)
        if broken:
            raise ValueError(f"it holds {broken}")
        if not math.isfinite(time):
            raise ValueError(f"its time {time!r} is not finite")
        return restored, time, initialized

    # -- to be provided by the FMUs -------------------------------------------------------------
    def build_model(self, parameters: dict):  # pragma: no cover - abstract
        raise NotImplementedError

    def initial_state(self) -> tuple:  # pragma: no cover - abstract
        raise NotImplementedError

    def advance(self, step: float) -> tuple:  # pragma: no cover - abstract
        """The values of `STATE_NAMES` at the end of a step from the current state and inputs."""
        raise NotImplementedError

    def substeps(self, step: float) -> Optional[Tuple[int, str]]:  # pragma: no cover - abstract
        """(count, what) of the internal steps a communication step would take (a step of more than
        MAX_SUBSTEPS is refused before any work); None where error control bounds them."""
        raise NotImplementedError

    def compute_outputs(self) -> Dict[str, float]:  # pragma: no cover - abstract
        raise NotImplementedError

    def compute_state_outputs(self) -> Dict[str, float]:  # pragma: no cover - abstract
        """The outputs that depend on no input (a subset of `compute_outputs`, cheaper)."""
        raise NotImplementedError
