"""The Dask cluster a study runs on: a local cluster by default, or an existing scheduler.

* `check_address`: `--scheduler` is checked with distributed's own parser (and what it leaves
  unchecked: the scheme, an empty host, the port range) before anything else happens.
* Connecting is bounded: distributed bounds only the TCP connect, not the handshake after it,
  so a peer that accepts TCP but does not speak Dask (a silent port, the dashboard's HTTP
  port) would hang `Client()`. A first exchange of the scheduler protocol ("identity") under
  `asyncio.wait_for` finds out within the timeout, and says what answered instead.
* A scheduler without workers is refused after the same timeout (it would take the points and
  never run them).
* The local cluster runs in a process of its own session (`local_cluster`), so a Ctrl-C at the
  terminal reaches this process alone, which is never inside distributed's start-up and takes a
  signal at any moment, start-up included; every way out ends that session within seconds. It
  keeps its scratch space (and its workers their temporary files) in a temporary folder removed
  when it ends, binds no fixed port, logs nothing.
"""
import asyncio
import contextlib
import json
import logging
import os
import select
import signal
import subprocess
import sys
import tempfile
import time
from contextlib import contextmanager
from typing import Iterator, Optional

from ..core import interrupts
from ..core.errors import ArgumentError, ClusterError

DEFAULT_TIMEOUT = 10.0  # s: to reach a scheduler
START_TIMEOUT = 300.0  # s: for a local cluster to start (a loaded machine takes its time)
SCHEMES = ("tcp", "tls", "ws", "wss")


def check_address(address: str) -> str:
    """The scheduler address, canonical (tcp://host:port); ArgumentError if it is not one."""
    from distributed.comm.addressing import get_address_host_port, parse_address, unparse_address, unparse_host_port

    def bad(reason: str):
        return ArgumentError(f"--scheduler {address!r}: not a scheduler address ({reason}); expected tcp://HOST:PORT")

    if not isinstance(address, str) or not address.strip() or any(c.isspace() for c in address):
        raise bad("empty, or with spaces")
    scheme, location = parse_address(address)
    if scheme not in SCHEMES:
        raise bad(f"scheme {scheme!r}; use {', '.join(s + '://' for s in SCHEMES)}")
    try:
        host, port = get_address_host_port(address)
    except ValueError as error:
        raise bad(str(error)) from None
    if not host or not 1 <= port <= 65535 or unparse_host_port(host, port) != location:
        raise bad("a host and a port in 1..65535 are needed")
    return unparse_address(scheme, location)


async def _identity(address: str, timeout: float) -> dict:
    from distributed.comm import connect
    from distributed.security import Security

    deadline = time.monotonic() + timeout
    comm = await asyncio.wait_for(connect(address, timeout=timeout, **Security().get_connection_args("client")),
                                  timeout)
    try:
        await comm.write({"op": "identity", "reply": True})
        return await asyncio.wait_for(comm.read(), max(0.1, deadline - time.monotonic()))
    finally:
        comm.abort()


def check_scheduler(address: str, timeout: float) -> None:
    """A Dask scheduler answers at `address` within `timeout` seconds; ClusterError otherwise."""
    try:
        identity = asyncio.run(_identity(address, timeout))
    except (asyncio.TimeoutError, TimeoutError):
        raise ClusterError(f"--scheduler {address}: cannot connect within {timeout:g} s (nothing answered as a Dask "
                           "scheduler; is it the scheduler's port, not the dashboard's?)") from None
    except OSError as error:  # refused, unresolvable, reset (distributed's CommClosedError is an OSError)
        cause = error
        while cause.__cause__ is not None:
            cause = cause.__cause__
        raise ClusterError(f"--scheduler {address}: cannot connect within {timeout:g} s ({cause})") from None
    except Exception as error:  # garbage from the peer: msgpack, struct, MemoryError for absurd frame sizes
        raise ClusterError(f"--scheduler {address}: not a Dask scheduler (protocol error: {type(error).__name__})") \
            from None
    kind = identity.get("type") if isinstance(identity, dict) else type(identity).__name__
    if kind != "Scheduler":
        raise ClusterError(f"--scheduler {address}: a Dask {kind} answered, not a scheduler")


def _read_address(process, timeout: float) -> str:
    """The address the cluster process prints when its workers are up. Waits in short selects,
    so that a signal is taken at once; ClusterError if it exits or is silent for `timeout` s."""
    deadline = time.monotonic() + timeout
    line = b""
    while not line.endswith(b"\n"):
        if time.monotonic() > deadline:
            raise ClusterError(f"the local Dask cluster did not start within {timeout:g} s")
        ready, _, _ = select.select([process.stdout], [], [], 0.1)
        if ready:
            chunk = os.read(process.stdout.fileno(), 4096)
            if not chunk:
                raise ClusterError(f"the local Dask cluster did not start (exit code {process.wait()})")
            line += chunk
    return json.loads(line)["address"]


def _last_line(stream) -> str:
    lines = [line for line in stream.read().decode(errors="replace").splitlines() if line.strip()]
    return lines[-1].strip() if lines else "no message"


def _end_session(process, grace: float = 2.0) -> None:
    """Close the cluster process's stdin (it kills its workers, its session and itself), kill the
    session after `grace` s if it has not, and wait until nothing of it runs."""
    with contextlib.suppress(OSError):
        process.stdin.close()
    try:
        process.wait(grace)
    except subprocess.TimeoutExpired:
        pass
    with contextlib.suppress(ProcessLookupError):
        os.killpg(process.pid, signal.SIGKILL)
    process.wait()
    process.stdout.close()
    deadline = time.monotonic() + grace  # a killed process may finish its last system call
    while _session_running(process.pid) and time.monotonic() < deadline:
        time.sleep(0.01)


def _session_running(session: int) -> bool:
    """Whether a process of process group `session` still runs (zombies do not: pid 1 of a
    container may be slow to reap them)."""
    for entry in os.scandir("/proc"):
        if entry.name.isdigit():
            try:
                with open(f"/proc/{entry.name}/stat") as handle:
                    fields = handle.read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[2]) == session and fields[0] not in ("Z", "X"):
                return True
    return False


@contextmanager
def local_cluster(workers: int, timeout: float = START_TIMEOUT) -> Iterator[str]:
    """A local cluster of `workers` processes in a session of its own; yields its scheduler's
    address. Every way out (a signal included, at any moment of the start) ends the session and
    removes its scratch folder."""
    with tempfile.TemporaryDirectory(prefix="hdtc-dask-", ignore_cleanup_errors=True) as scratch, \
            open(os.path.join(scratch, "cluster.log"), "w+b") as log:
        process = None
        try:
            with interrupts.deferred():  # a signal now is taken once the process is known, to end it
                process = subprocess.Popen(
                    [sys.executable, "-m", "hdtc.studies.local_cluster", str(workers), scratch, json.dumps(sys.path)],
                    stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=log, start_new_session=True,
                    env={**os.environ, "TMPDIR": scratch})
            try:
                address = _read_address(process, timeout)
            except ClusterError as error:
                log.seek(0)
                raise ClusterError(f"{error}: {_last_line(log)}") from None
            yield address
        finally:
            if process is not None:
                _end_session(process)


@contextmanager
def dask_client(scheduler: Optional[str] = None, workers: Optional[int] = None,
                timeout: float = DEFAULT_TIMEOUT) -> Iterator[object]:
    """A connected `distributed.Client`, closed (and its local cluster shut down) on exit."""
    from distributed import Client  # imported first: it sets its loggers' levels from its config

    with contextlib.ExitStack() as stack:
        # a lost connection or an interrupted study is reported by the study as one line;
        # distributed's own log of it ("Couldn't gather keys", a traceback from its reconnect
        # task) would come before that line
        for name in ("distributed", "distributed.client"):  # distributed's config gives both a level
            quiet = logging.getLogger(name)
            stack.callback(quiet.setLevel, quiet.level)
            quiet.setLevel(logging.CRITICAL)
        if scheduler:
            address = check_address(scheduler)
            check_scheduler(address, timeout)
            try:
                client = Client(address, timeout=f"{timeout}s")
            except (OSError, TimeoutError) as error:
                raise ClusterError(f"--scheduler {address}: cannot connect within {timeout:g} s ({error})") from None
            stack.callback(client.close)
            try:  # a scheduler without workers would take the points and never run them
                client.wait_for_workers(1, timeout=timeout)
            except (OSError, TimeoutError):
                raise ClusterError(f"--scheduler {address}: the scheduler has no workers (waited {timeout:g} s)") \
                    from None
        else:
            address = stack.enter_context(local_cluster(workers or os.cpu_count() or 1))
            client = Client(address, timeout=f"{timeout}s")
            stack.callback(client.close)
        yield client
