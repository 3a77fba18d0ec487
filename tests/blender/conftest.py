"""Blender tests: run under the `bpy` module (pytest) or a real `blender -b` (tests/blender_main.py).

Every test starts from a fresh factory home file, the way MolecularNodes' tests do.
"""
import os
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

if "bpy" not in sys.modules:
    # The bpy module writes preferences under HOME: keep a test run out of the user's.
    _home = tempfile.mkdtemp(prefix="handshape-home-")
    os.environ["HOME"] = _home
    os.environ["BLENDER_USER_RESOURCES"] = _home

import bpy  # noqa: E402
import pytest  # noqa: E402

import handshape_addon  # noqa: E402


def _registered():
    return hasattr(bpy.types.Scene, "handshape")


@pytest.fixture(scope="session", autouse=True)
def addon():
    if not _registered():
        handshape_addon.register()
    yield handshape_addon
    if _registered():
        handshape_addon.unregister()


@pytest.fixture(autouse=True)
def fresh_file(addon):
    if not _registered():
        handshape_addon.register()
    bpy.ops.wm.read_homefile(use_factory_startup=True)
    yield


_exit_status = None


def pytest_sessionfinish(session, exitstatus):
    global _exit_status
    _exit_status = int(exitstatus)


def pytest_unconfigure(config):
    # The bpy 4.2 module can crash while Python tears it down, after every test has run and
    # reported: end the process with pytest's own status instead. (Under a real Blender,
    # tests/blender_main.py hands the status to Blender.)
    if _exit_status is not None and "site-packages" in bpy.__file__:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(_exit_status)
