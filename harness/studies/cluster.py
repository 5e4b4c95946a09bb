"""The Dask cluster a study runs on: a local cluster by default, or an existing scheduler.

* `check_address`: `--scheduler` is checked with distributed's own parser (and what it leaves
  unchecked: the scheme, an empty host, the port range) before anything else happens.
* Connecting is bounded: distributed bounds only the TCP connect, not the handshake after it,
  so a peer that accepts TCP but does not speak Dask (a silent port, the dashboard's HTTP
  port) would hang `Client()`. A first exchange of the scheduler protocol ("identity") under
  `asyncio.wait_for` finds out within the timeout, and says what answered instead.
* A scheduler without workers is refused after the same timeout (it would take the points and
  never run them).
* The local cluster keeps its scratch space (and its workers their temporary files) in a
  temporary folder removed when it closes, binds no fixed port, logs nothing; its workers ignore
  SIGINT, and on an interrupt this process stops them within a second.
"""
import asyncio
import contextlib
import logging
import os
import signal
import tempfile
import time
from contextlib import contextmanager
from typing import Iterator, Optional

from ..core.errors import ArgumentError, ClusterError

DEFAULT_TIMEOUT = 10.0  # s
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


def _stop_workers_quickly(cluster, grace: float = 0.5) -> None:
    """Close the local workers within `grace` seconds instead of the nanny's fixed 4 s."""
    async def close_all():
        await asyncio.gather(*(worker.close(timeout=grace) for worker in list(cluster.workers.values())),
                             return_exceptions=True)

    with contextlib.suppress(Exception):
        cluster.sync(close_all)


@contextmanager
def dask_client(scheduler: Optional[str] = None, workers: Optional[int] = None,
                timeout: float = DEFAULT_TIMEOUT) -> Iterator[object]:
    """A connected `distributed.Client`, closed (and its local cluster shut down) on exit."""
    import dask
    from distributed import Client, LocalCluster

    with contextlib.ExitStack() as stack:
        cluster = None
        if scheduler:
            address = check_address(scheduler)
            check_scheduler(address, timeout)
            # a lost connection is reported by the study as one line; distributed's own log of it
            # (a traceback from its reconnect task) would come before that line
            quiet = logging.getLogger("distributed.client")
            stack.callback(quiet.setLevel, quiet.level)
            quiet.setLevel(logging.CRITICAL)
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
            scratch = stack.enter_context(tempfile.TemporaryDirectory(prefix="hdtc-dask-"))
            stack.enter_context(dask.config.set({"temporary-directory": scratch}))
            # the workers' own temporary files (unpacked FMUs) go into the scratch folder too, so
            # they are removed with it even when a worker is killed at shutdown
            # The workers must ignore SIGINT (a Ctrl-C reaches the whole process group; this process
            # stops them): they inherit SIG_IGN while they start. This process must not lose a
            # Ctrl-C meanwhile: SIGINT is also blocked, so one that comes stays pending (Linux keeps
            # a blocked signal even while it is ignored) until the handler is back and it is
            # unblocked, and then stops the run cleanly.
            mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
            handler = signal.signal(signal.SIGINT, signal.SIG_IGN)
            try:
                cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                                       processes=True, dashboard_address=None,
                                       scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
                                       silence_logs=logging.CRITICAL, env={"TMPDIR": scratch})
                stack.callback(cluster.close)
            finally:
                signal.signal(signal.SIGINT, handler)
                signal.pthread_sigmask(signal.SIG_SETMASK, mask)
            client = Client(cluster)
            stack.callback(client.close)
        try:
            yield client
        except BaseException:
            if cluster is not None:  # interrupted or failed: do not wait for the workers' tasks
                client.close()
                _stop_workers_quickly(cluster)
            raise
