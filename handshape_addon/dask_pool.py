"""--scheduler ADDRESS: the batch's objects as tasks of a Dask distributed cluster, one task
per object, the lines streamed back to this process, which alone writes the output file.

Dask is optional: only this module imports it, and only cli.py's --scheduler imports this one.
Any Dask deployment works (`dask scheduler` and `dask worker`, SSH, Kubernetes, SLURM through
dask-jobqueue) whose workers run a Python with the `bpy` module and this package on its path;
one thread per Dask worker is best, each thread grasps in a bpy process of its own (pool.Worker,
the same one `--jobs` uses, with its --timeout and its crash handling).

Each object appears once in the output even when a Dask worker dies: the scheduler runs a task
whose worker was lost again on another (up to its `distributed.scheduler.allowed-failures`),
and only a finished task's result reaches the file, through as_completed. An object that keeps
killing the workers it lands on ends as KilledWorker: its own error line.
"""
from __future__ import annotations

import threading
import uuid

from distributed import Client, KilledWorker, as_completed

from . import pool

RETRIES = 2  # a task that raised (a worker process that could not start, say) runs again elsewhere
CONNECT_TIMEOUT_S = 60

_bpy_processes = threading.local()  # per thread of a Dask worker: its bpy process, kept between tasks


def grasp_task(task, timeout):
    """On a Dask worker: grasp one object in this thread's bpy process; returns its lines."""
    worker = getattr(_bpy_processes, "worker", None)
    if worker is None:
        worker = _bpy_processes.worker = pool.Worker()
    return pool.grasp_with(worker, task, timeout)


def run(tasks, address, timeout):
    """Yield (task, lines) as the cluster at `address` finishes objects."""
    batch = uuid.uuid4().hex[:12]  # keys of their own: several batches may share a cluster
    with Client(address, timeout=CONNECT_TIMEOUT_S) as client:
        futures = {client.submit(grasp_task, task, timeout, key=f"handshape-{batch}-{k}", pure=False,
                                 retries=RETRIES): task for k, task in enumerate(tasks)}
        for future in as_completed(futures):
            task = futures.pop(future)
            try:
                lines = future.result()
            except KilledWorker as exc:
                lines = pool.lines_of(task, [], f"the Dask workers running this object died ({exc})")
            except Exception as exc:  # noqa: BLE001 -- whatever a task raised, after its retries, is its object's line
                lines = pool.lines_of(task, [], f"the Dask task failed: {type(exc).__name__}: {exc}")
            future.release()
            yield task, lines
