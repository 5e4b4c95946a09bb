"""The journal of a study (sweep or optimisation): one CSV row per finished point, resumable.

While a study runs its rows go to the hidden ``.<name>.journal.csv``, each appended and flushed
as it arrives, beside ``.<name>.journal.json`` (the digest of what the study is: its definition
and base scenario) and the lock ``.<name>.lock``. Study names do not begin with "." (`safe_name`),
so these names are never another study's results. When the study ends, the journal becomes
``<name>.csv`` (replacing the previous study's, which stays untouched until then). `--resume`
continues the journal (or, if there is none, starts from the complete table), but only if its
digest matches: rows of another definition are never mixed in. A journal that does not parse, or
that was changed (a point twice, a row the study's `check` refuses), is an error naming its line;
only a last line cut off by an interruption (no newline at its end) is dropped.
"""
import csv
import fcntl
import io
import json
import math
import os
from pathlib import Path
from typing import Callable, Dict, List, Optional, Sequence

from ..core import interrupts
from ..core.errors import ScenarioError, one_line
from ..core.files import StagedFiles, atomic_write, file_mode, make_folder

CORRUPT = "(the journal is corrupt: run without --resume to start again)"


def journal_names(name: str) -> List[str]:
    """The hidden files of a study named `name` while it runs: its journal, digest and lock."""
    return [f".{name}.journal.csv", f".{name}.journal.json", f".{name}.lock"]


class Journal:
    """Rows of one study in `folder`, named `name`, whose definition has digest `digest`; `check`
    raises ValueError for a row that does not belong to the study (its values, its key)."""

    def __init__(self, folder: Path, name: str, fields: Sequence[str], digest: str,
                 check: Optional[Callable[[dict], None]] = None):
        self.folder, self.name, self.fields, self.digest, self.check = Path(folder), name, list(fields), digest, check
        self.complete = self.folder / f"{name}.csv"
        self.complete_meta = self.folder / f"{name}.json"
        self.partial, self.partial_meta, self.lock_path = (self.folder / n for n in journal_names(name))
        self._handle = None
        self._writer = None
        self._lock = None

    # -- one writer ------------------------------------------------------------------------------------
    def lock(self) -> None:
        """Claim the journal for this process: a second study with the same name and folder is refused
        (two writers would interleave their rows and rename each other's journal away)."""
        make_folder(self.folder)
        path = self.lock_path
        try:  # never through a link: a planted link would have the lock truncate a file elsewhere
            descriptor = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_NOFOLLOW, 0o644)
        except OSError as error:
            raise ScenarioError(f"{path}: cannot create the study's lock file ({error.strerror}; a link is refused)") \
                from None
        self._lock = os.fdopen(descriptor, "w")
        try:
            fcntl.flock(self._lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self._lock.close()
            self._lock = None
            raise ScenarioError(f"{self.partial}: another process is running a study named {self.name!r} in "
                                f"{self.folder}; wait for it or use another --out") from None

    def unlock(self) -> None:
        if self._lock is not None:
            self.lock_path.unlink(missing_ok=True)
            self._lock.close()
            self._lock = None

    # -- reading -------------------------------------------------------------------------------------

    def rows_to_resume(self) -> List[dict]:
        """The rows a resumed study keeps (after checking that they belong to this definition)."""
        for journal, meta in ((self.partial, self.partial_meta), (self.complete, self.complete_meta)):
            if journal.is_file():
                stored = read_meta(meta).get("digest")
                unknown = f"an unknown study ({meta.name} is missing, unreadable or without its digest)"
                if stored != self.digest:
                    raise ScenarioError(
                        f"{journal}: --resume: this journal belongs to "
                        f"{'another definition or base scenario' if stored else unknown}"
                        f"; the study changed since it was written. Run without --resume to start again, "
                        f"or use another --out")
                return read_journal(journal, self.fields, self.check)
        return []

    # -- writing -------------------------------------------------------------------------------------
    def start(self, rows: Sequence[dict]) -> None:
        """Open the journal holding `rows` (those resumed) for appending."""
        make_folder(self.folder)
        atomic_write(self.partial_meta, (json.dumps({"digest": self.digest, "name": self.name}) + "\n").encode())
        buffer = io.StringIO()
        writer = csv.DictWriter(buffer, fieldnames=self.fields, extrasaction="ignore", lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
        atomic_write(self.partial, buffer.getvalue().encode())
        self._handle = open(self.partial, "a", newline="")
        self._writer = csv.DictWriter(self._handle, fieldnames=self.fields, extrasaction="ignore",
                                      lineterminator="\n")

    def append(self, row: dict) -> None:
        try:
            self._writer.writerow(row)
            self._handle.flush()
        except OSError as error:  # a full disk: name the journal (it stays resumable up to its last line)
            raise OSError(error.errno, error.strerror, str(self.partial)) from None

    def close(self) -> None:
        if self._handle is not None:
            self._handle.close()
            self._handle = None

    def finish(self, summary: Dict[str, object], staged: StagedFiles, outputs: Sequence[str] = ()) -> Path:
        """The study is done: its journal becomes the complete table, with `summary` beside it
        listing the study's `outputs` (names of its other files, `staged`), which are put in place,
        and the outputs of the previous study of this name that these do not replace removed (so no
        file of other results stays beside the table; files it does not list, the user's, stay):
        all at once, a signal meanwhile waits until they are."""
        self.close()
        with interrupts.deferred():
            for name in self._stale(outputs):
                (self.folder / name).unlink(missing_ok=True)
            staged.publish()
            os.chmod(self.partial, file_mode())
            write_meta(self.complete_meta, {"digest": self.digest, "name": self.name, **summary,
                                            "outputs": list(outputs)})
            os.replace(self.partial, self.complete)
            self.partial_meta.unlink(missing_ok=True)
        return self.complete

    def _stale(self, outputs: Sequence[str]) -> List[str]:
        listed = read_meta(self.complete_meta).get("outputs")
        return [name for name in listed if isinstance(name, str) and "/" not in name
                and name.startswith(f"{self.name}_") and name not in outputs] if isinstance(listed, list) else []


def read_meta(path: Path) -> dict:
    """A study's summary (`<name>.json`); {} where there is none or it does not parse."""
    try:
        meta = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError):
        return {}
    return meta if isinstance(meta, dict) else {}


def write_meta(path: Path, meta: dict) -> None:
    atomic_write(path, (json.dumps(meta, indent=2) + "\n").encode())


def read_journal(path: Path, fields: Sequence[str], check: Optional[Callable[[dict], None]] = None) -> List[dict]:
    """The rows of a journal. A last line without its newline (cut off by an interruption) is
    dropped; anything else that does not parse, a point number twice, or a row `check` refuses
    (ValueError) is an error naming the line."""
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as error:
        raise ScenarioError(f"{path}: cannot read the journal: {error}") from None
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    lines = text.splitlines()
    if not lines:
        return []
    header = next(csv.reader([lines[0]]))
    if header != list(fields):
        raise ScenarioError(f"{path}: line 1: the columns {', '.join(header)} are not this study's "
                            f"({', '.join(fields)})")
    rows, lines_of = [], {}  # point number → the line it is on
    for number, values in enumerate(csv.reader(lines[1:]), start=2):
        if len(values) != len(fields):
            raise ScenarioError(f"{path}: line {number}: {len(values)} fields, the journal has {len(fields)} "
                                f"columns {CORRUPT}")
        row = dict(zip(fields, values))
        try:
            point = int(row["point"])
            if point < 0:
                raise ValueError
        except ValueError:
            raise ScenarioError(f"{path}: line {number}: point = {row['point']!r} is not a point number "
                                f"{CORRUPT}") from None
        if point in lines_of:
            raise ScenarioError(f"{path}: line {number}: point {point} again (first on line {lines_of[point]}) "
                                f"{CORRUPT}")
        lines_of[point] = number
        try:
            if check is not None:
                check(row)
        except ValueError as error:
            raise ScenarioError(f"{path}: line {number}: {one_line(error)} {CORRUPT}") from None
        rows.append(row)
    return rows


WHOLE_FIELDS = ("point", "worker")  # integers: the point's index, the worker's process id


def typed(row: dict) -> dict:
    """A journal row (strings) with numbers as numbers again: the point and the worker as
    integers (None where empty), the rest as floats (NaN where empty)."""
    result = {}
    for key, value in row.items():
        if key in ("status", "error", "key"):
            result[key] = value
        elif key == "steady_state_reached":
            result[key] = value in (True, "True")
        elif value in ("", None):
            result[key] = None if key in WHOLE_FIELDS else math.nan
        else:
            result[key] = int(float(value)) if key in WHOLE_FIELDS else float(value)
    return result
