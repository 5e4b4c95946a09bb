"""A test FMU: a driver holding the pedal at `pedal`, sampled every `sample_period` (a discrete-time
FMU like the ShiftControl, with the `decision_time` output the harness's master reads of a
sampled FMU). Built by the tests with pythonfmu, to show that a sampled FMU joins a system through
its description alone."""
import ctypes
import sys

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class Driver(Fmi2Slave):
    author = "hdtc-fmu tests"
    description = "Constant-pedal driver: fuel_supply = pedal"

    def __init__(self, **kwargs):
        # pythonfmu 0.7's binary releases the script module's namespace once per instance (see
        # hdtc_fmi.slave._hold_module_namespace): one reference per instance keeps the balance
        ctypes.pythonapi.Py_IncRef(ctypes.py_object(sys.modules[type(self).__module__].__dict__))
        super().__init__(**kwargs)
        self.pedal = 0.75
        self.fuel_supply = 0.75
        self.decision_time = -1.0
        self.register_variable(Real("pedal", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                                    description="Pedal position held from t = 0 [1]"))
        self.register_variable(Real("fuel_supply", causality=Fmi2Causality.output,
                                    variability=Fmi2Variability.discrete, description="Fuel supply phi [1]"))
        self.register_variable(Real("decision_time", causality=Fmi2Causality.output,
                                    variability=Fmi2Variability.discrete,
                                    description="First instant within the last step at which the output changed; -1: none [s]"))

    def exit_initialization_mode(self):
        self.fuel_supply = self.pedal

    def do_step(self, current_time, step_size):
        self.fuel_supply = self.pedal
        return True
