"""Python run in a new Blender process, for work a long-lived one should not do itself.

Blender 4.2's bpy module crashed (SIGSEGV) once in CI inside the glTF exporter's switch of
the window's scene, after hundreds of tests had run in the process; a fresh process had
exported 900 files without one. So the corpus and test_batch.py write their glTF files this way.
"""
import subprocess
import sys
from pathlib import Path

import bpy

HERE = str(Path(__file__).resolve().parent)


def run(code, timeout=600):
    """Run `code` in a new Blender: this bpy module's Python, or this Blender in the background
    (`bpy.app.binary_path` is empty in the bpy module). Raises with the last lines it printed
    when it fails. This folder is on its path."""
    # os._exit: the bpy 4.2 module can crash while Python tears it down, after the work is done.
    code = f"import os, sys\nsys.path.insert(0, {HERE!r})\n{code}\nsys.stdout.flush()\nos._exit(0)"
    binary = bpy.app.binary_path
    command = [binary, "-b", "--factory-startup", "--python-expr", code] if binary else [sys.executable, "-c", code]
    done = subprocess.run(command, capture_output=True, text=True, timeout=timeout)
    if done.returncode != 0:
        tail = "\n".join((done.stdout + done.stderr).splitlines()[-12:])
        raise RuntimeError(f"a new Blender failed (exit {done.returncode}):\n{tail}")
