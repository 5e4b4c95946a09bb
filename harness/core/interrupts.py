"""SIGINT and SIGTERM as one clean stop: exit 130 or 143 with "interrupted" or "terminated".

The FMUs run Python code in this very interpreter, called from C by the FMI functions. A
KeyboardInterrupt raised inside one of them would come back as an FMU failure (fmi2Fatal), so
while the master steps FMUs the signal is only noted (`deferred`), and the master stops at the
next communication point (`check`). Elsewhere it is raised at once as `Interrupted`, which
unwinds through every `finally` (temporary folders removed, clusters closed, partial results
discarded). A second signal while one is pending is raised at once.
"""
import signal
from contextlib import contextmanager

_NAMES = {signal.SIGINT: "interrupted", signal.SIGTERM: "terminated"}
_state = {"deferring": 0, "pending": None}


class Interrupted(BaseException):
    """The process got SIGINT or SIGTERM; exits with 128 + the signal number. A BaseException,
    as KeyboardInterrupt is, so that no `except Exception` on the way mistakes it for a failure."""

    def __init__(self, signum: int):
        self.signum = signum
        self.exit_code = 128 + signum
        super().__init__(_NAMES.get(signum, f"signal {signum}"))


def _handler(signum, _frame):
    if _state["deferring"] and _state["pending"] is None:
        _state["pending"] = signum
        return
    raise Interrupted(signum)


def install() -> None:
    """Route SIGINT and SIGTERM through `Interrupted` (the command line does this at start)."""
    for signum in _NAMES:
        signal.signal(signum, _handler)


def check() -> None:
    """Raise the signal noted while deferring, if any (call at safe points)."""
    signum = _state["pending"]
    if signum is not None:
        _state["pending"] = None
        raise Interrupted(signum)


@contextmanager
def deferred():
    """Within the block a signal is noted instead of raised; `check()` (or the block's end) raises
    it, in place of whatever else the block was raising (the signal is the reason)."""
    _state["deferring"] += 1
    try:
        yield
    finally:
        _state["deferring"] -= 1
        if not _state["deferring"]:
            check()
