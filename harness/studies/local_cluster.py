"""The local Dask cluster's own process: `python -m hdtc.studies.local_cluster WORKERS SCRATCH PATH`.

A study's local cluster (scheduler, nannies and worker processes) runs here, in a session of its
own (`cluster.local_cluster` starts it so), not in the study's process: a Ctrl-C at the terminal
reaches the study alone, whose main thread is never inside distributed's start-up and so takes
every signal at once; the study then ends this whole process group. PATH is the study's
`sys.path` as JSON, for the workers (a task may be a function of the study's own). This process
prints its scheduler's address as one JSON line on stdout when every worker is up, then waits
for stdin to close (the study ended or died), kills its workers, removes the scratch folder and
ends its session: no worker outlives the study.
"""
import json
import logging
import multiprocessing
import os
import shutil
import signal
import sys


def main(workers: int, scratch: str, path: list) -> None:
    sys.path[:] = path  # the study's import path, which the workers take on (a task may be a function of its own)
    import dask
    from distributed import LocalCluster

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # only the study stops the cluster (by stdin or a kill)
    with dask.config.set({"temporary-directory": scratch}):
        # the workers' own temporary files (unpacked FMUs) go into the scratch folder too
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                               scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
                               silence_logs=logging.CRITICAL, env={"TMPDIR": scratch})
        print(json.dumps({"address": cluster.scheduler_address}), flush=True)
        sys.stdin.buffer.read()  # until the study closes its end, or dies
    for worker in multiprocessing.active_children():
        worker.kill()
        worker.join()
    shutil.rmtree(scratch, ignore_errors=True)
    os.killpg(0, signal.SIGKILL)  # the rest of the session (multiprocessing's helpers) and this process:
    # not distributed's exit handlers, which would try to close the cluster its workers left


if __name__ == "__main__":
    main(int(sys.argv[1]), sys.argv[2], json.loads(sys.argv[3]))
