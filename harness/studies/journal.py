"""The journal of a study (sweep or optimisation): one CSV row per finished point, resumable.

While a study runs its rows go to ``<name>.partial.csv``, each appended and flushed as it
arrives, beside ``<name>.partial.json`` (the digest of what the study is: its definition and
base scenario). When the study ends, the partial journal becomes ``<name>.csv`` (replacing the
previous study's, which stays untouched until then). `--resume` continues the partial journal
(or, if there is none, starts from the complete one), but only if its digest matches: rows of
another definition are never mixed in. A corrupt journal is an error naming its line; only a
last line cut off by an interruption (no newline at its end) is dropped.
"""
import csv
import fcntl
import io
import json
import os
from pathlib import Path
from typing import Dict, List, Sequence

from ..core.errors import ScenarioError
from ..core.files import atomic_write, file_mode, make_folder

PARTIAL = ".partial"


class Journal:
    """Rows of one study in `folder`, named `name`, whose definition has digest `digest`."""

    def __init__(self, folder: Path, name: str, fields: Sequence[str], digest: str):
        self.folder, self.name, self.fields, self.digest = Path(folder), name, list(fields), digest
        self.complete = self.folder / f"{name}.csv"
        self.partial = self.folder / f"{name}{PARTIAL}.csv"
        self.partial_meta = self.folder / f"{name}{PARTIAL}.json"
        self.complete_meta = self.folder / f"{name}.json"
        self._handle = None
        self._writer = None
        self._lock = None

    # -- one writer ------------------------------------------------------------------------------------
    def lock(self) -> None:
        """Claim the journal for this process: a second study with the same name and folder is refused
        (two writers would interleave their rows and rename each other's journal away)."""
        make_folder(self.folder)
        path = self.folder / f".{self.name}.lock"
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
            (self.folder / f".{self.name}.lock").unlink(missing_ok=True)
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
                return read_journal(journal, self.fields)
        return []

    # -- writing -------------------------------------------------------------------------------------
    def start(self, rows: Sequence[dict]) -> None:
        """Open the partial journal holding `rows` (those resumed) for appending."""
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

    def finish(self, summary: Dict[str, object]) -> Path:
        """The study is done: its journal becomes the complete one, with `summary` beside it."""
        self.close()
        os.chmod(self.partial, file_mode())
        kept = {key: value for key, value in read_meta(self.complete_meta).items() if key in CARRIED}
        write_meta(self.complete_meta, {"digest": self.digest, "name": self.name, **kept, **summary})
        os.replace(self.partial, self.complete)
        self.partial_meta.unlink(missing_ok=True)
        return self.complete


CARRIED = ("plots",)  # what the summary keeps from the previous study's: the files drawn from it


def read_meta(path: Path) -> dict:
    """A study's summary (`<name>.json`); {} where there is none or it does not parse."""
    try:
        meta = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError):
        return {}
    return meta if isinstance(meta, dict) else {}


def write_meta(path: Path, meta: dict) -> None:
    atomic_write(path, (json.dumps(meta, indent=2) + "\n").encode())


def read_journal(path: Path, fields: Sequence[str]) -> List[dict]:
    """The rows of a journal. A last line without its newline (cut off by an interruption) is
    dropped; anything else that does not parse is an error naming the line."""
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
    rows = []
    for number, values in enumerate(csv.reader(lines[1:]), start=2):
        if len(values) != len(fields):
            raise ScenarioError(f"{path}: line {number}: {len(values)} fields, the journal has {len(fields)} "
                                "columns (the journal is corrupt: run without --resume to start again)")
        row = dict(zip(fields, values))
        try:
            int(row["point"])
        except ValueError:
            raise ScenarioError(f"{path}: line {number}: point = {row['point']!r} is not a point number "
                                "(the journal is corrupt)") from None
        rows.append(row)
    return rows
