"""A sampled FMU (libcosim's slave, for a discrete-time FMU such as the ShiftControl): stepped from
each of its sample instants, with the ports of its connections.

At a sample instant the master sets its inputs from their sources (`present`), passes its outputs,
its decision there, to their targets (`deliver`), and steps it over its period (`sample`) before the
plant steps. An adaptive step may pass instants: the FMU then samples them on the step's dense
output (`within`), and says at which instant a command changed, for the master to retake the step
to end there.
"""
from typing import Callable, Dict, List, Optional

from hdtc_physics.numerics import InputPolynomial

from .fmus import FmuInstance, PortGroup
from .step_control import on_time
from .system import DECISION_TIME, INPUT_DERIVATIVES, OUTPUT_RATES, Connection


class Sampled:
    """An FMU stepped from each of its sample instants, with the ports of its connections. It
    samples its inputs as they are at a sample instant, or, within an adaptive step that passes
    instants, along the step's dense output (`within`, with `within_steps`)."""

    def __init__(self, instance, fmus: Dict[str, FmuInstance], connections, within_steps: bool = False):
        self.instance, self.fmu, self.period = instance, fmus[instance.name], instance.sample_period
        self.last_sample = -1  # the index of the last sample instant it was stepped from
        feeds = [c for c in connections if c.target == instance.name]
        self.sources = PortGroup(fmus, [(c.source, c.output) for c in feeds])
        self.inputs = PortGroup(fmus, [(instance.name, c.input) for c in feeds])
        # the inputs placed within a step: the source reports a rate, the FMU takes derivatives
        self.rated = [k for k, c in enumerate(feeds) if within_steps and (c.source, c.output) in OUTPUT_RATES
                      and (instance.name, c.input) in INPUT_DERIVATIVES]
        self.held = [k for k in range(len(feeds)) if k not in self.rated]  # must not change within a step
        self.rates = PortGroup(fmus, [(feeds[k].source, OUTPUT_RATES[feeds[k].source, feeds[k].output])
                                      for k in self.rated])
        self.derivatives = PortGroup(fmus, [(instance.name, name) for k in self.rated
                                            for name in INPUT_DERIVATIVES[instance.name, feeds[k].input]])
        self.decision = self.fmu.port([DECISION_TIME]) if within_steps else None
        self.extrapolating = False  # its derivative inputs are not 0
        self.links = [c for c in connections if c.source == instance.name]
        self.commands = PortGroup(fmus, [(instance.name, c.output) for c in self.links])
        self.targets = [fmus[c.target].port([c.input], self.fmu.variables[c.output].type) for c in self.links]
        self.delivered: List[object] = [None] * len(self.links)
        self.held_changed = False  # an input that is not placed within a step changed over the last step
        self.earlier: Optional[list] = None  # its sources at the last communication point (textbook Jacobi)

    def deliver(self, notify: Callable[[Connection, object], object]) -> List[Connection]:
        """Its outputs at this sample instant (`present` gave it the inputs there; they hold from
        here on) to their targets, each first to `notify(connection, value)`; the connections
        whose value changed."""
        values = self.commands.read()
        changed = [c for c, value, old in zip(self.links, values, self.delivered) if value != old]
        for connection, target, value in zip(self.links, self.targets, values):
            notify(connection, value)
            target.write((value,))
        self.delivered = values
        return changed

    def due(self, time: float) -> bool:
        """Whether `time` is a sample instant it has not yet been stepped from."""
        index = round(time / self.period)
        return index > self.last_sample and on_time(time, index * self.period)

    def present(self, values: Optional[list] = None):
        """Its inputs at a sample instant: their sources as they are now (held over its step), on
        which its outputs there depend; or `values` (the sources at an earlier point, where given)."""
        self.inputs.write(self.sources.read() if values is None else values)
        if self.extrapolating:
            self.derivatives.write([0.0] * self.derivatives.count)
            self.extrapolating = False

    def sample(self, time: float):
        """Step from the sample instant `time` (after `present` and `deliver`): it takes its sample there."""
        self.last_sample = round(time / self.period)
        self.fmu.do_step(time, self.period)

    def ends(self) -> tuple:
        """Its inputs' sources now, and the rates of those placed within a step: one end of a step."""
        return self.sources.read(), self.rates.read()

    def within(self, start_time: float, end_time: float, start: tuple) -> Optional[float]:
        """Sample at its instants strictly inside the step from `start_time` (where `ends` gave
        `start`) to `end_time` (now), in one FMU step from the first: the inputs with a rate as the
        cubic Hermite through their values and rates at the step's ends (its derivatives at the
        first instant), the others held, which they must be (the same at both ends). None if no
        decision changed a command; else the instant the step is to be retaken to end at, so that
        the master samples there on the FMUs' own values: the one before the decision (a guard
        against the interpolation's error; the decision's own if it is the first), or the first,
        where an input that is held changed within the step."""
        index = self.last_sample + 1  # every instant before it was sampled: the FMU's next one
        first = index * self.period
        count = 0
        while (index + count) * self.period < end_time and not on_time((index + count) * self.period, end_time):
            count += 1
        (values, rates), (end_values, end_rates) = start, self.ends()
        self.held_changed = any(values[k] != end_values[k] for k in self.held)
        if count == 0:
            return None
        if self.held_changed:
            return first
        step = end_time - start_time
        values, derivatives = list(values), []
        for k, rate, end_rate in zip(self.rated, rates, end_rates):
            cubic = InputPolynomial.from_ends(values[k], rate, end_values[k], end_rate, step, first - start_time)
            values[k] = cubic.value
            derivatives += cubic[1:]
        self.inputs.write(values)
        self.derivatives.write(derivatives)
        self.extrapolating = True
        self.last_sample = index + count - 1
        self.fmu.do_step(first, count * self.period)
        decided = self.decision.read()[0]
        if decided < 0.0:
            return None
        return first if on_time(decided, first) else (round(decided / self.period) - 1) * self.period
