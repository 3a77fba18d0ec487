"""The parent side of a batch, without bpy: worker processes that each grasp one object after
another (worker.py), a per-object timeout, and a crash of one object turned into its line.

One bpy per process (bpy is neither fork- nor thread-safe), so each worker is a child process
of its own, started once and restarted only after an object killed or hung it. `--jobs N`
runs N of them from a thread pool of the standard library.
"""
from __future__ import annotations

import json
import os
import queue
import signal
import subprocess
import sys
import tempfile
import threading
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path

# Starts each message line of a worker: Blender writes its own lines to the same stream before
# the worker can move them aside (its banner, in a real Blender).
MARK = "\x1ehandshape-batch "
STARTUP_TIMEOUT_S = 300.0  # a bpy or Blender start on a loaded machine
LOG_TAIL = 3  # lines of a dead worker's output quoted in the object's error
# What numerical libraries read for their thread count (OpenBLAS, OpenMP, MKL), and
# solver/grid_proxy.py for its kd-tree queries.
THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def launcher(module, call):
    """The command that runs `module.call` of this package in a new bpy process: the Python of
    this bpy module, or this Blender binary in the background."""
    package = __package__
    root = str(Path(__file__).resolve().parents[1])
    # Where this process found the rest (MuJoCo in a folder a script put on its path): a Blender
    # started with --factory-startup ignores PYTHONPATH and looks only in its own folders.
    found = [p for p in sys.path if p and os.path.isdir(p)]
    code = (f"import sys; sys.path.insert(0, {root!r}); sys.path += [p for p in {found!r} if p not in sys.path]; "
            f"import {package}.{module} as m; m.{call}")
    bpy = sys.modules.get("bpy")
    binary = bpy.app.binary_path if bpy is not None else ""
    if not binary:
        return [sys.executable, "-c", code]
    # An installed extension (bl_ext.*) loads with the user's preferences; a checkout without them.
    startup = [] if package.startswith("bl_ext.") else ["--factory-startup"]
    return [binary, "-b", *startup, "--python-expr", code]


def worker_command():
    return launcher("worker", "main()")


def signal_name(returncode):
    try:
        return signal.Signals(-returncode).name
    except ValueError:
        return f"signal {-returncode}"


def last_lines(text, count=LOG_TAIL):
    """The last lines of a process's output, for a one-line error."""
    return " | ".join([s.strip() for s in text.splitlines() if s.strip()][-count:])


class Worker:
    """One worker process; `run` grasps one object in it and returns its messages and an error."""

    def __init__(self, command=None, threads=None, cpus=None):
        self.command = command or worker_command()
        self.threads = threads
        self.cpus = cpus  # the cores this worker keeps to (None: any)
        self.process = None
        self.log = None
        self.log_start = 0
        self.messages = queue.Queue()

    def _start(self):
        self.log = tempfile.NamedTemporaryFile("w+", prefix="handshape-worker-", suffix=".log", delete=False)
        self.process = subprocess.Popen(self.command, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                        stderr=self.log, text=True, bufsize=1, start_new_session=True,
                                        env=thread_budget(self.threads))
        if self.cpus:
            keep_to(self.process.pid, self.cpus)
        self.messages = queue.Queue()
        threading.Thread(target=self._read, args=(self.process.stdout, self.messages), daemon=True).start()
        # bpy's start-up is no object's time: --timeout counts from the worker's first message.
        try:
            ready = self.messages.get(timeout=STARTUP_TIMEOUT_S)
        except queue.Empty:
            ready = None
        if ready is None:
            raise RuntimeError(f"a batch worker could not start ({' '.join(self.command)}): {self._tail()}")

    def _read(self, stream, messages):
        for line in stream:
            at = line.find(MARK)
            if at >= 0:
                messages.put(json.loads(line[at + len(MARK):]))
        messages.put(None)  # the worker is gone

    def _tail(self):
        self.log.flush()
        with open(self.log.name, "rb") as log:
            log.seek(self.log_start)  # this object's output only
            text = log.read().decode(errors="replace")
        return last_lines(text)

    def _stop(self, why):
        """End the worker after a timeout or its death; the reason for the object's line."""
        try:
            os.killpg(self.process.pid, signal.SIGKILL)  # the worker and the preview it may be rendering
        except ProcessLookupError:
            pass  # already gone, and its group with it
        returncode = self.process.wait()
        if why is None:
            why = f"Blender crashed on this object ({signal_name(returncode)})" if returncode < 0 else \
                f"the worker process exited with status {returncode} on this object"
            tail = self._tail()
            why += f": {tail}" if tail else ""
        self.close()
        return why

    def run(self, task, timeout=None):
        """(messages, error or None) of one object; a new process when the last one died."""
        if self.process is None:
            self._start()
        self.log.flush()
        self.log_start = os.path.getsize(self.log.name)
        try:
            self.process.stdin.write(json.dumps(task) + "\n")
            self.process.stdin.flush()
        except BrokenPipeError:
            return [], self._stop(None)
        out = []
        deadline = None if timeout is None else timeout + time.monotonic()
        while True:
            try:
                message = self.messages.get(timeout=None if deadline is None else max(deadline - time.monotonic(), 0.0))
            except queue.Empty:
                return out, self._stop(f"timed out after {timeout:g} s")
            if message is None:
                return out, self._stop(None)
            if message.get("done"):
                return out, message.get("error")
            out.append(message)

    def close(self):
        if self.process is not None:
            if self.process.poll() is None:
                self.process.stdin.close()  # the worker leaves at the end of its input
                try:
                    self.process.wait(timeout=60)
                except subprocess.TimeoutExpired:
                    self.process.kill()
                    self.process.wait()
            self.process = None
        if self.log is not None:
            self.log.close()
            os.unlink(self.log.name)
            self.log = None


def lines_of(task, messages, error):
    """The object's JSON lines: what its worker reported, each preview on its grasp's first
    rank, and an error line for every grasp type the worker did not finish."""
    lines, previews = [], {}
    for message in messages:
        if "lines" in message:
            lines.extend(message["lines"])
        else:
            previews[message["grasp"]] = message
    finished = {line["grasp"] for line in lines}
    for line in lines:
        if task["outputs"].get(line["grasp"], {}).get("preview") and line.get("rank", 1) == 1:
            message = previews.get(line["grasp"], {"preview_error": error or "no preview was made"})
            line.update({k: v for k, v in message.items() if k in ("preview", "preview_error")})
            if "seconds" in message:
                line.setdefault("times", {})["preview"] = message["seconds"]
    for grasp in task["types"]:
        if grasp not in finished:
            lines.append({"input": task["input"], "grasp": grasp, "valid": False,
                          "error": error or "the worker stopped before this grasp type"})
    return lines


def thread_budget(threads):
    """The environment of a worker that may use `threads` threads (None: as many as it likes).
    Each worker's BLAS and kd-tree queries would otherwise start a thread per core, and N
    workers on N cores then fight over them: on two cores, two workers grasped 5.1 objects a
    second, and 5.8-6.0 with one thread each. A budget the user set stays."""
    env = dict(os.environ)
    if threads is not None:
        for name in THREAD_VARIABLES:
            env.setdefault(name, str(threads))
    return env


def core_shares(jobs):
    """The cores each of `jobs` workers keeps to, or None to let them all run anywhere.

    With as many workers as cores or fewer, each keeps to its own share: a worker is one busy
    thread plus Blender's task threads, and those, free to run on any core, took time from the
    other worker's busy thread. On two cores, two pinned workers grasped 48 objects in 5.77 s
    against 6.15 s unpinned (alternating runs), with 5% less CPU time in all."""
    if jobs < 2 or not hasattr(os, "sched_getaffinity"):
        return None
    cores = sorted(os.sched_getaffinity(0))
    if jobs > len(cores):
        return None
    return [set(cores[k * len(cores) // jobs:(k + 1) * len(cores) // jobs]) for k in range(jobs)]


def keep_to(pid, cpus):
    """Pin every thread of process `pid` to `cpus`. Threads it starts later inherit the mask
    from their parent thread, so pinning a process just started (before bpy or Blender starts
    its thread pools) holds for all of them; the loop catches a thread started meanwhile."""
    pinned = set()
    while True:
        try:
            threads = {int(tid) for tid in os.listdir(f"/proc/{pid}/task")} - pinned
        except FileNotFoundError:  # gone already: its death becomes the object's line
            return
        if not threads:
            return
        for tid in threads:
            try:
                os.sched_setaffinity(tid, cpus)
            except ProcessLookupError:
                pass  # a thread that ended meanwhile
        pinned |= threads


def grasp_with(worker, task, timeout):
    messages, error = worker.run(task, timeout)
    return lines_of(task, messages, error)


def run_local(tasks, jobs, timeout):
    """Yield (task, lines) as objects finish, on `jobs` worker processes of this machine."""
    workers = threading.local()
    started = []
    lock = threading.Lock()
    shares = core_shares(jobs)

    def work(task):
        if not hasattr(workers, "worker"):
            with lock:
                cpus = shares[len(started)] if shares else None
                workers.worker = Worker(threads=len(cpus) if cpus else max(1, (os.cpu_count() or 1) // jobs),
                                        cpus=cpus)
                started.append(workers.worker)
        return grasp_with(workers.worker, task, timeout)

    try:
        with ThreadPoolExecutor(max_workers=jobs) as pool:
            futures = {pool.submit(work, task): task for task in tasks}
            for future in as_completed(futures):
                yield futures[future], future.result()
    finally:
        for worker in started:
            worker.close()
