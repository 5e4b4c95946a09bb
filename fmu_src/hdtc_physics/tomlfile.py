"""Strict reading of TOML files: every key read once, unknown keys, wrong types and ranges refused.

Used by the data files (`data.py`, `DataError`) and the harness's scenario files
(`ScenarioError`): each problem is one exception of the caller's class whose message names the
file, the table, the key, the value and what is allowed.
"""
import difflib
import functools
import math
import tomllib
from pathlib import Path
from typing import Callable, Optional, Sequence, Tuple, Type, TypeVar

MISSING = object()  # "no default": the key is required
MAX_FILE_SIZE = 16 * 1024 * 1024  # bytes: a data or scenario file is a few kB


Loaded = TypeVar("Loaded")


def file_version(path: Path) -> tuple:
    """What identifies one version of a file: its resolved path, modification time and size."""
    stat = Path(path).stat()
    return str(Path(path).resolve()), stat.st_mtime_ns, stat.st_size


def file_cached(load: Callable[[Path], Loaded]) -> Callable[[Path], Loaded]:
    """`load(path)` once per version of the file in this process (its path as given and resolved,
    its modification time and size): every FMU instance and scenario reads the same data files,
    whose parsing and checks cost a few ms each. What loaders return is immutable (frozen
    dataclasses, tuples); a failure is not kept, so the next call reports it again."""
    results: dict = {}

    @functools.wraps(load)
    def cached(path):
        try:
            key = (str(path), *file_version(path))  # the path as given too: messages name it
        except (OSError, ValueError):  # the loader says what is wrong with the path
            return load(path)
        if key not in results:
            results[key] = load(path)
        return results[key]

    return cached


def read_toml(path, error: Type[Exception], what: str) -> dict:
    """The parsed document; a file that cannot be read or parsed raises `error` (one line)."""
    path = Path(path)
    try:
        if path.exists() and not path.is_dir() and not path.is_file():
            raise error(f"{path}: not a regular file (a device, pipe or socket), not a {what}")
        if path.is_file() and path.stat().st_size > MAX_FILE_SIZE:
            raise error(f"{path}: {path.stat().st_size:,} bytes, too large for a {what} "
                        f"(at most {MAX_FILE_SIZE:,})")
        with open(path, "rb") as handle:
            text = handle.read().decode("utf-8")
        return tomllib.loads(text[1:] if text.startswith("\ufeff") else text)  # a byte-order mark is not TOML
    except error:  # raised above (it may be a ValueError): already says what is wrong
        raise
    except FileNotFoundError:
        raise error(f"{path}: no such {what}") from None
    except IsADirectoryError:
        raise error(f"{path}: is a folder, not a {what}") from None
    except OSError as problem:
        raise error(f"{path}: cannot read the {what}: {problem.strerror or problem}") from None
    except UnicodeDecodeError as problem:
        raise error(f"{path}: not a text file (invalid UTF-8 at byte {problem.start}); a {what} is TOML text") from None
    except tomllib.TOMLDecodeError as problem:
        raise error(f"{path}: not valid TOML: {problem}") from None
    except RecursionError:
        raise error(f"{path}: nested too deeply to be a {what}") from None
    except RuntimeError:  # pathlib: a loop of symbolic links
        raise error(f"{path}: a loop of symbolic links, not a {what}") from None
    except ValueError as problem:  # a NUL character in the name
        raise error(f"{path!r}: not a usable path ({problem})") from None


def shown(value: float, bound: float) -> str:
    """`value` as %g, or in full where %g would print it as the bound it is outside of."""
    return f"{value:g}" if f"{value:g}" != f"{bound:g}" else repr(float(value))


def _type_name(value) -> str:
    return {bool: "a boolean", int: "an integer", float: "a number", str: "a string",
            list: "an array", dict: "a table"}.get(type(value), type(value).__name__)


def _misspelt(key: str, candidates, message: str) -> str:
    """`message` (its {} the closest of `candidates`, {key} `key`) where one is close to `key`, as a
    tail for an error: a typo in a key reports what it is close to; else ""."""
    close = difflib.get_close_matches(key, sorted(candidates), n=1, cutoff=0.75)
    return f" ({message.format(repr(close[0]), key=key)})" if close else ""


class StrictTable:
    """One TOML table of a file; `finish()` refuses the keys nobody read."""

    def __init__(self, path: Path, name: str, table, error: Type[Exception]):
        if not isinstance(table, dict):
            raise error(f"{path}: [{name}] must be a table, not {_type_name(table)}")
        self.path, self.name, self.table, self.error = path, name, table, error
        self._read = set()
        self._asked = set()  # every key asked for, present or not: the allowed keys of the table

    def where(self, key: str) -> str:
        return f"{self.path}: [{self.name}] {key}"

    def fail(self, key: str, message: str):
        raise self.error(f"{self.where(key)} {message}")

    def has(self, key: str) -> bool:
        """Whether the table gives `key` (an allowed key, present or not)."""
        self._asked.add(key)
        return key in self.table

    def get(self, key: str, default=MISSING, what: str = ""):
        """The raw value; missing without a default is an error (`what` says what belongs there)."""
        self._asked.add(key)
        if key not in self.table:
            if default is MISSING:
                raise self.error(f"{self.path}: [{self.name}] missing key {key!r}" + (f" ({what})" if what else "")
                                 + _misspelt(key, set(self.table) - self._read, "the table has {}: did you mean {key!r}?"))
            return default
        self._read.add(key)
        return self.table[key]

    def text(self, key: str, default=MISSING, choices: Sequence[str] = ()) -> Optional[str]:
        value = self.get(key, default, "a string" + (f", one of {', '.join(choices)}" if choices else ""))
        if value is None and default is None:
            return None
        if not isinstance(value, str):
            self.fail(key, f"= {value!r}: must be a string, not {_type_name(value)}")
        if choices and value not in choices:
            self.fail(key, f"= {value!r}: must be one of {', '.join(repr(c) for c in choices)}")
        return value

    def number(self, key: str, default=MISSING, **bounds) -> Optional[float]:
        """A finite number within `bounds` (lower, lower_open, upper; unit and what for the message)."""
        value = self.get(key, default, bounds.get("what", ""))
        if value is None and default is None:
            return None
        return self.check_number(key, value, **bounds)

    def check_number(self, key: str, value, *, lower: Optional[float] = None, lower_open: bool = False,
                     upper: Optional[float] = None, unit: str = "", what: str = "") -> float:
        note = f" ({what})" if what else ""
        suffix = f" {unit}" if unit else ""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.fail(key, f"= {value!r}: must be a number{note}, not {_type_name(value)}")
        if not math.isfinite(value):
            self.fail(key, f"= {value}: must be finite{note}")
        if lower is not None and (value < lower or (lower_open and value == lower)):
            self.fail(key, f"= {shown(value, lower)}: must be {'>' if lower_open else '>='} {lower:g}{suffix}{note}")
        if upper is not None and value > upper:
            self.fail(key, f"= {shown(value, upper)}: must be <= {upper:g}{suffix}{note}")
        return float(value)

    def boolean(self, key: str, default=MISSING) -> bool:
        value = self.get(key, default, "true or false")
        if not isinstance(value, bool):
            self.fail(key, f"= {value!r}: must be true or false")
        return value

    def numbers(self, key: str, what: str) -> Tuple[float, ...]:
        value = self.get(key, what=what)
        if not isinstance(value, list) or not value:
            self.fail(key, f"= {value!r}: must be a non-empty array of numbers ({what})")
        return tuple(self.check_number(f"{key}[{k}]", v) for k, v in enumerate(value))

    def rows(self, key: str, columns: Sequence[str]) -> Tuple[Tuple[float, ...], ...]:
        """A table of points, one row per point, with the given columns; first column increasing."""
        what = f"an array of [{', '.join(columns)}] rows"
        value = self.get(key, what=what)
        if not isinstance(value, list) or len(value) < 2:
            self.fail(key, f"must be {what} with at least two rows")
        rows = []
        for k, row in enumerate(value):
            if not isinstance(row, list) or len(row) != len(columns):
                self.fail(f"{key}[{k}]", f"= {row!r}: must be [{', '.join(columns)}]")
            rows.append(tuple(self.check_number(f"{key}[{k}]", v) for v in row))
        for k in range(1, len(rows)):
            if rows[k][0] <= rows[k - 1][0]:
                self.fail(
                    f"{key}[{k}]",
                    f"= {list(rows[k])}: {columns[0]} {rows[k][0]:g} must be greater than the previous "
                    f"row's {rows[k - 1][0]:g} (strictly increasing)",
                )
        return tuple(rows)

    def section(self, key: str, default=MISSING) -> "StrictTable":
        return StrictTable(self.path, f"{self.name}.{key}", self.get(key, default, "a table"), self.error)

    def finish(self):
        unknown = sorted(set(self.table) - self._read)
        if unknown:
            raise self.error(f"{self.path}: [{self.name}] unknown key {unknown[0]!r}"
                             f"{_misspelt(unknown[0], self._asked, 'did you mean {}?')}; "
                             f"allowed keys: {', '.join(sorted(self._asked)) or 'none'}")
