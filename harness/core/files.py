"""Writing results so that they are whole or absent, with ordinary permissions.

* `atomic_write`: one file, through a temporary file in the same folder and a rename;
* `folder_transaction`: a whole results folder, built beside its target (marked incomplete
  while it is written) and exchanged with the target in one step when it is complete, so a
  crash, a full disk or a signal leaves the previous results or a folder that says it is
  incomplete, never a mix of old and new files;
* `StagedFiles`: several files written under hidden names beside their targets and put in
  place together;
* `safe_name`: the names that become file or folder names.

Files and folders get the permissions the user's umask gives (tempfile's 0600/0700 are widened
accordingly). OS errors become one `OutputError` naming the path.
"""
import ctypes
import ctypes.util
import os
import re
import shutil
import stat
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Callable, Iterator, Optional

from .errors import OutputError, describe_os_error

INCOMPLETE_MARKER = "INCOMPLETE"
PARTIAL_INFIX = ".partial-"
SAFE_NAME = re.compile(r"[A-Za-z0-9._-]{1,100}")
MAX_NAME_LENGTH = 100


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def file_mode() -> int:
    return 0o666 & ~_umask()


def folder_mode() -> int:
    return 0o777 & ~_umask()


def safe_name_problem(name: str) -> str:
    """'' if `name` may become a file or folder name, else what is wrong with it."""
    if not isinstance(name, str) or not name:
        return "must not be empty"
    if len(name) > MAX_NAME_LENGTH:
        return f"is {len(name)} characters long: at most {MAX_NAME_LENGTH}"
    if ".." in name or name == ".":
        return 'must not be "." or contain ".."'
    if name.startswith("."):
        return 'must not begin with "." (hidden names are the results\' working files: journals, locks)'
    if not SAFE_NAME.fullmatch(name):
        return "may contain only letters, digits, '.', '_' and '-' (no spaces or path separators)"
    return ""


def resolved(path, error=OutputError) -> Path:
    """`path` made absolute with its symbolic links followed; a loop of links or a NUL character in
    the name raises `error` (pathlib's RuntimeError and ValueError)."""
    try:
        return Path(path).resolve()
    except RuntimeError:
        raise error(f"{path}: a loop of symbolic links") from None
    except ValueError as problem:
        raise error(f"{path!r}: not a usable path ({problem})") from None


def inside(root: Path, *parts: str) -> Path:
    """`root`/`parts`, refused where it would lead out of `root` (through a symbolic link):
    nothing is written outside the folder the user named."""
    root = Path(root)
    target = root.joinpath(*parts)
    if not resolved(target).is_relative_to(resolved(root)):
        raise OutputError(f"{target}: leads outside {root} (a symbolic link?); nothing is written outside it")
    return target


def _nearest_existing(path: Path) -> Path:
    for candidate in [path, *path.parents]:
        if candidate.exists():
            return candidate
    return Path("/")


def check_output_folder(path, what: str = "--out") -> Path:
    """Refuse, before any work is done, a results folder that cannot be one: an empty name, a file,
    or a place where nothing can be created (a read-only file system)."""
    if str(path) == "":
        raise OutputError(f"{what}: empty; give a folder")
    path = resolved(path)
    existing = _nearest_existing(path)
    if existing == path and not path.is_dir():
        raise OutputError(f"{what} {path}: exists and is not a folder ({what} names the folder to write into)")
    if existing != path and not existing.is_dir():
        raise OutputError(f"{what} {path}: {existing} is not a folder")
    if not os.access(existing, os.W_OK | os.X_OK):
        read_only = os.statvfs(existing).f_flag & os.ST_RDONLY
        raise OutputError(f"{what} {path}: {existing} is " + ("on a Read-only file system" if read_only
                                                               else "not writable (Permission denied)"))
    return path


def check_output_file(path, inputs=(), what: str = "output") -> Path:
    """Refuse, before any work is done, an output file that cannot be written as a whole: a folder,
    a device or pipe (it would be replaced by a file), one of the command's inputs, or a file in a
    place where nothing can be created."""
    if str(path) == "":
        raise OutputError(f"{what}: empty; give a file name")
    target = resolved(path)
    if target.is_dir():
        raise OutputError(f"{what} {path}: is a folder; give the name of the file to write")
    if target.exists() and not target.is_file():
        raise OutputError(f"{what} {path}: not a regular file (a device or a pipe); give a file name")
    if any(target == resolved(source, OutputError) for source in inputs):
        raise OutputError(f"{what} {path}: is one of the command's input files; it would be overwritten")
    check_output_folder(target.parent, f"{what} {path}: its folder")
    return target


def make_folder(path: Path) -> Path:
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise OutputError(f"cannot create folder {describe_os_error(error)}") from None
    return path


def atomic_write(path: Path, data: bytes, check: Optional[Callable[[Path], object]] = None) -> Path:
    """Write `data` to `path` through a temporary file in the same folder and a rename; with
    `check`, the temporary file must pass `check(temporary)` first (what it raises propagates,
    and `path` is unchanged)."""
    path = Path(path)
    make_folder(path.parent)
    if path.is_dir():
        raise OutputError(f"cannot write {path}: it is a folder")
    if path.exists() and not path.is_file():  # a device or a pipe would be replaced by a file
        raise OutputError(f"cannot write {path}: not a regular file (a device or a pipe)")
    temporary = None
    try:
        handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name[:80]}.", suffix=".tmp")
        with os.fdopen(handle, "wb") as stream:
            stream.write(data)
        # A file replaced keeps its permissions (a user's 0600 stays 0600); a new one gets the umask's.
        os.chmod(temporary, stat.S_IMODE(path.stat().st_mode) if path.is_file() else file_mode())
        if check is not None:
            check(Path(temporary))
        os.replace(temporary, path)
        temporary = None
    except OSError as error:
        raise OutputError(f"cannot write {path}: {error.strerror or error}") from None
    finally:
        if temporary is not None and os.path.exists(temporary):
            os.unlink(temporary)
    return path


class StagedFiles:
    """Files written under hidden names beside their targets (`stage`), then put in place
    together (`publish`, a rename each) or removed (`discard`): results that take a while to make
    replace the previous ones only once they are all written."""

    def __init__(self):
        self._targets = {}

    def stage(self, target: Path) -> Path:
        """Where to write `target` for now: `.<name>.staged` beside it (its writer holds the lock
        of the results it belongs to, so the name is its alone)."""
        target = Path(target)
        staged = target.with_name(f".{target.name}.staged")
        self._targets[staged] = target
        return staged

    def publish(self) -> None:
        try:
            for staged, target in self._targets.items():
                if target.is_file():  # a file replaced keeps its permissions, as with atomic_write
                    os.chmod(staged, stat.S_IMODE(target.stat().st_mode))
                os.replace(staged, target)
        except OSError as error:
            raise OutputError(f"cannot write results {describe_os_error(error)}") from None
        self._targets.clear()

    def discard(self) -> None:
        for staged in self._targets:
            staged.unlink(missing_ok=True)
        self._targets.clear()


_RENAME_EXCHANGE = 2  # renameat2 flag (Linux ≥ 3.15, glibc ≥ 2.28)
_AT_FDCWD = -100


def _exchange(first: Path, second: Path) -> bool:
    """Swap two paths in one atomic step where the system can (Linux renameat2); False otherwise."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    renameat2.argtypes = (ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint)
    result = renameat2(_AT_FDCWD, os.fsencode(first), _AT_FDCWD, os.fsencode(second), _RENAME_EXCHANGE)
    return result == 0


def _remove_stale_partials(target: Path) -> None:
    """Remove what earlier, killed runs left while building `target` (their process is gone)."""
    for partial in target.parent.glob(f".{target.name}{PARTIAL_INFIX}*"):
        marker = partial / INCOMPLETE_MARKER
        try:
            pid = int(marker.read_text().split()[-1])
            os.kill(pid, 0)
            continue  # still being written by a live process
        except (OSError, ValueError, IndexError):
            shutil.rmtree(partial, ignore_errors=True)


def _put_in_place(staging: Path, target: Path) -> None:
    if not target.exists():
        os.rename(staging, target)
        return
    if not target.is_dir() or target.is_symlink():
        raise OutputError(f"cannot write results to {target}: it exists and is not a folder")
    if _exchange(staging, target):  # staging now holds the previous results
        shutil.rmtree(staging, ignore_errors=True)
        return
    previous = target.with_name(f".{target.name}.previous-{os.getpid()}")
    os.rename(target, previous)
    os.rename(staging, target)
    shutil.rmtree(previous, ignore_errors=True)


@contextmanager
def folder_transaction(target: Path) -> Iterator[Path]:
    """Yield an empty folder beside `target` to write a complete result into; when the block
    ends normally it replaces `target` (and whatever was there) in one step. On any failure the
    new folder is removed and `target` stays as it was."""
    target = Path(target)
    make_folder(target.parent)
    _remove_stale_partials(target)
    try:
        staging = Path(tempfile.mkdtemp(prefix=f".{target.name}{PARTIAL_INFIX}", dir=target.parent))
        os.chmod(staging, folder_mode())
        (staging / INCOMPLETE_MARKER).write_text(
            f"Results being written by process {os.getpid()}: incomplete until this file is gone.\n"
            f"pid {os.getpid()}\n")
    except OSError as error:
        raise OutputError(f"cannot write results to {target}: {error.strerror or error}") from None
    try:
        yield staging
        os.unlink(staging / INCOMPLETE_MARKER)
        _put_in_place(staging, target)
    except OSError as error:
        shutil.rmtree(staging, ignore_errors=True)
        raise OutputError(f"cannot write results to {target}: {describe_os_error(error)}") from None
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
