"""Packaging: Blender's validator accepts the source and the built zip, and the linux-x64 zip
installs into a bpy without scipy and works there (scipy from the bundled wheel).

Run with the scipy-free .venv-bpy42 after `build.py --platform linux-x64` (run.py test does).
"""
import glob
import os
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
import build  # noqa: E402


def built_zip():
    found = sorted(glob.glob(str(ROOT / "dist" / "handshape-*-linux_x64.zip")))
    if not found:
        pytest.fail("no dist/handshape-*-linux_x64.zip: run `python build.py --platform linux-x64` first")
    return found[-1]


def test_source_manifest_validates():
    out = subprocess.run([sys.executable, build.blender_ext(), "validate", str(ROOT)], capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "Success" in out.stdout


def test_zip_contents():
    names = zipfile.ZipFile(built_zip()).namelist()
    assert "blender_manifest.toml" in names and "__init__.py" in names
    assert "rigs/human_hand.toml" in names and "handshape_addon/solver/kinematics.py" in names
    wheels = [n for n in names if n.endswith(".whl")]
    assert sorted((w.split("/")[-1].split("-")[0], w.split("-")[2]) for w in wheels) == [
        ("mujoco_core", "cp311"), ("mujoco_core", "cp313"), ("scipy", "cp311"), ("scipy", "cp313")]
    assert all("x86_64" in w for w in wheels)
    assert not any(n.startswith(("tests/", ".ci/", "docs/", "scripts/", "wheels/numpy")) for n in names)
    assert not any("numpy" in n for n in names)


def test_zip_installs_without_scipy_or_mujoco_and_works():
    home = tempfile.mkdtemp(prefix="handshape-install-home-")
    env = dict(os.environ, HOME=home, BLENDER_USER_RESOURCES=home)
    env.pop("PYTHONPATH", None)
    out = subprocess.run([sys.executable, str(Path(__file__).with_name("install_check.py")), built_zip()],
                         capture_output=True, text=True, env=env, timeout=600)
    assert out.returncode == 0 and out.stdout.strip().endswith("OK"), out.stdout[-3000:] + out.stderr[-3000:]
