#!/usr/bin/env python3
"""Build the extension zips with Blender's own builder, bundling scipy and MuJoCo.

    python build.py                          all platforms
    python build.py --platform linux-x64     one (also windows-x64, macos-arm64)

Downloads scipy and mujoco-core wheels for Python 3.11 (Blender 4.2-5.0) and 3.13 (Blender
5.1+, Debian's 4.3) into wheels/ (ignored by git), stages the source with a manifest that lists them, and
runs `blender_ext.py build --split-platforms` from the bpy wheel, then validates each zip.
numpy is never bundled: Blender ships it (1.26 up to 5.0, 2.x from 5.1), and scipy 1.15 and
mujoco-core 4.1 work with both.
"""
from __future__ import annotations

import argparse
import glob
import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent
PYTHON_VERSIONS = ("3.11", "3.13")
PLATFORMS = ("linux-x64", "windows-x64", "macos-arm64")
# The wheels bundled per Blender platform: (version, pip --platform tag per platform). scipy for
# the solver; MuJoCo's one compiled wheel (mujoco-core, the `mujoco` module; the `mujoco`
# package itself only adds its viewer's dependencies) for Test Grip.
BUNDLED = {
    "scipy": ("1.15.3", {"linux-x64": "manylinux_2_17_x86_64", "windows-x64": "win_amd64",
                         "macos-arm64": "macosx_12_0_arm64"}),
    "mujoco-core": ("4.1.0", {"linux-x64": "manylinux_2_28_x86_64", "windows-x64": "win_amd64",
                              "macos-arm64": "macosx_11_0_arm64"}),
}
WHEELS = ROOT / "wheels"
STAGE = ROOT / "build" / "stage"
DIST = ROOT / "dist"


def blender_ext():
    """Path of blender_ext.py from an installed bpy wheel (this Python's or a repo venv's)."""
    roots = []
    try:
        import importlib.util
        spec = importlib.util.find_spec("bpy")
        if spec and spec.submodule_search_locations:
            roots += list(spec.submodule_search_locations)
    except (ImportError, ValueError):
        pass
    roots += glob.glob(str(ROOT / ".venv-bpy*" / "lib" / "python*" / "site-packages" / "bpy"))
    for root in roots:
        found = sorted(glob.glob(str(Path(root) / "*" / "scripts" / "addons_core" / "bl_pkg" / "cli" / "blender_ext.py")))
        if found:
            return found[0]
    sys.exit("build.py needs blender_ext.py from the bpy wheel: run `python3 run.py setup` first "
             "or run build.py with a Python that has bpy installed")


def download_wheels(platform):
    WHEELS.mkdir(exist_ok=True)
    found = []
    for package, (version, tags) in BUNDLED.items():
        for py in PYTHON_VERSIONS:
            tag = "cp" + py.replace(".", "")
            pattern = f"{package.replace('-', '_')}-{version}-{tag}-{tag}-*{tags[platform]}*.whl"
            have = sorted(WHEELS.glob(pattern))
            if not have:
                print(f"downloading {package} {version} for Python {py}, {platform}")
                subprocess.run([sys.executable, "-m", "pip", "download", "-q", "--disable-pip-version-check",
                                f"{package}=={version}", "--no-deps", "--only-binary=:all:",
                                "--python-version", py, "--platform", tags[platform], "-d", str(WHEELS)],
                               check=True)
                have = sorted(WHEELS.glob(pattern))
            if not have:
                sys.exit(f"no {package} wheel matching {pattern} after download")
            found.append(have[0])
    return found


def stage_source(platforms, wheels):
    if STAGE.exists():
        shutil.rmtree(STAGE)
    files = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=False).stdout
    names = [n for n in files.decode().split("\0") if n] if files else None
    if names:
        for name in names:
            if (ROOT / name).is_file():
                (STAGE / name).parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(ROOT / name, STAGE / name)
    else:  # not a git checkout: the builder's exclude patterns still apply
        shutil.copytree(ROOT, STAGE, ignore=shutil.ignore_patterns(".git", ".venv*", "build", "dist", "wheels"))
    (STAGE / "wheels").mkdir(exist_ok=True)
    for w in wheels:
        shutil.copy2(w, STAGE / "wheels" / w.name)
    manifest = (STAGE / "blender_manifest.toml").read_text()
    listed = ",\n".join(f'  "./wheels/{w.name}"' for w in wheels)
    extra = f'\nplatforms = [{", ".join(repr(p).replace(chr(39), chr(34)) for p in platforms)}]\nwheels = [\n{listed},\n]\n'
    # Top-level keys must come before the first [table].
    manifest = re.sub(r"\n\[build\]", extra + "\n[build]", manifest, count=1)
    manifest = manifest.replace('"/wheels/",\n', "")
    (STAGE / "blender_manifest.toml").write_text(manifest)
    tomllib.loads(manifest)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--platform", choices=sorted(PLATFORMS), action="append",
                        help="platform to build (repeatable; default: all)")
    args = parser.parse_args()
    platforms = args.platform or list(PLATFORMS)
    wheels = [w for p in platforms for w in download_wheels(p)]
    stage_source(platforms, wheels)
    tool = blender_ext()
    DIST.mkdir(exist_ok=True)
    version = tomllib.loads((ROOT / "blender_manifest.toml").read_text())["version"]
    for p in platforms:
        for old in DIST.glob(f"handshape-{version}-{p.replace('-', '_')}.zip"):
            old.unlink()
    subprocess.run([sys.executable, tool, "validate", str(STAGE)], check=True)
    subprocess.run([sys.executable, tool, "build", "--source-dir", str(STAGE), "--output-dir", str(DIST),
                    "--split-platforms"], check=True)
    for p in platforms:
        zip_path = DIST / f"handshape-{version}-{p.replace('-', '_')}.zip"
        if not zip_path.exists():
            sys.exit(f"expected {zip_path} from the builder")
        subprocess.run([sys.executable, tool, "validate", str(zip_path)], check=True)
        print(f"built {zip_path} ({zip_path.stat().st_size / 1e6:.1f} MB)")


if __name__ == "__main__":
    main()
