"""The failures every command can end with, and the exit code each one means (README, "Exit codes").

Each class is one kind of expected failure; the command line prints its message as one line on
stderr and exits with its code. The physics package's `DataError` and `ParameterError` (bad
data files and parameter values) are bad input too.
"""
import os
from typing import Sequence

EXIT_OK = 0
EXIT_PROBLEMS = 1      # check/regress found problems (their number, at most 100)
EXIT_INPUT = 2         # bad input: a file, a value, an argument, a path or an address that cannot be used
EXIT_SIMULATION = 3    # a simulation stopped on an FMU error (its results are written, marked incomplete)
EXIT_BUILD = 4         # an FMU could not be built, validated or loaded (not a usable FMU file)
EXIT_INTERNAL = 5      # a bug: an error nobody expected (`--debug` shows the traceback)
EXIT_BROKEN_PIPE = 141  # the reader of stdout went away (`hdtc ... --json | head`): 128 + SIGPIPE


class HdtcError(Exception):
    """An expected failure with its exit code; the message is one line for the user."""

    exit_code = EXIT_INPUT


class InputError(HdtcError):
    """Bad input: a file, a value or an argument that cannot be used (the message says which)."""


class ScenarioError(InputError):
    """A scenario or sweep file that cannot be run; the message names file, key and what is allowed."""


class OutputError(InputError):
    """Results cannot be written where the user asked (permission, read-only, disk full, ...)."""


class ArgumentError(InputError, ValueError):
    """A bad argument of a command or an API function: out of its range, or not one of its
    choices; the message names the argument, the value and what it accepts."""


class ArgumentTypeError(InputError, TypeError):
    """An argument of an API function of the wrong type (a string where numbers belong, a bool
    where a number does, ...); the message names the argument and what it accepts."""


class ClusterError(InputError):
    """The Dask scheduler named by `--scheduler` cannot be used."""


class FmuFileError(HdtcError):
    """A file that is not a usable FMU (not a zip, broken modelDescription.xml, no binary, ...)."""

    exit_code = EXIT_BUILD


class BuildError(HdtcError):
    """The build or the validation of an FMU failed; the message lists every problem."""

    exit_code = EXIT_BUILD


STATUS_NAMES = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")


class SimulationError(HdtcError):
    """An FMU call failed during a run; names the FMU, the time and what the FMU logged."""

    exit_code = EXIT_SIMULATION

    def __init__(self, fmu: str, time: float, call: str, status: int, messages: Sequence[str]):
        self.fmu, self.time, self.call, self.status = fmu, time, call, status
        self.messages = list(messages)
        logged = "; ".join(self.messages[-3:]) or "no message logged"
        super().__init__(f"{fmu}: {call} at t = {time:.6g} s returned {STATUS_NAMES[status]}: {logged}")


def one_line(text) -> str:
    """A message on one line: its lines joined with "; "."""
    return "; ".join(line.strip() for line in str(text).splitlines() if line.strip())


def describe_os_error(error: OSError) -> str:
    """'<path>: <reason>' for an OS error, in words a user can act on."""
    reason = error.strerror or str(error)
    name = error.filename
    if name is None:
        return reason
    target = f" -> {error.filename2}" if error.filename2 is not None else ""
    return f"{os.fsdecode(name)}{target}: {reason}"


class StandardOutput:
    """sys.stdout whose write errors say they are about standard output (`> /dev/full` gives
    "cannot write to standard output: No space left on device", not a bare reason). A closed
    pipe stays a BrokenPipeError: the error boundary ends quietly on that."""

    def __init__(self, stream):
        self._stream = stream

    def write(self, text):
        return self._guarded(self._stream.write, text)

    def flush(self):
        return self._guarded(self._stream.flush)

    def _guarded(self, call, *arguments):
        try:
            return call(*arguments)
        except BrokenPipeError:
            raise
        except OSError as error:
            raise OutputError(f"cannot write to standard output: {error.strerror or error}") from None

    def __getattr__(self, name):
        return getattr(self._stream, name)

