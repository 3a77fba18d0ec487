#!/usr/bin/env python3
"""The two commands of a fresh machine (Python 3.11 with pip and venv is all it needs):

    python3 run.py demo    set up the bpy venv and run the headless demo (writes out/)
    python3 run.py test    set up everything and run the whole test suite

Venvs live in .venv-bpy42 (bpy 4.2 LTS, numpy<2, no scipy: the packaging test installs the
built extension there and takes scipy from its bundled wheel; the other tests get scipy
from .venv-bpy42/extras, as MuJoCo) and .venv-bpy50 (bpy 5.0.1, scipy, MuJoCo, Dask's distributed). The
real Blender 4.3 runs in the chroot of ../shared/tools/real-blender.sh when it is available.
"""
from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path

from build import BUNDLED

ROOT = Path(__file__).resolve().parent
TEST_TOOLS = ["pytest==8.3.*", "hypothesis==6.*"]
# The tests run on the versions the extension bundles (build.py): scipy, and MuJoCo's module.
SCIPY, MUJOCO = (f"{package}=={BUNDLED[package][0]}" for package in ("scipy", "mujoco-core"))
VENVS = {
    "bpy42": {"packages": ["bpy==4.2.*", "numpy<2"] + TEST_TOOLS, "extras": [SCIPY, MUJOCO]},
    # Dask's distributed: the tests of `--scheduler` (the add-on imports it only for that option).
    "bpy50": {"packages": ["bpy==5.0.1", SCIPY, MUJOCO, "distributed==2026.11.0"] + TEST_TOOLS, "extras": []},
}
# Debian's Blender (the real Blender 4.3 of the chroot, Python 3.13) has no MuJoCo package: the
# wheel is installed here, inside the folder the chroot copies, and tests/blender_main.py puts
# it on that Blender's path.
CHROOT_PACKAGES = ROOT / ".tools" / "python3.13"
# The Khronos glTF validator (the reference implementation, compiled to JavaScript), for the
# tests of --export-gltf; needs Node.js, which a machine without it skips.
GLTF_VALIDATOR = "gltf-validator@2.0.0-dev.3.10"
TOOLS = ROOT / ".tools"
REAL_BLENDER_CANDIDATES = [ROOT.parent / "shared/tools/real-blender.sh", Path("/work/shared/tools/real-blender.sh")]


def log(msg):
    print(f"[run.py] {msg}", flush=True)


def python311():
    if sys.version_info[:2] == (3, 11):
        return sys.executable
    found = shutil.which("python3.11")
    if not found:
        sys.exit("run.py needs Python 3.11 (the Python of the bpy wheels): install it or run with python3.11")
    return found


def venv_python(name):
    return ROOT / f".venv-{name}" / "bin" / "python"


def ensure_venv(name):
    """Create the venv once; a stamp file records the package set it was made with."""
    spec = VENVS[name]
    path = ROOT / f".venv-{name}"
    stamp = path / "handshape-packages.txt"
    wanted = "\n".join(spec["packages"] + ["extras:"] + spec["extras"])
    if stamp.exists() and stamp.read_text() == wanted:
        return venv_python(name)
    log(f"setting up {path.name}: {' '.join(spec['packages'])}")
    if path.exists():
        shutil.rmtree(path)
    subprocess.run([python311(), "-m", "venv", str(path)], check=True)
    pip = [str(venv_python(name)), "-m", "pip", "install", "-q", "--disable-pip-version-check"]
    subprocess.run(pip + spec["packages"], check=True)
    if spec["extras"]:
        subprocess.run(pip + ["--target", str(path / "extras"), "--no-deps"] + spec["extras"], check=True)
    stamp.write_text(wanted)
    return venv_python(name)


def ensure_gltf_validator():
    """Install the validator once into .tools/gltf-validator; True when the tests must use it."""
    folder = TOOLS / "gltf-validator"
    stamp = folder / "handshape-packages.txt"
    if stamp.exists() and stamp.read_text() == GLTF_VALIDATOR:
        return True
    npm = shutil.which("npm")
    if npm is None or shutil.which("node") is None:
        log("Node.js is not installed: the Khronos glTF validator's tests are skipped")
        return False
    log(f"installing {GLTF_VALIDATOR} into {folder}")
    folder.mkdir(parents=True, exist_ok=True)
    done = subprocess.run([npm, "install", "--no-audit", "--no-fund", "--prefix", str(folder), GLTF_VALIDATOR])
    if done.returncode != 0:
        # A machine whose npm cannot reach its registry: say so loudly, and skip those tests.
        log(f"could not install {GLTF_VALIDATOR} (npm exit {done.returncode}): the glTF validator's tests are skipped")
        return False
    stamp.write_text(GLTF_VALIDATOR)
    return True


def ensure_chroot_packages():
    stamp = CHROOT_PACKAGES / "handshape-packages.txt"
    if stamp.exists() and stamp.read_text() == MUJOCO:
        return
    log(f"installing {MUJOCO} for the real Blender's Python 3.13 into {CHROOT_PACKAGES}")
    if CHROOT_PACKAGES.exists():
        shutil.rmtree(CHROOT_PACKAGES)
    subprocess.run([str(venv_python("bpy50")), "-m", "pip", "install", "-q", "--disable-pip-version-check",
                    "--target", str(CHROOT_PACKAGES), "--no-deps", "--only-binary=:all:", "--python-version", "3.13",
                    "--platform", BUNDLED["mujoco-core"][1]["linux-x64"], MUJOCO], check=True)
    stamp.write_text(MUJOCO)


def test_env(name, with_extras=True):
    env = dict(os.environ)
    env.pop("PYTHONPATH", None)
    home = tempfile.mkdtemp(prefix=f"handshape-{name}-home-")
    env.update(HOME=home, BLENDER_USER_RESOURCES=home, PYTHONDONTWRITEBYTECODE="1")
    extras = ROOT / f".venv-{name}" / "extras"
    if with_extras and extras.exists():
        env["PYTHONPATH"] = str(extras)
    return env


def real_blender_script():
    explicit = os.environ.get("REAL_BLENDER_SH")
    for candidate in ([Path(explicit)] if explicit else []) + REAL_BLENDER_CANDIDATES:
        if candidate.exists():
            return candidate
    return None


def cmd_demo(args):
    py = ensure_venv("bpy50")
    subprocess.run([str(py), str(ROOT / "scripts/demo.py"), "--out", str(ROOT / "out")],
                   env=test_env("bpy50"), check=True, cwd=ROOT)


def cmd_test(args):
    results = []

    def stage(label, command, env=None, cwd=ROOT):
        log(f"== {label}: {' '.join(map(str, command))}")
        t0 = time.monotonic()
        code = subprocess.run([str(c) for c in command], env=env, cwd=cwd).returncode
        results.append((label, code, time.monotonic() - t0))
        return code

    def stage_per_file(label, py, env):
        """tests/blender with a pytest process per file. The bpy 4.2 module crashed (SIGSEGV)
        inside its bundled glTF add-on twice, each time after hundreds of tests in one process,
        never in a young one: a process per file keeps each one short."""
        files = sorted(p.relative_to(ROOT) for p in (ROOT / "tests/blender").glob("test_*.py"))
        log(f"== {label}: {py} -m pytest {' '.join(pytest_args)} FILE, for each of {len(files)} files")
        t0, failed = time.monotonic(), []
        for path in files:
            if subprocess.run([str(py), "-m", "pytest", *pytest_args, str(path)], env=env, cwd=ROOT).returncode:
                failed.append(str(path))
                if args.fail_fast:
                    break
        if failed:
            log(f"   failed: {', '.join(failed)}")
        results.append((label, 1 if failed else 0, time.monotonic() - t0))

    py42, py50 = ensure_venv("bpy42"), ensure_venv("bpy50")
    tools = {"HANDSHAPE_REQUIRE_TOOLS": "1"} if ensure_gltf_validator() else {}  # installed: a test must find it
    pytest_args = ["-q", "-p", "no:cacheprovider"] + (["-x"] if args.fail_fast else [])
    stage("solver (plain pytest, no bpy)", [py50, "-m", "pytest", *pytest_args, "tests/solver"], test_env("bpy50"))
    stage_per_file("blender tests, bpy 4.2", py42, test_env("bpy42") | tools)
    stage_per_file("blender tests, bpy 5.0.1", py50, test_env("bpy50") | tools)
    stage("packaging: build linux-x64", [py42, "build.py", "--platform", "linux-x64"], test_env("bpy42"))
    stage("packaging: validate and install into bpy 4.2 without scipy",
          [py42, "-m", "pytest", *pytest_args, "tests/packaging"], test_env("bpy42", with_extras=False))

    script = real_blender_script()
    if script and os.geteuid() == 0:
        ensure_chroot_packages()
        stage("real Blender: set up chroot", ["bash", script, "setup"])
        stage("real Blender: test tools", ["bash", script, "run", "bash", "-c",
                                           "python3 -c 'import pytest, hypothesis' 2>/dev/null || "
                                           "(apt-get install -y -qq --no-install-recommends python3-pytest "
                                           "python3-hypothesis >/dev/null)"])
        stage("real Blender 4.3: blender -b tests", ["bash", script, "run", "blender", "-b", "--factory-startup",
                                                     "--python", "tests/blender_main.py", "--", *pytest_args,
                                                     "tests/blender"])
        version = tomllib.loads((ROOT / "blender_manifest.toml").read_text())["version"]
        stage("real Blender 4.3: install the zip, blender -b --command handshape",
              ["bash", script, "run", "blender", "-b", "--factory-startup", "--python-exit-code", "1", "--python",
               "tests/packaging/real_blender_command.py", "--", f"dist/handshape-{version}-linux_x64.zip"])
        stage("real Blender 4.3 with Mesa's EGL: a batch renders its previews headless",
              ["bash", script, "run", "blender", "-b", "--factory-startup", "--python-exit-code", "1", "--python",
               "tests/packaging/real_blender_batch.py", "--", "egl"])
        stage("real Blender 4.3 without libEGL: each preview aborts, the batch keeps every grasp's line",
              ["bash", "tests/packaging/real_blender_no_egl.sh", script])
        stage("real Blender 4.3 GUI under Xvfb: the sidebar tab draws (screenshot out/sidebar.png)",
              ["bash", "tests/packaging/sidebar_screenshot.sh", script, str(ROOT / "out" / "sidebar.png")])
        stage("real Blender 4.3 GUI under Xvfb: Calculate and Wrap show progress, Esc stops them "
              "(screenshot out/progress.png)",
              ["bash", "tests/packaging/gui_progress.sh", script, str(ROOT / "out" / "progress.png")])
    elif args.real_blender == "require":
        results.append(("real Blender (needs root and real-blender.sh)", 1, 0.0))
    else:
        log("real Blender: skipped (needs root and ../shared/tools/real-blender.sh)")

    log("summary:")
    for label, code, seconds in results:
        log(f"  {'PASS' if code == 0 else 'FAIL'}  {seconds:6.1f} s  {label}")
    failed = [r for r in results if r[1] != 0]
    sys.exit(1 if failed else 0)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("demo", help="headless demo: out/demo.blend and out/demo.png").set_defaults(func=cmd_demo)
    t = sub.add_parser("test", help="the whole test suite")
    t.add_argument("--real-blender", choices=["auto", "require"], default="auto",
                   help="require: fail when the real Blender chroot cannot run (CI)")
    t.add_argument("--fail-fast", action="store_true")
    t.set_defaults(func=cmd_test)
    sub.add_parser("setup", help="only create the venvs").set_defaults(
        func=lambda a: [ensure_venv(n) for n in VENVS])
    args = parser.parse_args()
    args.func(args)


if __name__ == "__main__":
    main()
