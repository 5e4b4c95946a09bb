"""The Dask cluster a study runs on: a local cluster by default, or an existing scheduler.

`--scheduler` is checked with distributed's own address parser before anything else happens,
and connecting is bounded by a timeout: an address nobody answers at, or a peer that accepts
TCP but does not speak Dask, ends in one `ClusterError` within that time. The local cluster
keeps its scratch space in a temporary folder that is removed when it closes.
"""
import logging
import os
import shutil
import tempfile
from contextlib import contextmanager
from typing import Iterator, Optional

from ..core.errors import ClusterError

DEFAULT_TIMEOUT = 10.0  # s
QUIET_LOGGERS = ("distributed", "tornado", "asyncio")


def check_address(address: str) -> str:
    """The scheduler address, normalised (tcp://host:port); ClusterError if it is not one."""
    from distributed.comm.addressing import normalize_address, parse_address, parse_host_port

    text = address.strip()
    if not text:
        raise ClusterError("--scheduler: empty address (expected tcp://HOST:PORT)")
    try:
        protocol, location = parse_address(text if "://" in text else f"tcp://{text}")
        if protocol in ("tcp", "tls", "ws", "wss"):
            host, port = parse_host_port(location)
            if not host or port is None or not 0 < int(port) < 65536:
                raise ValueError("missing host or port")
        return normalize_address(f"{protocol}://{location}")
    except (ValueError, TypeError) as error:
        raise ClusterError(f"--scheduler {address!r}: not a scheduler address ({error}); expected tcp://HOST:PORT") \
            from None


@contextmanager
def _quiet():
    """distributed logs connection failures itself; the user gets one line from us instead."""
    levels = {name: logging.getLogger(name).level for name in QUIET_LOGGERS}
    for name in QUIET_LOGGERS:
        logging.getLogger(name).setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        for name, level in levels.items():
            logging.getLogger(name).setLevel(level)


@contextmanager
def dask_client(scheduler: Optional[str] = None, workers: Optional[int] = None,
                timeout: float = DEFAULT_TIMEOUT) -> Iterator[object]:
    """A connected `distributed.Client`, closed (and its local cluster shut down) on exit."""
    import dask
    from distributed import Client, LocalCluster

    address = check_address(scheduler) if scheduler else None
    scratch = None
    cluster = client = None
    try:
        with _quiet(), dask.config.set({"distributed.comm.timeouts.connect": f"{timeout}s"}):
            if address:
                try:
                    client = Client(address, timeout=f"{timeout}s")
                except (OSError, TimeoutError) as error:
                    raise ClusterError(f"--scheduler {address}: cannot connect within {timeout:g} s "
                                       f"({type(error).__name__}: {error})") from None
            else:
                scratch = tempfile.mkdtemp(prefix="hdtc_dask_")
                cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                                       processes=True, dashboard_address=None, local_directory=scratch)
                client = Client(cluster)
        yield client
    finally:
        with _quiet():
            if client is not None:
                client.close()
            if cluster is not None:
                cluster.close()
        if scratch:
            shutil.rmtree(scratch, ignore_errors=True)
