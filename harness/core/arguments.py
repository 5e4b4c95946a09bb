"""The arguments of the commands and of the API functions: one range for each, checked alike.

The command line parses its text with a range's `parse` (an argparse type); the API checks its
values with `check` and the helpers below before any work starts. A value of the wrong type
(a string where numbers belong, a bool where a number does) raises `ArgumentTypeError` (a
TypeError), one out of its range or not among its choices `ArgumentError` (a ValueError); each
message names the argument, the value and what the argument accepts (docs/api.md, "Errors").
"""
import argparse
import math
import numbers
import os
import reprlib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Sequence, Tuple

from .errors import ArgumentError, ArgumentTypeError

_shown = reprlib.Repr()
_shown.maxstring, _shown.maxother, _shown.maxlist, _shown.maxtuple = 40, 40, 8, 8


def shown(value) -> str:
    """The value as the messages quote it: its repr, shortened."""
    return _shown.repr(value)


def _kind(value) -> str:
    return type(value).__name__


@dataclass(frozen=True)
class Number:
    """A finite number in [low, high] (in (low, high] with `open_low`)."""

    low: float
    high: float = math.inf
    unit: str = ""
    open_low: bool = False
    note: str = ""  # what the number is, where its name does not say

    @property
    def accepts(self) -> str:
        """The range in words, as "must be ..." ends: "> 0", "in (0, 1]", "in [0.01, 5] m"."""
        if self.high == math.inf:
            text = f"{'>' if self.open_low else '>='} {self.low:g}"
        else:
            text = f"in {'(' if self.open_low else '['}{self.low:g}, {self.high:g}]"
        return text + (f" {self.unit}" if self.unit else "") + (f" ({self.note})" if self.note else "")

    def within(self, value: float) -> bool:
        return (self.low < value if self.open_low else self.low <= value) and value <= self.high

    def parse(self, text: str) -> float:
        """The command line's reading of `text` (an argparse type)."""
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"{text!r}: must be a finite number")
        if not self.within(value):
            raise argparse.ArgumentTypeError(f"{text!r}: must be {self.accepts}")
        return value

    def check(self, name: str, value, optional: bool = False) -> Optional[float]:
        """`value` as a float, if it is a finite number in the range (or None, where `optional`)."""
        if optional and value is None:
            return None
        alternative = " or None" if optional else ""
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise ArgumentTypeError(f"{name} = {shown(value)}: must be a number {self.accepts}{alternative}, "
                                    f"not {_kind(value)}")
        if not math.isfinite(value):
            raise ArgumentError(f"{name} = {shown(value)}: must be a finite number {self.accepts}")
        if not self.within(value):
            raise ArgumentError(f"{name} = {shown(value)}: must be {self.accepts}{alternative}")
        return float(value)


@dataclass(frozen=True)
class Count:
    """A whole number in [1, highest]."""

    highest: int

    @property
    def accepts(self) -> str:
        return f"in [1, {self.highest}]"

    def parse(self, text: str) -> int:
        """The command line's reading of `text` (an argparse type)."""
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
        if not 1 <= value <= self.highest:
            raise argparse.ArgumentTypeError(f"{text!r}: must be {self.accepts}")
        return value

    def check(self, name: str, value, optional: bool = False) -> Optional[int]:
        """`value` as an int, if it is a whole number in the range (or None, where `optional`)."""
        if optional and value is None:
            return None
        alternative = " or None" if optional else ""
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            raise ArgumentTypeError(f"{name} = {shown(value)}: must be a whole number {self.accepts}{alternative}, "
                                    f"not {_kind(value)}")
        if not 1 <= value <= self.highest:
            raise ArgumentError(f"{name} = {shown(value)}: must be {self.accepts}{alternative}")
        return int(value)


# -- the ranges: the command line's options and the API's keywords that take them ----------------------
STEP = Number(0.0, open_low=True, unit="s")                   # --step: a fixed communication step
TOLERANCE = Number(1e-10, 0.1)                                # --tolerance: adaptive communication steps
FUEL = Number(0.0, 1.0, open_low=True)                        # --fuel: a fuel supply
SPEED_FRACTION = Number(0.05, 1.5, note="a fraction of the max-power speed")  # match --fraction
STUDY_STEP = Number(1e-4, 10.0, "s")                          # coupling-study --steps
REPEATS = Count(100)                                          # coupling-study --repeats
TIMEOUT = Number(0.1, 3600.0, "s")                            # sweep/optimize --timeout
WORKERS = Count(256)                                          # sweep/optimize --workers
MAX_POINTS = Count(10**7)                                     # sweep --max-points
TRIALS = Count(100_000)                                       # optimize --trials
DIAMETER = Number(0.01, 5.0, "m")                             # j643 --diameter
DENSITY = Number(100.0, 30000.0, "kg/m3")                     # j643 --density
SPEED_RATIO_STEP = Number(1e-3, 1.0)                          # j643 --speed-ratio-step
GEAR_RATIO = Number(0.2, 10.0)                                # shift-map --gear-ratios
GEAR_EFFICIENCY = Number(0.01, 1.0)                           # shift-map --gear-efficiencies
DOWNSHIFT_FRACTION = Number(0.3, 0.99)                        # shift-map --downshift-fraction
LIBCOSIM_STEP = Number(1e-4, 10.0, "s")                       # libcosim --step
LIBCOSIM_STOP = Number(1e-3, 36000.0, "s")                    # libcosim --stop
FORMATS = ("osp", "ssp")                                      # export --format, libcosim --kind
SOLVERS = ("cosimulation", "reference")                       # sweep --solver (and a study file's solver)
# the reference's solver settings (API only): scipy's solve_ivp methods and tolerances it honours
REFERENCE_METHODS = ("RK45", "RK23", "DOP853", "Radau", "BDF", "LSODA")
RTOL = Number(1e-13, 0.1)
ATOL = Number(1e-15, 1.0)


# -- the API's other kinds of argument --------------------------------------------------------------
def numbers_of(name: str, values, each, fewest: int = 1, most: Optional[int] = None) -> Tuple[float, ...]:
    """`values` as a tuple of floats: a sequence (not a string) of `fewest` to `most` numbers,
    each in the range `each`."""
    what = f"a sequence of numbers, each {each.accepts}"
    if isinstance(values, (str, bytes, Mapping)) or not isinstance(values, Iterable):
        raise ArgumentTypeError(f"{name} = {shown(values)}: must be {what}, not {_kind(values)}")
    values = list(values)
    if not fewest <= len(values) <= (most if most is not None else len(values)):
        wanted = {None: f"at least {fewest}", fewest: f"{fewest}"}.get(most, f"{fewest} to {most}")
        raise ArgumentError(f"{name} = {shown(values)}: must be {what}, {wanted} of them; got {len(values)}")
    return tuple(each.check(f"{name}[{k}]", value) for k, value in enumerate(values))


def choice(name: str, value, choices: Sequence[str]) -> str:
    """`value`, if it is one of `choices`."""
    allowed = ", ".join(repr(c) for c in choices)
    if not isinstance(value, str):
        raise ArgumentTypeError(f"{name} = {shown(value)}: must be one of {allowed}, not {_kind(value)}")
    if value not in choices:
        raise ArgumentError(f"{name} = {shown(value)}: must be one of {allowed}")
    return value


def flag(name: str, value) -> bool:
    """`value`, if it is True or False."""
    if not isinstance(value, bool):
        raise ArgumentTypeError(f"{name} = {shown(value)}: must be True or False, not {_kind(value)}")
    return value


def path(name: str, value, optional: bool = False) -> Optional[Path]:
    """`value` as a Path, if it is a path (a str or os.PathLike) with a name (or None, where `optional`)."""
    if optional and value is None:
        return None
    if not isinstance(value, (str, os.PathLike)) or isinstance(os.fspath(value), bytes):
        alternative = " or None" if optional else ""
        raise ArgumentTypeError(f"{name} = {shown(value)}: must be a path (str or pathlib.Path){alternative}, "
                                f"not {_kind(value)}")
    text = os.fspath(value)
    if not text or "\0" in text:
        raise ArgumentError(f"{name} = {shown(value)}: must be a path, not empty and without NUL characters")
    return Path(text)


def paths(name: str, values, required: bool = False) -> list:
    """`values` as a list of Paths: a sequence of paths (of one at least, where `required`), or
    one path standing for itself."""
    if isinstance(values, (str, os.PathLike)):
        values = [values]
    elif isinstance(values, (bytes, Mapping)) or not isinstance(values, Iterable):
        raise ArgumentTypeError(f"{name} = {shown(values)}: must be a path or a sequence of paths, not {_kind(values)}")
    found = [path(f"{name}[{k}]", value) for k, value in enumerate(values)]
    if required and not found:
        raise ArgumentError(f"{name} = {shown(values)}: must name at least one path")
    return found


def function(name: str, value, optional: bool = False):
    """`value`, if it can be called (or is None, where `optional`)."""
    if not (callable(value) or (optional and value is None)):
        raise ArgumentTypeError(f"{name} = {shown(value)}: must be a function{' or None' if optional else ''}, "
                                f"not {_kind(value)}")
    return value
