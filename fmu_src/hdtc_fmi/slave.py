"""FMI 2.0 co-simulation glue shared by the Engine and Vehicle FMUs (no physics here).

Call order, as FMI 2.0 defines it: instantiate → set parameters and inputs → setup experiment →
enter/exit initialization mode → repeatedly (set inputs → do_step → get outputs) → terminate.
Outputs are computed from the state and the current inputs when first read after a change, so
an output with direct feedthrough (turbine torque on turbine speed) follows a new input at once.

Errors, with what pythonfmu 0.7.0 makes of them:

* a bad parameter or data file raises in exit_initialization_mode after logging the reason with
  status Error (variable, value, allowed range); pythonfmu returns fmi2Fatal for any exception;
* a step that cannot be taken (non-finite or out-of-range input, a communication point that does
  not continue the last step) is logged and `do_step` returns False: fmi2Discard. The instance
  stays usable: set valid inputs, or restore a saved state, and step again.
"""
import ctypes
import math
import sys
from pathlib import Path
from typing import Dict, Optional

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real, String
from pythonfmu.enums import Fmi2Status

from hdtc_physics.data import DataError, load_powertrain
from hdtc_physics.parameters import ParameterError

from .variables import BUNDLED_DATA_FOLDER, FmuVariable, start_values

AUTHOR = "hdtc-fmu"
DEFAULT_DATA = Path(BUNDLED_DATA_FOLDER) / "powertrain.toml"  # inside the FMU's resources folder


class StepRejected(ValueError):
    """Raised inside a step to end it with fmi2Discard; the message is logged."""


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

    Subclasses provide `build_model()`, `initial_state()`, `advance(step)`,
    `compute_outputs()` and `STATE_NAMES` (the attributes that make up their state).
    """

    VARIABLES: tuple = ()
    STATE_NAMES: tuple = ()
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
        self.model = None
        self.time = 0.0
        self.initialized = False
        self._outputs: Optional[Dict[str, float]] = None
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

    # -- registration ---------------------------------------------------------------------------
    def _fmi_variable(self, variable: FmuVariable):
        kind = Real if variable.type == "Real" else String
        name = variable.name
        if variable.causality == "output":
            return kind(name, causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
                        description=variable.description, getter=lambda: self._output_values()[name])
        causality = Fmi2Causality.parameter if variable.causality == "parameter" else Fmi2Causality.input
        variability = Fmi2Variability.fixed if variable.causality == "parameter" else (
            Fmi2Variability.continuous if variable.type == "Real" else Fmi2Variability.discrete)
        return kind(name, causality=causality, variability=variability, description=variable.description,
                    getter=lambda: getattr(self, name), setter=lambda value: self._set(name, value))

    def _default_values(self) -> dict:
        """Start values: the variable table's, else the bundled default data set's."""
        data_file = self.resources_folder / DEFAULT_DATA
        return start_values(self.VARIABLES, load_powertrain(data_file).parameters, data_file.parent)

    def _set(self, name: str, value):
        is_parameter = name in self._parameter_names
        if is_parameter and self.initialized:  # refused before it changes anything
            self.log(f"{name}: a fixed parameter cannot change after initialization", Fmi2Status.error)
            raise ParameterError(f"{name} is fixed after initialization")
        setattr(self, name, value)
        self._outputs = None
        if not self.initialized:  # before the first step the initial state follows the inputs
            self._state_outputs = None
        if is_parameter:
            self.model = None

    # -- FMI life cycle -------------------------------------------------------------------------
    def exit_initialization_mode(self):
        self._ensure_ready()
        self.initialized = True

    def _ensure_ready(self):
        """Build the model from the parameters if needed; before the first step, (re)compute the
        initial state from the current inputs (a stall start depends on fuel and turbine speed)."""
        try:
            if self.model is None:
                values = {name: self._checked_parameter(name) for name in self._parameter_names}
                self.model = self.build_model(values)
            if not self.initialized:
                for name in self._input_names:
                    self.check_input(name, getattr(self, name))
                for name, value in zip(self.STATE_NAMES, self.initial_state()):
                    setattr(self, name, value)
        except (ParameterError, DataError, ValueError) as error:  # StepRejected is a ValueError
            self.model = None
            self.log(f"{self.instance_name}: {error}", Fmi2Status.error)
            raise

    def _checked_parameter(self, name: str):
        spec = self._variables[name].spec
        value = spec.check(getattr(self, name), name)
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
        try:
            if not self.initialized:
                raise StepRejected("do_step before initialization")
            if abs(current_time - self.time) > 1e-9 * max(1.0, abs(self.time)):
                raise StepRejected(
                    f"communication point {current_time:.16g} s does not continue the last step, "
                    f"which ended at {self.time:.16g} s (restore a saved state to go back)"
                )
            if not (step_size > 0.0 and math.isfinite(step_size)):
                raise StepRejected(f"communication step {step_size!r} s: must be > 0")
            for name in self._input_names:
                self.check_input(name, getattr(self, name))
            self.advance(step_size)
        except StepRejected as reason:
            self.log(f"{self.instance_name} at t = {current_time:.16g} s: {reason}", Fmi2Status.error)
            return False
        self.time = current_time + step_size
        self._outputs = self._state_outputs = None
        return True

    def check_input(self, name: str, value: float):
        variable = self._variables[name]
        low, high = variable.min, variable.max
        if not math.isfinite(value) or (low is not None and value < low) or (high is not None and value > high):
            bounds = "".join([f", >= {low:g}" if low is not None else "", f", <= {high:g}" if high is not None else ""])
            raise StepRejected(f"input {name} = {value!r}: must be finite{bounds} {variable.unit}")

    def get_real(self, vrs):
        """Like pythonfmu's, but the outputs are computed once for the whole request, and outputs of
        the state alone without the rest when only those are asked for."""
        reals = self._reals
        for vr in vrs:
            if vr not in reals:
                raise TypeError(f"Variable with valueReference={vr} is not of type Real!")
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
    def _get_fmu_state(self) -> dict:
        names = self._parameter_names + self._input_names + self.STATE_NAMES
        return {"values": {name: getattr(self, name) for name in names},
                "time": self.time, "initialized": self.initialized}

    def _set_fmu_state(self, state: dict):
        values = state["values"]
        if any(values[name] != getattr(self, name) for name in self._parameter_names):
            self.model = None
        for name, value in values.items():
            setattr(self, name, value)
        self.time = state["time"]
        self.initialized = state["initialized"]
        self._outputs = self._state_outputs = None
        if self.initialized:
            self._ensure_ready()  # rebuilds the model if the parameters differed; keeps the state

    # -- to be provided by the FMUs -------------------------------------------------------------
    def build_model(self, parameters: dict):  # pragma: no cover - abstract
        raise NotImplementedError

    def initial_state(self) -> tuple:  # pragma: no cover - abstract
        raise NotImplementedError

    def advance(self, step: float) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def compute_outputs(self) -> Dict[str, float]:  # pragma: no cover - abstract
        raise NotImplementedError

    def compute_state_outputs(self) -> Dict[str, float]:  # pragma: no cover - abstract
        """The outputs that depend on no input (a subset of `compute_outputs`, cheaper)."""
        raise NotImplementedError
