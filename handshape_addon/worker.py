"""A batch worker (started by pool.Worker): one bpy or Blender process that reads objects as
JSON lines on its input and answers each with message lines (batch.run_task), then `done`.

Its messages go to a stream of their own: everything Blender and the importers print is moved
to the error stream, which the parent keeps to quote when this process dies.
"""
from __future__ import annotations

import gc
import json
import os
import sys

from .pool import MARK


def main():
    channel = os.fdopen(os.dup(sys.stdout.fileno()), "w", buffering=1)
    sys.stdout.flush()
    os.dup2(sys.stderr.fileno(), sys.stdout.fileno())
    from . import batch  # bpy: after the move, so its output goes to the log too

    batch.ensure_registered()
    # Each full collection walked bpy's and the add-on's start-up objects (75k), 20 ms at a
    # time, 3 ms an object: they live as long as the worker, so the collector leaves them be.
    gc.collect()
    gc.freeze()

    def send(message):
        channel.write(MARK + json.dumps(message) + "\n")
        channel.flush()

    send({"ready": True})
    for line in sys.stdin:
        task = json.loads(line)
        error = None
        try:
            for message in batch.run_task(task):
                send(message)
        except Exception as exc:  # noqa: BLE001 -- an unforeseen failure of one object is its line, not the worker's end
            error = f"{type(exc).__name__}: {exc}"
        send({"done": True, "error": error})
    sys.stderr.flush()
    channel.close()
    # The bpy 4.2 module can crash while the interpreter tears it down, after all the work is
    # done: leave without the teardown.
    os._exit(0)
