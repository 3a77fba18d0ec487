"""In a real Blender: install the built extension, then run `blender -b --command handshape ...`.

    blender -b --factory-startup --python tests/packaging/real_blender_command.py -- dist/<zip>

Exits non-zero on the first failed check.
"""
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import bpy

zip_path = sys.argv[sys.argv.index("--") + 1]
result = bpy.ops.extensions.package_install_files(repo="user_default", filepath=zip_path, enable_on_install=True)
assert result == {"FINISHED"}, result
bpy.ops.wm.save_userpref()
api = __import__("bl_ext.user_default.handshape.handshape_addon.api", fromlist=["api"])

work = Path(tempfile.mkdtemp(prefix="handshape-command-"))
bpy.ops.wm.read_homefile(use_empty=True)
api.add_hand()
api.add_object(shape="CYLINDER", dimensions=(0.04, 0.04, 0.1), location=(0.3, 0.05, 0.0), name="Cup")
bpy.ops.wm.save_as_mainfile(filepath=str(work / "scene.blend"))
(work / "in").mkdir()
bpy.ops.wm.read_homefile(use_empty=True)
bpy.ops.mesh.primitive_uv_sphere_add(radius=0.0225)
bpy.ops.wm.obj_export(filepath=str(work / "in" / "ball.obj"))
(work / "in" / "broken.ply").write_text("ply\nnot really\n")


def command(*args):
    return subprocess.run([bpy.app.binary_path, "-b", "--command", "handshape", *args], capture_output=True,
                          text=True, timeout=600)


out = command("grasp", "--input", str(work / "scene.blend"), "--object", "Cup", "--type", "TRIPOD",
              "--output", str(work / "out.blend"), "--json", str(work / "out.json"))
print(out.stdout[-2000:], out.stderr[-2000:])
assert out.returncode == 0, out.returncode
record = json.loads((work / "out.json").read_text())
assert record["valid"] and record["grasp"] == "TRIPOD" and record["object"] == "Cup", record
assert (work / "out.blend").exists()
out = command("grasp", "--input", str(work / "in"), "--type", "PINCH", "--json", str(work / "all.jsonl"))
print(out.stdout[-2000:])
lines = [json.loads(line) for line in (work / "all.jsonl").read_text().splitlines()]
assert out.returncode == 1 and len(lines) == 2, (out.returncode, lines)
assert [r["valid"] for r in sorted(lines, key=lambda r: r["input"])] == [True, False]
assert "1 unreadable" in out.stdout
print("OK")
